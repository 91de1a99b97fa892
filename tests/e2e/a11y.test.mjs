// Screen-reader path in headless Chromium: the app's off-screen DOM mirror (src/web_mirror.rs)
// is read through the accessibility tree, as a screen reader reads it. Controls are found
// by role and name (Playwright's getByRole, and CDP Accessibility.getFullAXTree), operating
// one changes the read-outs and the live summary, and the canvas's app follows (one command
// path: window.haemolab shows the same parameter).
//
//   HAEMOLAB_URL=http://127.0.0.1:PORT/ node tests/e2e/a11y.test.mjs
//
// Prints "a11y e2e: N passed, N failed" last.

import { createRequire } from "node:module";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { checker, launchChromium } from "./browser.mjs";

const ROOT = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const require = createRequire(join(ROOT, "web", "package.json"));
const { chromium } = require("playwright-core");
const URL_ = (process.env.HAEMOLAB_URL ?? "http://127.0.0.1:8080/").replace(/\/?$/, "/");
const START_TIMEOUT = 120_000;

const { results, check, assert } = checker();

const browser = await launchChromium(chromium);
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  page.on("pageerror", (e) => console.log(`page error: ${e}`));
  await page.goto(`${URL_}#m=three`);
  await page.waitForFunction(() => window.haemolab && JSON.parse(window.haemolab.frameStats()).frames > 5
    && !JSON.parse(window.haemolab.frameStats()).settling, null, { timeout: START_TIMEOUT, polling: 500 });

  await check("the accessibility tree has the model and scenario selects, sliders, table, live summary", async () => {
    const model = page.getByRole("combobox", { name: "Model" });
    const scenario = page.getByRole("combobox", { name: "Scenario" });
    await model.waitFor({ state: "attached", timeout: 10_000 });
    assert(await model.inputValue() === "three", `model select says ${await model.inputValue()}`);
    assert(await scenario.inputValue() === "healthy", "scenario select");
    const hr = page.getByRole("slider", { name: /Heart rate \(bpm\)/ });
    assert(await hr.count() === 1, "a Heart rate slider");
    assert(/bpm$/.test(await hr.getAttribute("aria-valuetext")), "its value text has the unit");
    const table = page.getByRole("table", { name: /Read-outs/ });
    assert(await table.count() === 1, "a read-outs table");
    await page.getByRole("rowheader", { name: "SV", exact: true }).waitFor({ state: "attached", timeout: 5_000 });
    const status = page.getByRole("status").filter({ hasText: /^Beat \d+: SV .* ml, EF .* %, BP .*\/.* mmHg$/ });
    await status.waitFor({ state: "attached", timeout: 10_000 });
    // The same through CDP, as assistive technology gets it.
    const cdp = await page.context().newCDPSession(page);
    const { nodes } = await cdp.send("Accessibility.getFullAXTree");
    const named = (role, re) => nodes.some((n) => n.role?.value === role && re.test(n.name?.value ?? ""));
    assert(named("combobox", /^Model$/) && named("slider", /Heart rate/) && named("table", /Read-outs/),
      "CDP AX tree lacks the mirror's controls");
    const live = nodes.find((n) => (n.properties ?? []).some((p) => p.name === "live" && p.value.value === "polite"));
    assert(live, "no aria-live=polite node");
    const sliders = nodes.filter((n) => n.role?.value === "slider").length;
    return `${sliders} sliders; summary "${await status.textContent()}"`;
  });

  await check("operating the Heart rate slider (keyboard) changes the read-outs and the app", async () => {
    const hr = page.getByRole("slider", { name: /Heart rate \(bpm\)/ });
    const hrRow = page.getByRole("row", { name: /^HR/ });
    const before = await hrRow.textContent();
    const param0 = JSON.parse(await page.evaluate(() => window.haemolab.params())).find((p) => p.path === "heart_rate").value;
    await hr.focus();
    for (let i = 0; i < 5; i++) await page.keyboard.press("ArrowRight");
    await page.waitForFunction((p0) => JSON.parse(window.haemolab.params()).find((p) => p.path === "heart_rate").value > p0 + 1,
      param0, { timeout: 10_000 });
    const param1 = JSON.parse(await page.evaluate(() => window.haemolab.params())).find((p) => p.path === "heart_rate").value;
    await page.waitForFunction((b) => {
      const row = [...document.querySelectorAll("#haemolab_a11y tr")].find((r) => r.textContent.startsWith("HR"));
      return row && row.textContent !== b;
    }, before, { timeout: 15_000 });
    const after = await hrRow.textContent();
    return `heart_rate ${param0} → ${param1.toFixed(1)} bpm; read-out "${before}" → "${after}"`;
  });

  await check("choosing a scenario in the select switches the app", async () => {
    const scenario = page.getByRole("combobox", { name: "Scenario" });
    const options = await scenario.locator("option").evaluateAll((os) => os.map((o) => o.value));
    const pick = options.find((o) => o !== "healthy");
    await scenario.selectOption(pick);
    await page.waitForFunction((s) => window.haemolab.scenario() === s, pick, { timeout: 15_000 });
    return `scenario ${pick}`;
  });
} finally {
  await browser.close();
}
const passed = results.filter((r) => r.ok).length;
console.log(`a11y e2e: ${passed} passed, ${results.length - passed} failed`);
process.exit(passed === results.length ? 0 : 1);
