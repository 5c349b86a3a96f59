// The preview page: joins a session as a consumer, draws its frames as a
// face and a plot, and streams a microphone, a WAV file or the daemon's own
// speech into it.  Its state is window.visemedPreview (for tests and for
// pages that embed it).

import { ArrivalClock, PlaybackBuffer, VisemedClient } from "./visemed.js";
import { createFace, shapeOf } from "./face.js";
import { createPlot } from "./plot.js";
import { createSpeechPlayer, startMicrophone, streamWav } from "./audio.js";

const $ = (id) => document.getElementById(id);
const state = {
  frames: 0, // frames received since the page joined
  last: null, // the last frame received
  names: [], // the names of its weights (ready.names)
  output: null,
  session: null,
  connected: false,
  shown: null, // the frame drawn now (interpolated at the media clock)
  shape: null, // its mouth: jaw, closure, round, spread, opening
  gaps: 0,
  fps: 0,
  delay_ms: null,
  speak: "unknown", // "unknown", "yes" or "no": does the daemon have speak?
  errors: [],
};
window.visemedPreview = state;

const params = new URLSearchParams(location.search);
const face = createFace($("face"));
const plot = createPlot($("plot"), $("legend"));
const buffer = new PlaybackBuffer();
const arrival = new ArrivalClock();
const speech = createSpeechPlayer();
let client = null;
let producing = null; // {clock, stop} of the microphone or a file
let arrivals = []; // performance.now() of recent frames (fps)
let speakPending = false;

function log(text, cls) {
  const li = document.createElement("li");
  li.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  if (cls) li.className = cls;
  $("log").prepend(li);
  while ($("log").children.length > 50) $("log").lastChild.remove();
}

function setStatus(text) {
  $("status").textContent = text;
}

function token() {
  return $("token").value.trim() || undefined;
}

async function refreshSessions() {
  const sel = $("session-list");
  try {
    const t = token();
    const r = await fetch("v1/sessions", { headers: t ? { Authorization: `Bearer ${t}` } : {} });
    if (!r.ok) throw new Error(`${r.status} ${(await r.text()).trim()}`);
    const { sessions } = await r.json();
    sel.replaceChildren();
    if (!sessions.length) sel.append(new Option("(no live session)", ""));
    for (const s of sessions) {
      const label = `${s.id} \u2014 ${s.clients} connected${s.started ? "" : ", not started"}${s.recognising ? ", recognising" : ""}`;
      sel.append(new Option(label, s.id));
    }
  } catch (e) {
    sel.replaceChildren(new Option("(could not list sessions)", ""));
    log(`listing sessions: ${e.message}`, "error");
  }
}

function setProducing(enabled) {
  for (const id of ["mic", "wav", "speak-text", "speak-button"]) $(id).disabled = !enabled;
}

function leave() {
  if (producing) producing.stop();
  producing = null;
  $("mic").setAttribute("aria-pressed", "false");
  if (client) client.close();
  client = null;
  state.connected = false;
  setProducing(false);
  $("leave").disabled = true;
  setStatus("not connected");
}

function join(id) {
  leave();
  const output = $("output").value || undefined;
  let c;
  try {
    c = new VisemedClient(location.href, { session: id, token: token(), output });
  } catch (e) {
    log(e.message, "error");
    return;
  }
  client = c;
  state.session = id;
  state.frames = 0;
  state.last = null;
  state.gaps = 0;
  history.replaceState(null, "", `?session=${encodeURIComponent(id)}${output ? `&output=${output}` : ""}`);
  setStatus(`connecting to ${id}\u2026`);
  c.on("open", ({ reconnected }) => {
    state.connected = true;
    setProducing(true);
    $("leave").disabled = false;
    setStatus(`joined ${id}: waiting for it to start`);
    if (reconnected) log("reconnected");
  });
  c.on("close", ({ code, willReconnect }) => {
    state.connected = false;
    setProducing(false);
    if (producing) {
      producing.stop();
      producing = null;
      $("mic").setAttribute("aria-pressed", "false");
    }
    setStatus(willReconnect ? `connection lost (${code}): reconnecting\u2026` : `closed (${code})`);
  });
  c.on("ready", (r) => {
    state.names = r.names;
    state.output = r.output || "visemes";
    buffer.clear();
    buffer.interpolate = state.output !== "rhubarb";
    arrival.reset();
    speech.reset(r);
    plot.setNames(r.names);
    $("st-output").textContent = state.output;
    setStatus(`${id}: playing (${r.fps} fps, lookahead ${r.lookahead_ms} ms${r.phonemes ? ", recognising" : ""})`);
  });
  c.on("frame", (f) => {
    const now = performance.now();
    state.frames++;
    state.last = f;
    state.gaps = c.gaps;
    buffer.push(f);
    plot.push(f);
    arrivals.push(now);
    const late = arrival.observe(f, now / 1000);
    const clock = mediaClock(false);
    state.delay_ms = clock === null ? null : (clock - f.t) * 1000;
    if (state.delay_ms === null) state.delay_ms = late * 1000;
  });
  c.on("ended", (e) => {
    setStatus(`${id}: ended (${e.reason}, ${e.frames} frames): waiting for the next start`);
    if (producing && e.reason !== "restart") {
      producing = null;
      $("mic").setAttribute("aria-pressed", "false");
    }
  });
  c.on("audio", (data) => speech.push(data));
  c.on("error", (e) => {
    state.errors.push(e);
    if (e.code === "unknown_type" && speakPending) {
      speakPending = false;
      state.speak = "no";
      $("speak-form").hidden = true;
      $("speak-note").hidden = false;
      return;
    }
    log(`${e.code}: ${e.message}`, "error");
  });
  c.connect().catch((e) => {
    setStatus(`could not connect to ${id}`);
    log(e.message, "error");
  });
}

