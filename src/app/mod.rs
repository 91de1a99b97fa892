//! The egui front end, shared by the desktop window and the web app, in
//! layers whose imports point one way (docs/architecture.md; the test
//! `tests/architecture.rs` holds the rule):
//!
//! - [`state`]: what the app knows, no drawing: the running core
//!   ([`state::core`], one handle shared with the web scripting hook), traces,
//!   trend, baseline, settings (what persists), links/CSV/PNG, budgets.
//! - [`commands`]: the [`Command`]s drawing queues, naming state and sim types only.
//! - [`view`]: widgets, plots, palette, focus; they read state and queue commands.
//! - [`panels`]: one per feature, each drawing itself from the [`view::Pieces`] it is handed.
//! - this module: the eframe `App`: per-frame stepping in `App::logic`
//!   ([`HaemoApp::tick`], real time × speed, capped per frame), the panels
//!   drawn in order in `App::ui`, and the queued commands applied after the
//!   frame ([`HaemoApp::apply`], with the feature commands in `apply.rs`).

pub mod commands;
pub mod panels;
pub mod state;
pub mod view;

mod apply;

use std::sync::{Arc, Mutex};

pub use commands::Command;
pub use state::core::{Core, SharedCore};
pub use state::settings::Settings;

use crate::sim::presets;
use state::baseline::Baseline;
use state::settings::{PressureUnit, STORAGE_KEY, clamp_speed};
use state::{clock, compare, core, embed, fit, readouts, share, traces};
use view::pieces::{Layout, Pieces, cached_scenarios};
use view::platform::{self, Inbox};
use view::{a11y, palette, widgets};

/// Longest wall-clock interval one frame simulates \[s\] (a hidden tab must not
/// come back to a minute of catching up).
pub const MAX_FRAME_WALL_S: f64 = 0.1;
/// Wall-time budget for stepping in one frame \[ms\].
pub const FRAME_BUDGET_MS: f64 = 8.0;
/// Wall-time budget for a settle job in one frame \[ms\]: half a 30 fps
/// frame, so the Steady-state command on a reflex model ends within about a
/// second there (docs/startup-and-test-time.md has the figures), while the
/// frames go on being drawn (the status line says it is settling). Opening a
/// built-in model or scenario needs no settle (its steady state is shipped).
pub const SETTLE_FRAME_BUDGET_MS: f64 = 16.0;
/// Steps a settle job takes per frame before the frame timing knows the rate.
pub const SETTLE_FRAME_STEPS: u64 = 20_000;
/// Presenter mode zooms no further than leaves this many points of width.
const PRESENTER_WIDTH_PT: f32 = 1100.0;

/// The HaemoLab app.
pub struct HaemoApp {
    /// The simulation (shared with the scripting hook on the web).
    pub core: SharedCore,
    /// Persisted settings (model, scenario and overrides are refreshed from the core on save).
    pub settings: Settings,
    /// The pinned baseline.
    pub baseline: Option<Baseline>,
    /// The open two-scenario comparison.
    pub compare: Option<compare::Comparison>,
    /// The text of the "load link / JSON" box.
    pub paste_text: String,
    /// The last link made by "copy link".
    pub last_link: Option<String>,
    /// The plot below the pressures when the Wiggers diagram has room for two.
    pub wiggers_tab: Option<traces::Group>,
    /// Where the last frame put its panels.
    pub layout: Layout,
    /// The read-outs panel's width \[points\] (what its table needs, steadied).
    readout_panel_width: f32,
    queue: Vec<Command>,
    inbox: Inbox,
    scenario_cache: Option<(String, Vec<presets::Scenario>)>,
    last_logic_ms: Option<f64>,
    screenshot: Arc<Mutex<Option<Arc<egui::ColorImage>>>>,
    style_applied: Option<(bool, bool, u32)>,
    /// Opens, resets and the Steady-state command settle frame by frame
    /// ([`Core::start_settling`]) rather than in one blocking call.
    settle_in_frames: bool,
    /// The "Fit to patient" panel: form, fit in progress, last result.
    pub fit: fit::FitPanel,
    /// What the link asked to show (embed mode); the full app by default.
    pub view: embed::View,
    /// The Share menu's embed-code choices.
    pub embed_choice: embed::EmbedChoice,
}

