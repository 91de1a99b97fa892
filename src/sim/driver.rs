//! Cardiac activation e(t) ∈ [0, 1] and the running beat phase.
//!
//! Shapes, with t_b the time since the start of the beat and T = 60/HR:
//! ```text
//! gaussian       e = Σ Aᵢ exp(−Bᵢ′ (t_b − Cᵢ′)²)            (Smith; A 1, B 80 s⁻², C 0.27 s)
//! sin_squared    e = sin²(π t_b / Ts′)  for t_b < Ts′, else 0   (Ursino)
//!                Ts′ = Ts·s − k_sys/T  (k_sys \[s²\] optional, default 0;
//!                Ursino: Ts 0.5 s, k_sys 0.075 s², timing fixed)
//! sine           e = sin(π t_b / Ts′)   for t_b < Ts′, else 0
//! raised_cosine  e = (1 − cos(π t_b/Ts))/2        for t_b < Ts      (Heldt)
//!                  = (1 + cos(2π(t_b − Ts)/Ts))/2  for Ts ≤ t_b < 1.5 Ts, else 0,
//!                Ts = k·√T, k = 0.3 s^½ (Bazett)
//! sine_relax     e = sin(π t_b / (2 Tc′))                   for t_b < Tc′
//!                  = (1 + cos(π (t_b − Tc′)/Tr′))/2          for Tc′ ≤ t_b < Tc′ + Tr′, else 0
//!                Tc′ = Tc·s, Tr′ = Tr·s (the adult: contraction Tc 0.31 s,
//!                relaxation Tr 0.10 s at 80 bpm, timing bazett)
//! off            e = 0                                          (heart block)
//! ```
//! `sine_relax` rises like a sine (so the isovolumic contraction is brisk),
//! holds near its peak through ejection and relaxes in a short half cosine
//! (so the isovolumic relaxation is brief): the systolic time intervals of a
//! resting adult (ejection ≈ 0.28 s, isovolumic contraction ≈ 0.05 s and
//! relaxation ≈ 0.08 s at 70 bpm; Weissler et al. 1968) where Ursino's sin²
//! gives 0.18 / 0.13 s. Its optional force–frequency factor scales the whole
//! activation with the rate (the Bowditch staircase: a faster heart
//! contracts more strongly), e ← e·(1 + k_ff·(HR/HR_ref − 1)), HR = 60/T_b:
//! k_ff 0 is no effect.
//! **Timing and heart rate (design decision).** A shape's times are given at
//! the reference period T_ref = 0.75 s (80 bpm, the thesis's rate). With
//! `timing: "bazett"` (the default) they scale like the QT interval,
//! by s = √(T/T_ref): C′ = C·s, B′ = B/s², Ts′ = Ts·s — systole shortens less
//! than diastole as the rate rises, as in a real heart, and the Gaussian stays
//! inside its beat up to ≈ 200 bpm. `timing: "fixed"` keeps them as given.
//!
//! **Beat phase.** The phase φ ∈ [0, 1) integrates dφ/dt = HR/60 ("integrate
//! and fire", Ursino \[2.28\]); a beat starts when φ reaches 1 (and not
//! within [`REFRACTORY_FRACTION`] of the previous period of the last one; φ
//! waits at 1 meanwhile). A heart-rate
//! change therefore never makes the phase jump: the current beat simply ends
//! sooner or later. The beat's shape is latched at its start (its period T_b),
//! so e(t) is continuous within a beat whatever the rate does.

use serde::{Deserialize, Serialize};

use crate::sim::elements::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// The shapes' settable parameters (`driver.KEY`) and their allowed ranges:
/// Gaussian A, B, C; systole duration (sin², sine); Bazett coefficient k.
pub const DRIVER_PARAMS: [ParamInfo; 9] = [
    ParamInfo::new("a", "Activation amplitude A", Unit::Ratio, ParamScale::Positive).range(0.05, 5.0),
    ParamInfo::new("b", "Activation width B", Unit::PerSecondSquared, ParamScale::Positive).range(1.0, 1e4),
    ParamInfo::new("c", "Activation peak time C", Unit::Time, ParamScale::Positive).range(0.01, 2.0),
    ParamInfo::new("systole_s", "Systole duration", Unit::Time, ParamScale::Positive).range(0.01, 2.0),
    ParamInfo::new("coefficient", "Bazett coefficient k", Unit::Ratio, ParamScale::Positive).range(0.01, 2.0),
    ParamInfo::new(
        "k_sys",
        "Systole shortening k_sys (T_sys = T_sys,0 − k_sys/T)",
        Unit::TimeSquared,
        ParamScale::NonNegative,
    )
    .range(0.0, 0.2),
    ParamInfo::new("relaxation_s", "Relaxation duration", Unit::Time, ParamScale::Positive).range(0.01, 1.0),
    ParamInfo::new("force_frequency", "Force–frequency gain k_ff", Unit::Ratio, ParamScale::NonNegative)
        .range(0.0, 2.0),
    ParamInfo::new("reference_rate_bpm", "Force–frequency reference rate", Unit::HeartRate, ParamScale::Positive)
        .range(30.0, 150.0),
];

