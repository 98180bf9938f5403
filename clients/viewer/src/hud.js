// A rig's heads-up display: one panel of text over its column.
import { timecodeText } from "./rig_stream.js";
import { unitName } from "./units.js";

function fixed(x, digits = 1) {
  return Number.isFinite(x) ? x.toFixed(digits) : "–";
}

export class Hud {
  constructor(parent, info) {
    this.element = document.createElement("div");
    this.element.className = "hud";
    this.element.dataset.rig = info.name;
    parent.appendChild(this.element);
  }

  /** Writes the panel from the rig's stream, its drawing rate and the latency of the
   *  frames drawn (a LatencyWindow) at `nowMs`. */
  update(stream, drawnPerSecond, drawnLatency, nowMs) {
    const s = stream.stats;
    const fps = s.framesPerSecond(nowMs);
    const kib = s.bytes / 1024;
    const info = stream.info;
    this.element.innerHTML = "";
    const line = (label, value, key) => {
      const row = document.createElement("div");
      row.innerHTML = `<span class="label">${label}</span> <span class="value"${key ? ` data-key="${key}"` : ""}></span>`;
      row.querySelector(".value").textContent = value;
      this.element.appendChild(row);
    };
    const title = document.createElement("div");
    title.className = "title";
    title.textContent = `${info.name} (rig ${info.rigId}, ${info.vertexCount} vertices, ${unitName(info.unit)})`;
    this.element.appendChild(title);
    line("frames/s", String(fps), "fps");
    line("drawn/s", String(drawnPerSecond), "drawn");
    line("latency p50 / p99", `${fixed(s.latencyP50Ms())} / ${fixed(s.latencyP99Ms())} ms`, "latency");
    line("to draw p50 / p99", `${fixed(drawnLatency.p50Ms())} / ${fixed(drawnLatency.p99Ms())} ms`, "drawn-latency");
    line("gaps", `${s.gaps} (${s.missing} frames missing)`, "gaps");
    line("not drawn", `${stream.skipped} (a newer frame came first)`, "skipped");
    line("frames", String(s.frames), "frames");
    line("received", `${kib < 1024 ? `${fixed(kib, 0)} KiB` : `${fixed(kib / 1024, 1)} MiB`}`, "bytes");
    line("timecode", timecodeText(stream.lastTimecode), "timecode");
    const note = document.createElement("div");
    note.className = "note";
    note.textContent = "latency: capture stamp to arrival; to draw: to the draw call that shows it (this browser's clock: assumes synchronised clocks)";
    this.element.appendChild(note);
  }

  remove() { this.element.remove(); }
}
