// Debian's Chromium, headless in a fresh profile folder, driven over the DevTools protocol
// (CDP) with only the Page, Runtime and Log domains enabled. Playwright (playwright-core)
// also enables the Network domain, whose events copy every WebSocket message, base64, to
// the driver: 2 full-head rigs at 60 Hz are 19 MB/s of JSON through the driver, and the
// viewer then received 18-22 frames/s on an idle 2-core machine instead of the stream's
// rate. This driver leaves the WebSocket alone, so what the page receives is what a user's
// browser would.
import { spawn } from "node:child_process";
import { mkdtempSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import WebSocket from "ws";

export const CHROMIUM = process.env.FACERELAY_CHROMIUM ?? "/usr/bin/chromium";

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** One CDP connection to the browser; commands of a page go with its session id. */
class Cdp {
  constructor(socket) {
    this.socket = socket;
    this.nextId = 1;
    this.pending = new Map();
    this.listeners = [];
    socket.on("message", (data) => {
      const message = JSON.parse(data.toString());
      if (message.id !== undefined) {
        const waiter = this.pending.get(message.id);
        this.pending.delete(message.id);
        if (!waiter) return;
        if (message.error) waiter.reject(new Error(`${waiter.method}: ${message.error.message}`));
        else waiter.resolve(message.result);
      } else {
        for (const listener of this.listeners) listener(message);
      }
    });
    socket.on("close", () => {
      for (const waiter of this.pending.values()) waiter.reject(new Error("Chromium went away"));
      this.pending.clear();
    });
  }

  send(method, params = {}, sessionId = undefined) {
    const id = this.nextId++;
    this.socket.send(JSON.stringify({ id, method, params, ...(sessionId ? { sessionId } : {}) }));
    return new Promise((resolve, reject) => this.pending.set(id, { resolve, reject, method }));
  }
}

/** The few page operations the viewer's tests use, with Playwright's names. */
class Page {
  constructor(cdp, sessionId) {
    this.cdp = cdp;
    this.sessionId = sessionId;
    this.handlers = { console: [], pageerror: [] };
    this.loaded = null;
    cdp.listeners.push((m) => {
      if (m.sessionId !== sessionId) return;
      if (m.method === "Page.loadEventFired" && this.loaded) this.loaded();
      if (m.method === "Runtime.consoleAPICalled") {
        const text = m.params.args.map((a) => a.value ?? a.description ?? "").join(" ");
        this.emit("console", { type: () => m.params.type, text: () => text });
      }
      if (m.method === "Log.entryAdded") {
        const type = m.params.entry.level === "error" ? "error" : m.params.entry.level;
        this.emit("console", { type: () => type, text: () => m.params.entry.text });
      }
      if (m.method === "Runtime.exceptionThrown") {
        const details = m.params.exceptionDetails;
        this.emit("pageerror", { message: details.exception?.description ?? details.text });
      }
    });
  }

  send(method, params) {
    return this.cdp.send(method, params, this.sessionId);
  }

  emit(event, value) {
    for (const handler of this.handlers[event]) handler(value);
  }

  on(event, handler) {
    this.handlers[event].push(handler);
  }

  async goto(url) {
    const loaded = new Promise((resolve) => { this.loaded = resolve; });
    await this.send("Page.navigate", { url });
    await loaded;
  }

  /** `fn(arg)` in the page (fn's source, so it must not close over test variables). */
  async evaluate(fn, arg) {
    const expression = `(${fn.toString()})(${arg === undefined ? "" : JSON.stringify(arg)})`;
    const r = await this.send("Runtime.evaluate", { expression, awaitPromise: true, returnByValue: true });
    if (r.exceptionDetails) {
      throw new Error(`evaluate: ${r.exceptionDetails.exception?.description ?? r.exceptionDetails.text}`);
    }
    return r.result.value;
  }

  click(selector) {
    return this.evaluate((s) => {
      const element = document.querySelector(s);
      if (!element) throw new Error(`no element ${s}`);
      element.click();
    }, selector);
  }

  $$eval(selector, fn) {
    return this.evaluate(
      new Function("s", `return (${fn.toString()})(Array.from(document.querySelectorAll(s)));`), selector);
  }

  textContent(selector) {
    return this.evaluate((s) => document.querySelector(s)?.textContent ?? null, selector);
  }

  async waitForSelector(selector, { timeout = 30000 } = {}) {
    const deadline = Date.now() + timeout;
    while (Date.now() < deadline) {
      if (await this.evaluate((s) => document.querySelector(s) !== null, selector)) return;
      await sleep(100);
    }
    throw new Error(`timed out after ${timeout} ms waiting for ${selector}`);
  }

  waitForTimeout(ms) {
    return sleep(ms);
  }

  /** A PNG of the viewport, as a Buffer; also written to `path` when given. */
  async screenshot({ path } = {}) {
    const { data } = await this.send("Page.captureScreenshot", { format: "png" });
    const png = Buffer.from(data, "base64");
    if (path) writeFileSync(path, png);
    return png;
  }
}

/** { page, close() }: a headless Chromium with software GL and no network services of its
 *  own, its profile in a new temporary folder removed on close. */
export async function launchChromium({ width = 1280, height = 720 } = {}) {
  const profile = mkdtempSync(join(tmpdir(), "facerelay-chromium-"));
  const child = spawn(CHROMIUM, [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--remote-debugging-port=0",
    `--user-data-dir=${profile}`, `--window-size=${width},${height}`,
    ...(process.env.FACERELAY_CHROMIUM_ARGS ?? "").split(" ").filter(Boolean), "about:blank",
  ], { stdio: ["ignore", "ignore", "pipe"] });
  const endpoint = await new Promise((resolve, reject) => {
    let text = "";
    const timer = setTimeout(() => reject(new Error(`Chromium did not start: ${text}`)), 30000);
    child.stderr.on("data", (chunk) => {
      text += chunk.toString();
      const match = text.match(/DevTools listening on (ws:\/\/\S+)/);
      if (match) { clearTimeout(timer); resolve(match[1]); }
    });
    child.on("exit", (code) => { clearTimeout(timer); reject(new Error(`Chromium exited (${code}): ${text}`)); });
  });
  const socket = new WebSocket(endpoint, { perMessageDeflate: false, maxPayload: 512 * 1024 * 1024 });
  await new Promise((resolve, reject) => { socket.once("open", resolve); socket.once("error", reject); });
  const cdp = new Cdp(socket);
  const { targetId } = await cdp.send("Target.createTarget", { url: "about:blank" });
  const { sessionId } = await cdp.send("Target.attachToTarget", { targetId, flatten: true });
  const page = new Page(cdp, sessionId);
  await page.send("Page.enable");
  await page.send("Runtime.enable");
  await page.send("Log.enable");
  await page.send("Emulation.setDeviceMetricsOverride", { width, height, deviceScaleFactor: 1, mobile: false });
  return {
    page,
    async close() {
      // Browser.close lets Chromium end its helper processes, which write to the profile
      // until they are gone; SIGKILL only if it has not exited after 5 s.
      const exited = new Promise((resolve) => (child.exitCode !== null ? resolve() : child.once("exit", resolve)));
      await Promise.race([cdp.send("Browser.close").catch(() => {}), sleep(5000)]);
      const timer = setTimeout(() => child.kill("SIGKILL"), 5000);
      await exited;
      clearTimeout(timer);
      socket.close();
      rmSync(profile, { recursive: true, force: true, maxRetries: 10, retryDelay: 100 });
    },
  };
}

/** Polls `predicate` (a function of the page's viewer state) until it holds; throws
 *  `what` with the last state after `timeoutMs`. */
export async function waitForState(page, predicate, what, timeoutMs = 30000) {
  const deadline = Date.now() + timeoutMs;
  let state = null;
  while (Date.now() < deadline) {
    state = await page.evaluate(() => window.facerelayViewer?.state() ?? null);
    if (state && predicate(state)) return state;
    await sleep(100);
  }
  throw new Error(`timed out waiting for ${what}; last state: ${JSON.stringify(state)}`);
}
