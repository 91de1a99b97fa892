//! Embed mode: the app in an `<iframe>` of a slide or a course page.
//!
//! A link sets the model and scenario as usual (`#m=six&s=aortic-stenosis&p=…`)
//! **and the view**, with these fragment keys:
//!
//! | key        | values                                   | embedded default |
//! |------------|------------------------------------------|------------------|
//! | `embed`    | `1` / `0`                                | —                |
//! | `plots`    | `pv`, `wiggers`, `both`, `trend`         | `both`           |
//! | `controls` | `none`, `all`, or parameter paths `heart_rate,lv.ees` | `none` |
//! | `readouts` | `1` / `0`                                | `0`              |
//! | `chrome`   | `1` / `0` (the full toolbar)             | `0`              |
//! | `theme`    | `light` / `dark`                         | light            |
//! | `zoom`     | 0.5–3 (presenter zoom)                   | 1                |
//! | `speed`    | 0.1–10                                   | 1                |
//! | `paused`   | `1` / `0`                                | `0`              |
//!
//! Embedded (`embed=1`), the app is chrome-less: the plots asked for, the
//! named sliders, the read-outs if asked, one line with the scenario's title
//! and an "open in HaemoLab" link to the full app on the same model and
//! scenario. It fills its frame (the canvas is the page), never writes the
//! user's saved settings and starts from the defaults, so a slide shows the
//! same thing on every computer. "Share / export → Embed code" writes the
//! `<iframe>` snippet of a view ([`iframe_snippet`]).

use std::cell::RefCell;
use std::fmt::Write as _;

use super::core::{CUSTOM, Core};
use super::settings::{SPEED_RANGE, clamp_speed};
use super::share::percent_decode;

/// Which plots the view shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Plots {
    /// The pressure–volume loops only.
    Pv,
    /// The Wiggers diagram only.
    Wiggers,
    /// Both (the full app's layout).
    #[default]
    Both,
    /// The reflex trend strip only (models with controllers).
    Trend,
}

impl Plots {
    /// Every choice, in menu order.
    pub const ALL: [Plots; 4] = [Plots::Pv, Plots::Wiggers, Plots::Both, Plots::Trend];

    /// The fragment value.
    pub fn key(self) -> &'static str {
        match self {
            Plots::Pv => "pv",
            Plots::Wiggers => "wiggers",
            Plots::Both => "both",
            Plots::Trend => "trend",
        }
    }

    /// Menu text.
    pub fn title(self) -> &'static str {
        match self {
            Plots::Pv => "PV loop",
            Plots::Wiggers => "Wiggers",
            Plots::Both => "both",
            Plots::Trend => "trend",
        }
    }

    /// (PV loops shown, Wiggers diagram shown).
    pub fn shows(self) -> (bool, bool) {
        match self {
            Plots::Pv => (true, false),
            Plots::Wiggers => (false, true),
            Plots::Both => (true, true),
            Plots::Trend => (false, false),
        }
    }

    fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.key() == key)
    }
}

/// Which sliders the view shows.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Controls {
    /// No sliders.
    #[default]
    None,
    /// Every slider (the full app's panel).
    All,
    /// These parameters' sliders, in this order (paths as in links: `lv.ees`).
    Named(Vec<String>),
}

/// What a link asks the app to show.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// In an `<iframe>`: chrome-less, settings neither read nor saved.
    pub embed: bool,
    /// The plots shown.
    pub plots: Plots,
    /// The sliders shown.
    pub controls: Controls,
    /// The read-outs table shown.
    pub readouts: bool,
    /// The full toolbar shown (embedded: off unless asked).
    pub chrome: bool,
    /// Theme asked for (`None`: as saved).
    pub dark: Option<bool>,
    /// Zoom asked for (`None`: presenter mode decides).
    pub zoom: Option<f32>,
    /// Speed asked for.
    pub speed: Option<f32>,
    /// Paused (`Some(true)`) or running (`Some(false)`) asked for.
    pub paused: Option<bool>,
}

impl Default for View {
    /// The full app: everything shown.
    fn default() -> Self {
        Self {
            embed: false,
            plots: Plots::Both,
            controls: Controls::All,
            readouts: true,
            chrome: true,
            dark: None,
            zoom: None,
            speed: None,
            paused: None,
        }
    }
}

/// Smallest and largest zoom a link may ask for.
pub const ZOOM_RANGE: (f32, f32) = (0.5, 3.0);

/// The keys of a view (a fragment with none of them leaves the view alone).
const VIEW_KEYS: [&str; 9] = ["embed", "plots", "controls", "readouts", "chrome", "theme", "zoom", "speed", "paused"];

impl View {
    /// An embedded view's defaults: both plots, no sliders, no read-outs, no toolbar.
    pub fn embedded() -> Self {
        Self { embed: true, controls: Controls::None, readouts: false, chrome: false, ..Self::default() }
    }

