//! Fitting a model with a carotid baroreflex (`adult`, `ursino`): a patient
//! at rest is a periodic steady state of the closed loop.
//!
//! ```text
//! open     the reflex's targets θ (Emax, resistances, venous unstressed
//!          volumes, heart period) become ordinary parameters at their
//!          operating values (beat means of the settled starting model);
//!          the controller is removed: each evaluation is one shooting
//!          steady state of the open loop
//! fit      as any model (src/sim/fit.rs), priors centred on the healthy
//!          adult's operating values
//! close    a reset reflex (chronic hypertension and heart failure reset the
//!          baroreflex to the prevailing pressure) holds the fitted orbit:
//!            P_n'  = P_n  + (P̄_cs,fit − P̄_cs,start)        (set point)
//!            SP'cp = SPcp + (P̄_cp,fit − P̄_cp,start)         (cardiopulmonary)
//!            σ̄_e   = beat mean of σ_e along the fitted orbit, the afferent
//!                    filters at their periodic solution (the delays shift
//!                    σ_e in time, not its mean)
//!            θ0_e  = θ_fit − Σ_{e' on θ} σ̄_e' − Σ_{other e' on θ} θ0_e'
//!                    (the first effector of θ with a basal value moves)
//!          so Σ (θ0 + Δθ) = θ_fit with Δθ_e = σ̄_e: the fitted orbit is the
//!          closed loop's equilibrium to within the beat's ripple of Δθ
//! confirm  the closed loop warm-started there (filters, Δθ, delay history
//!          at the orbit's values) and settled; its read-outs are the result
//! ```

use std::collections::BTreeMap;

use super::elements::{CarotidBaroreflex, ControllerLaw, Drive};
use super::simulation::Simulation;
use super::steady_states;

/// Passes of the beat trace through the afferent filters: 12 τ_p at least.
const FILTER_TIME_CONSTANTS: f64 = 12.0;

/// One reflex target: the parameter it writes and its effectors.
#[derive(Clone, Debug)]
struct Group {
    /// The open loop's parameter (`lv.ees`, `sp.resistance`, `heart_rate`).
    path: String,
    /// Indices of its effectors.
    effectors: Vec<usize>,
    /// Its operating value at the start (heart rate in bpm).
    start: f64,
}

/// How to open and close the loop of one model.
#[derive(Clone, Debug)]
pub(crate) struct ReflexLoop {
    /// The settled starting model, closed loop.
    closed: Simulation,
    /// The controller's name (parameter prefix) and law.
    name: String,
    law: CarotidBaroreflex,
    groups: Vec<Group>,
    sensed: usize,
    cp_sensed: Option<usize>,
    /// Beat means of the sensed pressures at the start.
    start_means: (f64, f64),
}

/// A periodic orbit's trace of the sensed pressures over one beat.
struct Trace {
    dt: Vec<f64>,
    p_cs: Vec<f64>,
    p_cp: Vec<f64>,
}

impl Trace {
    fn period(&self) -> f64 {
        self.dt.iter().sum()
    }

    fn means(&self) -> (f64, f64) {
        let t = self.period().max(1e-12);
        let mean = |v: &[f64]| v.iter().zip(&self.dt).map(|(p, d)| p * d).sum::<f64>() / t;
        (mean(&self.p_cs), mean(&self.p_cp))
    }
}

/// The reflex settings the closing gives and the closed-loop model.
pub(crate) struct Closed {
    pub(crate) sim: Simulation,
    pub(crate) settings: Vec<(String, f64)>,
}

impl ReflexLoop {
    /// The paths of the reflex's targets (as open-loop parameters).
    pub(crate) fn controlled(&self) -> Vec<String> {
        self.groups.iter().map(|g| g.path.clone()).collect()
    }

