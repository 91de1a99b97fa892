//! Carotid baroreflex (Ursino 1998) — a controller: it senses one
//! compartment's pressure and writes model parameters every step.
//!
//! Afferent pathway (carotid sinus), P_cs = P of the sensed compartment
//! (closed loop) or `carotid_pressure` (open loop, the isolated sinus):
//! ```text
//! τ_p·dP̃/dt = P_cs + τ_z·dP_cs/dt − P̃
//!   integrated without a derivative (exact): y = P̃ − (τ_z/τ_p)·P_cs,
//!   τ_p·dy/dt = (1 − τ_z/τ_p)·P_cs − y
//! f_cs = (f_min + f_max·exp((P̃ − P_n)/k_a)) / (1 + exp((P̃ − P_n)/k_a))
//! ```
//! Efferent pathways:
//! ```text
//! f_es = f_es,∞ + (f_es,0 − f_es,∞)·exp(−k_es·f_cs)                          (sympathetic)
//! f_ev = (f_ev,0 + f_ev,∞·exp((f_cs − f_cs,0)/k_ev)) / (1 + exp((f_cs − f_cs,0)/k_ev))  (vagal)
//! ```
//! Effectors θ (Emax, resistances, unstressed volumes, the heart period's
//! sympathetic part T_s), each with gain G, time constant τ, pure delay D,
//! basal value θ0:
//! ```text
//! σ_θ(t) = G·ln(f_es(t − D) − f_es,min + 1)  if f_es(t − D) ≥ f_es,min, else 0
//! σ_θ(t) = G·f_ev(t − D)                                        (vagal: T_v)
//! τ·dΔθ/dt = σ_θ − Δθ,    θ = θ0 + Δθ
//! T = T0 + ΔT_s + ΔT_v    (effectors on one target add: Σ (θ0 + Δθ))
//! ```
//! The delays read a history of (f_es, f_ev) sampled on a fixed time grid
//! ([`HISTORY_INTERVAL_S`], linear interpolation), so they are delays in
//! time whatever the heart rate or the step; before the run started the
//! history holds the first value. Time stepping (by the network, after the
//! scheme's steps, with their new pressures): explicit Euler on y and every
//! Δθ, at the history's rate — every [`CONTROL_INTERVAL_S`] of simulated
//! time, or every step if the step is longer — the targets holding their
//! values in between (the slowest part of the loop is τ ≥ 1.5 s, and the
//! delays read the history at that resolution anyway).
//!
//! **Cardiopulmonary (low-pressure) afferent** — an extension, absent from
//! Ursino 1998 and present only when the netlist gives `cardiopulmonary`.
//! Stretch receptors of the atria, great veins and lungs sense the central
//! venous pressure; their afferent joins the carotid sinus's at the nucleus
//! tractus solitarius, so the efferents see a shifted afferent rate (the
//! afferents add inside the efferent laws, as in Ursino & Magosso 2000).
//! The sensed pressure is low-pass filtered and its error saturates like
//! Heldt's cardiopulmonary error (Heldt 2002; [`super::HeldtReflex::error`]):
//! ```text
//! τ_cp·dP̄_cp/dt = P_cp − P̄_cp                      (P_cp: the sensed compartment, `ra`)
//! e_cp = s_cp·atan((P̄_cp − SP_cp)/s_cp)
//! f_es = f_es,∞ + (f_es,0 − f_es,∞)·exp(−k_es·(f_cs + G_cp,s·e_cp))
//! f_ev = the vagal sigmoid of f_cs + G_cp,v·e_cp
//! ```
//! A fall in central venous pressure (e_cp < 0) lowers the inhibitory
//! afferent input: sympathetic outflow rises and vagal outflow falls, before
//! the arterial pressure has fallen much (the first, "non-hypotensive" phase
//! of blood loss). `cp_on` 0 removes the afferent (e_cp = 0: Ursino's
//! efferents exactly); its filter keeps running.
//!
//! Switches: `enabled` 0 freezes every effector (and so its target) at its
//! current value; `{effector}_on` 0 freezes one; `heart_period_on` 0 freezes
//! the heart period. While frozen the target is an ordinary parameter the
//! user may set; switching back on resumes from the value it has then. The
//! afferent filter and the history keep running while frozen.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale, default_range};
use crate::sim::units::Unit;

