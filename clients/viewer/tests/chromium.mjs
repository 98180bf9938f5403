// Debian's Chromium driven by playwright-core, headless, in a fresh profile folder.
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

export const CHROMIUM = process.env.FACERELAY_CHROMIUM ?? "/usr/bin/chromium";

/** { context, page, close() }: a headless Chromium with software GL and no network
 *  services of its own, its profile in a new temporary folder removed on close. */
export async function launchChromium({ width = 1280, height = 720 } = {}) {
  const profile = mkdtempSync(join(tmpdir(), "facerelay-chromium-"));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width, height },
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
      "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
      ...(process.env.FACERELAY_CHROMIUM_ARGS ?? "").split(" ").filter(Boolean)],
  });
  const page = context.pages()[0] ?? (await context.newPage());
  return {
    context,
    page,
    async close() {
      await context.close().catch(() => {});
      rmSync(profile, { recursive: true, force: true });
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
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`timed out waiting for ${what}; last state: ${JSON.stringify(state)}`);
}
