// Measures the viewer in headless Chromium (software GL): for the rigs named, frames
// received and drawn per second, bytes per second per rig on the WebSocket, and the
// latency the HUD shows, over a window after a warm-up. Prints one JSON object.
//   node tests/bench.mjs --url URL --rigs a,b [--seconds 10] [--encoding int16|float32]
//                        [--in-flight N] [--screenshot FILE.png] [--heat-map-screenshot FILE.png]
// --in-flight N: the viewer's flow control (frames_in_flight; 0 turns it off) [the viewer's 2]
import { launchChromium, waitForState } from "./chromium.mjs";

const args = Object.fromEntries(process.argv.slice(2).reduce((pairs, a, i, all) => (a.startsWith("--") ? [...pairs, [a.slice(2), all[i + 1]]] : pairs), []));
const names = (args.rigs ?? "").split(",").filter(Boolean);
const seconds = Number(args.seconds ?? 10);
if (!args.url || names.length === 0 || !(seconds > 0)) {
  console.error("usage: bench.mjs --url URL --rigs a,b [--seconds S] [--encoding int16|float32]");
  process.exit(2);
}
const browser = await launchChromium({ width: Number(args.width ?? 960), height: Number(args.height ?? 540) });
const { page } = browser;
const url = `${args.url}?rigs=${names.join(",")}${args.extra ?? ""}${args.encoding === "float32" ? "&encoding=float32" : ""}` +
  (args["in-flight"] !== undefined ? `&in_flight=${Number(args["in-flight"])}` : "");
await page.goto(url);
await waitForState(page, (s) => s.rigs.length === names.length && s.rigs.every((r) => r.frames >= 60), `${names.length} rigs with 60 frames`, 120000);
await page.waitForTimeout(2000);
const snapshot = () => page.evaluate(() => window.facerelayViewer.state());
const a = await snapshot();
const t0 = Date.now();
await page.waitForTimeout(1000 * seconds);
const b = await snapshot();
const s = (Date.now() - t0) / 1000;
const rigs = b.rigs.map((r, i) => ({
  name: r.name,
  vertices: r.vertexCount,
  receivedPerSecond: +((r.frames - a.rigs[i].frames) / s).toFixed(1),
  drawnPerSecond: +((r.drawn - a.rigs[i].drawn) / s).toFixed(1),
  bytesPerSecond: Math.round((r.bytes - a.rigs[i].bytes) / s),
  hudLatencyP50Ms: +r.latencyP50Ms.toFixed(1),
  hudLatencyP99Ms: +r.latencyP99Ms.toFixed(1),
  hudToDrawP50Ms: +r.drawnLatencyP50Ms.toFixed(1),
  hudToDrawP99Ms: +r.drawnLatencyP99Ms.toFixed(1),
  gaps: r.gaps - a.rigs[i].gaps,
}));
const busy = Object.fromEntries(Object.keys(b.busyMs).map((k) => [k, +(((b.busyMs[k] - a.busyMs[k]) / s) / 10).toFixed(1)]));
if (args.screenshot) await page.screenshot({ path: args.screenshot });
if (args["heat-map-screenshot"]) {
  await page.click("#heatmap");
  await page.waitForTimeout(1000);
  await page.screenshot({ path: args["heat-map-screenshot"] });
}
console.log(JSON.stringify({ seconds: +s.toFixed(1), rigs, mainThreadBusyPercent: busy }));
await browser.close();