/// Spacing of the delay history's time grid \[s\].
pub const HISTORY_INTERVAL_S: f64 = 1e-3;
/// How often the controller is advanced \[s\] (its sample rate, the history's grid).
pub const CONTROL_INTERVAL_S: f64 = HISTORY_INTERVAL_S;
/// Longest effector delay \[s\] (sizes the history).
pub const MAX_DELAY_S: f64 = 60.0;

fn one() -> f64 {
    1.0
}

fn default_carotid_pressure() -> f64 {
    92.0
}

/// Which efferent firing rate drives an effector.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drive {
    /// σ = G·ln(f_es(t − D) − f_es,min + 1) (0 below f_es,min).
    #[default]
    Sympathetic,
    /// σ = G·f_ev(t − D).
    Vagal,
}

/// One effector mechanism.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Effector {
    /// Short name (`emax_lv`); its parameters are `{controller}.{name}_gain` …
    pub name: String,
    /// The parameter it writes: `lv.ees`, `sp.resistance`,
    /// `sv.unstressed_volume` or `heart_period`.
    pub target: String,
    /// Efferent pathway.
    #[serde(default)]
    pub drive: Drive,
    /// Gain G (target unit per unit of drive).
    pub gain: f64,
    /// Time constant τ \[s\].
    pub tau_s: f64,
    /// Pure delay D \[s\].
    pub delay_s: f64,
    /// Basal value θ0 (target unit); absent: 0 (the heart period's vagal part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basal: Option<f64>,
    /// 1 on, 0 frozen.
    #[serde(default = "one")]
    pub on: f64,
}

/// The controller's parameters (Ursino 1998, thesis Table 2.11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarotidBaroreflex {
    /// Compartment whose pressure the carotid sinus senses (`sa`).
    pub sensed: String,
    /// 1 on, 0 every effector frozen.
    #[serde(default = "one")]
    pub enabled: f64,
    /// 0 closed loop, 1 open loop (P_cs = `carotid_pressure`).
    #[serde(default)]
    pub open_loop: f64,
    /// Clamped carotid sinus pressure in open loop \[mmHg\].
    #[serde(default = "default_carotid_pressure")]
    pub carotid_pressure: f64,
    /// 1 the heart period follows its effectors, 0 frozen.
    #[serde(default = "one")]
    pub heart_period_on: f64,
    /// Set point P_n \[mmHg\].
    pub p_n: f64,
    /// f_min \[spikes/s\].
    pub f_min: f64,
    /// f_max \[spikes/s\].
    pub f_max: f64,
    /// Sigmoid slope k_a \[mmHg\].
    pub k_a: f64,
    /// Zero time constant τ_z \[s\].
    pub tau_z: f64,
    /// Pole time constant τ_p \[s\].
    pub tau_p: f64,
    /// f_es,∞ \[spikes/s\].
    pub f_es_inf: f64,
    /// f_es,0 \[spikes/s\].
    pub f_es_0: f64,
    /// k_es \[s/spike\].
    pub k_es: f64,
    /// f_es,min \[spikes/s\].
    pub f_es_min: f64,
    /// f_ev,0 \[spikes/s\].
    pub f_ev_0: f64,
    /// f_ev,∞ \[spikes/s\].
    pub f_ev_inf: f64,
    /// k_ev \[spikes/s\].
    pub k_ev: f64,
    /// f_cs,0 \[spikes/s\].
    pub f_cs_0: f64,
    /// The effectors (in the order the history lookups are shared: keep
    /// equal delays adjacent).
    pub effectors: Vec<Effector>,
    /// The cardiopulmonary (low-pressure) afferent, if the model has one
    /// (an extension of Ursino's reflex; see the module doc).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cardiopulmonary: Option<Cardiopulmonary>,
}

