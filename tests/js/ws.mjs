// A small WebSocket client (RFC 6455) over node:http's upgrade, with the
// browser's API (onopen, onmessage, onclose, onerror, send, close,
// binaryType "arraybuffer"), for Node versions without a global WebSocket
// (Debian 12's Node 18).  What the tests need and no more: no extensions,
// no subprotocols, masking as a client must.
import http from "node:http";
import crypto from "node:crypto";

const GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";

export class NodeWebSocket {
  constructor(url) {
    this.url = url;
    this.readyState = 0;
    this.binaryType = "arraybuffer";
    this.onopen = this.onmessage = this.onclose = this.onerror = null;
    this.parts = [];
    this.partOp = 0;
    this.buf = Buffer.alloc(0);
    this.closeSent = false;
    const u = new URL(url);
    if (u.protocol !== "ws:") throw new SyntaxError(`${url}: only ws:// here`);
    const key = crypto.randomBytes(16).toString("base64");
    const req = http.request({
      host: u.hostname,
      port: u.port || 80,
      path: u.pathname + u.search,
      headers: { Connection: "Upgrade", Upgrade: "websocket", "Sec-WebSocket-Version": "13", "Sec-WebSocket-Key": key },
    });
    req.on("upgrade", (res, socket, head) => {
      const want = crypto.createHash("sha1").update(key + GUID).digest("base64");
      if (res.headers["sec-websocket-accept"] !== want) {
        socket.destroy();
        this.finish(1006, "bad Sec-WebSocket-Accept");
        return;
      }
      this.socket = socket;
      socket.setNoDelay(true);
      socket.on("data", (d) => this.data(d));
      socket.on("close", () => this.finish(this.closeCode ?? 1006, this.closeReason ?? ""));
      socket.on("error", () => {});
      this.readyState = 1;
      this.onopen?.({ type: "open" });
      if (head.length) this.data(head);
    });
    req.on("response", (res) => {
      res.resume();
      this.finish(1006, `HTTP ${res.statusCode}`);
    });
    req.on("error", (e) => {
      this.onerror?.({ type: "error", error: e });
      this.finish(1006, e.message);
    });
    req.end();
  }

  finish(code, reason) {
    if (this.readyState === 3) return;
    this.readyState = 3;
    this.onclose?.({ type: "close", code, reason });
  }

  frame(op, payload) {
    const len = payload.length;
    const head = [0x80 | op];
    if (len < 126) head.push(0x80 | len);
    else if (len < 65536) head.push(0x80 | 126, len >> 8, len & 255);
    else {
      head.push(0x80 | 127, 0, 0, 0, 0);
      head.push((len / 2 ** 24) & 255, (len >> 16) & 255, (len >> 8) & 255, len & 255);
    }
    const mask = crypto.randomBytes(4);
    const body = Buffer.alloc(len);
    for (let i = 0; i < len; i++) body[i] = payload[i] ^ mask[i & 3];
    this.socket.write(Buffer.concat([Buffer.from(head), mask, body]));
  }

  send(data) {
    if (this.readyState !== 1) throw new Error("WebSocket is not open");
    if (typeof data === "string") this.frame(1, Buffer.from(data, "utf8"));
    else if (data instanceof ArrayBuffer) this.frame(2, Buffer.from(data));
    else this.frame(2, Buffer.from(data.buffer, data.byteOffset, data.byteLength));
  }

  close(code = 1000, reason = "") {
    if (this.readyState !== 1) return;
    this.readyState = 2;
    const r = Buffer.from(reason, "utf8");
    const p = Buffer.alloc(2 + r.length);
    p.writeUInt16BE(code, 0);
    r.copy(p, 2);
    this.closeSent = true;
    this.frame(8, p);
    setTimeout(() => this.socket.destroy(), 1000).unref();
  }

  data(d) {
    this.buf = this.buf.length ? Buffer.concat([this.buf, d]) : d;
    for (;;) {
      const b = this.buf;
      if (b.length < 2) return;
      let len = b[1] & 127;
      let off = 2;
      if (len === 126) {
        if (b.length < 4) return;
        len = b.readUInt16BE(2);
        off = 4;
      } else if (len === 127) {
        if (b.length < 10) return;
        len = Number(b.readBigUInt64BE(2));
        off = 10;
      }
      if (b.length < off + len) return;
      const fin = b[0] & 0x80;
      const op = b[0] & 15;
      const payload = b.subarray(off, off + len);
      this.buf = b.subarray(off + len);
      if (op === 8) {
        this.closeCode = payload.length >= 2 ? payload.readUInt16BE(0) : 1005;
        this.closeReason = payload.subarray(2).toString("utf8");
        if (!this.closeSent && this.readyState === 1) this.close(this.closeCode);
        this.socket.end();
      } else if (op === 9) {
        if (this.readyState === 1) this.frameControl(10, payload);
      } else if (op === 10) {
        // pong: nothing
      } else {
        if (op !== 0) this.partOp = op;
        this.parts.push(Buffer.from(payload));
        if (fin) {
          const all = Buffer.concat(this.parts);
          this.parts = [];
          const data = this.partOp === 1 ? all.toString("utf8") : all.buffer.slice(all.byteOffset, all.byteOffset + all.length);
          this.onmessage?.({ type: "message", data });
        }
      }
    }
  }

  frameControl(op, payload) {
    this.frame(op, Buffer.from(payload));
  }
}
