//! The web entry point and the `window.haemolab` scripting hook (wasm32 + `gui`).
//!
//! The running app and the hook share one [`SharedCore`], so a script acts on
//! exactly what is on screen, synchronously: JavaScript runs between frames,
//! so a hook call never meets a frame in progress.
//!
//! ```js
//! haemolab.setScenario("aortic-stenosis"); // loads, runs to steady state
//! JSON.parse(haemolab.current()).scenario;  // "aortic-stenosis" (and the status line)
//! JSON.parse(haemolab.metrics()).sbp_mmhg;
//! haemolab.setParam("lv.ees", 1.2);        // applies at once; metrics() updates after the next beat
//! haemolab.benchmark(20);                   // ms for 20 beats in a fresh simulation (batch kernel)
//! JSON.parse(haemolab.settleTime("shooting")).ms; // the steady state from the scenario's start
//! haemolab.queueScenario("aortic-stenosis"); // as the menu does: next frame, on its shipped steady state
//! JSON.parse(haemolab.manoeuvre("occlusion")).slope_mmhg_per_ml; // ESPVR fit ≈ Ees
//! ```

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use crate::app::state::clock::now_ms;
use crate::app::state::core::{Core, SharedCore, benchmark_beats, timed_settle};
use crate::app::view::platform::queue_from_script;
use crate::app::{Command, HaemoApp};
use crate::sim::fit::{FitJob, FitSpec, Target};
use crate::sim::{SettleMethod, presets};

/// Fit targets from a JSON object of metric key → value.
fn parse_fit_targets(text: &str) -> Result<Vec<Target>, String> {
    let map: std::collections::BTreeMap<String, f64> = serde_json::from_str(text).map_err(|e| {
        format!("fit targets: expected a JSON object of metric → number, e.g. {{\"sbp_mmhg\":150}} ({e})")
    })?;
    if map.is_empty() {
        return Err("fit targets: give at least one (e.g. {\"sbp_mmhg\":150})".into());
    }
    Ok(map.into_iter().map(|(k, v)| Target::new(k, v)).collect())
}

/// Id of the canvas eframe draws on.
pub const CANVAS_ID: &str = "haemolab_canvas";
/// Id of the element that shows a crash or start-up failure.
pub const ERROR_ID: &str = "haemolab_error";
/// Id of the loading message, removed once the app runs.
pub const LOADING_ID: &str = "loading_text";

/// The scripting interface (`window.haemolab`).
#[wasm_bindgen]
pub struct HaemoLabHook {
    core: SharedCore,
}

fn js_err(message: impl AsRef<str>) -> JsValue {
    js_sys::Error::new(message.as_ref()).into()
}

impl HaemoLabHook {
    /// A hook acting on a shared core (the running app's).
    pub fn for_core(core: SharedCore) -> Self {
        Self { core }
    }

    fn with<R>(&self, f: impl FnOnce(&mut Core) -> R) -> Result<R, JsValue> {
        let mut core = self.core.try_borrow_mut().map_err(|_| js_err("haemolab is busy (called during a frame)"))?;
        // A script sees the app settled: a settle job the frames are running
        // (the app's open, reset, Steady-state) finishes first.
        core.finish_settling();
        Ok(f(&mut core))
    }

    /// [`Self::with`] without finishing a running settle job (reading frame
    /// timing or queueing a command must not settle inside the caller's frame).
    fn peek<R>(&self, f: impl FnOnce(&mut Core) -> R) -> Result<R, JsValue> {
        let mut core = self.core.try_borrow_mut().map_err(|_| js_err("haemolab is busy (called during a frame)"))?;
        Ok(f(&mut core))
    }
}

#[wasm_bindgen]
impl HaemoLabHook {
    /// A standalone hook with its own simulation of model `three` (for tests).
    #[wasm_bindgen(constructor)]
    pub fn new() -> Result<HaemoLabHook, JsValue> {
        let core = Core::new("three", presets::HEALTHY, false).map_err(js_err)?;
        Ok(Self { core: core.shared() })
    }

