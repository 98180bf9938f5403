// The viewer in headless Chromium against a running daemon (started by the caller):
//   node tests/browser_test.mjs --url http://127.0.0.1:PORT/ --out DIR --daemon-pid PID
//                               [--min-fps N]   (default 25; 0 records the rate unchecked)
// Subscribes to the daemon's first two rigs, waits for 60 frames of each, pauses and steps
// through the kept frames to find the most neutral and the widest jaw opening, screenshots
// both, and checks: the mouth region's pixels differ between them (each rig), the HUD shows
// more than 25 frames/s, no console error, and the disconnected message once the daemon is
// killed. Screenshots and result.json go to DIR. Exits 1 with the reasons on failure.
import { mkdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { PNG } from "pngjs";
import { launchChromium, waitForState } from "./chromium.mjs";

const args = Object.fromEntries(process.argv.slice(2).reduce((pairs, a, i, all) => (a.startsWith("--") ? [...pairs, [a.slice(2), all[i + 1]]] : pairs), []));
if (!args.url || !args.out || !args["daemon-pid"]) {
  console.error("usage: browser_test.mjs --url URL --out DIR --daemon-pid PID");
  process.exit(2);
}
mkdirSync(args.out, { recursive: true });
const failures = [];
const check = (ok, message) => { if (!ok) failures.push(message); console.log(`${ok ? "ok  " : "FAIL"} ${message}`); };

/** Fraction of the pixels of `rect` (CSS pixels) that differ by more than 24 levels in
 *  any channel between two PNG screenshots of the same size. */
function differingFraction(a, b, rect) {
  const x0 = Math.max(0, Math.floor(rect.x)), y0 = Math.max(0, Math.floor(rect.y));
  const x1 = Math.min(a.width, Math.ceil(rect.x + rect.width)), y1 = Math.min(a.height, Math.ceil(rect.y + rect.height));
  let differing = 0, total = 0;
  for (let y = y0; y < y1; ++y) for (let x = x0; x < x1; ++x) {
    const i = 4 * (y * a.width + x);
    const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]), Math.abs(a.data[i + 2] - b.data[i + 2]));
    if (d > 24) ++differing;
    ++total;
  }
  return total === 0 ? 0 : differing / total;
}

