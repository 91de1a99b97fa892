//! "Fit to patient": type the measurements you have, press Fit, and the
//! model's parameters move until its steady state shows them
//! ([`crate::sim::fit`]). The fit runs a step budget per frame (the tab never
//! freezes); each time it finds a better point the loop and read-outs show
//! that model. The result is the running simulation with changed
//! parameters, so it shares, saves, pins and compares like any other.

use egui::{RichText, Ui};

use crate::sim::fit::{FitJob, FitProgress, FitResult, FitSpec, TARGETS, Target, TargetKind, Verdict};
use crate::sim::units::{fraction_to_percent, percent_to_fraction};

use super::HaemoApp;
use super::commands::Command;
use super::core::{Core, DT};

/// Steps a fit takes per frame before the frame timing knows the rate.
pub const FIT_FRAME_STEPS: u64 = 20_000;
/// Wall-time budget of a fit in one frame \[ms\].
pub const FIT_FRAME_BUDGET_MS: f64 = 12.0;

/// The form's text for each clinical target (empty: not measured).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitForm {
    /// One entry per [`TARGETS`], as typed (EF in %).
    pub fields: Vec<String>,
}

impl FitForm {
    /// An empty form.
    pub fn new() -> Self {
        Self { fields: vec![String::new(); TARGETS.len()] }
    }
}

/// How a target is shown and typed: EF in %, the rest in the metric's unit.
fn shown_unit(kind: &TargetKind) -> &'static str {
    if kind.key == "ef" { "%" } else { kind.unit }
}

/// The typed value in the metric's unit.
fn from_shown(kind: &TargetKind, typed: f64) -> f64 {
    if kind.key == "ef" { percent_to_fraction(typed) } else { typed }
}

/// A metric value as shown.
fn to_shown(key: &str, value: f64) -> f64 {
    if key == "ef" { fraction_to_percent(value) } else { value }
}

/// The targets the form holds; a field that is not a number or out of its
/// range is an error naming it (clinical units, range in the shown unit).
pub fn parse_form(form: &FitForm) -> Result<Vec<Target>, String> {
    let mut out = Vec::new();
    for (kind, text) in TARGETS.iter().zip(&form.fields) {
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let unit = shown_unit(kind);
        let typed: f64 =
            text.replace(',', ".").parse().map_err(|_| format!("{}: \"{text}\" is not a number", kind.label))?;
        let value = from_shown(kind, typed);
        if !value.is_finite() || !(kind.min..=kind.max).contains(&value) {
            return Err(format!(
                "{} must be within {}–{} {unit}, got {text}",
                kind.label,
                to_shown(kind.key, kind.min),
                to_shown(kind.key, kind.max)
            ));
        }
        out.push(Target::new(kind.key, value));
    }
    if out.is_empty() {
        return Err("type at least one measurement (e.g. systolic and diastolic pressure)".into());
    }
    Ok(out)
}

/// The panel's state: the form, the fit in progress, the last result.
#[derive(Debug, Default)]
pub struct FitPanel {
    /// What is typed.
    pub form: FitForm,
    /// The fit in progress.
    pub job: Option<FitJob>,
    /// The last finished fit.
    pub result: Option<FitResult>,
    /// The job's evaluations when the loop last showed its current point.
    shown: Option<u64>,
    /// Most steps one frame may spend on the fit (`None`: 20 × [`FIT_FRAME_STEPS`]);
    /// tests set it low so that a fit surely lasts many frames on any machine.
    pub frame_step_cap: Option<u64>,
}

impl FitPanel {
    /// An empty form, no fit.
    pub fn new() -> Self {
        Self { form: FitForm::new(), ..Self::default() }
    }
}

impl HaemoApp {
    /// Starts a fit of the running model to `targets` (the command).
    pub(super) fn start_fit(&mut self, targets: Vec<Target>) {
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        core.finish_settling();
        match FitJob::new(&core.sim, FitSpec::new(targets)) {
            Ok(job) => {
                core.info(format!("fitting {}…", job.params().join(", ")));
                self.fit.job = Some(job);
                self.fit.result = None;
                self.fit.shown = None;
            }
            Err(e) => core.error(format!("cannot fit: {e}")),
        }
    }

    /// Stops the fit; the best model found so far stays.
    pub(super) fn cancel_fit(&mut self) {
        if self.fit.job.take().is_some()
            && let Ok(mut core) = self.core.try_borrow_mut()
        {
            core.info("fit cancelled: the best model found so far is running");
        }
    }

    /// Whether a fit is running.
    pub fn is_fitting(&self) -> bool {
        self.fit.job.is_some()
    }