/// The cardiopulmonary (low-pressure) afferent's parameters (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cardiopulmonary {
    /// Compartment whose pressure the low-pressure receptors sense (`ra`).
    pub sensed: String,
    /// 1 on, 0 off (e_cp = 0).
    #[serde(default = "one")]
    pub on: f64,
    /// Set point SP_cp \[mmHg\] (the resting central venous pressure).
    pub set_point: f64,
    /// Error scale s_cp \[mmHg\] (Heldt: 5).
    pub scale: f64,
    /// Filter time constant τ_cp \[s\].
    pub tau_s: f64,
    /// Shift of the sympathetic efferent's afferent rate per mmHg of error, G_cp,s \[spikes/s/mmHg\].
    pub gain_sympathetic: f64,
    /// Shift of the vagal efferent's afferent rate per mmHg of error, G_cp,v \[spikes/s/mmHg\].
    pub gain_vagal: f64,
}

/// The cardiopulmonary afferent's parameters (`{controller}.cp_KEY`).
const CARDIOPULMONARY: &[ParamInfo] = &[
    ParamInfo::new("cp_on", "Cardiopulmonary reflex on (1) / off (0)", Unit::Switch, ParamScale::NonNegative)
        .range(0.0, 1.0),
    ParamInfo::new("cp_set_point", "Cardiopulmonary set point SP_cp", Unit::Pressure, ParamScale::Any)
        .range(-10.0, 30.0),
    ParamInfo::new("cp_scale", "Cardiopulmonary error scale s_cp", Unit::Pressure, ParamScale::Positive)
        .range(0.5, 50.0),
    ParamInfo::new("cp_tau", "Cardiopulmonary filter τ_cp", Unit::Time, ParamScale::Positive).range(0.01, 100.0),
    ParamInfo::new(
        "cp_gain_sympathetic",
        "Cardiopulmonary gain on the sympathetic afferent G_cp,s",
        Unit::Ratio,
        ParamScale::NonNegative,
    )
    .range(0.0, 20.0),
    ParamInfo::new(
        "cp_gain_vagal",
        "Cardiopulmonary gain on the vagal afferent G_cp,v",
        Unit::Ratio,
        ParamScale::NonNegative,
    )
    .range(0.0, 20.0),
];

impl Cardiopulmonary {
    /// e_cp \[mmHg\] at the filtered pressure P̄_cp (0 while off).
    #[inline]
    pub fn error(&self, filtered: f64) -> f64 {
        if self.on == 0.0 { 0.0 } else { super::HeldtReflex::error(filtered, self.set_point, self.scale) }
    }

    fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "cp_on" => &mut self.on,
            "cp_set_point" => &mut self.set_point,
            "cp_scale" => &mut self.scale,
            "cp_tau" => &mut self.tau_s,
            "cp_gain_sympathetic" => &mut self.gain_sympathetic,
            "cp_gain_vagal" => &mut self.gain_vagal,
            _ => return None,
        })
    }
}

