import { describe, expect, it } from "vitest";
import { rigMesh } from "../../src/mesh.js";
import { RigStream, timecodeText } from "../../src/rig_stream.js";
import { LengthUnit } from "../../src/gen/facerelay_pb.js";

const bytes = (typed) => new Uint8Array(typed.buffer);

describe("rig mesh", () => {
  it("reads rest positions, triangles and parts, with one part when none is given", () => {
    const mesh = rigMesh({ vertexCount: 3, triangleCount: 1, unit: LengthUnit.CENTIMETER,
      restPositions: bytes(new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0])), triangles: bytes(new Uint32Array([0, 1, 2])), parts: [] });
    expect(Array.from(mesh.triangles)).toEqual([0, 1, 2]);
    expect(mesh.rest[3]).toBe(1);
    expect(mesh.parts).toEqual([{ name: "", firstTriangle: 0, triangleCount: 1 }]);
  });
  it("refuses an index beyond the vertices and sizes that do not match the counts", () => {
    const base = { vertexCount: 3, triangleCount: 1, unit: LengthUnit.CENTIMETER, parts: [],
      restPositions: bytes(new Float32Array(9)) };
    expect(() => rigMesh({ ...base, triangles: bytes(new Uint32Array([0, 1, 3])) })).toThrow(/index 3 of triangle 0/);
    expect(() => rigMesh({ ...base, triangles: bytes(new Uint32Array([0, 1])) })).toThrow(/8 bytes, expected 12/);
  });
});

describe("rig stream", () => {
  it("keeps a bounded history while recording, and finds a frame by source sequence", () => {
    const stream = new RigStream({ rigId: 1 });
    for (let i = 1; i <= 300; ++i) {
      stream.add({ sequence: BigInt(i), sourceSequence: BigInt(10 * i), captureTimeNs: 0n, payload: new Uint8Array(6) }, 50, 1000 + i, i <= 280);
    }
    expect(stream.history.length).toBe(240);
    expect(stream.history.at(-1).sequence).toBe(280n); // paused after 280
    expect(stream.historyFrame(1000n).sequence).toBe(100n);
    expect(stream.historyFrame(1005n)).toBeNull(); // never another instant
    expect(stream.skipped).toBe(299); // none drawn in between
    expect(stream.stats.frames).toBe(300);
  });
  it("writes timecodes as HH:MM:SS:FF (; for drop frame)", () => {
    expect(timecodeText({ hours: 1, minutes: 2, seconds: 3, frames: 4, frameRate: 30 })).toBe("01:02:03:04");
    expect(timecodeText({ hours: 1, minutes: 2, seconds: 3, frames: 4, frameRate: 30, isDropFrame: true })).toBe("01:02:03;04");
    expect(timecodeText(undefined)).toBe("–");
  });
});
