//! A 1D arterial network as data: the JSON format of `assets/arteries/*.json`.
//!
//! Clinical units in the file (mm, mmHg, ml/s, mmHg·s/ml, ml/mmHg, kPa, mPa·s); the
//! solver converts to SI once ([`crate::sim::units`]). Vessels join at numbered nodes:
//! the inlet vessel's `from` is no vessel's `to`, a node with more than one vessel is a
//! junction, a vessel whose `to` node has no other vessel needs an `outlet`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::ArteryError;

/// A whole network file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkFile {
    /// Short name (`adan56`).
    pub name: String,
    /// One paragraph: what the network is.
    #[serde(default)]
    pub description: String,
    /// Where the inputs come from.
    #[serde(default)]
    pub source: String,
    /// Blood properties.
    pub blood: Blood,
    /// Network-wide defaults a vessel may override.
    #[serde(default)]
    pub defaults: Defaults,
    /// The inlet condition at the root.
    pub inflow: Inflow,
    /// The vessels.
    pub vessels: Vec<VesselSpec>,
    /// Named probe sites: site → (vessel id, fraction of its length from its start).
    #[serde(default)]
    pub sites: BTreeMap<String, (String, f64)>,
    /// How long a run lasts \[s\] when the inflow is not periodic (a single pulse).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// Blood density and viscosity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Blood {
    /// ρ \[kg/m³\].
    pub rho_kg_m3: f64,
    /// μ \[mPa·s\].
    #[serde(rename = "mu_mPa_s")]
    pub mu_mpa_s: f64,
}

/// Pressure condition at a junction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JunctionLaw {
    /// Continuity of total pressure P + ½ρu² (Boileau et al. 2015, the default).
    #[default]
    Total,
    /// Continuity of static pressure P (openBF).
    Static,
}

/// Network-wide defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Defaults {
    /// Velocity-profile exponent ζ (friction K_R = 2π(ζ+2)μ/ρ).
    pub zeta: f64,
    /// Momentum-flux coefficient α.
    pub alpha: f64,
    /// Pressure at which the radii are given \[mmHg\].
    #[serde(rename = "p_ref_mmHg")]
    pub p_ref_mmhg: f64,
    /// Target grid spacing \[mm\].
    pub dx_mm: f64,
    /// Junction pressure law.
    pub junction: JunctionLaw,
    /// Uniform initial pressure \[mmHg\]; without it, mean inflow × total resistance
    /// (periodic inflows into resistive outlets) or `p_ref_mmHg`.
    #[serde(rename = "p_init_mmHg")]
    pub p_init_mmhg: Option<f64>,
}

impl Default for Defaults {
    fn default() -> Self {
        Self { zeta: 2.0, alpha: 1.0, p_ref_mmhg: 0.0, dx_mm: 2.5, junction: JunctionLaw::Total, p_init_mmhg: None }
    }
}

/// The condition at the root's inlet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Inflow {
    /// Periodic table of flows, linear interpolation (times from 0 to the period).
    Table {
        /// Period \[s\].
        period_s: f64,
        /// Times \[s\], increasing, within \[0, period\].
        t_s: Vec<f64>,
        /// Flows \[ml/s\].
        q_ml_s: Vec<f64>,
    },
    /// Periodic Fourier series Q = mean + Σₙ aₙ sin(2πn t/T + φₙ).
    Fourier {
        /// Period T \[s\].
        period_s: f64,
        /// Mean flow \[ml/s\].
        mean_ml_s: f64,
        /// (aₙ \[ml/s\], φₙ \[rad\]) for n = 1, 2, …
        terms: Vec<(f64, f64)>,
    },
    /// One Gaussian pulse Q = peak · exp(−rate (t − centre)²).
    Gaussian {
        /// Peak flow \[ml/s\].
        peak_ml_s: f64,
        /// Time of the peak \[s\].
        centre_s: f64,
        /// Rate \[1/s²\].
        rate_per_s2: f64,
    },
    /// Constant flow reached by a half-cosine ramp.
    Constant {
        /// Flow \[ml/s\].
        q_ml_s: f64,
        /// Ramp duration \[s\].
        ramp_s: f64,
    },
    /// Prescribed pressure: a half sine above the initial pressure, then the initial pressure.
    PressureHalfSine {
        /// Amplitude \[mmHg\].
        #[serde(rename = "amplitude_mmHg")]
        amplitude_mmhg: f64,
        /// Duration of the half sine \[s\].
        duration_s: f64,
    },
}

