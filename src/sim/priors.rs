//! Physiological priors of the fittable parameters: for each, a plausible
//! range and a spread around the healthy adult (the model's own healthy
//! set, whose values come from the literature its docs cite). A fit with
//! priors ([`super::fit`]) minimises the target error plus
//! ```text
//! ½ Σ_k ((u_k − μ_k)/σ_k)²,  u_k = ln p_k (log axis) or p_k (linear axis)
//! μ_k = ln p_k,healthy (or p_k,healthy), σ_k the spread below,
//! u_k kept within [ln(f_lo·p_healthy), ln(f_hi·p_healthy)] (or [lo, hi])
//! ```
//! so the answer is the most probable patient (maximum a posteriori), not
//! just any parameter set that shows the read-outs. The numbers and their
//! sources are in docs/fitting.md.

/// How a parameter moves in a fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axis {
    /// u = ln p: a positive parameter moved by factors.
    Log,
    /// u = p / step: a parameter that may be zero or negative (an intercept
    /// volume), moved in steps of `step` (its prior spread).
    Linear {
        /// The unit of u, in the parameter's unit.
        step: f64,
    },
}

impl Axis {
    /// The unknown of a value.
    pub fn to_u(self, p: f64) -> f64 {
        match self {
            Axis::Log => p.ln(),
            Axis::Linear { step } => p / step,
        }
    }

    /// The value of an unknown.
    pub fn from_u(self, u: f64) -> f64 {
        match self {
            Axis::Log => u.exp(),
            Axis::Linear { step } => u * step,
        }
    }

    /// A spread of u in the parameter's unit at `value` (first order).
    pub fn spread(self, value: f64, sd_u: f64) -> f64 {
        match self {
            Axis::Log => value * sd_u,
            Axis::Linear { step } => step * sd_u,
        }
    }
}

/// A parameter's prior.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// The healthy adult's value (the prior's centre).
    pub centre: f64,
    /// How it moves (and so what `sd` means).
    pub axis: Axis,
    /// Spread: of ln p (log axis), or in the parameter's unit (linear).
    pub sd: f64,
    /// Plausible range, lower end (parameter's unit).
    pub min: f64,
    /// Plausible range, upper end.
    pub max: f64,
    /// What the numbers rest on (docs/fitting.md gives the references).
    pub basis: &'static str,
}

impl Prior {
    /// The prior's spread in u.
    pub fn sd_u(&self) -> f64 {
        match self.axis {
            Axis::Log => self.sd,
            Axis::Linear { step } => self.sd / step,
        }
    }
}

/// One row of the prior table: which parameters it covers (the path's end,
/// or the whole path), its axis, spread, range (factors of the healthy value
/// on a log axis; healthy value plus offsets on a linear one) and basis.
struct Row {
    suffix: &'static str,
    /// The row covers exactly the path `suffix`, not every path ending so.
    exact: bool,
    log: bool,
    sd: f64,
    lo: f64,
    hi: f64,
    basis: &'static str,
}

const fn log(suffix: &'static str, sd: f64, lo: f64, hi: f64, basis: &'static str) -> Row {
    Row { suffix, exact: false, log: true, sd, lo, hi, basis }
}

/// A log row for exactly one path (a short compartment name such as `p`
/// would otherwise also end `pp.compliance`).
const fn log_exact(path: &'static str, sd: f64, lo: f64, hi: f64, basis: &'static str) -> Row {
    Row { suffix: path, exact: true, log: true, sd, lo, hi, basis }
}

const fn linear(suffix: &'static str, sd: f64, lo: f64, hi: f64, basis: &'static str) -> Row {
    Row { suffix, exact: false, log: false, sd, lo, hi, basis }
}