/// Reference beat period \[s\] at which shape times are given (80 bpm).
pub const REFERENCE_PERIOD_S: f64 = 0.75;

/// How a shape's times follow the heart rate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    /// Scale times by √(T/T_ref).
    #[default]
    Bazett,
    /// Keep times as given.
    Fixed,
}

/// One Gaussian term A·exp(−B(t_b − C)²).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianTerm {
    /// Amplitude A (dimensionless).
    pub a: f64,
    /// Width B \[s⁻²\].
    pub b: f64,
    /// Peak time C \[s\].
    pub c: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn default_reference_rate() -> f64 {
    70.0
}

fn default_raised_cosine() -> f64 {
    0.3
}

/// The activation function's shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DriverShape {
    /// Sum of Gaussians.
    Gaussian {
        /// Terms (usually one).
        terms: Vec<GaussianTerm>,
        /// Heart-rate scaling of the times.
        #[serde(default)]
        timing: Timing,
    },
    /// sin² over systole.
    SinSquared {
        /// Systole duration Ts \[s\] at the reference period.
        systole_s: f64,
        /// Heart-rate scaling of the times.
        #[serde(default)]
        timing: Timing,
        /// Ursino's systole shortening k_sys \[s²\]: Ts′ = Ts·s − k_sys/T (0: none).
        #[serde(default, skip_serializing_if = "is_zero")]
        k_sys: f64,
    },
    /// sin over systole.
    Sine {
        /// Systole duration Ts \[s\] at the reference period.
        systole_s: f64,
        /// Heart-rate scaling of the times.
        #[serde(default)]
        timing: Timing,
    },
    /// A quarter sine to the peak, then a half-cosine relaxation.
    SineRelax {
        /// Contraction (onset to peak) Tc \[s\] at the reference period.
        systole_s: f64,
        /// Relaxation (peak to zero) Tr \[s\] at the reference period.
        relaxation_s: f64,
        /// Heart-rate scaling of the times.
        #[serde(default)]
        timing: Timing,
        /// Force–frequency gain k_ff (0: none).
        #[serde(default, skip_serializing_if = "is_zero")]
        force_frequency: f64,
        /// Rate at which the force–frequency factor is 1, HR_ref \[bpm\].
        #[serde(default = "default_reference_rate")]
        reference_rate_bpm: f64,
    },
    /// Heldt's raised cosine, Ts = k·√T.
    RaisedCosine {
        /// k [s^½].
        #[serde(default = "default_raised_cosine")]
        coefficient: f64,
    },
    /// No activation (heart block).
    Off,
}

impl DriverShape {
    /// The thesis's Gaussian: A 1, B 80 s⁻², C given.
    pub fn gaussian(peak_time_s: f64) -> Self {
        DriverShape::Gaussian { terms: vec![GaussianTerm { a: 1.0, b: 80.0, c: peak_time_s }], timing: Timing::Bazett }
    }

