//! Compare two scenarios of one model (issue 5): each side is a fresh
//! [`Simulation`] run to its periodic steady state off-frame (split over
//! frames within [`COMPARE_BUDGET_MS`], "computing…" meanwhile), then shown
//! overlaid: LV (and RV) PV loops, aortic and LV pressure over one beat, and
//! a table read-out | unit | A | B | Δ (B − A) | Δ %, exportable as CSV and PNG.
//!
//! The steady state is the CLI's: the jump to the periodic orbit
//! ([`Simulation::reach_steady_state`], shooting), then the first recorded
//! beat whose beat-to-beat change is below [`STEADY_STATE_TOLERANCE`] (at
//! most [`MAX_COMPARE_BEATS`] beats in all); the beat shown and tabulated is
//! that beat.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex};

use egui_plot::PlotPoint;

use super::clock::now_ms;
use super::core::{CUSTOM, Core, DT, SETTLE_MAX_BEATS};
use super::readouts::{Kind, Readout, max_decimals, readouts_of};
use super::settings::PressureUnit;
use super::share;
use super::text::plain;
use super::traces::SAMPLE_INTERVAL_S;
use crate::sim::beat::STEADY_STATE_TOLERANCE;
use crate::sim::presets;
use crate::sim::units::{kpa_to_mmhg, mmhg_to_kpa};
use crate::sim::{Netlist, Scheme, SettleJob, SettleMethod, Simulation};

/// The kind of the ventricles' peak-pressure rows.
const PRESSURE_KIND: Kind = Kind::Unit(crate::sim::units::Unit::Pressure);
/// Wall time the comparison may use per frame while computing \[ms\].
pub const COMPARE_BUDGET_MS: f64 = 25.0;
/// Beats a side runs at most looking for the steady state.
pub const MAX_COMPARE_BEATS: u64 = SETTLE_MAX_BEATS;
/// Extra table rows: the ventricles' peak (systolic) pressures (label, metric key in mmHg).
pub const PEAK_ROWS: &[(&str, &str)] = &[("LV peak", "lv_p_max_mmhg"), ("RV peak", "rv_p_max_mmhg")];
/// File name of the exported table.
pub const CSV_FILE: &str = "haemolab-compare.csv";
/// File name of the exported picture.
pub const PNG_FILE: &str = "haemolab-compare.png";

/// One side of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The reference (Δ is B − A).
    A,
    /// The other.
    B,
}

impl Side {
    /// `A` / `B`.
    pub fn letter(self) -> &'static str {
        match self {
            Side::A => "A",
            Side::B => "B",
        }
    }
}

/// What a side shows.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Choice {
    /// The running scenario with the current slider values (a snapshot taken when chosen).
    Current,
    /// A built-in scenario of the model (`healthy` for the model itself).
    Scenario(String),
}

/// One recorded curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Legend label (`LV`, `Aorta`).
    pub label: String,
    /// Points: (volume \[ml\], pressure) for loops, (time from the beat's start \[s\], pressure) for traces.
    pub points: Vec<PlotPoint>,
}

/// A side's steady-state beat.
#[derive(Clone, Debug, PartialEq)]
pub struct SideResult {
    /// Read-outs of the beat (the CLI's keys, clinical units).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Whether the steady-state tolerance was met (else the last of [`MAX_COMPARE_BEATS`]).
    pub converged: bool,
    /// Beats run, the shown one included.
    pub beats: u64,
    /// PV loops, LV first.
    pub pv: Vec<Curve>,
    /// Pressure traces over the beat (aorta and LV; every compartment without a ventricle).
    pub pressures: Vec<Curve>,
}

/// A side being run to steady state.
#[derive(Clone, Debug)]
struct Runner {
    sim: Simulation,
    pv_sites: Vec<(String, usize)>,
    pressure_sites: Vec<(String, usize)>,
    pv: Vec<Vec<PlotPoint>>,
    pressures: Vec<Vec<PlotPoint>>,
    steps_per_sample: u64,
    /// The jump to the orbit, resumable ([`Simulation::continue_settle`]):
    /// a reflex model's settle (minutes of simulated time) runs split over
    /// frames like the app's own, never as one blocking call. `None` once done.
    settling: Option<SettleJob>,
    /// The beat count when the settle hit [`MAX_COMPARE_SETTLE_S`]: the
    /// side then shows the next beat (settles run whole beats), marked not converged.
    capped_at: Option<u64>,
}