/// The table, most specific first (the first row whose suffix ends the
/// path applies). Log rows: sd of ln p, range × healthy. Linear rows: sd in
/// ml, range healthy + [lo, hi] ml.
const ROWS: &[Row] = &[
    log(
        "stressed_volume",
        0.15,
        0.6,
        1.8,
        "stressed volume ≈ 20–30 % of blood volume, 1.3–1.8 l (Magder 2016; Gelman 2008)",
    ),
    // The blood volume carries the stressed volume's prior: ±15 % of ≈ 1.9 l
    // stressed blood is ±285 ml, ≈ 5.5 % of 5.3 l (the unstressed part the
    // venous tone sets, which the reflex models' effectors hold).
    log(
        "blood.total_volume",
        0.055,
        0.8,
        1.3,
        "blood volume 65–75 ml/kg (Nadler 1962); spread as the stressed volume's",
    ),
    log("sys.resistance", 0.25, 0.4, 3.0, "SVR 800–1600 dyn·s·cm⁻⁵ at rest, up to ×2–3 in heart failure"),
    log("sp.resistance", 0.25, 0.4, 3.0, "splanchnic arteriolar resistance, as the SVR"),
    log("ep.resistance", 0.25, 0.4, 3.0, "extrasplanchnic arteriolar resistance, as the SVR"),
    log("pul.resistance", 0.30, 0.4, 6.0, "PVR 0.5–2.5 Wood units, up to ×6 in pulmonary hypertension"),
    log("lv.ees", 0.35, 0.15, 3.0, "LV Ees 2.3 ± 1.0 mmHg/ml, 0.5–1 in systolic failure (Chen 2001; Senzaki 1996)"),
    log("rv.ees", 0.35, 0.2, 3.0, "RV Ees ≈ a third of the LV's, same spread"),
    linear("lv.v0", 30.0, -40.0, 250.0, "remodelling: LV EDV 100–200 ml healthy (Maceira 2006), 200–400 ml dilated"),
    linear("rv.v0", 30.0, -40.0, 250.0, "remodelling: RV EDV 120–240 ml healthy (Maceira 2006), larger dilated"),
    linear(
        "pcd.v0",
        50.0,
        -50.0,
        400.0,
        "the pericardium enlarges with a chronically dilated heart (Freeman & LeWinter 1984)",
    ),
    log("lv.eed", 0.40, 0.25, 6.0, "EDPVR stiffness: EDP 8–12 mmHg healthy, > 15 in diastolic failure (Zile 2004)"),
    log("rv.eed", 0.40, 0.25, 6.0, "EDPVR stiffness, as the LV's"),
    log("lv.p0", 0.40, 0.25, 6.0, "EDPVR scale, as Eed"),
    log("rv.p0", 0.40, 0.25, 6.0, "EDPVR scale, as Eed"),
    log(".lambda", 0.25, 0.5, 2.5, "EDPVR exponent k ≈ 0.01–0.05 /ml (Klotz 2006)"),
    // A healthy aortic valve's resistance is nil (or nearly): a stenosis adds
    // to it, so it moves on a linear axis from the healthy value upwards.
    linear(
        "av.resistance",
        0.05,
        0.0,
        0.5,
        "aortic stenosis: a mean gradient ≥ 40 mmHg at ≈ 250 ml/s of systolic flow is ≥ 0.16 mmHg·s/ml (Baumgartner 2017)",
    ),
    log(
        "ao.compliance",
        0.30,
        0.25,
        2.5,
        "total arterial compliance 1–2 ml/mmHg, lower with age and hypertension (Chemla 1998)",
    ),
    log("sa.compliance", 0.30, 0.25, 2.5, "arterial compliance, as the aorta's"),
    // Ursino's peripheral arterial compartment holds most of its arterial
    // compliance (3.72 of 4.0 ml/mmHg): it stiffens with the large arteries.
    log_exact("p.compliance", 0.30, 0.25, 2.5, "peripheral arterial compliance, as the aorta's"),
    log(
        "sa_p.resistance",
        0.35,
        0.5,
        3.0,
        "proximal aortic characteristic impedance, raised up to ×2–3 in systolic hypertension (Mitchell 2003)",
    ),
    log(".compliance", 0.30, 0.3, 3.0, "vessel compliance, ±30 %"),
    log(".resistance", 0.30, 0.3, 5.0, "resistance, ±30 %"),
    log("_basal", 0.35, 0.2, 5.0, "reflex effector's basal value, as its target"),
];

/// The first row of the table that covers `path`.
fn row_for(path: &str) -> Option<&'static Row> {
    ROWS.iter().find(|r| if r.exact { path == r.suffix } else { path.ends_with(r.suffix) })
}

