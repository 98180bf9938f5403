// Vertex and marker payloads of the protocol: little-endian float32 / int16 arrays in
// protobuf `bytes`, and the head pose that puts stabilised vertices back in capture space.
import { VertexEncoding } from "./gen/facerelay_pb.js";

const isLittleEndian = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

/** `bytes` (Uint8Array, any alignment) as `count` little-endian float32s, copied into
 *  `out` (Float32Array of at least `count`, allocated when omitted). Throws when `bytes`
 *  does not hold exactly 4·count bytes; `what` names the field in the message. */
export function float32Array(bytes, count, out = new Float32Array(count), what = "payload") {
  if (bytes.byteLength !== 4 * count) {
    throw new Error(`${what}: ${bytes.byteLength} bytes, expected ${4 * count} (${count} float32)`);
  }
  if (isLittleEndian) {
    new Uint8Array(out.buffer, out.byteOffset, 4 * count).set(bytes);
  } else {
    const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    for (let i = 0; i < count; ++i) out[i] = view.getFloat32(4 * i, true);
  }
  return out;
}

/** `bytes` as `count` little-endian uint32s (triangle indices), copied. */
export function uint32Array(bytes, count, what = "triangles") {
  if (bytes.byteLength !== 4 * count) {
    throw new Error(`${what}: ${bytes.byteLength} bytes, expected ${4 * count} (${count} uint32)`);
  }
  const out = new Uint32Array(count);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  for (let i = 0; i < count; ++i) out[i] = view.getUint32(4 * i, true);
  return out;
}

/** VERTEX_ENCODING_FLOAT32: V × 3 float32 → positions (Float32Array 3V). */
export function float32Positions(payload, vertexCount, out) {
  return float32Array(payload, 3 * vertexCount, out, "VertexFrame.payload (float32)");
}

/** VERTEX_ENCODING_DELTA_INT16: position = rest + scale × q for each of the V × 3
 *  little-endian int16 q; `rest` is the rig's rest pose (Float32Array 3V, rig unit),
 *  `scale` the step in the rig's unit. Error at most scale / 2 per coordinate. */
export function deltaInt16Positions(payload, rest, scale, out = new Float32Array(rest.length)) {
  const n = rest.length;
  if (payload.byteLength !== 2 * n) {
    throw new Error(`VertexFrame.payload (delta-int16): ${payload.byteLength} bytes, expected ${2 * n} for ${n / 3} vertices`);
  }
  if (!(scale > 0) || !Number.isFinite(scale)) {
    throw new Error(`VertexFrame.scale: ${scale} is not a positive step`);
  }
  const view = new DataView(payload.buffer, payload.byteOffset, payload.byteLength);
  for (let i = 0; i < n; ++i) out[i] = rest[i] + scale * view.getInt16(2 * i, true);
  return out;
}

/** A VertexFrame's positions (Float32Array 3V, rig unit, head frame), whatever its
 *  encoding. `rest` is needed for delta-int16 only. */
export function vertexPositions(frame, rest, out) {
  const v = frame.vertexCount;
  switch (frame.encoding) {
    case VertexEncoding.FLOAT32:
    case VertexEncoding.UNSPECIFIED:
      return float32Positions(frame.payload, v, out);
    case VertexEncoding.DELTA_INT16:
      if (!rest || rest.length !== 3 * v) {
        throw new Error(`VertexFrame of rig ${frame.rigId}: delta-int16 needs the rest pose of ${v} vertices`);
      }
      return deltaInt16Positions(frame.payload, rest, frame.scale, out);
    default:
      throw new Error(`VertexFrame of rig ${frame.rigId}: unknown encoding ${frame.encoding}`);
  }
}

/** The rotation matrix (row-major 9 numbers) of the quaternion w + xi + yj + zk,
 *  normalised first; the identity for a missing or zero quaternion. */
export function rotationMatrix(q) {
  let w = q?.w ?? 1, x = q?.x ?? 0, y = q?.y ?? 0, z = q?.z ?? 0;
  const norm = Math.hypot(w, x, y, z);
  if (!(norm > 0)) return [1, 0, 0, 0, 1, 0, 0, 0, 1];
  w /= norm; x /= norm; y /= norm; z /= norm;
  return [
    1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
  ];
}

/** p' = R p + t for each point of `positions` (Float32Array 3N): stabilised head-frame
 *  vertices back into capture space by VertexFrame.head_pose. `out` may be `positions`. */
export function applyHeadPose(positions, pose, out = new Float32Array(positions.length)) {
  const r = rotationMatrix(pose?.rotation);
  const t = pose?.translation ?? { x: 0, y: 0, z: 0 };
  for (let i = 0; i < positions.length; i += 3) {
    const x = positions[i], y = positions[i + 1], z = positions[i + 2];
    out[i] = r[0] * x + r[1] * y + r[2] * z + t.x;
    out[i + 1] = r[3] * x + r[4] * y + r[5] * z + t.y;
    out[i + 2] = r[6] * x + r[7] * y + r[8] * z + t.z;
  }
  return out;
}

/** A MarkerFrame's valid markers as a compact Float32Array 3K (K valid markers) in the
 *  source's unit times `factor` (the source-to-rig unit factor). */
export function validMarkers(frame, factor = 1) {
  const m = frame.markerCount;
  const all = float32Array(frame.positions, 3 * m, undefined, "MarkerFrame.positions");
  if (frame.validity.byteLength !== Math.ceil(m / 8)) {
    throw new Error(`MarkerFrame.validity: ${frame.validity.byteLength} bytes, expected ${Math.ceil(m / 8)} for ${m} markers`);
  }
  const out = new Float32Array(3 * m);
  let k = 0;
  for (let i = 0; i < m; ++i) {
    if (!((frame.validity[i >> 3] >> (i & 7)) & 1)) continue;
    out[3 * k] = all[3 * i] * factor;
    out[3 * k + 1] = all[3 * i + 1] * factor;
    out[3 * k + 2] = all[3 * i + 2] * factor;
    ++k;
  }
  return out.subarray(0, 3 * k);
}