/// Steps of a settle between two looks at the frame's deadline (whole beats are run).
const SETTLE_CHUNK_STEPS: u64 = 2_000;

/// Longest settle of a side \[s simulated\]: a reflex model whose orbit
/// never settles (extreme gains, a 10-bpm heart) stops here and is shown as
/// "not converged" — bounded like every run (issue 12), not minutes of "computing…".
pub const MAX_COMPARE_SETTLE_S: f64 = 600.0;

impl Runner {
    fn new(netlist: Netlist) -> Result<Self, String> {
        let sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| e.to_string())?;
        let network = sim.network();
        let name = |i: usize| {
            let label = network.netlist().compartments.get(i).map(|c| c.label.clone()).unwrap_or_default();
            if label.is_empty() { network.compartment_name(i).to_string() } else { label }
        };
        let roles = network.roles();
        let mut pv_sites = Vec::new();
        for (label, side) in [("LV", roles.left), ("RV", roles.right)] {
            if let Some(side) = side {
                pv_sites.push((label.to_string(), side.ventricle));
            }
        }
        let pressure_sites: Vec<(String, usize)> = match roles.left {
            Some(left) => {
                left.artery.map(|a| (name(a), a)).into_iter().chain([("LV".to_string(), left.ventricle)]).collect()
            }
            None => (0..network.compartment_count())
                .filter(|&i| network.compartment_laws().get(i).is_some_and(|l| !l.is_boundary()))
                .map(|i| (name(i), i))
                .collect(),
        };
        let mut runner = Self {
            pv: vec![Vec::new(); pv_sites.len()],
            pressures: vec![Vec::new(); pressure_sites.len()],
            pv_sites,
            pressure_sites,
            steps_per_sample: ((SAMPLE_INTERVAL_S / DT).round() as u64).max(1),
            settling: Some(sim.start_settle(SettleMethod::Shooting, MAX_COMPARE_BEATS, STEADY_STATE_TOLERANCE)),
            capped_at: None,
            sim,
        };
        runner.record();
        Ok(runner)
    }

    fn record(&mut self) {
        let state = self.sim.state();
        let p = |i: usize| state.pressures.get(i).copied().unwrap_or(f64::NAN);
        for ((_, i), pts) in self.pv_sites.iter().zip(&mut self.pv) {
            pts.push(PlotPoint::new(state.volumes.get(*i).copied().unwrap_or(f64::NAN), p(*i)));
        }
        for ((_, i), pts) in self.pressure_sites.iter().zip(&mut self.pressures) {
            pts.push(PlotPoint::new(state.time, p(*i)));
        }
    }

    fn restart_beat(&mut self) {
        self.pv.iter_mut().chain(self.pressures.iter_mut()).for_each(Vec::clear);
        self.record();
    }

    /// Steps until the steady state (`Some(Ok)`), an instability (`Some(Err)`),
    /// or `deadline_ms` of the wall clock (`None`: call again).
    fn advance(&mut self, deadline_ms: f64) -> Option<Result<SideResult, String>> {
        while let Some(job) = &mut self.settling {
            if self.sim.state().time - job.start_time() > MAX_COMPARE_SETTLE_S {
                self.settling = None;
                self.capped_at = Some(self.sim.state().clock.beats);
                self.restart_beat();
                break;
            }
            match self.sim.continue_settle(job, SETTLE_CHUNK_STEPS) {
                Err(e) => return Some(Err(e.to_string())),
                Ok(Some(_)) => {
                    self.settling = None;
                    self.restart_beat();
                }
                Ok(None) if now_ms() >= deadline_ms => return None,
                Ok(None) => {}
            }
        }
        loop {
            for _ in 0..256 {
                let ended = self.sim.step().is_some();
                if let Some(e) = self.sim.instability().cloned() {
                    return Some(Err(e.to_string()));
                }
                if ended {
                    // The beat's last sample closes the loop.
                    self.record();
                    let beats = self.sim.state().clock.beats;
                    let steady = beats >= 2 && self.sim.is_steady(STEADY_STATE_TOLERANCE);
                    let capped = self.capped_at.is_some_and(|at| beats > at);
                    if steady || capped || beats >= MAX_COMPARE_BEATS {
                        return Some(Ok(self.result(steady)));
                    }
                    self.restart_beat();
                } else if self.sim.steps().is_multiple_of(self.steps_per_sample) {
                    self.record();
                }
            }
            if now_ms() >= deadline_ms {
                return None;
            }
        }
    }

    fn result(&self, converged: bool) -> SideResult {
        let beat = self.sim.last_beat();
        let start = beat.map_or(0.0, |b| b.start_time);
        let curves = |sites: &[(String, usize)], pts: &[Vec<PlotPoint>], shift: f64| -> Vec<Curve> {
            sites
                .iter()
                .zip(pts)
                .map(|((label, _), p)| Curve {
                    label: label.clone(),
                    points: p.iter().map(|q| PlotPoint::new(q.x - shift, q.y)).collect(),
                })
                .collect()
        };
        SideResult {
            metrics: beat.map(|b| b.metrics(self.sim.network())).unwrap_or_default(),
            converged,
            beats: self.sim.state().clock.beats,
            pv: curves(&self.pv_sites, &self.pv, 0.0),
            pressures: curves(&self.pressure_sites, &self.pressures, start),
        }
    }
}

