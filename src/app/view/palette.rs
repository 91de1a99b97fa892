//! Colour checks: what a person with deuteranopia or protanopia sees
//! (Machado, Oliveira & Fernandes 2009, severity 1, on linear RGB), how far
//! apart two colours look (CIEDE2000 on CIELAB, D65), and the WCAG 2 contrast
//! ratio of text. The tests below hold every colour pair the plots use to tell
//! curves apart, and the status texts, to these.
//!
//! Thresholds: ΔE00 ≥ [`MIN_DELTA_E`] between any two curve colours of one
//! plot, for normal vision and both dichromacies. A ΔE00 of about 1 is just
//! noticeable between large patches side by side; thin lines need several
//! times more (Stone, Szafir & Setlur 2014, "An engineering model for colour
//! difference as a function of size"; Szafir 2018), so 10 is "told apart at a
//! glance" for 2–2.5-point lines. Text: [`MIN_TEXT_CONTRAST`] (WCAG 1.4.3, AA).

use egui::Color32;

/// Okabe & Ito's colour-blind-safe colours, each named once: the plots'
/// [`COLORS`] and the trend's effector colours take them from here.
pub const VERMILLION: Color32 = Color32::from_rgb(0xd5, 0x5e, 0x00);
/// Okabe–Ito blue.
pub const BLUE: Color32 = Color32::from_rgb(0x00, 0x72, 0xb2);
/// Okabe–Ito bluish green.
pub const BLUISH_GREEN: Color32 = Color32::from_rgb(0x00, 0x9e, 0x73);
/// Okabe–Ito reddish purple.
pub const REDDISH_PURPLE: Color32 = Color32::from_rgb(0xcc, 0x79, 0xa7);
/// Okabe–Ito orange.
pub const ORANGE: Color32 = Color32::from_rgb(0xe6, 0x9f, 0x00);
/// Okabe–Ito sky blue.
pub const SKY_BLUE: Color32 = Color32::from_rgb(0x56, 0xb4, 0xe9);

/// Smallest CIEDE2000 difference between two curve colours of one plot.
pub const MIN_DELTA_E: f64 = 10.0;
/// Smallest contrast ratio of text against its background (WCAG AA).
pub const MIN_TEXT_CONTRAST: f64 = 4.5;

/// A colour vision to simulate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Vision {
    /// Trichromat (no change).
    Normal,
    /// No L cones.
    Protanopia,
    /// No M cones.
    Deuteranopia,
}

impl Vision {
    /// Every vision the tests check.
    pub const ALL: [Vision; 3] = [Vision::Normal, Vision::Protanopia, Vision::Deuteranopia];

    /// Machado et al. (2009) severity-1.0 matrix on linear RGB.
    fn matrix(self) -> [[f64; 3]; 3] {
        match self {
            Vision::Normal => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            Vision::Protanopia => {
                [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216], [-0.003882, -0.048116, 1.051998]]
            }
            Vision::Deuteranopia => {
                [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.011820, 0.042940, 0.968881]]
            }
        }
    }
}

/// sRGB channel (0–255) → linear light (0–1).
pub fn linear(v: u8) -> f64 {
    let s = f64::from(v) / 255.0;
    if s <= 0.04045 { s / 12.92 } else { ((s + 0.055) / 1.055).powf(2.4) }
}

/// Linear RGB of `c` as seen with `vision` (clipped to the gamut).
pub fn simulate(c: Color32, vision: Vision) -> [f64; 3] {
    let rgb = [linear(c.r()), linear(c.g()), linear(c.b())];
    let m = vision.matrix();
    let row = |i: usize| (m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2]).clamp(0.0, 1.0);
    [row(0), row(1), row(2)]
}

