//! Embed mode and keyboard-only use, driven through egui_kittest (no
//! rendering): what an embedded view draws, the embed code, and a walk of the
//! focus order with Tab, sliders stepped with the arrows, buttons pressed with
//! Enter / Space, Escape closing the help.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use egui::accesskit::Role;
use egui::{Key, Modifiers};
use egui_kittest::Harness;
use egui_kittest::kittest::{By, NodeT, Queryable};
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::embed::{self, Plots, View};
use haemolab::app::state::share::{Link, parse_link};

mod common;
use common::{app, frame_harness};

/// A harness running a frame as eframe does: shortcuts (`logic`), drawing, then the commands.
fn keyboard_harness(app: HaemoApp, size: [f32; 2]) -> Harness<'static, HaemoApp> {
    common::builder().with_size(size).build_ui_state(
        |ui, app: &mut HaemoApp| {
            let ctx = ui.ctx().clone();
            app.handle_shortcuts(&ctx);
            app.draw(ui);
            app.apply_queued(Some(&ctx));
        },
        app,
    )
}

fn drawn() -> serde_json::Value {
    serde_json::from_str(&embed::last_drawn()).unwrap()
}

#[test]
fn an_embedded_link_draws_only_its_view() {
    let mut app = common::app("three");
    app.load_link("#m=six&s=aortic-stenosis&embed=1&plots=pv&controls=heart_rate,lv.ees&readouts=1");
    assert_eq!(app.core.borrow().model, "six");
    assert_eq!(app.core.borrow().scenario, "aortic-stenosis");
    assert!(app.view.embed && app.view.plots == Plots::Pv);
    let mut harness = frame_harness(app, [900.0, 600.0]);
    harness.run_steps(3);
    // Chrome-less: no toolbar, the link to the full app instead.
    assert!(harness.query_by_label("open in HaemoLab").is_some());
    assert!(harness.query_by_label("Share / export").is_none(), "no toolbar in embed mode");
    assert_eq!(harness.query_all_by_role(Role::Slider).count(), 2, "the two sliders named");
    let d = drawn();
    assert_eq!(d["panels"], serde_json::json!(["controls", "readouts", "pv"]), "{d}");
    assert_eq!(d["controls"], serde_json::json!(["heart_rate", "lv.ees"]), "{d}");
    assert!(harness.state().layout.wiggers_heights.is_empty(), "no Wiggers diagram");

    // Wiggers only, no sliders or read-outs: the embedded defaults.
    let mut app = common::app("three");
    app.load_link("#m=ursino&embed=1&plots=wiggers&theme=dark&paused=1&speed=2");
    assert!(app.settings.dark && !app.settings.playing && app.settings.speed == 2.0);
    let mut harness = frame_harness(app, [900.0, 600.0]);
    harness.run_steps(3);
    assert_eq!(harness.query_all_by_role(Role::Slider).count(), 0);
    assert_eq!(drawn()["panels"], serde_json::json!(["wiggers"]));
    assert!(!harness.state().layout.wiggers_heights.is_empty());

    // The full app is untouched by a plain link.
    let mut app = common::app("three");
    app.load_link("#m=six");
    assert!(!app.view.embed);
    let mut harness = frame_harness(app, [1400.0, 900.0]);
    harness.run_steps(2);
    assert!(harness.query_by_label("Share / export").is_some());
}

/// A node's rectangle in points.
fn rect_of(harness: &Harness<'_, HaemoApp>, label: &str) -> egui::Rect {
    let node = harness.get_by_label_contains(label);
    let b = node.accesskit_node().bounding_box().unwrap();
    let ppp = harness.ctx.pixels_per_point();
    egui::Rect::from_min_max(egui::pos2(b.x0 as f32, b.y0 as f32) / ppp, egui::pos2(b.x1 as f32, b.y1 as f32) / ppp)
}

#[test]
fn a_bad_view_key_says_why_inside_its_frame() {
    // In a slide's 600 × 400 frame: the embedded view, its message on screen.
    let mut app = common::app("three");
    app.load_link("#m=six&embed=1&plots=pie");
    let status = app.core.borrow().status.clone().unwrap();
    assert!(status.error && status.text.contains("pv, wiggers, both or trend"), "{}", status.text);
    assert!(app.view.embed, "still framed: the embedded view, not the full app");
    let mut harness = frame_harness(app, [600.0, 400.0]);
    harness.run_steps(3);
    assert!(harness.query_by_label("Share / export").is_none(), "no full app in the frame");
    let message = rect_of(&harness, "pv, wiggers, both or trend");
    let frame = harness.ctx.content_rect();
    assert!(frame.contains_rect(message), "the message {message:?} inside the frame {frame:?}");
    // Without embed=1 a bad key leaves the full app as it was.
    let mut app = common::app("three");
    app.load_link("#m=six&plots=pie");
    assert!(!app.view.embed);
    assert!(app.core.borrow().status.as_ref().is_some_and(|s| s.error));
}

