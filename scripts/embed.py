"""Writes a C file defining `const char NAME[]` with the bytes of a file:
python3 embed.py NAME INPUT OUTPUT (used by meson for the default model)."""
import sys

name, src, dst = sys.argv[1:4]
data = open(src, "rb").read()
with open(dst, "w") as out:
    out.write(f"/* generated from {src.split('/')[-1]} by scripts/embed.py */\n")
    out.write(f"const char {name}[] = {{\n")
    for i in range(0, len(data), 16):
        out.write("\t" + " ".join(f"0x{b:02x}," for b in data[i:i + 16]) + "\n")
    out.write("\t0x00\n};\n")