#[derive(Clone, Debug)]
enum Progress {
    Running(Box<Runner>),
    Done(SideResult),
    Failed(String),
}

/// One side: what it is and how far its run got.
#[derive(Clone, Debug)]
pub struct CompareSide {
    /// What was chosen.
    pub choice: Choice,
    /// Title (`Aortic stenosis`).
    pub title: String,
    /// The scenario's one-line description.
    pub description: String,
    progress: Progress,
}

impl CompareSide {
    fn new(choice: Choice, title: String, description: String, netlist: Result<Netlist, String>) -> Self {
        let progress = match netlist.and_then(Runner::new) {
            Ok(r) => Progress::Running(Box::new(r)),
            Err(e) => Progress::Failed(e),
        };
        Self { choice, title, description, progress }
    }

    /// The steady-state beat, once computed.
    pub fn result(&self) -> Option<&SideResult> {
        match &self.progress {
            Progress::Done(r) => Some(r),
            _ => None,
        }
    }

    /// Why the side could not be computed.
    pub fn error(&self) -> Option<&str> {
        match &self.progress {
            Progress::Failed(e) => Some(e),
            _ => None,
        }
    }

    /// Still computing.
    pub fn busy(&self) -> bool {
        matches!(self.progress, Progress::Running(_))
    }

    /// "steady after 12 beats", "computing… beat 7", or the error.
    pub fn status_text(&self) -> String {
        match &self.progress {
            Progress::Running(r) => format!("computing… beat {}", r.sim.state().clock.beats + 1),
            Progress::Done(r) if r.converged => format!("steady state after {} beats", r.beats),
            Progress::Done(r) => format!("not periodic after {} beats: showing the last beat", r.beats),
            Progress::Failed(e) => format!("cannot run: {e}"),
        }
    }

    fn set_kpa(&mut self, kpa: bool) {
        let f = |y: f64| if kpa { mmhg_to_kpa(y) } else { kpa_to_mmhg(y) };
        if let Progress::Done(r) = &mut self.progress {
            for c in r.pv.iter_mut().chain(r.pressures.iter_mut()) {
                c.points.iter_mut().for_each(|p| p.y = f(p.y));
            }
        }
    }

    /// Steps until done or the deadline; true when it finished now.
    fn advance(&mut self, deadline_ms: f64, kpa: bool) -> bool {
        let Progress::Running(runner) = &mut self.progress else { return false };
        match runner.advance(deadline_ms) {
            None => false,
            Some(Ok(result)) => {
                self.progress = Progress::Done(result);
                if kpa {
                    self.set_kpa(true);
                }
                true
            }
            Some(Err(e)) => {
                self.progress = Progress::Failed(e);
                true
            }
        }
    }
}