    /// e(t_b) for a beat of period `period_s`.
    #[inline]
    pub fn activation(&self, time_in_beat: f64, period_s: f64) -> f64 {
        let scale = |timing: Timing| match timing {
            Timing::Bazett => (period_s / REFERENCE_PERIOD_S).sqrt(),
            Timing::Fixed => 1.0,
        };
        match self {
            DriverShape::Gaussian { terms, timing } => {
                let s = scale(*timing);
                let mut e = 0.0;
                for term in terms {
                    let d = time_in_beat - term.c * s;
                    e += term.a * (-(term.b / (s * s)) * d * d).exp();
                }
                e
            }
            DriverShape::SinSquared { systole_s, timing, k_sys } => {
                let mut ts = systole_s * scale(*timing);
                if *k_sys != 0.0 {
                    ts -= k_sys / period_s;
                }
                if time_in_beat < ts {
                    let x = (std::f64::consts::PI * time_in_beat / ts).sin();
                    x * x
                } else {
                    0.0
                }
            }
            DriverShape::Sine { systole_s, timing } => {
                let ts = systole_s * scale(*timing);
                if time_in_beat < ts { (std::f64::consts::PI * time_in_beat / ts).sin() } else { 0.0 }
            }
            DriverShape::SineRelax { systole_s, relaxation_s, timing, force_frequency, reference_rate_bpm } => {
                use std::f64::consts::PI;
                let s = scale(*timing);
                let (tc, tr) = (systole_s * s, relaxation_s * s);
                let e = if time_in_beat < tc {
                    (0.5 * PI * time_in_beat / tc).sin()
                } else if time_in_beat < tc + tr {
                    0.5 * (1.0 + (PI * (time_in_beat - tc) / tr).cos())
                } else {
                    0.0
                };
                if *force_frequency == 0.0 {
                    e
                } else {
                    e * (1.0 + force_frequency * (60.0 / (period_s * reference_rate_bpm) - 1.0)).max(0.0)
                }
            }
            DriverShape::RaisedCosine { coefficient } => {
                let ts = coefficient * period_s.sqrt();
                use std::f64::consts::PI;
                if time_in_beat < ts {
                    0.5 * (1.0 - (PI * time_in_beat / ts).cos())
                } else if time_in_beat < 1.5 * ts {
                    0.5 * (1.0 + (2.0 * PI * (time_in_beat - ts) / ts).cos())
                } else {
                    0.0
                }
            }
            DriverShape::Off => 0.0,
        }
    }

    /// Checks the shape's parameters against their allowed ranges ([`DRIVER_PARAMS`]).
    pub fn validate(&self) -> Result<(), String> {
        let check = |info: &ParamInfo, v: f64| info.check(v).map_err(|m| format!("driver: {m}"));
        match self {
            DriverShape::Gaussian { terms, .. } => {
                if terms.is_empty() {
                    return Err("driver: a gaussian needs at least one term".into());
                }
                for t in terms {
                    check(&DRIVER_PARAMS[0], t.a)?;
                    check(&DRIVER_PARAMS[1], t.b)?;
                    check(&DRIVER_PARAMS[2], t.c)?;
                }
                Ok(())
            }
            DriverShape::SinSquared { systole_s, k_sys, .. } => {
                check(&DRIVER_PARAMS[3], *systole_s)?;
                check(&DRIVER_PARAMS[5], *k_sys)
            }
            DriverShape::Sine { systole_s, .. } => check(&DRIVER_PARAMS[3], *systole_s),
            DriverShape::SineRelax { systole_s, relaxation_s, force_frequency, reference_rate_bpm, .. } => {
                check(&DRIVER_PARAMS[3], *systole_s)?;
                check(&DRIVER_PARAMS[6], *relaxation_s)?;
                check(&DRIVER_PARAMS[7], *force_frequency)?;
                check(&DRIVER_PARAMS[8], *reference_rate_bpm)
            }
            DriverShape::RaisedCosine { coefficient } => check(&DRIVER_PARAMS[4], *coefficient),
            DriverShape::Off => Ok(()),
        }
    }

