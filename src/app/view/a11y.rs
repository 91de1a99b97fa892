//! Keyboard-only use. egui brings most of it: Tab / Shift+Tab move the focus
//! through every control in the order they are drawn (toolbar, sliders,
//! read-outs panel), Enter and Space press a focused button, arrows move a
//! focused slider, Escape closes an open menu. This module fills the gaps:
//!
//! - a focus ring that is visible on both themes ([`paint_focus_ring`]; egui
//!   only shades a focused widget a little);
//! - sliders stepping by their own step, ×10 with Shift ([`keyboard_value`];
//!   egui moves a slider by one point of its rail per press);
//! - shortcuts that yield to the focused widget (Space presses the focused
//!   button, not play/pause; arrows move the focused slider) and Escape that
//!   closes the help panel and the comparison ([`crate::app::HaemoApp::handle_shortcuts`]).

use egui::{Color32, Key, Response, Ui};

/// Steps across a slider's whole range (one arrow press is one step).
pub const SLIDER_STEPS: f64 = 100.0;
/// Steps one Shift+arrow press moves.
pub const SHIFT_FACTOR: f64 = 10.0;

/// What the keyboard does besides the shortcuts (listed in Help).
pub const NAVIGATION: &[(&str, &str)] = &[
    ("Tab / Shift+Tab", "next / previous control"),
    ("Left / Right", "move the focused slider one step"),
    ("Shift+Left / Right", "ten steps"),
    ("Enter, Space", "press the focused button"),
    ("Esc", "close the menu, help or comparison"),
];

/// The focus ring's colour: dark blue on the light theme, amber on the dark
/// one (contrast ≥ 3:1 against the panels and the widgets' own fills).
pub fn focus_color(dark: bool) -> Color32 {
    if dark { Color32::from_rgb(0xff, 0xc8, 0x3d) } else { Color32::from_rgb(0x00, 0x3d, 0xa5) }
}

/// Draws a 2-point ring around the widget that has keyboard focus (after the
/// frame's widgets, above them).
pub fn paint_focus_ring(ctx: &egui::Context) {
    let Some(id) = ctx.memory(|m| m.focused()) else { return };
    let Some(response) = ctx.read_response(id) else { return };
    let painter = ctx.layer_painter(egui::LayerId::new(egui::Order::Foreground, egui::Id::unique("focus_ring")));
    let color = focus_color(ctx.global_style().visuals.dark_mode);
    painter.rect_stroke(
        response.rect.expand(2.0),
        egui::CornerRadius::same(3),
        egui::Stroke::new(2.0, color),
        egui::StrokeKind::Outside,
    );
}

/// A slider's value one keyboard step (`steps`, signed) from `value`: on a
/// linear slider a step is the largest 1-2-5 number not above 1/100 of the
/// range, on a logarithmic one a factor of (max/min)^(1/100); the result
/// stays within [min, max].
pub fn step_value(value: f64, min: f64, max: f64, log: bool, steps: f64) -> f64 {
    if !(value.is_finite() && min.is_finite() && max.is_finite()) || max <= min {
        return value;
    }
    let stepped = if log && min > 0.0 {
        let factor = (max / min).powf(1.0 / SLIDER_STEPS);
        value.max(min) * factor.powf(steps)
    } else {
        let step = nice_step((max - min) / SLIDER_STEPS);
        // On the step grid, so repeated presses give round numbers.
        ((value / step).round() + steps) * step
    };
    stepped.clamp(min, max)
}

/// The largest of 1, 2, 5 × 10ⁿ not above `x` (> 0).
pub fn nice_step(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * p).find(|s| *s <= x * (1.0 + 1e-9)).unwrap_or(p)
}

/// The value the arrow keys asked for this frame if `slider` has focus
/// (`None` if none was pressed): Right/Up one step up, Left/Down one step
/// down, ×[`SHIFT_FACTOR`] with Shift ([`step_value`]).
pub fn keyboard_value(ui: &Ui, slider: &Response, current: f64, range: (f64, f64), log: bool) -> Option<f64> {
    if !slider.has_focus() {
        return None;
    }
    let (steps, shift) = ui.input(|i| {
        let up = i.num_presses(Key::ArrowRight) + i.num_presses(Key::ArrowUp);
        let down = i.num_presses(Key::ArrowLeft) + i.num_presses(Key::ArrowDown);
        (up as f64 - down as f64, i.modifiers.shift)
    });
    if steps == 0.0 {
        return None;
    }
    let steps = if shift { steps * SHIFT_FACTOR } else { steps };
    Some(step_value(current, range.0, range.1, log, steps))
}

/// Keys the focused widget uses itself: they are no shortcut while a widget has focus.
pub fn widget_key(key: Key) -> bool {
    matches!(key, Key::Space | Key::Enter | Key::ArrowLeft | Key::ArrowRight | Key::ArrowUp | Key::ArrowDown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_round_on_linear_sliders_and_equal_ratios_on_log_ones() {
        // Heart rate 20–250 bpm: 2 bpm a press, 20 with Shift.
        assert_eq!(step_value(72.0, 20.0, 250.0, false, 1.0), 74.0);
        assert_eq!(step_value(72.0, 20.0, 250.0, false, -10.0), 52.0);
        assert_eq!(step_value(249.0, 20.0, 250.0, false, 10.0), 250.0, "clamped");
        let v = step_value(1.0, 0.1, 10.0, true, 1.0);
        assert!((v - 100f64.powf(0.01)).abs() < 1e-12, "{v}");
        let back = step_value(v, 0.1, 10.0, true, -1.0);
        assert!((back - 1.0).abs() < 1e-12, "{back}");
        assert_eq!(nice_step(2.3), 2.0);
        assert_eq!(nice_step(0.07), 0.05);
        assert_eq!(nice_step(1.0), 1.0);
        assert!(step_value(f64::NAN, 0.0, 1.0, false, 1.0).is_nan());
    }

    #[test]
    fn focus_ring_contrasts_with_both_themes_panels() {
        // WCAG 1.4.11: a focus indicator needs 3:1 against what is next to it.
        let luminance = |c: Color32| {
            let lin = |v: u8| {
                let s = f64::from(v) / 255.0;
                if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
            };
            0.2126 * lin(c.r()) + 0.7152 * lin(c.g()) + 0.0722 * lin(c.b())
        };
        let ratio = |a: Color32, b: Color32| {
            let (x, y) = (luminance(a), luminance(b));
            (x.max(y) + 0.05) / (x.min(y) + 0.05)
        };
        for dark in [false, true] {
            let v = if dark { egui::Visuals::dark() } else { egui::Visuals::light() };
            for bg in [v.panel_fill, v.window_fill, v.widgets.inactive.weak_bg_fill, v.widgets.active.weak_bg_fill] {
                let r = ratio(focus_color(dark), bg);
                assert!(r >= 3.0, "dark {dark}: focus ring {r:.2}:1 against {bg:?}");
            }
        }
    }
}