const browser = await launchChromium({ width: 960, height: 540 }); // software GL: fewer pixels, more frames
const { page } = browser;
const consoleErrors = [];
let daemonKilled = false;
page.on("console", (m) => { if (m.type() === "error") consoleErrors.push({ text: m.text(), afterKill: daemonKilled }); });
page.on("pageerror", (e) => consoleErrors.push({ text: `page error: ${e.message}`, afterKill: daemonKilled }));
const result = {};
try {
  await page.goto(args.url);
  // 1. two rigs, 60 frames each
  let state = await waitForState(page, (s) => s.rigs.length >= 2 && s.rigs.every((r) => r.frames >= 60), "two rigs with 60 frames each", 60000);
  result.rigs = state.rigs.map((r) => ({ name: r.name, vertexCount: r.vertexCount }));
  check(state.rigs.length >= 2, `subscribed to ${state.rigs.length} rigs: ${state.rigs.map((r) => r.name).join(", ")}`);
  // keep enough history for a whole loop of the take (the caller replays 100 frames of a
  // 30 Hz take: 3.3 s; the viewer keeps 240 frames)
  await page.waitForTimeout(3000);

  // 2. pause, step through the history: the most neutral and the widest-open frame
  await page.click("#pause");
  state = await waitForState(page, (s) => s.paused !== null, "paused");
  const n = state.paused.length;
  const displacement = [];
  for (let i = 0; i < n; ++i) displacement.push(await page.evaluate((k) => window.facerelayViewer.seek(k), i));
  const neutral = displacement.indexOf(Math.min(...displacement));
  const open = displacement.indexOf(Math.max(...displacement));
  result.history = { frames: n, neutral: { index: neutral, displacement: displacement[neutral] }, open: { index: open, displacement: displacement[open] } };
  // the frames every rig kept (each rig's queue drops its oldest frames when the browser
  // falls behind): enough to hold the loop's neutral start and its open jaw
  check(n >= 10, `paused with ${n} frames (kept by both rigs) to step through`);
  check(displacement[open] > 3 * displacement[neutral] && displacement[open] > 0.3,
    `the take opens the jaw: largest distance from rest ${displacement[open].toFixed(2)} (frame ${open}) against ${displacement[neutral].toFixed(2)} (frame ${neutral}), rig units`);

  await page.evaluate((k) => window.facerelayViewer.seek(k), neutral + 1);
  await page.click("#step-back"); // the step button: back to the neutral frame
  state = await waitForState(page, (s) => s.paused.index === neutral, "step back to the neutral frame", 5000);
  await page.waitForTimeout(200);
  const neutralPng = await page.screenshot({ path: join(args.out, "neutral.png") });
  await page.evaluate((k) => window.facerelayViewer.seek(k), open);
  await page.waitForTimeout(200);
  const openPng = await page.screenshot({ path: join(args.out, "jaw_open.png") });
  // The mouth region, from the projected mesh: the screen box of the vertices that moved
  // more than half the largest distance from rest in the jaw-open frame (the jaw and lower
  // lip), padded by 10 px. Computed per rig, in its own column.
  const a = PNG.sync.read(neutralPng), b = PNG.sync.read(openPng);
  result.mouth = [];
  for (let i = 0; i < 2; ++i) {
    const r = await page.evaluate((k) => window.facerelayViewer.movingRegion(k, 0.5), i);
    check(r !== null && r.width > 2 && r.height > 2, `rig ${i}: mouth region on screen ${JSON.stringify(r)}`);
    if (!r) continue;
    const padded = { x: r.x - 10, y: r.y - 10, width: r.width + 20, height: r.height + 20 };
    const fraction = differingFraction(a, b, padded);
    result.mouth.push({ region: padded, differing: fraction });
    check(fraction > 0.05, `rig ${i}: ${(100 * fraction).toFixed(1)}% of the mouth region's pixels differ between the neutral and the jaw-open frame (> 5%)`);
  }

  // 3. live again: the HUD's frame rate (frames the viewer's worker received in the last
  // second, of the take's 30), read every 0.5 s for up to 10 s: each rig's best reading must
  // exceed 25.
  await page.click("#pause");
  const best = [];
  for (let k = 0; k < 20 && !(best.length >= 2 && best.every((f) => f > 25)); ++k) {
    await page.waitForTimeout(500);
    const texts = await page.$$eval(".hud [data-key=fps]", (els) => els.map((e) => e.textContent));
    texts.forEach((t, i) => { best[i] = Math.max(best[i] ?? 0, Number(t)); });
  }
  result.hudFramesPerSecond = best;
  const minFps = Number(args["min-fps"] ?? 25);
  if (minFps > 0) {
    check(best.length >= 2 && best.every((f) => f > minFps), `HUD frames/s ${best.join(", ")} (each > ${minFps})`);
  } else {
    console.log(`---- HUD frames/s ${best.join(", ")} (recorded, not checked: --min-fps 0)`);
  }
  await page.click("#heatmap");
  await page.waitForTimeout(500);
  await page.screenshot({ path: join(args.out, "heat_map.png") });
  await page.click("#heatmap");
  result.state = await page.evaluate(() => window.facerelayViewer.state());

  // 4. the daemon goes away
  daemonKilled = true;
  process.kill(Number(args["daemon-pid"]), "SIGKILL");
  try {
    await page.waitForSelector("#status.down", { timeout: 15000 });
    const text = await page.textContent("#status");
    check(/disconnected/i.test(text), `after the daemon was killed: "${text}"`);
  } catch {
    check(false, "no disconnected message 15 s after the daemon was killed");
  }
  await page.screenshot({ path: join(args.out, "disconnected.png") });
} catch (error) {
  check(false, error.message);
} finally {
  // A failed WebSocket reconnection is logged by Chromium itself once the daemon is gone.
  const unexpected = consoleErrors.filter((e) => !(e.afterKill && /WebSocket connection to .* failed/.test(e.text)));
  check(unexpected.length === 0, `console errors: ${unexpected.length}${unexpected.length ? ` (${unexpected.map((e) => e.text).join(" | ")})` : ""}`);
  result.failures = failures;
  writeFileSync(join(args.out, "result.json"), `${JSON.stringify(result, null, 2)}\n`);
  await browser.close();
}
console.log(failures.length === 0 ? "browser test: passed" : `browser test: ${failures.length} failed`);
process.exit(failures.length === 0 ? 0 : 1);
