//! The app's side of the feature panels: the commands of the fit, the
//! manoeuvres, the comparison and embed links applied after the frame, and
//! their per-frame work (a fit's steps, the comparison's settles).

use super::HaemoApp;
use super::commands::Command;
use super::panels::manoeuvres::{steps_text, undo_text};
use super::state::baseline::Baseline;
use super::state::compare::{COMPARE_BUDGET_MS, CSV_FILE, Comparison, PNG_FILE};
use super::state::embed::{self, SNIPPET_SIZE, View, iframe_snippet, parse_view, view_fragment};
use super::state::fit::{FIT_FRAME_BUDGET_MS, FIT_FRAME_STEPS, show_fitted, verdict_word};
use super::state::settings::{PressureUnit, clamp_speed};
use super::view::platform;
use crate::sim::fit::{FitJob, FitProgress, FitSpec, Target, Verdict};
use crate::sim::manoeuvre;

impl HaemoApp {
    /// Starts a fit of the running model to `targets` (the command).
    pub(crate) fn start_fit(&mut self, targets: Vec<Target>) {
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
    pub(crate) fn cancel_fit(&mut self) {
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
    pub(crate) fn advance_fit(&mut self) {
        let Some(job) = self.fit.job.as_mut() else { return };
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let rate = core.frame.steps as f64 / core.frame.sim_ms;
        let budget = if rate.is_finite() && rate > 0.0 { (rate * FIT_FRAME_BUDGET_MS) as u64 } else { FIT_FRAME_STEPS };
        let start = crate::app::state::clock::now_ms();
        let cap = self.fit.frame_step_cap.unwrap_or(20 * FIT_FRAME_STEPS).max(1000);
        let progress = job.advance(budget.clamp(1000, cap));
        core.frame.sim_ms = (crate::app::state::clock::now_ms() - start).max(1e-3);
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
}

impl HaemoApp {
    /// Applies a manoeuvre command (see the `// Manoeuvres (H3)` block of [`Command`]).
    pub(crate) fn apply_manoeuvre(&mut self, command: Command) {
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        match command {
            Command::StartOcclusion => {
                if let Err(e) = core.start_occlusion() {
                    core.error(e);
                }
            }
            Command::CancelOcclusion => {
                let was_running = core.cancel_occlusion();
                if was_running {
                    core.info("vena cava occlusion cancelled; stressed volume restored");
                }
            }
            Command::ClearLoopFamily => core.traces.family.clear(),
            Command::AfterloadStep(factor) | Command::Inotrope(factor) => {
                let afterload = matches!(command, Command::AfterloadStep(_));
                let why = if afterload { core.afterload_unavailable() } else { core.inotrope_unavailable() };
                if let Some(why) = why {
                    return core.error(format!("{} {why}", if afterload { "afterload step" } else { "inotrope" }));
                }
                if !(factor.is_finite() && factor > 0.0) {
                    return core.error(format!("step factor {factor} must be a positive number"));
                }
                let Some(baseline) = Baseline::capture(&core) else {
                    return core.error("no complete beat yet to pin: let one beat run first");
                };
                let steps = if afterload {
                    manoeuvre::afterload_step(&mut core.sim, factor).map(|s| vec![s])
                } else {
                    manoeuvre::inotrope_ventricles(&mut core.sim, factor)
                };
                match steps {
                    Ok(steps) => {
                        let text = steps_text(&steps);
                        core.manoeuvre.steps.push(steps);
                        core.info(format!("{text}; the loop before is pinned in grey"));
                        drop(core);
                        self.baseline = Some(baseline);
                    }
                    Err(e) => core.error(e.to_string()),
                }
            }
            Command::UndoStep => match core.manoeuvre.steps.pop() {
                Some(steps) => {
                    let undone = steps.iter().rev().try_for_each(|s| s.undo(&mut core.sim));
                    match undone {
                        Ok(()) => core.info(format!("back: {}", undo_text(&steps))),
                        Err(e) => core.error(e.to_string()),
                    }
                }
                None => core.error("no step to go back from"),
            },
            _ => {}
        }
    }
}

impl HaemoApp {
    /// Applies one of the compare commands (the `// Compare (H4)` block).
    pub(crate) fn apply_compare(&mut self, ctx: Option<&egui::Context>, command: Command) {
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        match command {
            Command::OpenCompare => {
                let mut c = Comparison::open(&core);
                c.set_kpa(self.settings.pressure_unit == PressureUnit::Kpa);
                self.compare = Some(c);
                core.info("comparing: computing both steady states…");
            }
            Command::CloseCompare => self.compare = None,
            Command::SetCompareChoice { side, choice } => match &mut self.compare {
                Some(c) if c.model == core.model => {
                    c.set_choice(&core, side, choice);
                    if let Some(e) = c.side(side).error() {
                        let e = format!("comparison side {}: {e}", side.letter());
                        core.error(e);
                    }
                }
                _ => core.error("open the comparison of the running model first"),
            },
            Command::SwapCompare => {
                if let Some(c) = &mut self.compare {
                    c.swap();
                }
            }
            Command::ExportCompareCsv => {
                let result = match &self.compare {
                    Some(c) => c.csv(self.settings.pressure_unit),
                    None => Err("no comparison is open".into()),
                };
                match result.and_then(|csv| platform::save_file(CSV_FILE, "text/csv", csv.as_bytes())) {
                    Ok(path) => core.info(format!("comparison CSV saved: {path}")),
                    Err(e) => core.error(e),
                }
            }
            Command::ExportComparePng => match (&mut self.compare, ctx) {
                (Some(c), Some(ctx)) if !c.busy() => {
                    c.request_screenshot(ctx);
                    core.info("taking a picture of the comparison…");
                }
                (Some(_), Some(_)) => core.error("the comparison is still being computed"),
                (Some(_), None) => core.error("pictures need a running window"),
                (None, _) => core.error("no comparison is open"),
            },
            _ => {}
        }
    }

    /// Per-frame work of the comparison (from `tick`): follow a model change,
    /// compute within the budget, save an arrived screenshot.
    pub(crate) fn advance_compare(&mut self) {
        let Some(c) = &mut self.compare else { return };
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        if c.model != core.model {
            // Another model (a model switch, a link, a file): start over on it.
            let kpa = c.kpa;
            let mut fresh = Comparison::open(&core);
            fresh.set_kpa(kpa);
            *c = fresh;
        }
        if c.busy() && c.advance(COMPARE_BUDGET_MS) {
            match (c.a.error(), c.b.error()) {
                (Some(e), _) => core.error(format!("comparison side A: {e}")),
                (_, Some(e)) => core.error(format!("comparison side B: {e}")),
                _ => core.info("comparison ready"),
            }
        }
        if let Some(png) = c.poll_screenshot() {
            match png.and_then(|png| {
                let kb = png.len().div_ceil(1024);
                platform::save_file(PNG_FILE, "image/png", &png).map(|p| format!("{p}, {kb} kB"))
            }) {
                Ok(path) => core.info(format!("comparison picture saved: {path}")),
                Err(e) => core.error(e),
            }
        }
    }

    /// Whether the comparison still computes (the app keeps repainting meanwhile).
    pub fn compare_busy(&self) -> bool {
        self.compare.as_ref().is_some_and(Comparison::busy)
    }
}

impl HaemoApp {
    /// Applies a link's view keys (if it has any): the view, and the theme,
    /// speed and paused state it asks for. A malformed key shows why and
    /// changes nothing (returns false).
    pub fn apply_view_link(&mut self, text: &str) -> bool {
        match parse_view(text) {
            Ok(Some(view)) => {
                if let Some(dark) = view.dark {
                    self.settings.dark = dark;
                }
                if let Some(speed) = view.speed {
                    self.settings.speed = clamp_speed(speed);
                }
                if let Some(paused) = view.paused {
                    self.settings.playing = !paused;
                }
                self.view = view;
                true
            }
            Ok(None) => true,
            Err(e) => {
                if let Ok(mut core) = self.core.try_borrow_mut() {
                    core.error(e);
                }
                false
            }
        }
    }

    /// The link of the running model and scenario (compact, or the whole
    /// netlist for a file's scenario), without any view keys.
    pub fn scenario_fragment(&self) -> String {
        self.core.try_borrow().map_or_else(|_| String::new(), |core| embed::scenario_fragment(&core))
    }

    /// The `<iframe>` snippet of `view` on the running scenario (at the app's address).
    pub fn embed_snippet(&self, view: &View) -> String {
        let url =
            format!("{}{}{}", crate::app::view::platform::page_url(), self.scenario_fragment(), view_fragment(view));
        let title = self.core.try_borrow().map_or_else(
            |_| "HaemoLab".to_string(),
            |c| format!("HaemoLab: {} model, {} scenario", c.model, c.scenario),
        );
        iframe_snippet(&url, &title, SNIPPET_SIZE.0, SNIPPET_SIZE.1)
    }

    /// Writes the embed code of `view`: on the clipboard and in the menu.
    pub(crate) fn copy_embed_code(&mut self, ctx: Option<&egui::Context>, view: &View) {
        let snippet = self.embed_snippet(view);
        if let Some(ctx) = ctx {
            ctx.copy_text(snippet.clone());
        }
        if let Ok(mut core) = self.core.try_borrow_mut() {
            core.info(format!("embed code copied ({} characters): paste it into a slide or page", snippet.len()));
        }
        self.embed_choice.snippet = snippet;
    }
}
