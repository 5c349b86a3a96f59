// Type declarations of visemed.js (docs/PROTOCOL.md, docs/CLIENTS.md).

export const PROTOCOL_VERSION: 1;

export interface SessionUrlOptions {
  /** A token with the watch or produce role (sent as ?access_token=). */
  token?: string;
  /** This consumer's own output set: visemes, oculus, arkit, vrm, vrm0, live2d, rhubarb. */
  output?: string;
}

export function sessionUrl(base: string, session: string, opts?: SessionUrlOptions): string;

export interface Ready {
  type: "ready";
  session: string;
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
  frames: number;
  duration_s: number;
  reason: string;
}

export interface ErrorMessage {
  type: "error";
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
  encoding?: "s16le" | "f32le";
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