impl HaemoApp {
    /// An app restored from settings (unknown or broken saved state falls back
    /// to the `three` model, healthy).
    pub fn new(settings: Settings) -> Result<Self, String> {
        let core = restore_core(&settings, false)?;
        Ok(Self::with_core(core.shared(), settings))
    }

    /// [`Self::new`], but opening, resets and the Steady-state command settle
    /// frame by frame in [`Self::tick`] (the tab stays responsive), as the
    /// desktop and web app do.
    pub fn new_settling_in_frames(settings: Settings) -> Result<Self, String> {
        let core = restore_core(&settings, true)?;
        let mut app = Self::with_core(core.shared(), settings);
        app.settle_in_frames = true;
        Ok(app)
    }

    /// An app around an existing shared core (the web hook keeps a clone).
    pub fn with_core(core: SharedCore, mut settings: Settings) -> Self {
        settings.speed = clamp_speed(settings.speed);
        if let Ok(mut c) = core.try_borrow_mut() {
            c.traces.set_kpa(settings.pressure_unit == PressureUnit::Kpa);
        }
        let mut app = Self {
            core,
            settings,
            baseline: None,
            compare: None,
            paste_text: String::new(),
            last_link: None,
            wiggers_tab: None,
            layout: Layout::default(),
            readout_panel_width: 0.0,
            queue: Vec::new(),
            inbox: Inbox::default(),
            scenario_cache: None,
            last_logic_ms: None,
            screenshot: Arc::default(),
            style_applied: None,
            settle_in_frames: false,
            fit: fit::FitPanel::new(),
            view: embed::View::default(),
            embed_choice: embed::EmbedChoice::default(),
        };
        if let Some(fragment) = platform::url_fragment() {
            app.load_link(&fragment);
        }
        app
    }

    /// The app as eframe creates it: settings from storage, fonts and theme.
    pub fn from_creation_context(cc: &eframe::CreationContext<'_>) -> Result<Self, String> {
        view::fonts::install(&cc.egui_ctx);
        let settings = stored_settings(cc);
        let app = Self::new_settling_in_frames(settings)?;
        platform::follow_hash_changes(&app.inbox, &cc.egui_ctx);
        Ok(app)
    }

    /// The app for the web, sharing `core` with the scripting hook.
    pub fn from_creation_context_shared(cc: &eframe::CreationContext<'_>, core: SharedCore) -> Self {
        view::fonts::install(&cc.egui_ctx);
        let settings = stored_settings(cc);
        if let (Ok(mut c), Ok(restored)) = (core.try_borrow_mut(), restore_core(&settings, true)) {
            let frame = core::FrameStats { open_ms: restored.frame.open_ms, ..c.frame };
            *c = restored;
            c.frame = frame;
        }
        let mut app = Self::with_core(core, settings);
        app.settle_in_frames = true;
        platform::follow_hash_changes(&app.inbox, &cc.egui_ctx);
        app
    }

    /// The scenarios offered for a model (parsed once per model, not per frame).
    pub fn scenarios(&mut self, model: &str) -> &[presets::Scenario] {
        cached_scenarios(&mut self.scenario_cache, model)
    }

