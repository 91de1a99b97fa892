//! The built-in models carry the thesis's values: each clinical-unit number in
//! `assets/models/*.json` equals the SI value of the thesis's tables converted
//! by `sim::units`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::elements::{CompartmentLaw, ConnectionLaw, Edpvr};
use haemolab::sim::presets;
use haemolab::sim::units::{compliance_from_si, elastance_from_si, inertance_from_si, resistance_from_si};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

/// (model, element, parameter, value in clinical units from the thesis's SI value)
fn thesis_values() -> Vec<(&'static str, &'static str, &'static str, f64)> {
    let e = elastance_from_si;
    let c = |si_elastance: f64| compliance_from_si(1.0 / si_elastance);
    let r = resistance_from_si;
    vec![
        // Table 4.1, single compartments.
        ("single-passive", "c", "compliance", c(98e6)),
        ("single-passive", "r1", "resistance", r(2.75e6)),
        ("single-passive", "r2", "resistance", r(170e6)),
        ("single-inertia", "r1", "inertance", inertance_from_si(5e4)),
        ("single-active", "c", "ees", e(100e6)),
        ("single-active", "c", "eed", e(0.33e6)),
        ("single-active", "r1", "resistance", r(6.1e6)),
        ("single-active", "r2", "resistance", r(2.75e6)),
        // Table 5.2, three compartments.
        ("three", "lv", "ees", e(85e6)),
        ("three", "lv", "eed", e(0.15e6)),
        ("three", "av", "resistance", r(6.75e6)),
        ("three", "sys", "resistance", r(225e6)),
        ("three", "mv", "resistance", r(15.2e6)),
        ("three", "ao", "compliance", c(175e6)),
        ("three", "bc", "compliance", c(30e6)),
        // Table 5.1, six compartments.
        ("six", "lv", "ees", e(100e6)),
        ("six", "lv", "eed", e(0.33e6)),
        ("six", "rv", "ees", e(54e6)),
        ("six", "rv", "eed", e(0.23e6)),
        ("six", "av", "resistance", r(2.75e6)),
        ("six", "sys", "resistance", r(170e6)),
        ("six", "tv", "resistance", r(1e6)),
        ("six", "pv", "resistance", r(1e6)),
        ("six", "pul", "resistance", r(9.4e6)),
        ("six", "mv", "resistance", r(6.1e6)),
        ("six", "ao", "compliance", c(98e6)),
        ("six", "vc", "compliance", c(1.3e6)),
        ("six", "pa", "compliance", c(72e6)),
        ("six", "pu", "compliance", c(1.9e6)),
    ]
}

fn value_of(model: &str, element: &str, key: &str) -> Option<f64> {
    let netlist = presets::model(model).ok()?;
    if let Some(spec) = netlist.compartments.iter().find(|c| c.name == element) {
        return match (&spec.law, key) {
            (CompartmentLaw::Linear(l), "compliance") => Some(l.compliance),
            (CompartmentLaw::Chamber(ch), "ees") => Some(ch.ees),
            (CompartmentLaw::Chamber(ch), "eed") => match ch.edpvr {
                Edpvr::Linear { eed, .. } => Some(eed),
                Edpvr::Exponential { .. } => None,
            },
            _ => None,
        };
    }
    let spec = netlist.connections.iter().find(|c| c.name == element)?;
    match (&spec.law, key) {
        (ConnectionLaw::InertialResistor(l), "inertance") => Some(l.inertance),
        (law, "resistance") => Some(law.resistance()),
        _ => None,
    }
}

#[test]
fn presets_match_thesis_si_values() {
    for (model, element, key, expected) in thesis_values() {
        let got = value_of(model, element, key);
        assert!(got.is_some_and(|g| close(g, expected)), "{model} {element}.{key}: {got:?} ≠ {expected}");
    }
}

#[test]
fn stressed_volumes_are_the_issue_defaults() {
    assert_eq!(presets::model("three").ok().and_then(|n| n.stressed_volume_ml), Some(350.0));
    assert_eq!(presets::model("six").ok().and_then(|n| n.stressed_volume_ml), Some(1500.0));
    let six = presets::model("six").ok();
    let given: f64 = six.iter().flat_map(|n| &n.compartments).filter_map(|c| c.initial_volume_ml).sum();
    assert!((given - 1500.0).abs() < 1e-9, "six's initial volumes add up to {given}");
}