impl Inflow {
    /// The period \[s\] of a periodic inlet condition.
    pub fn period(&self) -> Option<f64> {
        match self {
            Self::Table { period_s, .. } | Self::Fourier { period_s, .. } => Some(*period_s),
            _ => None,
        }
    }

    /// Mean flow \[ml/s\] over a period (periodic inflows only).
    pub fn mean_ml_s(&self) -> Option<f64> {
        match self {
            Self::Fourier { mean_ml_s, .. } => Some(*mean_ml_s),
            Self::Table { period_s, t_s, q_ml_s } => {
                let n = 2000;
                Some((0..n).map(|i| self.value(*period_s * (i as f64 + 0.5) / n as f64)).sum::<f64>() / n as f64)
                    .filter(|_| !t_s.is_empty() && !q_ml_s.is_empty())
            }
            _ => None,
        }
    }

    /// Whether the inlet prescribes pressure (else flow).
    pub fn is_pressure(&self) -> bool {
        matches!(self, Self::PressureHalfSine { .. })
    }

    /// The prescribed flow \[ml/s\] (or pressure above the initial one \[mmHg\]) at `t` \[s\].
    pub fn value(&self, t: f64) -> f64 {
        match self {
            Self::Table { period_s, t_s, q_ml_s } => {
                let tau = t.rem_euclid(*period_s);
                table_value(t_s, q_ml_s, *period_s, tau)
            }
            Self::Fourier { period_s, mean_ml_s, terms } => {
                let w = 2.0 * std::f64::consts::PI * t / period_s;
                mean_ml_s
                    + terms.iter().enumerate().map(|(i, (a, phi))| a * ((i + 1) as f64 * w + phi).sin()).sum::<f64>()
            }
            Self::Gaussian { peak_ml_s, centre_s, rate_per_s2 } => {
                peak_ml_s * (-rate_per_s2 * (t - centre_s).powi(2)).exp()
            }
            Self::Constant { q_ml_s, ramp_s } => {
                if t >= *ramp_s {
                    *q_ml_s
                } else {
                    q_ml_s * 0.5 * (1.0 - (std::f64::consts::PI * t / ramp_s).cos())
                }
            }
            Self::PressureHalfSine { amplitude_mmhg, duration_s } => {
                if t < *duration_s && t > 0.0 {
                    amplitude_mmhg * (std::f64::consts::PI * t / duration_s).sin()
                } else {
                    0.0
                }
            }
        }
    }

    fn validate(&self) -> Result<(), ArteryError> {
        let bad = |m: &str| Err(ArteryError::new(format!("inflow: {m}")));
        match self {
            Self::Table { period_s, t_s, q_ml_s } => {
                if !(period_s.is_finite() && *period_s > 0.0) {
                    return bad("period_s must be positive");
                }
                if t_s.len() < 2 || t_s.len() != q_ml_s.len() {
                    return bad("t_s and q_ml_s need the same length, at least 2");
                }
                if t_s.windows(2).any(|w| w[1] <= w[0]) || t_s[0] < 0.0 || t_s[t_s.len() - 1] > *period_s {
                    return bad("t_s must increase within [0, period_s]");
                }
                if q_ml_s.iter().any(|q| !q.is_finite()) {
                    return bad("q_ml_s must be finite");
                }
            }
            Self::Fourier { period_s, mean_ml_s, terms } => {
                if !(period_s.is_finite() && *period_s > 0.0 && mean_ml_s.is_finite()) {
                    return bad("period_s must be positive and mean_ml_s finite");
                }
                if terms.iter().any(|(a, p)| !a.is_finite() || !p.is_finite()) {
                    return bad("terms must be finite");
                }
            }
            Self::Gaussian { peak_ml_s, centre_s, rate_per_s2 } => {
                if !(peak_ml_s.is_finite() && centre_s.is_finite() && rate_per_s2.is_finite() && *rate_per_s2 > 0.0) {
                    return bad("gaussian needs finite peak and centre, positive rate");
                }
            }
            Self::Constant { q_ml_s, ramp_s } => {
                if !(q_ml_s.is_finite() && ramp_s.is_finite() && *ramp_s > 0.0) {
                    return bad("constant needs a finite flow and a positive ramp");
                }
            }
            Self::PressureHalfSine { amplitude_mmhg, duration_s } => {
                if !(amplitude_mmhg.is_finite() && duration_s.is_finite() && *duration_s > 0.0) {
                    return bad("pressure_half_sine needs a finite amplitude and a positive duration");
                }
            }
        }
        Ok(())
    }
}

