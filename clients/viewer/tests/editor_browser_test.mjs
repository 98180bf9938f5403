// The marker editor in headless Chromium against a running daemon (started by the
// caller, serving --site as its viewer directory):
//   node tests/editor_browser_test.mjs --url http://127.0.0.1:PORT/ --out DIR --site SITE
//        --rig-tool facerelay-rig --obj HEAD.obj --glb files/HEAD.glb --layout ict39.json
// SITE/files/HEAD.glb is `facerelay-rig export --mesh HEAD.obj`. Writes the layout with two
// fields the editor does not know (a note, a marker's fit_distance_mm) to SITE/files,
// opens the editor on both, and checks: every marker drawn at its vertex's position as
// `facerelay-rig layout-check` reads it from the OBJ; a marker dragged with real pointer
// events onto another vertex snaps to it; two markers on one vertex are refused in the
// page; a role toggled; the saved download accepted by layout-check with the new vertex
// and role and the unknown fields kept; the OBJ and the saved layout opened through the
// file inputs; a drag off the markers orbits; a file of another format refused with the export command named.
// Screenshots and result.json go to DIR. Exits 1 with the reasons.
import { execFileSync } from "node:child_process";
import { existsSync, mkdirSync, readFileSync, readdirSync, writeFileSync } from "node:fs";
import { basename, join, resolve } from "node:path";
import { launchChromium } from "./chromium.mjs";

const args = Object.fromEntries(process.argv.slice(2).reduce((pairs, a, i, all) => (a.startsWith("--") ? [...pairs, [a.slice(2), all[i + 1]]] : pairs), []));
for (const key of ["url", "out", "site", "rig-tool", "obj", "glb", "layout"]) {
  if (!args[key]) {
    console.error("usage: editor_browser_test.mjs --url URL --out DIR --site SITE --rig-tool EXE --obj HEAD.obj --glb files/HEAD.glb --layout L.json");
    process.exit(2);
  }
}
mkdirSync(args.out, { recursive: true });
const downloads = resolve(args.out, "downloads");
mkdirSync(downloads, { recursive: true });
const failures = [];
const check = (ok, message) => { if (!ok) failures.push(message); console.log(`${ok ? "ok  " : "FAIL"} ${message}`); };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** layout-check's markers: name → { vertex, position [x, y, z] (the layout's unit), roles }. */
function layoutCheck(layout, mesh) {
  const text = execFileSync(args["rig-tool"], ["layout-check", "--layout", layout, "--mesh", mesh], { encoding: "utf8" });
  const markers = new Map();
  for (const line of text.split("\n")) {
    const m = line.match(/^ {2}marker (\S+) (\d+) (\S+) (\S+) (\S+) (.*)$/);
    if (m) markers.set(m[1], { vertex: Number(m[2]), position: [m[3], m[4], m[5]].map(Number), roles: m[6].split(" ") });
  }
  return { text, markers };
}

/** The OBJ's vertex positions in file order (the rig's numbering), 3 a vertex. */
function objVertices(path) {
  const xyz = [];
  for (const line of readFileSync(path, "utf8").split("\n")) {
    if (line.startsWith("v ")) xyz.push(...line.trim().split(/\s+/).slice(1, 4).map(Number));
  }
  return xyz;
}

// The layout served to the page: ict39 and two fields of no meaning to the editor.
const original = JSON.parse(readFileSync(args.layout, "utf8"));
const served = structuredClone(original);
served.note = "a field the editor does not know";
served.markers[0].fit_distance_mm = 0.25;
const layoutFile = `${basename(args.layout, ".json")}.json`;
writeFileSync(join(args.site, "files", layoutFile), `${JSON.stringify(served, null, 1)}\n`);
const before = layoutCheck(args.layout, args.obj);
const vertices = objVertices(args.obj);

