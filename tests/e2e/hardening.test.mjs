// Browser failure paths in headless Chromium, on the built page:
//
//   HAEMOLAB_URL=http://127.0.0.1:PORT/ node tests/e2e/hardening.test.mjs
//
// `bash .ci/e2e` runs it after app.test.mjs. Each check opens its own browser context:
// - storage blocked (private mode, blocked site data): localStorage/sessionStorage throw
//   on access — the app must still start, run and take parameters (settings just do not
//   persist), with no error box;
// - WebGL unavailable: getContext("webgl"/"webgl2") returns null — the page must show a
//   readable message in place of the canvas, never a blank page;
// - out-of-range values through the hook (a hang once: heart rate 1e-9) and an
//   oversized link are refused at once with a message, and the tab stays responsive;
// - a tab hidden for an hour and shown again resumes where it was: the page's clock
//   jumps an hour, the next frames simulate at most 0.1 s each and none stalls;
// - `run`/`benchmark` beyond their caps are refused at once;
// - a second tab on the same storage starts and runs as well.
// Prints "e2e-hardening: N passed, N failed" last.

import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { checker, launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");

const URL_ = process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/";
const START_TIMEOUT = 90_000; // software WebGL on 2 busy cores
const { results, check, assert } = checker();

const waitForHook = (page) =>
  page.waitForFunction(() => typeof window.haemolab === "object" && window.haemolab !== null
    && typeof window.haemolab.metrics === "function", null, { timeout: START_TIMEOUT });
const errorBox = (page) =>
  page.evaluate(() => { const e = document.getElementById("haemolab_error"); return e && !e.hidden ? e.textContent : ""; });

/** Blocked site data, as in private mode with storage disabled: any access throws. */
function blockStorage() {
  for (const name of ["localStorage", "sessionStorage", "indexedDB"]) {
    Object.defineProperty(window, name, {
      configurable: true,
      get() { throw new DOMException(`${name} is blocked`, "SecurityError"); },
    });
  }
}
/** No WebGL (blocklisted GPU, disabled acceleration). */
function noWebGl() {
  const original = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, ...rest) {
    return /webgl/i.test(String(type)) ? null : original.call(this, type, ...rest);
  };
  window.WebGLRenderingContext = undefined;
  window.WebGL2RenderingContext = undefined;
}

let browser;
const watchdog = setTimeout(() => {
  console.log("FAIL e2e-hardening watchdog: the test took longer than 6 minutes");
  browser?.close().finally(() => process.exit(1));
}, 360_000);

async function openPage(init) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, serviceWorkers: "block" });
  if (init) await context.addInitScript(init);
  const page = await context.newPage();
  const errors = [];
  page.on("pageerror", (err) => errors.push(err.message));
  return { context, page, errors };
}

