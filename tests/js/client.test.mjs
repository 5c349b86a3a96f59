// clients/js/visemed.js against the real daemon on loopback (node --test):
// frames in order and equal to `visemed render` of the same speech, the
// playback buffer, and reconnection across a daemon restart; VisemedMux
// (/v1/mux): sessions on one connection equal their own render in JSON
// and binary frames, errors stay in their session, sendAudio paces 20 s of
// audio given at once, leave and join again, reconnection that joins the
// sessions again, speech audio of speak over a binary mux connection.  VISEMED is the program (tests/meson.build sets it).
import { test, after } from "node:test";
import assert from "node:assert/strict";
import { spawn, execFileSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import http from "node:http";

import {
  PlaybackBuffer,
  VisemedClient,
  VisemedError,
  VisemedMux,
  decodeBinaryFrames,
  decodeWav,
  muxUrl,
  sessionUrl,
} from "../../clients/js/visemed.js";
import { NodeWebSocket } from "./ws.mjs";

const VISEMED = process.env.VISEMED;
const WS = globalThis.WebSocket || NodeWebSocket;
const TMP = fs.mkdtempSync(path.join(os.tmpdir(), "visemed-js-test-"));
const daemons = new Set();
after(() => {
  for (const d of daemons) d.proc.kill("SIGKILL");
  fs.rmSync(TMP, { recursive: true, force: true });
});

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function get(port, p) {
  return new Promise((resolve, reject) => {
    http
      .get({ host: "127.0.0.1", port, path: p }, (res) => {
        let body = "";
        res.setEncoding("utf8");
        res.on("data", (d) => (body += d));
        res.on("end", () => resolve({ status: res.statusCode, headers: res.headers, body }));
      })
      .on("error", reject);
  });
}

function writeConfig(config) {
  const file = path.join(fs.mkdtempSync(path.join(TMP, "config-")), "visemed.json");
  fs.writeFileSync(file, JSON.stringify(config));
  return file;
}

async function startDaemon(port = 0, args = []) {
  const dir = fs.mkdtempSync(path.join(TMP, "daemon-"));
  const portFile = path.join(dir, "port");
  const err = fs.openSync(path.join(dir, "stderr"), "w");
  const proc = spawn(VISEMED, ["serve", "--port", String(port), "--port-file", portFile, ...args], {
    stdio: ["ignore", "ignore", err],
  });
  const d = { proc, dir, port: 0 };
  daemons.add(d);
  proc.on("exit", () => daemons.delete(d));
  for (let i = 0; i < 1000 && !d.port; i++) {
    await sleep(20);
    try {
      d.port = Number(fs.readFileSync(portFile, "utf8").trim()) || 0;
    } catch {}
  }
  assert.ok(d.port, `no port file: ${fs.readFileSync(path.join(dir, "stderr"), "utf8")}`);
  for (let i = 0; ; i++) {
    try {
      const m = await get(d.port, "/metrics");
      if (/^visemed_ticks_total [1-9]/m.test(m.body)) break; // the pacing clock runs
    } catch {}
    assert.ok(i < 1000, "the daemon never answered");
    await sleep(20);
  }
  return d;
}

function stopDaemon(d) {
  return new Promise((resolve) => {
    d.proc.on("exit", resolve);
    d.proc.kill("SIGTERM");
  });
}

async function metric(d, name) {
  const m = await get(d.port, "/metrics");
  const line = m.body.split("\n").find((l) => l.startsWith(name + " "));
  return line ? Number(line.split(" ")[1]) : 0;
}

function render(wav, jsonl) {
  const out = execFileSync(VISEMED, ["render", wav, jsonl, "--alphabet", "espeak", "--format", "json"], {
    encoding: "utf8",
    maxBuffer: 1 << 26,
  });
  return out.split("\n").filter(Boolean).map((l) => JSON.parse(l)).filter((m) => m.type === "frame");
}

// speech from visemed say, and what render makes of it
function say(name, text) {
  const dir = path.join(TMP, "say-" + name);
  execFileSync(VISEMED, ["say", text, "-o", dir]);
  const wav = path.join(dir, "speech.wav");
  const jsonl = path.join(dir, "phonemes.jsonl");
  const items = fs.readFileSync(jsonl, "utf8").split("\n").filter(Boolean).map((l) => JSON.parse(l));
  const bytes = fs.readFileSync(wav);
  return { wav: decodeWav(bytes), bytes, items, frames: render(wav, jsonl), path: wav, jsonl };
}
const speech = say("bob", "Bob may pop the bubble, mum bought a map.");

function pcm16(samples) {
  const out = new Int16Array(samples.length);
  for (let i = 0; i < samples.length; i++) out[i] = Math.max(-32768, Math.min(32767, Math.round(samples[i] * 32768)));
  return out;
}

function waitFor(client, name, pred = () => true, ms = 30000) {
  return new Promise((resolve, reject) => {
    const t = setTimeout(() => reject(new Error(`no ${name} in ${ms} ms`)), ms);
    const off = client.on(name, (v) => {
      if (!pred(v)) return;
      clearTimeout(t);
      off();
      resolve(v);
    });
  });
}

// One utterance of the speech by `producer`: phonemes, then the audio in 20 ms chunks, then end.
async function speak(producer) {
  const ready = await producer.start({ sample_rate: speech.wav.sampleRate, encoding: "s16le" });
  producer.sendPhonemes(speech.items, "espeak");
  const pcm = pcm16(speech.wav.samples);
  const chunk = Math.round(speech.wav.sampleRate / 50);
  for (let i = 0; i < pcm.length; i += chunk) producer.sendAudio(pcm.subarray(i, i + chunk));
  producer.end();
  return ready;
}

test("sessionUrl builds the session's address", () => {
  assert.equal(sessionUrl("http://127.0.0.1:7681/?session=x", "a-b.c_1"), "ws://127.0.0.1:7681/v1/sessions/a-b.c_1");
  assert.equal(
    sessionUrl("wss://h:1", "s", { token: "t 1", output: "arkit" }),
    "wss://h:1/v1/sessions/s?output=arkit&access_token=t+1",
  );
  assert.throws(() => sessionUrl("ws://h", "bad/id"), RangeError);
  assert.throws(() => sessionUrl("ftp://h", "s"), RangeError);
});

test("PlaybackBuffer interpolates between frames and holds the ends", () => {
  const b = new PlaybackBuffer({ capacity: 3 });
  assert.equal(b.at(0), null);
  const f = (seq, w, f0 = 100, db = 60) => ({ type: "frame", seq, t: seq / 60, w, f0_hz: f0, intensity_db: db });
  b.push(f(0, [0, 1]));
  b.push(f(1, [1, 0], 200, 70));
  const mid = b.at(0.5 / 60);
  assert.deepEqual(mid.w, [0.5, 0.5]);
  assert.equal(mid.f0_hz, 150);
  assert.equal(mid.intensity_db, 65);
  assert.equal(mid.seq, 0);
  assert.deepEqual(b.at(-1).w, [0, 1]);
  assert.deepEqual(b.at(10).w, [1, 0]);
  b.push(f(3, [0, 0]));
  b.push(f(2, [2, 2])); // out of order: in place
  assert.deepEqual(b.frames.map((x) => x.seq), [1, 2, 3]); // capacity 3: the oldest went
  b.interpolate = false;
  assert.deepEqual(b.at(2.9 / 60).w, [2, 2]);
  const u = b.at(2.5 / 60);
  assert.equal(u.seq, 2);
});

test("frames arrive in order and equal visemed render", async () => {
  const d = await startDaemon();
  const skipped0 = await metric(d, "visemed_frames_skipped_total");
  const base = `ws://127.0.0.1:${d.port}`;
  const producer = new VisemedClient(base, { session: "js-equal", WebSocket: WS, reconnect: false });
  const watcher = new VisemedClient(base, { session: "js-equal", WebSocket: WS, reconnect: false });
  const got = { producer: [], watcher: [] };
  producer.on("frame", (f) => got.producer.push(f));
  watcher.on("frame", (f) => got.watcher.push(f));
  const errors = [];
  producer.on("error", (e) => errors.push(e));
  await producer.connect();
  await watcher.connect();
  const ended = waitFor(watcher, "ended");
  const ready = await speak(producer);
  assert.equal(ready.names.length, 16);
  assert.equal(ready.names[7], "MBP");
  const e = await ended;
  assert.deepEqual(errors, []);
  const skipped = (await metric(d, "visemed_frames_skipped_total")) - skipped0;
  const bySeq = new Map(speech.frames.map((f) => [f.seq, f]));
  for (const [who, frames] of Object.entries(got)) {
    assert.ok(frames.length > 0, `${who}: no frames`);
    for (let i = 1; i < frames.length; i++) assert.ok(frames[i].seq > frames[i - 1].seq, `${who}: seq not rising at ${i}`);
    const missing = speech.frames.length - frames.length;
    assert.ok(missing <= skipped, `${who}: ${missing} of ${speech.frames.length} frames missing, the daemon skipped ${skipped}`);
    for (const f of frames) {
      const want = bySeq.get(f.seq);
      assert.ok(want, `${who}: frame ${f.seq} is not one of render's`);
      assert.ok(Math.abs(f.t - want.t) <= 1e-6);
      assert.equal(f.w.length, want.w.length);
      f.w.forEach((x, i) => assert.ok(Math.abs(x - want.w[i]) <= 1e-6, `${who}: frame ${f.seq} weight ${i}: ${x} != ${want.w[i]}`));
      assert.ok(Math.abs(f.f0_hz - want.f0_hz) <= 1e-6 && Math.abs(f.intensity_db - want.intensity_db) <= 1e-6);
    }
  }
  assert.ok(speech.frames.length - e.frames <= skipped, `ended says ${e.frames} frames of ${speech.frames.length}`);
  console.log(`${got.watcher.length} frames of ${speech.frames.length} equal to render (skipped by the daemon: ${skipped})`);
  producer.close();
  watcher.close();
  await stopDaemon(d);
});

test("a consumer reconnects after the daemon restarts and gets frames again", async () => {
  const d1 = await startDaemon();
  const port = d1.port;
  const base = `ws://127.0.0.1:${port}`;
  const watcher = new VisemedClient(base, { session: "js-again", WebSocket: WS, minDelayMs: 100, maxDelayMs: 400 });
  const events = [];
  for (const name of ["open", "close", "reconnecting"]) watcher.on(name, (v) => events.push([name, v]));
  await watcher.connect();
  const lost = waitFor(watcher, "close");
  await stopDaemon(d1);
  const closed = await lost;
  assert.equal(closed.willReconnect, true);
  const reopened = waitFor(watcher, "open");
  await waitFor(watcher, "reconnecting"); // it tries while nothing listens
  const d2 = await startDaemon(port);
  const again = await reopened;
  assert.equal(again.reconnected, true);
  const producer = new VisemedClient(base, { session: "js-again", WebSocket: WS, reconnect: false });
  await producer.connect();
  const frame = waitFor(watcher, "frame");
  const ended = waitFor(watcher, "ended");
  await speak(producer);
  const f = await frame;
  assert.equal(f.seq, speech.frames[f.seq].seq);
  await ended;
  const attempts = events.filter(([n]) => n === "reconnecting").length;
  console.log(`reconnected after ${attempts} attempts`);
  watcher.close();
  producer.close();
  await stopDaemon(d2);
});

test("the daemon serves the page and this client", async () => {
  const d = await startDaemon();
  const page = await get(d.port, "/");
  assert.equal(page.status, 200);
  assert.match(page.headers["content-type"], /^text\/html/);
  assert.match(page.headers["content-security-policy"], /script-src 'self'/);
  assert.match(page.body, /id="face"/);
  const js = await get(d.port, "/visemed.js");
  assert.match(js.headers["content-type"], /^text\/javascript/);
  assert.equal(js.body, fs.readFileSync(new URL("../../clients/js/visemed.js", import.meta.url), "utf8"));
  for (const p of ["/preview.js", "/face.js", "/plot.js", "/audio.js", "/mic-worklet.js"]) {
    const r = await get(d.port, p);
    assert.equal(r.status, 200, p);
    assert.match(r.headers["content-type"], /^text\/javascript/, p);
  }
  assert.match((await get(d.port, "/preview.css")).headers["content-type"], /^text\/css/);
  assert.equal((await get(d.port, "/nothing.js")).status, 404);
  const watcher = new VisemedClient(`ws://127.0.0.1:${d.port}`, { session: "listed-1", WebSocket: WS, reconnect: false });
  await watcher.connect();
  const list = JSON.parse((await get(d.port, "/v1/sessions")).body);
  assert.deepEqual(list.sessions.map((s) => s.id), ["listed-1"]);
  assert.equal(list.sessions[0].clients, 1);
  assert.equal(list.sessions[0].started, false);
  watcher.close();
  await stopDaemon(d);
});

// ---- VisemedMux (/v1/mux) ----

const fox = say("fox", "The quick brown fox jumps over the lazy dog.");

// Frames equal render's of the same seq: t, weights within tol, f0 and
// intensity within ftol (binary frames carry them as f32).
function assertSameFrames(frames, want, what, { tol = 1e-6, ftol = 1e-6 } = {}) {
  const bySeq = new Map(want.map((f) => [f.seq, f]));
  let worst = 0;
  for (const f of frames) {
    const w = bySeq.get(f.seq);
    assert.ok(w, `${what}: frame ${f.seq} is not one of render's ${want.length}`);
    assert.equal(f.type, "frame");
    assert.ok(Math.abs(f.t - w.t) <= 1e-6, `${what}: frame ${f.seq} t ${f.t} != ${w.t}`);
    assert.equal(f.w.length, w.w.length);
    f.w.forEach((x, i) => {
      worst = Math.max(worst, Math.abs(x - w.w[i]));
      assert.ok(Math.abs(x - w.w[i]) <= tol, `${what}: frame ${f.seq} weight ${i}: ${x} != ${w.w[i]}`);
    });
    assert.ok(Math.abs(f.f0_hz - w.f0_hz) <= ftol && Math.abs(f.intensity_db - w.intensity_db) <= ftol, `${what}: frame ${f.seq} f0/intensity`);
  }
  return worst;
}

// One utterance of sp on a MuxSession: start, phonemes, the audio at once, end; resolves with [ready, ended].
async function voice(s, sp, pacing) {
  const ended = waitFor(s, "ended", () => true, 60000);
  const ready = await s.start({ sample_rate: sp.wav.sampleRate, encoding: "s16le", pacing });
  s.sendPhonemes(sp.items, "espeak");
  await s.sendAudio(pcm16(sp.wav.samples));
  s.end();
  return [ready, await ended];
}

test("muxUrl and decodeBinaryFrames (the example of docs/PROTOCOL.md)", () => {
  assert.equal(muxUrl("http://h:1/page"), "ws://h:1/v1/mux");
  assert.equal(muxUrl("wss://h:1", { binary: true, token: "t" }), "wss://h:1/v1/mux?frames=binary&access_token=t");
  const hex = "46010100 00001000 07000000 0000f142 00808242 0300 0080 ffff ffbf".replace(/ /g, "");
  const bytes = new Uint8Array(hex.match(/../g).map((x) => parseInt(x, 16)));
  const [r] = decodeBinaryFrames(bytes);
  assert.deepEqual([r.sid, r.seq, r.f0_hz, r.intensity_db], [1048576, 7, 120.5, 65.25]);
  assert.deepEqual(r.q.map((q) => Math.round((-1 + (q * 2) / 65535) * 1e4) / 1e4), [0, 1, 0.5]);
  assert.throws(() => decodeBinaryFrames(bytes.subarray(0, bytes.length - 1)), RangeError);
  assert.throws(() => decodeBinaryFrames(new Uint8Array([0x46, 2, 0, 0])), RangeError);
});

test("VisemedMux: sessions on one connection equal their own render, JSON and binary frames", async () => {
  const d = await startDaemon();
  const plan = [
    ["mx-bob", speech, "asap"],
    ["mx-fox", fox, "realtime"],
    ["mx-bob2", speech, "realtime"],
  ];
  for (const binary of [false, true]) {
    const mux = new VisemedMux(`ws://127.0.0.1:${d.port}`, { binary, WebSocket: WS, reconnect: false });
    const connErrors = [];
    mux.on("error", (e) => connErrors.push(e));
    await mux.connect();
    const got = {};
    const handles = [];
    for (const [id] of plan) {
      got[id] = { frames: [], errors: [] };
      const h = await mux.join(id, { on: { frame: (f) => got[id].frames.push(f), error: (e) => got[id].errors.push(e) } });
      assert.equal(h.sid, h.joined.sid);
      assert.equal(mux.sessions.get(id), h);
      handles.push(h);
    }
    assert.equal(new Set(handles.map((h) => h.sid)).size, plan.length);
    const done = await Promise.all(handles.map((h, i) => voice(h, plan[i][1], plan[i][2])));
    const skipped = await metric(d, "visemed_frames_skipped_total");
    const late = await metric(d, "visemed_ticks_late_total");
    plan.forEach(([id, sp, pacing], i) => {
      const [ready, ended] = done[i];
      const { frames, errors } = got[id];
      const what = `${id} (${pacing}, ${binary ? "binary" : "json"})`;
      assert.deepEqual(errors, [], what);
      assert.equal(ready.sid, handles[i].sid);
      assert.equal(ended.reason, "end");
      assert.ok(frames.every((f) => f.session === id), what);
      if (binary) assert.equal(ready.frames, "binary");
      const worst = assertSameFrames(frames, sp.frames, what, binary ? { tol: 1.6e-5, ftol: 1e-3 } : {});
      for (let k = 1; k < frames.length; k++) assert.ok(frames[k].seq > frames[k - 1].seq, `${what}: seq not rising`);
      if (pacing === "asap") assert.deepEqual(frames.map((f) => f.seq), sp.frames.map((f) => f.seq), what);
      else assert.ok(frames.length >= sp.frames.length - skipped - late - 2, `${what}: ${frames.length} of ${sp.frames.length}`);
      console.log(`${what}: ${frames.length} of ${sp.frames.length} frames equal to render${binary ? `, largest weight difference ${worst.toExponential(2)}` : ""}`);
    });
    assert.deepEqual(connErrors, []);
    mux.close();
  }
  await stopDaemon(d);
});

test("VisemedMux: a session's errors reach its own handle only", async () => {
  const d = await startDaemon();
  const mux = new VisemedMux(`ws://127.0.0.1:${d.port}`, { WebSocket: WS, reconnect: false });
  const connErrors = [];
  mux.on("error", (e) => connErrors.push(e));
  await mux.connect();
  const goodErrors = [];
  const badErrors = [];
  const frames = [];
  const good = await mux.join("good", { on: { error: (e) => goodErrors.push(e), frame: (f) => frames.push(f) } });
  const bad = await mux.join("bad", { on: { error: (e) => badErrors.push(e) } });
  await assert.rejects(bad.start({ sample_rate: -5 }), (e) => e instanceof VisemedError && e.code === badErrors[0].code);
  await bad.start({ sample_rate: 16000, pacing: "asap" });
  bad.sendPhonemes([{ p: "a", start: 5, end: 1 }], "espeak");
  await bad.sendAudio(new Uint8Array([1, 2, 3]));
  mux.send({ type: "end", session: "never-joined" });
  const [, ended] = await voice(good, speech, "asap");
  const badEnded = waitFor(bad, "ended");
  bad.end();
  await badEnded;
  const codes = badErrors.map((e) => e.code);
  assert.ok(codes.includes("bad_time") && codes.includes("odd_length"), codes.join());
  assert.ok(badErrors.every((e) => e.session === "bad"));
  assert.deepEqual(goodErrors, []);
  assert.deepEqual(connErrors.map((e) => e.session), ["never-joined"]);
  assertSameFrames(frames, speech.frames, "good");
  assert.equal(frames.length, speech.frames.length);
  assert.equal(ended.frames, speech.frames.length);
  console.log(`bad's errors: ${codes.join(", ")}; the connection's: ${connErrors.map((e) => e.code).join(", ")}`);
  mux.close();
  await stopDaemon(d);
});

function writeWav(file, rate, pcm) {
  const data = Buffer.from(pcm.buffer, pcm.byteOffset, pcm.byteLength);
  const h = Buffer.alloc(44);
  h.write("RIFF", 0);
  h.writeUInt32LE(36 + data.length, 4);
  h.write("WAVEfmt ", 8);
  h.writeUInt32LE(16, 16);
  h.writeUInt16LE(1, 20); // PCM
  h.writeUInt16LE(1, 22); // mono
  h.writeUInt32LE(rate, 24);
  h.writeUInt32LE(rate * 2, 28);
  h.writeUInt16LE(2, 32);
  h.writeUInt16LE(16, 34);
  h.write("data", 36);
  h.writeUInt32LE(data.length, 40);
  fs.writeFileSync(file, Buffer.concat([h, data]));
}

test("VisemedMux: 20 s of audio given to sendAudio at once arrives whole, paced by the frames", async () => {
  // the fox's speech, then silence, to 20 s; and render of that file
  const rate = fox.wav.sampleRate;
  const pcm = new Int16Array(20 * rate);
  pcm.set(pcm16(fox.wav.samples).subarray(0, pcm.length));
  const wav = path.join(TMP, "paced-20s.wav");
  writeWav(wav, rate, pcm);
  const want = render(wav, fox.jsonl);
  const d = await startDaemon();
  const mux = new VisemedMux(`ws://127.0.0.1:${d.port}`, { WebSocket: WS, reconnect: false });
  await mux.connect();
  const pacedErrors = [];
  const floodErrors = [];
  const frames = [];
  let ahead = 0;
  const paced = await mux.join("paced", { on: { error: (e) => pacedErrors.push(e) } });
  paced.on("frame", (f) => {
    frames.push(f);
    ahead = Math.max(ahead, paced.sent / rate - f.t);
  });
  // the same audio unpaced on another session of the connection: refused beyond 10 s
  const flood = await mux.join("flood", { on: { error: (e) => floodErrors.push(e) } });
  flood.audioWindowMs = null;
  await flood.start({ sample_rate: rate, pacing: "realtime" });
  await flood.sendAudio(pcm);
  await paced.start({ sample_rate: rate, pacing: "realtime" });
  paced.sendPhonemes(fox.items, "espeak");
  const t0 = performance.now();
  await paced.sendAudio(pcm);
  const sentS = (performance.now() - t0) / 1000;
  const ended = waitFor(paced, "ended", () => true, 60000);
  const floodEnded = waitFor(flood, "ended", () => true, 60000);
  paced.end();
  flood.end();
  const e = await ended;
  await floodEnded;
  assert.deepEqual(pacedErrors, []);
  assert.equal(e.reason, "end");
  assert.ok(Math.abs(e.duration_s - 20) < 1e-6, `ended after ${e.duration_s} s`);
  assert.deepEqual(floodErrors.map((x) => x.code), ["too_early"]);
  assert.ok(ahead <= 9 + 1e-6, `audio went ${ahead} s ahead of a frame`);
  const refused = await metric(d, "visemed_audio_refused_samples_total");
  assert.ok(refused > 0 && refused <= 10 * rate, `refused ${refused}`);
  const skipped = await metric(d, "visemed_frames_skipped_total");
  const late = await metric(d, "visemed_ticks_late_total");
  assertSameFrames(frames, want, "paced");
  assert.ok(frames.length >= want.length - skipped - late - 2, `${frames.length} of ${want.length}`);
  console.log(`paced: 20 s sent in ${sentS.toFixed(1)} s, at most ${ahead.toFixed(2)} s ahead of a frame, ${frames.length} of ${want.length} frames equal to render; unpaced: ${refused} samples refused`);
  mux.close();
  await stopDaemon(d);
});

test("VisemedMux: leave, and join again", async () => {
  const d = await startDaemon();
  const mux = new VisemedMux(`ws://127.0.0.1:${d.port}`, { binary: true, WebSocket: WS, reconnect: false });
  await mux.connect();
  const lefts = [];
  const h = await mux.join("again", { on: { left: (m) => lefts.push(m) } });
  await assert.rejects(mux.join("again"), /already on this connection/);
  await assert.rejects(mux.join("no/slash"), RangeError);
  const first = h.sid;
  const left = await h.leave();
  assert.equal(left.type, "left");
  assert.ok(h.left);
  assert.deepEqual(lefts, [left]);
  assert.ok(!mux.sessions.has("again"));
  assert.throws(() => h.end(), /no longer on this connection/);
  const frames = [];
  const h2 = await mux.join("again", { on: { frame: (f) => frames.push(f) } });
  assert.notEqual(h2.sid, first);
  const [, ended] = await voice(h2, speech, "asap");
  assertSameFrames(frames, speech.frames, "joined again", { tol: 1.6e-5, ftol: 1e-3 });
  assert.equal(frames.length, speech.frames.length);
  assert.equal(ended.frames, speech.frames.length);
  console.log(`sid ${first} left, joined again as ${h2.sid}: ${frames.length} frames`);
  mux.close();
  await stopDaemon(d);
});

test("VisemedMux: a join the daemon refuses (too_many_clients, a full session) rejects", async () => {
  const d = await startDaemon(0, ["--config", writeConfig({ limits: { max_clients_per_session: 1 } })]);
  const base = `ws://127.0.0.1:${d.port}`;
  const a = new VisemedMux(base, { WebSocket: WS, reconnect: false });
  const b = new VisemedMux(base, { WebSocket: WS, reconnect: false });
  await a.connect();
  await b.connect();
  await a.join("full");
  const lefts = [];
  const errs = [];
  await assert.rejects(b.join("full", { on: { left: (m) => lefts.push(m), error: (m) => errs.push(m) } }), (e) => e instanceof VisemedError && e.code === "too_many_clients" && e.fatal);
  assert.deepEqual(lefts, []);
  assert.ok(!b.sessions.has("full"));
  const frames = [];
  const h = await b.join("other", { on: { frame: (f) => frames.push(f) } });
  await voice(h, speech, "asap");
  assert.equal(frames.length, speech.frames.length);
  a.close();
  b.close();
  await stopDaemon(d);
});

test("VisemedMux: speak's audio reaches its session's audio events, told apart from binary frames", async () => {
  const text = "Hello there, traveller.";
  // espeak-ng carries state from one text to the next: each daemon speaks once
  const d1 = await startDaemon();
  const plain = new VisemedClient(`ws://127.0.0.1:${d1.port}`, { session: "js-solo", WebSocket: WS, reconnect: false });
  const want = [];
  plain.on("audio", (a) => want.push(Buffer.from(a)));
  await plain.connect();
  const plainEnded = waitFor(plain, "ended", () => true, 60000);
  plain.speak(text);
  await plainEnded;
  plain.close();
  await stopDaemon(d1);
  const d2 = await startDaemon();
  const mux = new VisemedMux(`ws://127.0.0.1:${d2.port}`, { binary: true, WebSocket: WS, reconnect: false });
  await mux.connect();
  const audio = [];
  const frames = [];
  const h = await mux.join("js-talks", { on: { audio: (a) => audio.push(Buffer.from(a)), frame: (f) => frames.push(f) } });
  const ended = waitFor(h, "ended", () => true, 60000);
  h.speak(text);
  const e = await ended;
  const got = Buffer.concat(audio);
  assert.ok(got.length > 0);
  assert.ok(got.equals(Buffer.concat(want)), `${got.length} bytes over mux, ${Buffer.concat(want).length} plain`);
  assert.ok(Math.abs(got.length / 2 / h.ready.sample_rate - e.duration_s) < 0.01);
  assert.deepEqual(frames.map((f) => f.seq), frames.map((_, i) => i));
  console.log(`speak over mux: ${got.length} bytes of audio equal to the plain client's, ${frames.length} binary frames`);
  mux.close();
  await stopDaemon(d2);
});

test("VisemedMux reconnects after the daemon restarts and joins its sessions again", async () => {
  const d1 = await startDaemon();
  const port = d1.port;
  const mux = new VisemedMux(`ws://127.0.0.1:${port}`, { WebSocket: WS, minDelayMs: 100, maxDelayMs: 400 });
  await mux.connect();
  const frames = [];
  const joined = [];
  const h = await mux.join("npc-again", { on: { frame: (f) => frames.push(f), joined: (m) => joined.push(m) } });
  const lost = waitFor(mux, "close");
  await stopDaemon(d1);
  assert.equal((await lost).willReconnect, true);
  assert.ok(!h.left, "a session is kept while the connection comes back");
  const reopened = waitFor(mux, "open");
  const rejoined = waitFor(h, "joined");
  await waitFor(mux, "reconnecting");
  const d2 = await startDaemon(port);
  assert.equal((await reopened).reconnected, true);
  await rejoined;
  assert.equal(joined.length, 2);
  await voice(h, speech, "asap");
  assertSameFrames(frames, speech.frames, "after reconnecting");
  assert.equal(frames.length, speech.frames.length);
  mux.close();
  await stopDaemon(d2);
});
