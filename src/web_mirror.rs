//! The screen-reader mirror (web only). eframe 0.37's web backend drops
//! egui's AccessKit updates (`accesskit_update: _, // not currently
//! implemented` in `eframe::web::app_runner`): the canvas is opaque to a
//! screen reader. So the page keeps real DOM controls next to the canvas,
//! off-screen until one has focus (then they show as a panel):
//!
//! - the model and the scenario as `<select>`s;
//! - every slider of the model as a labelled `<input type=range>` (label with
//!   the unit, `aria-valuetext` with value and unit);
//! - the read-outs as a `<table>`;
//! - an `aria-live="polite"` summary ("Beat 212: SV 71 ml, EF 59 %, BP 124/81
//!   mmHg"), updated at most every [`SUMMARY_EVERY_MS`].
//!
//! A mirror control pushes the same [`Command`] the canvas's widget queues
//! (into the page's script queue, applied at the app's next frame), so there
//! is one command path. Built with web-sys only: no inline script or style
//! (the page's CSP stays strict); classes in `web/style.css`.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use crate::app::Command;
use crate::app::state::core::SharedCore;
use crate::app::state::readouts::readout_blocks;
use crate::app::state::settings::PressureUnit;
use crate::app::view::platform::queue_from_script;
use crate::app::view::widgets::{ParamGroup, param_rows};
use crate::sim::presets;

/// Mirror refresh interval \[ms\].
pub const REFRESH_MS: i32 = 1000;
/// Shortest interval between two spoken summaries \[ms\].
pub const SUMMARY_EVERY_MS: f64 = 4000.0;
/// Positions of a range input (a step is 1/100 of the range).
const RANGE_POSITIONS: f64 = 1000.0;

thread_local! {
    static CONTEXT: RefCell<Option<egui::Context>> = const { RefCell::new(None) };
}

/// The app's egui context, so a mirror control wakes a paused app.
pub fn set_context(ctx: egui::Context) {
    CONTEXT.with(|c| *c.borrow_mut() = Some(ctx));
}

fn wake() {
    CONTEXT.with(|c| {
        if let Some(ctx) = c.borrow().as_ref() {
            ctx.request_repaint();
        }
    });
}

/// A `<select>`: (id, label, (value, text) options, current value).
type SelectSpec = (&'static str, &'static str, Vec<(String, String)>, String);

struct Mirror {
    core: SharedCore,
    document: web_sys::Document,
    /// (model, scenario, parameter paths) the controls were built for.
    built_for: (String, String, Vec<String>),
    controls: web_sys::Element,
    table: web_sys::Element,
    /// (block title, read-out labels) the table was built for, and its value cells.
    table_labels: Vec<(&'static str, Vec<&'static str>)>,
    table_cells: Vec<web_sys::Element>,
    summary: web_sys::Element,
    last_summary_ms: f64,
    /// (path, min, max, log, input) of each range input.
    ranges: Vec<(String, f64, f64, bool, web_sys::HtmlInputElement)>,
}

fn el(document: &web_sys::Document, tag: &str) -> Result<web_sys::Element, JsValue> {
    document.create_element(tag)
}

fn to_position(value: f64, min: f64, max: f64, log: bool) -> f64 {
    let t = if log && min > 0.0 && value > 0.0 {
        (value / min).ln() / (max / min).ln()
    } else {
        (value - min) / (max - min)
    };
    (t.clamp(0.0, 1.0) * RANGE_POSITIONS).round()
}

fn from_position(position: f64, min: f64, max: f64, log: bool) -> f64 {
    let t = (position / RANGE_POSITIONS).clamp(0.0, 1.0);
    if log && min > 0.0 { min * (max / min).powf(t) } else { min + t * (max - min) }
}

fn push(core: &SharedCore, command: Command) {
    if core.try_borrow_mut().is_ok() {
        queue_from_script(command);
    }
    wake();
}

/// Adds a listener for `event` on `target` for the page's lifetime.
fn listen(target: &web_sys::EventTarget, event: &str, f: impl FnMut(web_sys::Event) + 'static) {
    let closure = Closure::<dyn FnMut(web_sys::Event)>::new(f);
    let _ = target.add_event_listener_with_callback(event, closure.as_ref().unchecked_ref());
    closure.forget();
}

