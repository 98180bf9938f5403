import { describe, expect, it } from "vitest";
import { meshFileKind, parseObj, streamMesh } from "../../src/editor/mesh_files.js";
import { readGlb } from "../../src/editor/gltf_mesh.js";
import { nearestCorner } from "../../src/editor/snap.js";

describe("nearest-vertex snap", () => {
  // a right triangle of legs 2 in the z = 0 plane
  const positions = new Float32Array([0, 0, 0, 2, 0, 0, 0, 2, 0]);
  it("takes the corner nearest the hit point", () => {
    expect(nearestCorner(positions, [0, 1, 2], { x: 0.2, y: 0.3, z: 0 })).toBe(0);
    expect(nearestCorner(positions, [0, 1, 2], { x: 1.2, y: 0.3, z: 0 })).toBe(1);
    expect(nearestCorner(positions, [0, 1, 2], { x: 0.4, y: 1.5, z: 0 })).toBe(2);
    // the centroid (2/3, 2/3) is nearer to 0 (0.943) than to 1 or 2 (1.49)
    expect(nearestCorner(positions, [0, 1, 2], { x: 2 / 3, y: 2 / 3, z: 0 })).toBe(0);
  });
  it("returns the mesh's vertex index, not the corner's position in the triangle", () => {
    const mesh = new Float32Array([9, 9, 9, 0, 0, 0, 9, 9, 9, 2, 0, 0, 0, 2, 0]);
    expect(nearestCorner(mesh, [4, 1, 3], { x: 1.9, y: 0, z: 0 })).toBe(3);
    expect(nearestCorner(mesh, [4, 1, 3], { x: 0.1, y: 1.8, z: 0 })).toBe(4);
  });
});

describe("OBJ in file order", () => {
  it("numbers vertices by their v lines, fans polygons, parts by usemtl", () => {
    const text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nusemtl skin\nf 1/1/1 2/2/2 3/3/3 4/4/4\nusemtl eye\nf -4 5 3\n";
    const mesh = parseObj(text);
    expect(mesh.vertexCount).toBe(5);
    expect(Array.from(mesh.positions.subarray(12, 15))).toEqual([2, 0, 0]);
    expect(Array.from(mesh.triangles)).toEqual([0, 1, 2, 0, 2, 3, 1, 4, 2]);
    expect(mesh.parts).toEqual([{ name: "skin", firstTriangle: 0, triangleCount: 2 }, { name: "eye", firstTriangle: 2, triangleCount: 1 }]);
    expect(mesh.units).toBe(null);
  });
  it("refuses faces outside the vertices", () => {
    expect(() => parseObj("v 0 0 0\nf 1 2 3\n", "x.obj")).toThrow(/x.obj: a face names vertex 2, the file has 1/);
  });
  it("refuses other files, saying to export them", () => {
    expect(meshFileKind("head.OBJ")).toBe("obj");
    expect(meshFileKind("files/head.glb?x=1")).toBe("glb");
    expect(() => meshFileKind("head.fbx")).toThrow(/facerelay-rig export --mesh/);
  });
});

/** A GLB of a unit quad in two primitives ("skin": two triangles, "eye": one) on one
 *  vertex array of 5 glTF vertices: stream vertices 0..3, then a seam copy of vertex 2;
 *  node translation (10, 0, 0). `streamName` names the stream attribute. */
function quadGlb(streamName = "_STREAM_VERTEX") {
  const positions = [0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 1, 1, 0];
  const stream = [0, 1, 2, 3, 2];
  const skin = [0, 1, 2, 0, 2, 3];
  const eye = [1, 4, 3];
  const bin = new ArrayBuffer(4 * (positions.length + stream.length + skin.length + eye.length));
  new Float32Array(bin, 0, 15).set(positions);
  new Float32Array(bin, 60, 5).set(stream);
  new Uint32Array(bin, 80, 6).set(skin);
  new Uint32Array(bin, 104, 3).set(eye);
  const json = {
    asset: { version: "2.0" },
    scene: 0,
    scenes: [{ nodes: [0] }],
    nodes: [{ mesh: 0, translation: [10, 0, 0] }],
    meshes: [{ primitives: [
      { attributes: { POSITION: 0, [streamName]: 1 }, indices: 2, material: 0 },
      { attributes: { POSITION: 0, [streamName]: 1 }, indices: 3, material: 1 },
    ] }],
    materials: [{ name: "skin" }, { name: "eye" }],
    buffers: [{ byteLength: bin.byteLength }],
    bufferViews: [
      { buffer: 0, byteOffset: 0, byteLength: 60 },
      { buffer: 0, byteOffset: 60, byteLength: 20 },
      { buffer: 0, byteOffset: 80, byteLength: 24 },
      { buffer: 0, byteOffset: 104, byteLength: 12 },
    ],
    accessors: [
      { bufferView: 0, componentType: 5126, count: 5, type: "VEC3", min: [0, 0, 0], max: [1, 1, 0] },
      { bufferView: 1, componentType: 5126, count: 5, type: "SCALAR" },
      { bufferView: 2, componentType: 5125, count: 6, type: "SCALAR" },
      { bufferView: 3, componentType: 5125, count: 3, type: "SCALAR" },
    ],
  };
  let text = JSON.stringify(json);
  while (text.length % 4 !== 0) text += " ";
  const jsonBytes = new TextEncoder().encode(text);
  const total = 12 + 8 + jsonBytes.length + 8 + bin.byteLength;
  const glb = new ArrayBuffer(total);
  const view = new DataView(glb);
  view.setUint32(0, 0x46546c67, true);
  view.setUint32(4, 2, true);
  view.setUint32(8, total, true);
  view.setUint32(12, jsonBytes.length, true);
  view.setUint32(16, 0x4e4f534a, true);
  new Uint8Array(glb, 20).set(jsonBytes);
  const b = 20 + jsonBytes.length;
  view.setUint32(b, bin.byteLength, true);
  view.setUint32(b + 4, 0x004e4942, true);
  new Uint8Array(glb, b + 8).set(new Uint8Array(bin));
  return glb;
}

describe("GLB through _STREAM_VERTEX", () => {
  it("gives the stream's vertices, the seam copy joined, placed by the node", async () => {
    const mesh = await readGlb(quadGlb(), "quad.glb");
    expect(mesh.vertexCount).toBe(4);
    expect(Array.from(mesh.positions)).toEqual([10, 0, 0, 11, 0, 0, 11, 1, 0, 10, 1, 0]);
    // the eye's triangle (1, copy of 2, 3) in stream numbering
    expect(Array.from(mesh.triangles)).toEqual([0, 1, 2, 0, 2, 3, 1, 2, 3]);
    expect(mesh.parts).toEqual([{ name: "skin", firstTriangle: 0, triangleCount: 2 }, { name: "eye", firstTriangle: 2, triangleCount: 1 }]);
    expect(mesh.units).toBe("m");
  });
  it("refuses a glTF without the attribute, saying to export it", async () => {
    await expect(readGlb(quadGlb("_OTHER"), "other.glb")).rejects.toThrow(/no _STREAM_VERTEX.*facerelay-rig export --mesh/);
  });
  it("refuses stream indices with a gap or not integers", () => {
    const p = { name: "", positions: new Float32Array(9), index: null };
    expect(() => streamMesh([{ ...p, streamVertex: [0, 2, 2] }])).toThrow(/no glTF vertex has _STREAM_VERTEX 1/);
    expect(() => streamMesh([{ ...p, streamVertex: [0, 0.5, 1] }])).toThrow(/0.5 is not a vertex index/);
  });
});