/// The controller-wide parameters: (key, label, unit, scale).
const GLOBAL: &[ParamInfo] = &[
    ParamInfo::new("enabled", "Reflex on (1) / frozen (0)", Unit::Switch, ParamScale::NonNegative).range(0.0, 1.0),
    ParamInfo::new("open_loop", "Open loop (1: carotid pressure clamped)", Unit::Switch, ParamScale::NonNegative)
        .range(0.0, 1.0),
    ParamInfo::new("carotid_pressure", "Clamped carotid sinus pressure (open loop)", Unit::Pressure, ParamScale::Any)
        .range(0.0, 300.0),
    ParamInfo::new(
        "heart_period_on",
        "Heart period control on (1) / frozen (0)",
        Unit::Switch,
        ParamScale::NonNegative,
    )
    .range(0.0, 1.0),
    ParamInfo::new("p_n", "Set point P_n", Unit::Pressure, ParamScale::Any).range(20.0, 250.0),
    ParamInfo::new("f_min", "Afferent f_min", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("f_max", "Afferent f_max", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("k_a", "Afferent slope k_a", Unit::Pressure, ParamScale::Positive).range(0.1, 100.0),
    ParamInfo::new("tau_z", "Afferent zero τ_z", Unit::Time, ParamScale::NonNegative).range(0.0, 100.0),
    ParamInfo::new("tau_p", "Afferent pole τ_p", Unit::Time, ParamScale::Positive).range(0.01, 100.0),
    ParamInfo::new("f_es_inf", "Sympathetic f_es,∞", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("f_es_0", "Sympathetic f_es,0", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("k_es", "Sympathetic k_es", Unit::SecondsPerSpike, ParamScale::Any).range(0.0, 10.0),
    ParamInfo::new("f_es_min", "Sympathetic threshold f_es,min", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("f_ev_0", "Vagal f_ev,0", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("f_ev_inf", "Vagal f_ev,∞", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
    ParamInfo::new("k_ev", "Vagal slope k_ev", Unit::SpikeRate, ParamScale::Positive).range(0.01, 200.0),
    ParamInfo::new("f_cs_0", "Vagal centre f_cs,0", Unit::SpikeRate, ParamScale::Any).range(0.0, 200.0),
];

/// One parameter of the controller as `Network::params` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerParam {
    /// Key within the controller (`k_a`, `emax_lv_gain`).
    pub key: String,
    /// Human label.
    pub label: &'static str,
    /// Unit (an effector's gain and basal value take its target's unit).
    pub unit: Unit,
    /// Admissible values.
    pub scale: ParamScale,
    /// Allowed range \[min, max\] in `unit`.
    pub min: f64,
    /// Upper end of the allowed range.
    pub max: f64,
    /// Current value.
    pub value: f64,
}

impl CarotidBaroreflex {
    /// Every parameter with its value; `target_unit(effector)` gives the
    /// unit of an effector's target.
    pub fn params(&self, target_unit: impl Fn(&Effector) -> Unit) -> Vec<ControllerParam> {
        let mut copy = self.clone();
        let mut out: Vec<ControllerParam> = GLOBAL
            .iter()
            .chain(CARDIOPULMONARY)
            .filter_map(|info| {
                let value = *copy.param_mut(info.key)?;
                Some(ControllerParam {
                    key: info.key.into(),
                    label: info.label,
                    unit: info.unit,
                    scale: info.scale,
                    min: info.min,
                    max: info.max,
                    value,
                })
            })
            .collect();
        for e in &self.effectors {
            let unit = target_unit(e);
            let gain_unit = match e.drive {
                Drive::Sympathetic => unit,
                Drive::Vagal => Unit::SecondsPerSpikeRate,
            };
            let mut push =
                |field: &str, label: &'static str, unit: Unit, scale: ParamScale, range: (f64, f64), value: f64| {
                    let key = format!("{}_{field}", e.name);
                    out.push(ControllerParam { key, label, unit, scale, min: range.0, max: range.1, value });
                };
            // Gains take either sign (a venous unstressed volume and the
            // sympathetic heart period fall as f_es rises).
            push("gain", "Gain G", gain_unit, ParamScale::Any, (-1e4, 1e4), e.gain);
            push("tau", "Time constant τ", Unit::Time, ParamScale::Positive, (0.01, 1000.0), e.tau_s);
            push("delay", "Delay D", Unit::Time, ParamScale::NonNegative, (0.0, MAX_DELAY_S), e.delay_s);
            if let Some(b) = e.basal {
                push(
                    "basal",
                    "Basal value θ0",
                    unit,
                    ParamScale::Positive,
                    default_range(unit, ParamScale::Positive),
                    b,
                );
            }
            push("on", "Effector on (1) / frozen (0)", Unit::Switch, ParamScale::NonNegative, (0.0, 1.0), e.on);
        }
        out
    }

    /// Mutable access to a parameter by key (see [`Self::params`]).
    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "enabled" => &mut self.enabled,
            "open_loop" => &mut self.open_loop,
            "carotid_pressure" => &mut self.carotid_pressure,
            "heart_period_on" => &mut self.heart_period_on,
            "p_n" => &mut self.p_n,
            "f_min" => &mut self.f_min,
            "f_max" => &mut self.f_max,
            "k_a" => &mut self.k_a,
            "tau_z" => &mut self.tau_z,
            "tau_p" => &mut self.tau_p,
            "f_es_inf" => &mut self.f_es_inf,
            "f_es_0" => &mut self.f_es_0,
            "k_es" => &mut self.k_es,
            "f_es_min" => &mut self.f_es_min,
            "f_ev_0" => &mut self.f_ev_0,
            "f_ev_inf" => &mut self.f_ev_inf,
            "k_ev" => &mut self.k_ev,
            "f_cs_0" => &mut self.f_cs_0,
            _ if key.starts_with("cp_") => self.cardiopulmonary.as_mut()?.param_mut(key)?,
            _ => {
                let e = self.effectors.iter_mut().find(|e| {
                    key.strip_prefix(e.name.as_str()).and_then(|rest| rest.strip_prefix('_')).is_some_and(|f| {
                        matches!(f, "gain" | "tau" | "delay" | "on") || (f == "basal" && e.basal.is_some())
                    })
                })?;
                match &key[e.name.len() + 1..] {
                    "gain" => &mut e.gain,
                    "tau" => &mut e.tau_s,
                    "delay" => &mut e.delay_s,
                    "on" => &mut e.on,
                    _ => e.basal.as_mut()?,
                }
            }
        })
    }

    /// Checks every value (switches 0 or 1, time constants positive, delays
    /// within [0, [`MAX_DELAY_S`]]).
    pub fn validate(&self) -> Result<(), String> {
        for p in self.params(|_| Unit::Ratio) {
            ParamInfo::new("", p.label, p.unit, p.scale)
                .range(p.min, p.max)
                .check(p.value)
                .map_err(|m| format!("{}{m}", p.key))?;
            if p.unit == Unit::Switch && p.value != 0.0 && p.value != 1.0 {
                return Err(format!("{} is a switch: 0 or 1, got {}", p.key, p.value));
            }
            if p.key.ends_with("_delay") && p.value > MAX_DELAY_S {
                return Err(format!("{} must be at most {MAX_DELAY_S} s, got {}", p.key, p.value));
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for e in &self.effectors {
            if e.name.is_empty() || !e.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("effector \"{}\": names use letters, digits and '_' only", e.name));
            }
            let prefix = format!("{}_", e.name);
            let ambiguous = GLOBAL.iter().chain(CARDIOPULMONARY).any(|g| g.key.starts_with(&prefix))
                || e.name.starts_with("cp_")
                || e.name == "cp";
            if !names.insert(e.name.as_str()) || ambiguous {
                return Err(format!("effector \"{}\": duplicated or ambiguous name", e.name));
            }
        }
        Ok(())
    }

    /// The longest delay \[s\].
    pub fn longest_delay(&self) -> f64 {
        self.effectors.iter().map(|e| e.delay_s).fold(0.0, f64::max)
    }

    /// τ_z/τ_p, 1/τ_p and each effector's 1/τ, computed once per parameter change.
    pub fn rates(&self) -> Rates {
        Rates {
            zero_over_pole: self.tau_z / self.tau_p,
            inverse_tau_p: 1.0 / self.tau_p,
            inverse_tau: self.effectors.iter().map(|e| 1.0 / e.tau_s).collect(),
            inverse_tau_cp: self.cardiopulmonary.as_ref().map_or(0.0, |c| 1.0 / c.tau_s),
        }
    }

    /// P̃ from the filter state y and P_cs.
    #[inline]
    pub fn filtered_pressure(&self, rates: &Rates, y: f64, p_cs: f64) -> f64 {
        y + rates.zero_over_pole * p_cs
    }

    /// The filter state y at rest at a constant P_cs (P̃ = P_cs).
    pub fn resting_filter_state(&self, rates: &Rates, p_cs: f64) -> f64 {
        (1.0 - rates.zero_over_pole) * p_cs
    }

    /// (f_es, f_ev) \[spikes/s\] at the filtered sinus pressure P̃.
    #[inline]
    pub fn efferent(&self, filtered: f64) -> [f64; 2] {
        self.efferent_with(filtered, 0.0)
    }

    /// (f_es, f_ev) \[spikes/s\] at the filtered sinus pressure P̃ and the
    /// cardiopulmonary error e_cp \[mmHg\] (0: Ursino's efferents).
    #[inline]
    pub fn efferent_with(&self, filtered: f64, cp_error: f64) -> [f64; 2] {
        let x = ((filtered - self.p_n) / self.k_a).exp();
        // The sigmoid written for any x (exp overflow gives f_max, not NaN).
        let f_cs = if x.is_finite() { (self.f_min + self.f_max * x) / (1.0 + x) } else { self.f_max };
        let (shift_s, shift_v) = match &self.cardiopulmonary {
            Some(cp) if cp_error != 0.0 => (cp.gain_sympathetic * cp_error, cp.gain_vagal * cp_error),
            _ => (0.0, 0.0),
        };
        let f_es = self.f_es_inf + (self.f_es_0 - self.f_es_inf) * (-self.k_es * (f_cs + shift_s)).exp();
        let z = ((f_cs + shift_v - self.f_cs_0) / self.k_ev).exp();
        let f_ev = if z.is_finite() { (self.f_ev_0 + self.f_ev_inf * z) / (1.0 + z) } else { self.f_ev_inf };
        [f_es, f_ev]
    }

    /// σ of an effector from its delayed firing rate.
    #[inline]
    pub fn sigma(&self, effector: &Effector, rate: f64) -> f64 {
        match effector.drive {
            Drive::Sympathetic => self.sympathetic_drive(rate) * effector.gain,
            Drive::Vagal => effector.gain * rate,
        }
    }

    /// ln(f_es − f_es,min + 1) if f_es ≥ f_es,min, else 0.
    #[inline]
    pub fn sympathetic_drive(&self, f_es: f64) -> f64 {
        if f_es >= self.f_es_min { (f_es - self.f_es_min + 1.0).ln() } else { 0.0 }
    }

    /// One step of `dt` ending at `time`, with the sinus pressure P_cs and
    /// the cardiopulmonary sensed pressure P_cp then (ignored without the
    /// afferent): the filters, the history, and (unless frozen) every
    /// effector. `frozen(k)` says whether effector k holds its value.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        rates: &Rates,
        state: &mut ControllerState,
        p_cs: f64,
        p_cp: f64,
        time: f64,
        dt: f64,
        frozen: impl Fn(usize) -> bool,
    ) {
        state.filter += dt * rates.inverse_tau_p * ((1.0 - rates.zero_over_pole) * p_cs - state.filter);
        let cp_error = match &self.cardiopulmonary {
            Some(cp) => {
                state.cp_filter += dt * rates.inverse_tau_cp * (p_cp - state.cp_filter);
                cp.error(state.cp_filter)
            }
            None => 0.0,
        };
        let rates_now = self.efferent_with(self.filtered_pressure(rates, state.filter, p_cs), cp_error);
        state.history.push(time, rates_now);
        // Effectors with the same drive and delay share one lookup (and one ln).
        let mut shared: Option<(Drive, f64, f64)> = None;
        for (k, e) in self.effectors.iter().enumerate() {
            if frozen(k) {
                continue;
            }
            let drive = match shared {
                Some((d, delay, value)) if d == e.drive && delay == e.delay_s => value,
                _ => {
                    let delayed = state.history.at(time - e.delay_s);
                    let value = match e.drive {
                        Drive::Sympathetic => self.sympathetic_drive(delayed[0]),
                        Drive::Vagal => delayed[1],
                    };
                    shared = Some((e.drive, e.delay_s, value));
                    value
                }
            };
            let sigma = e.gain * drive;
            if let (Some(delta), Some(&inverse_tau)) = (state.delta.get_mut(k), rates.inverse_tau.get(k)) {
                *delta += dt * inverse_tau * (sigma - *delta);
            }
        }
    }
}

/// Reciprocals the step uses, derived from the parameters.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rates {
    /// τ_z/τ_p.
    pub zero_over_pole: f64,
    /// 1/τ_p \[1/s\].
    pub inverse_tau_p: f64,
    /// 1/τ per effector \[1/s\].
    pub inverse_tau: Vec<f64>,
    /// 1/τ_cp of the cardiopulmonary filter \[1/s\] (0 without one).
    pub inverse_tau_cp: f64,
}