    /// The shape's name, as in the netlist.
    pub fn kind_name(&self) -> &'static str {
        match self {
            DriverShape::Gaussian { .. } => "gaussian",
            DriverShape::SinSquared { .. } => "sin_squared",
            DriverShape::Sine { .. } => "sine",
            DriverShape::SineRelax { .. } => "sine_relax",
            DriverShape::RaisedCosine { .. } => "raised_cosine",
            DriverShape::Off => "off",
        }
    }

    /// Settable parameters (their [`DRIVER_PARAMS`] entries) with their values.
    pub fn params(&self) -> Vec<(ParamInfo, f64)> {
        let [a, b, c, systole, coefficient, shortening, relaxation, force_frequency, reference_rate] = DRIVER_PARAMS;
        match self {
            DriverShape::Gaussian { terms, .. } => match terms.first() {
                Some(t) => vec![(a, t.a), (b, t.b), (c, t.c)],
                None => vec![],
            },
            DriverShape::SinSquared { systole_s, k_sys, .. } => vec![(systole, *systole_s), (shortening, *k_sys)],
            DriverShape::Sine { systole_s, .. } => {
                vec![(systole, *systole_s)]
            }
            DriverShape::SineRelax { systole_s, relaxation_s, force_frequency: k, reference_rate_bpm, .. } => vec![
                (systole, *systole_s),
                (relaxation, *relaxation_s),
                (force_frequency, *k),
                (reference_rate, *reference_rate_bpm),
            ],
            DriverShape::RaisedCosine { coefficient: k } => vec![(coefficient, *k)],
            DriverShape::Off => vec![],
        }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match (self, key) {
            (DriverShape::Gaussian { terms, .. }, "a") => terms.first_mut().map(|t| &mut t.a),
            (DriverShape::Gaussian { terms, .. }, "b") => terms.first_mut().map(|t| &mut t.b),
            (DriverShape::Gaussian { terms, .. }, "c") => terms.first_mut().map(|t| &mut t.c),
            (
                DriverShape::SinSquared { systole_s, .. }
                | DriverShape::Sine { systole_s, .. }
                | DriverShape::SineRelax { systole_s, .. },
                "systole_s",
            ) => Some(systole_s),
            (DriverShape::SineRelax { relaxation_s, .. }, "relaxation_s") => Some(relaxation_s),
            (DriverShape::SineRelax { force_frequency, .. }, "force_frequency") => Some(force_frequency),
            (DriverShape::SineRelax { reference_rate_bpm, .. }, "reference_rate_bpm") => Some(reference_rate_bpm),
            (DriverShape::SinSquared { k_sys, .. }, "k_sys") => Some(k_sys),
            (DriverShape::RaisedCosine { coefficient }, "coefficient") => Some(coefficient),
            _ => None,
        }
    }
}

/// Phase shortfall below 1 that still counts as the beat's end (rounding).
const PHASE_ROUNDING: f64 = 1e-9;
/// Refractory period of a beat as a fraction of the previous period: the
/// next beat cannot start sooner (Heldt 2004 §3.3's IPFM pacemaker,
/// docs/models/heldt.md: t − t_last ≥ 0.2·T_prev). At a steady or
/// slowly changing rate the phase reaches 1 after about a whole period, so
/// this binds only when the period shortens fivefold within one beat.
pub const REFRACTORY_FRACTION: f64 = 0.2;

/// The running beat phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeatClock {
    /// φ ∈ [0, 1] (1 only while a beat waits out the refractory period).
    pub phase: f64,
    /// Time since the current beat started \[s\].
    pub time_in_beat: f64,
    /// The current beat's latched period T_b \[s\].
    pub beat_period: f64,
    /// Completed beats.
    pub beats: u64,
}

impl BeatClock {
    /// A clock at the start of a beat.
    pub fn new(heart_rate_bpm: f64) -> Self {
        Self { phase: 0.0, time_in_beat: 0.0, beat_period: 60.0 / heart_rate_bpm, beats: 0 }
    }

    /// Time until the current beat ends at a heart rate \[s\].
    pub fn time_to_next_beat(&self, heart_rate_bpm: f64) -> f64 {
        (1.0 - self.phase) * 60.0 / heart_rate_bpm
    }

    /// The phase increment of a step: dφ = dt·HR/60.
    #[inline]
    pub fn phase_step(dt: f64, heart_rate_bpm: f64) -> f64 {
        dt * heart_rate_bpm / 60.0
    }

    /// Advances by `dt`; returns the fraction of `dt` at which a new beat
    /// started, if one did.
    #[inline]
    pub fn advance(&mut self, dt: f64, heart_rate_bpm: f64) -> Option<f64> {
        self.advance_with(dt, Self::phase_step(dt, heart_rate_bpm), heart_rate_bpm)
    }

    /// [`Self::advance`] with the step's phase increment `dphase` =
    /// [`Self::phase_step`]`(dt, heart_rate_bpm)` computed by the caller
    /// (once per (dt, HR), not once per step). Same results, bit for bit.
    #[inline]
    pub fn advance_with(&mut self, dt: f64, dphase: f64, heart_rate_bpm: f64) -> Option<f64> {
        let next = self.phase + dphase;
        // A crossing within rounding of the step's end counts as on it, so a
        // period that is a whole number of steps gives beats of exactly that
        // many steps (the phase is a sum of thousands of increments, whose
        // rounding grows with their number: 1e-9 covers 10⁶ of them, and
        // stays below a thousandth of a step).
        if next >= 1.0 - PHASE_ROUNDING.min(1e-3 * dphase) {
            self.start_beat(next, dt, dphase, heart_rate_bpm)
        } else {
            self.phase = next;
            self.time_in_beat += dt;
            None
        }
    }