#[test]
fn an_embedded_wiggers_diagram_with_read_outs_keeps_most_of_a_slide_frame() {
    for model in ["ursino", "six", "smith"] {
        let mut app = common::app("three");
        app.load_link(&format!("#m={model}&embed=1&plots=wiggers&readouts=1"));
        let mut harness = frame_harness(app, [600.0, 400.0]);
        harness.run_steps(3);
        let layout = harness.state().layout.clone();
        // The plot with its y axis (56 points wide, left of the plot's area).
        let widest = layout.plot_rects.iter().map(|r| r.width() + 56.0).fold(0.0, f32::max);
        println!(
            "{model} embedded 600 × 400 with read-outs: Wiggers plot {widest:.0} points wide, {:?} tall",
            layout.wiggers_heights
        );
        assert!(widest >= 0.6 * 600.0, "{model}: the Wiggers plot {widest} of 600 points");
        let readouts = layout.panels.iter().find(|(n, _)| *n == "readouts").unwrap().1;
        assert!(readouts.width() <= 0.4 * 600.0, "{model}: read-outs {readouts:?}");
        assert!(harness.query_by_label("BP").is_some(), "{model}: the read-outs drawn");
    }
}

#[test]
fn embed_code_reopens_the_same_scenario_and_view() {
    let mut app = common::app("six");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 90.0 });
    let view = View { plots: Plots::Pv, readouts: true, ..View::embedded() };
    app.apply(None, Command::CopyEmbedCode(view.clone()));
    let snippet = app.embed_choice.snippet.clone();
    assert!(snippet.starts_with("<iframe src=\"") && snippet.ends_with("</iframe>"), "{snippet}");
    assert!(snippet.contains("title=\"HaemoLab: six model, aortic-stenosis scenario\""), "{snippet}");
    let src = snippet.split("src=\"").nth(1).unwrap().split('"').next().unwrap().replace("&amp;", "&");
    let Ok(Some(Link::Named(link))) = parse_link(&src) else { panic!("{src}") };
    assert_eq!((link.model.as_str(), link.scenario.as_str()), ("six", "aortic-stenosis"));
    assert_eq!(link.params, vec![("heart_rate".to_string(), 90.0)]);
    assert_eq!(embed::parse_view(&src), Ok(Some(view)));
}

/// (role, label) of the focused widget.
fn focused(harness: &Harness<'_, HaemoApp>) -> Option<(Role, String)> {
    let node = harness.query(By::new().predicate(|n| n.is_focused()))?;
    let n = node.accesskit_node();
    Some((n.role(), n.label().unwrap_or_default()))
}

/// Presses Tab until the focus comes back to where it started; the focus order.
fn focus_order(harness: &mut Harness<'_, HaemoApp>) -> Vec<(Role, String)> {
    let mut order = Vec::new();
    for _ in 0..400 {
        harness.key_press(Key::Tab);
        harness.run_steps(2);
        let Some(f) = focused(harness) else { continue };
        if order.first() == Some(&f) {
            break;
        }
        order.push(f);
    }
    order
}

