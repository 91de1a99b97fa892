// Shared by the e2e scripts: Debian's Chromium, headless, as every test launches it
// (no sandbox in a container, no GPU, no network chatter of its own).

/** Launches `chromium` (playwright-core's) at $CHROMIUM, with `extraArgs` after the common flags. */
export function launchChromium(chromium, extraArgs = []) {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
      "--disable-dev-shm-usage", ...extraArgs],
  });
}

/**
 * A script's checks: `check(name, fn)` runs `fn`, prints "ok"/"FAIL" with its detail and time,
 * records `{ name, ok, error }` in `results` and returns whether it passed; `assert` throws.
 */
export function checker() {
  const results = [];
  async function check(name, fn) {
    const t0 = Date.now();
    try {
      const detail = await fn();
      results.push({ name, ok: true });
      console.log(`ok   ${name}${detail ? ` — ${detail}` : ""} (${Date.now() - t0} ms)`);
      return true;
    } catch (err) {
      results.push({ name, ok: false, error: String(err?.message ?? err) });
      console.log(`FAIL ${name} — ${err?.stack ?? err}`);
      return false;
    }
  }
  function assert(cond, msg) {
    if (!cond) throw new Error(msg);
  }
  return { results, check, assert };
}