type ScreenshotSlot = Arc<Mutex<Option<Arc<egui::ColorImage>>>>;

/// The open comparison.
#[derive(Debug)]
pub struct Comparison {
    /// The model both sides run.
    pub model: String,
    /// Side A (the reference).
    pub a: CompareSide,
    /// Side B.
    pub b: CompareSide,
    /// Stored loop/trace pressures are in kPa (else mmHg).
    pub kpa: bool,
    /// The running netlist when "current" was last captured (to notice changes).
    pub current_netlist: Netlist,
    /// Where the view was drawn last (points), for cropping the PNG.
    pub shown_rect: Option<egui::Rect>,
    screenshot: ScreenshotSlot,
    screenshot_scale: f32,
}

impl Comparison {
    /// A comparison on the core's model: A = the current settings, B = healthy
    /// (or, when the current scenario is healthy, the model's first scenario).
    pub fn open(core: &Core) -> Self {
        let b = if core.scenario == presets::HEALTHY {
            presets::scenarios_for(&core.model).first().map_or(presets::HEALTHY.to_string(), |s| s.name.clone())
        } else {
            presets::HEALTHY.to_string()
        };
        Self::with_choices(core, Choice::Current, Choice::Scenario(b))
    }

    /// A comparison of two given choices on the core's model.
    pub fn with_choices(core: &Core, a: Choice, b: Choice) -> Self {
        let kpa = core.traces.kpa;
        Self {
            model: core.model.clone(),
            a: side_for(core, a),
            b: side_for(core, b),
            kpa,
            current_netlist: core.sim.network().netlist().clone(),
            shown_rect: None,
            screenshot: ScreenshotSlot::default(),
            screenshot_scale: 1.0,
        }
    }

    /// Re-chooses one side (recomputed; "current" is captured anew).
    pub fn set_choice(&mut self, core: &Core, side: Side, choice: Choice) {
        if choice == Choice::Current {
            self.current_netlist = core.sim.network().netlist().clone();
        }
        // A new side is running; its result is converted to `self.kpa` on arrival.
        *self.side_mut(side) = side_for(core, choice);
    }

    /// Swaps A and B (nothing is recomputed).
    pub fn swap(&mut self) {
        std::mem::swap(&mut self.a, &mut self.b);
    }

    /// One side.
    pub fn side(&self, side: Side) -> &CompareSide {
        match side {
            Side::A => &self.a,
            Side::B => &self.b,
        }
    }

    fn side_mut(&mut self, side: Side) -> &mut CompareSide {
        match side {
            Side::A => &mut self.a,
            Side::B => &mut self.b,
        }
    }

    /// Either side still computing.
    pub fn busy(&self) -> bool {
        self.a.busy() || self.b.busy()
    }

    /// Computes for at most `budget_ms` of wall time (A first); true when
    /// everything is computed.
    pub fn advance(&mut self, budget_ms: f64) -> bool {
        let deadline = now_ms() + budget_ms;
        let kpa = self.kpa;
        if self.a.busy() {
            self.a.advance(deadline, kpa);
        }
        if !self.a.busy() && self.b.busy() {
            self.b.advance(deadline, kpa);
        }
        !self.busy()
    }

    /// Computes both sides to the end (tests; the app splits this over frames).
    pub fn finish(&mut self) {
        self.advance(f64::INFINITY);
    }

    /// Converts the stored pressures between mmHg and kPa.
    pub fn set_kpa(&mut self, kpa: bool) {
        if kpa == self.kpa {
            return;
        }
        self.a.set_kpa(kpa);
        self.b.set_kpa(kpa);
        self.kpa = kpa;
    }

    /// Whether a side shows "current" and the running scenario has changed since.
    pub fn current_is_stale(&self, core: &Core) -> bool {
        let uses_current = self.a.choice == Choice::Current || self.b.choice == Choice::Current;
        uses_current && core.sim.network().netlist() != &self.current_netlist
    }