    /// The last beat's metrics as a JSON object (the CLI's keys; missing values `null`).
    pub fn metrics(&self) -> String {
        self.with(|c| c.metrics_json()).unwrap_or_else(|_| "{}".into())
    }

    /// Sets a parameter (clinical units) on the running simulation.
    #[wasm_bindgen(js_name = setParam)]
    pub fn set_param(&self, name: &str, value: f64) -> Result<(), JsValue> {
        self.with(|c| c.set_param(name, value))?.map_err(js_err)
    }

    /// Switches model (healthy), then runs to the steady state so `metrics()` is ready.
    #[wasm_bindgen(js_name = setModel)]
    pub fn set_model(&self, name: &str) -> Result<(), JsValue> {
        self.with(|c| {
            c.load(name, presets::HEALTHY)?;
            c.settle().map(|_| ())
        })?
        .map_err(js_err)
    }

    /// Switches scenario of the current model, then runs to the steady state.
    #[wasm_bindgen(js_name = setScenario)]
    pub fn set_scenario(&self, name: &str) -> Result<(), JsValue> {
        self.with(|c| {
            let model = c.model.clone();
            c.load(&model, name)?;
            c.settle().map(|_| ())
        })?
        .map_err(js_err)
    }

    /// `{"model", "scenario", "status", "error"}`: what is on screen (the
    /// status line's text and whether it is an error).
    pub fn current(&self) -> String {
        self.with(|c| {
            let (status, error) = c.status.as_ref().map_or((String::new(), false), |s| (s.text.clone(), s.error));
            serde_json::json!({ "model": c.model, "scenario": c.scenario, "status": status, "error": error })
                .to_string()
        })
        .unwrap_or_else(|_| "{}".into())
    }

    /// Runs to the periodic steady state now; returns the metrics JSON.
    #[wasm_bindgen(js_name = steadyState)]
    pub fn steady_state(&self) -> Result<String, JsValue> {
        self.with(|c| c.settle().map(|_| c.metrics_json()))?.map_err(js_err)
    }

    /// Milliseconds to simulate `beats` beats of the current model in a fresh
    /// simulation, as the CLI runs them: the batch kernel, the last beat
    /// analysed ([`crate::app::state::core::benchmark_beats`]; NaN if it fails).
    /// `beats` is 1–10,000, else an error.
    pub fn benchmark(&self, beats: u32) -> Result<f64, JsValue> {
        let beats = crate::app::state::budgets::check_benchmark_beats(beats).map_err(js_err)?;
        let Ok(netlist) = self.with(|c| c.sim.network().netlist().clone()) else { return Ok(f64::NAN) };
        Ok(benchmark_beats(netlist, beats).map_or(f64::NAN, |(_, ms)| ms))
    }

    /// Times the steady state of the current model and scenario from its
    /// initial state in a fresh simulation (the running one is untouched):
    /// `method` `"shooting"` (what the app does) or `"beats"` (beat by beat,
    /// for comparison). Returns `{"ms", "method", "converged", "iterations",
    /// "beats", "steps", "residual", "note"}`; `ms` is the wall time.
    #[wasm_bindgen(js_name = settleTime)]
    pub fn settle_time(&self, method: &str) -> Result<String, JsValue> {
        let method = SettleMethod::from_name(method)
            .ok_or_else(|| js_err(format!("unknown settle method \"{method}\" (shooting or beats)")))?;
        let netlist = self.with(|c| c.sim.network().netlist().clone())?;
        let (_, report, ms) = timed_settle(netlist, method).map_err(js_err)?;
        Ok(serde_json::json!({
            "ms": ms,
            "method": report.method.name(),
            "converged": report.converged,
            "iterations": report.iterations,
            "beats": report.beats,
            "steps": report.steps,
            "residual": report.residual,
            "note": report.note,
        })
        .to_string())
    }

