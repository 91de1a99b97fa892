//! Bounds on a run: the time step against the scheme's stability, and caps on
//! simulated time and step counts, so that no input makes a run endless.
//!
//! Parameter ranges live in the elements' parameter tables
//! ([`crate::sim::elements::ParamInfo`]); this file holds what is not a
//! parameter of an element: the step size and the length of a run.
//!
//! **Step size.** dt must lie in [[`DT_MIN_S`], [`DT_MAX_S`]] and must not exceed
//! [`DT_STABILITY_MARGIN`] times the scheme's stability limit for the model's
//! stiffest compartment. That limit is the linear one: a compartment of
//! elastance E (dP/dV, at its initial volume; a chamber's larger of Ees and its
//! EDPVR slope) drained through resistive connections R₁…Rₖ relaxes at the rate
//! r = E·Σ 1/Rⱼ, and the explicit update of rate r is stable for
//! ```text
//! gauss-seidel  dt·r < 2        jacobi  dt·r < 1        rk4  dt·r < 2.785
//! ```
//! (tests/verification.rs measures the first two on a single RC). A dt a little
//! beyond it is allowed, so the instability can be shown and is caught by the
//! health check; a dt more than the margin beyond it would blow up within a
//! few steps and is refused up front with the limit in the message.

use super::netlist::ModelError;
use super::network::{Network, State};
use super::schemes::Scheme;
use crate::sim::elements::{CompartmentLaw, ConnectionLaw};

/// Largest |pressure| \[mmHg\] a healthy state may hold.
pub const PRESSURE_LIMIT_MMHG: f64 = 1e5;

/// Beats run at most when waiting for the steady state (`simulate`, `batch`).
pub const MAX_SETTLE_BEATS: u64 = 2000;

/// The first value of a state that is not finite or physical (|P| above
/// [`PRESSURE_LIMIT_MMHG`], anything above ten times that), if any.
pub(crate) fn unhealthy_value(network: &Network, state: &State) -> Option<f64> {
    // A fixed-pressure boundary's volume is only the running sum of what it gave
    // or took (not blood in the loop): it grows without bound in a long run.
    let laws = network.compartment_laws();
    let loop_volumes = state.volumes.iter().zip(laws).filter(|(_, l)| !l.is_boundary()).map(|(v, _)| v);
    state
        .pressures
        .iter()
        .chain(loop_volumes)
        .chain(&state.flows)
        .chain(state.controllers.iter().flat_map(|c| c.delta.iter().chain([&c.filter])))
        .find(|x| !x.is_finite() || x.abs() > PRESSURE_LIMIT_MMHG * 10.0)
        .copied()
        .or_else(|| state.pressures.iter().find(|p| p.abs() > PRESSURE_LIMIT_MMHG).copied())
}

/// Smallest time step \[s\]: below it a beat takes more than 10⁶ steps.
pub const DT_MIN_S: f64 = 1e-6;
/// Largest time step \[s\].
pub const DT_MAX_S: f64 = 0.1;
/// How far beyond the linear stability limit a time step may go.
pub const DT_STABILITY_MARGIN: f64 = 2.0;
/// Longest run in simulated time \[s\] (one week).
pub const MAX_DURATION_S: f64 = 7.0 * 86_400.0;
/// Most beats in one run.
pub const MAX_BEATS: u64 = 1_000_000;
/// Most steps in one run (a week at dt = 10⁻⁴ s is 6·10⁹).
pub const MAX_STEPS: u64 = 10_000_000_000;

/// The scheme's linear stability bound on dt·r (see the module comment).
pub fn stability_factor(scheme: Scheme) -> f64 {
    match scheme {
        Scheme::GaussSeidel => 2.0,
        Scheme::Jacobi => 1.0,
        Scheme::Rk4 => 2.785,
    }
}

