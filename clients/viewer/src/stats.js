// What a rig's HUD shows about its stream: frame rate, latency from the capture stamps,
// sequence gaps. Every buffer is bounded.

/** The p-th percentile (0..100) of `values` by nearest rank; NaN for none. */
export function percentile(values, p) {
  if (values.length === 0) return NaN;
  const sorted = Float64Array.from(values).sort();
  const rank = Math.ceil((p / 100) * sorted.length);
  return sorted[Math.min(sorted.length - 1, Math.max(0, rank - 1))];
}

/** Counts one rig's frames as they arrive. `windowSize` bounds the latency samples kept
 *  (the newest ones); the frame rate is over the last second. */
export class StreamStats {
  constructor(windowSize = 512) {
    this.windowSize = windowSize;
    this.latenciesMs = [];
    this.arrivalsMs = [];
    this.frames = 0;
    this.bytes = 0;
    this.gaps = 0;
    this.missing = 0;
    this.outOfOrder = 0;
    this.lastSequence = null;
  }

  /** One frame: its `sequence` (bigint or number), its `captureTimeNs` (bigint, the
   *  source's CLOCK_REALTIME stamp), its size in bytes, and the arrival time `nowMs`
   *  (Date.now(), milliseconds since the epoch). */
  add(sequence, captureTimeNs, byteLength, nowMs) {
    const seq = BigInt(sequence);
    ++this.frames;
    this.bytes += byteLength;
    if (this.lastSequence !== null) {
      if (seq > this.lastSequence + 1n) {
        ++this.gaps;
        this.missing += Number(seq - this.lastSequence - 1n);
      } else if (seq <= this.lastSequence) {
        ++this.outOfOrder;
      }
    }
    if (this.lastSequence === null || seq > this.lastSequence) this.lastSequence = seq;
    const captureMs = Number(BigInt(captureTimeNs) / 1000n) / 1000;
    if (captureMs > 0) {
      this.latenciesMs.push(nowMs - captureMs);
      if (this.latenciesMs.length > this.windowSize) this.latenciesMs.shift();
    }
    this.arrivalsMs.push(nowMs);
    while (this.arrivalsMs.length > 0 && this.arrivalsMs[0] <= nowMs - 1000) this.arrivalsMs.shift();
    if (this.arrivalsMs.length > 4 * this.windowSize) this.arrivalsMs.shift();
  }

  /** Frames received in the second before `nowMs`. */
  framesPerSecond(nowMs) {
    while (this.arrivalsMs.length > 0 && this.arrivalsMs[0] <= nowMs - 1000) this.arrivalsMs.shift();
    return this.arrivalsMs.length;
  }

  latencyP50Ms() { return percentile(this.latenciesMs, 50); }
  latencyP99Ms() { return percentile(this.latenciesMs, 99); }
}

/** The newest `windowSize` latencies of the frames drawn (capture stamp to the picture
 *  that shows them), for their percentiles. */
export class LatencyWindow {
  constructor(windowSize = 512) { this.windowSize = windowSize; this.samplesMs = []; }
  /** A frame stamped `captureTimeNs` (bigint, CLOCK_REALTIME) shown at `nowMs`. */
  add(captureTimeNs, nowMs) {
    const captureMs = Number(BigInt(captureTimeNs) / 1000n) / 1000;
    if (captureMs <= 0) return;
    this.samplesMs.push(nowMs - captureMs);
    if (this.samplesMs.length > this.windowSize) this.samplesMs.shift();
  }
  p50Ms() { return percentile(this.samplesMs, 50); }
  p99Ms() { return percentile(this.samplesMs, 99); }
}

/** Counts events (frames drawn) per second over the last second. */
export class RateCounter {
  constructor() { this.times = []; this.total = 0; }
  tick(nowMs) {
    ++this.total;
    this.times.push(nowMs);
    this.perSecond(nowMs);
  }
  perSecond(nowMs) {
    while (this.times.length > 0 && this.times[0] <= nowMs - 1000) this.times.shift();
    if (this.times.length > 1000) this.times.shift();
    return this.times.length;
  }
}