    /// Switches scenario as the scenario menu does: the app applies it in its
    /// next frame, on the scenario's shipped steady state (a changed or
    /// custom model settles over frames, "settling…"); returns at once.
    #[wasm_bindgen(js_name = queueScenario)]
    pub fn queue_scenario(&self, name: &str) -> Result<(), JsValue> {
        self.peek(|_| queue_from_script(Command::SetScenario(name.to_string())))
    }

    /// Switches model as the model menu does (next frame, on its shipped steady state); returns at once.
    #[wasm_bindgen(js_name = queueModel)]
    pub fn queue_model(&self, name: &str) -> Result<(), JsValue> {
        self.peek(|_| queue_from_script(Command::SetModel(name.to_string())))
    }

    /// Times a fit of the running model to `targets` (JSON object, metric key →
    /// value, e.g. `{"sbp_mmhg":150,"dbp_mmhg":95}`) with the default parameter
    /// set, in a copy (the running simulation is untouched), as the CLI's
    /// `fit` runs it. Returns `{"ms", "verdict", "iterations", "evaluations",
    /// "params": {path: value}, "targets": [{metric, target, achieved, met}]}`.
    #[wasm_bindgen(js_name = fitTime)]
    pub fn fit_time(&self, targets: &str) -> Result<String, JsValue> {
        let targets = parse_fit_targets(targets).map_err(js_err)?;
        let sim = self.with(|c| c.sim.clone())?;
        let start = now_ms();
        let job = FitJob::new(&sim, FitSpec::new(targets)).map_err(js_err)?;
        let result = job.run();
        let ms = now_ms() - start;
        let finite = |v: f64| v.is_finite().then_some(v);
        let params: serde_json::Map<String, serde_json::Value> =
            result.params.iter().map(|p| (p.path.clone(), serde_json::json!(finite(p.value)))).collect();
        let targets: Vec<serde_json::Value> = result
            .targets
            .iter()
            .map(|t| {
                serde_json::json!({"metric": t.key, "target": t.target, "achieved": finite(t.achieved), "met": t.met})
            })
            .collect();
        Ok(serde_json::json!({
            "ms": ms,
            "verdict": result.verdict.name(),
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "params": params,
            "targets": targets,
        })
        .to_string())
    }

    /// Starts a fit to `targets` (as [`Self::fit_time`]) as the "Fit to
    /// patient" panel's Fit button does: the app runs it over frames, showing
    /// the loop as it goes; returns at once.
    #[wasm_bindgen(js_name = queueFit)]
    pub fn queue_fit(&self, targets: &str) -> Result<(), JsValue> {
        let targets = parse_fit_targets(targets).map_err(js_err)?;
        self.peek(|_| queue_from_script(Command::StartFit(targets)))
    }

    /// Every parameter as a JSON array of `{path, value, unit}` (value `null` for +∞).
    pub fn params(&self) -> String {
        self.with(|c| {
            let list: Vec<serde_json::Value> = c
                .sim
                .network()
                .params()
                .into_iter()
                .map(|p| serde_json::json!({ "path": p.path, "value": p.value, "unit": p.unit.symbol() }))
                .collect();
            serde_json::to_string(&list).unwrap_or_else(|_| "[]".into())
        })
        .unwrap_or_else(|_| "[]".into())
    }

    /// `{"frame_cpu_ms", "sim_ms", "frames", "fps", "steps", "speed", "open_ms",
    /// "first_frame_at_ms", "first_frame_beat", "first_frame_trend",
    /// "first_frame_settling", "settling"}` of the running app (a running settle
    /// job goes on: `settling` says whether one runs).
    #[wasm_bindgen(js_name = frameStats)]
    pub fn frame_stats(&self) -> String {
        self.peek(|c| {
            let f = c.frame;
            serde_json::json!({
                "settling": c.is_settling(),
                "frame_cpu_ms": f.frame_cpu_ms,
                "sim_ms": f.sim_ms,
                "frames": f.frames,
                "fps": f.fps,
                "steps": f.steps,
                "speed": f.speed,
                "open_ms": f.open_ms,
                "first_frame_at_ms": f.first_frame_at_ms,
                "first_frame_beat": f.first_frame_beat,
                "first_frame_trend": f.first_frame_trend,
                "first_frame_settling": f.first_frame_settling,
            })
            .to_string()
        })
        .unwrap_or_else(|_| "{}".into())
    }

