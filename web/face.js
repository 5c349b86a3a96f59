// The preview's face: a 2D mouth in SVG whose jaw, lip closure, rounding
// and spread follow the weights of any output set (docs/OUTPUTS.md).

const SVG = "http://www.w3.org/2000/svg";

// For each set's target: its share of [jaw, closure, round, spread].
const T = (jaw, closure = 0, round = 0, spread = 0) => [jaw, closure, round, spread];
const MAPS = {
  visemes: {
    sil: T(0), AHH: T(1), EHH: T(0.6, 0, 0, 0.6), IEE: T(0.3, 0, 0, 1), OHH: T(0.7, 0, 0.7),
    UUU: T(0.3, 0, 1), W: T(0.2, 0, 1), MBP: T(0, 1), FV: T(0.1, 0.5), TH: T(0.3, 0, 0, 0.2),
    TD: T(0.25, 0, 0, 0.2), SZ: T(0.15, 0, 0, 0.5), SHCH: T(0.25, 0, 0.6), GK: T(0.4),
    L: T(0.35), R: T(0.3, 0, 0.4),
  },
  oculus: {
    viseme_sil: T(0), viseme_PP: T(0, 1), viseme_FF: T(0.1, 0.5), viseme_TH: T(0.3, 0, 0, 0.2),
    viseme_DD: T(0.25, 0, 0, 0.2), viseme_kk: T(0.4), viseme_CH: T(0.25, 0, 0.6),
    viseme_SS: T(0.15, 0, 0, 0.5), viseme_nn: T(0.3), viseme_RR: T(0.3, 0, 0.4), viseme_aa: T(1),
    viseme_E: T(0.6, 0, 0, 0.6), viseme_I: T(0.3, 0, 0, 1), viseme_O: T(0.7, 0, 0.7),
    viseme_U: T(0.3, 0, 1),
  },
  arkit: {
    jawOpen: T(1), mouthClose: T(0, 1), mouthFunnel: T(0, 0, 0.6), mouthPucker: T(0, 0, 1),
    mouthSmileLeft: T(0, 0, 0, 0.5), mouthSmileRight: T(0, 0, 0, 0.5),
    mouthStretchLeft: T(0, 0, 0, 0.5), mouthStretchRight: T(0, 0, 0, 0.5),
    mouthRollLower: T(0, 0.5), mouthPressLeft: T(0, 0.5), mouthPressRight: T(0, 0.5),
  },
  vrm: { aa: T(1), ih: T(0.3, 0, 0, 1), ou: T(0.3, 0, 1), ee: T(0.6, 0, 0, 0.6), oh: T(0.7, 0, 0.7) },
  vrm0: { A: T(1), I: T(0.3, 0, 0, 1), U: T(0.3, 0, 1), E: T(0.6, 0, 0, 0.6), O: T(0.7, 0, 0.7) },
  rhubarb: {
    A: T(0, 1), B: T(0.2, 0, 0, 0.5), C: T(0.5, 0, 0, 0.4), D: T(1), E: T(0.6, 0, 0.6),
    F: T(0.25, 0, 1), G: T(0.1, 0.5), H: T(0.4), X: T(0),
  },
};
// every name known, whichever set it came from (a set of one's own may mix them)
const ANY = Object.assign({}, ...Object.values(MAPS));

const clamp = (x) => Math.max(0, Math.min(1, x));

/** {jaw, closure, round, spread, opening} in [0, 1] from a frame's weights. */
export function shapeOf(names, w) {
  let jaw = 0;
  let closure = 0;
  let round = 0;
  let spread = 0;
  for (let i = 0; i < names.length && i < w.length; i++) {
    const x = w[i];
    if (names[i] === "ParamMouthOpenY") jaw += x;
    else if (names[i] === "ParamMouthForm") {
      if (x > 0) spread += x;
      else round -= x;
    } else {
      const m = ANY[names[i]];
      if (!m) continue;
      jaw += x * m[0];
      closure += x * m[1];
      round += x * m[2];
      spread += x * m[3];
    }
  }
  jaw = clamp(jaw);
  closure = clamp(closure);
  round = clamp(round);
  spread = clamp(spread);
  return { jaw, closure, round, spread, opening: jaw * (1 - closure) };
}

function el(name, attrs, parent) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

/** Draws a face into `container`; returns {draw(shape)}. */
export function createFace(container) {
  const svg = el("svg", {
    viewBox: "0 0 200 220",
    role: "img",
    "aria-label": "the mouth of the session's frames",
  });
  el("ellipse", { cx: 100, cy: 105, rx: 80, ry: 95, class: "skin" }, svg);
  for (const x of [70, 130]) {
    el("ellipse", { cx: x, cy: 80, rx: 11, ry: 7, class: "eye" }, svg);
    el("circle", { cx: x, cy: 80, r: 4, class: "pupil" }, svg);
  }
  el("path", { d: "M100 95 L94 125 L104 125", class: "nose" }, svg);
  const chin = el("path", { class: "chin" }, svg);
  const lips = el("path", { class: "lips" }, svg);
  const inner = el("path", { class: "inner", id: "face-opening" }, svg);
  const teeth = el("rect", { class: "teeth", height: 4, rx: 1 }, svg);
  container.replaceChildren(svg);

  function draw(s) {
    const half = 28 * (1 + 0.35 * s.spread - 0.4 * s.round); // half the mouth's width
    const open = 1 + 34 * s.opening; // the opening's height
    const lip = 5 + 3 * s.round; // lips thicken as they round
    const cx = 100;
    const cy = 160 + 6 * s.jaw;
    const top = cy - open * 0.35;
    const bottom = cy + open * 0.65;
    const iw = half * (0.92 - 0.25 * s.round);
    inner.setAttribute(
      "d",
      `M${cx - iw} ${cy} Q${cx} ${top - open * 0.3} ${cx + iw} ${cy} Q${cx} ${bottom + open * 0.3} ${cx - iw} ${cy}Z`,
    );
    lips.setAttribute(
      "d",
      `M${cx - half - lip} ${cy} Q${cx} ${top - open * 0.3 - 2 * lip} ${cx + half + lip} ${cy} ` +
        `Q${cx} ${bottom + open * 0.3 + 2 * lip} ${cx - half - lip} ${cy}Z`,
    );
    teeth.setAttribute("x", cx - iw * 0.6);
    teeth.setAttribute("width", iw * 1.2);
    teeth.setAttribute("y", top - open * 0.05);
    teeth.style.display = open > 6 ? "" : "none";
    chin.setAttribute("d", `M70 ${200 + 8 * s.jaw} Q100 ${212 + 10 * s.jaw} 130 ${200 + 8 * s.jaw}`);
    svg.dataset.opening = open.toFixed(3);
    svg.dataset.width = (2 * half).toFixed(3);
  }
  draw({ jaw: 0, closure: 0, round: 0, spread: 0, opening: 0 });
  return { svg, draw };
}
