// The microphone's AudioWorklet: hands the main thread the first channel's
// samples in blocks of about 20 ms (the page sends them as f32le).
class VisemedMic extends AudioWorkletProcessor {
  constructor() {
    super();
    this.block = new Float32Array(Math.max(128, Math.round(sampleRate / 50)));
    this.n = 0;
  }

  process(inputs) {
    const ch = inputs[0] && inputs[0][0];
    if (ch) {
      let i = 0;
      while (i < ch.length) {
        const k = Math.min(ch.length - i, this.block.length - this.n);
        this.block.set(ch.subarray(i, i + k), this.n);
        this.n += k;
        i += k;
        if (this.n === this.block.length) {
          this.port.postMessage(this.block.slice(0));
          this.n = 0;
        }
      }
    }
    return true;
  }
}

registerProcessor("visemed-mic", VisemedMic);
