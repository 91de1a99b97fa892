//! Heldt's arterial (ABR) and cardiopulmonary (CPR) reflexes (Heldt 2004
//! ch. 3, CVSim `reflex.c`; restated in docs/models/heldt.md, "Reflexes").
//!
//! ```text
//! sensed   P_A  = P_a + k_cs·sin α(t)            (carotid offset, k_cs = −18.45 mmHg)
//!          P_CP = P_J − P_th                     (caval-junction transmural pressure)
//! average  each pressure's mean over 0.0625-s bins, then the mean of the
//!          last 4 bins (0.25 s), updated at 16 Hz
//! error    e_A  = 18·atan((P̄_A − SP_A)/18),   e_CP = 5·atan((P̄_CP − SP_CP)/5)
//! filter   x[n] = Σ_k h[k]·e[n − k]   over a 60-s history at 16 Hz, h a
//!          triangular impulse response (delay, peak, end) of unit area,
//!          sampled every 0.0625 s and shifted 3 samples earlier
//! effect   I     = I0 + G_s·x_β(e_A) + G_p·x_para(e_A)            (heart period)
//!          Ces   = Ces0 + G_Ces·x_β(e_A)   (LV, RV; taken at beat onset,
//!                                             floors 0.3 / 0.01 ml/mmHg)
//!          R_x1  = R0 + G_R,A·x_αR(e_A) + G_R,CP·x_αR(e_CP)         (each bed)
//!          V0_x  = V0,0 + G_V,A·x_αV(e_A) + G_V,CP·x_αV(e_CP)       (each bed's veins)
//! ```
//! e < 0 (pressure below its set point) shortens I, lowers Ces, raises R and
//! lowers V0: G_s, G_p, G_Ces, G_V > 0, G_R < 0. The heart period sets the
//! rate at which the beat clock's phase grows (dφ/dt = 1/I(t): an integral
//! pulse-frequency-modulation pacemaker, a beat firing when φ reaches 1);
//! the systole Ts = 0.3·√T is latched at each beat's onset.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// The reflex's sample interval \[s\] (16 Hz).
pub const REFLEX_INTERVAL_S: f64 = 0.0625;
/// History the impulse responses reach over \[s\].
pub const REFLEX_HISTORY_S: f64 = 60.0;
/// Samples the impulse responses are shifted earlier by.
const SHIFT: usize = 3;

/// A triangular impulse response: zero until `delay`, peaking at `peak`,
/// zero again from `end` \[s\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Triangle {
    /// Delay \[s\].
    pub delay: f64,
    /// Peak time \[s\].
    pub peak: f64,
    /// End \[s\].
    pub end: f64,
}

impl Triangle {
    /// Its samples at 16 Hz (shifted 3 earlier), normalised to sum 1.
    pub fn kernel(&self) -> Vec<f64> {
        let shape = |t: f64| {
            if t <= self.delay || t >= self.end {
                0.0
            } else if t <= self.peak {
                (t - self.delay) / (self.peak - self.delay).max(1e-9)
            } else {
                (self.end - t) / (self.end - self.peak).max(1e-9)
            }
        };
        let n = ((self.end / REFLEX_INTERVAL_S).ceil() as usize + 1).min(history_len());
        let mut h: Vec<f64> = (0..n).map(|k| shape((k + SHIFT) as f64 * REFLEX_INTERVAL_S)).collect();
        let sum: f64 = h.iter().sum();
        if sum > 0.0 {
            h.iter_mut().for_each(|x| *x /= sum);
        } else if let Some(first) = h.first_mut() {
            *first = 1.0;
        }
        h
    }

    fn validate(&self, name: &str) -> Result<(), String> {
        let ok = self.delay >= 0.0 && self.peak > self.delay && self.end > self.peak && self.end <= REFLEX_HISTORY_S;
        if ok {
            Ok(())
        } else {
            Err(format!(
                "{name}: impulse response needs 0 ≤ delay < peak < end ≤ {REFLEX_HISTORY_S} s, got {} / {} / {}",
                self.delay, self.peak, self.end
            ))
        }
    }
}

/// Samples kept in the error history.
pub fn history_len() -> usize {
    (REFLEX_HISTORY_S / REFLEX_INTERVAL_S).round() as usize
}

