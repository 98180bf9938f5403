import { describe, expect, it } from "vitest";
import { vertexNormals } from "../../src/normals.js";

describe("vertex normals", () => {
  it("gives a flat counter-clockwise quad the normal +z at every corner", () => {
    const positions = new Float32Array([0, 0, 0, 2, 0, 0, 2, 1, 0, 0, 1, 0]);
    const normals = vertexNormals(positions, new Uint32Array([0, 1, 2, 0, 2, 3]));
    for (let i = 0; i < 4; ++i) expect(Array.from(normals.subarray(3 * i, 3 * i + 3))).toEqual([0, 0, 1]);
  });
  it("points a regular tetrahedron's vertex normals outward, along the vertices", () => {
    const p = new Float32Array([1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1]);
    // counter-clockwise seen from outside
    const triangles = new Uint32Array([0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2]);
    const n = vertexNormals(p, triangles);
    for (let i = 0; i < 4; ++i) {
      const len = Math.hypot(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
      for (let k = 0; k < 3; ++k) expect(n[3 * i + k]).toBeCloseTo(p[3 * i + k] / len, 6);
    }
  });
  it("follows the surface when it moves (recomputed, not kept)", () => {
    const positions = new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0]);
    const triangles = new Uint32Array([0, 1, 2]);
    const out = vertexNormals(positions, triangles);
    positions.set([0, 0, 0, 0, 0, 1, 0, 1, 0]); // turned to the y-z plane: normal -x
    vertexNormals(positions, triangles, out);
    expect(Array.from(out.subarray(0, 3))).toEqual([-1, 0, 0]);
  });
});
