// Reconnection delays after the daemon went away.

/** The delay in milliseconds before reconnection attempt `attempt` (0, 1, 2 ...):
 *  doubling from `firstMs`, at most `maxMs`. */
export function backoffDelayMs(attempt, firstMs = 250, maxMs = 5000) {
  return Math.min(maxMs, firstMs * 2 ** Math.min(attempt, 30));
}
