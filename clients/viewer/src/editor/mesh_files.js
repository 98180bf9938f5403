// The meshes the editor opens, in the numbering of a rig built from them (a layout's
// "vertex" fields index it): an OBJ in its file's vertex order (core's OBJ reader), or a
// GLB written by `facerelay-rig export --mesh` / `--rig`, whose `_STREAM_VERTEX`
// attribute gives each glTF vertex's index in that numbering. Any other file is refused:
// read through Assimp, its numbering is read_mesh's (welding), which only the exporter
// writes down.

/** The message for a file the editor cannot number as a rig would. */
export function refusal(fileName, why) {
  return `${fileName}: ${why}. The editor opens an OBJ (its vertices in file order) or a GLB written by ` +
    "`facerelay-rig export --mesh HEAD_FILE --gltf OUT.glb`, which numbers the vertices as a rig built from HEAD_FILE does: run that first.";
}

/** "obj" or "glb" by the file name's extension; throws refusal() for anything else. */
export function meshFileKind(fileName) {
  const lower = fileName.toLowerCase().replace(/[?#].*$/, "");
  if (lower.endsWith(".obj")) return "obj";
  if (lower.endsWith(".glb")) return "glb";
  throw new Error(refusal(fileName, "not an OBJ or a GLB"));
}

/** A mesh as the editor draws it: { vertexCount, positions (Float32Array 3V), triangles
 *  (Uint32Array 3T, vertex indices), parts [{name, firstTriangle, triangleCount}], units
 *  ("m", "cm" or null: the file states none), source }. */
function editorMesh(positions, triangles, parts, units, source) {
  return { vertexCount: positions.length / 3, positions, triangles, parts, units, source };
}

/** Runs of equal names (one per face) as parts over `triangleCounts` triangles a face. */
function partRuns(faceNames, triangleCounts) {
  const parts = [];
  let first = 0;
  faceNames.forEach((name, f) => {
    const last = parts[parts.length - 1];
    if (last && last.name === name) last.triangleCount += triangleCounts[f];
    else parts.push({ name, firstTriangle: first, triangleCount: triangleCounts[f] });
    first += triangleCounts[f];
  });
  return parts.length > 0 ? parts : [{ name: "", firstTriangle: 0, triangleCount: 0 }];
}

/** An OBJ file's text: vertex i is the file's i-th `v` line; faces (`f`, 1-based or
 *  negative indices, `v/vt/vn` corners) become fans (c0, ci, ci+1) as core's
 *  drawable_mesh; parts are the runs of `usemtl`, else of `g`. Throws naming the line. */
export function parseObj(text, fileName = "mesh.obj") {
  const xyz = [];
  const triangles = [];
  const faceMaterials = [], faceGroups = [], faceTriangles = [];
  let material = "", group = "", hasMaterials = false;
  const lines = text.split("\n");
  for (let l = 0; l < lines.length; ++l) {
    const words = lines[l].trim().split(/\s+/);
    if (words[0] === "v") {
      const p = words.slice(1, 4).map(Number);
      if (p.length !== 3 || !p.every(Number.isFinite)) throw new Error(`${fileName}:${l + 1}: a vertex needs three numbers`);
      xyz.push(...p);
    } else if (words[0] === "f") {
      const corners = words.slice(1).map((w) => {
        const i = Number.parseInt(w.split("/")[0], 10);
        const v = i < 0 ? xyz.length / 3 + i : i - 1;
        if (!Number.isInteger(v) || v < 0) throw new Error(`${fileName}:${l + 1}: bad face corner '${w}'`);
        return v;
      });
      if (corners.length < 3) throw new Error(`${fileName}:${l + 1}: a face needs three corners`);
      for (let i = 1; i + 1 < corners.length; ++i) triangles.push(corners[0], corners[i], corners[i + 1]);
      faceMaterials.push(material);
      faceGroups.push(group);
      faceTriangles.push(corners.length - 2);
    } else if (words[0] === "usemtl") {
      material = words.slice(1).join(" ");
      hasMaterials = true;
    } else if (words[0] === "g") {
      group = words.slice(1).join(" ");
    }
  }
  const vertexCount = xyz.length / 3;
  const bad = triangles.find((v) => v >= vertexCount);
  if (bad !== undefined) throw new Error(`${fileName}: a face names vertex ${bad + 1}, the file has ${vertexCount}`);
  if (triangles.length === 0) throw new Error(`${fileName}: no faces`);
  const parts = partRuns(hasMaterials ? faceMaterials : faceGroups, faceTriangles);
  return editorMesh(new Float32Array(xyz), new Uint32Array(triangles), parts, null, "OBJ, file order");
}

/** The stream-numbered mesh of a GLB's primitives, each { name, positions (3 per glTF
 *  vertex, already placed by its node), streamVertex (one per glTF vertex, or null),
 *  index (3 per triangle, or null: the vertices in order) }. Vertex s of the result is
 *  every glTF vertex whose _STREAM_VERTEX is s (the first #V, then the seam copies).
 *  Throws refusal() when a primitive has no _STREAM_VERTEX, an Error when an index is
 *  not an integer or the indices leave a gap. */
export function streamMesh(primitives, fileName = "mesh.glb") {
  let count = 0;
  for (const p of primitives) {
    if (!p.streamVertex) {
      throw new Error(refusal(fileName, `primitive '${p.name}' has no _STREAM_VERTEX attribute (a glTF of another writer: its numbering would be read_mesh's welding)`));
    }
    for (const s of p.streamVertex) {
      if (!Number.isInteger(s) || s < 0) throw new Error(`${fileName}: _STREAM_VERTEX ${s} is not a vertex index`);
      count = Math.max(count, s + 1);
    }
  }
  if (primitives.length === 0) throw new Error(refusal(fileName, "no mesh in the file"));
  const positions = new Float32Array(3 * count);
  const seen = new Uint8Array(count);
  const triangles = [];
  const parts = [];
  for (const p of primitives) {
    p.streamVertex.forEach((s, i) => {
      if (seen[s]) return;
      seen[s] = 1;
      positions.set(p.positions.subarray(3 * i, 3 * i + 3), 3 * s);
    });
    const first = triangles.length / 3;
    const index = p.index ?? Array.from({ length: p.streamVertex.length }, (_, i) => i);
    for (const i of index) triangles.push(p.streamVertex[i]);
    parts.push({ name: p.name, firstTriangle: first, triangleCount: triangles.length / 3 - first });
  }
  const gap = seen.indexOf(0);
  if (gap >= 0) throw new Error(`${fileName}: no glTF vertex has _STREAM_VERTEX ${gap} (of ${count})`);
  return editorMesh(positions, new Uint32Array(triangles), parts, "m", "GLB, _STREAM_VERTEX");
}