try {
  browser = await launchChromium(chromium);

  await check("storage blocked: the app starts, runs and takes parameters", async () => {
    const { context, page, errors } = await openPage(blockStorage);
    await page.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(page);
    assert(await page.evaluate(() => { try { localStorage.length; return false; } catch { return true; } }), "storage not blocked");
    await page.evaluate(() => window.haemolab.setParam("lv.ees", 1.0));
    await page.evaluate(() => window.haemolab.steadyState());
    const m = JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
    assert(Number.isFinite(m.sv_ml) && m.sv_ml > 0, `no stroke volume: ${JSON.stringify(m).slice(0, 200)}`);
    const box = await errorBox(page);
    assert(box === "", `error box shown: ${box}`);
    assert(errors.length === 0, `page errors: ${errors.join("; ")}`);
    await context.close();
    return `SV ${m.sv_ml.toFixed(1)} ml without storage`;
  });

  await check("WebGL unavailable: a readable message instead of a blank page", async () => {
    const { context, page } = await openPage(noWebGl);
    await page.goto(`${URL_}?dev`, { waitUntil: "load" });
    await page.waitForFunction(() => { const e = document.getElementById("haemolab_error"); return e && !e.hidden && e.textContent.trim() !== ""; }, null, { timeout: START_TIMEOUT });
    const box = await errorBox(page);
    assert(/webgl/i.test(box), `the message does not say WebGL is missing: ${box}`);
    await context.close();
    return box.split("\n")[0].slice(0, 120);
  });

  await check("out-of-range values and oversized links are refused at once", async () => {
    const { context, page, errors } = await openPage(null);
    await page.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(page);
    const before = JSON.parse(await page.evaluate(() => window.haemolab.metrics())).hr_bpm;
    const refused = await page.evaluate(() => {
      const out = [];
      for (const [path, value] of [["heart_rate", 1e-9], ["heart_rate", 0.001], ["heart_rate", 1e308], ["mv.backflow_factor", 1e-9], ["lv.ees", -1]]) {
        const t0 = performance.now();
        try { window.haemolab.setParam(path, value); out.push({ path, value, accepted: true }); }
        catch (e) { out.push({ path, value, accepted: false, message: String(e), ms: performance.now() - t0 }); }
      }
      return out;
    });
    for (const r of refused) {
      assert(!r.accepted, `${r.path} = ${r.value} accepted`);
      assert(r.ms < 1000, `${r.path} took ${r.ms} ms`);
    }
    assert(/\[10, 300\] bpm/.test(refused[0].message), `no range in: ${refused[0].message}`);
    // The hook still answers, the heart still beats at the rate it had (the
    // model the app opens on sets its own rate: ursino's reflex, ≈ 71 bpm).
    const t0 = Date.now();
    await page.evaluate(() => window.haemolab.steadyState());
    const m = JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
    assert(Number.isFinite(before) && before > 30 && Math.abs(m.hr_bpm - before) < 0.05, `heart rate ${before} → ${m.hr_bpm}`);
    // A 3 MB fragment: refused with a message, the app keeps running.
    await page.evaluate(() => { location.hash = `scenario=${"A".repeat(3 << 20)}`; });
    await page.waitForTimeout(500);
    const still = JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
    assert(Number.isFinite(still.sv_ml), "the app stopped after a huge link");
    assert(errors.length === 0, `page errors: ${errors.join("; ")}`);
    await context.close();
    return `${refused.length} values refused; steady state in ${Date.now() - t0} ms`;
  });

  await check("a tab hidden for an hour and shown again: no catch-up, no freeze", async () => {
    // The app times its frames with performance.now(): an init script makes that clock
    // movable, and document.hidden settable, so the test can hide the tab, let an hour
    // pass on the page's clock in an instant, and show it again.
    const { context, page, errors } = await openPage(() => {
      const real = performance.now.bind(performance);
      let skew = 0, hidden = false;
      performance.now = () => real() + skew;
      Object.defineProperty(document, "hidden", { configurable: true, get: () => hidden });
      Object.defineProperty(document, "visibilityState", { configurable: true, get: () => (hidden ? "hidden" : "visible") });
      window.__hide = () => { hidden = true; document.dispatchEvent(new Event("visibilitychange")); };
      window.__showAfter = (ms) => { skew += ms; hidden = false; document.dispatchEvent(new Event("visibilitychange")); };
      // Real wall-clock intervals of the next n animation frames.
      window.__frames = (n) => new Promise((resolve) => {
        const out = []; let last = Date.now();
        const tick = () => { const t = Date.now(); out.push(t - last); last = t; if (out.length < n) requestAnimationFrame(tick); else resolve(out); };
        requestAnimationFrame(tick);
      });
    });
    await page.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(page);
    await page.evaluate(() => window.haemolab.setSpeed(1));
    await page.evaluate(() => window.__frames(10)); // playing
    await page.evaluate(() => window.__hide());
    await page.waitForTimeout(300);
    const [before, frames0] = await page.evaluate(() => [window.haemolab.simTime(), JSON.parse(window.haemolab.frameStats()).frames]);
    const wall0 = Date.now();
    // An hour passes on the page's clock; then 30 frames.
    const intervals = await page.evaluate(() => { window.__showAfter(3600e3); return window.__frames(30); });
    const wall = (Date.now() - wall0) / 1000;
    const [after, frames1] = await page.evaluate(() => [window.haemolab.simTime(), JSON.parse(window.haemolab.frameStats()).frames]);
    const advanced = after - before, frames = frames1 - frames0;
    const worst = Math.max(...intervals);
    // At ×1 a frame simulates at most 0.1 s (MAX_FRAME_WALL_S): 30 frames, well under
    // the hour; the frames after showing must not stall (a catch-up would take minutes).
    assert(worst < 3000, `a frame after showing the tab took ${worst} ms`);
    assert(advanced <= 0.1 * frames + 0.01 && advanced <= wall + 0.5,
      `the app caught up ${advanced.toFixed(2)} s of simulated time in ${frames} frames, ${wall.toFixed(2)} s`);
    assert(advanced > 0, "the app did not resume playing");
    const m = JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
    assert(Number.isFinite(m.sv_ml) && m.sv_ml > 0, `read-outs after showing: ${JSON.stringify(m).slice(0, 200)}`);
    const cur = JSON.parse(await page.evaluate(() => window.haemolab.current()));
    assert(!cur.error, `status error after showing: ${cur.status}`);
    assert(await errorBox(page) === "", "error box after showing");
    assert(errors.length === 0, `page errors: ${errors.join("; ")}`);
    await context.close();
    return `after an hour hidden: ${advanced.toFixed(2)} s simulated in ${frames} frames (${wall.toFixed(1)} s), slowest frame ${worst} ms`;
  });

  await check("script runs and benchmarks are capped: an error, not a hang", async () => {
    const { context, page, errors } = await openPage(null);
    await page.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(page);
    const out = await page.evaluate(() => {
      const r = [];
      for (const [what, f] of [["run(1e9)", () => window.haemolab.run(1e9)], ["run(NaN)", () => window.haemolab.run(NaN)],
        ["benchmark(4e9)", () => window.haemolab.benchmark(4e9)], ["benchmark(0)", () => window.haemolab.benchmark(0)]]) {
        const t0 = performance.now();
        try { f(); r.push({ what, refused: false }); } catch (e) { r.push({ what, refused: true, message: String(e), ms: performance.now() - t0 }); }
      }
      return r;
    });
    for (const r of out) {
      assert(r.refused, `${r.what} was run`);
      assert(r.ms < 1000, `${r.what} took ${r.ms} ms to refuse`);
    }
    assert(/600/.test(out[0].message), `no cap in: ${out[0].message}`);
    const m = JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
    assert(Number.isFinite(m.sv_ml), "no read-outs after the refusals");
    assert(errors.length === 0, `page errors: ${errors.join("; ")}`);
    await context.close();
    return out.map((r) => r.message.split("\n")[0]).join("; ").slice(0, 200);
  });

  await check("a second tab on the same storage starts and runs", async () => {
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, serviceWorkers: "block" });
    const [a, b] = [await context.newPage(), await context.newPage()];
    await a.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(a);
    await a.evaluate(() => window.haemolab.setModel("six"));
    await b.goto(`${URL_}?dev`, { waitUntil: "load" });
    await waitForHook(b);
    for (const p of [a, b]) {
      const m = JSON.parse(await p.evaluate(() => window.haemolab.metrics()));
      assert(Number.isFinite(m.sv_ml) || Object.keys(m).length === 0, "a tab shows no read-outs");
      assert(await errorBox(p) === "", "error box in a tab");
    }
    // Each tab runs its own simulation: a change in one leaves the other as it was,
    // and both keep running (the settings saved last win at the next start).
    const modelB = await b.evaluate(() => window.haemolab.model());
    const [tA, tB] = [await a.evaluate(() => window.haemolab.simTime()), await b.evaluate(() => window.haemolab.simTime())];
    await a.evaluate(() => window.haemolab.setModel("three"));
    await b.waitForTimeout(1500);
    assert(await b.evaluate(() => window.haemolab.model()) === modelB, "tab B's model changed with tab A's");
    assert(await a.evaluate(() => window.haemolab.model()) === "three", "tab A did not switch");
    const [uA, uB] = [await a.evaluate(() => window.haemolab.simTime()), await b.evaluate(() => window.haemolab.simTime())];
    assert(uB > tB, `tab B stopped (${tB} → ${uB} s)`);
    assert(Number.isFinite(uA) && Number.isFinite(tA), "tab A has no clock");
    await context.close();
    return `A on three, B stays on ${modelB} and runs`;
  });
} catch (err) {
  results.push({ name: "e2e-hardening harness", ok: false });
  console.log(`FAIL e2e-hardening harness — ${err?.stack ?? err}`);
} finally {
  clearTimeout(watchdog);
  await browser?.close().catch(() => {});
}

const passed = results.filter((r) => r.ok).length, failed = results.length - passed;
console.log(`e2e-hardening: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 && passed > 0 ? 0 : 1);
