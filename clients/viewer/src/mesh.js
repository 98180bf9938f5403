// GetRigMeshResult → the arrays a renderer needs (rig unit, head frame).
import { float32Array, uint32Array } from "./decoders.js";

/** { vertexCount, unit, rest (Float32Array 3V), triangles (Uint32Array 3T), parts
 *  [{name, firstTriangle, triangleCount}] } of a GetRigMeshResult; throws an Error
 *  naming the field when a size does not match the counts. */
export function rigMesh(result) {
  const v = result.vertexCount, t = result.triangleCount;
  const rest = float32Array(result.restPositions, 3 * v, undefined, "GetRigMeshResult.rest_positions");
  const triangles = uint32Array(result.triangles, 3 * t, "GetRigMeshResult.triangles");
  for (let i = 0; i < triangles.length; ++i) {
    if (triangles[i] >= v) {
      throw new Error(`GetRigMeshResult.triangles: index ${triangles[i]} of triangle ${Math.floor(i / 3)} is not below ${v} vertices`);
    }
  }
  const parts = result.parts.length > 0
    ? result.parts.map((p) => ({ name: p.name, firstTriangle: p.firstTriangle, triangleCount: p.triangleCount }))
    : [{ name: "", firstTriangle: 0, triangleCount: t }];
  return { vertexCount: v, unit: result.unit, rest, triangles, parts };
}
