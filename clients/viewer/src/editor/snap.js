// Snapping a point of the surface to a vertex: the nearest corner of the triangle the
// pointer's ray hit (what the editor does while a marker is dragged).

/** Of the corners `a`, `b`, `c` (vertex indices into `positions`, 3 floats a vertex),
 *  the one nearest to `point` ({x, y, z}, the same unit); ties go to the first. */
export function nearestCorner(positions, [a, b, c], point) {
  let best = a, bestDistance = Infinity;
  for (const v of [a, b, c]) {
    const dx = positions[3 * v] - point.x, dy = positions[3 * v + 1] - point.y, dz = positions[3 * v + 2] - point.z;
    const d = dx * dx + dy * dy + dz * dz;
    if (d < bestDistance) { best = v; bestDistance = d; }
  }
  return best;
}
