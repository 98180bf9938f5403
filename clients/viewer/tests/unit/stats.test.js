import { describe, expect, it } from "vitest";
import { LatencyWindow, percentile, StreamStats } from "../../src/stats.js";
import { backoffDelayMs } from "../../src/backoff.js";

describe("percentiles", () => {
  it("takes the nearest rank", () => {
    const values = Array.from({ length: 100 }, (_, i) => 100 - i); // 100 .. 1
    expect(percentile(values, 50)).toBe(50);
    expect(percentile(values, 99)).toBe(99);
    expect(percentile([7], 99)).toBe(7);
    expect(percentile([], 50)).toBeNaN();
  });
});

describe("stream stats", () => {
  it("counts sequence gaps and the frames they miss, latency from capture stamps", () => {
    const stats = new StreamStats();
    const base = 1_766_000_000_000; // ms since the epoch
    const sequences = [1, 2, 3, 6, 7, 10, 10, 11];
    sequences.forEach((seq, i) => {
      const captureNs = BigInt(base + 10 * i) * 1_000_000n;
      stats.add(BigInt(seq), captureNs, 100, base + 10 * i + (i + 1)); // latency i + 1 ms
    });
    expect(stats.gaps).toBe(2);
    expect(stats.missing).toBe(4); // 4, 5, 8, 9
    expect(stats.outOfOrder).toBe(1); // the repeated 10
    expect(stats.frames).toBe(8);
    expect(stats.bytes).toBe(800);
    expect(stats.latencyP50Ms()).toBeCloseTo(4, 6);
    expect(stats.latencyP99Ms()).toBeCloseTo(8, 6);
  });
  it("counts the frame rate over the last second only", () => {
    const stats = new StreamStats();
    for (let i = 0; i < 120; ++i) stats.add(BigInt(i + 1), 0n, 1, 1000 + i * (2000 / 120));
    expect(stats.framesPerSecond(2990)).toBe(60); // arrivals after 1990 ms: 2000 .. 2983
  });
});

describe("reconnection backoff", () => {
  it("doubles up to its cap", () => {
    expect([0, 1, 2, 3, 10].map((a) => backoffDelayMs(a, 250, 5000))).toEqual([250, 500, 1000, 2000, 5000]);
  });
});

describe("the latency of the frames drawn", () => {
  it("keeps the newest samples from capture stamps and ignores frames without one", () => {
    const w = new LatencyWindow(3);
    const captureNs = (ms) => BigInt(ms) * 1_000_000n;
    w.add(captureNs(1000), 1010);
    w.add(0n, 5000); // no stamp
    w.add(captureNs(1000), 1020);
    w.add(captureNs(1000), 1030);
    w.add(captureNs(1000), 1040); // the 10 ms sample leaves the window
    expect(w.samplesMs).toEqual([20, 30, 40]);
    expect(w.p50Ms()).toBe(30);
    expect(w.p99Ms()).toBe(40);
  });
});