#[test]
fn tab_walks_every_control_in_reading_order() {
    let mut harness = keyboard_harness(app("three"), [1400.0, 1400.0]);
    harness.run_steps(2);
    let sliders = harness.query_all_by_role(Role::Slider).count();
    let order = focus_order(&mut harness);
    let labels: Vec<&str> = order.iter().map(|(_, l)| l.as_str()).collect();
    let at =
        |label: &str| labels.iter().position(|l| l.contains(label)).unwrap_or_else(|| panic!("{label}: {labels:?}"));
    // The toolbar left to right, then the sliders, then the read-outs panel.
    let toolbar = [
        "model",
        "scenario",
        "Reset",
        "Pause",
        "Step beat",
        "Steady state",
        "speed",
        "Baseline",
        "Share / export",
        "View",
        "Help",
    ];
    let positions: Vec<usize> = toolbar.iter().map(|l| at(l)).collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "toolbar order {positions:?} in {labels:?}");
    let first_slider = order.iter().position(|(r, l)| *r == Role::Slider && !l.contains("speed")).unwrap();
    assert!(first_slider > at("Help"), "sliders after the toolbar: {labels:?}");
    let last_slider = order.iter().rposition(|(r, _)| *r == Role::Slider).unwrap();
    assert!(at("Vena cava occlusion") > last_slider, "the read-outs panel after the sliders: {labels:?}");
    // A slider's number field is named as its slider (not by its tooltip).
    assert!(labels.iter().filter(|l| l.contains("Heart rate")).count() == 2, "{labels:?}");
    assert!(!labels.iter().any(|l| l.contains("type a value")), "{labels:?}");
    // Every slider is reached.
    let reached = order.iter().filter(|(r, _)| *r == Role::Slider).count();
    assert_eq!(reached, sliders, "sliders reached by Tab: {labels:?}");
    // Shift+Tab goes back.
    let before = focused(&harness);
    harness.key_press(Key::Tab);
    harness.run_steps(2);
    harness.key_press_modifiers(Modifiers::SHIFT, Key::Tab);
    harness.run_steps(2);
    assert_eq!(focused(&harness), before);
}

fn heart_rate(harness: &Harness<'_, HaemoApp>) -> f64 {
    harness.state().core.borrow().sim.network().heart_rate_bpm()
}

/// Tabs until the focused widget's label contains `label` (role `role`).
fn focus_on(harness: &mut Harness<'_, HaemoApp>, role: Role, label: &str) {
    for _ in 0..400 {
        harness.key_press(Key::Tab);
        harness.run_steps(2);
        if focused(harness).is_some_and(|(r, l)| r == role && l.contains(label)) {
            return;
        }
    }
    panic!("Tab never reached {role:?} {label}");
}

#[test]
fn arrows_step_a_focused_slider_and_buttons_press_with_enter_and_space() {
    let mut harness = keyboard_harness(app("three"), [1400.0, 1400.0]);
    harness.run_steps(2);
    let hr0 = heart_rate(&harness);
    focus_on(&mut harness, Role::Slider, "Heart rate");
    let playing = harness.state().settings.playing;
    let beats = harness.state().core.borrow().sim.state().time;
    harness.key_press(Key::ArrowRight);
    harness.run_steps(2);
    // Heart rate 20–250 bpm: a step of 2 bpm (on the grid of 2).
    let hr1 = heart_rate(&harness);
    assert_eq!(hr1, ((hr0 / 2.0).round() + 1.0) * 2.0, "one step from {hr0}");
    harness.key_press_modifiers(Modifiers::SHIFT, Key::ArrowRight);
    harness.run_steps(2);
    assert_eq!(heart_rate(&harness), hr1 + 20.0, "Shift: ten steps");
    harness.key_press(Key::ArrowLeft);
    harness.run_steps(2);
    assert_eq!(heart_rate(&harness), hr1 + 18.0);
    // The arrow moved the slider, not the "step one beat" shortcut.
    assert_eq!(harness.state().settings.playing, playing);
    assert_eq!(harness.state().core.borrow().sim.state().time, beats, "no beat stepped");

    // Space and Enter press the focused Pause button once each (not also play/pause).
    focus_on(&mut harness, Role::Button, "Pause");
    assert!(harness.state().settings.playing);
    harness.key_press(Key::Space);
    harness.run_steps(2);
    assert!(!harness.state().settings.playing, "Space pressed Pause once");
    harness.key_press(Key::Enter);
    harness.run_steps(2);
    assert!(harness.state().settings.playing, "Enter pressed Play");
    // Letter shortcuts still work while a button has focus.
    harness.key_press(Key::H);
    harness.run_steps(2);
    assert!(harness.state().settings.show_help, "H with a focused button");
}

#[test]
fn shortcuts_still_work_and_escape_closes_the_help() {
    let mut harness = keyboard_harness(app("three"), [1400.0, 1400.0]);
    harness.run_steps(2);
    harness.key_press(Key::Space);
    harness.run_steps(2);
    assert!(!harness.state().settings.playing, "Space with nothing focused: pause");
    harness.key_press(Key::H);
    harness.run_steps(2);
    assert!(harness.state().settings.show_help);
    // Help lists the shortcuts and the keyboard navigation.
    assert!(harness.query_by_label("Tab / Shift+Tab").is_some());
    assert!(harness.query_by_label("step one beat").is_some());
    harness.key_press(Key::Escape);
    harness.run_steps(2);
    assert!(!harness.state().settings.show_help, "Esc closes the help");
}