    /// Runs `seconds` (0–600) of simulated time now, recorded as if played
    /// (traces, beats, trend), without the frame budget but within 30 s of wall
    /// time (else an error saying how far it got); false if an instability stopped it.
    pub fn run(&self, seconds: f64) -> Result<bool, JsValue> {
        self.with(|c| c.run_script(seconds))?.map_err(js_err)
    }

    /// Simulated time of the running simulation \[s\].
    #[wasm_bindgen(js_name = simTime)]
    pub fn sim_time(&self) -> f64 {
        self.with(|c| c.sim.state().time).unwrap_or(f64::NAN)
    }

    /// Size of the WebAssembly memory \[bytes\] (it only grows, a 64 KiB page
    /// at a time: the long-run test watches it).
    #[wasm_bindgen(js_name = memoryBytes)]
    pub fn memory_bytes(&self) -> f64 {
        wasm_bindgen::memory()
            .dyn_into::<js_sys::WebAssembly::Memory>()
            .ok()
            .and_then(|m| m.buffer().dyn_into::<js_sys::ArrayBuffer>().ok())
            .map_or(f64::NAN, |b| f64::from(b.byte_length()))
    }

    /// Sets the app's speed (simulated seconds per wall second, 0.1–10) from the next frame.
    #[wasm_bindgen(js_name = setSpeed)]
    pub fn set_speed(&self, speed: f32) -> Result<(), JsValue> {
        self.with(|_| queue_from_script(Command::SetSpeed(speed)))
    }

    /// The trend strip's data as JSON: `samples` (beats held), the newest
    /// `hr_bpm`, `map` (display unit), `sv_ml`, each effector's `{label, percent}`
    /// (% of basal), `window_s`, and `tilt_deg` (the current, ramped tilt angle).
    pub fn trend(&self) -> String {
        self.with(|c| {
            let last = |r: &crate::app::state::traces::Ring| r.last().map(|p| p.y).filter(|y| y.is_finite());
            let t = &c.trend;
            let effectors: Vec<serde_json::Value> =
                t.effectors.iter().map(|s| serde_json::json!({ "label": s.label, "percent": last(&s.ring) })).collect();
            serde_json::json!({
                "samples": t.len(),
                "hr_bpm": last(&t.hr),
                "map": last(&t.map),
                "effectors": effectors,
                "sv_ml": last(&t.sv),
                "window_s": t.window_s,
                "tilt_deg": c.sim.network().tilt_angle_deg(),
            })
            .to_string()
        })
        .unwrap_or_else(|_| "{}".into())
    }

    /// Embed mode: what the last embedded frame drew, as JSON `{"embed",
    /// "plots", "controls": [parameter paths], "readouts", "panels": [names]}`
    /// (`{}` outside embed mode) — [`crate::app::state::embed::last_drawn`].
    pub fn view(&self) -> String {
        crate::app::state::embed::last_drawn()
    }

    /// The current model's name.
    pub fn model(&self) -> String {
        self.with(|c| c.model.clone()).unwrap_or_default()
    }

    /// The current scenario's name (`healthy`, a scenario, or `custom`).
    pub fn scenario(&self) -> String {
        self.with(|c| c.scenario.clone()).unwrap_or_default()
    }

    /// Runs a manoeuvre at once (Manoeuvres (H3)): `"occlusion"` runs a vena cava
    /// occlusion to its end and returns the ESPVR fit as JSON (`slope_mmhg_per_ml`,
    /// `model_ees_mmhg_per_ml`, `r_squared`, `intercept_ml`, `beats`); the loops
    /// stay on screen. `"clear"` forgets them, `"cancel"` stops a running one.
    pub fn manoeuvre(&self, name: &str) -> Result<String, JsValue> {
        self.with(|c| c.run_manoeuvre_json(name))?.map_err(js_err)
    }
}