/// What a controller carries in the simulation state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControllerState {
    /// The afferent filter's state y = P̃ − (τ_z/τ_p)·P_cs \[mmHg\].
    pub filter: f64,
    /// The cardiopulmonary filter's state P̄_cp \[mmHg\] (0 without one).
    pub cp_filter: f64,
    /// Δθ per effector (target unit).
    pub delta: Vec<f64>,
    /// History of (f_es, f_ev) for the delays.
    pub history: DelayLine,
    /// Simulated time since the controller was last advanced \[s\].
    pub since_update: f64,
}

/// A history of two signals on a fixed time grid (spacing
/// [`HISTORY_INTERVAL_S`]), in a ring buffer. Samples between the steps'
/// times are interpolated linearly, so the grid does not depend on the
/// step; a lookup before the first sample returns the first value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DelayLine {
    samples: Vec<[f64; 2]>,
    /// Index of the newest grid sample.
    head: usize,
    /// Grid index of the newest sample.
    newest: i64,
    /// The last value pushed and its time (off the grid).
    last: (f64, [f64; 2]),
    /// Grid samples pushed so far (saturating at the capacity).
    filled: usize,
}

impl DelayLine {
    /// A history holding `value` at every time up to `time`, long enough for `longest_delay`.
    pub fn new(time: f64, value: [f64; 2], longest_delay: f64) -> Self {
        let capacity = Self::capacity_for(longest_delay);
        Self {
            samples: vec![value; capacity],
            head: 0,
            newest: (time / HISTORY_INTERVAL_S).floor() as i64,
            last: (time, value),
            filled: capacity,
        }
    }