    /// Opens the loop of `sim` (one carotid baroreflex): the settled closed
    /// loop, the open-loop model at its operating point (warm-started at the
    /// closed loop's orbit) and the operating values by parameter path.
    pub(crate) fn open(sim: &Simulation) -> Result<(Self, Simulation, BTreeMap<String, f64>), String> {
        let netlist = sim.network().netlist();
        let [controller] = netlist.controllers.as_slice() else {
            return Err("a fit handles one reflex controller".into());
        };
        let ControllerLaw::CarotidBaroreflex(law) = &controller.law else {
            return Err(format!(
                "model \"{}\" has Heldt's sampled reflex, which a fit cannot open yet: fit adult or ursino (carotid baroreflex), or a model without a reflex",
                netlist.name
            ));
        };
        let closed = settled(sim)?;
        let network = closed.network();
        let index = |name: &str| (0..network.compartment_count()).find(|&i| network.compartment_name(i) == name);
        let sensed = index(&law.sensed).ok_or("the reflex senses no compartment of the model")?;
        let cp_sensed = law.cardiopulmonary.as_ref().and_then(|cp| index(&cp.sensed));
        let metrics = closed.last_beat().map(|b| b.metrics(network)).unwrap_or_default();
        let mut groups: Vec<Group> = Vec::new();
        for (k, e) in law.effectors.iter().enumerate() {
            if let Some(g) =
                groups.iter_mut().find(|g| g.path == e.target || (e.target == "heart_period" && g.path == "heart_rate"))
            {
                g.effectors.push(k);
                continue;
            }
            let (path, key) = if e.target == "heart_period" {
                ("heart_rate".to_string(), "heart_period_s".to_string())
            } else if e.target.ends_with(".unstressed_volume") {
                (e.target.clone(), format!("{}_ml", e.name))
            } else {
                (e.target.clone(), e.name.clone())
            };
            let mean = metrics.get(&key).copied().flatten().filter(|v| v.is_finite() && *v > 0.0);
            let start = match (path.as_str(), mean) {
                ("heart_rate", Some(period)) => 60.0 / period,
                (_, Some(v)) => v,
                _ => network.param(&path).map_err(|e| e.to_string())?,
            };
            groups.push(Group { path, effectors: vec![k], start });
        }
        for g in &groups {
            if !g.effectors.iter().any(|&k| law.effectors[k].basal.is_some()) {
                return Err(format!("the reflex's target {} has no basal value to reset", g.path));
            }
        }
        let mut open_netlist = netlist.clone();
        open_netlist.controllers.clear();
        let mut open = Simulation::new(open_netlist, closed.scheme(), closed.dt()).map_err(|e| e.to_string())?;
        let mut state = closed.state().clone();
        state.controllers.clear();
        open.set_state(state).map_err(|e| e.to_string())?;
        for g in &groups {
            open.set_param(&g.path, g.start).map_err(|e| e.to_string())?;
        }
        let operating: BTreeMap<String, f64> = groups.iter().map(|g| (g.path.clone(), g.start)).collect();
        let mut this = Self {
            closed,
            name: controller.name.clone(),
            law: law.clone(),
            groups,
            sensed,
            cp_sensed,
            start_means: (0.0, 0.0),
        };
        this.start_means = this.trace(&this.closed.clone())?.means();
        Ok((this, open, operating))
    }

    /// One beat of `sim` from its current state (a beat start), the sensed pressures each step.
    fn trace(&self, sim: &Simulation) -> Result<Trace, String> {
        let mut s = sim.clone();
        let mut trace = Trace { dt: Vec::new(), p_cs: Vec::new(), p_cp: Vec::new() };
        let limit = (10.0 / s.dt()).ceil() as usize;
        for _ in 0..limit {
            let before = s.state().time;
            let ended = s.step().is_some();
            let p = &s.state().pressures;
            trace.dt.push(s.state().time - before);
            trace.p_cs.push(p[self.sensed]);
            trace.p_cp.push(self.cp_sensed.map_or(0.0, |i| p[i]));
            if ended {
                return Ok(trace);
            }
        }
        Err("no beat ended within 10 s".into())
    }

