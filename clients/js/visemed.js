// visemed - a client of the visemed WebSocket protocol (docs/PROTOCOL.md),
// for browsers and for Node.  An ES module without dependencies.
//
//   import { VisemedClient, PlaybackBuffer } from "./visemed.js";
//   const c = new VisemedClient("ws://127.0.0.1:7681", { session: "demo" });
//   c.on("frame", (f) => buffer.push(f));
//   await c.connect();
//   await c.start({ sample_rate: 16000, encoding: "s16le" });
//   c.sendAudio(pcm); c.sendPhonemes(items, "sampa"); c.end();
//
// Node before 22 has no global WebSocket: pass one as `WebSocket` (any
// implementation of the browser's API: onopen, onmessage, onclose, onerror,
// send, close, binaryType).

/** The protocol version this client speaks (the /v1/ of the URL). */
export const PROTOCOL_VERSION = 1;

const ID = /^[A-Za-z0-9_.-]{1,64}$/;
// fatal errors after which reconnecting cannot help
const PERMANENT = new Set(["forbidden", "bad_path"]);

/**
 * The WebSocket URL of a session: `base` is the daemon's address
 * ("ws://host:port", "wss://...", or an http(s):// page address).
 */
export function sessionUrl(base, session, { token, output } = {}) {
  if (!ID.test(String(session))) {
    throw new RangeError(`session id ${JSON.stringify(session)}: 1-64 characters A-Za-z0-9_.-`);
  }
  const u = new URL(base);
  if (u.protocol === "http:") u.protocol = "ws:";
  else if (u.protocol === "https:") u.protocol = "wss:";
  else if (u.protocol !== "ws:" && u.protocol !== "wss:") {
    throw new RangeError(`${base}: not a ws://, wss://, http:// or https:// address`);
  }
  u.pathname = `/v${PROTOCOL_VERSION}/sessions/${session}`;
  u.search = "";
  if (output) u.searchParams.set("output", output);
  if (token) u.searchParams.set("access_token", token);
  u.hash = "";
  return u.toString();
}

/** An error message of the daemon as an Error (code, fatal). */
export class VisemedError extends Error {
  constructor(msg) {
    super(`${msg.code}: ${msg.message}`);
    this.name = "VisemedError";
    this.code = msg.code;
    this.fatal = !!msg.fatal;
  }
}

/**
 * One connection to one session, reconnecting when it drops.
 * Events (on(name, fn) returns a function that removes fn):
 *   open {reconnected}, close {code, reason, willReconnect},
 *   reconnecting {attempt, delayMs}, ready, frame, ended, error (a
 *   protocol error message), audio (ArrayBuffer: a binary message),
 *   message (every text message, parsed).
 */
export class VisemedClient {
  constructor(base, opts = {}) {
    this.opts = {
      session: "default",
      token: undefined,
      output: undefined,
      reconnect: true,
      minDelayMs: 250,
      maxDelayMs: 5000,
      ...opts,
    };
    this.url = sessionUrl(base, this.opts.session, this.opts);
    this.WebSocket = this.opts.WebSocket || globalThis.WebSocket;
    if (!this.WebSocket) {
      throw new TypeError("no WebSocket: pass one as the WebSocket option (Node before 22)");
    }
    this.ws = null;
    this.ready = null; // the last ready message
    this.names = [];
    this.fps = 60;
    this.lastSeq = -1;
    this.gaps = 0; // frames missing between consecutive seq (daemon skipped or dropped)
    this.attempt = 0;
    this.opened = 0; // times a connection opened
    this.closedByUser = false;
    this.permanent = null;
    this.timer = null;
    this.handlers = new Map();
    this.pending = []; // start() promises waiting for ready
  }

  on(name, fn) {
    if (!this.handlers.has(name)) this.handlers.set(name, new Set());
    this.handlers.get(name).add(fn);
    return () => this.handlers.get(name).delete(fn);
  }

  emit(name, value) {
    for (const fn of this.handlers.get(name) || []) {
      try {
        fn(value);
      } catch (e) {
        // a handler's bug must not break the connection
        setTimeout(() => {
          throw e;
        });
      }
    }
  }

  get connected() {
    return !!this.ws && this.ws.readyState === 1;
  }

  /** Opens the connection; resolves when it is open (rejects if the first try fails). */
  connect() {
    this.closedByUser = false;
    return new Promise((resolve, reject) => {
      const offOpen = this.on("open", () => {
        offOpen();
        offClose();
        resolve(this);
      });
      const offClose = this.on("close", (ev) => {
        if (this.opened) return;
        offOpen();
        offClose();
        reject(new Error(`could not connect to ${this.url} (${ev.code} ${ev.reason || ""})`.trim()));
      });
      this.open();
    });
  }

