// The preview's plot: the frames' weights, f0 and intensity over the last
// seconds, scrolling, on a canvas.

const COLOURS = [
  "#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#bfef45",
  "#fabed4", "#469990", "#dcbeff", "#9a6324", "#fffac8", "#800000", "#aaffc3", "#808000",
  "#ffd8b1", "#000075", "#a9a9a9",
];

export function colour(i) {
  return COLOURS[i % COLOURS.length];
}

export function createPlot(canvas, legend, { seconds = 6 } = {}) {
  const ctx = canvas.getContext("2d");
  let names = [];
  let frames = [];

  function setNames(n) {
    names = n.slice();
    frames = [];
    legend.replaceChildren(
      ...names.map((name, i) => {
        const li = document.createElement("li");
        const sw = document.createElement("span");
        sw.className = "swatch";
        sw.style.background = colour(i);
        li.append(sw, name);
        return li;
      }),
    );
  }

  function push(frame) {
    if (frames.length && frame.t < frames[frames.length - 1].t) frames = []; // a new utterance
    frames.push(frame);
    let drop = 0;
    while (drop < frames.length && frames[drop].t < frame.t - seconds) drop++;
    if (drop) frames.splice(0, drop);
  }

  function draw(now) {
    const dpr = globalThis.devicePixelRatio || 1;
    const w = canvas.clientWidth;
    const h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr);
      canvas.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const wh = h * 0.62; // the weights' lane
    const fh = h * 0.19; // f0's
    const ih = h - wh - fh; // intensity's
    ctx.strokeStyle = "rgba(128,128,128,0.35)";
    ctx.lineWidth = 1;
    for (const y of [wh, wh + fh]) {
      ctx.beginPath();
      ctx.moveTo(0, y + 0.5);
      ctx.lineTo(w, y + 0.5);
      ctx.stroke();
    }
    ctx.fillStyle = "rgba(128,128,128,0.9)";
    ctx.font = "11px sans-serif";
    ctx.fillText("weights", 4, 12);
    ctx.fillText("f0 (60-400 Hz)", 4, wh + 12);
    ctx.fillText("intensity (20-90 dB)", 4, wh + fh + 12);
    if (frames.length < 2) return;
    const end = now ?? frames[frames.length - 1].t;
    const x = (t) => w - ((end - t) / seconds) * w;
    const line = (value, colourOf) => {
      ctx.beginPath();
      let pen = false;
      for (const f of frames) {
        const y = value(f);
        if (y === null) {
          pen = false;
          continue;
        }
        if (pen) ctx.lineTo(x(f.t), y);
        else ctx.moveTo(x(f.t), y);
        pen = true;
      }
      ctx.strokeStyle = colourOf;
      ctx.stroke();
    };
    ctx.lineWidth = 1.5;
    let lo = 0;
    let hi = 1;
    for (const f of frames) for (const v of f.w) {
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
    for (let i = 0; i < names.length; i++) {
      line((f) => wh - 2 - ((f.w[i] - lo) / (hi - lo)) * (wh - 18), colour(i));
    }
    line((f) => (f.f0_hz > 0 ? wh + fh - 2 - ((Math.min(400, Math.max(60, f.f0_hz)) - 60) / 340) * (fh - 16) : null), "#ff8c00");
    line(
      (f) => (f.intensity_db > -299 ? h - 2 - ((Math.min(90, Math.max(20, f.intensity_db)) - 20) / 70) * (ih - 16) : null),
      "#1e90ff",
    );
  }

  return { setNames, push, draw };
}
