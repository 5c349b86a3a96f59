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
// Many sessions on one connection (/v1/mux), for a server voicing a crowd:
//
//   const mux = new VisemedMux("ws://127.0.0.1:7681", { binary: true });
//   await mux.connect();
//   const npc = await mux.join("npc-7", { output: "arkit", on: { frame: (f) => draw(f) } });
//   await npc.start({ sample_rate: 22050 });
//   npc.sendPhonemes(items, "espeak");
//   await npc.sendAudio(pcm); // paced: at most 9 s ahead of the frames
//   npc.end();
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
  checkId(session);
  const u = wsUrl(base, `/v${PROTOCOL_VERSION}/sessions/${session}`);
  if (output) u.searchParams.set("output", output);
  if (token) u.searchParams.set("access_token", token);
  return u.toString();
}

/** The WebSocket URL of /v1/mux (many sessions on one connection). */
export function muxUrl(base, { token, binary } = {}) {
  const u = wsUrl(base, `/v${PROTOCOL_VERSION}/mux`);
  if (binary) u.searchParams.set("frames", "binary");
  if (token) u.searchParams.set("access_token", token);
  return u.toString();
}

function checkId(session) {
  if (!ID.test(String(session))) {
    throw new RangeError(`session id ${JSON.stringify(session)}: 1-64 characters A-Za-z0-9_.-`);
  }
}