/// One vascular bed the reflex acts on: its arteriolar resistance and its veins.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReflexBed {
    /// Connection whose resistance is controlled (`r_sp1`).
    pub resistance: String,
    /// Compartment whose unstressed volume is controlled (`sp`).
    pub veins: String,
    /// ABR gain on V0 \[ml/mmHg\].
    pub g_v_arterial: f64,
    /// CPR gain on V0 \[ml/mmHg\].
    pub g_v_cardiopulmonary: f64,
}

/// Heldt's reflex.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeldtReflex {
    /// 1: on, 0: effectors frozen.
    pub enabled: f64,
    /// Arterial baroreflex on (1) / off (0).
    pub arterial: f64,
    /// Cardiopulmonary reflex on (1) / off (0).
    pub cardiopulmonary: f64,
    /// Arterial compartment sensed (`a`).
    pub arterial_sensed: String,
    /// External pressure subtracted from the junction pressure (`thorax`).
    pub thoracic_pressure: String,
    /// ABR set point SP_A \[mmHg\].
    pub set_point_arterial: f64,
    /// CPR set point SP_CP \[mmHg\].
    pub set_point_cardiopulmonary: f64,
    /// ABR error scale \[mmHg\] (18).
    pub scale_arterial: f64,
    /// CPR error scale \[mmHg\] (5).
    pub scale_cardiopulmonary: f64,
    /// Carotid offset at 90° \[mmHg\] (−18.45).
    pub carotid_offset: f64,
    /// Nominal heart period I0 \[s\].
    pub period: f64,
    /// Sympathetic heart-period gain G_s \[s/mmHg\].
    pub g_period_sympathetic: f64,
    /// Parasympathetic heart-period gain G_p \[s/mmHg\].
    pub g_period_parasympathetic: f64,
    /// LV end-systolic compliance gain \[ml/mmHg²\].
    pub g_ces_lv: f64,
    /// RV end-systolic compliance gain \[ml/mmHg²\].
    pub g_ces_rv: f64,
    /// ABR resistance gain \[PRU/mmHg\], every bed.
    pub g_r_arterial: f64,
    /// CPR resistance gain \[PRU/mmHg\], every bed.
    pub g_r_cardiopulmonary: f64,
    /// Parasympathetic impulse response.
    pub para: Triangle,
    /// β-sympathetic impulse response.
    pub beta: Triangle,
    /// α-sympathetic (resistance) impulse response.
    pub alpha_r: Triangle,
    /// α-sympathetic (venous tone) impulse response.
    pub alpha_v: Triangle,
    /// The beds.
    pub beds: Vec<ReflexBed>,
    /// LV chamber (`lv`).
    pub lv: String,
    /// RV chamber (`rv`).
    pub rv: String,
}

/// LV end-systolic compliance floor \[ml/mmHg\].
pub const CES_FLOOR_LV: f64 = 0.3;
/// RV end-systolic compliance floor \[ml/mmHg\].
pub const CES_FLOOR_RV: f64 = 0.01;

macro_rules! params {
    ($($key:literal, $field:ident, $label:literal, $unit:expr, $scale:expr, $lo:expr, $hi:expr;)*) => {
        /// Parameters a user may set (`NAME.KEY`), with units and ranges.
        pub const HELDT_REFLEX_PARAMS: &[ParamInfo] = &[
            $(ParamInfo::new($key, $label, $unit, $scale).range($lo, $hi),)*
        ];
        impl HeldtReflex {
            pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
                match key {
                    $($key => Some(&mut self.$field),)*
                    _ => self.timing_mut(key),
                }
            }
        }
    };
}