    fn capacity_for(longest_delay: f64) -> usize {
        (longest_delay.clamp(0.0, MAX_DELAY_S) / HISTORY_INTERVAL_S).ceil() as usize + 4
    }

    /// Makes room for a longer delay (the older part holds the oldest value).
    pub fn ensure(&mut self, longest_delay: f64) {
        let capacity = Self::capacity_for(longest_delay);
        let n = self.samples.len();
        if capacity <= n || n == 0 {
            return;
        }
        // Unroll the ring oldest-first, pad in front with the oldest value.
        let mut ordered: Vec<[f64; 2]> = (1..=n).map(|k| self.samples[(self.head + k) % n]).collect();
        let oldest = ordered[0];
        let mut grown = vec![oldest; capacity - n];
        grown.append(&mut ordered);
        self.samples = grown;
        self.head = capacity - 1;
    }

    /// The mean of the samples held (a restored steady state's history is
    /// that value throughout, see [`crate::sim::steady_states`]).
    pub fn mean(&self) -> [f64; 2] {
        let n = self.samples.len();
        if n == 0 {
            return self.last.1;
        }
        let sum = self.samples.iter().fold([0.0, 0.0], |a, s| [a[0] + s[0], a[1] + s[1]]);
        [sum[0] / n as f64, sum[1] / n as f64]
    }