/// The fastest linear rate r \[1/s\] of the model and the element it belongs to:
/// a compartment's relaxation E·Σ 1/Rⱼ through its resistive connections, or
/// an inertial connection's larger of its damping R/L and its oscillation
/// √((E_from + E_to)/L) with the compartments it joins.
pub fn stiffest_rate(network: &Network, state: &State) -> Option<(f64, String)> {
    let elastance: Vec<f64> = network
        .compartment_laws()
        .iter()
        .enumerate()
        .map(|(i, law)| {
            let v = state.volumes.get(i).copied().unwrap_or(0.0);
            match law {
                CompartmentLaw::Linear(c) => 1.0 / c.compliance,
                CompartmentLaw::Exponential(c) => 1.0 / c.compliance_at(v),
                CompartmentLaw::Arctan(c) => 1.0 / c.compliance_at(v),
                CompartmentLaw::Chamber(c) => c.elastance_at(v, 1.0).max(c.elastance_at(v, 0.0)),
                CompartmentLaw::Boundary(_) => 0.0,
            }
        })
        .collect();
    let mut conductance = vec![0.0_f64; network.compartment_count()];
    let mut fastest: Option<(f64, String)> = None;
    let mut consider = |rate: f64, name: &str| {
        if rate.is_finite() && fastest.as_ref().is_none_or(|(r, _)| rate > *r) {
            fastest = Some((rate, name.to_string()));
        }
    };
    for (j, law) in network.connection_laws().iter().enumerate() {
        let (a, b) = (network.connection_from()[j], network.connection_to()[j]);
        match law {
            ConnectionLaw::InertialResistor(c) => consider(
                (c.resistance / c.inertance).max(((elastance[a] + elastance[b]) / c.inertance).sqrt()),
                network.connection_name(j),
            ),
            ConnectionLaw::InertialValve(c) => consider(
                (c.resistance / c.inertance).max(((elastance[a] + elastance[b]) / c.inertance).sqrt()),
                network.connection_name(j),
            ),
            _ => {
                let g = 1.0 / law.resistance();
                conductance[a] += g;
                conductance[b] += g;
            }
        }
    }
    for (i, law) in network.compartment_laws().iter().enumerate() {
        if !law.is_boundary() {
            consider(elastance[i] * conductance[i], network.compartment_name(i));
        }
    }
    fastest
}

/// The scheme's linear stability limit on dt \[s\] for this model, with the
/// compartment that sets it; `None` if no compartment drains through a resistance.
pub fn stability_limit(network: &Network, state: &State, scheme: Scheme) -> Option<(f64, String)> {
    stiffest_rate(network, state).filter(|(r, _)| *r > 0.0).map(|(r, name)| (stability_factor(scheme) / r, name))
}

/// Checks dt on its own: finite and within [[`DT_MIN_S`], [`DT_MAX_S`]].
pub fn check_dt_range(dt: f64) -> Result<(), ModelError> {
    if (DT_MIN_S..=DT_MAX_S).contains(&dt) {
        Ok(())
    } else {
        Err(ModelError::new("dt", format!("the time step must be within [{DT_MIN_S}, {DT_MAX_S}] s, got {dt}")))
    }
}

/// Checks dt against its range and the scheme's stability limit for the model.
pub fn check_dt(dt: f64, scheme: Scheme, network: &Network, state: &State) -> Result<(), ModelError> {
    check_dt_range(dt)?;
    if let Some((limit, name)) = stability_limit(network, state, scheme)
        && dt > DT_STABILITY_MARGIN * limit
    {
        return Err(ModelError::new(
            "dt",
            format!(
                "the time step {dt} s is more than {DT_STABILITY_MARGIN}× the {} scheme's stability limit ≈ {limit:.3e} s for this model (set by \"{name}\"); use dt ≤ {limit:.3e} s",
                scheme.name()
            ),
        ));
    }
    Ok(())
}