    /// Whether a parameter's slider is shown (`None` for the full panel).
    pub fn named_controls(&self) -> Option<&[String]> {
        match &self.controls {
            Controls::Named(list) => Some(list),
            _ => None,
        }
    }
}

fn flag(key: &str, value: &str) -> Result<bool, String> {
    match value {
        "1" | "true" | "on" | "yes" => Ok(true),
        "0" | "false" | "off" | "no" => Ok(false),
        _ => Err(format!("the link's {key}={value} should be 1 or 0")),
    }
}

fn number(key: &str, value: &str, range: (f32, f32)) -> Result<f32, String> {
    match value.parse::<f32>() {
        Ok(v) if v.is_finite() && (range.0..=range.1).contains(&v) => Ok(v),
        _ => Err(format!("the link's {key}={value} should be a number from {} to {}", range.0, range.1)),
    }
}

/// Reads the view keys of a link or fragment: `Ok(None)` when it has none
/// (the view stays as it is), else the view (embedded defaults if `embed=1`,
/// the full app's otherwise) with the keys applied. Unknown values are an
/// error in plain words; parameter names are checked later, against the model.
pub fn parse_view(text: &str) -> Result<Option<View>, String> {
    let pairs: Vec<(&str, String)> = super::share::fragment_parts(text)
        .filter_map(|part| part.split_once('='))
        .filter(|(k, _)| VIEW_KEYS.contains(k))
        .map(|(k, v)| (k, percent_decode(v)))
        .collect();
    if pairs.is_empty() {
        return Ok(None);
    }
    let embed = match pairs.iter().find(|(k, _)| *k == "embed") {
        Some((k, v)) => flag(k, v)?,
        None => false,
    };
    let mut view = if embed { View::embedded() } else { View::default() };
    for (key, value) in &pairs {
        let value = value.as_str();
        match *key {
            "plots" => {
                view.plots = Plots::from_key(value)
                    .ok_or_else(|| format!("the link's plots={value} should be pv, wiggers, both or trend"))?;
            }
            "controls" => {
                view.controls = match value {
                    "none" | "" => Controls::None,
                    "all" => Controls::All,
                    list => Controls::Named(list.split(',').filter(|n| !n.is_empty()).map(str::to_string).collect()),
                }
            }
            "readouts" => view.readouts = flag(key, value)?,
            "chrome" => view.chrome = flag(key, value)?,
            "theme" => {
                view.dark = Some(match value {
                    "dark" => true,
                    "light" => false,
                    _ => return Err(format!("the link's theme={value} should be light or dark")),
                })
            }
            "zoom" => view.zoom = Some(number(key, value, ZOOM_RANGE)?),
            "speed" => view.speed = Some(number(key, value, SPEED_RANGE)?),
            "paused" => view.paused = Some(flag(key, value)?),
            _ => {}
        }
    }
    Ok(Some(view))
}

/// The view's keys to append to a compact or long fragment (`&embed=1&plots=pv…`):
/// only what differs from the defaults of its kind (embedded or not), so
/// [`parse_view`] reads back the same view.
pub fn view_fragment(view: &View) -> String {
    let base = if view.embed { View::embedded() } else { View::default() };
    let mut out = String::new();
    if view.embed {
        out.push_str("&embed=1");
    }
    if view.plots != base.plots {
        let _ = write!(out, "&plots={}", view.plots.key());
    }
    if view.controls != base.controls {
        let list = match &view.controls {
            Controls::None => "none".to_string(),
            Controls::All => "all".to_string(),
            Controls::Named(list) => list.join(","),
        };
        let _ = write!(out, "&controls={list}");
    }
    let bit = |b: bool| if b { 1 } else { 0 };
    if view.readouts != base.readouts {
        let _ = write!(out, "&readouts={}", bit(view.readouts));
    }
    if view.chrome != base.chrome {
        let _ = write!(out, "&chrome={}", bit(view.chrome));
    }
    if let Some(dark) = view.dark {
        let _ = write!(out, "&theme={}", if dark { "dark" } else { "light" });
    }
    if let Some(z) = view.zoom {
        let _ = write!(out, "&zoom={z}");
    }
    if let Some(s) = view.speed {
        let _ = write!(out, "&speed={}", clamp_speed(s));
    }
    if let Some(p) = view.paused {
        let _ = write!(out, "&paused={}", bit(p));
    }
    // A view that says nothing beyond the defaults still marks itself, so
    // opening it resets a view set by an earlier link.
    if out.is_empty() {
        out.push_str("&embed=0");
    }
    out
}

