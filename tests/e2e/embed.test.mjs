// End-to-end test of embed mode in headless Chromium: a host page (another origin, as a
// slide deck or a course page is) frames the app twice with different views, and each
// frame's `window.haemolab` must say it drew its own model and view; both canvases must
// fill their frames and show a drawing (not a blank page). Then a slide-style page with one
// iframe (a scenario's PV loop only) is photographed for docs/guide/app.md.
//
//   HAEMOLAB_URL=http://127.0.0.1:PORT/ node tests/e2e/embed.test.mjs
//
// `bash .ci/e2e` serves dist/ and runs this. Writes $CARGO_TARGET_DIR/embed-slide.png
// (else target/). Prints "embed e2e: N passed, N failed" last.

import { createRequire } from "node:module";
import { mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { checker, launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");

const URL_ = (process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/").replace(/\/?$/, "/");
const OUT = process.env.CARGO_TARGET_DIR ?? join(ROOT, "target");
const START_TIMEOUT = 120_000; // two apps on software WebGL, 2 busy cores

const { results, check, assert } = checker();

// The views framed side by side: the six-compartment model's PV loop only (aortic
// stenosis, paused), and ursino's Wiggers diagram with two sliders and the read-outs.
const FRAMES = [
  { id: "a", fragment: "#m=six&s=aortic-stenosis&embed=1&plots=pv&paused=1", model: "six", scenario: "aortic-stenosis",
    plots: "pv", panels: ["pv"], controls: [] },
  { id: "b", fragment: "#m=ursino&embed=1&plots=wiggers&controls=heart_rate,blood.total_volume&readouts=1&theme=dark",
    model: "ursino", scenario: "healthy", plots: "wiggers", panels: ["controls", "readouts", "wiggers"],
    controls: ["heart_rate", "blood.total_volume"] },
];

/** A host page (the browser's own about:blank origin, not the app's) with `frames`. */
function hostPage(frames, body = "") {
  const iframes = frames.map((f) => `<iframe id="${f.id}" src="${URL_}${f.fragment}" width="${f.width ?? 560}" ` +
    `height="${f.height ?? 400}" style="border:1px solid #888" title="HaemoLab ${f.model}"></iframe>`).join("\n");
  return `<!DOCTYPE html><html><head><meta charset="utf-8"><title>host</title></head><body>${body}${iframes}</body></html>`;
}

/** The Playwright frame of iframe #id, once its app has drawn frames (its hook's frameStats). */
async function appFrame(page, id) {
  const handle = await page.waitForSelector(`iframe#${id}`);
  const frame = await handle.contentFrame();
  assert(frame, `iframe ${id} has no frame`);
  await frame.waitForFunction(() => window.haemolab && JSON.parse(window.haemolab.frameStats()).frames >= 2
    && !JSON.parse(window.haemolab.frameStats()).settling && window.haemolab.view() !== "{}", null,
  { timeout: START_TIMEOUT, polling: 500 });
  return { frame, handle };
}

/** Size of a screenshot's PNG [bytes]: a blank or flat frame compresses to 2–5 kB, drawn plots
 *  and text to tens of kB. */
async function pngBytes(handle) {
  return (await handle.screenshot()).length;
}

const browser = await launchChromium(chromium);
try {
  const page = await browser.newPage({ viewport: { width: 1200, height: 500 } });
  page.on("pageerror", (e) => console.log(`page error: ${e}`));
  await page.setContent(hostPage(FRAMES));

  for (const f of FRAMES) {
    await check(`frame ${f.id}: ${f.model} ${f.plots} drawn through its own window.haemolab`, async () => {
      const { frame, handle } = await appFrame(page, f.id);
      const [model, scenario, view, size] = await frame.evaluate(() => [window.haemolab.model(),
        window.haemolab.scenario(), JSON.parse(window.haemolab.view()),
        (() => { const c = document.getElementById("haemolab_canvas"); return [c.clientWidth, c.clientHeight]; })()]);
      assert(model === f.model, `model ${model}, want ${f.model}`);
      assert(scenario === f.scenario, `scenario ${scenario}, want ${f.scenario}`);
      assert(view.embed === true && view.plots === f.plots, `view ${JSON.stringify(view)}`);
      assert(JSON.stringify([...view.panels].sort()) === JSON.stringify([...f.panels].sort()),
        `panels ${view.panels}, want ${f.panels}`);
      assert(JSON.stringify(view.controls) === JSON.stringify(f.controls), `controls ${view.controls}`);
      const box = await handle.boundingBox();
      // The canvas fills its frame (less the 1-px border on each side).
      assert(Math.abs(size[0] - (box.width - 2)) <= 1 && Math.abs(size[1] - (box.height - 2)) <= 1,
        `canvas ${size} in a frame of ${box.width}×${box.height}`);
      const bytes = await pngBytes(handle);
      assert(bytes > 15_000, `the frame's picture is ${bytes} bytes of PNG: blank?`);
      return `${model}/${scenario}, panels ${view.panels.join("+")}, canvas ${size.join("×")}, PNG ${bytes} B`;
    });
  }

  await check("the frames are independent: pausing one leaves the other running", async () => {
    const a = (await appFrame(page, "a")).frame, b = (await appFrame(page, "b")).frame;
    const t = async (fr) => fr.evaluate(() => window.haemolab.simTime());
    const [a0, b0] = [await t(a), await t(b)];
    await page.waitForTimeout(2000);
    const [a1, b1] = [await t(a), await t(b)];
    assert(a1 === a0, `frame a is paused by its link but ran ${a1 - a0} s`);
    assert(b1 > b0, `frame b should run: ${b0} → ${b1}`);
    return `a stayed at ${a0.toFixed(2)} s, b ran ${(b1 - b0).toFixed(2)} s`;
  });

  await check("a resized frame resizes the app", async () => {
    const { frame, handle } = await appFrame(page, "a");
    await handle.evaluate((el) => { el.width = "420"; el.height = "300"; });
    await frame.waitForFunction(() => (() => { const c = document.getElementById("haemolab_canvas"); return c.clientWidth === 420 && c.clientHeight === 300; })(), null,
      { timeout: 10_000 });
    return "420×300";
  });

  await check("slide demo: an iframe with a scenario's PV loop only (screenshot)", async () => {
    const slide = await browser.newPage({ viewport: { width: 1280, height: 720 } });
    const head = `<div style="font-family:sans-serif;padding:20px 40px;background:#fff">` +
      `<h1 style="margin:0 0 16px;font-size:40px;color:#1b1b1b">Aortic stenosis: the pressure–volume loop</h1>` +
      `<div style="display:flex;gap:24px;align-items:flex-start">` +
      `<ul style="font-size:26px;line-height:1.6;color:#333;width:400px;margin:0">` +
      `<li>Higher systolic LV pressure</li><li>Smaller stroke volume</li><li>Loop taller and narrower</li>` +
      `<li><i>open in HaemoLab to drag the sliders</i></li></ul>`;
    const html = hostPage([{ id: "s", model: "six", width: 760, height: 560,
      fragment: "#m=six&s=aortic-stenosis&embed=1&plots=pv" }], head).replace("</body>", "</div></div></body>");
    await slide.setContent(html);
    const { frame } = await appFrame(slide, "s");
    const view = JSON.parse(await frame.evaluate(() => window.haemolab.view()));
    assert(view.plots === "pv", `view ${JSON.stringify(view)}`);
    await slide.waitForTimeout(1500); // a few beats drawn
    mkdirSync(OUT, { recursive: true });
    const path = join(OUT, "embed-slide.png");
    await slide.screenshot({ path });
    await slide.close();
    return path;
  });
} finally {
  await browser.close();
}
const passed = results.filter((r) => r.ok).length;
console.log(`embed e2e: ${passed} passed, ${results.length - passed} failed`);
process.exit(passed === results.length ? 0 : 1);