impl Mirror {
    fn rebuild(&mut self) -> Result<(), JsValue> {
        let Ok(core) = self.core.try_borrow() else { return Ok(()) };
        let (model, scenario) = (core.model.clone(), core.scenario.clone());
        let rows: Vec<_> = param_rows(&core).into_iter().filter(|r| r.group != ParamGroup::Reflex).collect();
        drop(core);
        let paths: Vec<String> = rows.iter().map(|r| r.desc.path.clone()).collect();
        let key = (model.clone(), scenario.clone(), paths);
        if key == self.built_for {
            return Ok(());
        }
        self.built_for = key;
        let d = &self.document;
        self.controls.set_inner_html("");
        self.ranges.clear();

        // Model and scenario.
        let selects: [SelectSpec; 2] = [
            (
                "hl_model",
                "Model",
                presets::model_menu()
                    .iter()
                    .map(|m| (m.name.to_string(), format!("{}: {}", m.name, m.summary)))
                    .collect(),
                model.clone(),
            ),
            (
                "hl_scenario",
                "Scenario",
                std::iter::once((presets::HEALTHY.to_string(), "Healthy".to_string()))
                    .chain(presets::scenarios_for(&model).into_iter().map(|s| (s.name.clone(), s.title.clone())))
                    .collect(),
                scenario,
            ),
        ];
        for (id, label_text, options, current) in selects {
            let label = el(d, "label")?;
            label.set_attribute("for", id)?;
            label.set_text_content(Some(label_text));
            let select = el(d, "select")?.dyn_into::<web_sys::HtmlSelectElement>()?;
            select.set_id(id);
            for (value, text) in options {
                let option = el(d, "option")?;
                option.set_attribute("value", &value)?;
                option.set_text_content(Some(&text));
                if value == current {
                    option.set_attribute("selected", "")?;
                }
                select.append_child(&option)?;
            }
            let core = self.core.clone();
            let is_model = id == "hl_model";
            let target = select.clone();
            listen(&select, "change", move |_| {
                let value = target.value();
                push(&core, if is_model { Command::SetModel(value) } else { Command::SetScenario(value) });
            });
            let row = el(d, "div")?;
            row.append_child(&label)?;
            row.append_child(&select)?;
            self.controls.append_child(&row)?;
        }

        // One range input per slider.
        for (k, row) in rows.iter().enumerate() {
            if row.desc.value.is_infinite() {
                continue; // a competent valve: no slider on the canvas either
            }
            let id = format!("hl_param_{k}");
            let unit = row.desc.unit.symbol();
            let title = if unit.is_empty() {
                format!("{} {}", row.desc.element, row.desc.label)
            } else {
                format!("{} {} ({unit})", row.desc.element, row.desc.label)
            };
            let label = el(d, "label")?;
            label.set_attribute("for", &id)?;
            label.set_text_content(Some(&title));
            let input = el(d, "input")?.dyn_into::<web_sys::HtmlInputElement>()?;
            input.set_id(&id);
            input.set_type("range");
            input.set_min("0");
            input.set_max(&RANGE_POSITIONS.to_string());
            input.set_step("10");
            input.set_attribute("data-path", &row.desc.path)?;
            let (min, max, log) = (row.min, row.max, row.log);
            input.set_value(&to_position(row.desc.value, min, max, log).to_string());
            input.set_attribute("aria-valuetext", &value_text(row.desc.value, unit))?;
            let core = self.core.clone();
            let path = row.desc.path.clone();
            let target = input.clone();
            let unit = unit.to_string();
            listen(&input, "input", move |_| {
                let Ok(position) = target.value().parse::<f64>() else { return };
                let value = from_position(position, min, max, log);
                let _ = target.set_attribute("aria-valuetext", &value_text(value, &unit));
                push(&core, Command::SetParam { path: path.clone(), value });
            });
            let div = el(d, "div")?;
            div.append_child(&label)?;
            div.append_child(&input)?;
            self.controls.append_child(&div)?;
            self.ranges.push((row.desc.path.clone(), min, max, log, input));
        }
        Ok(())
    }