    /// The table rows: value = B, baseline = A, Δ = B − A, Δ % of A; empty until both are computed.
    /// The main panel's read-outs plus the ventricles' peak (systolic) pressures.
    pub fn rows(&self, unit: PressureUnit) -> Vec<Readout> {
        let (Some(a), Some(b)) = (self.a.result(), self.b.result()) else { return Vec::new() };
        let mut rows = readouts_of(&b.metrics, Some(&a.metrics), unit);
        // After MAP: what a stenosis or a hypertensive afterload does to the ventricle.
        let at = rows.iter().position(|r| r.key == "map_mmhg").map_or(rows.len(), |i| i + 1);
        let conv = |v: Option<f64>| {
            v.filter(|v| v.is_finite()).map(|v| if unit == PressureUnit::Kpa { mmhg_to_kpa(v) } else { v })
        };
        let peaks = PEAK_ROWS.iter().filter(|(_, key)| b.metrics.contains_key(*key)).map(|&(label, key)| {
            let value = conv(b.metrics.get(key).copied().flatten());
            let baseline = conv(a.metrics.get(key).copied().flatten());
            let delta = value.zip(baseline).map(|(v, b)| v - b);
            let percent = delta.zip(baseline).and_then(|(d, b)| (b.abs() > 1e-12).then(|| 100.0 * d / b.abs()));
            Readout {
                label,
                key,
                value,
                unit: unit.symbol(),
                baseline,
                delta,
                percent,
                decimals: max_decimals(PRESSURE_KIND, unit),
                note: None,
                points: false,
                resting: None,
            }
        });
        let tail = rows.split_off(at);
        rows.extend(peaks);
        rows.extend(tail);
        rows
    }

    /// The comparison as CSV: a `field,value` header (model, scenarios, unit),
    /// a blank line, the table `readout,key,unit,a,b,delta,delta_percent`
    /// (full-precision numbers, empty when not available), a blank line, and
    /// the PV loops `side,chamber,sample,volume_ml,pressure_<unit>`.
    pub fn csv(&self, unit: PressureUnit) -> Result<String, String> {
        let (Some(a), Some(b)) = (self.a.result(), self.b.result()) else {
            return Err(if self.busy() {
                "the comparison is still being computed".into()
            } else {
                "nothing to export: a side could not be computed".into()
            });
        };
        let mut out = String::from("field,value\n");
        let mut field = |k: &str, v: &str| {
            let _ = writeln!(out, "{k},{}", csv_text(v));
        };
        field("export", "HaemoLab scenario comparison");
        field("model", &self.model);
        field("pressure_unit", unit.symbol());
        field("delta", "B - A");
        for (letter, side, r) in [("a", &self.a, a), ("b", &self.b, b)] {
            field(&format!("{letter}_scenario"), &choice_key(&side.choice));
            field(&format!("{letter}_title"), &side.title);
            field(&format!("{letter}_description"), &side.description);
            field(&format!("{letter}_beats"), &r.beats.to_string());
            field(&format!("{letter}_steady"), &r.converged.to_string());
        }
        out.push_str("\nreadout,key,unit,a,b,delta,delta_percent\n");
        let num = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        for r in self.rows(unit) {
            let key =
                if r.unit == PressureUnit::Kpa.symbol() { r.key.replace("_mmhg", "_kpa") } else { r.key.to_string() };
            let _ = writeln!(
                out,
                "{},{key},{},{},{},{},{}",
                csv_text(r.label),
                csv_text(r.unit),
                num(r.baseline),
                num(r.value),
                num(r.delta),
                num(r.percent)
            );
        }
        let p_unit = unit.symbol().to_lowercase();
        let _ = writeln!(out, "\nside,chamber,sample,volume_ml,pressure_{p_unit}");
        // Loops are stored in the comparison's unit; the export uses `unit`.
        let conv = |y: f64| match (self.kpa, unit) {
            (true, PressureUnit::Mmhg) => kpa_to_mmhg(y),
            (false, PressureUnit::Kpa) => mmhg_to_kpa(y),
            _ => y,
        };
        for (letter, r) in [("A", a), ("B", b)] {
            for c in &r.pv {
                for (k, p) in c.points.iter().enumerate() {
                    let _ = writeln!(out, "{letter},{},{k},{},{}", csv_text(&c.label), p.x, conv(p.y));
                }
            }
        }
        Ok(out)
    }

