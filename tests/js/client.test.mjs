// clients/js/visemed.js against the real daemon on loopback (node --test):
// frames in order and equal to `visemed render` of the same speech, the
// playback buffer, and reconnection across a daemon restart.  VISEMED is
// the program (tests/meson.build sets it).
import { test, after } from "node:test";
import assert from "node:assert/strict";
import { spawn, execFileSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import http from "node:http";

import { PlaybackBuffer, VisemedClient, decodeWav, sessionUrl } from "../../clients/js/visemed.js";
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

async function startDaemon(port = 0) {
  const dir = fs.mkdtempSync(path.join(TMP, "daemon-"));
  const portFile = path.join(dir, "port");
  const err = fs.openSync(path.join(dir, "stderr"), "w");
  const proc = spawn(VISEMED, ["serve", "--port", String(port), "--port-file", portFile], {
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

// speech from visemed say, and what render makes of it
const speech = (() => {
  const dir = path.join(TMP, "say");
  execFileSync(VISEMED, ["say", "Bob may pop the bubble, mum bought a map.", "-o", dir]);
  const wav = path.join(dir, "speech.wav");
  const jsonl = path.join(dir, "phonemes.jsonl");
  const items = fs.readFileSync(jsonl, "utf8").split("\n").filter(Boolean).map((l) => JSON.parse(l));
  const out = execFileSync(VISEMED, ["render", wav, jsonl, "--alphabet", "espeak", "--format", "json"], {
    encoding: "utf8",
    maxBuffer: 1 << 26,
  });
  const frames = out.split("\n").filter(Boolean).map((l) => JSON.parse(l)).filter((m) => m.type === "frame");
  const bytes = fs.readFileSync(wav);
  return { wav: decodeWav(bytes), bytes, items, frames };
})();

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