// The media time of what is heard now: the local audio's clock when this
// page plays it, else (raw) null.
function mediaClock(orArrival = true) {
  if (producing && producing.clock) return producing.clock();
  const s = speech.playing ? speech.clock() : null;
  if (s !== null) return s;
  return orArrival ? arrival.now(performance.now() / 1000) : null;
}

function frameLoop() {
  const now = performance.now();
  while (arrivals.length && arrivals[0] < now - 1000) arrivals.shift();
  state.fps = arrivals.length;
  if (buffer.length) {
    const f = buffer.at(mediaClock());
    state.shown = f;
    state.shape = shapeOf(state.names, f.w);
    face.draw(state.shape);
    plot.draw(f.t);
  } else plot.draw();
  $("st-frames").textContent = state.frames;
  $("st-fps").textContent = state.fps;
  $("st-gaps").textContent = state.gaps;
  const local = producing && producing.clock || speech.playing;
  $("st-delay-label").textContent = local ? "delay behind the audio" : "late against the earliest frame";
  $("st-delay").textContent = state.delay_ms === null ? "\u2013" : `${state.delay_ms.toFixed(0)} ms`;
  requestAnimationFrame(frameLoop);
}

$("join-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const id = $("session-id").value.trim() || $("session-list").value;
  if (!id) {
    log("type a session id or choose a live session", "error");
    $("session-id").focus();
    return;
  }
  join(id);
});
$("session-list").addEventListener("change", () => {
  if ($("session-list").value) $("session-id").value = $("session-list").value;
});
$("refresh").addEventListener("click", refreshSessions);
$("leave").addEventListener("click", leave);

$("mic").addEventListener("click", async () => {
  if (!client) return;
  if (producing) {
    producing.stop();
    producing = null;
    $("mic").setAttribute("aria-pressed", "false");
    return;
  }
  try {
    producing = await startMicrophone(client);
    $("mic").setAttribute("aria-pressed", "true");
  } catch (e) {
    log(`microphone: ${e.message}`, "error");
  }
});

$("wav").addEventListener("change", async () => {
  const file = $("wav").files[0];
  if (!file || !client) return;
  if (producing) producing.stop();
  $("mic").setAttribute("aria-pressed", "false");
  try {
    producing = await streamWav(client, file, { onEnd: () => log(`${file.name}: sent`) });
    log(`streaming ${file.name}`);
  } catch (e) {
    producing = null;
    log(`${file.name}: ${e.message}`, "error");
  }
});

$("speak-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const text = $("speak-text").value.trim();
  if (!text || !client) return;
  if (producing) {
    producing.stop();
    producing = null;
  }
  try {
    speakPending = true;
    client.speak(text);
    // no unknown_type before the daemon's answer to it: it speaks
    const off = client.on("ready", () => {
      off();
      if (speakPending) state.speak = "yes";
      speakPending = false;
    });
  } catch (e) {
    log(`speak: ${e.message}`, "error");
  }
});

// /?session=ID&output=NAME&access_token=T joins at once
if (params.get("output")) $("output").value = params.get("output");
if (params.get("access_token")) $("token").value = params.get("access_token");
refreshSessions();
requestAnimationFrame(frameLoop);
if (params.get("session")) {
  $("session-id").value = params.get("session");
  join(params.get("session"));
}
