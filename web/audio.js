// The preview's audio: the microphone into a recognising session, a WAV
// file streamed in real time (and played here, in step with the mouth), and
// the speech a daemon with `speak` sends back.  Each gives the page a media
// clock: the media time of what the speakers play now.

import { decodeWav } from "./visemed.js";

let shared = null;
function audioContext() {
  const Ctx = globalThis.AudioContext || globalThis.webkitAudioContext;
  if (!Ctx) throw new Error("this browser has no Web Audio");
  if (!shared) shared = new Ctx();
  if (shared.state === "suspended") shared.resume();
  return shared;
}

const latency = (ctx) => (ctx.outputLatency || 0) + (ctx.baseLatency || 0);

/** Streams the microphone (getUserMedia -> AudioWorklet -> f32le) into a recognising utterance. */
export async function startMicrophone(client) {
  if (!navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    throw new Error("this page cannot use a microphone (it needs http://localhost or https://)");
  }
  const ctx = audioContext();
  const stream = await navigator.mediaDevices.getUserMedia({
    audio: { channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false },
  });
  await ctx.audioWorklet.addModule("mic-worklet.js");
  const source = ctx.createMediaStreamSource(stream);
  const node = new AudioWorkletNode(ctx, "visemed-mic", { numberOfInputs: 1, numberOfOutputs: 0 });
  await client.start({ sample_rate: ctx.sampleRate, encoding: "f32le", phonemes: "recognize" });
  node.port.onmessage = (ev) => {
    if (client.connected) client.sendAudio(ev.data);
  };
  source.connect(node);
  return {
    clock: null, // the speaker is the user: draw frames as they come
    stop() {
      source.disconnect();
      node.port.onmessage = null;
      for (const t of stream.getTracks()) t.stop();
      if (client.connected) client.end();
    },
  };
}

/**
 * Streams a WAV file in real time into a recognising utterance (f32le at
 * the file's rate) and plays it here.  Its clock is the playback's.
 */
export async function streamWav(client, file, { onEnd } = {}) {
  const wav = decodeWav(await file.arrayBuffer());
  const ctx = audioContext();
  await client.start({ sample_rate: wav.sampleRate, encoding: "f32le", phonemes: "recognize" });
  const buffer = ctx.createBuffer(1, wav.samples.length, wav.sampleRate);
  buffer.copyToChannel(wav.samples, 0);
  const src = ctx.createBufferSource();
  src.buffer = buffer;
  src.connect(ctx.destination);
  const t0 = ctx.currentTime + 0.05;
  src.start(t0);
  const chunk = Math.round(wav.sampleRate / 50);
  let sent = 0;
  let stopped = false;
  // audio goes a little ahead of the playback, never all at once (realtime pacing)
  const timer = setInterval(() => {
    const due = Math.min(wav.samples.length, Math.round((ctx.currentTime - t0 + 0.1) * wav.sampleRate));
    while (!stopped && sent < due && client.connected) {
      const n = Math.min(chunk, due - sent);
      client.sendAudio(wav.samples.subarray(sent, sent + n));
      sent += n;
    }
    if (sent >= wav.samples.length && !stopped) {
      stopped = true;
      clearInterval(timer);
      if (client.connected) client.end();
      if (onEnd) onEnd();
    }
  }, 20);
  return {
    clock: () => ctx.currentTime - t0 - latency(ctx),
    stop() {
      if (stopped) return;
      stopped = true;
      clearInterval(timer);
      src.stop();
      if (client.connected) client.end();
    },
  };
}

/**
 * Plays the audio a speaking daemon sends (binary PCM in the encoding and
 * rate of its ready, s16le unless it says otherwise), in order, and gives
 * the media time of what is heard.
 */
export function createSpeechPlayer() {
  let ctx = null;
  let t0 = null; // context time of media time 0
  let next = 0; // context time where the next chunk starts
  let rate = 16000;
  let encoding = "s16le";
  return {
    reset(ready) {
      rate = (ready && ready.sample_rate) || 16000;
      encoding = (ready && ready.encoding) || "s16le";
      t0 = null;
    },
    push(data) {
      ctx = ctx || audioContext();
      let samples;
      if (encoding === "f32le") samples = new Float32Array(data.slice(0, data.byteLength - (data.byteLength % 4)));
      else {
        const s = new Int16Array(data.slice(0, data.byteLength - (data.byteLength % 2)));
        samples = new Float32Array(s.length);
        for (let i = 0; i < s.length; i++) samples[i] = s[i] / 32768;
      }
      if (!samples.length) return;
      const buf = ctx.createBuffer(1, samples.length, rate);
      buf.copyToChannel(samples, 0);
      const src = ctx.createBufferSource();
      src.buffer = buf;
      src.connect(ctx.destination);
      if (t0 === null || next < ctx.currentTime) {
        const at = ctx.currentTime + 0.08;
        if (t0 === null) t0 = at;
        else t0 += at - next; // an underrun: the timeline slips
        next = at;
      }
      src.start(next);
      next += buf.duration;
    },
    clock() {
      return t0 === null || !ctx ? null : ctx.currentTime - t0 - latency(ctx);
    },
    get playing() {
      return t0 !== null && ctx && ctx.currentTime < next + 0.2;
    },
  };
}
