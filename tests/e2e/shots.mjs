// `node tests/e2e/shots.mjs URL OUTDIR` — the documentation's 1280×720 pictures of the default
// adult: resting in presenter mode with a baseline pinned before a real change, and the
// bedside scenarios (haemorrhage class II and III, tamponade, severe chronic and acute AR).
// Not part of CI (the e2e's layout pictures are); run it against a served dist/ to refresh
// docs/img/.
import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { launchChromium } from "./browser.mjs";

// playwright-core is installed in web/ (.ci/setup), not beside this file.
const require = createRequire(join(dirname(fileURLToPath(import.meta.url)), "..", "..", "web", "package.json"));
const { chromium } = require("playwright-core");

const [url, out] = process.argv.slice(2);
const browser = await launchChromium(chromium);
const page = await (await browser.newContext({ viewport: { width: 1280, height: 720 }, deviceScaleFactor: 1 })).newPage();
const ready = async () => {
  await page.waitForFunction(() => window.haemolab && window.haemolab.current, null, { timeout: 60_000 });
  await page.waitForTimeout(1500);
};
const shots = [
  ["adult-haemorrhage-class-ii", "#m=adult&s=haemorrhage-class-ii"],
  ["adult-haemorrhage-class-iii", "#m=adult&s=haemorrhage-class-iii"],
  ["adult-tamponade", "#m=adult&s=tamponade"],
  ["adult-aortic-regurgitation-severe", "#m=adult&s=aortic-regurgitation-severe"],
  ["adult-aortic-regurgitation-acute", "#m=adult&s=aortic-regurgitation-acute"],
];
for (const [name, hash] of shots) {
  await page.goto(`${url}?dev${hash}`, { waitUntil: "load" });
  await ready();
  await page.screenshot({ path: `${out}/${name}.png` });
  console.log(`${name}: ${await page.evaluate(() => window.haemolab.current())}`);
}
// Presenter mode, baseline pinned, then a real change (a 15 % blood loss) run for a while.
await page.goto(`${url}?dev#m=adult`, { waitUntil: "load" });
await ready();
await page.locator("#haemolab_canvas").click({ position: { x: 640, y: 700 } });
await page.keyboard.press("b");
const params = JSON.parse(await page.evaluate(() => window.haemolab.params()));
const found = params.find((p) => p.path === "blood.total_volume");
const change = found ? [found.path, found.value] : null;
if (change) await page.evaluate(([k, v]) => window.haemolab.setParam(k, v), [change[0], change[1] * 0.85]);
await page.evaluate(() => window.haemolab.run(20));
await page.keyboard.press("f");
await page.waitForTimeout(1500);
await page.screenshot({ path: `${out}/adult-presenter-baseline.png` });
console.log(`presenter: changed ${change ? change[0] : "nothing"}`);
await browser.close();