/// Sets `window.haemolab` to a hook on `core`.
pub fn install_hook(core: SharedCore) -> Result<(), JsValue> {
    let window = web_sys::window().ok_or_else(|| js_err("no window"))?;
    let hook: JsValue = HaemoLabHook::for_core(core).into();
    js_sys::Reflect::set(&window, &JsValue::from_str("haemolab"), &hook)?;
    Ok(())
}

/// Shows a message in place of the canvas.
pub fn show_error(message: &str) {
    let Some(document) = web_sys::window().and_then(|w| w.document()) else { return };
    if let Some(loading) = document.get_element_by_id(LOADING_ID) {
        loading.remove();
    }
    if let Some(el) = document.get_element_by_id(ERROR_ID) {
        let _ = el.remove_attribute("hidden");
        if let Some(el) = el.dyn_ref::<web_sys::HtmlElement>() {
            el.set_inner_text(message);
        }
    }
}

/// A panic hook that replaces the canvas with a readable message (chained
/// after the current hook, so eframe's logging still runs).
pub fn install_panic_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        previous(info);
        show_error(&format!(
            "HaemoLab stopped because of an internal error:\n\n{info}\n\nReload the page to start again; \
             your settings are kept. Please report this message."
        ));
    }));
}

/// What the page says when the browser offers no WebGL.
pub const NO_WEBGL: &str = "this browser offers no WebGL, which HaemoLab draws with. \
     Turn on hardware acceleration (graphics) in the browser's settings, or try another browser; \
     the command-line version (`haemolab simulate`) needs no graphics.";

/// True if a throwaway canvas gets a WebGL 2 or WebGL context (the app's own
/// canvas is left for eframe to configure).
fn has_webgl(document: &web_sys::Document) -> bool {
    let Some(canvas) =
        document.create_element("canvas").ok().and_then(|e| e.dyn_into::<web_sys::HtmlCanvasElement>().ok())
    else {
        return true;
    };
    ["webgl2", "webgl"].iter().any(|kind| matches!(canvas.get_context(kind), Ok(Some(_))))
}

/// Starts the web app on the `haemolab_canvas` canvas and installs `window.haemolab`.
pub fn start() {
    let runner = eframe::WebRunner::new();
    install_panic_hook();
    wasm_bindgen_futures::spawn_local(async move {
        if let Err(message) = run(runner).await {
            show_error(&format!("HaemoLab could not start: {message}"));
        }
    });
}

async fn run(runner: eframe::WebRunner) -> Result<(), String> {
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let canvas = document
        .get_element_by_id(CANVAS_ID)
        .ok_or_else(|| format!("the page has no element #{CANVAS_ID}"))?
        .dyn_into::<web_sys::HtmlCanvasElement>()
        .map_err(|_| format!("#{CANVAS_ID} is not a canvas"))?;
    let core = Core::new("three", presets::HEALTHY, false)?.shared();
    install_hook(core.clone()).map_err(|e| format!("{e:?}"))?;
    // The screen-reader mirror: DOM controls driving the same core (failing, the canvas still works).
    if let Err(e) = crate::web_mirror::install(core.clone()) {
        log::warn!("screen-reader mirror unavailable: {e:?}");
    }
    if !has_webgl(&document) {
        return Err(NO_WEBGL.into());
    }
    runner
        .start(
            canvas,
            eframe::WebOptions::default(),
            Box::new(move |cc| {
                crate::web_mirror::set_context(cc.egui_ctx.clone());
                Ok(Box::new(HaemoApp::from_creation_context_shared(cc, core)))
            }),
        )
        .await
        .map_err(|e| e.as_string().unwrap_or_else(|| format!("{e:?}")))?;
    if let Some(loading) = document.get_element_by_id(LOADING_ID) {
        loading.remove();
    }
    Ok(())
}
