"""Praat TextGrids written for the tests and the fuzz corpus, in Praat's
long and short text formats.  A tier is (name, items, points): items are
(text, start, end) intervals, or (time, mark) points when points is true."""


def textgrid_long(tiers, xmax):
    out = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "",
           "xmin = 0 ", f"xmax = {xmax} ", "tiers? <exists> ", f"size = {len(tiers)} ",
           "item []: "]
    for i, (name, items, points) in enumerate(tiers, 1):
        out += [f"    item [{i}]:",
                f'        class = "{"TextTier" if points else "IntervalTier"}" ',
                f'        name = "{name}" ', "        xmin = 0 ", f"        xmax = {xmax} "]
        if points:
            out.append(f"        points: size = {len(items)} ")
            for j, (t, mark) in enumerate(items, 1):
                out += [f"        points [{j}]:", f"            number = {t} ",
                        f'            mark = "{mark}" ']
        else:
            out.append(f"        intervals: size = {len(items)} ")
            for j, (s, a, b) in enumerate(items, 1):
                out += [f"        intervals [{j}]:", f"            xmin = {a} ",
                        f"            xmax = {b} ", f'            text = "{s}" ']
    return "\n".join(out) + "\n"


def textgrid_short(tiers, xmax):
    out = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "", "0", str(xmax),
           "<exists>", str(len(tiers))]
    for name, items, points in tiers:
        out += ['"TextTier"' if points else '"IntervalTier"', f'"{name}"', "0", str(xmax),
                str(len(items))]
        for it in items:
            if points:
                out += [str(it[0]), f'"{it[1]}"']
            else:
                out += [str(it[1]), str(it[2]), f'"{it[0]}"']
    return "\n".join(out) + "\n"