    /// What one frame's drawing is handed: the state, the panels' own state
    /// and the command queue (not the app: drawing applies nothing).
    pub fn pieces(&mut self) -> Pieces<'_> {
        Pieces {
            core: &self.core,
            settings: &self.settings,
            baseline: &self.baseline,
            compare: &mut self.compare,
            fit: &mut self.fit,
            view: &self.view,
            embed_choice: &mut self.embed_choice,
            paste_text: &mut self.paste_text,
            wiggers_tab: &self.wiggers_tab,
            layout: &mut self.layout,
            readout_panel_width: &mut self.readout_panel_width,
            scenario_cache: &mut self.scenario_cache,
            queue: &mut self.queue,
        }
    }

    /// Draws the whole screen into `ui` (queues commands; applies none).
    pub fn draw(&mut self, ui: &mut egui::Ui) {
        self.pieces().draw(ui);
    }

    /// Queues a command for after the frame.
    pub fn push(&mut self, command: Command) {
        self.queue.push(command);
    }

    /// Applies every queued command (and those that arrived from async file reads).
    pub fn apply_queued(&mut self, ctx: Option<&egui::Context>) {
        let mut pending = std::mem::take(&mut self.queue);
        if let Ok(mut inbox) = self.inbox.try_borrow_mut() {
            pending.append(&mut inbox);
        }
        if self.core.try_borrow_mut().is_ok() {
            pending.append(&mut platform::take_script());
        }
        for command in pending {
            self.apply(ctx, command);
        }
    }

    /// Advances the simulation by a wall-clock interval × speed (if playing).
    pub fn tick(&mut self, wall_dt_s: f64) {
        if self.is_fitting() {
            // A fit replaces real-time stepping while it lasts.
            self.advance_fit();
            return;
        }
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        core.frame.speed = self.settings.speed;
        if core.is_settling() {
            // Settling replaces real-time stepping, paused or not: a budget
            // of steps from the last frame's rate, a fixed one before that.
            let rate = core.frame.steps as f64 / core.frame.sim_ms;
            let budget = if rate.is_finite() && rate > 0.0 {
                (rate * SETTLE_FRAME_BUDGET_MS) as u64
            } else {
                SETTLE_FRAME_STEPS
            };
            core.advance_settling(budget.clamp(1000, 10 * SETTLE_FRAME_STEPS));
        } else if self.settings.playing {
            let wall = if wall_dt_s.is_finite() { wall_dt_s.clamp(0.0, MAX_FRAME_WALL_S) } else { 0.0 };
            if !core.advance(wall * f64::from(self.settings.speed), FRAME_BUDGET_MS) {
                self.settings.playing = false;
            }
        } else {
            core.frame.sim_ms = 0.0;
            core.frame.steps = 0;
        }
        if let Some(b) = &mut self.baseline {
            b.align(&core);
        }
        drop(core);
        self.advance_compare(); // the comparison's background settle
    }

    /// Applies one command.
    pub fn apply(&mut self, ctx: Option<&egui::Context>, command: Command) {
        match command {
            Command::StartFit(targets) => return self.start_fit(targets),
            Command::CancelFit => return self.cancel_fit(),
            // Anything that changes the model ends a fit in progress.
            Command::SetModel(_)
            | Command::SetScenario(_)
            | Command::Reset
            | Command::SetParam { .. }
            | Command::LoadLink(_)
            | Command::LoadScenarioText(_)
            | Command::Settle
            | Command::StepBeat
                if self.is_fitting() =>
            {
                self.cancel_fit()
            }
            _ => {}
        }
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let split = self.settle_in_frames;
        // Stepping by hand, pausing or a parameter change ends a settle job
        // where it is (a parameter's transient is the lesson); so do the
        // manoeuvres, which change parameters (an occlusion, afterload and
        // inotrope steps and their undo). A model, scenario, link, file or
        // reset replaces the core and with it the job (a new one starts);
        // Compare settles its own copies and leaves the job running.
        if core.is_settling()
            && matches!(
                command,
                Command::SetParam { .. }
                    | Command::TogglePlay
                    | Command::StepBeat
                    | Command::CancelSettle
                    | Command::StartOcclusion
                    | Command::AfterloadStep(_)
                    | Command::Inotrope(_)
                    | Command::UndoStep
            )
        {
            core.cancel_settling();
            if matches!(command, Command::TogglePlay | Command::CancelSettle) {
                return;
            }
        }
        match command {
            Command::CancelSettle => {}
            Command::SetModel(model) => {
                if let Err(e) = core.load(&model, presets::HEALTHY) {
                    core.error(e);
                } else {
                    core.status = None;
                    open_settled(&mut core, split);
                    drop(core);
                    self.baseline = None;
                    self.settings.wiggers = traces::Heart::Left;
                }
            }
            Command::SetScenario(scenario) => {
                let model = core.model.clone();
                match core.load(&model, &scenario) {
                    Ok(()) => {
                        core.status = None;
                        open_settled(&mut core, split);
                        drop(core);
                        self.show_scenario_panels(&model, &scenario);
                    }
                    Err(e) => core.error(e),
                }
            }
            Command::Reset => match core.reset() {
                Ok(()) => {
                    core.info("reset to the scenario's values");
                    open_settled(&mut core, split);
                }
                Err(e) => core.error(e),
            },
            Command::SetParam { path, value } => match core.set_param(&path, value) {
                Ok(()) => {
                    if core.status.as_ref().is_some_and(|s| !s.error || s.text.starts_with("parameter")) {
                        core.status = None;
                    }
                }
                Err(e) => core.error(e),
            },
            Command::TogglePlay => self.settings.playing = !self.settings.playing,
            Command::SetSpeed(s) => self.settings.speed = clamp_speed(s),
            Command::ScaleSpeed(f) => self.settings.speed = clamp_speed(self.settings.speed * f),
            Command::StepBeat => {
                self.settings.playing = false;
                if let Err(e) = core.step_beat() {
                    core.error(e);
                }
            }
            Command::Settle if split => core.start_settling(true),
            Command::Settle => match core.settle() {
                Ok(converged) => core.info(core::settle_message(converged)),
                Err(e) => core.error(e),
            },
            Command::PinBaseline => match Baseline::capture(&core) {
                Some(b) => {
                    self.baseline = Some(b);
                    core.info("baseline pinned: grey traces and Δ in the read-outs");
                }
                None => core.error("no complete beat yet to pin"),
            },
            Command::ClearBaseline => self.baseline = None,
            Command::SetPressureUnit(unit) => {
                self.settings.pressure_unit = unit;
                let kpa = unit == PressureUnit::Kpa;
                core.traces.set_kpa(kpa);
                core.trend.set_kpa(kpa);
                if let Some(b) = &mut self.baseline {
                    b.set_kpa(kpa);
                }
                if let Some(c) = &mut self.compare {
                    c.set_kpa(kpa); // the comparison table's units follow
                }
            }
            Command::SetDark(dark) => self.settings.dark = dark,
            Command::SetPresenter(on) => self.settings.presenter = on,
            Command::ToggleHelp => self.settings.show_help = !self.settings.show_help,
            Command::SetTrendOpen(open) => self.settings.trend_open = open,
            Command::SetBeatsShown(n) => self.settings.beats_shown = n.clamp(1, 3),
            Command::SetWiggers(heart) => self.settings.wiggers = heart,
            Command::SetWiggersTab(group) => self.wiggers_tab = Some(group),
            Command::CopyLink => {
                // A built-in scenario travels as its name and the changed
                // parameters; only a file's netlist needs the long form.
                let fragment = if core.scenario == core::CUSTOM {
                    share::fragment_for(core.sim.network().netlist())
                } else {
                    share::compact_fragment(&core.model, &core.scenario, &core.changed_params())
                };
                platform::set_url_fragment(&fragment);
                let link = format!("{}{fragment}", platform::page_url());
                if let Some(ctx) = ctx {
                    ctx.copy_text(link.clone());
                }
                core.info(format!("link copied ({} characters); opening it restores this scenario", link.len()));
                self.last_link = Some(link);
            }
            Command::LoadLink(text) => {
                drop(core);
                self.load_link(&text);
            }
            Command::SaveScenario => {
                let json = core.sim.network().netlist().to_json();
                match platform::save_file(share::SCENARIO_FILE, "application/json", json.as_bytes()) {
                    Ok(path) => core.info(format!("scenario saved: {path}")),
                    Err(e) => core.error(e),
                }
            }
            Command::OpenScenario => {
                if let Err(e) = platform::pick_scenario_file(&self.inbox) {
                    core.error(e);
                }
            }
            Command::LoadScenarioText(text) => {
                drop(core);
                self.load_scenario_text(&text);
            }
            Command::ExportCsv => {
                let csv = readouts::csv_export(&core, self.settings.pressure_unit);
                match csv.and_then(|csv| platform::save_file("haemolab-beat.csv", "text/csv", csv.as_bytes())) {
                    Ok(path) => core.info(format!("CSV saved: {path}")),
                    Err(e) => core.error(e),
                }
            }
            Command::Screenshot => match ctx {
                Some(ctx) => {
                    let slot = self.screenshot.clone();
                    ctx.request_screenshot(move |image| {
                        if let Ok(mut s) = slot.lock() {
                            *s = Some(image);
                        }
                    });
                    core.info("taking a screenshot…");
                }
                None => core.error("screenshots need a running window"),
            },
            Command::ShowError(e) => core.error(e),
            Command::CopyEmbedCode(view) => {
                drop(core);
                self.copy_embed_code(ctx, &view);
            }
            // Manoeuvres
            c @ (Command::StartOcclusion
            | Command::CancelOcclusion
            | Command::ClearLoopFamily
            | Command::AfterloadStep(_)
            | Command::Inotrope(_)
            | Command::UndoStep) => {
                drop(core);
                self.apply_manoeuvre(c);
            }
            // Compare
            c @ (Command::OpenCompare
            | Command::CloseCompare
            | Command::SetCompareChoice { .. }
            | Command::SwapCompare
            | Command::ExportCompareCsv
            | Command::ExportComparePng) => {
                drop(core);
                self.apply_compare(ctx, c);
            }
            // Handled above.
            Command::StartFit(_) | Command::CancelFit => {}
        }
    }

    /// Opens the panels a scenario asks for: the right heart's Wiggers diagram
    /// for a right-heart scenario, the left heart's otherwise.
    pub fn show_scenario_panels(&mut self, model: &str, scenario: &str) {
        let right = self
            .scenarios(model)
            .iter()
            .find(|s| s.name == scenario)
            .is_some_and(|s| s.panels.iter().any(|p| p == presets::PANEL_RIGHT_HEART));
        self.settings.wiggers = if right { traces::Heart::Right } else { traces::Heart::Left };
    }

    /// Loads a link or fragment; a malformed one shows why and changes nothing.
    pub fn load_link(&mut self, text: &str) {
        if !self.apply_view_link(text) {
            return; // embed mode: a bad view key changes nothing
        }
        let split = self.settle_in_frames;
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        match share::parse_link(text) {
            Ok(Some(share::Link::Named(link))) => match core.load_changed(&link.model, &link.scenario, &link.params) {
                Ok(()) => {
                    core.info("scenario opened from the link");
                    open_settled(&mut core, split);
                    drop(core);
                    self.baseline = None;
                    self.show_scenario_panels(&link.model, &link.scenario);
                }
                Err(e) => core.error(e),
            },
            Ok(Some(share::Link::Netlist(netlist))) => {
                let model = netlist.name.clone();
                match core.load_netlist(*netlist, &model, core::CUSTOM) {
                    Ok(()) => {
                        core.info("scenario restored from the link");
                        open_settled(&mut core, split);
                    }
                    Err(e) => core.error(format!("the link's scenario cannot run: {e}")),
                }
            }
            Ok(None) => {}
            Err(e) => core.error(e),
        }
    }

    /// Loads a JSON netlist; a malformed one shows why and changes nothing.
    pub fn load_scenario_text(&mut self, text: &str) {
        let split = self.settle_in_frames;
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let netlist = match share::parse_netlist(text) {
            Ok(n) => n,
            Err(e) => return core.error(format!("could not load the file: {e}")),
        };
        let model = netlist.name.clone();
        match core.load_netlist(netlist, &model, core::CUSTOM) {
            Ok(()) => {
                core.info("scenario loaded from the file");
                open_settled(&mut core, split);
            }
            Err(e) => core.error(format!("could not load the file: {e}")),
        }
    }

    /// The settings as they should be saved now (model, scenario, overrides from the core).
    pub fn settings_snapshot(&self) -> Settings {
        let mut s = self.settings.clone();
        if let Ok(core) = self.core.try_borrow() {
            s.model = core.model.clone();
            s.scenario = core.scenario.clone();
            if core.scenario == core::CUSTOM {
                s.custom_netlist = Some(core.sim.network().netlist().to_json());
                s.overrides.clear();
            } else {
                s.custom_netlist = None;
                s.overrides = core.overrides();
            }
        }
        s
    }

    /// Handles keyboard shortcuts (not while a text field has focus; a
    /// focused button or slider keeps the keys it uses, [`a11y::widget_key`]).
    pub fn handle_shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.text_edit_focused() {
            return;
        }
        use egui::Key;
        // A focused widget keeps its own keys (Space presses a focused
        // button, arrows move a focused slider): no shortcut for them then.
        let focused = ctx.memory(|m| m.focused().is_some());
        let pressed: Vec<Key> = ctx.input(|i| {
            widgets::SHORTCUTS
                .iter()
                .map(|s| s.0)
                .filter(|k| i.key_pressed(*k) && !(focused && a11y::widget_key(*k)))
                .collect()
        });
        let settling = self.core.try_borrow().is_ok_and(|c| c.is_settling());
        for key in pressed {
            let command = match key {
                Key::Space => Command::TogglePlay,
                // Esc stops settling, else closes the help panel, else the comparison.
                Key::Escape if settling => Command::CancelSettle,
                Key::Escape if self.settings.show_help => Command::ToggleHelp,
                Key::Escape if self.compare.is_some() => Command::CloseCompare,
                Key::Escape => continue,
                Key::ArrowRight => Command::StepBeat,
                Key::S => Command::Settle,
                Key::B => {
                    if self.baseline.is_some() {
                        Command::ClearBaseline
                    } else {
                        Command::PinBaseline
                    }
                }
                Key::R => Command::Reset,
                Key::U => Command::SetPressureUnit(match self.settings.pressure_unit {
                    PressureUnit::Mmhg => PressureUnit::Kpa,
                    PressureUnit::Kpa => PressureUnit::Mmhg,
                }),
                Key::T => Command::SetDark(!self.settings.dark),
                Key::F => Command::SetPresenter(!self.settings.presenter),
                Key::Plus | Key::Equals => Command::ScaleSpeed(2.0),
                Key::Minus => Command::ScaleSpeed(0.5),
                Key::H | Key::F1 => Command::ToggleHelp,
                _ => continue,
            };
            self.push(command);
        }
    }

    /// Applies theme and text sizes when they changed. Presenter mode zooms
    /// by up to 1.5, as far as leaves 1100 points of width (a 1280 × 800
    /// projector gets ≈ 1.16, a 1920-wide one 1.5), so the plots keep room
    /// beside the two side panels.
    pub fn apply_style(&mut self, ctx: &egui::Context) {
        let zoom = if let Some(zoom) = self.view.zoom {
            zoom // embed mode: the link's zoom
        } else if self.settings.presenter {
            let unzoomed_width = ctx.content_rect().width() * ctx.zoom_factor();
            // In steps of 0.05, so a resize does not re-zoom every frame.
            ((unzoomed_width / PRESENTER_WIDTH_PT).clamp(1.0, 1.5) * 20.0).floor() / 20.0
        } else {
            1.0
        };
        let want = (self.settings.dark, self.settings.presenter, zoom.to_bits());
        if self.style_applied == Some(want) {
            return;
        }
        self.style_applied = Some(want);
        ctx.set_theme(if want.0 { egui::Theme::Dark } else { egui::Theme::Light });
        ctx.all_styles_mut(|style| {
            widgets::apply_text_sizes(style, want.1);
            palette::accessible_visuals(&mut style.visuals);
        });
        ctx.set_zoom_factor(zoom);
    }

    fn poll_screenshot(&mut self) {
        let image = self.screenshot.lock().ok().and_then(|mut s| s.take());
        let Some(image) = image else { return };
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let [w, h] = image.size;
        let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
        let png = share::encode_png(w as u32, h as u32, &rgba);
        match png.and_then(|png| platform::save_file("haemolab-plots.png", "image/png", &png)) {
            Ok(path) => core.info(format!("screenshot saved: {path}")),
            Err(e) => core.error(e),
        }
    }

    fn record_frame(&mut self, frame: &eframe::Frame) {
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        let now = clock::now_ms();
        let f = &mut core.frame;
        f.frame_cpu_ms = frame.info().cpu_usage.map_or(0.0, |s| f64::from(s) * 1000.0);
        if f.last_frame_at_ms > 0.0 {
            let dt = (now - f.last_frame_at_ms).max(1e-3);
            let fps = 1000.0 / dt;
            f.fps = if f.fps > 0.0 { 0.9 * f.fps + 0.1 * fps } else { fps };
        }
        f.last_frame_at_ms = now;
        if f.frames == 0 {
            f.first_frame_at_ms = now;
        }
        f.frames += 1;
    }
}

