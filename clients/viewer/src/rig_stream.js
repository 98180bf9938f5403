// One subscribed rig's frames: counted as they arrive, the newest waiting to be drawn,
// and a bounded history to step through while paused.
import { StreamStats } from "./stats.js";

/** History kept per rig: at most this many frames and this many payload bytes. */
const HISTORY_FRAMES = 240;
const HISTORY_BYTES = 48 * 1024 * 1024;

export class RigStream {
  constructor(info) {
    this.info = info; // RigInfo
    this.stats = new StreamStats();
    this.rest = null; // RigRestPose positions for delta-int16 (Float32Array 3V)
    this.newest = null; // the frame to draw next (live), null once drawn
    this.skipped = 0; // frames replaced by a newer one before they were drawn
    this.history = [];
    this.historyBytes = 0;
    this.lastTimecode = null;
  }

  /** A VertexFrame of this rig arrived in a message of `byteLength` bytes at `nowMs`;
   *  `isRecording` false (paused) keeps the history as it is. `isPayloadDropped`: it came
   *  without its payload (the page was not taking frames): counted, never drawn. */
  add(frame, byteLength, nowMs, isRecording, isPayloadDropped = false) {
    this.stats.add(frame.sequence, frame.captureTimeNs, byteLength, nowMs);
    if (frame.timecode) this.lastTimecode = frame.timecode;
    if (isPayloadDropped) {
      ++this.skipped;
      return;
    }
    if (this.newest) ++this.skipped;
    this.newest = frame;
    if (!isRecording) return;
    this.history.push(frame);
    this.historyBytes += frame.payload.byteLength;
    while (this.history.length > HISTORY_FRAMES || this.historyBytes > HISTORY_BYTES) {
      this.historyBytes -= this.history.shift().payload.byteLength;
    }
  }

  /** The history frame computed from source frame `sourceSequence`, or null. */
  historyFrame(sourceSequence) {
    return this.history.find((f) => f.sourceSequence === sourceSequence) ?? null;
  }
}

/** "HH:MM:SS:FF" (";" before the frames for drop-frame), "–" without one. */
export function timecodeText(tc) {
  if (!tc || !tc.frameRate) return "–";
  const two = (n) => String(n).padStart(2, "0");
  return `${two(tc.hours)}:${two(tc.minutes)}:${two(tc.seconds)}${tc.isDropFrame ? ";" : ":"}${two(tc.frames)}`;
}