    /// A history long enough for `longest_delay` whose last push was
    /// `value` at `time` and whose grid samples are `at(t)` at their times
    /// (a restored steady state's, built from its orbit).
    pub fn from_fn(time: f64, value: [f64; 2], longest_delay: f64, at: impl Fn(f64) -> [f64; 2]) -> Self {
        let capacity = Self::capacity_for(longest_delay);
        let newest = (time / HISTORY_INTERVAL_S).floor() as i64;
        // Oldest first: the newest grid sample is the last.
        let samples =
            (0..capacity).map(|k| at((newest - (capacity - 1 - k) as i64) as f64 * HISTORY_INTERVAL_S)).collect();
        Self { samples, head: capacity - 1, newest, last: (time, value), filled: capacity }
    }

    /// The time the grid samples cover \[s\].
    pub fn span(&self) -> f64 {
        self.samples.len() as f64 * HISTORY_INTERVAL_S
    }

    /// The time and value of the last push.
    pub fn last_push(&self) -> (f64, [f64; 2]) {
        self.last
    }

    /// Records the signals' values at `time` (after the last push).
    #[inline]
    pub fn push(&mut self, time: f64, value: [f64; 2]) {
        let n = self.samples.len();
        if n == 0 {
            return;
        }
        let (t0, v0) = self.last;
        let span = time - t0;
        // Grid points in (t0, time]: interpolate between the two pushes.
        loop {
            let next = self.newest + 1;
            let t = next as f64 * HISTORY_INTERVAL_S;
            if t > time {
                break;
            }
            let f = if span > 0.0 { ((t - t0) / span).clamp(0.0, 1.0) } else { 1.0 };
            self.head = if self.head + 1 == n { 0 } else { self.head + 1 };
            self.samples[self.head] = [v0[0] + f * (value[0] - v0[0]), v0[1] + f * (value[1] - v0[1])];
            self.newest = next;
            if time - t > MAX_DELAY_S + 1.0 {
                // A huge jump in time: the history is that value throughout.
                self.samples.fill(value);
                self.newest = (time / HISTORY_INTERVAL_S).floor() as i64;
                break;
            }
        }
        self.last = (time, value);
    }

