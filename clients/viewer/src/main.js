// The viewer: connects to the daemon that served it, lists its rigs, draws the chosen
// ones side by side from their vertex frames, with a HUD each.
import { WorkerConnection } from "./worker_connection.js";
import { VertexEncoding } from "./gen/facerelay_pb.js";
import { float32Array, validMarkers, vertexPositions } from "./decoders.js";
import { rigMesh } from "./mesh.js";
import { RigView } from "./rig_view.js";
import { RigStream } from "./rig_stream.js";
import { Hud } from "./hud.js";
import { LatencyWindow, RateCounter } from "./stats.js";
import { Stage } from "./stage.js";
import { unitFactor } from "./units.js";
import { Controls } from "./controls.js";

const params = new URLSearchParams(location.search);
const encoding = params.get("encoding") === "float32" ? VertexEncoding.FLOAT32 : VertexEncoding.DELTA_INT16;
/** Frames of each rig on the way unacknowledged (SubscribeRequest.frames_in_flight): what
 *  arrives is at most this many frames old, however slow the page draws. `?in_flight=0`
 *  turns flow control off (every frame pushed, the socket buffers' latency on top). */
const framesInFlight = Math.min(64, Math.max(0, Number.parseInt(params.get("in_flight") ?? "2", 10) || 0));
const stage = new Stage(document.getElementById("stage"));
const hudParent = document.getElementById("huds");
const statusElement = document.getElementById("status");

/** Per rig name: { info, stream, view, hud, drawn } for the rigs shown. */
const rigs = new Map();
let order = []; // names, in column order
let available = []; // RigInfo of the daemon's rigs
let wanted = params.has("rigs") ? params.get("rigs").split(",").filter(Boolean) : null;
const sources = new Map(); // source id → { description, frame, frameDrawn }
let paused = null; // { sequences: [source sequences], index } while paused
let generation = 0; // incremented per (re)connection: late replies of an old one are ignored

function setStatus(kind, text) {
  statusElement.className = `status ${kind}`;
  statusElement.textContent = text;
}

const controls = new Controls({
  onWanted: (names) => { wanted = names; applySelection(); },
  onWireframe: (on) => { rigs.forEach((r) => r.view.setWireframe(on)); stage.invalidate(); },
  onHeatMap: (on) => { rigs.forEach((r) => r.view.setHeatMap(on)); stage.invalidate(); },
  onMarkers: (on) => { rigs.forEach((r) => r.view.setMarkersVisible(on)); stage.invalidate(); },
  onPose: (applied) => { rigs.forEach((r) => r.view.setPoseApplied(applied)); stage.invalidate(); },
  onPause: () => (paused ? resume() : pause()),
  onStep: (delta) => step(delta),
});

// The WebSocket lives in a worker: this thread waits on the GPU for every picture and would
// read the stream late (stream_relay.js).
const worker = new Worker(new URL("./stream_worker.js", import.meta.url), { type: "module" });
const connection = new WorkerConnection(`ws://${location.host}/ws`, {
  onReady: (welcome) => {
    ++generation;
    setStatus("", "");
    console.info(`facerelay viewer: connected to ${welcome.serverName}`);
    refreshRigs();
  },
  onDown: (reason, retryMs) => {
    ++generation;
    teardown();
    setStatus("down", `Disconnected: facerelayd is not reachable at ${location.host} (${reason}). Reconnecting in ${(retryMs / 1000).toFixed(1)} s…`);
  },
  onEnvelope: (envelope, byteLength, arrivalMs, isPayloadDropped) => receive(envelope, byteLength, arrivalMs, isPayloadDropped),
  onError: (message) => setStatus("down", message),
}, worker);

/** What of the rig list matters to the views: a change re-fetches and re-subscribes. */
const rigSignature = (r) => `${r.rigId}:${r.name}:${r.vertexCount}:${r.unit}:${r.sourceId}`;
let listSignature = "";
const RIG_LIST_POLL_MS = 2000;

/** Lists the daemon's rigs, now and every 2 s while connected (rigs registered, bound or
 *  removed later show up). */