    /// The rare branch of [`Self::advance_with`]: a beat starts during the
    /// step that takes the phase to `next`; returns the fraction of the step
    /// at which it did.
    /// A beat is refractory for [`REFRACTORY_FRACTION`] of the previous
    /// period: a phase that reaches 1 sooner (the heart period shortened
    /// fivefold within a beat) waits at 1, then the beat starts at the
    /// step's start.
    #[cold]
    #[inline(never)]
    fn start_beat(&mut self, next: f64, dt: f64, dphase: f64, heart_rate_bpm: f64) -> Option<f64> {
        if self.time_in_beat + dt < REFRACTORY_FRACTION * self.beat_period {
            self.phase = 1.0;
            self.time_in_beat += dt;
            return None;
        }
        let fraction = ((1.0 - self.phase) / dphase).clamp(0.0, 1.0);
        self.phase = if self.phase >= 1.0 { 0.0 } else { (next - 1.0).max(0.0) };
        self.beats += 1;
        self.beat_period = 60.0 / heart_rate_bpm;
        self.time_in_beat = self.phase * self.beat_period;
        Some(fraction)
    }

    /// Steps of `dt` until the clock fires (the step that starts the next
    /// beat counted), as the explicit schemes step it; `None` past `max_steps`.
    pub fn steps_to_next_beat(self, dt: f64, heart_rate_bpm: f64, max_steps: u64) -> Option<u64> {
        let mut c = self;
        let dphase = Self::phase_step(dt, heart_rate_bpm);
        (1..=max_steps).find(|_| c.advance_with(dt, dphase, heart_rate_bpm).is_some())
    }

    /// Ends the current beat exactly (used by schemes that step to beat ends).
    pub fn fire(&mut self, heart_rate_bpm: f64) {
        self.phase = 0.0;
        self.time_in_beat = 0.0;
        self.beats += 1;
        self.beat_period = 60.0 / heart_rate_bpm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_peaks_at_c_and_follows_bazett() {
        let g = DriverShape::gaussian(0.27);
        assert!((g.activation(0.27, 0.75) - 1.0).abs() < 1e-15);
        // At 120 bpm (T = 0.5 s) the peak moves to 0.27·√(0.5/0.75).
        let t_peak = 0.27 * (0.5f64 / 0.75).sqrt();
        assert!((g.activation(t_peak, 0.5) - 1.0).abs() < 1e-15);
        assert!(g.activation(0.27, 0.5) < 0.999);
    }

    #[test]
    fn clock_keeps_phase_across_rate_change() {
        let mut clock = BeatClock::new(60.0);
        for _ in 0..500 {
            clock.advance(1e-3, 60.0);
        }
        let phase = clock.phase;
        clock.advance(1e-3, 120.0);
        assert!((clock.phase - phase - 2e-3).abs() < 1e-12);
        assert_eq!(clock.beats, 0);
    }

    #[test]
    fn a_beat_is_refractory_for_a_fifth_of_the_previous_period() {
        // A 2-s beat, then 10 ms into the next the rate jumps to 240 bpm
        // (0.25 s): the phase reaches 1 at ≈ 0.255 s but the beat waits
        // until 0.2·2 s = 0.4 s.
        let dt = 1e-3;
        let mut clock = BeatClock::new(30.0);
        let mut t = 0.0;
        while clock.beats == 0 {
            clock.advance(dt, 30.0);
            t += dt;
        }
        assert!((t - 2.0).abs() < 1.5 * dt, "{t}");
        assert!((clock.beat_period - 2.0).abs() < 1e-12);
        let start = t;
        for _ in 0..10 {
            clock.advance(dt, 30.0);
            t += dt;
        }
        while clock.beats == 1 {
            clock.advance(dt, 240.0);
            t += dt;
            assert!(clock.phase <= 1.0);
        }
        let waited = t - start;
        assert!((waited - 0.4).abs() < 1.5 * dt, "next beat after {waited} s (phase reached 1 at ≈ 0.255 s)");
        // The new beat starts at phase 0 with the period of the new rate.
        assert!(clock.phase < 1e-9 && (clock.beat_period - 0.25).abs() < 1e-12);
        // At a steady rate nothing changes: a 240 bpm beat lasts 0.25 s.
        let before = t;
        while clock.beats == 2 {
            clock.advance(dt, 240.0);
            t += dt;
        }
        assert!((t - before - 0.25).abs() < 1.5 * dt, "{}", t - before);
    }
}