/// Linear interpolation in a periodic table (wrapping from the last point to the first).
fn table_value(t_s: &[f64], q: &[f64], period: f64, tau: f64) -> f64 {
    let n = t_s.len();
    let i = t_s.partition_point(|&t| t <= tau);
    let (t0, q0, t1, q1) = if i == 0 {
        (t_s[n - 1] - period, q[n - 1], t_s[0], q[0])
    } else if i == n {
        (t_s[n - 1], q[n - 1], t_s[0] + period, q[0])
    } else {
        (t_s[i - 1], q[i - 1], t_s[i], q[i])
    };
    if t1 - t0 <= 0.0 { q0 } else { q0 + (q1 - q0) * (tau - t0) / (t1 - t0) }
}

/// One vessel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselSpec {
    /// Unique id (used by sites).
    pub id: String,
    /// Display name.
    #[serde(default)]
    pub label: Option<String>,
    /// Node at x = 0.
    pub from: u32,
    /// Node at x = L.
    pub to: u32,
    /// Length \[mm\].
    pub length_mm: f64,
    /// Lumen radius at x = 0 at the reference pressure \[mm\].
    pub r_prox_mm: f64,
    /// Lumen radius at x = L at the reference pressure \[mm\].
    pub r_dist_mm: f64,
    /// Young's modulus \[kPa\].
    #[serde(rename = "E_kPa")]
    pub e_kpa: f64,
    /// Wall thickness \[mm\]; `null` → the thickness law of the local radius.
    #[serde(default)]
    pub h_mm: Option<f64>,
    /// Profile exponent ζ (default: the network's).
    #[serde(default)]
    pub zeta: Option<f64>,
    /// Momentum-flux coefficient α (default: the network's).
    #[serde(default)]
    pub alpha: Option<f64>,
    /// Reference pressure of the radii \[mmHg\] (default: the network's).
    #[serde(default, rename = "p_ref_mmHg")]
    pub p_ref_mmhg: Option<f64>,
    /// Grid spacing \[mm\] (default: the network's).
    #[serde(default)]
    pub dx_mm: Option<f64>,
    /// Outlet condition (vessels without children only).
    #[serde(default)]
    pub outlet: Option<Outlet>,
}

/// An outlet condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Outlet {
    /// Three-element Windkessel: R1 in series, then C parallel to R2, to P_out.
    Wk3 {
        /// R1 \[mmHg·s/ml\] (may be 0).
        #[serde(rename = "R1_mmHg_s_ml")]
        r1: f64,
        /// C \[ml/mmHg\] (0: a pure resistance R1 + R2).
        #[serde(rename = "C_ml_mmHg")]
        c: f64,
        /// R2 \[mmHg·s/ml\].
        #[serde(rename = "R2_mmHg_s_ml")]
        r2: f64,
        /// P_out \[mmHg\].
        #[serde(default, rename = "p_out_mmHg")]
        p_out: f64,
    },
    /// Pure resistance R to P_out.
    Resistance {
        /// R \[mmHg·s/ml\].
        #[serde(rename = "R_mmHg_s_ml")]
        r: f64,
        /// P_out \[mmHg\].
        #[serde(default, rename = "p_out_mmHg")]
        p_out: f64,
    },
    /// Non-reflecting: the incoming characteristic keeps its rest value.
    Absorbing,
}