/// The generic prior of any other positive parameter.
const GENERIC: Row = log("", 0.5, 0.1, 10.0, "no specific knowledge: a factor of 1.6 either way");

/// The prior of `path`, centred on the healthy value `healthy`, its range
/// within the parameter's allowed `[allowed_min, allowed_max]`. `None` when
/// the parameter cannot have one (a signed parameter with no linear row, or
/// a log row on a healthy value that is not positive).
pub fn prior_for(path: &str, healthy: f64, allowed_min: f64, allowed_max: f64) -> Option<Prior> {
    let row = row_for(path).unwrap_or(&GENERIC);
    if !healthy.is_finite() {
        return None;
    }
    let (axis, min, max) = if row.log {
        if healthy <= 0.0 {
            return None;
        }
        (Axis::Log, healthy * row.lo, healthy * row.hi)
    } else {
        (Axis::Linear { step: row.sd }, healthy + row.lo, healthy + row.hi)
    };
    let (min, max) = (min.max(allowed_min), max.min(allowed_max));
    if min.is_nan() || max.is_nan() || min >= max || (row.log && min <= 0.0) {
        return None;
    }
    Some(Prior { centre: healthy.clamp(min, max), axis, sd: row.sd, min, max, basis: row.basis })
}

/// End-diastolic pressures \[mmHg\] a left ventricle's EDPVR must be able
/// to give: from a dry, compliant ventricle (2 mmHg) to restrictive
/// filling (40 mmHg); healthy 8–12 (Zile et al. 2004).
pub const PLAUSIBLE_LV_EDP_MMHG: (f64, f64) = (2.0, 40.0);
/// The right ventricle's: 1 mmHg to RV failure's 20 mmHg (healthy 2–8).
pub const PLAUSIBLE_RV_EDP_MMHG: (f64, f64) = (1.0, 20.0);

/// For an EDPVR stiffness or scale (`lv.eed`, `lv.p0`, `rv.eed`, `rv.p0`):
/// the read-out of the filling pressure it sets and that pressure's
/// plausible range.
pub fn filling_pressure(path: &str) -> Option<(&'static str, (f64, f64))> {
    let tail = path.rsplit('.').next().unwrap_or(path);
    if tail != "eed" && tail != "p0" {
        return None;
    }
    let chamber = path.strip_suffix(tail)?.strip_suffix('.')?;
    match chamber.rsplit('.').next() {
        Some("lv") => Some(("edp_mmhg", PLAUSIBLE_LV_EDP_MMHG)),
        Some("rv") => Some(("rv_edp_mmhg", PLAUSIBLE_RV_EDP_MMHG)),
        _ => None,
    }
}

/// `prior` of an EDPVR stiffness or scale, its range widened to every
/// value that puts the healthy model's filling pressure `healthy_edp`
/// within `plausible` (then kept within the allowed range):
/// ```text
/// at a fixed volume the EDPVR's pressure is proportional to its stiffness
/// (P = Eed·(V − V0)) or scale (P = P0·(e^{λ(V − V0)} − 1)), so
/// range = centre × [min(f_lo, EDP_lo/EDP_h), max(f_hi, EDP_hi/EDP_h)]
/// ```
/// A model whose healthy EDPVR is physiological (EDP_h ≈ 8 mmHg) keeps the
/// table's factors; one whose healthy ventricle fills at under 1 mmHg
/// (`six`, `three`) may stiffen to a real ventricle's 15 mmHg. The centre
/// and spread stay the healthy model's. A healthy EDP that is not positive
/// (a ventricle whose read-out includes a septum's or pericardium's
/// pressure) leaves the prior as it is.
pub fn widen_to_filling_pressure(
    mut prior: Prior,
    healthy_edp: f64,
    plausible: (f64, f64),
    allowed_min: f64,
    allowed_max: f64,
) -> Prior {
    if prior.axis != Axis::Log || !(healthy_edp.is_finite() && healthy_edp > 0.0) {
        return prior;
    }
    let min = prior.min.min(prior.centre * plausible.0 / healthy_edp).max(allowed_min);
    let max = prior.max.max(prior.centre * plausible.1 / healthy_edp).min(allowed_max);
    if min > 0.0 && min < max {
        prior.min = min;
        prior.max = max;
    }
    prior
}