params! {
    "enabled", enabled, "Reflex on (1) / frozen (0)", Unit::Switch, ParamScale::NonNegative, 0.0, 1.0;
    "arterial", arterial, "Arterial baroreflex (1 on, 0 off)", Unit::Switch, ParamScale::NonNegative, 0.0, 1.0;
    "cardiopulmonary", cardiopulmonary, "Cardiopulmonary reflex (1 on, 0 off)", Unit::Switch, ParamScale::NonNegative, 0.0, 1.0;
    "set_point_arterial", set_point_arterial, "ABR set point", Unit::Pressure, ParamScale::Positive, 20.0, 200.0;
    "set_point_cardiopulmonary", set_point_cardiopulmonary, "CPR set point", Unit::Pressure, ParamScale::Any, -10.0, 30.0;
    "scale_arterial", scale_arterial, "ABR error scale", Unit::Pressure, ParamScale::Positive, 1.0, 100.0;
    "scale_cardiopulmonary", scale_cardiopulmonary, "CPR error scale", Unit::Pressure, ParamScale::Positive, 0.5, 50.0;
    "carotid_offset", carotid_offset, "Carotid hydrostatic offset at 90°", Unit::Pressure, ParamScale::Any, -50.0, 0.0;
    "period", period, "Nominal heart period I0", Unit::Time, ParamScale::Positive, 0.3, 2.0;
    "g_period_sympathetic", g_period_sympathetic, "Heart-period gain, sympathetic", Unit::Ratio, ParamScale::NonNegative, 0.0, 0.1;
    "g_period_parasympathetic", g_period_parasympathetic, "Heart-period gain, parasympathetic", Unit::Ratio, ParamScale::NonNegative, 0.0, 0.1;
    "g_ces_lv", g_ces_lv, "LV end-systolic compliance gain", Unit::Ratio, ParamScale::NonNegative, 0.0, 0.1;
    "g_ces_rv", g_ces_rv, "RV end-systolic compliance gain", Unit::Ratio, ParamScale::NonNegative, 0.0, 0.1;
    "g_r_arterial", g_r_arterial, "Bed resistance gain, ABR", Unit::Ratio, ParamScale::Any, -1.0, 0.0;
    "g_r_cardiopulmonary", g_r_cardiopulmonary, "Bed resistance gain, CPR", Unit::Ratio, ParamScale::Any, -1.0, 0.0;
}

impl HeldtReflex {
    fn timing_mut(&mut self, key: &str) -> Option<&mut f64> {
        let (name, part) = key.rsplit_once('_')?;
        let t = match name {
            "para" => &mut self.para,
            "beta" => &mut self.beta,
            "alpha_r" => &mut self.alpha_r,
            "alpha_v" => &mut self.alpha_v,
            _ => {
                // Bed V0 gains: `g_v_arterial_sp`, `g_v_cardiopulmonary_sp`.
                let (which, bed) = if let Some(b) = key.strip_prefix("g_v_arterial_") {
                    (0, b)
                } else if let Some(b) = key.strip_prefix("g_v_cardiopulmonary_") {
                    (1, b)
                } else {
                    return None;
                };
                let b = self.beds.iter_mut().find(|x| x.veins == bed)?;
                return Some(if which == 0 { &mut b.g_v_arterial } else { &mut b.g_v_cardiopulmonary });
            }
        };
        match part {
            "delay" => Some(&mut t.delay),
            "peak" => Some(&mut t.peak),
            "end" => Some(&mut t.end),
            _ => None,
        }
    }

    /// Every parameter (key, info, value): the table above, the impulse
    /// responses' times and the beds' V0 gains.
    pub fn params(&self) -> Vec<(String, ParamInfo, f64)> {
        let mut copy = self.clone();
        let mut out: Vec<(String, ParamInfo, f64)> = HELDT_REFLEX_PARAMS
            .iter()
            .filter_map(|i| copy.param_mut(i.key).map(|v| (i.key.to_string(), *i, *v)))
            .collect();
        let time =
            ParamInfo::new("time", "Impulse response time", Unit::Time, ParamScale::NonNegative).range(0.0, 60.0);
        for (name, t) in
            [("para", self.para), ("beta", self.beta), ("alpha_r", self.alpha_r), ("alpha_v", self.alpha_v)]
        {
            for (part, v) in [("delay", t.delay), ("peak", t.peak), ("end", t.end)] {
                out.push((format!("{name}_{part}"), time, v));
            }
        }
        let gain = ParamInfo::new("gain", "Venous unstressed-volume gain", Unit::Ratio, ParamScale::NonNegative)
            .range(0.0, 500.0);
        for b in &self.beds {
            out.push((format!("g_v_arterial_{}", b.veins), gain, b.g_v_arterial));
            out.push((format!("g_v_cardiopulmonary_{}", b.veins), gain, b.g_v_cardiopulmonary));
        }
        out
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), String> {
        for (key, info, v) in self.params() {
            info.check(v).map_err(|m| format!("{key}: {m}"))?;
        }
        for (k, v) in
            [("enabled", self.enabled), ("arterial", self.arterial), ("cardiopulmonary", self.cardiopulmonary)]
        {
            if v != 0.0 && v != 1.0 {
                return Err(format!("{k} must be 0 or 1, got {v}"));
            }
        }
        self.para.validate("para")?;
        self.beta.validate("beta")?;
        self.alpha_r.validate("alpha_r")?;
        self.alpha_v.validate("alpha_v")?;
        Ok(())
    }