    /// The read-outs table's structure: a caption, a header row per block, a
    /// row per read-out; its value cells are kept in `table_cells`.
    fn build_table(
        &mut self,
        blocks: &[(&'static str, Vec<crate::app::state::readouts::Readout>)],
    ) -> Result<(), JsValue> {
        let d = &self.document;
        self.table.set_inner_html("");
        self.table_cells.clear();
        let caption = el(d, "caption")?;
        caption.set_text_content(Some("Read-outs (last beat)"));
        self.table.append_child(&caption)?;
        for (title, rows) in blocks {
            let tr = el(d, "tr")?;
            let th = el(d, "th")?;
            th.set_attribute("colspan", "2")?;
            th.set_attribute("scope", "colgroup")?;
            th.set_text_content(Some(title));
            tr.append_child(&th)?;
            self.table.append_child(&tr)?;
            for r in rows {
                let tr = el(d, "tr")?;
                let th = el(d, "th")?;
                th.set_attribute("scope", "row")?;
                th.set_text_content(Some(r.label));
                let td = el(d, "td")?;
                tr.append_child(&th)?;
                tr.append_child(&td)?;
                self.table.append_child(&tr)?;
                self.table_cells.push(td);
            }
        }
        Ok(())
    }

    fn refresh(&mut self, now_ms: f64) -> Result<(), JsValue> {
        self.rebuild()?;
        let shared = self.core.clone();
        let Ok(core) = shared.try_borrow() else { return Ok(()) };
        // Slider values follow the app (not the one being operated).
        let active = self.document.active_element();
        let params = core.sim.network().params();
        for (path, min, max, log, input) in &self.ranges {
            let Some(p) = params.iter().find(|p| &p.path == path) else { continue };
            if active.as_ref().is_some_and(|a| a == input.unchecked_ref::<web_sys::Element>()) {
                continue;
            }
            let position = to_position(p.value, *min, *max, *log).to_string();
            if input.value() != position {
                input.set_value(&position);
                let _ = input.set_attribute("aria-valuetext", &value_text(p.value, p.unit.symbol()));
            }
        }
        // Read-outs table: rebuilt only when its rows change (a model or block
        // switch); otherwise only the values' text, so a screen reader reading the
        // table keeps its place.
        let blocks = readout_blocks(&core, None, PressureUnit::Mmhg);
        let labels: Vec<(&'static str, Vec<&'static str>)> =
            blocks.iter().map(|(title, rows)| (*title, rows.iter().map(|r| r.label).collect())).collect();
        if labels != self.table_labels {
            self.build_table(&blocks)?;
            self.table_labels = labels;
        }
        for (cell, r) in self.table_cells.iter().zip(blocks.iter().flat_map(|(_, rows)| rows)) {
            let text = r.range_note().map_or_else(|| r.text(), |note| format!("{}, {note}", r.text()));
            if cell.text_content().as_deref() != Some(text.as_str()) {
                cell.set_text_content(Some(&text));
            }
        }
        // Spoken summary, at most every few seconds and only when it changed.
        if now_ms - self.last_summary_ms >= SUMMARY_EVERY_MS {
            let text = summary(&core);
            if self.summary.text_content().as_deref() != Some(text.as_str()) {
                self.summary.set_text_content(Some(&text));
                self.last_summary_ms = now_ms;
            }
        }
        Ok(())
    }
}

fn value_text(value: f64, unit: &str) -> String {
    let v = crate::app::state::readouts::fmt(Some(value));
    if unit.is_empty() { v } else { format!("{v} {unit}") }
}

/// "Beat 212: SV 71 ml, EF 59 %, BP 124/81 mmHg" (or what the model has).
pub fn summary(core: &crate::app::Core) -> String {
    let Some(beat) = core.sim.last_beat() else { return "No complete beat yet.".into() };
    let m = core.metrics();
    let get = |k: &str| m.get(k).copied().flatten();
    let f = |v: Option<f64>| crate::app::state::readouts::fmt(v);
    let mut parts = Vec::new();
    if let Some(sv) = get("sv_ml") {
        parts.push(format!("SV {} ml", f(Some(sv))));
    }
    if let Some(ef) = get("ef") {
        parts.push(format!("EF {} %", f(Some(ef * 100.0))));
    }
    if let (Some(s), Some(d)) = (get("sbp_mmhg"), get("dbp_mmhg")) {
        parts.push(format!("BP {}/{} mmHg", f(Some(s)).replace(' ', ""), f(Some(d))));
    }
    if parts.is_empty() {
        parts.push(format!("{} model", core.model));
    }
    format!("Beat {}: {}", beat.index, parts.join(", "))
}

/// Builds the mirror next to the canvas and refreshes it every [`REFRESH_MS`].
pub fn install(core: SharedCore) -> Result<(), JsValue> {
    let window = web_sys::window().ok_or("no window")?;
    let document = window.document().ok_or("no document")?;
    let body = document.body().ok_or("no body")?;
    let root = el(&document, "section")?;
    root.set_id("haemolab_a11y");
    root.set_class_name("haemolab-mirror");
    root.set_attribute("aria-label", "HaemoLab controls and read-outs")?;
    let heading = el(&document, "h2")?;
    heading.set_text_content(Some("HaemoLab (screen-reader controls)"));
    let controls = el(&document, "div")?;
    let table = el(&document, "table")?;
    let summary = el(&document, "p")?;
    summary.set_id("haemolab_summary");
    summary.set_attribute("aria-live", "polite")?;
    summary.set_attribute("role", "status")?;
    for child in [&heading, &controls, &table, &summary] {
        root.append_child(child)?;
    }
    body.append_child(&root)?;
    let mirror = Rc::new(RefCell::new(Mirror {
        core,
        document,
        built_for: Default::default(),
        controls,
        table,
        table_labels: Vec::new(),
        table_cells: Vec::new(),
        summary,
        last_summary_ms: f64::NEG_INFINITY,
        ranges: Vec::new(),
    }));
    let tick = {
        let mirror = mirror.clone();
        move || {
            let now = crate::app::state::clock::now_ms();
            if let Ok(mut m) = mirror.try_borrow_mut()
                && let Err(e) = m.refresh(now)
            {
                log::warn!("screen-reader mirror: {e:?}");
            }
        }
    };
    tick();
    let closure = Closure::<dyn FnMut()>::new(tick);
    window.set_interval_with_callback_and_timeout_and_arguments_0(closure.as_ref().unchecked_ref(), REFRESH_MS)?;
    closure.forget();
    Ok(())
}