    /// Closes the loop at the fitted open-loop orbit `open` (at a beat
    /// start, its parameters the fitted ones; `fitted` the fitted parameters
    /// by path): the reset reflex and the closed model warm-started there.
    pub(crate) fn close(&self, open: &Simulation, fitted: &[(String, f64)]) -> Result<Closed, String> {
        let trace = self.trace(open)?;
        let (p_cs, p_cp) = trace.means();
        let mut law = self.law.clone();
        law.p_n += p_cs - self.start_means.0;
        if let Some(cp) = &mut law.cardiopulmonary {
            cp.set_point += p_cp - self.start_means.1;
        }
        let rates = law.rates();
        // The afferent filters' periodic solution, then σ̄ along one beat.
        let period = trace.period().max(1e-6);
        let passes = ((FILTER_TIME_CONSTANTS * law.tau_p.max(law.cardiopulmonary.as_ref().map_or(0.0, |c| c.tau_s)))
            / period)
            .ceil()
            .max(1.0) as usize;
        let mut y = rates.zero_over_pole.mul_add(-p_cs, p_cs);
        let mut cp_filter = p_cp;
        let n = law.effectors.len();
        let mut sigma_mean = vec![0.0; n];
        let mut rates_trace: Vec<[f64; 2]> = Vec::with_capacity(trace.dt.len());
        for pass in 0..passes {
            let last = pass + 1 == passes;
            for ((&dt, &pcs), &pcp) in trace.dt.iter().zip(&trace.p_cs).zip(&trace.p_cp) {
                y += dt * rates.inverse_tau_p * ((1.0 - rates.zero_over_pole) * pcs - y);
                let cp_error = match &law.cardiopulmonary {
                    Some(cp) => {
                        cp_filter += dt * rates.inverse_tau_cp * (pcp - cp_filter);
                        cp.error(cp_filter)
                    }
                    None => 0.0,
                };
                if last {
                    let f = law.efferent_with(law.filtered_pressure(&rates, y, pcs), cp_error);
                    rates_trace.push(f);
                    for (k, e) in law.effectors.iter().enumerate() {
                        let rate = if e.drive == Drive::Vagal { f[1] } else { f[0] };
                        sigma_mean[k] += law.sigma(e, rate) * dt / period;
                    }
                }
            }
        }
        let mut settings = vec![(format!("{}.p_n", self.name), law.p_n)];
        if let Some(cp) = &law.cardiopulmonary {
            settings.push((format!("{}.cp_set_point", self.name), cp.set_point));
        }
        let value_of = |path: &str| -> Result<f64, String> {
            fitted
                .iter()
                .find(|(p, _)| p == path)
                .map(|(_, v)| *v)
                .map_or_else(|| open.network().param(path).map_err(|e| e.to_string()), Ok)
        };
        let heart_rate = value_of("heart_rate")?;
        for g in &self.groups {
            let target = if g.path == "heart_rate" { 60.0 / heart_rate } else { value_of(&g.path)? };
            let basals: f64 = g.effectors.iter().filter_map(|&k| law.effectors[k].basal).sum();
            let sigma: f64 = g.effectors.iter().map(|&k| sigma_mean[k]).sum();
            let additive = g.path == "heart_rate" || g.path.ends_with(".unstressed_volume");
            if additive {
                // A period or a volume: the first basal value takes the change.
                let Some(&owner) = g.effectors.iter().find(|&&k| law.effectors[k].basal.is_some()) else { continue };
                let basal = law.effectors[owner].basal.unwrap_or(0.0) + target - (basals + sigma);
                law.effectors[owner].basal = Some(basal);
                settings.push((format!("{}.{}_basal", self.name, law.effectors[owner].name), basal));
            } else {
                // An elastance or a resistance: the tissue's own value and its
                // response to the drive scale together (θ = f·(θ0 + σ)), so a
                // weak heart under a strong sympathetic drive stays positive.
                let factor = target / (basals + sigma);
                if !(factor.is_finite() && factor > 0.0) {
                    return Err(format!("the reflex cannot hold {} at {target}", g.path));
                }
                for &k in &g.effectors {
                    let e = &mut law.effectors[k];
                    e.gain *= factor;
                    sigma_mean[k] *= factor;
                    settings.push((format!("{}.{}_gain", self.name, e.name), e.gain));
                    if let Some(b) = &mut e.basal {
                        *b *= factor;
                        settings.push((format!("{}.{}_basal", self.name, e.name), *b));
                    }
                }
            }
        }
        // The closed model: the starting one with the fitted parameters that
        // are not the reflex's, then the reset reflex.
        let controlled = self.controlled();
        let mut closed = self.closed.clone();
        for (path, value) in fitted {
            if !controlled.contains(path) {
                closed.set_param(path, *value).map_err(|e| e.to_string())?;
            }
        }
        for (path, value) in &settings {
            closed.set_param(path, *value).map_err(|e| format!("{path}: {e}"))?;
        }
        let mut state = open.state().clone();
        let mut controller = closed.state().controllers.first().cloned().ok_or("the closed model lost its reflex")?;
        controller.filter = y;
        controller.cp_filter = cp_filter;
        controller.delta = sigma_mean.clone();
        controller.since_update = 0.0;
        let now = state.time;
        let first = rates_trace.first().copied().unwrap_or([0.0, 0.0]);
        let last = rates_trace.last().copied().unwrap_or(first);
        // The history along the periodic orbit: t ≤ now, one beat a period.
        let mut beat_times = Vec::with_capacity(trace.dt.len());
        let mut t = 0.0;
        for &dt in &trace.dt {
            t += dt;
            beat_times.push(t);
        }
        let at = |time: f64| -> [f64; 2] {
            let phase = (period - (now - time).rem_euclid(period)).rem_euclid(period);
            let i = beat_times.partition_point(|&b| b < phase).min(rates_trace.len().saturating_sub(1));
            rates_trace.get(i).copied().unwrap_or(last)
        };
        controller.history = closed.network().controller_history(0, now, last, at).ok_or("no reflex history")?;
        state.controllers = vec![controller];
        closed.restore(state, heart_rate, None).map_err(|e| e.to_string())?;
        Ok(Closed { sim: closed, settings })
    }
}

/// `sim` at its periodic steady state, closed loop, with one analysed beat:
/// the shipped settled state if it is this model's, else a settle.
fn settled(sim: &Simulation) -> Result<Simulation, String> {
    let mut s = sim.clone();
    if let Some(entry) = steady_states::find(s.network().netlist()) {
        let mut restored = s.clone();
        if steady_states::restore(&mut restored, entry).is_ok() {
            s = restored;
        }
    } else if !(s.last_beat().is_some() && s.is_steady(1e-6)) {
        s.settle_reflex().map_err(|e| e.to_string())?;
    }
    s.run_beats(1).map_err(|e| e.to_string())?;
    Ok(s)
}