    /// One frame of the fit: a step budget from the last frame's rate, then
    /// the loop shows the best point if it moved. Runs instead of real-time
    /// stepping while the fit lasts.
    pub(super) fn advance_fit(&mut self) {
        let Some(job) = self.fit.job.as_mut() else { return };
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let rate = core.frame.steps as f64 / core.frame.sim_ms;
        let budget = if rate.is_finite() && rate > 0.0 { (rate * FIT_FRAME_BUDGET_MS) as u64 } else { FIT_FRAME_STEPS };
        let start = super::clock::now_ms();
        let cap = self.fit.frame_step_cap.unwrap_or(20 * FIT_FRAME_STEPS).max(1000);
        let progress = job.advance(budget.clamp(1000, cap));
        core.frame.sim_ms = (super::clock::now_ms() - start).max(1e-3);
        match progress {
            FitProgress::Running { iterations, evaluations, worst } => {
                core.frame.steps = budget;
                let current = job.current_simulation();
                // A new best point: show its loop.
                let best = current.steps();
                if self.fit.shown != Some(best) {
                    self.fit.shown = Some(best);
                    show_fitted(&mut core, current.clone());
                }
                core.info(format!(
                    "fitting: iteration {iterations}, {evaluations} steady states, worst error {:.2} %",
                    100.0 * worst
                ));
            }
            FitProgress::Done(result) => {
                core.frame.steps = budget;
                let sim = job.current_simulation().clone();
                show_fitted(&mut core, sim);
                let text = format!("fit {}: {}", verdict_word(result.verdict), result.message);
                if result.verdict == Verdict::TargetsNotMet {
                    core.error(text);
                } else {
                    core.info(text);
                }
                self.fit.result = Some(*result);
                self.fit.job = None;
            }
        }
    }

    /// Runs the fit to its end at once (scripting, tests).
    pub fn finish_fit(&mut self) {
        while self.is_fitting() {
            self.advance_fit();
        }
    }

    /// The "Fit to patient" panel.
    pub(super) fn fit_panel(&mut self, ui: &mut Ui) {
        let mut queue = Vec::new();
        let fitting = self.is_fitting();
        egui::CollapsingHeader::new(RichText::new("Fit to patient").strong()).default_open(false).show(ui, |ui| {
            ui.label("Type the measurements you have; Fit adjusts the model until its steady state shows them.");
            egui::Grid::new("fit-form").num_columns(3).striped(true).show(ui, |ui| {
                for (kind, text) in TARGETS.iter().zip(self.fit.form.fields.iter_mut()) {
                    let unit = shown_unit(kind);
                    ui.label(kind.label).on_hover_text(format!(
                        "{} — range {}–{} {unit}",
                        kind.key,
                        to_shown(kind.key, kind.min),
                        to_shown(kind.key, kind.max)
                    ));
                    ui.add_enabled(
                        !fitting,
                        egui::TextEdit::singleline(text).desired_width(56.0).id_salt(("fit", kind.key)),
                    );
                    ui.label(unit);
                    ui.end_row();
                }
            });
            ui.horizontal_wrapped(|ui| {
                if fitting {
                    if ui.button("Cancel fit").clicked() {
                        queue.push(Command::CancelFit);
                    }
                } else if ui
                    .button("Fit")
                    .on_hover_text("adjust the model's parameters to these measurements")
                    .clicked()
                {
                    match parse_form(&self.fit.form) {
                        Ok(targets) => queue.push(Command::StartFit(targets)),
                        Err(e) => queue.push(Command::ShowError(e)),
                    }
                }
                if self.fit.result.is_some()
                    && !fitting
                    && ui
                        .button("Pin as baseline")
                        .on_hover_text("keep the fitted patient as the grey baseline")
                        .clicked()
                {
                    queue.push(Command::PinBaseline);
                }
            });
            if let Some(result) = &self.fit.result {
                ui.label(RichText::new(format!("Fit {}", verdict_word(result.verdict))).strong());
                egui::Grid::new("fit-result").num_columns(4).striped(true).show(ui, |ui| {
                    ui.label(RichText::new("target").strong());
                    ui.label(RichText::new("measured").strong());
                    ui.label(RichText::new("fitted").strong());
                    ui.label(RichText::new("error").strong());
                    ui.end_row();
                    for t in &result.targets {
                        let kind = TARGETS.iter().find(|k| k.key == t.key);
                        let unit = kind.map_or("", shown_unit);
                        ui.label(kind.map_or(t.key.as_str(), |k| k.label));
                        ui.label(format!("{:.3} {unit}", to_shown(&t.key, t.target)));
                        ui.label(format!("{:.3} {unit}", to_shown(&t.key, t.achieved)));
                        ui.label(format!("{:+.2} %", 100.0 * t.rel_error));
                        ui.end_row();
                    }
                });
                ui.label(RichText::new("Fitted parameters").strong());
                for p in &result.params {
                    ui.label(format!("{}: {:.4} to {:.4} {}", p.path, p.initial, p.value, p.unit.symbol()));
                }
                ui.label(&result.message);
            }
        });
        for c in queue {
            self.push(c);
        }
    }
}

fn verdict_word(v: Verdict) -> &'static str {
    match v {
        Verdict::Converged => "converged",
        Verdict::NotIdentifiable => "met the targets (some parameters not identifiable)",
        Verdict::TargetsNotMet => "did not meet every target",
    }
}

/// Puts a fitted simulation on screen at the app's step, from a fresh plot.
fn show_fitted(core: &mut Core, mut sim: crate::sim::Simulation) {
    // The fit may run at a step that makes a beat whole; the app runs at DT
    // (the orbit moves by ~1e-5, invisibly).
    if (sim.dt() - DT).abs() > 0.0 && sim.set_dt(DT).is_err() {
        return;
    }
    core.show_simulation(sim);
}
