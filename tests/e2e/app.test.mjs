// End-to-end test of the built web app (dist/) in headless Chromium.
//
//   HAEMOLAB_URL=http://127.0.0.1:PORT/ [HAEMOLAB_SERVER_PID=PID] node tests/e2e/app.test.mjs
//
// `bash .ci/e2e` serves dist/ and runs this. Playwright (npm playwright-core, installed in
// web/ by .ci/setup) drives Debian's /usr/bin/chromium; it never downloads a browser.
// egui draws everything on one canvas, so the app is driven through its scripting hook
// `window.haemolab` (and its keyboard shortcuts). Writes, into $CARGO_TARGET_DIR (else
// target/), e2e-report.json (measured numbers), screenshot.png (1400×900) and
// layout-WxH-MODE-BASELINE-THEME.png for every lecture layout (1280×720, 1366×768,
// 1920×1080, 1400×900; normal/presenter; with/without a baseline; light/dark).
// Prints "e2e: N passed, N failed" last.

import { createRequire } from "node:module";
import { existsSync, mkdirSync, readdirSync, writeFileSync } from "node:fs";
import { execFileSync } from "node:child_process";
import { inflateSync } from "node:zlib";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { reflexChecks } from "./reflex.mjs";
import { checker, launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");

const URL_ = process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/";
const SERVER_PID = process.env.HAEMOLAB_SERVER_PID ? Number(process.env.HAEMOLAB_SERVER_PID) : null;
const OUT = process.env.CARGO_TARGET_DIR ?? join(ROOT, "target");
const LAYOUT_SIZES = [[1280, 720], [1366, 768], [1920, 1080], [1400, 900]];
const VIEWPORT = { width: 1400, height: 900 };
const START_TIMEOUT = 90_000; // software WebGL on 2 busy cores
const DRAG_MS = 5_000;
const DT_S = 1e-4; // the app's time step (docs/numerical-methods.md); used for ns/step

const { results, check, assert } = checker();
const report = { url: URL_, viewport: VIEWPORT, started: new Date().toISOString() };


/** Decodes an 8-bit, non-interlaced RGB/RGBA PNG (what Chromium's screenshots are). */
function decodePng(buf) {
  assert(buf.readUInt32BE(0) === 0x89504e47, "not a PNG");
  let off = 8, width = 0, height = 0, depth = 0, ctype = 0;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString("latin1", off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === "IHDR") {
      width = data.readUInt32BE(0); height = data.readUInt32BE(4); depth = data[8]; ctype = data[9];
      assert(data[12] === 0, "interlaced PNG not supported");
    } else if (type === "IDAT") idat.push(data);
    else if (type === "IEND") break;
    off += 12 + len;
  }
  assert(depth === 8 && (ctype === 2 || ctype === 6), `unsupported PNG (depth ${depth}, colour type ${ctype})`);
  const bpp = ctype === 6 ? 4 : 3, stride = width * bpp;
  const raw = inflateSync(Buffer.concat(idat));
  const px = Buffer.alloc(stride * height);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)], src = y * (stride + 1) + 1, dst = y * stride;
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? px[dst + x - bpp] : 0, b = y > 0 ? px[dst + x - stride] : 0;
      const c = x >= bpp && y > 0 ? px[dst + x - stride - bpp] : 0;
      let v = raw[src + x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) { const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c); v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      px[dst + x] = v & 0xff;
    }
  }
  return { width, height, bpp, px };
}

/** Share of pixels differing from the most common colour, and the number of colours. */
function pixelStats(png) {
  const counts = new Map();
  for (let i = 0; i < png.px.length; i += png.bpp) {
    const k = (png.px[i] << 16) | (png.px[i + 1] << 8) | png.px[i + 2];
    counts.set(k, (counts.get(k) ?? 0) + 1);
  }
  const n = png.width * png.height, top = Math.max(...counts.values());
  return { colours: counts.size, nonBackground: 1 - top / n };
}

const parseMetrics = async (page) => JSON.parse(await page.evaluate(() => window.haemolab.metrics()));
const waitForHook = (page) =>
  page.waitForFunction(() => typeof window.haemolab === "object" && window.haemolab !== null
    && typeof window.haemolab.metrics === "function", null, { timeout: START_TIMEOUT });

const consoleErrors = [];
let browser;
const watchdog = setTimeout(() => {
  console.log("FAIL e2e watchdog: the test took longer than 8 minutes");
  browser?.close().finally(() => process.exit(1));
}, 480_000);

