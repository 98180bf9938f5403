// The heat map toggle: each vertex coloured by its distance from the rest pose.

/** Writes RGB colours (Float32Array 3V, 0..1) for the distance of each vertex of
 *  `positions` from `rest` (both Float32Array 3V, one unit): blue at 0, through green
 *  and yellow, red at `fullScale` and beyond. Returns the largest distance. */
export function heatColors(positions, rest, fullScale, out) {
  let largest = 0;
  for (let i = 0; i < positions.length; i += 3) {
    const d = Math.hypot(positions[i] - rest[i], positions[i + 1] - rest[i + 1], positions[i + 2] - rest[i + 2]);
    if (d > largest) largest = d;
    if (!out) continue;
    const s = Math.min(1, d / fullScale);
    out[i] = Math.min(1, Math.max(0, 2 * s - 0.5));
    out[i + 1] = s < 0.5 ? 2 * s : 2 - 2 * s;
    out[i + 2] = Math.max(0, 1 - 2 * s);
  }
  return largest;
}

/** The largest distance of a vertex of `positions` from `rest`. */
export function largestDisplacement(positions, rest) {
  return heatColors(positions, rest, 1, null);
}
