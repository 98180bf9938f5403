import { describe, expect, it } from "vitest";
import { create } from "@bufbuild/protobuf";
import { VertexEncoding, VertexFrameSchema } from "../../src/gen/facerelay_pb.js";
import { applyHeadPose, deltaInt16Positions, float32Positions, validMarkers, vertexPositions } from "../../src/decoders.js";

function littleEndianFloats(values, offset = 0) {
  const bytes = new Uint8Array(offset + 4 * values.length);
  const view = new DataView(bytes.buffer);
  values.forEach((v, i) => view.setFloat32(offset + 4 * i, v, true));
  return bytes.subarray(offset);
}

describe("float32 payloads", () => {
  it("decodes V x 3 little-endian floats, also at an odd byte offset", () => {
    const values = [1.5, -2.25, 3, 0.125, 1e-3, -7];
    expect(Array.from(float32Positions(littleEndianFloats(values), 2))).toEqual(values.map(Math.fround));
    expect(Array.from(float32Positions(littleEndianFloats(values, 1), 2))).toEqual(values.map(Math.fround));
  });
  it("refuses a payload of the wrong size, naming the sizes", () => {
    expect(() => float32Positions(new Uint8Array(20), 2)).toThrow(/20 bytes, expected 24/);
  });
});

describe("delta-int16 payloads", () => {
  it("reconstructs positions within scale/2 of the originals", () => {
    const rest = new Float32Array([0, 0, 0, 10, -5, 2.5, 1.25, 3.5, -8]);
    const truth = rest.map((r, i) => r + Math.sin(i) * 0.8);
    const scale = 0.01;
    const bytes = new Uint8Array(2 * rest.length);
    const view = new DataView(bytes.buffer);
    truth.forEach((t, i) => view.setInt16(2 * i, Math.round((t - rest[i]) / scale), true));
    const decoded = deltaInt16Positions(bytes, rest, scale);
    let worst = 0;
    decoded.forEach((d, i) => { worst = Math.max(worst, Math.abs(d - truth[i])); });
    expect(worst).toBeLessThanOrEqual(scale / 2 + 1e-6);
    expect(worst).toBeGreaterThan(0); // quantized, not copied
  });
  it("goes through vertexPositions by the frame's encoding, and needs the rest pose", () => {
    const rest = new Float32Array([1, 2, 3]);
    const payload = new Uint8Array(6);
    new DataView(payload.buffer).setInt16(2, -100, true);
    const frame = create(VertexFrameSchema, { rigId: 4, vertexCount: 1, encoding: VertexEncoding.DELTA_INT16, scale: 0.5, payload });
    expect(Array.from(vertexPositions(frame, rest))).toEqual([1, -48, 3]);
    expect(() => vertexPositions(frame, null)).toThrow(/rest pose/);
  });
  it("refuses a non-positive scale and a short payload", () => {
    expect(() => deltaInt16Positions(new Uint8Array(6), new Float32Array(3), 0)).toThrow(/scale/);
    expect(() => deltaInt16Positions(new Uint8Array(4), new Float32Array(3), 1)).toThrow(/4 bytes, expected 6/);
  });
});

describe("head pose", () => {
  it("applies p' = R p + t with a 90 degree turn about z", () => {
    const s = Math.SQRT1_2;
    const pose = { rotation: { w: s, x: 0, y: 0, z: s }, translation: { x: 10, y: 0, z: -1 } };
    const out = applyHeadPose(new Float32Array([1, 0, 0, 0, 2, 3]), pose);
    const expected = [10, 1, -1, 8, 0, 2];
    out.forEach((v, i) => expect(v).toBeCloseTo(expected[i], 5));
  });
  it("normalises the quaternion and treats a missing pose as the identity", () => {
    const pose = { rotation: { w: 2, x: 0, y: 0, z: 0 }, translation: { x: 0, y: 0, z: 0 } };
    expect(Array.from(applyHeadPose(new Float32Array([1, 2, 3]), pose))).toEqual([1, 2, 3]);
    expect(Array.from(applyHeadPose(new Float32Array([1, 2, 3]), null))).toEqual([1, 2, 3]);
  });
});

describe("markers", () => {
  it("keeps valid markers only (LSB-first validity) and converts the unit", () => {
    const positions = littleEndianFloats([1, 1, 1, 2, 2, 2, 3, 3, 3]);
    const frame = { markerCount: 3, positions, validity: new Uint8Array([0b101]) };
    expect(Array.from(validMarkers(frame, 0.1))).toEqual([1, 1, 1, 3, 3, 3].map((v) => Math.fround(Math.fround(v) * 0.1)));
  });
});
