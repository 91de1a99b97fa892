//! Persisted settings: one versioned serde struct, stored with eframe's
//! storage (localStorage on the web). Every field has a default, so saves from
//! older versions load; runtime state lives elsewhere.

use serde::{Deserialize, Serialize};

use super::traces::Heart;

/// Key under which [`Settings`] are stored.
pub const STORAGE_KEY: &str = "haemolab_settings";
/// The model the app opens on with no link and nothing saved.
pub const DEFAULT_MODEL: &str = "adult";
/// The current settings layout.
pub const SETTINGS_VERSION: u32 = 2;

/// Pressure display unit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureUnit {
    /// Millimetres of mercury (clinical default).
    #[default]
    Mmhg,
    /// Kilopascals.
    Kpa,
}

impl PressureUnit {
    /// The unit's symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            PressureUnit::Mmhg => crate::sim::units::Unit::Pressure.symbol(),
            PressureUnit::Kpa => "kPa",
        }
    }
}

/// One parameter changed from the scenario's default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ParamOverride {
    /// Parameter path (`lv.ees`).
    pub path: String,
    /// Value in clinical units (ignored when `infinite`).
    pub value: f64,
    /// True for +∞ (a competent valve's backflow factor; JSON has no infinity).
    pub infinite: bool,
}

impl Default for ParamOverride {
    fn default() -> Self {
        Self { path: String::new(), value: 0.0, infinite: false }
    }
}

impl ParamOverride {
    /// The override's value, +∞ included.
    pub fn number(&self) -> f64 {
        if self.infinite { f64::INFINITY } else { self.value }
    }
}

/// Everything that survives a reload.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Layout version ([`SETTINGS_VERSION`]).
    pub version: u32,
    /// Current model name.
    pub model: String,
    /// Current scenario name (`healthy`, a scenario, or [`super::core::CUSTOM`]).
    pub scenario: String,
    /// Parameters changed from the scenario's defaults.
    pub overrides: Vec<ParamOverride>,
    /// A loaded (file or link) netlist as JSON, when the scenario is custom.
    pub custom_netlist: Option<String>,
    /// Simulation speed (simulated seconds per wall second).
    pub speed: f32,
    /// Whether the simulation runs.
    pub playing: bool,
    /// Beats shown in the Wiggers diagram (1–3).
    pub beats_shown: u32,
    /// Pressure display unit.
    pub pressure_unit: PressureUnit,
    /// Dark theme.
    pub dark: bool,
    /// Presenter mode (everything larger, for a projector).
    pub presenter: bool,
    /// Help panel open.
    pub show_help: bool,
    /// Whose Wiggers diagram is shown (version 2).
    pub wiggers: Heart,
    /// The trend strip open (closed: one line with the newest values).
    pub trend_open: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            version: SETTINGS_VERSION,
            // A lecture hall first sees a normal adult under reflex control;
            // the thesis models are one click away in the model menu.
            model: DEFAULT_MODEL.into(),
            scenario: crate::sim::presets::HEALTHY.into(),
            overrides: Vec::new(),
            custom_netlist: None,
            speed: 1.0,
            playing: true,
            beats_shown: 2,
            pressure_unit: PressureUnit::Mmhg,
            dark: false,
            presenter: false,
            show_help: false,
            wiggers: Heart::Left,
            trend_open: true,
        }
    }
}

impl Settings {
    /// Parses stored settings; anything unreadable gives the defaults.
    pub fn from_json(text: &str) -> Self {
        let mut s: Settings = serde_json::from_str(text).unwrap_or_default();
        s.version = SETTINGS_VERSION;
        s.speed = clamp_speed(s.speed);
        s.beats_shown = s.beats_shown.clamp(1, 3);
        s
    }
}

/// Slowest and fastest speeds offered.
pub const SPEED_RANGE: (f32, f32) = (0.1, 10.0);

/// Keeps a speed within [`SPEED_RANGE`] (NaN → 1).
pub fn clamp_speed(speed: f32) -> f32 {
    if speed.is_finite() { speed.clamp(SPEED_RANGE.0, SPEED_RANGE.1) } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn old_or_partial_saves_load() {
        let s = Settings::from_json(r#"{"version":0,"model":"six","speed":99}"#);
        assert_eq!(s.model, "six");
        assert_eq!(s.speed, 10.0);
        assert_eq!(s.scenario, "healthy");
        assert_eq!(Settings::from_json("garbage"), Settings::default());
    }
}