/// Text made safe inside a double-quoted HTML attribute.
fn attribute(text: &str) -> String {
    text.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The `<iframe>` element that embeds `url` (the app's address with its
/// fragment) at `width × height` CSS pixels, titled for screen readers.
pub fn iframe_snippet(url: &str, title: &str, width: u32, height: u32) -> String {
    format!(
        "<iframe src=\"{}\" title=\"{}\" width=\"{width}\" height=\"{height}\" style=\"border:0\" \
         loading=\"lazy\" allow=\"fullscreen\"></iframe>",
        attribute(url),
        attribute(title)
    )
}

/// Size of the iframe the embed code writes \[CSS pixels\] (16:9, a slide's half).
pub const SNIPPET_SIZE: (u32, u32) = (800, 450);

thread_local! {
    /// What the last embedded frame drew (JSON, for `window.haemolab.view()`).
    static DRAWN: RefCell<String> = const { RefCell::new(String::new()) };
}

/// The last embedded frame's view and panels as JSON (`{}` before one is drawn
/// or outside embed mode): `{"embed", "plots", "controls": [paths], "readouts",
/// "panels": [names]}`.
pub fn last_drawn() -> String {
    DRAWN.with(|d| if d.borrow().is_empty() { "{}".to_string() } else { d.borrow().clone() })
}

/// Keeps what an embedded frame drew (JSON) for [`last_drawn`].
pub fn record_drawn(json: String) {
    DRAWN.with(|d| *d.borrow_mut() = json);
}

/// The link of the running model and scenario (compact, or the whole
/// netlist for a file's scenario), without any view keys.
pub fn scenario_fragment(core: &Core) -> String {
    if core.scenario == CUSTOM {
        super::share::fragment_for(core.sim.network().netlist())
    } else {
        super::share::compact_fragment(&core.model, &core.scenario, &core.changed_params())
    }
}

/// The embed menu's choices (part of the Share / export menu; not saved).
#[derive(Clone, Debug, PartialEq)]
pub struct EmbedChoice {
    /// The view the snippet asks for.
    pub view: View,
    /// The last snippet written.
    pub snippet: String,
}

impl Default for EmbedChoice {
    fn default() -> Self {
        Self { view: View { plots: Plots::Pv, ..View::embedded() }, snippet: String::new() }
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_round_trip_through_their_fragment() {
        let views = [
            View { plots: Plots::Pv, ..View::embedded() },
            View {
                plots: Plots::Wiggers,
                controls: Controls::Named(vec!["heart_rate".into(), "lv.ees".into()]),
                readouts: true,
                dark: Some(true),
                zoom: Some(1.5),
                speed: Some(0.5),
                paused: Some(true),
                ..View::embedded()
            },
            View { plots: Plots::Trend, controls: Controls::All, chrome: true, ..View::embedded() },
            View { plots: Plots::Pv, ..View::default() },
            View::default(),
            View::embedded(),
        ];
        for view in views {
            let fragment = format!("#m=six{}", view_fragment(&view));
            assert_eq!(parse_view(&fragment), Ok(Some(view.clone())), "{fragment}");
        }
        assert_eq!(
            view_fragment(&View { plots: Plots::Pv, ..View::embedded() }),
            "&embed=1&plots=pv",
            "only what differs from the embedded defaults"
        );
    }

    #[test]
    fn embedded_defaults_are_chrome_less_and_bad_keys_say_why() {
        let v = parse_view("https://x.org/app/#m=ursino&embed=1").unwrap().unwrap();
        assert!(v.embed && !v.chrome && !v.readouts && v.controls == Controls::None && v.plots == Plots::Both);
        assert_eq!(parse_view("#m=six&s=aortic-stenosis&p=lv.ees:2"), Ok(None), "a plain link leaves the view");
        let v = parse_view("#embed=1&controls=heart_rate%2Clv.ees").unwrap().unwrap();
        assert_eq!(v.controls, Controls::Named(vec!["heart_rate".into(), "lv.ees".into()]));
        for (bad, says) in [
            ("#embed=1&plots=pie", "pv, wiggers, both or trend"),
            ("#embed=yes please", "1 or 0"),
            ("#embed=1&zoom=9", "from 0.5 to 3"),
            ("#embed=1&speed=abc", "from 0.1 to 10"),
            ("#embed=1&theme=blue", "light or dark"),
        ] {
            let e = parse_view(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn the_snippet_escapes_its_url() {
        let s = iframe_snippet("https://x.org/#m=six&embed=1", "HaemoLab: \"six\"", 800, 450);
        assert!(s.starts_with("<iframe src=\"https://x.org/#m=six&amp;embed=1\""), "{s}");
        assert!(s.contains("title=\"HaemoLab: &quot;six&quot;\""), "{s}");
        assert!(s.contains("width=\"800\" height=\"450\"") && s.ends_with("></iframe>"), "{s}");
    }
}
