// Per-vertex normals of a deforming triangle mesh, recomputed every frame.

/** Area-weighted vertex normals: each vertex gets the normalised sum of the cross
 *  products (b - a) × (c - a) of its triangles (counter-clockwise seen from outside gives
 *  outward normals). positions: Float32Array 3V; triangles: Uint32Array 3T of vertex
 *  indices; out: Float32Array 3V, overwritten. A vertex of no triangle, or of degenerate
 *  ones only, gets (0, 0, 0). */
export function vertexNormals(positions, triangles, out = new Float32Array(positions.length)) {
  out.fill(0);
  for (let t = 0; t < triangles.length; t += 3) {
    const a = 3 * triangles[t], b = 3 * triangles[t + 1], c = 3 * triangles[t + 2];
    const ux = positions[b] - positions[a], uy = positions[b + 1] - positions[a + 1], uz = positions[b + 2] - positions[a + 2];
    const vx = positions[c] - positions[a], vy = positions[c + 1] - positions[a + 1], vz = positions[c + 2] - positions[a + 2];
    const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    out[a] += nx; out[a + 1] += ny; out[a + 2] += nz;
    out[b] += nx; out[b + 1] += ny; out[b + 2] += nz;
    out[c] += nx; out[c + 1] += ny; out[c + 2] += nz;
  }
  for (let i = 0; i < out.length; i += 3) {
    const len = Math.hypot(out[i], out[i + 1], out[i + 2]);
    if (len > 0) { out[i] /= len; out[i + 1] /= len; out[i + 2] /= len; }
  }
  return out;
}