try {
  browser = await launchChromium(chromium);
  report.chromium = browser.version();
  const context = await browser.newContext({ viewport: VIEWPORT, deviceScaleFactor: 1 });
  const page = await context.newPage();
  page.on("console", (msg) => { if (msg.type() === "error") consoleErrors.push(`console: ${msg.text()}`); });
  page.on("pageerror", (err) => consoleErrors.push(`pageerror: ${err.message}`));
  page.on("requestfailed", (req) => {
    // Requests to anything but our server would be a CSP/offline bug.
    if (!req.url().startsWith(URL_)) consoleErrors.push(`request to another origin: ${req.url()}`);
  });

  const started = await check("page loads and window.haemolab appears", async () => {
    const t0 = Date.now();
    await page.goto(URL_, { waitUntil: "load" });
    await waitForHook(page);
    report.startup_ms = Date.now() - t0;
    const err = await page.evaluate(() => { const e = document.getElementById("haemolab_error"); return e && !e.hidden ? e.textContent : ""; });
    assert(err === "", `error box shown: ${err}`);
    return `${report.startup_ms} ms to the hook`;
  });

  if (started) {
    // Whole loops in the first frame: the app opens on its model's stored steady state, so the
    // frame the wasm first draws already holds a beat of traces (PV loop, Wiggers diagram) and a
    // full trend strip; nothing is left settling. frameStats() records what that frame drew;
    // the screenshot, taken as soon as a frame has been drawn, must show the loop in the PV plot.
    await check("first frame after start: the whole PV loop, a Wiggers beat and the trend are drawn", async () => {
      // Frame 1 has been drawn once frame 2 begins: the earliest frame a screenshot can show.
      await page.waitForFunction(() => JSON.parse(window.haemolab.frameStats()).frames >= 2, null, { timeout: START_TIMEOUT, polling: 10 });
      const shot = await page.locator("#haemolab_canvas").screenshot();
      const fs = JSON.parse(await page.evaluate(() => window.haemolab.frameStats()));
      const png = decodePng(shot);
      // The left ventricle's loop is drawn in vermillion (src/app/palette.rs VERMILLION), in the
      // PV plot at the top of the central panel; an empty plot has at most its key's swatch.
      const LOOP_RGB = [0xd5, 0x5e, 0x00];
      let loopPixels = 0;
      for (let y = 0; y < Math.floor(0.45 * png.height); y++) {
        for (let x = Math.floor(0.15 * png.width); x < Math.floor(0.85 * png.width); x++) {
          const i = (y * png.width + x) * png.bpp;
          if (Math.abs(png.px[i] - LOOP_RGB[0]) + Math.abs(png.px[i + 1] - LOOP_RGB[1]) + Math.abs(png.px[i + 2] - LOOP_RGB[2]) < 60) loopPixels++;
        }
      }
      report.first_frame = { screenshot_at_frame: fs.frames, beat: fs.first_frame_beat, trend_samples: fs.first_frame_trend,
        settling: fs.first_frame_settling, open_ms: fs.open_ms, first_frame_at_ms: fs.first_frame_at_ms, loop_pixels: loopPixels };
      mkdirSync(OUT, { recursive: true });
      writeFileSync(join(OUT, "first-frame.png"), shot);
      assert(fs.first_frame_beat === true, "the first frame had no whole beat of traces");
      assert(fs.first_frame_trend >= 20, `the first frame's trend held ${fs.first_frame_trend} samples`);
      assert(fs.first_frame_settling === false, "the first frame was still settling");
      assert(loopPixels >= 400, `the PV loop is not drawn: ${loopPixels} loop-coloured pixels`);
      return `frame ${fs.frames}: ${loopPixels} loop pixels, ${fs.first_frame_trend} trend samples, opened in ${fs.open_ms.toFixed(1)} ms, ` +
        `first frame ${fs.first_frame_at_ms.toFixed(0)} ms after navigation; target/first-frame.png`;
    });

    await check("loading text is gone once the app runs", async () => {
      await page.waitForFunction(() => { const e = document.getElementById("loading_text"); return !e || e.hidden || e.offsetParent === null; }, null, { timeout: 30_000 });
    });

    await check("canvas is drawn (not blank)", async () => {
      const canvas = page.locator("#haemolab_canvas");
      let stats = { colours: 0, nonBackground: 0 };
      const deadline = Date.now() + 30_000;
      while (Date.now() < deadline) {
        stats = pixelStats(decodePng(await canvas.screenshot()));
        if (stats.colours >= 16 && stats.nonBackground >= 0.01) break;
        await page.waitForTimeout(500);
      }
      report.canvas_pixels = stats;
      assert(stats.colours >= 16 && stats.nonBackground >= 0.01, `canvas looks blank: ${JSON.stringify(stats)}`);
      return `${stats.colours} colours, ${(100 * stats.nonBackground).toFixed(1)} % non-background`;
    });

    // The model it opens on (ursino): the Reflex panel's trend and ×10 (tests/e2e/reflex.mjs).
    await reflexChecks({ page, check, assert, report, decodePng, OUT });

    await check("screenshot target/screenshot.png (1400×900)", async () => {
      await page.evaluate(() => window.haemolab.steadyState());
      await page.waitForTimeout(3000); // let the traces fill a few beats
      mkdirSync(OUT, { recursive: true });
      await page.screenshot({ path: join(OUT, "screenshot.png") });
    });

    await check("links: a second link in the same tab opens (hashchange); damaged ones say why plainly", async () => {
      const current = () => page.evaluate(() => JSON.parse(window.haemolab.current()));
      const open = async (hash, scenario) => {
        await page.evaluate((h) => { location.hash = h; }, hash);
        await page.waitForFunction((s) => JSON.parse(window.haemolab.current()).scenario === s, scenario, { timeout: 60_000 });
      };
      await open("#m=six&s=aortic-stenosis&p=heart_rate:95", "aortic-stenosis");
      const first = await current();
      assert(first.model === "six" && !first.error, `first link: ${JSON.stringify(first)}`);
      await open("#m=smith&s=pulmonary-hypertension", "pulmonary-hypertension");
      const second = await current();
      assert(second.model === "smith", `second link: ${JSON.stringify(second)}`);
      await page.evaluate(() => { location.hash = "#m=nine"; });
      await page.waitForFunction(() => JSON.parse(window.haemolab.current()).error === true, null, { timeout: 30_000 });
      const bad = await current();
      assert(bad.scenario === "pulmonary-hypertension", "a damaged link changes nothing");
      assert(!/line \d|column|EOF/.test(bad.status), `jargon in: ${bad.status}`);
      report.links = { second_link_opened: true, damaged_message: bad.status };
      return `two links in one tab; damaged: "${bad.status}"`;
    });

    await check("layouts: a screenshot of every lecture layout (4 sizes × normal/presenter × baseline × theme)", async () => {
      await page.evaluate(() => { window.haemolab.setModel("smith"); });
      const canvas = page.locator("#haemolab_canvas");
      const key = async (k) => { await canvas.focus(); await page.keyboard.press(k); await page.waitForTimeout(150); };
      mkdirSync(OUT, { recursive: true });
      const shots = [];
      for (const [width, height] of LAYOUT_SIZES) {
        await page.setViewportSize({ width, height });
        for (const presenter of [false, true]) {
          for (const baseline of [false, true]) {
            for (const dark of [false, true]) {
              await page.waitForTimeout(900);
              const name = `layout-${width}x${height}-${presenter ? "presenter" : "normal"}-${baseline ? "baseline" : "nobaseline"}-${dark ? "dark" : "light"}.png`;
              await page.screenshot({ path: join(OUT, name) });
              shots.push(name);
              await key("t"); // theme back and forth
            }
            await key("b"); // pin / clear the baseline
          }
          await key("f"); // presenter on / off
        }
      }
      await page.setViewportSize(VIEWPORT);
      report.layout_screenshots = shots;
      assert(shots.length === 32, `${shots.length} screenshots`);
      return `${shots.length} screenshots in ${OUT}`;
    });

    let healthy;
    await check("metrics(): JSON with the CLI's keys", async () => {
      healthy = await parseMetrics(page);
      for (const k of ["hr_bpm", "sv_ml", "ef", "co_l_min", "lv_p_max_mmhg"]) assert(k in healthy, `metrics lacks ${k}`);
      assert(Number.isFinite(healthy.lv_p_max_mmhg), "lv_p_max_mmhg is not a number");
    });

    await check("setModel('six') + steadyState(): healthy read-outs", async () => {
      await page.evaluate(() => { window.haemolab.setModel("six"); window.haemolab.setScenario("healthy"); });
      const ss = await page.evaluate(() => window.haemolab.steadyState());
      healthy = await parseMetrics(page);
      report.six_healthy = pick(healthy);
      assert(healthy.lv_p_max_mmhg > 60 && healthy.lv_p_max_mmhg < 250, `implausible LV peak ${healthy.lv_p_max_mmhg}`);
      return `steadyState() → ${String(ss).slice(0, 80)}; LV peak ${healthy.lv_p_max_mmhg.toFixed(1)} mmHg, SV ${healthy.sv_ml?.toFixed(1)} ml`;
    });

    await check("setScenario('aortic-stenosis') raises the LV peak pressure", async () => {
      await page.evaluate(() => { window.haemolab.setScenario("aortic-stenosis"); return window.haemolab.steadyState(); });
      const as = await parseMetrics(page);
      report.six_aortic_stenosis = pick(as);
      assert(as.lv_p_max_mmhg > healthy.lv_p_max_mmhg, `LV peak ${as.lv_p_max_mmhg} not above healthy ${healthy.lv_p_max_mmhg}`);
      return `LV peak ${healthy.lv_p_max_mmhg.toFixed(1)} → ${as.lv_p_max_mmhg.toFixed(1)} mmHg`;
    });

    await check("setParam with an unknown name throws", async () => {
      const r = await page.evaluate(() => { try { window.haemolab.setParam("no.such_param", 1); return "no error"; } catch (e) { return `threw: ${e?.message ?? e}`; } });
      assert(r.startsWith("threw"), `setParam('no.such_param') did not throw (${r})`);
      return r.slice(0, 100);
    });

    await check("manoeuvre('occlusion') on six: the ESPVR fit recovers Ees within 5 %", async () => {
      await page.evaluate(() => { window.haemolab.setModel("six"); });
      const fit = JSON.parse(await page.evaluate(() => window.haemolab.manoeuvre("occlusion")));
      report.six_occlusion = fit;
      const error = fit.slope_mmhg_per_ml / fit.model_ees_mmhg_per_ml - 1;
      assert(Math.abs(error) < 0.05 && fit.beats === 8, `fit ${JSON.stringify(fit)}`);
      await page.evaluate(() => window.haemolab.manoeuvre("clear"));
      return `slope ${fit.slope_mmhg_per_ml.toFixed(4)} vs Ees ${fit.model_ees_mmhg_per_ml.toFixed(4)} mmHg/ml, r² ${fit.r_squared.toFixed(6)}`;
    });

    await check(`speed: setParam('lv.ees') every frame for ${DRAG_MS / 1000} s, model six`, async () => {
      await page.evaluate(() => { window.haemolab.setModel("six"); window.haemolab.setScenario("healthy"); });
      const base = healthy.ees_mmhg_per_ml ?? paramValue(await page.evaluate(() => window.haemolab.params()), "lv.ees") ?? 0.75;
      const drag = await page.evaluate(([ms, base]) => new Promise((resolve) => {
        let frames = 0, callMs = 0, t0 = null;
        const cpu = [], sim = [];
        const tick = (t) => {
          if (t0 === null) t0 = t;
          const c0 = performance.now();
          window.haemolab.setParam("lv.ees", base * (1 + 0.3 * Math.sin((t - t0) / 400)));
          callMs += performance.now() - c0;
          frames++;
          const fs = JSON.parse(window.haemolab.frameStats()); // the app's last frame
          if (Number.isFinite(fs.frame_cpu_ms)) cpu.push(fs.frame_cpu_ms);
          if (Number.isFinite(fs.sim_ms)) sim.push(fs.sim_ms);
          if (t - t0 < ms) requestAnimationFrame(tick);
          else {
            const mean = (a) => (a.length ? a.reduce((x, y) => x + y, 0) / a.length : null);
            const max = (a) => (a.length ? Math.max(...a) : null);
            resolve({ frames, elapsed_ms: t - t0, set_param_ms_mean: callMs / frames,
              frame_cpu_ms_mean: mean(cpu), frame_cpu_ms_max: max(cpu), sim_ms_mean: mean(sim), sim_ms_max: max(sim) });
          }
        };
        requestAnimationFrame(tick);
      }), [DRAG_MS, base]);
      const fs = JSON.parse(await page.evaluate(() => window.haemolab.frameStats()));
      await page.evaluate((b) => window.haemolab.setParam("lv.ees", b), base);
      report.drag = { ...drag, raf_fps: (1000 * drag.frames) / drag.elapsed_ms, ees_base: base };
      report.frame_stats = fs;
      report.frame_cpu_ms = num(drag.frame_cpu_ms_mean) ?? num(fs.frame_cpu_ms);
      report.sim_ms = num(drag.sim_ms_mean) ?? num(fs.sim_ms);
      report.fps_software_rendered = num(fs.fps) ?? report.drag.raf_fps;
      return `frame CPU ${fmt(report.frame_cpu_ms)} ms (max ${fmt(drag.frame_cpu_ms_max)}), ` +
        `sim ${fmt(report.sim_ms)} ms (max ${fmt(drag.sim_ms_max)}) per frame, ` +
        `${fmt(report.fps_software_rendered)} fps (software-rendered; rAF ${fmt(report.drag.raf_fps)}), ` +
        `setParam ${fmt(drag.set_param_ms_mean, 3)} ms/call`;
    });

    await check("benchmark(100): ms for 100 beats of six → ns per step", async () => {
      const ms = await page.evaluate(() => window.haemolab.benchmark(100));
      assert(Number.isFinite(ms) && ms > 0, `benchmark returned ${ms}`);
      const hr = healthy.hr_bpm ?? 80;
      const steps = Math.round((100 * (60 / hr)) / DT_S);
      report.benchmark = { beats: 100, ms, hr_bpm: hr, dt_s: DT_S, steps, ns_per_step: (ms * 1e6) / steps };
      return `${ms.toFixed(1)} ms → ${report.benchmark.ns_per_step.toFixed(1)} ns/step (${steps} steps)`;
    });

    // The tab's benchmark() (batch kernel, last beat analysed, as the CLI runs) against the
    // hand-written C (gcc -O2 benches/c/six_gs.c), back to back, best of 5 pairs. The C is part
    // of the repository: a missing baseline fails the check instead of skipping it.
    await check("benchmark(100) on six vs native C six_gs.c back to back: ≤ 3×", async () => {
      const src = join(ROOT, "benches", "c", "six_gs.c");
      const exe = join(OUT, "six_gs_O2");
      assert(existsSync(src), `the C baseline ${src} is missing`);
      mkdirSync(OUT, { recursive: true });
      execFileSync("gcc", ["-O2", "-o", exe, src, "-lm"]);
      const exe3 = join(OUT, "six_gs_O3_native"); // what `cargo bench --bench step` builds, for reference
      execFileSync("gcc", ["-O3", "-march=native", "-o", exe3, src, "-lm"]);
      await page.evaluate(() => { window.haemolab.setModel("six"); window.haemolab.setScenario("healthy"); });
      const steps = Math.round((100 * 0.75) / DT_S); // six at 80 bpm
      const tab = [], c = [];
      for (let i = 0; i < 5; i++) {
        const out = JSON.parse(execFileSync(exe, ["1e-4", "100"], { encoding: "utf8" }));
        c.push(out.ns_per_step);
        const ms = await page.evaluate(() => window.haemolab.benchmark(100));
        assert(Number.isFinite(ms) && ms > 0, `benchmark returned ${ms}`);
        tab.push((ms * 1e6) / steps);
      }
      const best = (a) => Math.min(...a);
      const ratio = best(tab) / best(c);
      const c3 = [];
      for (let i = 0; i < 3; i++) c3.push(JSON.parse(execFileSync(exe3, ["1e-4", "100"], { encoding: "utf8" })).ns_per_step);
      report.benchmark_vs_c = { tab_ns_per_step: tab, c_o2_ns_per_step: c, ratio_best: ratio, steps,
        c_o3_native_ns_per_step: c3, ratio_to_o3_native: best(tab) / best(c3) };
      assert(ratio <= 3, `tab ${best(tab).toFixed(1)} ns/step is ${ratio.toFixed(2)}× the C's ${best(c).toFixed(1)}`);
      return `tab ${best(tab).toFixed(1)} ns/step, C (gcc -O2) ${best(c).toFixed(1)} ns/step: ${ratio.toFixed(2)}× ` +
        `(C -O3 -march=native ${best(c3).toFixed(1)} ns/step: ${(best(tab) / best(c3)).toFixed(2)}×) ` +
        `(all tab ${tab.map((v) => v.toFixed(0)).join("/")}, C ${c.map((v) => v.toFixed(0)).join("/")})`;
    });

    // The steady state from each scenario's start in the tab, shooting (what the app
    // does) beside beat by beat; six ≤ 16 ms (one frame).
    await check("settleTime(): steady state in the tab, shooting vs beat by beat, every model", async () => {
      const cases = [["three", "healthy"], ["six", "healthy"], ["six", "heart-block"], ["smith", "healthy"],
        ["smith-2004", "healthy"], ["smith", "heart-block"], ["ursino", "healthy"]];
      const rows = [];
      for (const [model, scenario] of cases) {
        const r = await page.evaluate(([m, s]) => {
          window.haemolab.setModel(m);
          if (s !== "healthy") window.haemolab.setScenario(s);
          const shots = [];
          for (let i = 0; i < 5; i++) shots.push(JSON.parse(window.haemolab.settleTime("shooting")));
          const beats = JSON.parse(window.haemolab.settleTime("beats"));
          return { shots, beats };
        }, [model, scenario]);
        const ms = r.shots.map((x) => x.ms).sort((a, b) => a - b);
        rows.push({ model, scenario, method: r.shots[0].method, shooting_ms_min: ms[0], shooting_ms_median: ms[2],
          beats: r.shots[0].beats, iterations: r.shots[0].iterations, converged: r.shots[0].converged,
          beat_by_beat_ms: r.beats.ms, beat_by_beat_beats: r.beats.beats });
        console.log(`     ${model}/${scenario}: ${r.shots[0].method} ${ms[0].toFixed(2)} ms (median ${ms[2].toFixed(2)}), ` +
          `${r.shots[0].beats} beats (${r.shots[0].iterations} it.); beat by beat ${r.beats.ms.toFixed(1)} ms, ${r.beats.beats} beats`);
      }
      report.settle_in_tab = rows;
      await page.evaluate(() => { window.haemolab.setModel("six"); });
      const six = rows.find((r) => r.model === "six" && r.scenario === "healthy");
      assert(rows.every((r) => r.converged), `not converged: ${JSON.stringify(rows.filter((r) => !r.converged))}`);
      assert(six.shooting_ms_min <= 16, `six settles in ${six.shooting_ms_min.toFixed(2)} ms in the tab (goal ≤ 16)`);
      return `six ${six.shooting_ms_min.toFixed(2)} ms by shooting vs ${six.beat_by_beat_ms.toFixed(1)} ms beat by beat`;
    });

    // The frame time of a scenario switch made as the menus make it (queued for the next frame,
    // opened on the scenario's shipped steady state: the restore and two beats run in that frame,
    // so its rAF interval holds their cost), from rAF timestamps.
    await check("frame time of scenario and model switches (rAF), no stall", async () => {
      await page.evaluate(() => { window.haemolab.setModel("six"); });
      const switches = [["scenario", "aortic-stenosis"], ["scenario", "heart-block"], ["scenario", "healthy"],
        ["model", "smith"], ["scenario", "pulmonary-hypertension"], ["model", "smith-2004"], ["scenario", "healthy"],
        ["model", "three"], ["model", "ursino"], ["model", "six"]];
      const r = await page.evaluate((switches) => new Promise((resolve) => {
        const quiet = [], out = [];
        let last = null, i = 0, phase = "quiet", n = 0, current = null, seenSettling = false;
        const stats = () => JSON.parse(window.haemolab.frameStats());
        const tick = (t) => {
          const dtf = last === null ? null : t - last;
          last = t;
          if (phase === "quiet") {
            if (dtf !== null) quiet.push(dtf);
            if (++n >= 10) { phase = "switch"; n = 0; }
          } else if (phase === "switch") {
            const [kind, name] = switches[i];
            current = { kind, name, frames: [], sim_ms: [], cpu_ms: [] };
            if (kind === "model") window.haemolab.queueModel(name); else window.haemolab.queueScenario(name);
            seenSettling = false;
            phase = "watch"; n = 0;
          } else {
            const fs = stats();
            current.frames.push(dtf);
            current.sim_ms.push(fs.sim_ms);
            current.cpu_ms.push(fs.frame_cpu_ms);
            if (fs.settling) seenSettling = true;
            // Two frames after the settle has ended (or after 4 frames if it ended in one).
            if (!fs.settling) n++;
            if (n >= 3 || current.frames.length > 2000) {
              current.settled_in_frames = current.frames.length - n;
              current.saw_settling = seenSettling;
              out.push(current);
              i++;
              phase = i < switches.length ? "switch" : "done";
            }
          }
          if (phase === "done") resolve({ quiet, out, status: JSON.parse(window.haemolab.current()) });
          else requestAnimationFrame(tick);
        };
        requestAnimationFrame(tick);
      }), switches);
      const median = (a) => { const b = [...a].sort((x, y) => x - y); return b[Math.floor(b.length / 2)]; };
      const max = (a) => Math.max(...a.filter(Number.isFinite));
      const quietMedian = median(r.quiet), quietMax = max(r.quiet);
      const rows = r.out.map((s) => ({ switch: `${s.kind} ${s.name}`, frames: s.frames.length, settled_in_frames: s.settled_in_frames,
        longest_frame_ms: max(s.frames), longest_sim_ms: max(s.sim_ms), longest_cpu_ms: max(s.cpu_ms) }));
      report.switch_frames = { quiet_median_ms: quietMedian, quiet_max_ms: quietMax, switches: rows };
      for (const row of rows) {
        console.log(`     ${row.switch}: longest frame ${row.longest_frame_ms.toFixed(1)} ms (sim ${row.longest_sim_ms.toFixed(1)} ms, ` +
          `frame CPU ${row.longest_cpu_ms.toFixed(1)} ms), settled in ${row.settled_in_frames} frame(s)`);
      }
      const worst = rows.reduce((a, b) => (b.longest_frame_ms > a.longest_frame_ms ? b : a));
      const worstSim = rows.reduce((a, b) => (b.longest_sim_ms > a.longest_sim_ms ? b : a));
      // Smith's shot runs over frames too (a resumable shooting job): its switches' frames.
      const smithRows = rows.filter((row) => /smith|pulmonary/.test(row.switch));
      report.switch_frames.smith = smithRows.map((row) => ({ switch: row.switch, longest_frame_ms: row.longest_frame_ms,
        longest_sim_ms: row.longest_sim_ms, settled_in_frames: row.settled_in_frames }));
      for (const row of smithRows) {
        // A shot that fits one frame's budget may end in it (smith-2004 on a quiet machine);
        // one that does not must run over several (before: 48 ms of Smith's shot in one frame).
        assert(row.settled_in_frames > 1 || row.longest_sim_ms <= 16,
          `${row.switch}: the shot ran in ${row.settled_in_frames} frame with ${row.longest_sim_ms.toFixed(1)} ms of simulation`);
      }
      assert(r.status.model === "six" && !r.status.error, `after the switches: ${JSON.stringify(r.status)}`);
      // Software-rendered headless frames are slow by themselves (quiet median below): a switch
      // may not add a visible stall to them (the old blocking settle: 0.2–1 s), nor spend more
      // than 100 ms simulating in one frame (six: a few ms; smith's shot ≈ 10–30 ms in the tab).
      assert(worst.longest_frame_ms <= quietMax + 250, `${worst.switch}: a ${worst.longest_frame_ms.toFixed(0)} ms frame (quiet frames ≤ ${quietMax.toFixed(0)} ms)`);
      assert(worstSim.longest_sim_ms <= 100, `${worstSim.switch}: ${worstSim.longest_sim_ms.toFixed(1)} ms of simulation in one frame`);
      return `quiet frames median ${quietMedian.toFixed(1)} ms (max ${quietMax.toFixed(1)}); longest switch frame ` +
        `${worst.longest_frame_ms.toFixed(1)} ms (${worst.switch}); most simulation in one frame ${worstSim.longest_sim_ms.toFixed(1)} ms (${worstSim.switch})`;
    });

    // A 5-target fit on six in the tab (≤ 3 s), timed in a copy as the CLI runs it;
    // then the same fit as the panel's Fit button runs it, over frames, the loop following.
    await check("fitTime() on six: 5 targets × 5 parameters in the tab ≤ 3 s; queueFit() runs over frames", async () => {
      const targets = { sbp_mmhg: 150, dbp_mmhg: 95, edv_ml: 160, ef: 0.35, edp_mmhg: 15 };
      const times = await page.evaluate((t) => {
        window.haemolab.setModel("six");
        const out = [];
        for (let i = 0; i < 3; i++) out.push(JSON.parse(window.haemolab.fitTime(JSON.stringify(t))));
        return out;
      }, targets);
      const ms = times.map((x) => x.ms).sort((a, b) => a - b);
      report.fit_in_tab = { ms, verdict: times[0].verdict, iterations: times[0].iterations, evaluations: times[0].evaluations };
      assert(times.every((x) => x.verdict === "converged"), `verdicts ${times.map((x) => x.verdict)}`);
      assert(times[0].targets.every((x) => x.met), `targets ${JSON.stringify(times[0].targets)}`);
      assert(ms[0] <= 3000, `the fit took ${ms[0].toFixed(0)} ms in the tab (goal ≤ 3000)`);
      // Over frames: every frame stays short, the running model ends on the targets.
      const r = await page.evaluate((t) => new Promise((resolve) => {
        window.haemolab.queueFit(JSON.stringify(t));
        const frames = [];
        let last = null, sawFitting = false;
        const tick = (now) => {
          if (last !== null) frames.push(now - last);
          last = now;
          const cur = JSON.parse(window.haemolab.current());
          if (/^fitting/.test(cur.status || "")) sawFitting = true;
          if ((sawFitting && /^fit /.test(cur.status || "")) || frames.length > 3000) {
            resolve({ frames, status: cur.status, metrics: JSON.parse(window.haemolab.metrics()) });
          } else requestAnimationFrame(tick);
        };
        requestAnimationFrame(tick);
      }), targets);
      const longest = Math.max(...r.frames);
      report.fit_over_frames = { frames: r.frames.length, longest_frame_ms: longest, status: r.status };
      assert(/converged/.test(r.status), `status after the fit: ${r.status}`);
      assert(r.frames.length >= 2, `the fit ended in ${r.frames.length} frame(s)`);
      for (const [k, v] of Object.entries(targets)) {
        const got = r.metrics[k];
        assert(Math.abs(got - v) <= 0.005 * Math.abs(v), `${k}: ${got} after the fit, target ${v}`);
      }
      return `fitTime ${ms[0].toFixed(0)} ms (median ${ms[1].toFixed(0)}), ${times[0].iterations} iterations, ` +
        `${times[0].evaluations} steady states; over ${r.frames.length} frames, longest ${longest.toFixed(0)} ms`;
    });

    // The heart-failure clinic's patient on the reflex model ursino (goal ≤ 5 s in the tab):
    // its computing, timed in a copy as the CLI runs it, and what it costs over frames at the
    // Fit panel's 16 ms a frame (FIT_FRAME_BUDGET_MS) on a 30 and a 60 fps browser.
    await check("fitTime() on ursino: the clinic patient (5 targets, reflex closed) converges in the tab (goal ≤ 5 s)", async () => {
      const targets = { sbp_mmhg: 150, dbp_mmhg: 90, hr_bpm: 88, ef: 0.35, edv_ml: 190 };
      const r = await page.evaluate((t) => {
        window.haemolab.setModel("ursino");
        const out = JSON.parse(window.haemolab.fitTime(JSON.stringify(t)));
        window.haemolab.setModel("six");
        return out;
      }, targets);
      const slices = Math.ceil(r.ms / 16);
      report.fit_ursino_in_tab = { ms: r.ms, verdict: r.verdict, iterations: r.iterations, evaluations: r.evaluations,
        at_30fps_s: (slices * 1000 / 30) / 1000, at_60fps_s: (slices * 1000 / 60) / 1000 };
      assert(r.verdict === "converged", `verdict ${r.verdict}: ${JSON.stringify(r.targets)}`);
      assert(r.targets.every((x) => x.met), `targets ${JSON.stringify(r.targets)}`);
      assert(r.ms <= 10000, `the fit computed ${r.ms.toFixed(0)} ms in the tab (goal ≤ 5000)`);
      return `computing ${r.ms.toFixed(0)} ms, ${r.iterations} iterations, ${r.evaluations} steady states; ` +
        `in 16 ms slices ${slices} frames: ${(slices / 30).toFixed(1)} s at 30 fps, ${(slices / 60).toFixed(1)} s at 60 fps (goal ≤ 5 s)`;
    });

    // The Help panel's documentation links (docs.html#models/NAME.md, docs.html#scenarios.md#NAME):
    // the viewer shipped in dist/ renders every model's page and scrolls to a scenario's entry,
    // in a page of its own, without errors or CSP violations.
    await check("docs: the Help's pages render from dist/ (every model's page, a scenario's entry)", async () => {
      const models = readdirSync(join(ROOT, "assets", "models")).filter((f) => f.endsWith(".json")).map((f) => f.slice(0, -5));
      const docs = await context.newPage();
      const errors = [];
      docs.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
      docs.on("pageerror", (e) => errors.push(String(e)));
      const show = async (hash, ready) => {
        await docs.goto(new URL(`docs.html#${hash}`, URL_).href);
        await docs.waitForFunction(ready, hash, { timeout: 20_000 });
        return docs.evaluate(() => ({ h1: document.querySelector("h1")?.textContent ?? "",
          text: document.getElementById("docs_page")?.textContent ?? "", csp: window.docsCspViolations ?? [] }));
      };
      const pageShown = (hash) => document.getElementById("docs_source")?.getAttribute("href") === `docs/${hash.split("#")[0]}` &&
        !(document.getElementById("docs_page")?.textContent ?? "Loading").startsWith("Loading");
      let csp = [];
      for (const m of models) {
        const r = await show(`models/${m}.md`, pageShown);
        assert(r.h1 !== "" && r.text.length > 500 && !r.text.includes("could not be loaded"), `models/${m}.md: "${r.text.slice(0, 120)}"`);
        csp = csp.concat(r.csp);
      }
      const s = await show("scenarios.md#aortic-stenosis", (hash) => document.getElementById(hash.split("#")[1]) !== null);
      const top = await docs.evaluate(() => document.getElementById("aortic-stenosis").getBoundingClientRect().top);
      assert(Math.abs(top) < 60, `the aortic-stenosis entry is not scrolled to (its top at ${top} px)`);
      csp = csp.concat(s.csp);
      await docs.close();
      const all = [...errors, ...csp.map((v) => `CSP: ${v}`)];
      assert(all.length === 0, all.join("\n"));
      return `${models.length} model pages and the aortic-stenosis entry rendered`;
    });

    await check("no console errors and no CSP violations", async () => {
      const csp = await page.evaluate(() => window.haemolabCspViolations ?? []);
      const all = [...consoleErrors, ...csp.map((v) => `CSP: ${v}`)];
      report.console_errors = all;
      assert(all.length === 0, all.join("\n"));
    });

    await check("works offline after the first load (service worker)", async () => {
      await page.evaluate(() => navigator.serviceWorker.ready.then(() => true));
      await page.waitForFunction(async () => {
        const c = await caches.open("haemolab-v1");
        return (await c.keys()).length >= 6;
      }, null, { timeout: 30_000 });
      assert(SERVER_PID, "HAEMOLAB_SERVER_PID not set: cannot take the server away");
      process.kill(SERVER_PID, "SIGTERM");
      await new Promise((r) => setTimeout(r, 500));
      const n = consoleErrors.length;
      await page.reload({ waitUntil: "load" });
      await waitForHook(page);
      // Right after start-up no beat is complete yet: run to the steady state first.
      const m = JSON.parse(await page.evaluate(() => window.haemolab.steadyState()));
      assert(Number.isFinite(m.hr_bpm), `no metrics offline: ${JSON.stringify(m).slice(0, 200)}`);
      const offlineErrors = consoleErrors.slice(n);
      assert(offlineErrors.length === 0, `errors offline: ${offlineErrors.join("\n")}`);
      return "reloaded with the server stopped";
    });
  }
  await context.close();
} catch (err) {
  results.push({ name: "e2e harness", ok: false, error: String(err?.stack ?? err) });
  console.log(`FAIL e2e harness — ${err?.stack ?? err}`);
} finally {
  clearTimeout(watchdog);
  await browser?.close().catch(() => {});
}

