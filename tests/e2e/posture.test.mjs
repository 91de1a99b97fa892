// The tilt in the browser: the `heldt` model's head-up-tilt scenario opened through
// window.haemolab, 60 s supine, tilt.angle 75 (the Posture panel's command path, ramped over
// 2 s), 3 minutes tilted; the trend's HR rises by ≥ 10 bpm with MAP within 10 mmHg of supine
// (the healthy tilt's clinical range, docs/scenarios.md), and the window is saved as $CARGO_TARGET_DIR/trend-tilt.png
// (the picture in docs/guide/app.md, copied to assets/trend-tilt.png). Run by .ci/e2e on its own server.

import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");

const URL_ = process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/";
const OUT = process.env.CARGO_TARGET_DIR ?? join(ROOT, "target");
const VIEWPORT = { width: 1400, height: 900 };
const START_TIMEOUT = 90_000; // software WebGL on 2 busy cores
const SUPINE_S = 60;
const TILTED_S = 180;

function assert(cond, msg) {
  if (!cond) throw new Error(msg);
}

let browser;
let ok = false;
const watchdog = setTimeout(() => {
  console.log("FAIL posture e2e watchdog: longer than 5 minutes");
  browser?.close().finally(() => process.exit(1));
}, 300_000);
try {
  browser = await launchChromium(chromium);
  const context = await browser.newContext({ viewport: VIEWPORT, deviceScaleFactor: 1 });
  const page = await context.newPage();
  await page.goto(URL_, { waitUntil: "load" });
  await page.waitForFunction(() => typeof window.haemolab === "object" && window.haemolab !== null
    && typeof window.haemolab.metrics === "function", null, { timeout: START_TIMEOUT });
  const trend = async () => JSON.parse(await page.evaluate(() => window.haemolab.trend()));
  const run = async (seconds) => {
    // In pieces: one run() call is limited to 30 s of wall time.
    for (let left = seconds; left > 0; left -= 30) {
      const s = Math.min(30, left);
      assert(await page.evaluate((x) => window.haemolab.run(x), s), `instability while running ${s} s`);
    }
  };
  await page.evaluate(() => window.haemolab.setModel("heldt"));
  await page.evaluate(() => window.haemolab.setScenario("head-up-tilt"));
  const t0 = Date.now();
  await run(SUPINE_S);
  const supine = await trend();
  await page.evaluate(() => window.haemolab.setParam("tilt.angle", 75));
  await run(TILTED_S);
  const tilted = await trend();
  const wall = Date.now() - t0;
  assert(tilted.window_s >= 300, `trend window ${tilted.window_s} s`);
  assert(Math.abs(tilted.tilt_deg - 75) < 1e-9, `tilt now ${tilted.tilt_deg}°`);
  const dhr = tilted.hr_bpm - supine.hr_bpm;
  const dmap = tilted.map - supine.map;
  const dsv = (tilted.sv_ml - supine.sv_ml) / supine.sv_ml;
  assert(dhr >= 10, `HR ${supine.hr_bpm} → ${tilted.hr_bpm}`);
  assert(Math.abs(dmap) <= 10, `MAP ${supine.map} → ${tilted.map}`);
  assert(dsv < -0.2, `SV ${supine.sv_ml} → ${tilted.sv_ml}`);
  // Let a few frames draw the state, then the picture.
  await page.waitForTimeout(1500);
  const path = join(OUT, "trend-tilt.png");
  await page.screenshot({ path });
  ok = true;
  console.log(`ok   tilt 75° on heldt in the tab — HR ${supine.hr_bpm.toFixed(1)} → ${tilted.hr_bpm.toFixed(1)} bpm, ` +
    `MAP ${supine.map.toFixed(1)} → ${tilted.map.toFixed(1)} mmHg, SV ${supine.sv_ml.toFixed(1)} → ` +
    `${tilted.sv_ml.toFixed(1)} ml; ${SUPINE_S + TILTED_S} s simulated in ${wall} ms; ${tilted.samples} beats; ${path}`);
} catch (err) {
  console.log(`FAIL tilt 75° on heldt in the tab — ${err?.stack ?? err}`);
} finally {
  clearTimeout(watchdog);
  await browser?.close();
}
process.exit(ok ? 0 : 1);
