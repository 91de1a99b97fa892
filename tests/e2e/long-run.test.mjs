// The tab long run: the built app plays at speed ×10 for MINUTES
// (default 30) minutes in headless Chromium while a slider value changes every
// SLIDER_S (default 3) seconds, and once a minute it samples
// - the WebAssembly memory size (window.haemolab.memoryBytes()),
// - the JS heap (CDP Runtime.getHeapUsage, after a garbage collection),
// - frame time: the intervals between requestAnimationFrame callbacks over the minute
//   (mean and 95th percentile) and the app's own frameStats (frame CPU, sim ms),
// - simulated seconds per wall second (the ×10 actually reached), the load average.
//
//   HAEMOLAB_URL=http://127.0.0.1:PORT/ MINUTES=30 node tests/e2e/long-run.test.mjs
//
// `bash .ci/tab-long-run` builds nothing: it serves dist/ and runs this. Not part of CI
// (a 1-minute version would not cost less than ~80 s). It fails if
// - the wasm memory at the end is more than MEM_SLACK_MB (default 2) above its size after
//   the WARMUP (default 3) minutes, by which time every trace buffer is full (time traces
//   12 s, the trend strip 120 s of simulated time = 12 s of wall time at ×10);
// - the JS heap at the end is more than HEAP_SLACK_MB (default 5) above its warm value;
// - frame time degrades: the mean rAF interval of the last third of the run more than
//   1.5× (and 5 ms) that of the first minutes after warm-up, or the simulated rate drops
//   below half its warm value;
// - a read-out is not finite, the status line reports an error, or the page logs an error.
// Writes $CARGO_TARGET_DIR/tab-long-run.json and tab-long-run.md (the table).

import { createRequire } from "node:module";
import { writeFileSync, mkdirSync } from "node:fs";
import { loadavg } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");

const URL_ = process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/";
const OUT = process.env.CARGO_TARGET_DIR ?? join(ROOT, "target");
const MINUTES = Number(process.env.MINUTES ?? 30);
const SAMPLE_S = Number(process.env.SAMPLE_S ?? 60);
const SLIDER_S = Number(process.env.SLIDER_S ?? 3);
const WARMUP = Number(process.env.WARMUP ?? Math.min(3, Math.max(1, Math.floor(MINUTES / 3))));
const MEM_SLACK_MB = Number(process.env.MEM_SLACK_MB ?? 2);
const HEAP_SLACK_MB = Number(process.env.HEAP_SLACK_MB ?? 5);
const MODEL = process.env.MODEL ?? ""; // default: the model the app opens on
const START_TIMEOUT = 120_000;
const MB = 1 << 20;

function fail(msg) {
  throw new Error(msg);
}

let browser;
const samples = [];
const problems = [];
const started = Date.now();
// Generous: start-up plus the run plus a minute.
const watchdog = setTimeout(() => {
  console.log(`FAIL tab long run watchdog: more than ${MINUTES + 5} minutes`);
  browser?.close().finally(() => process.exit(1));
}, (MINUTES + 5) * 60_000);