  open() {
    clearTimeout(this.timer);
    this.timer = null;
    let ws;
    try {
      ws = new this.WebSocket(this.url);
    } catch (e) {
      this.emit("close", { code: 1006, reason: String(e), willReconnect: false });
      return;
    }
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      const reconnected = this.opened > 0;
      this.opened++;
      this.attempt = 0;
      this.emit("open", { reconnected });
    };
    ws.onmessage = (ev) => this.receive(ev.data);
    ws.onerror = () => {}; // a close follows
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      const willReconnect =
        this.opts.reconnect && !this.closedByUser && !this.permanent && this.opened > 0;
      for (const p of this.pending.splice(0)) p.reject(new Error("connection closed"));
      this.emit("close", { code: ev.code, reason: ev.reason, willReconnect });
      if (willReconnect) this.schedule();
    };
  }

  schedule() {
    this.attempt++;
    const base = Math.min(this.opts.maxDelayMs, this.opts.minDelayMs * 2 ** (this.attempt - 1));
    const delayMs = Math.round(base * (0.75 + Math.random() * 0.5));
    this.emit("reconnecting", { attempt: this.attempt, delayMs });
    this.timer = setTimeout(() => this.open(), delayMs);
  }

  receive(data) {
    if (typeof data !== "string") {
      this.emit("audio", data);
      return;
    }
    let msg;
    try {
      msg = JSON.parse(data);
    } catch {
      return;
    }
    this.emit("message", msg);
    switch (msg.type) {
      case "ready":
        this.ready = msg;
        this.names = msg.names || [];
        this.fps = msg.fps || 60;
        this.lastSeq = -1;
        for (const p of this.pending.splice(0)) p.resolve(msg);
        this.emit("ready", msg);
        break;
      case "frame":
        if (this.lastSeq >= 0 && msg.seq > this.lastSeq + 1) this.gaps += msg.seq - this.lastSeq - 1;
        this.lastSeq = msg.seq;
        this.emit("frame", msg);
        break;
      case "ended":
        this.emit("ended", msg);
        break;
      case "error":
        if (msg.fatal && PERMANENT.has(msg.code)) this.permanent = msg.code;
        if (this.pending.length && ["unsupported", "bad_field", "limit", "not_producer"].includes(msg.code)) {
          for (const p of this.pending.splice(0)) p.reject(new VisemedError(msg));
        }
        this.emit("error", msg);
        break;
      default:
        break;
    }
  }

  send(obj) {
    if (!this.connected) throw new Error("not connected");
    this.ws.send(JSON.stringify(obj));
  }

  /**
   * Starts an utterance (docs/PROTOCOL.md, start): resolves with the ready
   * message that answers it, rejects on the error that refuses it.
   */
  start(opts = {}) {
    const msg = { type: "start", sample_rate: 16000, encoding: "s16le", ...opts };
    return new Promise((resolve, reject) => {
      this.pending.push({ resolve, reject });
      try {
        this.send(msg);
      } catch (e) {
        this.pending.pop();
        reject(e);
      }
    });
  }

  /** PCM in the encoding of start: an ArrayBuffer or a typed array (Int16Array, Float32Array). */
  sendAudio(data) {
    if (!this.connected) throw new Error("not connected");
    if (ArrayBuffer.isView(data)) {
      data = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
    }
    this.ws.send(data);
  }

  /** Phonemes [{p, start, end}] in media seconds. */
  sendPhonemes(items, alphabet = "sampa") {
    this.send({ type: "phonemes", alphabet, items });
  }

  emotion(emotion, at) {
    this.send(at === undefined ? { type: "emotion", emotion } : { type: "emotion", emotion, at });
  }

  /** This connection's own output set (null: the session's). */
  setOutput(output) {
    this.send({ type: "output", output });
  }

  /** Asks the daemon to speak (where it has the speak message; else an unknown_type error). */
  speak(text, opts = {}) {
    this.send({ type: "speak", text, ...opts });
  }

  end() {
    this.send({ type: "end" });
  }

  /** Closes for good (no reconnection). */
  close(code = 1000, reason = "") {
    this.closedByUser = true;
    clearTimeout(this.timer);
    this.timer = null;
    if (this.ws) this.ws.close(code, reason);
  }
}

/**
 * The last frames of a stream, and the frame for any media time between
 * them: a display at any rate asks `at(clock)` each time it draws.
 */
export class PlaybackBuffer {
  constructor({ capacity = 240, interpolate = true } = {}) {
    this.capacity = capacity;
    this.interpolate = interpolate; // false for one-hot sets (rhubarb): the frame in force
    this.frames = [];
  }

  clear() {
    this.frames.length = 0;
  }

  get length() {
    return this.frames.length;
  }

  get latest() {
    return this.frames.length ? this.frames[this.frames.length - 1] : null;
  }