/// The saved settings, or the defaults in an embedded frame (a slide shows
/// what its link says on every computer, whatever was saved there).
fn stored_settings(cc: &eframe::CreationContext<'_>) -> Settings {
    if platform::url_fragment().and_then(|f| embed::parse_view(&f).ok().flatten()).is_some_and(|v| v.embed) {
        return Settings::default();
    }
    cc.storage.and_then(|s| s.get_string(STORAGE_KEY)).map(|t| Settings::from_json(&t)).unwrap_or_default()
}

/// A core from saved settings; anything that fails falls back step by step
/// (saved scenario → its model's healthy → `three`).
fn restore_core(settings: &Settings, split: bool) -> Result<Core, String> {
    let kpa = settings.pressure_unit == PressureUnit::Kpa;
    if let Some(json) = &settings.custom_netlist
        && let Ok(netlist) = share::parse_netlist(json)
        && let Ok(mut core) = Core::from_netlist(netlist, &settings.model, core::CUSTOM, kpa)
    {
        open_settled(&mut core, split);
        return Ok(core);
    }
    let mut core = Core::new(&settings.model, &settings.scenario, kpa)
        .or_else(|_| Core::new(&settings.model, presets::HEALTHY, kpa))
        .or_else(|_| Core::new("three", presets::HEALTHY, kpa))?;
    for o in &settings.overrides {
        if core.set_param(&o.path, o.number()).is_err() {
            core.error(format!("a saved value for {} no longer applies; it was skipped", o.path));
        }
    }
    open_settled(&mut core, split);
    Ok(core)
}

