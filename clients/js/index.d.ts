// Type declarations of visemed.js (docs/PROTOCOL.md, docs/CLIENTS.md).

export const PROTOCOL_VERSION: 1;

export interface SessionUrlOptions {
  /** A token with the watch or produce role (sent as ?access_token=). */
  token?: string;
  /** This consumer's own output set: visemes, oculus, arkit, vrm, vrm0, live2d, rhubarb. */
  output?: string;
}

export function sessionUrl(base: string, session: string, opts?: SessionUrlOptions): string;

/** The WebSocket URL of /v1/mux; binary: frames in the binary layout. */
export function muxUrl(base: string, opts?: { token?: string; binary?: boolean }): string;

export interface Ready {
  type: "ready";
  session: string;
  /** on /v1/mux: the session's number (binary audio and frames carry it) */
  sid?: number;
  /** on /v1/mux?frames=binary: "binary", and w = weight_offset + q * weight_scale */
  frames?: "binary";
  weight_offset?: number;
  weight_scale?: number;
  names: string[];
  fps: number;
  lookahead_ms: number;
  pacing: "realtime" | "asap";
  sample_rate: number;
  output?: string;
  phonemes?: "recognize";
}

export interface Frame {
  type: "frame";
  /** on /v1/mux: the frame's session */
  session?: string;
  seq: number;
  /** media time, seconds: seq / fps */
  t: number;
  /** weights in the order of ready.names */
  w: number[];
  f0_hz: number;
  intensity_db: number;
}

export interface Ended {
  type: "ended";
  session?: string;
  frames: number;
  duration_s: number;
  reason: string;
}

export interface ErrorMessage {
  type: "error";
  /** on /v1/mux: the session it concerns (absent: the connection) */
  session?: string;
  code: string;
  message: string;
  fatal: boolean;
}

export class VisemedError extends Error {
  code: string;
  fatal: boolean;
  constructor(msg: ErrorMessage);
}

export interface StartOptions {
  sample_rate?: number;
  encoding?: "s16le" | "f32le" | "mulaw" | "alaw";
  channels?: 1;
  voice?: string;
  emotion?: string;
  lookahead_ms?: number;
  pacing?: "realtime" | "asap";
  frames?: boolean;
  output?: string;
  phonemes?: "client" | "recognize";
}

export interface Phoneme {
  p: string;
  start: number;
  end: number;
}

export type Alphabet = "sampa" | "xsampa" | "arpabet" | "ipa" | "espeak";

/** A constructor with the browser's WebSocket API. */
export interface WebSocketLike {
  readyState: number;
  binaryType: string;
  onopen: ((ev: unknown) => void) | null;
  onmessage: ((ev: { data: string | ArrayBuffer }) => void) | null;
  onclose: ((ev: { code: number; reason: string }) => void) | null;
  onerror: ((ev: unknown) => void) | null;
  send(data: string | ArrayBuffer): void;
  close(code?: number, reason?: string): void;
}

export interface ClientOptions extends SessionUrlOptions {
  session?: string;
  /** reconnect when the connection drops (default true) */
  reconnect?: boolean;
  minDelayMs?: number;
  maxDelayMs?: number;
  /** a WebSocket implementation (default: globalThis.WebSocket) */
  WebSocket?: new (url: string) => WebSocketLike;
}

export interface ClientEvents {
  open: { reconnected: boolean };
  close: { code: number; reason: string; willReconnect: boolean };
  reconnecting: { attempt: number; delayMs: number };
  ready: Ready;
  frame: Frame;
  ended: Ended;
  error: ErrorMessage;
  audio: ArrayBuffer;
  message: { type: string; [key: string]: unknown };
}

export class VisemedClient {
  constructor(base: string, opts?: ClientOptions);
  readonly url: string;
  readonly connected: boolean;
  ready: Ready | null;
  names: string[];
  fps: number;
  /** frames missing between consecutive seq since the last ready */
  gaps: number;
  on<K extends keyof ClientEvents>(name: K, fn: (value: ClientEvents[K]) => void): () => void;
  connect(): Promise<VisemedClient>;
  send(message: object): void;
  start(opts?: StartOptions): Promise<Ready>;
  sendAudio(pcm: ArrayBuffer | ArrayBufferView): void;
  sendPhonemes(items: Phoneme[], alphabet?: Alphabet): void;
  emotion(emotion: string, at?: number): void;
  setOutput(output: string | null): void;
  speak(text: string, opts?: object): void;
  end(): void;
  close(code?: number, reason?: string): void;
}

export interface Joined {
  type: "joined";
  session: string;
  sid: number;
}

export interface Left {
  type: "left";
  session: string;
}