async function refreshRigs() {
  const g = generation;
  try {
    const result = await connection.request("listRigs", {});
    if (g !== generation) return;
    const signature = result.rigs.map(rigSignature).join(",");
    if (signature !== listSignature) {
      listSignature = signature;
      available = result.rigs;
      for (const [name, rig] of rigs) {
        const now = available.find((r) => r.name === name);
        if (!now || rigSignature(now) !== rigSignature(rig.info)) removeRig(name);
      }
      controls.setRigList(available.map((r) => r.name), chosenNames());
      await applySelection();
    }
  } catch (error) {
    if (g === generation) setStatus("down", error.message);
  }
  if (g === generation) setTimeout(() => { if (g === generation) refreshRigs(); }, RIG_LIST_POLL_MS);
}

function chosenNames() {
  const names = available.map((r) => r.name);
  return wanted ? wanted.filter((n) => names.includes(n)) : names.slice(0, 4);
}

/** Selection changes run one after another (a checkbox and the rig list's poll). */
let selecting = Promise.resolve();
function applySelection() {
  selecting = selecting.then(applySelectionNow);
  return selecting;
}

async function applySelectionNow() {
  const g = generation;
  const names = chosenNames();
  for (const name of [...rigs.keys()]) if (!names.includes(name)) removeRig(name);
  try {
    for (const name of names) {
      if (rigs.has(name)) continue;
      const info = available.find((r) => r.name === name);
      const mesh = rigMesh(await connection.request("getRigMesh", { rigId: info.rigId }));
      if (g !== generation) return;
      const view = new RigView(mesh);
      view.setWireframe(controls.wireframe);
      view.setHeatMap(controls.heatMap);
      view.setMarkersVisible(controls.markers);
      view.setPoseApplied(controls.poseApplied);
      rigs.set(name, { info, stream: new RigStream(info), view, hud: new Hud(hudParent, info), drawn: new RateCounter(), drawnLatency: new LatencyWindow() });
    }
    order = names.filter((n) => rigs.has(n));
    stage.setViews(order.map((n) => rigs.get(n).view));
    const shown = order.map((n) => rigs.get(n).info);
    const removed = available.filter((r) => !names.includes(r.name)).map((r) => r.rigId);
    if (removed.length > 0) await connection.request("unsubscribe", { rigIds: removed });
    if (shown.length === 0) return;
    const markerSourceIds = [...new Set(shown.map((r) => r.sourceId).filter((s) => s !== 0))];
    const result = await connection.request("subscribe", { rigIds: shown.map((r) => r.rigId), encoding, markerSourceIds, framesInFlight });
    if (g !== generation) return;
    for (const pose of result.restPoses) {
      const rig = [...rigs.values()].find((r) => r.info.rigId === pose.rigId);
      if (rig) rig.stream.rest = float32Array(pose.positions, 3 * pose.vertexCount, undefined, "RigRestPose.positions");
    }
  } catch (error) {
    if (g === generation) setStatus("down", error.message);
  }
}

function removeRig(name) {
  const rig = rigs.get(name);
  rig.view.dispose();
  rig.hud.remove();
  rigs.delete(name);
  // The columns lose it at once (a selection running meanwhile sets them anew).
  order = order.filter((n) => n !== name);
  stage.setViews(order.map((n) => rigs.get(n).view));
}

function teardown() {
  listSignature = "";
  for (const name of [...rigs.keys()]) removeRig(name);
  order = [];
  stage.setViews([]);
  sources.clear();
  paused = null;
  controls.setPaused(false);
}

/** Main-thread milliseconds spent per job, for the bench (window.facerelayViewer.state()). */
const busyMs = { receive: 0, draw: 0, render: 0 };

function receive(envelope, byteLength, arrivalMs, isPayloadDropped) {
  const t0 = performance.now();
  receiveEnvelope(envelope, byteLength, arrivalMs, isPayloadDropped);
  busyMs.receive += performance.now() - t0;
}

/** An envelope pushed by the daemon, received by the worker at `arrivalMs`. */
function receiveEnvelope(envelope, byteLength, arrivalMs, isPayloadDropped) {
  const { case: kind, value } = envelope.content;
  if (kind === "vertexFrame") {
    const rig = [...rigs.values()].find((r) => r.info.rigId === value.rigId);
    if (rig) rig.stream.add(value, byteLength, arrivalMs, !paused, isPayloadDropped);
  } else if (kind === "streamDescription") {
    const s = sources.get(value.sourceId) ?? {};
    sources.set(value.sourceId, { ...s, description: value });
  } else if (kind === "markerFrame") {
    const s = sources.get(value.sourceId);
    if (s?.description) s.frame = value;
  }
}