  /** Adds a frame (kept in order of t; the oldest go beyond capacity). */
  push(frame) {
    const f = this.frames;
    if (f.length && frame.t < f[f.length - 1].t) {
      // out of order (rare): insert in place, drop a duplicate
      let i = f.length - 1;
      while (i > 0 && f[i - 1].t > frame.t) i--;
      if (f[i - 1] && f[i - 1].t === frame.t) return;
      f.splice(i, 0, frame);
    } else if (f.length && frame.t === f[f.length - 1].t) {
      f[f.length - 1] = frame;
    } else {
      f.push(frame);
    }
    if (f.length > this.capacity) f.splice(0, f.length - this.capacity);
  }

  /**
   * The frame at media time t: interpolated between the two around it,
   * the first before them, the last held after them; null when empty.
   */
  at(t) {
    const f = this.frames;
    if (!f.length) return null;
    if (t <= f[0].t) return { ...f[0], t };
    const last = f[f.length - 1];
    if (t >= last.t) return { ...last, t };
    let lo = 0;
    let hi = f.length - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (f[mid].t <= t) lo = mid;
      else hi = mid;
    }
    const a = f[lo];
    const b = f[hi];
    if (!this.interpolate) return { ...a, t };
    const u = (t - a.t) / (b.t - a.t);
    const mix = (x, y) => x + (y - x) * u;
    const w = a.w.map((x, i) => mix(x, b.w[i] ?? x));
    const voiced = a.f0_hz > 0 && b.f0_hz > 0;
    return {
      type: "frame",
      seq: a.seq,
      t,
      w,
      f0_hz: voiced ? mix(a.f0_hz, b.f0_hz) : u < 0.5 ? a.f0_hz : b.f0_hz,
      intensity_db: Math.max(a.intensity_db, b.intensity_db) <= -299 ? -300 : mix(a.intensity_db, b.intensity_db),
    };
  }
}

/**
 * A media clock for a consumer that does not play the audio: frame k is
 * sent at start + t + lookahead, so the earliest (arrival - t) seen is the
 * stream's offset, and now - offset - delay the media time to draw (one
 * frame of delay leaves room to interpolate).  Times in seconds.
 */
export class ArrivalClock {
  constructor({ delay = 1 / 30 } = {}) {
    this.delay = delay;
    this.reset();
  }

  reset() {
    this.offset = null;
  }

  observe(frame, now) {
    const o = now - frame.t;
    if (this.offset === null || o < this.offset) this.offset = o;
    return o - this.offset; // how late this frame came, against the earliest
  }

  now(now) {
    return this.offset === null ? 0 : now - this.offset - this.delay;
  }
}

/**
 * A WAV file's samples: {sampleRate, channels, samples: Float32Array (the
 * first channel)} from 8/16/24/32-bit PCM or 32-bit float files.
 */
export function decodeWav(buffer) {
  const v = new DataView(buffer instanceof ArrayBuffer ? buffer : buffer.buffer.slice(buffer.byteOffset, buffer.byteOffset + buffer.byteLength));
  const tag = (o) => String.fromCharCode(v.getUint8(o), v.getUint8(o + 1), v.getUint8(o + 2), v.getUint8(o + 3));
  if (v.byteLength < 12 || tag(0) !== "RIFF" || tag(8) !== "WAVE") throw new RangeError("not a RIFF WAVE file");
  let fmt = null;
  let off = 12;
  while (off + 8 <= v.byteLength) {
    const id = tag(off);
    const size = v.getUint32(off + 4, true);
    const body = off + 8;
    if (id === "fmt ") {
      fmt = {
        format: v.getUint16(body, true),
        channels: v.getUint16(body + 2, true),
        sampleRate: v.getUint32(body + 4, true),
        bits: v.getUint16(body + 14, true),
      };
      if (fmt.format === 0xfffe && size >= 26) fmt.format = v.getUint16(body + 24, true);
    } else if (id === "data") {
      if (!fmt) throw new RangeError("WAVE: data before fmt");
      const bytes = fmt.bits / 8;
      const n = Math.floor(Math.min(size, v.byteLength - body) / (bytes * fmt.channels));
      const out = new Float32Array(n);
      for (let i = 0; i < n; i++) {
        const o = body + i * bytes * fmt.channels;
        if (fmt.format === 3 && fmt.bits === 32) out[i] = v.getFloat32(o, true);
        else if (fmt.format === 1 && fmt.bits === 16) out[i] = v.getInt16(o, true) / 32768;
        else if (fmt.format === 1 && fmt.bits === 8) out[i] = (v.getUint8(o) - 128) / 128;
        else if (fmt.format === 1 && fmt.bits === 24) {
          const x = v.getUint8(o) | (v.getUint8(o + 1) << 8) | (v.getInt8(o + 2) << 16);
          out[i] = x / 8388608;
        } else if (fmt.format === 1 && fmt.bits === 32) out[i] = v.getInt32(o, true) / 2147483648;
        else throw new RangeError(`WAVE: format ${fmt.format} with ${fmt.bits} bits is not supported`);
      }
      return { sampleRate: fmt.sampleRate, channels: fmt.channels, samples: out };
    }
    off = body + size + (size & 1);
  }
  throw new RangeError("WAVE: no data chunk");
}