/// The app opens on the periodic steady state (loops, traces and read-outs from
/// the first frame, not an empty plot and a settling first beat in front of a
/// lecture hall), and so does every model, scenario, link or file it loads and
/// a reset (parameter changes do not settle: their transient is the lesson);
/// if it cannot settle, it opens as it is and says why. A built-in model or
/// scenario as shipped opens on its stored steady state at once
/// ([`Core::open_stored`]); anything else settles, `split`: as a job the
/// frames advance ([`Core::start_settling`]).
fn open_settled(core: &mut Core, split: bool) {
    if core.open_stored() {
        return;
    }
    if split {
        core.start_settling(false);
        return;
    }
    let start = clock::now_ms();
    if let Err(e) = core.settle() {
        core.error(format!("could not reach a steady state: {e}"));
    }
    core.frame.open_ms = clock::now_ms() - start;
}

impl eframe::App for HaemoApp {
    fn logic(&mut self, ctx: &egui::Context, frame: &mut eframe::Frame) {
        self.record_frame(frame);
        self.apply_style(ctx);
        // While the window is hidden eframe calls `logic` with the last shown frame's
        // input: do not replay its key presses.
        let hidden = ctx.input(|i| i.viewport().minimized == Some(true) || i.viewport().occluded == Some(true));
        if !hidden {
            self.handle_shortcuts(ctx);
            let dropped = ctx.input_mut(|i| std::mem::take(&mut i.raw.dropped_files));
            if !dropped.is_empty() {
                platform::read_dropped(dropped, &self.inbox);
            }
        }
        self.poll_screenshot();
        self.apply_queued(Some(ctx));
        // Wall time since the last call, from our own clock (egui's dt is stale while hidden).
        let now = clock::now_ms();
        let dt = self.last_logic_ms.map_or(0.0, |t| (now - t) / 1000.0);
        self.last_logic_ms = Some(now);
        self.tick(dt);
        if let Ok(mut core) = self.core.try_borrow_mut()
            && core.frame.frames == 1
        {
            // What the first frame is about to draw (the e2e's first-frame check).
            core.frame.first_frame_beat = core.last_beat_range().is_some();
            core.frame.first_frame_trend = core.trend.len();
            core.frame.first_frame_settling = core.is_settling();
        }
        let settling = self.core.try_borrow().is_ok_and(|c| c.is_settling());
        if self.settings.playing || self.compare_busy() || settling {
            ctx.request_repaint();
        }
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.draw(ui);
        let ctx = ui.ctx().clone();
        self.apply_queued(Some(&ctx));
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.view.embed {
            return; // an embedded frame never overwrites the user's settings
        }
        if let Ok(json) = serde_json::to_string(&self.settings_snapshot()) {
            storage.set_string(STORAGE_KEY, json);
        }
    }

    #[cfg(target_arch = "wasm32")]
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(&mut *self)
    }
}