    /// The signals at `time` (≤ the last push): linear between grid samples;
    /// before the oldest sample kept, the oldest.
    #[inline]
    pub fn at(&self, time: f64) -> [f64; 2] {
        let n = self.samples.len();
        if n == 0 {
            return self.last.1;
        }
        let (t_last, v_last) = self.last;
        if time >= t_last {
            return v_last;
        }
        let t_newest = self.newest as f64 * HISTORY_INTERVAL_S;
        if time >= t_newest {
            // Between the newest grid sample and the last push.
            let v0 = self.samples[self.head];
            let f = if t_last > t_newest { (time - t_newest) / (t_last - t_newest) } else { 1.0 };
            return [v0[0] + f * (v_last[0] - v0[0]), v0[1] + f * (v_last[1] - v0[1])];
        }
        let back = (t_newest - time) / HISTORY_INTERVAL_S;
        let k = back.floor();
        let f = back - k;
        let k = k as usize;
        if k + 1 >= n {
            return self.samples[(self.head + 1) % n];
        }
        let newer = self.samples[(self.head + n - k) % n];
        let older = self.samples[(self.head + n - k - 1) % n];
        [newer[0] + f * (older[0] - newer[0]), newer[1] + f * (older[1] - newer[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_line_interpolates_on_its_grid_and_holds_the_first_value() {
        let mut line = DelayLine::new(0.0, [1.0, 2.0], 5.0);
        let f = |t: f64| [3.0 * t + 1.0, -t];
        let mut t = 0.0;
        // Uneven steps, including ones longer than the grid spacing.
        for dt in [1e-4, 3e-3, 7.7e-4, 2.5e-2].iter().cycle().take(4000) {
            t += dt;
            line.push(t, f(t));
        }
        for back in [0.0, 1e-4, 0.2, 2.0, 4.999] {
            let want = f(t - back);
            let got = line.at(t - back);
            assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9, "{back}: {got:?} {want:?}");
        }
        let early = DelayLine::new(0.0, [1.0, 2.0], 5.0);
        assert_eq!(early.at(-3.0), [1.0, 2.0]);
    }
}