    /// The error of a sensed mean against a set point and scale.
    #[inline]
    pub fn error(mean: f64, set_point: f64, scale: f64) -> f64 {
        scale * ((mean - set_point) / scale).atan()
    }
}

/// The reflex's running memory: 16-Hz bins, the 4-bin means, the error
/// histories (newest first).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HeldtReflexState {
    /// Time gathered in the current bin \[s\].
    pub bin_time: f64,
    /// ∫P dt in the current bin (arterial, CP).
    pub bin_sum: [f64; 2],
    /// The last 4 bin means (arterial, CP).
    pub bins: [[f64; 4]; 2],
    /// Bins filled so far (≤ 4).
    pub filled: usize,
    /// Error histories e_A, e_CP, newest first, `history_len` long.
    pub errors: [std::collections::VecDeque<f64>; 2],
    /// Filtered signals x: para(A), β(A), αR(A), αR(CP), αV(A), αV(CP).
    pub x: [f64; 6],
    /// Beats counted at the last Ces update.
    pub beats: u64,
}

impl HeldtReflexState {
    /// Adds a sample of `dt` s; returns true when a 16-Hz bin closed (the
    /// errors then hold a new sample).
    pub fn sample(&mut self, law: &HeldtReflex, p_a: f64, p_cp: f64, dt: f64) -> bool {
        self.bin_sum[0] += p_a * dt;
        self.bin_sum[1] += p_cp * dt;
        self.bin_time += dt;
        if self.bin_time < REFLEX_INTERVAL_S - 0.5 * dt {
            return false;
        }
        let n = history_len();
        for k in 0..2 {
            let mean = self.bin_sum[k] / self.bin_time;
            self.bins[k].rotate_right(1);
            self.bins[k][0] = mean;
        }
        self.filled = (self.filled + 1).min(4);
        self.bin_sum = [0.0; 2];
        self.bin_time = 0.0;
        let avg = |b: &[f64; 4], f: usize| b[..f.max(1)].iter().sum::<f64>() / f.max(1) as f64;
        let e_a = law.arterial
            * HeldtReflex::error(avg(&self.bins[0], self.filled), law.set_point_arterial, law.scale_arterial);
        let e_cp = law.cardiopulmonary
            * HeldtReflex::error(
                avg(&self.bins[1], self.filled),
                law.set_point_cardiopulmonary,
                law.scale_cardiopulmonary,
            );
        for (k, e) in [e_a, e_cp].into_iter().enumerate() {
            if self.errors[k].len() < n {
                self.errors[k].resize(n, 0.0);
            }
            self.errors[k].pop_back();
            self.errors[k].push_front(e);
        }
        true
    }

    /// Recomputes the filtered signals from the histories.
    pub fn filter(&mut self, kernels: &[Vec<f64>; 4]) {
        let conv = |h: &Vec<f64>, e: &std::collections::VecDeque<f64>| h.iter().zip(e.iter()).map(|(a, b)| a * b).sum();
        let [para, beta, alpha_r, alpha_v] = kernels;
        self.x = [
            conv(para, &self.errors[0]),
            conv(beta, &self.errors[0]),
            conv(alpha_r, &self.errors[0]),
            conv(alpha_r, &self.errors[1]),
            conv(alpha_v, &self.errors[0]),
            conv(alpha_v, &self.errors[1]),
        ];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_have_unit_area_and_peak_where_asked() {
        let t = Triangle { delay: 2.5, peak: 3.5, end: 15.0 };
        let h = t.kernel();
        assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let argmax = h.iter().enumerate().fold((0, 0.0), |b, (k, &x)| if x > b.1 { (k, x) } else { b }).0;
        // Peak 3.5 s = 56 samples, shifted 3 earlier.
        assert_eq!(argmax, 56 - 3);
    }

    #[test]
    fn error_saturates() {
        assert!((HeldtReflex::error(91.0, 91.0, 18.0)).abs() < 1e-15);
        assert!(HeldtReflex::error(1000.0, 91.0, 18.0) < 18.0 * std::f64::consts::FRAC_PI_2);
        assert!((HeldtReflex::error(92.0, 91.0, 18.0) - 18.0 * (1.0f64 / 18.0).atan()).abs() < 1e-15);
    }
}