function draw(rig, frame) {
  const rest = rig.stream.rest ?? rig.view.mesh.rest;
  const positions = vertexPositions(frame, rest, rig.scratch ?? (rig.scratch = new Float32Array(rest.length)));
  rig.view.show(positions, frame.headPose ?? null);
  stage.invalidate();
  rig.shownSourceSequence = frame.sourceSequence;
  rig.drawn.tick(Date.now());
  if (!paused) rig.drawnLatency.add(frame.captureTimeNs ?? 0n, Date.now());
}

function drawMarkers() {
  for (const rig of rigs.values()) {
    const s = sources.get(rig.info.sourceId);
    if (!s?.frame || s.frame === rig.markerFrame) continue;
    rig.markerFrame = s.frame;
    rig.view.showMarkers(validMarkers(s.frame, unitFactor(s.description.unit, rig.info.unit)));
    stage.invalidate();
  }
}

let lastHudMs = 0;
function animate() {
  requestAnimationFrame(animate);
  const now = Date.now();
  const t0 = performance.now();
  try {
    for (const rig of rigs.values()) {
      if (!paused && rig.stream.newest) draw(rig, rig.stream.newest);
      rig.stream.newest = null;
    }
    if (!paused) drawMarkers();
  } catch (error) {
    console.error(error);
    setStatus("down", error.message);
  }
  const t1 = performance.now();
  busyMs.draw += t1 - t0;
  if (now - lastHudMs > 250) {
    lastHudMs = now;
    for (const rig of rigs.values()) rig.hud.update(rig.stream, rig.drawn.perSecond(now), rig.drawnLatency, now);
  }
  stage.render();
  busyMs.render += performance.now() - t1;
}

/** Pauses: the frames to step through are the source frames every shown rig kept (a rig
 *  that dropped one would show another instant beside the others). */
function pause() {
  const streams = order.map((n) => rigs.get(n).stream);
  const kept = streams.map((s) => new Set(s.history.map((f) => f.sourceSequence)));
  const sequences = streams.length === 0 ? []
    : streams[0].history.map((f) => f.sourceSequence).filter((q) => kept.every((k) => k.has(q)));
  paused = { sequences, index: sequences.length - 1 };
  controls.setPaused(true);
}

function resume() {
  paused = null;
  controls.setPaused(false);
}

/** Shows history frame `index` (of the first rig's history) on every rig; returns the
 *  first rig's largest displacement from rest, in its unit. */
function seek(index) {
  if (!paused || paused.sequences.length === 0) return null;
  paused.index = Math.max(0, Math.min(paused.sequences.length - 1, index));
  const sequence = paused.sequences[paused.index];
  for (const rig of rigs.values()) {
    const frame = rig.stream.historyFrame(sequence);
    if (frame) draw(rig, frame);
  }
  return rigs.get(order[0])?.view.displacement ?? null;
}

function step(delta) {
  if (paused) seek(paused.index + delta);
}

// For tests and scripts: the state, pause/step, and where each face moves on screen.
window.facerelayViewer = {
  state: () => ({
    isConnected: connection.isReady,
    busyMs: { ...busyMs },
    paused: paused ? { index: paused.index, length: paused.sequences.length } : null,
    rigs: order.map((name) => {
      const r = rigs.get(name), s = r.stream.stats, now = Date.now();
      return {
        name, rigId: r.info.rigId, vertexCount: r.info.vertexCount, frames: s.frames, bytes: s.bytes,
        framesPerSecond: s.framesPerSecond(now), drawnPerSecond: r.drawn.perSecond(now), drawn: r.drawn.total,
        latencyP50Ms: s.latencyP50Ms(), latencyP99Ms: s.latencyP99Ms(), gaps: s.gaps, missing: s.missing,
        drawnLatencyP50Ms: r.drawnLatency.p50Ms(), drawnLatencyP99Ms: r.drawnLatency.p99Ms(),
        displacement: r.view.displacement, markers: r.view.markerGeometry.drawRange.count,
        sourceSequence: r.shownSourceSequence === undefined ? null : Number(r.shownSourceSequence),
      };
    }),
  }),
  pause, resume, seek, step,
  movingRegion: (i, fraction = 0.5) => stage.movingRegion(i, fraction),
};

connection.start();
requestAnimationFrame(animate);