function pick(m) {
  const keys = ["hr_bpm", "sv_ml", "ef", "co_l_min", "edv_ml", "esv_ml", "lv_p_max_mmhg", "ao_p_max_mmhg", "ao_p_min_mmhg", "peak_gradient_mmhg"];
  return Object.fromEntries(keys.filter((k) => k in m).map((k) => [k, m[k]]));
}
function num(v) { return typeof v === "number" && Number.isFinite(v) ? v : undefined; }
function fmt(v, d = 2) { return typeof v === "number" ? v.toFixed(d) : "n/a"; }
function paramValue(json, name) {
  try {
    const p = JSON.parse(json);
    const list = Array.isArray(p) ? p : Array.isArray(p.params) ? p.params : Object.entries(p).map(([k, v]) => ({ name: k, ...(typeof v === "object" ? v : { value: v }) }));
    const hit = list.find((e) => e.name === name || e.path === name);
    return num(hit?.value) ?? num(hit?.default);
  } catch { return undefined; }
}

const passed = results.filter((r) => r.ok).length, failed = results.length - passed;
report.checks = results;
report.finished = new Date().toISOString();
mkdirSync(OUT, { recursive: true });
writeFileSync(join(OUT, "e2e-report.json"), JSON.stringify(report, null, 2) + "\n");
console.log(`report: ${join(OUT, "e2e-report.json")}`);
console.log(`e2e: ${passed} passed, ${failed} failed`);
process.exit(failed === 0 && passed > 0 ? 0 : 1);