function wsUrl(base, pathname) {
  const u = new URL(base);
  if (u.protocol === "http:") u.protocol = "ws:";
  else if (u.protocol === "https:") u.protocol = "wss:";
  else if (u.protocol !== "ws:" && u.protocol !== "wss:") {
    throw new RangeError(`${base}: not a ws://, wss://, http:// or https:// address`);
  }
  u.pathname = pathname;
  u.search = "";
  u.hash = "";
  return u;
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

/** Handlers by event name: on(name, fn) returns a function that removes fn. */
class Emitter {
  constructor() {
    this.handlers = new Map();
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
}

/**
 * A WebSocket that reconnects (with backoff) until closed: what
 * VisemedClient and VisemedMux share.  Subclasses set `url` and implement
 * receive(data), and may implement onOpen() (the socket is open, before
 * "open" is emitted) and onLost(willReconnect) (before "close").
 */
class Connection extends Emitter {
  constructor(opts) {
    super();
    this.opts = opts;
    this.WebSocket = opts.WebSocket || globalThis.WebSocket;
    if (!this.WebSocket) {
      throw new TypeError("no WebSocket: pass one as the WebSocket option (Node before 22)");
    }
    this.ws = null;
    this.attempt = 0;
    this.opened = 0; // times a connection opened
    this.closedByUser = false;
    this.permanent = null;
    this.timer = null;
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
      this.onOpen();
      this.emit("open", { reconnected });
    };
    ws.onmessage = (ev) => this.receive(ev.data);
    ws.onerror = () => {}; // a close follows
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      const willReconnect =
        this.opts.reconnect && !this.closedByUser && !this.permanent && this.opened > 0;
      this.onLost(willReconnect);
      this.emit("close", { code: ev.code, reason: ev.reason, willReconnect });
      if (willReconnect) this.schedule();
    };
  }

  onOpen() {}

  onLost(willReconnect) {}

  schedule() {
    this.attempt++;
    const base = Math.min(this.opts.maxDelayMs, this.opts.minDelayMs * 2 ** (this.attempt - 1));
    const delayMs = Math.round(base * (0.75 + Math.random() * 0.5));
    this.emit("reconnecting", { attempt: this.attempt, delayMs });
    this.timer = setTimeout(() => this.open(), delayMs);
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
 * One connection to one session, reconnecting when it drops.
 * Events (on(name, fn) returns a function that removes fn):
 *   open {reconnected}, close {code, reason, willReconnect},
 *   reconnecting {attempt, delayMs}, ready, frame, ended, error (a
 *   protocol error message), audio (ArrayBuffer: a binary message),
 *   message (every text message, parsed).
 */
/**
 * The messages of a session's producer, for VisemedClient and MuxSession
 * (each has send()).
 */
const Producer = (Base) =>
  class extends Base {
    /** Phonemes [{p, start, end}] in media seconds. */
    sendPhonemes(items, alphabet = "sampa") {
      this.send({ type: "phonemes", alphabet, items });
    }

    emotion(emotion, at) {
      this.send(at === undefined ? { type: "emotion", emotion } : { type: "emotion", emotion, at });
    }

    /** Asks the daemon to speak (a daemon without speak answers unknown_type); its audio comes as "audio" events. */
    speak(text, opts = {}) {
      this.send({ type: "speak", text, ...opts });
    }

    end() {
      this.send({ type: "end" });
    }
  };

export class VisemedClient extends Producer(Connection) {
  constructor(base, opts = {}) {
    super({
      session: "default",
      token: undefined,
      output: undefined,
      reconnect: true,
      minDelayMs: 250,
      maxDelayMs: 5000,
      ...opts,
    });
    this.url = sessionUrl(base, this.opts.session, this.opts);
    this.ready = null; // the last ready message
    this.names = [];
    this.fps = 60;
    this.lastSeq = -1;
    this.gaps = 0; // frames missing between consecutive seq (daemon skipped or dropped)
    this.pending = []; // start() promises waiting for ready
  }

  onLost() {
    for (const p of this.pending.splice(0)) p.reject(new Error("connection closed"));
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

  /** This connection's own output set (null: the session's). */
  setOutput(output) {
    this.send({ type: "output", output });
  }
}

// ---------------------------------------------------------------------------
// Many sessions on one connection (/v1/mux, docs/PROTOCOL.md)

const WIDTH = { s16le: 2, f32le: 4, mulaw: 1, alaw: 1 };
// errors that refuse a join (they come instead of joined)
const JOIN_REFUSED = new Set(["bad_field", "forbidden", "too_many_sessions", "too_many_clients", "limit", "draining", "too_many_connections", "shutdown"]);
const START_REFUSED = ["unsupported", "bad_field", "limit", "not_producer", "draining"];
const seconds = () => performance.now() / 1000;

/**
 * The records of a binary frames message (docs/PROTOCOL.md, "Binary
 * frames"): [{sid, seq, f0_hz, intensity_db, q: number[]}]; throws a
 * RangeError on a message that is not one.
 */
/** A binary message of /v1/mux that is a batch of frames ('F', version 1),
 * not a session's speech audio (no sid begins with those two bytes). */
function isFramesBatch(data) {
  const u = ArrayBuffer.isView(data) ? new Uint8Array(data.buffer, data.byteOffset, Math.min(2, data.byteLength)) : new Uint8Array(data, 0, Math.min(2, data.byteLength));
  return u.length === 2 && u[0] === 0x46 && u[1] === 1;
}

export function decodeBinaryFrames(data) {
  const v = ArrayBuffer.isView(data) ? new DataView(data.buffer, data.byteOffset, data.byteLength) : new DataView(data);
  if (v.byteLength < 4 || v.getUint8(0) !== 0x46 || v.getUint8(1) !== 1) {
    throw new RangeError("not a binary frames message (version 1)");
  }
  const count = v.getUint16(2, true);
  const out = [];
  let at = 4;
  for (let i = 0; i < count; i++) {
    if (at + 18 > v.byteLength) throw new RangeError(`binary frames: record at byte ${at} cut short`);
    const n = v.getUint16(at + 16, true);
    if (at + 18 + 2 * n > v.byteLength) throw new RangeError(`binary frames: ${n} weights at byte ${at + 18} cut short`);
    const q = new Array(n);
    for (let k = 0; k < n; k++) q[k] = v.getUint16(at + 18 + 2 * k, true);
    out.push({
      sid: v.getUint32(at, true),
      seq: v.getUint32(at + 4, true),
      f0_hz: v.getFloat32(at + 8, true),
      intensity_db: v.getFloat32(at + 12, true),
      q,
    });
    at += 18 + 2 * n;
  }
  return out;
}

/**
 * One session of a VisemedMux connection (VisemedMux.join makes it): the
 * calls of VisemedClient for its producer, and its own events: joined,
 * ready, frame, ended, error (its protocol errors), left (the left
 * message, the fatal error that made it leave, or null: the connection
 * closed for good), message (every text message of it).  Frames have the
 * shape of JSON frames whichever way they came (binary ones too: seq, t =
 * seq / fps, w from the ready's weight_offset and weight_scale).
 *
 * sendAudio paces itself: its promise resolves once the audio is sent, and
 * no more of it goes than audioWindowMs of media time ahead of the last
 * frame received for this session (the daemon refuses what goes more than
 * 10 s ahead: too_early), so audio faster than real time may be given to
 * it at once.
 */
export class MuxSession extends Producer(Emitter) {
  constructor(mux, session, output) {
    super();
    this.mux = mux;
    this.session = session;
    this.output = output;
    this.audioWindowMs = mux.opts.audioWindowMs; // null: sendAudio does not pace itself
    this.sid = null;
    this.joined = null; // the joined message
    this.ready = null;
    this.names = [];
    this.fps = 60;
    this.lastSeq = -1;
    this.gaps = 0;
    this.left = false;
    this.leftBy = null;
    this.isOpen = false; // joined on the current connection
    this.epoch = 0; // connections seen: a sendAudio waits only on its own
    this.pending = []; // start() promises waiting for ready
    this.joining = null;
    this.leaving = null;
    this.wakers = [];
    // the utterance's audio, for pacing
    this.running = false;
    this.rate = null;
    this.width = 2;
    this.framesOn = true;
    this.realtime = true;
    this.lookahead = 0.12;
    this.sent = 0; // samples sent in this utterance
    this.tLast = null; // t of the newest frame received in it
    this.t0 = null; // when its first audio went (seconds)
  }

  kick() {
    for (const w of this.wakers.splice(0)) w();
  }

  wait(ms) {
    return new Promise((resolve) => {
      this.wakers.push(resolve);
      if (ms) setTimeout(resolve, ms);
    });
  }

  // -- from the connection --

  onJoined(msg) {
    this.joined = msg;
    this.sid = msg.sid;
    this.isOpen = true;
    this.kick();
    if (this.joining) this.joining.resolve(this);
    this.joining = null;
    this.emit("joined", msg);
  }

  onReady(msg) {
    this.ready = msg;
    this.names = msg.names || [];
    this.fps = msg.fps || 60;
    this.lastSeq = -1;
    if (msg.sid !== undefined) this.sid = msg.sid;
    this.running = true;
    this.tLast = null;
    if (msg.sample_rate) this.rate = msg.sample_rate;
    this.lookahead = (msg.lookahead_ms || 0) / 1000;
    this.realtime = (msg.pacing || "realtime") === "realtime";
    for (const p of this.pending.splice(0)) p.resolve(msg);
    this.kick();
    this.emit("ready", msg);
  }

  onFrame(msg) {
    if (this.lastSeq >= 0 && msg.seq > this.lastSeq + 1) this.gaps += msg.seq - this.lastSeq - 1;
    this.lastSeq = msg.seq;
    this.tLast = msg.t;
    this.kick();
    this.emit("frame", msg);
  }

  onBinary(r) {
    const off = this.ready?.weight_offset ?? -1;
    const scale = this.ready?.weight_scale ?? 2 / 65535;
    this.onFrame({
      type: "frame",
      session: this.session,
      seq: r.seq,
      t: r.seq / this.fps,
      w: r.q.map((x) => off + x * scale),
      f0_hz: r.f0_hz,
      intensity_db: r.intensity_db,
    });
  }

  onEnded(msg) {
    this.running = false;
    this.kick();
    this.emit("ended", msg);
  }

  onError(msg) {
    if (this.joining && JOIN_REFUSED.has(msg.code)) {
      this.joining.reject(new VisemedError(msg));
      this.joining = null;
      this.gone(msg, false);
      this.emit("error", msg);
      return;
    }
    if (this.pending.length && START_REFUSED.includes(msg.code)) {
      for (const p of this.pending.splice(0)) p.reject(new VisemedError(msg));
    }
    this.emit("error", msg);
    if (msg.fatal) this.gone(msg); // a fatal error of a session makes it leave
  }

  /** The connection dropped (it may come back: then joined again). */
  closed() {
    this.isOpen = false;
    this.epoch++;
    this.running = false;
    for (const p of this.pending.splice(0)) p.reject(new Error("connection closed"));
    this.kick();
  }

  /** No longer on the connection: left, a fatal error, or closed for good. */
  gone(msg, emit = true) {
    if (this.left) return;
    this.left = true;
    this.leftBy = msg;
    this.closed();
    this.mux.forget(this);
    for (const key of ["joining", "leaving"]) {
      const p = this[key];
      this[key] = null;
      if (!p) continue;
      if (msg && msg.type === "left") p.resolve(msg);
      else p.reject(msg && msg.type === "error" ? new VisemedError(msg) : new Error("connection closed"));
    }
    if (emit) this.emit("left", msg);
  }

  // -- producer and consumer calls --

  check() {
    if (this.left) throw new Error(`session ${this.session} is no longer on this connection`);
  }

  /** A text message of this session (its "session" is added). */
  send(obj) {
    this.check();
    this.mux.send({ ...obj, session: this.session });
  }

  /**
   * Starts an utterance: resolves with the ready message that answers it,
   * rejects on the error that refuses it.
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
        return;
      }
      this.running = false;
      this.tLast = this.t0 = null;
      this.sent = 0;
      this.rate = msg.sample_rate;
      this.width = WIDTH[msg.encoding] || 2;
      this.framesOn = msg.frames !== false;
    });
  }

  /** Bytes of audio that may go now, or null when nothing paces it. */
  room(now) {
    const win = this.audioWindowMs;
    if (win === null || win === undefined || !this.running || !this.rate) return null;
    let horizon;
    if (this.framesOn) horizon = this.tLast ?? 0;
    else if (this.realtime) horizon = this.t0 === null ? 0 : Math.max(0, now - this.t0 - this.lookahead); // the daemon's clock
    else return null;
    return Math.max(0, Math.floor((horizon + win / 1000) * this.rate) - this.sent) * this.width;
  }

  /**
   * PCM in the encoding of start (an ArrayBuffer or a typed array), sent
   * with this session's sid in front; resolves once all of it is sent, no
   * more than audioWindowMs ahead of the frames (rejects if the connection
   * drops meanwhile).
   */
  async sendAudio(data) {
    this.check();
    const bytes = ArrayBuffer.isView(data) ? new Uint8Array(data.buffer, data.byteOffset, data.byteLength) : new Uint8Array(data);
    while (!this.isOpen) {
      // the connection is coming back: joined again first
      await this.wait();
      this.check();
    }
    const epoch = this.epoch;
    let at = 0;
    while (at < bytes.length) {
      if (this.epoch !== epoch || this.left) throw new Error(`session ${this.session}: the connection closed while its audio was being sent`);
      const rest = bytes.length - at;
      const room = this.room(seconds());
      let piece = rest;
      if (room !== null) {
        const most = this.rate * this.width; // pieces of 0.1 to 1 s
        const least = Math.min(rest, Math.max(1, Math.floor(this.rate / 10)) * this.width);
        if (room < least) {
          await this.wait(this.framesOn ? 0 : 50);
          continue;
        }
        piece = Math.min(rest, room, most);
      }
      this.mux.sendBinary(this.sid, bytes.subarray(at, at + piece));
      if (this.t0 === null) this.t0 = seconds();
      this.sent += Math.floor(piece / this.width);
      at += piece;
    }
  }

  /** This session's output set on this connection (null: the session's); a reconnection joins with it. */
  setOutput(output) {
    this.send({ type: "output", output });
    this.output = output;
  }


  /** Leaves the session: resolves with the left message. */
  leave() {
    if (this.left) return Promise.resolve(null);
    return new Promise((resolve, reject) => {
      this.leaving = { resolve, reject };
      try {
        this.mux.send({ type: "leave", session: this.session });
      } catch (e) {
        this.leaving = null;
        reject(e);
      }
    });
  }
}

/**
 * One /v1/mux connection carrying many sessions, reconnecting when it
 * drops (and joining its sessions again; a producer starts again itself on
 * open with reconnected: true).  Events: open {reconnected}, close {code,
 * reason, willReconnect}, reconnecting {attempt, delayMs}, error (an error
 * that names no session of this connection), message (every text message).
 */
export class VisemedMux extends Connection {
  constructor(base, opts = {}) {
    super({
      token: undefined,
      binary: false,
      reconnect: true,
      minDelayMs: 250,
      maxDelayMs: 5000,
      audioWindowMs: 9000,
      ...opts,
    });
    this.url = muxUrl(base, this.opts);
    this.sessions = new Map(); // id -> MuxSession, joined or joining
    this.bySid = new Map();
  }

  onOpen() {
    for (const s of this.sessions.values()) this.sendJoin(s);
  }

  onLost(willReconnect) {
    for (const s of [...this.sessions.values()]) {
      if (willReconnect && !s.leaving) s.closed();
      else s.gone(null); // closed for good, or it was leaving
    }
    this.bySid.clear();
  }

  forget(s) {
    if (this.sessions.get(s.session) === s) this.sessions.delete(s.session);
    if (this.bySid.get(s.sid) === s) this.bySid.delete(s.sid);
  }

  receive(data) {
    if (typeof data !== "string" && !isFramesBatch(data)) {
      // speech audio of a session (speak): its sid, then s16le PCM
      const b = ArrayBuffer.isView(data) ? data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength) : data;
      if (b.byteLength >= 4) this.bySid.get(new DataView(b).getUint32(0, true))?.emit("audio", b.slice(4));
      return;
    }
    if (typeof data !== "string") {
      let records;
      try {
        records = decodeBinaryFrames(data);
      } catch (e) {
        this.emit("error", { type: "error", code: "bad_frames", message: e.message, fatal: false });
        return;
      }
      for (const r of records) this.bySid.get(r.sid)?.onBinary(r);
      return;
    }
    let msg;
    try {
      msg = JSON.parse(data);
    } catch {
      return;
    }
    this.emit("message", msg);
    if (msg.type === "frames") {
      for (const f of msg.frames || []) this.sessions.get(f.session)?.onFrame(f);
      return;
    }
    const s = this.sessions.get(msg.session);
    if (!s) {
      if (msg.type === "error") {
        if (msg.fatal && PERMANENT.has(msg.code) && !msg.session) this.permanent = msg.code;
        this.emit("error", msg);
      }
      return;
    }
    s.emit("message", msg);
    switch (msg.type) {
      case "joined":
        if (this.bySid.get(s.sid) === s) this.bySid.delete(s.sid);
        s.onJoined(msg);
        this.bySid.set(s.sid, s);
        break;
      case "left":
        s.gone(msg);
        break;
      case "ready":
        s.onReady(msg);
        this.bySid.set(s.sid, s);
        break;
      case "frame":
        s.onFrame(msg);
        break;
      case "ended":
        s.onEnded(msg);
        break;
      case "error":
        s.onError(msg);
        break;
      default:
        break;
    }
  }

  send(obj) {
    if (!this.connected) throw new Error("not connected");
    this.ws.send(JSON.stringify(obj));
  }

  sendBinary(sid, bytes) {
    if (!this.connected) throw new Error("not connected");
    const out = new Uint8Array(4 + bytes.length);
    new DataView(out.buffer).setUint32(0, sid, true);
    out.set(bytes, 4);
    this.ws.send(out.buffer);
  }

  sendJoin(s) {
    this.send(s.output ? { type: "join", session: s.session, output: s.output } : { type: "join", session: s.session });
  }

  /**
   * Joins a session on this connection: resolves with its MuxSession once
   * the daemon said joined, rejects on the error that refuses it (a
   * RangeError for a bad id, an Error for one already joined).  Handlers
   * given as `on` ({frame: fn, ...}) are added before the join goes: a
   * session already speaking sends its ready and frames right behind
   * joined.
   */
  join(session, { output, on = {} } = {}) {
    return new Promise((resolve, reject) => {
      checkId(session);
      if (this.sessions.has(session)) throw new Error(`session ${session} is already on this connection`);
      const s = new MuxSession(this, session, output);
      for (const [name, fn] of Object.entries(on)) s.on(name, fn);
      s.joining = { resolve, reject };
      this.sessions.set(session, s);
      try {
        this.sendJoin(s);
      } catch (e) {
        this.forget(s);
        throw e;
      }
    }).then((s) => {
      // joined, then refused (too_many_clients)
      if (s.left && s.leftBy?.type === "error") throw new VisemedError(s.leftBy);
      return s;
    });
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
