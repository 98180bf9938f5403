// A stand-in for facerelayd's HTTP port during development: serves dist/ and speaks the
// protocol on /ws (Hello/Welcome, list_rigs, get_rig_mesh, subscribe with float32 or
// delta-int16, marker frames) for two synthetic rigs — spheres of radius 10 cm whose
// "jaw" (the lower front) opens for 1 s every 2 s, at 60 Hz.
//   node tests/fake_daemon.mjs [port]     prints "fake-daemon listening http=<port>"
import { createServer } from "node:http";
import { readFile } from "node:fs/promises";
import { extname, join, normalize } from "node:path";
import { fileURLToPath } from "node:url";
import { WebSocketServer } from "ws";
import { decodeEnvelope, encodeEnvelope } from "../src/envelope.js";
import { LengthUnit, StatusCode, VertexEncoding } from "../src/gen/facerelay_pb.js";

const dist = fileURLToPath(new URL("../dist/", import.meta.url));
const types = { ".html": "text/html", ".js": "text/javascript", ".css": "text/css", ".png": "image/png" };

function sphere(rings, segments, radius) {
  const p = [], t = [];
  for (let i = 0; i <= rings; ++i) {
    const phi = (Math.PI * i) / rings;
    for (let j = 0; j < segments; ++j) {
      const th = (2 * Math.PI * j) / segments;
      p.push(radius * Math.sin(phi) * Math.sin(th), radius * Math.cos(phi), radius * Math.sin(phi) * Math.cos(th));
    }
  }
  for (let i = 0; i < rings; ++i) for (let j = 0; j < segments; ++j) {
    const a = i * segments + j, b = i * segments + ((j + 1) % segments), c = a + segments, d = b + segments;
    t.push(a, c, b, b, c, d);
  }
  return { rest: new Float32Array(p), triangles: new Uint32Array(t) };
}

const mesh = sphere(48, 64, 10); // cm
const rigs = [1, 2].map((id) => ({ rigId: id, name: `fake_${id}`, vertexCount: mesh.rest.length / 3, unit: LengthUnit.CENTIMETER, sourceId: 1, isCalibrated: true }));
const bytesOf = (typed) => new Uint8Array(typed.buffer.slice(0));

function positionsAt(ms) {
  const open = (Math.floor(ms / 1000) % 2) * 1;
  const out = new Float32Array(mesh.rest);
  for (let i = 0; i < out.length; i += 3) {
    if (out[i + 1] < -2 && out[i + 2] > 3) out[i + 1] -= 3 * open;
  }
  return out;
}

const server = createServer(async (req, res) => {
  const path = normalize(new URL(req.url, "http://x").pathname).replace(/^\/+/, "") || "index.html";
  try {
    const body = await readFile(join(dist, path));
    res.writeHead(200, { "content-type": types[extname(path)] ?? "application/octet-stream" }).end(body);
  } catch {
    res.writeHead(404).end("not found");
  }
});
const wss = new WebSocketServer({ server, path: "/ws" });
wss.on("connection", (ws) => {
  let subscription = null;
  const send = (content) => ws.send(encodeEnvelope({ content }));
  const reply = (requestId, result) => send({ case: "reply", value: { requestId, status: StatusCode.OK, result } });
  ws.on("message", (data) => {
    const { case: kind, value } = decodeEnvelope(new Uint8Array(data)).content;
    if (kind === "hello") return send({ case: "welcome", value: { protocolVersion: 1, serverName: "fake-daemon", maxMessageSize: 1 << 20 } });
    if (kind !== "request") return;
    const { requestId, command } = value;
    if (command.case === "listRigs") reply(requestId, { case: "listRigs", value: { rigs } });
    else if (command.case === "getRigMesh") {
      reply(requestId, { case: "getRigMesh", value: { rigId: command.value.rigId, vertexCount: mesh.rest.length / 3, unit: LengthUnit.CENTIMETER,
        restPositions: bytesOf(mesh.rest), triangleCount: mesh.triangles.length / 3, triangles: bytesOf(mesh.triangles),
        parts: [{ name: "M_Face", firstTriangle: 0, triangleCount: mesh.triangles.length / 3 }] } });
    } else if (command.case === "subscribe") {
      subscription = command.value;
      const restPoses = subscription.encoding === VertexEncoding.DELTA_INT16
        ? subscription.rigIds.map((rigId) => ({ rigId, vertexCount: mesh.rest.length / 3, positions: bytesOf(mesh.rest) })) : [];
      reply(requestId, { case: "subscribe", value: { restPoses } });
      if (subscription.markerSourceIds.includes(1)) {
        send({ case: "streamDescription", value: { sourceId: 1, revision: 1, sourceName: "fake", markerNames: ["a", "b", "c"], unit: LengthUnit.MILLIMETER, frameRateHz: 60 } });
      }
    } else reply(requestId, undefined);
  });
  let sequence = 0n;
  const timer = setInterval(() => {
    if (!subscription) return;
    ++sequence;
    const now = Date.now();
    const positions = positionsAt(now);
    const int16 = subscription.encoding === VertexEncoding.DELTA_INT16;
    let payload = bytesOf(positions), scale = 0;
    if (int16) {
      scale = 0.001;
      const q = new Int16Array(positions.length);
      for (let i = 0; i < q.length; ++i) q[i] = Math.round((positions[i] - mesh.rest[i]) / scale);
      payload = bytesOf(q);
    }
    for (const rigId of subscription.rigIds) {
      send({ case: "vertexFrame", value: { rigId, sequence, sourceSequence: sequence, captureTimeNs: BigInt(now) * 1000000n,
        publishTimeNs: BigInt(now) * 1000000n, headPose: { rotation: { w: 1 }, translation: {} }, vertexCount: positions.length / 3,
        encoding: int16 ? VertexEncoding.DELTA_INT16 : VertexEncoding.FLOAT32, scale, payload,
        timecode: { hours: 1, seconds: Math.floor(now / 1000) % 60, frames: Number(sequence % 60n), frameRate: 60 } } });
    }
    if (subscription.markerSourceIds.includes(1)) {
      send({ case: "markerFrame", value: { sourceId: 1, descriptionRevision: 1, sequence, captureTimeNs: BigInt(now) * 1000000n, markerCount: 3,
        positions: bytesOf(new Float32Array([0, 0, 100, 50, 0, 87, -50, 0, 87])), validity: new Uint8Array([0b111]) } });
    }
  }, 1000 / 60);
  ws.on("close", () => clearInterval(timer));
});
server.listen(Number(process.argv[2] ?? 0), "127.0.0.1", () => {
  console.log(`fake-daemon listening http=${server.address().port}`);
});