/// CIELAB (D65) of a linear RGB colour.
pub fn lab(rgb: [f64; 3]) -> [f64; 3] {
    let [r, g, b] = rgb;
    let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    let f = |t: f64| if t > 216.0 / 24389.0 { t.cbrt() } else { (24389.0 / 27.0 * t + 16.0) / 116.0 };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIEDE2000 colour difference of two CIELAB colours (Sharma, Wu & Dalal 2005).
pub fn delta_e2000(a: [f64; 3], b: [f64; 3]) -> f64 {
    let ([l1, a1, b1], [l2, a2, b2]) = (a, b);
    let c_bar = (a1.hypot(b1) + a2.hypot(b2)) / 2.0;
    let g = 0.5 * (1.0 - (c_bar.powi(7) / (c_bar.powi(7) + 25f64.powi(7))).sqrt());
    let (a1p, a2p) = ((1.0 + g) * a1, (1.0 + g) * a2);
    let (c1p, c2p) = (a1p.hypot(b1), a2p.hypot(b2));
    let hue = |b: f64, a: f64| if a == 0.0 && b == 0.0 { 0.0 } else { b.atan2(a).to_degrees().rem_euclid(360.0) };
    let (h1, h2) = (hue(b1, a1p), hue(b2, a2p));
    let dl = l2 - l1;
    let dc = c2p - c1p;
    let dh = if c1p * c2p == 0.0 {
        0.0
    } else if (h2 - h1).abs() <= 180.0 {
        h2 - h1
    } else if h2 - h1 > 180.0 {
        h2 - h1 - 360.0
    } else {
        h2 - h1 + 360.0
    };
    let dh_big = 2.0 * (c1p * c2p).sqrt() * (dh / 2.0).to_radians().sin();
    let l_bar = (l1 + l2) / 2.0;
    let cp_bar = (c1p + c2p) / 2.0;
    let h_bar = if c1p * c2p == 0.0 {
        h1 + h2
    } else if (h1 - h2).abs() <= 180.0 {
        (h1 + h2) / 2.0
    } else if h1 + h2 < 360.0 {
        (h1 + h2 + 360.0) / 2.0
    } else {
        (h1 + h2 - 360.0) / 2.0
    };
    let cos = |deg: f64| deg.to_radians().cos();
    let t = 1.0 - 0.17 * cos(h_bar - 30.0) + 0.24 * cos(2.0 * h_bar) + 0.32 * cos(3.0 * h_bar + 6.0)
        - 0.20 * cos(4.0 * h_bar - 63.0);
    let d_theta = 30.0 * (-((h_bar - 275.0) / 25.0).powi(2)).exp();
    let rc = 2.0 * (cp_bar.powi(7) / (cp_bar.powi(7) + 25f64.powi(7))).sqrt();
    let sl = 1.0 + 0.015 * (l_bar - 50.0).powi(2) / (20.0 + (l_bar - 50.0).powi(2)).sqrt();
    let sc = 1.0 + 0.045 * cp_bar;
    let sh = 1.0 + 0.015 * cp_bar * t;
    let rt = -(2.0 * d_theta).to_radians().sin() * rc;
    ((dl / sl).powi(2) + (dc / sc).powi(2) + (dh_big / sh).powi(2) + rt * (dc / sc) * (dh_big / sh)).sqrt()
}

/// ΔE00 between two colours as seen with `vision`.
pub fn difference(a: Color32, b: Color32, vision: Vision) -> f64 {
    delta_e2000(lab(simulate(a, vision)), lab(simulate(b, vision)))
}

/// WCAG 2 relative luminance.
pub fn luminance(c: Color32) -> f64 {
    0.2126 * linear(c.r()) + 0.7152 * linear(c.g()) + 0.0722 * linear(c.b())
}

/// WCAG 2 contrast ratio (1–21).
pub fn contrast(a: Color32, b: Color32) -> f64 {
    let (x, y) = (luminance(a), luminance(b));
    (x.max(y) + 0.05) / (x.min(y) + 0.05)
}

/// "Steady state reached" (green), readable on the theme's panels.
pub fn ok_text(dark: bool) -> Color32 {
    if dark { Color32::from_rgb(0x4c, 0xc2, 0x6e) } else { Color32::from_rgb(0x1d, 0x7a, 0x38) }
}

/// "Settling …" (amber), readable on the theme's panels.
pub fn warn_text(dark: bool) -> Color32 {
    if dark { Color32::from_rgb(0xe8, 0xa8, 0x30) } else { Color32::from_rgb(0x8a, 0x5a, 0x00) }
}

/// An error message (red), readable on the theme's panels.
pub fn error_text(dark: bool) -> Color32 {
    if dark { Color32::from_rgb(0xff, 0x70, 0x70) } else { Color32::from_rgb(0xc0, 0x1c, 0x1c) }
}

/// egui's visuals with the few colours that miss 4.5:1 fixed (the light
/// theme's link blue); applied to both themes by `HaemoApp::apply_style`.
pub fn accessible_visuals(v: &mut egui::Visuals) {
    if v.dark_mode {
        v.weak_text_color = Some(Color32::from_gray(0xa0));
    } else {
        v.hyperlink_color = Color32::from_rgb(0x00, 0x4f, 0xb0);
        v.weak_text_color = Some(Color32::from_gray(0x5f));
    }
}

/// `fg` (premultiplied alpha, as egui's colours are) drawn over an opaque `bg`.
pub fn over(fg: Color32, bg: Color32) -> Color32 {
    let a = f32::from(fg.a()) / 255.0;
    let mix = |f: u8, b: u8| (f32::from(f) + f32::from(b) * (1.0 - a)).round().min(255.0) as u8;
    Color32::from_rgb(mix(fg.r(), bg.r()), mix(fg.g(), bg.g()), mix(fg.b(), bg.b()))
}

/// The baseline's grey (dark enough to stay apart from every curve colour for
/// deuteranopes and protanopes: `palette` tests).
pub const BASELINE_GREY: Color32 = Color32::from_gray(110);
/// Curve colours: Okabe & Ito's colour-blind-safe palette (vermillion, blue,
/// bluish green, reddish purple, orange) and a dark brown; every pair stays
/// ΔE00 ≥ 10 apart for deuteranopia and protanopia (`palette` tests).
pub const COLORS: [Color32; 6] =
    [VERMILLION, BLUE, BLUISH_GREEN, REDDISH_PURPLE, ORANGE, Color32::from_rgb(0x6b, 0x3e, 0x26)];
/// Colour of loop `i` of `n` of an occlusion: from violet (first, full
/// preload) to teal (last, most reduced).
pub fn ramp_color(i: usize, n: usize) -> Color32 {
    let t = if n > 1 { i as f32 / (n - 1) as f32 } else { 0.0 };
    let (a, b): ([u8; 3], [u8; 3]) = ([0x7b, 0x3f, 0xb0], [0x12, 0xa4, 0x9c]);
    let mix = |k: usize| (f32::from(a[k]) + (f32::from(b[k]) - f32::from(a[k])) * t).round() as u8;
    Color32::from_rgb(mix(0), mix(1), mix(2))
}

/// Heart rate's colour (the read-outs' quantities, strong).
pub const HR_COLOR: Color32 = Color32::from_rgb(0xd6, 0x27, 0x28);
/// MAP's colour.
pub const MAP_COLOR: Color32 = Color32::from_rgb(0x1f, 0x4e, 0xb4);
/// Stroke volume colour (Okabe–Ito bluish green, darkened for a projector).
pub const SV_COLOR: Color32 = Color32::from_rgb(0x00, 0x80, 0x5e);
/// The tilt marker's colour.
pub const TILT_COLOR: Color32 = Color32::from_rgb(0x80, 0x80, 0x80);
/// Effector colours: Okabe–Ito, without its yellow (invisible on a projected white).
pub const EFFECTOR_COLORS: [Color32; 7] =
    [ORANGE, SKY_BLUE, BLUISH_GREEN, BLUE, VERMILLION, REDDISH_PURPLE, Color32::from_rgb(0x70, 0x70, 0x70)];
/// Colour of side A (violet: blue means the right ventricle everywhere else;
/// distinguishable from B's orange in every common colour-vision deficiency).
pub const COLOR_A: Color32 = Color32::from_rgb(0x7b, 0x3f, 0xb0);
/// Colour of side B (orange).
pub const COLOR_B: Color32 = Color32::from_rgb(0xe8, 0x6a, 0x00);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_e2000_matches_sharmas_test_data() {
        // Sharma, Wu & Dalal (2005), table 1: pairs 1, 7, 17 and 25.
        let cases = [
            ([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485], 2.0425),
            ([50.0, 0.0, 0.0], [50.0, -1.0, 2.0], 2.3669),
            ([50.0, 2.5, 0.0], [73.0, 25.0, -18.0], 27.1492),
            ([60.2574, -34.0099, 36.2677], [60.4626, -34.1751, 39.4387], 1.2644),
        ];
        for (a, b, want) in cases {
            let d = delta_e2000(a, b);
            assert!((d - want).abs() < 1e-4, "{a:?} {b:?}: {d} want {want}");
        }
        // Simulation: a dichromat cannot tell the classic confusion pair apart.
        let red = Color32::from_rgb(0xd6, 0x27, 0x28);
        let green = Color32::from_rgb(0x2c, 0xa0, 0x2c);
        assert!(difference(red, green, Vision::Normal) > 40.0);
        assert!(difference(red, green, Vision::Deuteranopia) < 10.0, "tab10's red and green merge");
        // WCAG: black on white is 21:1, #767676 on white 4.54:1.
        assert!((contrast(Color32::BLACK, Color32::WHITE) - 21.0).abs() < 1e-9);
        assert!((contrast(Color32::from_gray(0x76), Color32::WHITE) - 4.54).abs() < 0.01);
    }

    /// Every pair of `colors` is at least [`MIN_DELTA_E`] apart for every vision.
    fn assert_distinct(what: &str, colors: &[(&str, Color32)]) {
        let mut worst = (f64::INFINITY, String::new());
        for (i, (na, a)) in colors.iter().enumerate() {
            for (nb, b) in &colors[i + 1..] {
                for v in Vision::ALL {
                    let d = difference(*a, *b, v);
                    if d < worst.0 {
                        worst = (d, format!("{na} vs {nb} ({v:?})"));
                    }
                }
            }
        }
        assert!(worst.0 >= MIN_DELTA_E, "{what}: {} only ΔE00 {:.1}", worst.1, worst.0);
    }

    #[test]
    fn curve_colours_stay_apart_for_deuteranopia_and_protanopia() {
        // Wiggers plots: any of the compartment colours may share a plot (LV,
        // RV, arteries, atria, septum, pericardium), and the baseline's grey.
        let names = ["LV", "RV", "artery", "atrium", "septum", "pericardium"];
        let mut wiggers: Vec<(&str, Color32)> = names.iter().copied().zip(COLORS).collect();
        wiggers.push(("baseline", BASELINE_GREY));
        assert_distinct("Wiggers", &wiggers);
        // PV plot: each loop with the ESPVR, the EDPVR and the baseline.
        for (k, loop_color) in COLORS.iter().take(2).enumerate() {
            let pv = [("loop", *loop_color), ("ESPVR", COLORS[4]), ("EDPVR", COLORS[2]), ("baseline", BASELINE_GREY)];
            assert_distinct(&format!("PV plot {k}"), &pv);
        }
        // Occlusion loops: the ramp's ends, with the LV loop.
        assert_distinct("occlusion", &[("first", ramp_color(0, 2)), ("last", ramp_color(1, 2)), ("LV", COLORS[0])]);
        // Trend strip: HR with MAP and SV (one key); the effectors among themselves.
        assert_distinct("trend HR/MAP/SV", &[("HR", HR_COLOR), ("MAP", MAP_COLOR), ("SV", SV_COLOR)]);
        let effectors: Vec<(&str, Color32)> = EFFECTOR_COLORS.iter().map(|c| ("effector", *c)).collect();
        assert_distinct("trend effectors", &effectors);
        // Compare: A with B.
        assert_distinct("compare", &[("A", COLOR_A), ("B", COLOR_B)]);
    }

    #[test]
    fn text_contrast_is_at_least_4_5_to_1_in_both_themes() {
        let mut failures = Vec::new();
        for dark in [false, true] {
            let mut v = if dark { egui::Visuals::dark() } else { egui::Visuals::light() };
            accessible_visuals(&mut v);
            // The grid's stripes are translucent over the panel.
            let stripe = over(v.faint_bg_color, v.panel_fill);
            let backgrounds = [("panel", v.panel_fill), ("window", v.window_fill), ("stripe", stripe)];
            let texts = [
                ("text", v.text_color()),
                ("strong", v.strong_text_color()),
                ("weak (Δ)", v.weak_text_color()),
                ("steady", ok_text(dark)),
                ("settling", warn_text(dark)),
                ("error", error_text(dark)),
                ("widget", v.widgets.inactive.fg_stroke.color),
                ("link", v.hyperlink_color),
            ];
            for (bn, bg) in backgrounds {
                for (tn, fg) in texts {
                    let r = contrast(over(fg, bg), bg);
                    if r < MIN_TEXT_CONTRAST {
                        failures.push(format!("dark {dark}: {tn} {fg:?} on {bn} {bg:?} is {r:.2}:1"));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "{failures:#?}");
    }
}