try {
  browser = await launchChromium(chromium, ["--js-flags=--expose-gc"]);
  const context = await browser.newContext({ viewport: { width: 1400, height: 900 }, serviceWorkers: "block" });
  const page = await context.newPage();
  const pageErrors = [];
  page.on("pageerror", (err) => pageErrors.push(err.message));
  page.on("console", (msg) => { if (msg.type() === "error") pageErrors.push(msg.text()); });
  const cdp = await context.newCDPSession(page);
  await page.goto(`${URL_}?dev`, { waitUntil: "load" });
  await page.waitForFunction(() => typeof window.haemolab === "object" && window.haemolab !== null
    && typeof window.haemolab.memoryBytes === "function", null, { timeout: START_TIMEOUT });
  if (MODEL) await page.evaluate((m) => window.haemolab.setModel(m), MODEL);
  // The rAF recorder: every interval between animation frames since the last read.
  await page.evaluate(() => {
    const w = window;
    w.__intervals = [];
    let last = performance.now();
    const tick = (t) => { w.__intervals.push(t - last); last = t; requestAnimationFrame(tick); };
    requestAnimationFrame(tick);
  });
  await page.evaluate(() => window.haemolab.setSpeed(10));
  // Slider changes: through the hook (the same Core::set_param the sliders call), cycling
  // contractility and afterload over ±30 % of the values the app opened with.
  const sliders = await page.evaluate(() => {
    const want = ["lv.ees", "sys.resistance", "heart_rate"];
    const params = JSON.parse(window.haemolab.params());
    return want.map((p) => params.find((q) => q.path === p)).filter((p) => p && Number.isFinite(p.value));
  });
  if (sliders.length === 0) fail("no slider parameter (lv.ees, sys.resistance, heart_rate) in the model");
  const model = await page.evaluate(() => window.haemolab.model());
  console.log(`tab long run: ${MINUTES} min on ${model} at ×10, sliders ${sliders.map((s) => s.path).join(", ")} every ${SLIDER_S} s`);

  let changes = 0, refused = 0;
  const factors = [1.0, 1.15, 1.3, 1.15, 1.0, 0.85, 0.7, 0.85];
  const end = Date.now() + MINUTES * 60_000;
  let nextSample = Date.now() + SAMPLE_S * 1000;
  let lastSimTime = await page.evaluate(() => window.haemolab.simTime());
  let lastSampleAt = Date.now();
  await page.evaluate(() => { window.__intervals = []; });
  const sample = async (minute) => {
    await cdp.send("HeapProfiler.collectGarbage");
    const heap = await cdp.send("Runtime.getHeapUsage");
    const s = await page.evaluate(() => {
      const h = window.haemolab;
      const iv = window.__intervals.splice(0);
      const sorted = [...iv].sort((a, b) => a - b);
      const mean = iv.reduce((a, b) => a + b, 0) / Math.max(1, iv.length);
      const p95 = sorted[Math.floor(sorted.length * 0.95)] ?? NaN;
      const max = sorted[sorted.length - 1] ?? NaN;
      return {
        wasm_bytes: h.memoryBytes(), sim_time: h.simTime(), frames: iv.length, frame_mean_ms: mean,
        frame_p95_ms: p95, frame_max_ms: max, stats: JSON.parse(h.frameStats()),
        metrics: JSON.parse(h.metrics()), current: JSON.parse(h.current()),
      };
    });
    const now = Date.now();
    const rate = (s.sim_time - lastSimTime) / ((now - lastSampleAt) / 1000);
    lastSimTime = s.sim_time; lastSampleAt = now;
    const row = {
      minute, wasm_mb: s.wasm_bytes / MB, heap_mb: heap.usedSize / MB, frames: s.frames,
      frame_mean_ms: s.frame_mean_ms, frame_p95_ms: s.frame_p95_ms, frame_max_ms: s.frame_max_ms,
      frame_cpu_ms: s.stats.frame_cpu_ms, sim_ms: s.stats.sim_ms, sim_rate: rate, sim_time_s: s.sim_time,
      hr_bpm: s.metrics.hr_bpm, sbp_mmhg: s.metrics.sbp_mmhg, load1: loadavg()[0], status: s.current.status,
    };
    samples.push(row);
    console.log(`min ${String(minute).padStart(3)}: wasm ${row.wasm_mb.toFixed(2)} MB, heap ${row.heap_mb.toFixed(2)} MB, `
      + `frame ${row.frame_mean_ms.toFixed(1)} ms (p95 ${row.frame_p95_ms.toFixed(1)}), ×${row.sim_rate.toFixed(2)}, `
      + `HR ${row.hr_bpm?.toFixed?.(1)}, SBP ${row.sbp_mmhg?.toFixed?.(1)}, load ${row.load1.toFixed(2)}`);
    for (const [k, v] of Object.entries(s.metrics)) {
      if (v !== null && !Number.isFinite(v)) problems.push(`minute ${minute}: read-out ${k} = ${v}`);
    }
    if (!Number.isFinite(s.metrics.sv_ml)) problems.push(`minute ${minute}: no stroke volume`);
    if (s.current.error) problems.push(`minute ${minute}: status error: ${s.current.status}`);
  };
  let minute = 0;
  while (Date.now() < end) {
    const p = sliders[changes % sliders.length];
    const v = p.value * factors[Math.floor(changes / sliders.length) % factors.length];
    const ok = await page.evaluate(([path, value]) => {
      try { window.haemolab.setParam(path, value); return true; } catch { return false; }
    }, [p.path, v]);
    changes += 1;
    if (!ok) refused += 1;
    const wait = Math.min(SLIDER_S * 1000, Math.max(0, end - Date.now()));
    await page.waitForTimeout(wait);
    if (Date.now() >= nextSample) {
      minute += SAMPLE_S / 60;
      await sample(Math.round(minute * 100) / 100);
      nextSample += SAMPLE_S * 1000;
    }
  }
  if (samples.length === 0) await sample(MINUTES);

  // Verdicts.
  const warmIdx = Math.min(samples.length - 1, Math.max(0, Math.round(WARMUP * 60 / SAMPLE_S) - 1));
  const warm = samples[warmIdx], last = samples[samples.length - 1];
  const third = samples.slice(Math.floor(samples.length * 2 / 3));
  const early = samples.slice(warmIdx, Math.max(warmIdx + 1, Math.min(samples.length, warmIdx + 3)));
  const mean = (xs, k) => xs.reduce((a, r) => a + r[k], 0) / Math.max(1, xs.length);
  if (last.wasm_mb > warm.wasm_mb + MEM_SLACK_MB) {
    problems.push(`wasm memory grew from ${warm.wasm_mb.toFixed(2)} MB (minute ${warm.minute}) to ${last.wasm_mb.toFixed(2)} MB`);
  }
  if (last.heap_mb > warm.heap_mb + HEAP_SLACK_MB) {
    problems.push(`JS heap grew from ${warm.heap_mb.toFixed(2)} MB to ${last.heap_mb.toFixed(2)} MB`);
  }
  const f0 = mean(early, "frame_mean_ms"), f1 = mean(third, "frame_mean_ms");
  if (f1 > 1.5 * f0 && f1 > f0 + 5) problems.push(`frame time degraded: ${f0.toFixed(1)} ms → ${f1.toFixed(1)} ms`);
  const r0 = mean(early, "sim_rate"), r1 = mean(third, "sim_rate");
  if (r1 < 0.5 * r0) problems.push(`simulated rate dropped: ×${r0.toFixed(2)} → ×${r1.toFixed(2)}`);
  if (pageErrors.length) problems.push(`page errors: ${pageErrors.slice(0, 5).join("; ")}`);

  const summary = {
    url: URL_, model, minutes: MINUTES, slider_changes: changes, refused, warmup_minutes: WARMUP,
    started: new Date(started).toISOString(), wall_s: (Date.now() - started) / 1000,
    wasm_mb_warm: warm.wasm_mb, wasm_mb_end: last.wasm_mb, heap_mb_warm: warm.heap_mb, heap_mb_end: last.heap_mb,
    frame_mean_ms_early: f0, frame_mean_ms_late: f1, sim_rate_early: r0, sim_rate_late: r1,
    problems, samples,
  };
  mkdirSync(OUT, { recursive: true });
  writeFileSync(join(OUT, "tab-long-run.json"), JSON.stringify(summary, null, 2));
  const fmt = (x, d = 1) => (Number.isFinite(x) ? x.toFixed(d) : "–");
  const lines = [
    "| minute | wasm memory (MB) | JS heap (MB) | frames | rAF interval mean / p95 (ms) | frame CPU (ms) | simulated s per s | HR (bpm) | SBP (mmHg) | load (1 min) |",
    "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ...samples.map((r) => `| ${r.minute} | ${fmt(r.wasm_mb, 2)} | ${fmt(r.heap_mb, 2)} | ${r.frames} | ${fmt(r.frame_mean_ms)} / ${fmt(r.frame_p95_ms)} | ${fmt(r.frame_cpu_ms)} | ${fmt(r.sim_rate, 2)} | ${fmt(r.hr_bpm)} | ${fmt(r.sbp_mmhg)} | ${fmt(r.load1, 2)} |`),
  ];
  writeFileSync(join(OUT, "tab-long-run.md"), lines.join("\n") + "\n");
  console.log(lines.join("\n"));
  console.log(`slider changes: ${changes} (${refused} refused); wasm ${fmt(warm.wasm_mb, 2)} → ${fmt(last.wasm_mb, 2)} MB, `
    + `heap ${fmt(warm.heap_mb, 2)} → ${fmt(last.heap_mb, 2)} MB, frame ${fmt(f0)} → ${fmt(f1)} ms, ×${fmt(r0, 2)} → ×${fmt(r1, 2)}`);
  await context.close();
} catch (err) {
  problems.push(`harness: ${err?.stack ?? err}`);
} finally {
  clearTimeout(watchdog);
  await browser?.close().catch(() => {});
}
for (const p of problems) console.log(`FAIL ${p}`);
console.log(`tab long run: ${problems.length === 0 ? "passed" : "FAILED"}`);
process.exit(problems.length === 0 ? 0 : 1);