/// Whether `path` may be fitted on a linear axis (it may be zero or negative).
pub fn has_linear_prior(path: &str) -> bool {
    row_for(path).is_some_and(|r| !r.log)
}

/// A target's typical measurement error (one SD, in the metric's unit), for
/// the uncertainty of the fitted parameters: cuff pressures ±5 mmHg (the
/// AAMI/ISO 81060-2 limit), heart rate ±2 bpm, echo EF ±5 points, volumes
/// ±10 %, invasive pressures ±2 mmHg, cardiac output ±10 % (thermodilution).
pub fn measurement_sd(key: &str, value: f64) -> f64 {
    let relative = |f: f64| (f * value.abs()).max(1e-6);
    match key {
        "sbp_mmhg" | "dbp_mmhg" | "map_mmhg" | "ao_p_mean_mmhg" | "ao_p_amp_mmhg" | "pp_mmhg" => 5.0,
        "hr_bpm" => 2.0,
        "ef" | "rv_ef" => 0.05,
        "edp_mmhg" | "cvp_mmhg" | "pawp_mmhg" | "rv_edp_mmhg" | "pu_p_mean_mmhg" | "vc_p_mean_mmhg" => 2.0,
        "pa_p_mean_mmhg" | "pa_p_amp_mmhg" => 3.0,
        k if k.ends_with("_ml") || k == "co_l_min" => relative(0.10),
        k if k.ends_with("_mmhg") => relative(0.05).max(2.0),
        _ => relative(0.05),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_table_picks_the_most_specific_row() {
        let sv = prior_for("stressed_volume", 1500.0, 10.0, 6000.0).unwrap();
        assert_eq!((sv.min, sv.max, sv.axis), (900.0, 2700.0, Axis::Log));
        let v0 = prior_for("lv.v0", 0.0, -500.0, 2000.0).unwrap();
        assert_eq!((v0.min, v0.max, v0.axis), (-40.0, 250.0, Axis::Linear { step: 30.0 }));
        assert!(prior_for("lv.vd", 0.0, -500.0, 2000.0).is_none(), "a zero value on a log row has no prior");
        let ao = prior_for("ao.compliance", 1.0, 0.01, 10000.0).unwrap();
        assert_eq!((ao.min, ao.max), (0.25, 2.5));
    }

    #[test]
    fn an_edpvr_range_reaches_the_plausible_filling_pressures() {
        assert_eq!(filling_pressure("lv.eed"), Some(("edp_mmhg", PLAUSIBLE_LV_EDP_MMHG)));
        assert_eq!(filling_pressure("rv.p0"), Some(("rv_edp_mmhg", PLAUSIBLE_RV_EDP_MMHG)));
        assert_eq!(filling_pressure("lv.ees"), None);
        assert_eq!(filling_pressure("la.p0"), None);
        // six's healthy ventricle fills at 0.5 mmHg: its Eed may rise ×80 (to 40 mmHg), not only ×6.
        let eed = prior_for("lv.eed", 0.0025, 1e-5, 1000.0).unwrap();
        let wide = widen_to_filling_pressure(eed.clone(), 0.5, PLAUSIBLE_LV_EDP_MMHG, 1e-5, 1000.0);
        assert!((wide.max - 0.0025 * 80.0).abs() < 1e-15 && wide.min == eed.min, "{wide:?}");
        assert_eq!((wide.centre, wide.sd), (eed.centre, eed.sd));
        // A physiological healthy EDP (8 mmHg) keeps the table's ×0.25 – ×6.
        let same = widen_to_filling_pressure(eed.clone(), 8.0, PLAUSIBLE_LV_EDP_MMHG, 1e-5, 1000.0);
        assert_eq!((same.min, same.max), (eed.min, eed.max));
        // The allowed range still bounds it; a negative healthy EDP changes nothing.
        assert_eq!(widen_to_filling_pressure(eed.clone(), 0.5, PLAUSIBLE_LV_EDP_MMHG, 1e-5, 0.1).max, 0.1);
        assert_eq!(widen_to_filling_pressure(eed.clone(), -0.2, PLAUSIBLE_LV_EDP_MMHG, 1e-5, 1000.0), eed);
    }
}