/// Checks that a run of `seconds` simulated seconds at `dt` stays within
/// [`MAX_DURATION_S`] and [`MAX_STEPS`]; `what` names the request in the message.
pub fn check_run_length(what: &str, seconds: f64, dt: f64) -> Result<(), String> {
    if !(seconds.is_finite() && seconds <= MAX_DURATION_S) {
        return Err(format!("{what} is {seconds:.4e} s of simulated time; the limit is {MAX_DURATION_S} s (one week)"));
    }
    let steps = seconds / dt;
    if steps > MAX_STEPS as f64 {
        return Err(format!(
            "{what} needs {steps:.3e} steps of dt = {dt} s; the limit is {MAX_STEPS:.0e} steps (use a larger dt or a shorter run)"
        ));
    }
    Ok(())
}

/// The span a slider offers on a clinical model, as factors of the
/// parameter's scenario value: wide enough to reach every disease the
/// library shows (class IV blood loss to fluid overload, a four-fold
/// resistance or compliance change, contractility from a failing to a
/// strongly stimulated ventricle), narrow enough that its ends are states a
/// patient could be in — not the 460/290 mmHg of a ten-fold stressed volume.
/// `None`: no physiological span for this parameter (valves, whose
/// resistances grade stenoses over decades; switches; reflex constants),
/// the slider keeps its generic range.
pub fn physiological_span(path: &str, unit: crate::sim::units::Unit) -> Option<(f64, f64)> {
    use crate::sim::units::Unit;
    let key = path.rsplit_once('.').map_or(path, |(_, k)| k);
    match (path, key, unit) {
        // 2900–7150 ml at 5300: class IV loss (−45 %) to overload (+35 %).
        ("blood.total_volume", _, _) => Some((0.55, 1.35)),
        ("stressed_volume", _, _) => Some((0.4, 2.0)),
        (_, "ees", Unit::Elastance) => Some((0.2, 3.0)),
        (_, "compliance", Unit::Compliance) => Some((0.25, 4.0)),
        (_, "resistance", Unit::Resistance) if !path.contains("baroreflex") => Some((0.25, 4.0)),
        _ => None,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::sim::presets;

    #[test]
    fn default_steps_are_inside_every_models_stability_limit() {
        for name in presets::model_names() {
            let network = Network::new(presets::model(name).unwrap_or_else(|e| panic!("{e}"))).expect("model");
            let state = network.initial_state();
            for scheme in Scheme::ALL {
                let dt = scheme.default_dt();
                check_dt(dt, scheme, &network, &state).unwrap_or_else(|e| panic!("{name} {}: {e}", scheme.name()));
                if let Some((limit, _)) = stability_limit(&network, &state, scheme) {
                    assert!(dt < limit, "{name} {}: default dt {dt} beyond the limit {limit}", scheme.name());
                }
            }
        }
    }

    #[test]
    fn a_step_far_beyond_the_limit_is_refused_with_the_limit() {
        let mut refused = 0;
        for name in presets::model_names() {
            let network = Network::new(presets::model(name).expect("model")).expect("network");
            let state = network.initial_state();
            let (limit, _) = stability_limit(&network, &state, Scheme::GaussSeidel).expect("limit");
            if 3.0 * limit <= DT_MAX_S {
                let err = check_dt(3.0 * limit, Scheme::GaussSeidel, &network, &state).expect_err("refused");
                assert!(err.to_string().contains("stability limit"), "{err}");
                refused += 1;
            }
            assert!(check_dt((1.5 * limit).min(DT_MAX_S), Scheme::GaussSeidel, &network, &state).is_ok(), "{name}");
            for bad in [0.0, -1e-4, f64::NAN, f64::INFINITY, 1e-9, 0.2] {
                assert!(check_dt(bad, Scheme::GaussSeidel, &network, &state).is_err(), "{bad}");
            }
        }
        assert!(refused >= 3, "only {refused} models have a limit below {DT_MAX_S} s / 3");
    }

    #[test]
    fn run_lengths_are_capped() {
        assert!(check_run_length("--duration", 86_400.0, 1e-4).is_ok());
        assert!(check_run_length("--duration", 1e7, 1e-4).unwrap_err().contains("one week"));
        assert!(check_run_length("--duration", 86_400.0 * 6.0, 1e-6).unwrap_err().contains("steps"));
        assert!(check_run_length("--beats", f64::INFINITY, 1e-4).is_err());
    }
}