const browser = await launchChromium({ width: 1280, height: 720 });
const { page } = browser;
const consoleErrors = [];
page.on("console", (m) => { if (m.type() === "error") consoleErrors.push(m.text()); });
page.on("pageerror", (e) => consoleErrors.push(`page error: ${e.message}`));
await page.cdp.send("Browser.setDownloadBehavior", { behavior: "allow", downloadPath: downloads });
const result = {};
const state = () => page.evaluate(() => window.facerelayEditor.state());
const mouse = (type, x, y, extra = {}) => page.send("Input.dispatchMouseEvent", { type, x, y, button: "left", ...extra });
try {
  const started = Date.now();
  await page.goto(`${args.url}editor.html?mesh=${args.glb}&layout=files/${layoutFile}`);
  await page.evaluate(() => window.facerelayEditor.ready());
  await sleep(300);
  let s = await state();
  result.loadMs = Date.now() - started;
  check(s.status === "", `no error banner: "${s.status}"`);
  check(s.mesh?.vertexCount === vertices.length / 3, `mesh ${s.mesh?.name}: ${s.mesh?.vertexCount} vertices (the OBJ has ${vertices.length / 3}), in ${s.mesh?.units}, loaded in ${result.loadMs} ms`);
  check(s.markers.length === before.markers.size && s.markers.every((m) => m.isDrawn && m.isLabelShown), `${s.markers.filter((m) => m.isDrawn && m.isLabelShown).length} of ${s.markers.length} markers drawn with their names (the layout has ${before.markers.size})`);
  // each sphere where layout-check puts its vertex on the OBJ (cm; the GLB is in m)
  let worst = 0;
  for (const m of s.markers) {
    const expected = before.markers.get(m.name);
    if (!expected || expected.vertex !== m.vertex) { worst = Infinity; continue; }
    worst = Math.max(worst, ...m.position.map((x, k) => Math.abs(100 * x - expected.position[k])));
  }
  check(worst < 1e-4, `every marker at its vertex's position from layout-check on the OBJ: largest difference ${worst.toExponential(2)} cm`);
  const seen = [];
  for (const m of s.markers) seen.push(await page.evaluate((v) => window.facerelayEditor.screenOfVertex(v), m.vertex));
  const view = await page.evaluate(() => { const r = document.querySelector("#stage canvas").getBoundingClientRect(); return { x: r.left, y: r.top, right: r.right, bottom: r.bottom }; });
  const onScreen = seen.filter((p) => p.x >= view.x && p.x <= view.right && p.y >= view.y && p.y <= view.bottom).length;
  result.markersSeen = seen.filter((p) => p.isSeen).length;
  check(onScreen === s.markers.length, `${onScreen} markers inside the view, ${result.markersSeen} of them on the surface seen from the camera`);
  check(/converts the GLB to cm/.test(s.unitsNote), `units: mesh ${s.mesh?.units}, layout ${s.layout?.units}: "${s.unitsNote}"`);
  check(s.problems.length === 0 && s.canSave, `no problems, save enabled (${s.problems.join("; ")})`);
  const fit = await page.textContent(`tr[data-marker="${original.markers[0].name}"] td.fit`);
  check(fit === "0.25", `the fit distance column: ${original.markers[0].name} ${fit} mm`);
  await page.screenshot({ path: join(args.out, "editor_loaded.png") });

  // 1. drag CHK_R_MID twice: 1.5 cm down the cheek, then 1 cm towards the nose and 0.5 cm
  // up (each time onto the OBJ's vertex nearest there that is seen and holds no marker),
  // releasing 1.5 px off the target vertex's projection (the face's triangles are several
  // pixels wide: the nearest corner is still the target, another corner would not be)
  const name = "CHK_R_MID";
  const index = s.markers.findIndex((m) => m.name === name);
  const from = before.markers.get(name);
  const taken = new Set(s.markers.map((m) => m.vertex));
  let target = -1, t = null;
  for (const offset of [[0, -1.5, 0], [1.0, 0.5, 0]]) {
    const goal = from.position.map((x, k) => x + offset[k]);
    const order = Array.from({ length: vertices.length / 3 }, (_, v) => v)
      .map((v) => [v, Math.hypot(vertices[3 * v] - goal[0], vertices[3 * v + 1] - goal[1], vertices[3 * v + 2] - goal[2])])
      .sort((a, b) => a[1] - b[1]);
    let next = -1, targetScreen = null;
    for (const [v] of order.slice(0, 20)) {
      if (taken.has(v) || v === target) continue;
      const p = await page.evaluate((k) => window.facerelayEditor.screenOfVertex(k), v);
      if (p.isSeen) { next = v; targetScreen = p; break; }
    }
    const start = await page.evaluate((k) => window.facerelayEditor.screenOfVertex(k), s.markers[index].vertex);
    check(next >= 0 && start.isSeen, `${name} on vertex ${s.markers[index].vertex} at (${start.x.toFixed(1)}, ${start.y.toFixed(1)}) px; target vertex ${next} at (${targetScreen?.x.toFixed(1)}, ${targetScreen?.y.toFixed(1)}) px`);
    const end = { x: targetScreen.x + 1.5, y: targetScreen.y - 1.5 };
    await mouse("mouseMoved", start.x, start.y, { button: "none" });
    await mouse("mousePressed", start.x, start.y, { buttons: 1, clickCount: 1 });
    const steps = 10;
    for (let k = 1; k <= steps; ++k) {
      await mouse("mouseMoved", start.x + ((end.x - start.x) * k) / steps, start.y + ((end.y - start.y) * k) / steps, { buttons: 1 });
      await sleep(30);
    }
    await mouse("mouseReleased", end.x, end.y, { buttons: 0, clickCount: 1 });
    await sleep(200);
    target = next;
    s = await state();
    const moved = s.markers[index];
    t = [0, 1, 2].map((k) => vertices[3 * target + k]);
    check(moved.vertex === target && s.selected === index, `dragged: ${name} on vertex ${moved.vertex} (expected ${target}), selected ${s.selected === index}`);
    check(Math.max(...moved.position.map((x, k) => Math.abs(100 * x - t[k]))) < 1e-4, `${name} drawn at the OBJ's vertex ${target} (${t.map((x) => x.toFixed(3)).join(", ")} cm)`);
  }
  const others = s.markers.filter((m, i) => i !== index && m.vertex !== before.markers.get(m.name).vertex);
  check(others.length === 0, `the other markers did not move (${others.map((m) => m.name).join(", ")})`);

  // 2. two markers on one vertex: refused in the page, save disabled; then undone
  const setVertex = (marker, v) => page.evaluate(([n, k]) => {
    const input = document.querySelector(`tr[data-marker="${n}"] input.vertex`);
    input.value = String(k);
    input.dispatchEvent(new Event("change"));
  }, [marker, v]);
  await setVertex("NOSE_TIP", target);
  s = await state();
  const shown = await page.$$eval("#problems li", (items) => items.map((i) => i.textContent));
  check(!s.canSave && shown.some((p) => p.includes(`vertex ${target} of '${name}' already holds marker 'NOSE_TIP'`) || p.includes(`vertex ${target} of 'NOSE_TIP' already holds marker '${name}'`)),
    `NOSE_TIP onto ${name}'s vertex: save disabled, the page says "${shown.join("; ")}"`);
  check(s.flagged.length === 2 && s.flagged.includes(name) && s.flagged.includes("NOSE_TIP"), `drawn red: ${s.flagged.join(", ")}`);
  await page.screenshot({ path: join(args.out, "editor_problem.png") });
  await setVertex("NOSE_TIP", before.markers.get("NOSE_TIP").vertex);
  s = await state();
  check(s.canSave && s.problems.length === 0, "NOSE_TIP back on its vertex: no problems, save enabled");

  // 3. a role: CHK_R_MID becomes rigid (a click on its checkbox)
  await page.click(`tr[data-marker="${name}"] input[data-role="rigid"]`);
  const isRigid = await page.evaluate((n) => document.querySelector(`tr[data-marker="${n}"] input[data-role="rigid"]`).checked, name);
  check(isRigid, `${name}'s rigid box checked`);
  await sleep(300);
  await page.screenshot({ path: join(args.out, "editor.png") });

  // 4. save: the download, read by layout-check on the OBJ and on the GLB
  await page.click("#save");
  const saved = join(downloads, layoutFile);
  for (let k = 0; k < 100 && !(existsSync(saved) && readdirSync(downloads).every((f) => !f.endsWith(".crdownload"))); ++k) await sleep(100);
  check(existsSync(saved), `downloaded ${saved}`);
  if (existsSync(saved)) {
    const after = layoutCheck(saved, args.obj);
    const line = after.markers.get(name);
    check(/: accepted/.test(after.text), "layout-check accepts the saved layout on the OBJ");
    check(line?.vertex === target && line.roles.includes("rigid"), `layout-check: ${name} on vertex ${line?.vertex}, roles ${line?.roles.join(" ")}`);
    check(Math.max(...line.position.map((x, k) => Math.abs(x - t[k]))) < 1e-6, `layout-check: ${name} at (${line.position.join(", ")}) cm, the OBJ's vertex ${target}`);
    const unchanged = [...before.markers].every(([n, m]) => n === name || (after.markers.get(n)?.vertex === m.vertex && after.markers.get(n).roles.join() === m.roles.join()));
    check(unchanged && after.markers.size === before.markers.size, `the other ${before.markers.size - 1} markers' vertices and roles as before`);
    const json = JSON.parse(readFileSync(saved, "utf8"));
    check(json.note === served.note && json.markers[0].fit_distance_mm === 0.25, "unknown fields kept: the note, the first marker's fit_distance_mm");
    check(JSON.stringify(json.key_triangles) === JSON.stringify(original.key_triangles), `key triangles kept (${json.key_triangles.length})`);
    check(JSON.stringify(json.rigid) === JSON.stringify([...original.rigid, name]), `rigid: ${json.rigid.join(", ")}`);
    const onGlb = layoutCheck(saved, join(args.site, args.glb));
    check(onGlb.markers.get(name)?.vertex === target && /: accepted/.test(onGlb.text), `layout-check on the exported GLB (metres, converted to cm): accepted, ${name} on ${onGlb.markers.get(name)?.vertex}`);
    result.saved = { target, layoutCheck: after.text.split("\n").slice(0, 4) };
  }

  // 5. a drag off the markers orbits the camera: half a turn (OrbitControls turns 2 pi per
  // canvas height) shows the back of the head, the markers' names hidden, none moved
  const vertexOf = (st) => st.markers.map((m) => m.vertex).join();
  const beforeOrbit = await state();
  await mouse("mouseMoved", view.x + 40, view.y + 300, { button: "none" });
  await mouse("mousePressed", view.x + 40, view.y + 300, { buttons: 1, clickCount: 1 });
  const half = (view.bottom - view.y) / 2;
  for (let k = 1; k <= 10; ++k) { await mouse("mouseMoved", view.x + 40 + (half * k) / 10, view.y + 300, { buttons: 1 }); await sleep(20); }
  await mouse("mouseReleased", view.x + 40 + half, view.y + 300, { buttons: 0, clickCount: 1 });
  await sleep(300);
  s = await state();
  const shownNames = s.markers.filter((m) => m.isLabelShown).length;
  check(vertexOf(s) === vertexOf(beforeOrbit) && shownNames <= 2, `orbited half a turn: no marker moved, ${shownNames} of ${s.markers.length} names shown (the face turned away)`);
  await page.screenshot({ path: join(args.out, "editor_back.png") });

  // 6. the OBJ itself and the saved layout, through the page's file inputs (DevTools
  // DOM.setFileInputFiles): the same vertices, in cm, the moved marker where it was saved
  await page.goto(`${args.url}editor.html`);
  const choose = async (id, path) => {
    const { result: element } = await page.send("Runtime.evaluate", { expression: `document.getElementById("${id}")` });
    await page.send("DOM.setFileInputFiles", { objectId: element.objectId, files: [resolve(path)] });
  };
  await choose("mesh-file", args.obj);
  for (let k = 0; k < 100 && (await state()).mesh === null; ++k) await sleep(100);
  await choose("layout-file", saved);
  for (let k = 0; k < 50 && (await state()).layout === null; ++k) await sleep(100);
  s = await state();
  const objMoved = s.markers.find((m) => m.name === name);
  check(s.mesh?.vertexCount === vertices.length / 3 && s.mesh?.units === null && s.unitsNote === "", `the OBJ from the file input: ${s.mesh?.vertexCount} vertices, ${s.mesh?.source}, no units note`);
  check(objMoved?.vertex === target && Math.max(...objMoved.position.map((x, k) => Math.abs(x - t[k]))) < 1e-4 && s.problems.length === 0,
    `the saved layout from the file input: ${name} on vertex ${objMoved?.vertex}, at the OBJ's vertex ${target}; problems: ${s.problems.length}`);

  // 7. another format: refused, the page saying how to export it
  await page.goto(`${args.url}editor.html?mesh=files/head.fbx`);
  await page.evaluate(() => window.facerelayEditor.ready());
  const refusal = await page.textContent("#status");
  check(/facerelay-rig export --mesh/.test(refusal), `head.fbx refused: "${refusal}"`);
} catch (error) {
  check(false, error.stack ?? error.message);
} finally {
  check(consoleErrors.length === 0, `console errors: ${consoleErrors.length}${consoleErrors.length ? ` (${consoleErrors.join(" | ")})` : ""}`);
  result.failures = failures;
  writeFileSync(join(args.out, "result.json"), `${JSON.stringify(result, null, 2)}\n`);
  await browser.close();
}
console.log(failures.length === 0 ? "editor browser test: passed" : `editor browser test: ${failures.length} failed`);
process.exit(failures.length === 0 ? 0 : 1);