    /// Asks for a screenshot that [`Self::poll_screenshot`] crops to the view.
    pub(crate) fn request_screenshot(&mut self, ctx: &egui::Context) {
        self.screenshot_scale = ctx.pixels_per_point();
        let slot = self.screenshot.clone();
        let repaint = ctx.clone();
        ctx.request_screenshot(move |image| {
            if let Ok(mut s) = slot.lock() {
                *s = Some(image);
            }
            // Paused apps do not repaint by themselves: wake one frame to save it.
            repaint.request_repaint();
        });
    }

    /// The PNG bytes of a screenshot that arrived (cropped to the view), if any.
    pub(crate) fn poll_screenshot(&mut self) -> Option<Result<Vec<u8>, String>> {
        let image = self.screenshot.lock().ok()?.take()?;
        let s = self.screenshot_scale;
        let px = |v: f32| (v * s).round().max(0.0) as usize;
        // The view fills the window right of the parameter panel: crop from its
        // left edge to the window's right edge, with a margin (its laid-out
        // rect can end short of wide table columns).
        let margin = 8.0;
        let (x0, y0, x1, y1) = match self.shown_rect {
            Some(r) => (px(r.min.x - margin), px(r.min.y - margin), image.size[0], px(r.max.y + margin)),
            None => (0, 0, image.size[0], image.size[1]),
        };
        Some(
            share::crop_rgba(&image, x0, y0, x1, y1)
                .ok_or_else(|| "the screenshot did not contain the comparison".to_string())
                .and_then(|(w, h, rgba)| share::encode_png(w, h, &rgba)),
        )
    }
}

/// A side for a choice: its title, description and (started) run.
fn side_for(core: &Core, choice: Choice) -> CompareSide {
    let scenario_title = |name: &str| -> Option<(String, String)> {
        if name == presets::HEALTHY {
            let d = presets::model(&core.model).map(|n| n.description).unwrap_or_default();
            return Some(("Healthy".into(), plain(&d)));
        }
        presets::scenarios_for(&core.model)
            .into_iter()
            .find(|s| s.name == name)
            .map(|s| (plain(&s.title), plain(&s.description)))
    };
    match &choice {
        Choice::Current => {
            let (title, description) = if core.scenario == CUSTOM {
                ("Custom (file/link)".to_string(), plain(&core.sim.network().netlist().description))
            } else {
                scenario_title(&core.scenario).unwrap_or_else(|| (core.scenario.clone(), String::new()))
            };
            let changed = core.overrides();
            let (title, description) = if changed.is_empty() {
                (format!("{title} (current)"), description)
            } else {
                let names: Vec<&str> = changed.iter().take(3).map(|o| o.path.as_str()).collect();
                let more = if changed.len() > 3 { ", …" } else { "" };
                let what = format!(
                    "Your settings: {} parameter{} changed ({}{more}). ",
                    changed.len(),
                    if changed.len() == 1 { "" } else { "s" },
                    names.join(", ")
                );
                (format!("{title} (your settings)"), format!("{what}{description}"))
            };
            CompareSide::new(choice, title, description, Ok(core.sim.network().netlist().clone()))
        }
        Choice::Scenario(name) => match scenario_title(name) {
            Some((title, description)) => {
                let netlist = presets::model_with_scenario(&core.model, Some(name)).map_err(|e| e.to_string());
                CompareSide::new(choice.clone(), title, description, netlist)
            }
            None => {
                let e = presets::model_with_scenario(&core.model, Some(name))
                    .err()
                    .map_or_else(|| format!("unknown scenario \"{name}\""), |e| e.to_string());
                CompareSide::new(choice.clone(), name.clone(), String::new(), Err(e))
            }
        },
    }
}

/// The CSV name of a choice.
fn choice_key(choice: &Choice) -> String {
    match choice {
        Choice::Current => "current".into(),
        Choice::Scenario(name) => name.clone(),
    }
}

/// A CSV field, quoted when it holds a comma, quote or line break.
pub fn csv_text(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) { format!("\"{}\"", text.replace('"', "\"\"")) } else { text.to_string() }
}