/** A record of a binary frames message (docs/PROTOCOL.md, "Binary frames"). */
export interface BinaryFrameRecord {
  sid: number;
  seq: number;
  f0_hz: number;
  intensity_db: number;
  /** the weights as u16: w = weight_offset + q * weight_scale */
  q: number[];
}

export function decodeBinaryFrames(data: ArrayBuffer | ArrayBufferView): BinaryFrameRecord[];

export interface MuxSessionEvents {
  joined: Joined;
  ready: Ready;
  /** JSON or binary, the same shape (binary: weights within 1.53e-5, f0 and intensity as f32) */
  frame: Frame;
  ended: Ended;
  error: ErrorMessage;
  /** the left message, the fatal error that made it leave, or null: the connection closed for good */
  left: Left | ErrorMessage | null;
  /** the speech audio of speak (s16le PCM, the sid taken off) */
  audio: ArrayBuffer;
  message: { type: string; session: string; [key: string]: unknown };
}

/** One session of a VisemedMux (VisemedMux.join makes it). */
export class MuxSession {
  readonly mux: VisemedMux;
  readonly session: string;
  /** its output set on this connection (a reconnection joins with it) */
  output: string | null | undefined;
  /** how far sendAudio lets audio go ahead of the last frame (default the mux's 9000); null: no pacing */
  audioWindowMs: number | null;
  sid: number | null;
  joined: Joined | null;
  ready: Ready | null;
  names: string[];
  fps: number;
  /** frames missing between consecutive seq since the last ready */
  gaps: number;
  /** no longer on the connection (left, a fatal error, closed for good) */
  left: boolean;
  on<K extends keyof MuxSessionEvents>(name: K, fn: (value: MuxSessionEvents[K]) => void): () => void;
  send(message: object): void;
  start(opts?: StartOptions): Promise<Ready>;
  /** resolves once all is sent, no more than audioWindowMs ahead of the frames received */
  sendAudio(pcm: ArrayBuffer | ArrayBufferView): Promise<void>;
  sendPhonemes(items: Phoneme[], alphabet?: Alphabet): void;
  emotion(emotion: string, at?: number): void;
  setOutput(output: string | null): void;
  speak(text: string, opts?: object): void;
  end(): void;
  leave(): Promise<Left | null>;
}

export interface MuxOptions {
  /** a token with the watch or produce role (sent as ?access_token=) */
  token?: string;
  /** frames in the binary layout (?frames=binary), decoded to the same Frame */
  binary?: boolean;
  /** reconnect when the connection drops and join the sessions again (default true) */
  reconnect?: boolean;
  minDelayMs?: number;
  maxDelayMs?: number;
  /** media time a session's audio may go ahead of its last frame (default 9000; the daemon refuses beyond 10 s) */
  audioWindowMs?: number | null;
  WebSocket?: new (url: string) => WebSocketLike;
}

export interface MuxEvents {
  open: { reconnected: boolean };
  close: { code: number; reason: string; willReconnect: boolean };
  reconnecting: { attempt: number; delayMs: number };
  /** an error that names no session of this connection */
  error: ErrorMessage;
  message: { type: string; [key: string]: unknown };
}

export class VisemedMux {
  constructor(base: string, opts?: MuxOptions);
  readonly url: string;
  readonly connected: boolean;
  /** the sessions joined (or joining) by id */
  readonly sessions: Map<string, MuxSession>;
  on<K extends keyof MuxEvents>(name: K, fn: (value: MuxEvents[K]) => void): () => void;
  connect(): Promise<VisemedMux>;
  send(message: object): void;
  join(
    session: string,
    opts?: { output?: string; on?: { [K in keyof MuxSessionEvents]?: (value: MuxSessionEvents[K]) => void } },
  ): Promise<MuxSession>;
  close(code?: number, reason?: string): void;
}

export class PlaybackBuffer {
  constructor(opts?: { capacity?: number; interpolate?: boolean });
  capacity: number;
  interpolate: boolean;
  readonly length: number;
  readonly latest: Frame | null;
  clear(): void;
  push(frame: Frame): void;
  /** The frame at media time t (interpolated); null while empty. */
  at(t: number): Frame | null;
}

export class ArrivalClock {
  constructor(opts?: { delay?: number });
  delay: number;
  offset: number | null;
  reset(): void;
  /** Notes a frame's arrival at `now` (seconds); returns how late it came against the earliest. */
  observe(frame: Frame, now: number): number;
  /** The media time to draw at `now`. */
  now(now: number): number;
}

export function decodeWav(data: ArrayBuffer | ArrayBufferView): {
  sampleRate: number;
  channels: number;
  samples: Float32Array;
};
