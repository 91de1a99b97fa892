// HaemoLab's page loader. Trunk.toml's `pattern_script` puts
//   <script type="module" id="haemolab_boot" src="./boot.js" data-js=… data-wasm=…>
// where trunk would otherwise inline its loader, so the page's Content-Security-Policy
// needs no inline script ('self' + 'wasm-unsafe-eval' only).
//
// It (1) registers the offline service worker unless in development, (2) loads the
// wasm-bindgen glue and the wasm (whose `main` starts eframe's WebRunner and sets the
// scripting hook `window.haemolab`, src/web.rs), and
// (3) turns start-up failures into a readable message in #haemolab_error.
//
// Development: add `?dev` to the URL (e.g. http://127.0.0.1:8080/?dev) or use the
// fragment `#dev`; the service worker is then not registered and any earlier one is
// unregistered, so every reload fetches fresh files.

const bootTag = document.getElementById("haemolab_boot");
const jsUrl = new URL(bootTag?.dataset.js ?? "./haemolab.js", document.baseURI).href;
const wasmUrl = new URL(bootTag?.dataset.wasm ?? "./haemolab_bg.wasm", document.baseURI).href;
const START_TIMEOUT_MS = 30000;

/** CSP violations seen by this page (the end-to-end test reads them). */
window.haemolabCspViolations = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.haemolabCspViolations.push(`${e.violatedDirective}: ${e.blockedURI || "inline"}`);
});

function showError(title, detail) {
  const box = document.getElementById("haemolab_error");
  if (!box) return;
  // The app's panic hook may already have written a better message: keep it.
  if (!box.hidden && box.textContent.trim() !== "") return;
  box.textContent = detail ? `${title}\n\n${detail}` : title;
  box.hidden = false;
  document.getElementById("loading_text")?.remove();
}

window.addEventListener("error", (e) => {
  showError("HaemoLab stopped because of an error. Reloading the page usually helps.", e.message || String(e.error));
});
window.addEventListener("unhandledrejection", (e) => {
  showError("HaemoLab stopped because of an error. Reloading the page usually helps.", String(e.reason));
});

// --- offline support ------------------------------------------------------------------
const params = new URLSearchParams(location.search);
const devMode = params.has("dev") || location.hash === "#dev";
if ("serviceWorker" in navigator) {
  if (devMode) {
    navigator.serviceWorker.getRegistrations().then((regs) => regs.forEach((r) => r.unregister()));
  } else {
    navigator.serviceWorker
      .register("./sw.js")
      .catch((err) => console.warn("HaemoLab: service worker not registered (no offline use):", err));
  }
}

// --- start the app ------------------------------------------------------------------
async function start() {
  if (typeof WebAssembly !== "object" || typeof WebAssembly.instantiate !== "function") {
    showError("HaemoLab needs WebAssembly, which this browser does not offer.",
      "Please use a current Firefox, Chrome, Edge or Safari.");
    return;
  }
  const slow = setTimeout(() => {
    const loading = document.getElementById("loading_text");
    if (loading && document.getElementById("haemolab_error")?.hidden) {
      loading.textContent = "HaemoLab is taking unusually long to start… (a slow network or an old device?)";
    }
  }, START_TIMEOUT_MS);
  try {
    const bindings = await import(jsUrl);
    // wasm-bindgen runs the binary's `main` (eframe's WebRunner) during init.
    const wasm = await bindings.default({ module_or_path: wasmUrl });
    window.wasmBindings = bindings;
    dispatchEvent(new CustomEvent("TrunkApplicationStarted", { detail: { wasm } }));
  } catch (err) {
    showError("HaemoLab could not start.", String(err && err.stack ? err.stack : err));
  } finally {
    clearTimeout(slow);
  }
}

start();