impl Outlet {
    /// R1 + R2 (or R) \[mmHg·s/ml\]; `None` for an absorbing outlet.
    pub fn total_resistance(&self) -> Option<f64> {
        match self {
            Self::Wk3 { r1, r2, .. } => Some(r1 + r2),
            Self::Resistance { r, .. } => Some(*r),
            Self::Absorbing => None,
        }
    }

    /// P_out \[mmHg\] (absorbing: none).
    pub fn p_out(&self) -> Option<f64> {
        match self {
            Self::Wk3 { p_out, .. } | Self::Resistance { p_out, .. } => Some(*p_out),
            Self::Absorbing => None,
        }
    }
}

/// The connectivity found in a valid file.
#[derive(Clone, Debug, PartialEq)]
pub struct Topology {
    /// Index of the root (inlet) vessel.
    pub root: usize,
    /// Junctions: the vessel ends meeting at a node, as (vessel, is its end x = L).
    pub junctions: Vec<Vec<(usize, bool)>>,
    /// Outlet vessels (their x = L end).
    pub outlets: Vec<usize>,
    /// Parent vessel of each vessel (`None` for the root).
    pub parent: Vec<Option<usize>>,
}

impl NetworkFile {
    /// Parses and validates a network from JSON text.
    pub fn from_json(text: &str) -> Result<Self, ArteryError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let file: Self = serde_path_to_error::deserialize(de)
            .map_err(|e| ArteryError::new(format!("network JSON: {} (at {})", e.inner(), e.path())))?;
        file.topology()?;
        Ok(file)
    }

    /// Checks the inputs and finds the tree's connectivity.
    pub fn topology(&self) -> Result<Topology, ArteryError> {
        let err = |m: String| Err(ArteryError::new(m));
        if !(self.blood.rho_kg_m3.is_finite() && self.blood.rho_kg_m3 > 0.0) {
            return err("blood.rho_kg_m3 must be positive".into());
        }
        if !(self.blood.mu_mpa_s.is_finite() && self.blood.mu_mpa_s >= 0.0) {
            return err("blood.mu_mPa_s must be zero or positive".into());
        }
        let d = &self.defaults;
        if !(d.zeta.is_finite() && d.zeta > 0.0 && d.alpha.is_finite() && d.alpha >= 1.0) {
            return err("defaults: zeta must be positive and alpha at least 1".into());
        }
        if !(d.dx_mm.is_finite() && d.dx_mm > 0.0 && d.p_ref_mmhg.is_finite()) {
            return err("defaults: dx_mm must be positive and p_ref_mmHg finite".into());
        }
        if d.p_init_mmhg.is_some_and(|p| !p.is_finite()) {
            return err("defaults: p_init_mmHg must be finite".into());
        }
        self.inflow.validate()?;
        if self.vessels.is_empty() {
            return err("the network has no vessels".into());
        }
        let mut ids = BTreeMap::new();
        for (i, v) in self.vessels.iter().enumerate() {
            if ids.insert(v.id.as_str(), i).is_some() {
                return err(format!("vessel id \"{}\" appears twice", v.id));
            }
            let positive = |x: f64| x.is_finite() && x > 0.0;
            if !positive(v.length_mm) || !positive(v.r_prox_mm) || !positive(v.r_dist_mm) || !positive(v.e_kpa) {
                return err(format!("vessel {}: length, radii and E must be positive", v.id));
            }
            if v.h_mm.is_some_and(|h| !positive(h))
                || v.dx_mm.is_some_and(|x| !positive(x))
                || v.zeta.is_some_and(|z| !positive(z))
                || v.alpha.is_some_and(|a| !(a.is_finite() && a >= 1.0))
                || v.p_ref_mmhg.is_some_and(|p| !p.is_finite())
            {
                return err(format!("vessel {}: h_mm, dx_mm, zeta must be positive, alpha ≥ 1", v.id));
            }
            if v.from == v.to {
                return err(format!("vessel {}: from and to are the same node", v.id));
            }
            if let Some(o) = &v.outlet {
                let ok = match o {
                    Outlet::Wk3 { r1, c, r2, p_out } => {
                        *r1 >= 0.0
                            && *c >= 0.0
                            && *r2 > 0.0
                            && r1.is_finite()
                            && c.is_finite()
                            && r2.is_finite()
                            && p_out.is_finite()
                    }
                    Outlet::Resistance { r, p_out } => r.is_finite() && *r > 0.0 && p_out.is_finite(),
                    Outlet::Absorbing => true,
                };
                if !ok {
                    return err(format!("vessel {}: outlet needs R1 ≥ 0, C ≥ 0, R2 > 0 (or R > 0), finite", v.id));
                }
            }
        }
        // Nodes → vessels starting / ending there.
        let mut starts: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        let mut ends: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (i, v) in self.vessels.iter().enumerate() {
            starts.entry(v.from).or_default().push(i);
            ends.entry(v.to).or_default().push(i);
        }
        let roots: Vec<usize> =
            (0..self.vessels.len()).filter(|&i| !ends.contains_key(&self.vessels[i].from)).collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return err("no inlet vessel (every vessel's from node is some vessel's to node)".into()),
            many => {
                let names: Vec<&str> = many.iter().map(|&i| self.vessels[i].id.as_str()).collect();
                return err(format!("more than one inlet vessel: {names:?}"));
            }
        };
        if starts.get(&self.vessels[root].from).map_or(0, Vec::len) != 1 {
            return err(format!("the inlet node of {} has more than one vessel", self.vessels[root].id));
        }
        let mut junctions = Vec::new();
        let mut outlets = Vec::new();
        let mut parent = vec![None; self.vessels.len()];
        for (node, enders) in &ends {
            if enders.len() > 1 {
                return err(format!("node {node}: more than one vessel ends there (loops are not supported)"));
            }
            let e = enders[0];
            let children = starts.get(node).cloned().unwrap_or_default();
            let v = &self.vessels[e];
            if children.is_empty() {
                if v.outlet.is_none() {
                    return err(format!(
                        "vessel {} ends at node {node} with no vessel after it and has no outlet",
                        v.id
                    ));
                }
                outlets.push(e);
            } else {
                if v.outlet.is_some() {
                    return err(format!("vessel {} has an outlet but vessels continue from node {node}", v.id));
                }
                let mut j = vec![(e, true)];
                for &c in &children {
                    parent[c] = Some(e);
                    j.push((c, false));
                }
                junctions.push(j);
            }
        }
        // Reachability from the root (no separate pieces, no cycles).
        let mut seen = vec![false; self.vessels.len()];
        let mut stack = vec![root];
        while let Some(v) = stack.pop() {
            if std::mem::replace(&mut seen[v], true) {
                return err("the vessels form a loop".into());
            }
            if let Some(children) = starts.get(&self.vessels[v].to) {
                stack.extend(children.iter().copied());
            }
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return err(format!("vessel {} is not connected to the inlet", self.vessels[i].id));
        }
        for (site, (vessel, frac)) in &self.sites {
            if !ids.contains_key(vessel.as_str()) {
                return err(format!("site {site}: no vessel \"{vessel}\""));
            }
            if !(0.0..=1.0).contains(frac) {
                return err(format!("site {site}: the fraction must be within [0, 1]"));
            }
        }
        if self.inflow.period().is_none() && self.duration_s.is_none_or(|d| !(d.is_finite() && d > 0.0)) {
            return err("a network with a non-periodic inflow needs a positive duration_s".into());
        }
        Ok(Topology { root, junctions, outlets, parent })
    }

    /// Parallel sum of the outlets' total resistances \[mmHg·s/ml\] (`None` if an outlet is
    /// absorbing).
    pub fn total_resistance(&self) -> Option<f64> {
        let mut conductance = 0.0;
        for v in &self.vessels {
            if let Some(o) = &v.outlet {
                conductance += 1.0 / o.total_resistance()?;
            }
        }
        (conductance > 0.0).then_some(1.0 / conductance)
    }

    /// Index of the vessel with this id.
    pub fn vessel_index(&self, id: &str) -> Option<usize> {
        self.vessels.iter().position(|v| v.id == id)
    }
}
