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
