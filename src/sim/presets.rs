//! Built-in models and scenarios, compiled in from `assets/` as JSON.
//!
//! Models (`assets/models/*.json`) are [`Netlist`]s in clinical units; the
//! thesis's SI values are converted once, with full precision (the test
//! `presets_match_thesis_si_values` checks them against the thesis tables).
//! Scenarios (`assets/scenarios/*.json`) are parameter changes relative to a
//! base model, with a plain-language description, "what to look for", and
//! machine-checked expectations.

use serde::{Deserialize, Serialize};

use super::driver::DriverShape;
use super::netlist::{ModelError, Netlist};
use super::network::{Network, State};

/// (name, JSON) of every built-in model, in menu order.
pub const MODEL_FILES: &[(&str, &str)] = &[
    ("single-passive", include_str!("../../assets/models/single-passive.json")),
    ("single-inertia", include_str!("../../assets/models/single-inertia.json")),
    ("single-active", include_str!("../../assets/models/single-active.json")),
    ("three", include_str!("../../assets/models/three.json")),
    ("six", include_str!("../../assets/models/six.json")),
    ("smith", include_str!("../../assets/models/smith.json")),
    ("smith-2004", include_str!("../../assets/models/smith-2004.json")),
    ("adult", include_str!("../../assets/models/adult.json")),
    ("ursino", include_str!("../../assets/models/ursino.json")),
    ("heldt", include_str!("../../assets/models/heldt.json")),
];

/// (name, JSON) of every built-in scenario.
pub const SCENARIO_FILES: &[(&str, &str)] = &[
    ("diastolic-dysfunction", include_str!("../../assets/scenarios/diastolic-dysfunction.json")),
    ("systolic-dysfunction", include_str!("../../assets/scenarios/systolic-dysfunction.json")),
    ("aortic-stenosis", include_str!("../../assets/scenarios/aortic-stenosis.json")),
    ("aortic-insufficiency", include_str!("../../assets/scenarios/aortic-insufficiency.json")),
    ("heart-block", include_str!("../../assets/scenarios/heart-block.json")),
    ("mitral-stenosis", include_str!("../../assets/scenarios/mitral-stenosis.json")),
    ("mitral-regurgitation", include_str!("../../assets/scenarios/mitral-regurgitation.json")),
    ("aortic-regurgitation-mild", include_str!("../../assets/scenarios/aortic-regurgitation-mild.json")),
    ("aortic-regurgitation-moderate", include_str!("../../assets/scenarios/aortic-regurgitation-moderate.json")),
    ("aortic-regurgitation-severe", include_str!("../../assets/scenarios/aortic-regurgitation-severe.json")),
    ("hypertension", include_str!("../../assets/scenarios/hypertension.json")),
    ("haemorrhage", include_str!("../../assets/scenarios/haemorrhage.json")),
    ("volume-overload", include_str!("../../assets/scenarios/volume-overload.json")),
    ("tachycardia", include_str!("../../assets/scenarios/tachycardia.json")),
    ("bradycardia", include_str!("../../assets/scenarios/bradycardia.json")),
    ("hfref", include_str!("../../assets/scenarios/hfref.json")),
    ("hfpef", include_str!("../../assets/scenarios/hfpef.json")),
    ("right-heart-failure", include_str!("../../assets/scenarios/right-heart-failure.json")),
    ("tricuspid-regurgitation", include_str!("../../assets/scenarios/tricuspid-regurgitation.json")),
    ("tamponade", include_str!("../../assets/scenarios/tamponade.json")),
    ("pulmonary-hypertension", include_str!("../../assets/scenarios/pulmonary-hypertension.json")),
    ("haemorrhage-class-ii", include_str!("../../assets/scenarios/haemorrhage-class-ii.json")),
    ("haemorrhage-class-iii", include_str!("../../assets/scenarios/haemorrhage-class-iii.json")),
    ("mitral-regurgitation-severe", include_str!("../../assets/scenarios/mitral-regurgitation-severe.json")),
    ("carotid-sinus-low", include_str!("../../assets/scenarios/carotid-sinus-low.json")),
    ("carotid-sinus-high", include_str!("../../assets/scenarios/carotid-sinus-high.json")),
    ("smith-fitted", include_str!("../../assets/scenarios/smith-fitted.json")),
    ("head-up-tilt", include_str!("../../assets/scenarios/head-up-tilt.json")),
    ("orthostatic-hypotension", include_str!("../../assets/scenarios/orthostatic-hypotension.json")),
    ("lbnp-40", include_str!("../../assets/scenarios/lbnp-40.json")),
    ("hypovolaemia-tilt", include_str!("../../assets/scenarios/hypovolaemia-tilt.json")),
    ("autonomic-failure", include_str!("../../assets/scenarios/autonomic-failure.json")),
    ("complete-heart-block", include_str!("../../assets/scenarios/complete-heart-block.json")),
    ("aortic-regurgitation-acute", include_str!("../../assets/scenarios/aortic-regurgitation-acute.json")),
    ("blood-donation", include_str!("../../assets/scenarios/blood-donation.json")),
    ("fitted-hfref", include_str!("../../assets/scenarios/fitted-hfref.json")),
    ("fitted-hfpef", include_str!("../../assets/scenarios/fitted-hfpef.json")),
    ("fitted-aortic-stenosis", include_str!("../../assets/scenarios/fitted-aortic-stenosis.json")),
    ("fitted-hypertensive-heart", include_str!("../../assets/scenarios/fitted-hypertensive-heart.json")),
];

/// Name of the unchanged model, offered beside the scenarios.
pub const HEALTHY: &str = "healthy";

/// Scenario menu groups in menu order; scenarios of a group not listed
/// (a new model's own) follow, then those without a group ([`OTHER_GROUP`]).
pub const SCENARIO_GROUPS: &[&str] = &[
    "Valves",
    "Heart failure",
    "Pressure and volume",
    "Rhythm",
    "Pericardium",
    "Reflex",
    "Posture",
    "Fitted patients",
];
/// The menu group of a scenario or model that names none.
pub const OTHER_GROUP: &str = "Other";
pub use super::netlist::TEST_GROUP;
/// The panel showing the right heart's read-outs and Wiggers diagram.
pub const PANEL_RIGHT_HEART: &str = "right-heart";

/// A built-in model as the model menu lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelEntry {
    /// Name (`six`).
    pub name: &'static str,
    /// Menu group (`Clinical models`, [`TEST_GROUP`], ...).
    pub group: String,
    /// One line on what it is.
    pub summary: String,
}

/// The model menu: every built-in model with its group and one-line summary
/// (from the model files' `group` and `summary`), grouped, groups in order of
/// first appearance but [`TEST_GROUP`] last.
pub fn model_menu() -> Vec<ModelEntry> {
    let mut entries: Vec<ModelEntry> = MODEL_FILES
        .iter()
        .filter_map(|(name, _)| {
            let netlist = model(name).ok()?;
            let group = if netlist.group.is_empty() { OTHER_GROUP.to_string() } else { netlist.group };
            let summary = if netlist.summary.is_empty() { netlist.description } else { netlist.summary };
            Some(ModelEntry { name, group, summary })
        })
        .collect();
    let mut order: Vec<String> = Vec::new();
    for e in &entries {
        if !order.contains(&e.group) {
            order.push(e.group.clone());
        }
    }
    let rank = |g: &str| (g == TEST_GROUP, order.iter().position(|o| o == g).unwrap_or(usize::MAX));
    entries.sort_by_key(|e| rank(&e.group));
    entries
}

/// Scenarios in menu order: by group ([`SCENARIO_GROUPS`], then other named
/// groups alphabetically, then [`OTHER_GROUP`]) and by title within a group.
pub fn sort_for_menu(scenarios: &mut [Scenario]) {
    let rank = |s: &Scenario| {
        let known = SCENARIO_GROUPS.iter().position(|g| *g == s.group);
        let unnamed = s.group.is_empty() || s.group == OTHER_GROUP;
        (unnamed, known.is_none(), known.unwrap_or(0), s.group.clone(), s.title.to_lowercase())
    };
    scenarios.sort_by_key(rank);
}

impl Scenario {
    /// The menu group (`Other` when the file names none).
    pub fn menu_group(&self) -> &str {
        if self.group.is_empty() { OTHER_GROUP } else { &self.group }
    }
}

/// Names of the built-in models.
pub fn model_names() -> Vec<&'static str> {
    MODEL_FILES.iter().map(|(n, _)| *n).collect()
}

/// A built-in model by name.
pub fn model(name: &str) -> Result<Netlist, ModelError> {
    let (_, text) = MODEL_FILES.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        ModelError::new(
            format!("model \"{name}\""),
            format!("unknown model; choose one of {}", model_names().join(", ")),
        )
    })?;
    Netlist::from_json(text)
}

/// How a scenario changes one parameter, or the driver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    /// Parameter path (`av.resistance`), absent for a driver change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param: Option<String>,
    /// Multiply the base value by this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Set this value (clinical units).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<f64>,
    /// Replace the cardiac driver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub driver: Option<DriverShape>,
    /// Apply this change only on these base models (empty: on every model
    /// the scenario lists). Lets one scenario reach a lesion through each
    /// model's own parameters (`lv.eed` on a linear EDPVR, `lv.p0` on an
    /// exponential one) or grade it on each model's scale.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub models: Vec<String>,
}

impl Change {
    /// True if the change applies to the base model named `model`.
    pub fn applies_to(&self, model: &str) -> bool {
        self.models.is_empty() || self.models.iter().any(|m| m == model)
    }
}

/// Which way a read-out moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Larger than in the base model.
    Increase,
    /// Smaller than in the base model.
    Decrease,
}

/// A claim a scenario makes about a read-out, checked by the tests.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    /// A key of the metrics map (`edp_mmhg`).
    pub metric: String,
    /// The direction against the base model at steady state.
    pub change: Direction,
    /// The base models the claim is made for (empty: every model the scenario lists).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub models: Vec<String>,
}

impl Expectation {
    /// True if the claim is made for the base model named `model`.
    pub fn applies_to(&self, model: &str) -> bool {
        self.models.is_empty() || self.models.iter().any(|m| m == model)
    }
}

/// A disease or teaching scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Identifier (`aortic-stenosis`).
    pub name: String,
    /// Title shown in the app.
    pub title: String,
    /// Menu group (`Valves`, `Heart failure`, ...; see [`SCENARIO_GROUPS`]
    /// for their order; a group not listed there comes after them).
    #[serde(default)]
    pub group: String,
    /// One line for the menu.
    #[serde(default)]
    pub summary: String,
    /// Panels the app opens with this scenario ([`PANEL_RIGHT_HEART`], ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub panels: Vec<String>,
    /// Base models it applies to.
    pub models: Vec<String>,
    /// The physiology in plain language.
    pub description: String,
    /// What to look for in the plots and read-outs.
    pub look_for: Vec<String>,
    /// Changes relative to the base model.
    pub changes: Vec<Change>,
    /// Directional claims, tested.
    #[serde(default)]
    pub expect: Vec<Expectation>,
    /// A fitted patient: the clinical numbers its `changes` were fitted to
    /// (`haemolab fit-scenarios --write` fits them again and rewrites the
    /// changes; the tests check that the file is what the fit gives).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<ScenarioFit>,
}

/// The recipe of a fitted patient ([`Scenario::fit`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFit {
    /// The base model fitted (the scenario's only model).
    pub model: String,
    /// Where the numbers come from.
    pub source: String,
    /// The read-outs matched, each a metric key and its value in the metric's unit.
    pub targets: Vec<ScenarioTarget>,
}

/// One read-out of a fitted patient.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioTarget {
    /// A key of the metrics map (`sbp_mmhg`).
    pub metric: String,
    /// Its value, in the metric's unit (EF as a fraction).
    pub value: f64,
}

impl Scenario {
    /// Applies the changes to a base netlist, returning the scenario's netlist.
    pub fn apply(&self, base: &Netlist) -> Result<Netlist, ModelError> {
        let mut network = Network::new(base.clone())?;
        let mut state: State = network.initial_state();
        let mut netlist_driver = None;
        for change in self.changes.iter().filter(|c| c.applies_to(&base.name)) {
            let element = format!("scenario \"{}\"", self.name);
            match (change.param.as_deref(), change.scale, change.set, &change.driver) {
                (None, None, None, Some(driver)) => {
                    driver.validate().map_err(|m| ModelError::new(&element, m))?;
                    netlist_driver = Some(driver.clone());
                }
                (Some(path), Some(factor), None, None) => {
                    let base_value = network.param(path)?;
                    network.set_param(path, base_value * factor, &mut state)?;
                }
                (Some(path), None, Some(value), None) => network.set_param(path, value, &mut state)?,
                _ => {
                    return Err(ModelError::new(
                        element,
                        "each change needs a `param` with `scale` or `set`, or a `driver`",
                    ));
                }
            }
        }
        let mut netlist = network.netlist().clone();
        // A stressed-volume change moved blood in `state`; compartments that
        // start from a given volume must start from the moved one.
        for (spec, &volume) in netlist.compartments.iter_mut().zip(&state.volumes) {
            if spec.initial_volume_ml.is_some() {
                spec.initial_volume_ml = Some(volume);
            }
        }
        if let Some(driver) = netlist_driver {
            netlist.driver = driver;
        }
        netlist.validate()?;
        Ok(netlist)
    }
}

/// Every built-in scenario.
pub fn scenarios() -> Vec<Scenario> {
    SCENARIO_FILES.iter().filter_map(|(_, text)| serde_json::from_str(text).ok()).collect()
}

/// The scenarios that apply to a model, in menu order ([`sort_for_menu`]).
pub fn scenarios_for(model: &str) -> Vec<Scenario> {
    let mut list: Vec<Scenario> = scenarios().into_iter().filter(|s| s.models.iter().any(|m| m == model)).collect();
    sort_for_menu(&mut list);
    list
}

/// A model with a scenario applied (`healthy` or `None` = the model itself).
pub fn model_with_scenario(model_name: &str, scenario: Option<&str>) -> Result<Netlist, ModelError> {
    let base = model(model_name)?;
    match scenario {
        None | Some(HEALTHY) => Ok(base),
        Some(name) => {
            let scenario = scenarios_for(model_name).into_iter().find(|s| s.name == name).ok_or_else(|| {
                let names: Vec<String> = scenarios_for(model_name).into_iter().map(|s| s.name).collect();
                ModelError::new(
                    format!("scenario \"{name}\""),
                    format!(
                        "not available for model \"{model_name}\"; choose one of: {HEALTHY}{}{}",
                        if names.is_empty() { "" } else { ", " },
                        names.join(", ")
                    ),
                )
            })?;
            let mut netlist = scenario.apply(&base)?;
            netlist.description = format!("{} — {}", scenario.title, scenario.description);
            Ok(netlist)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_and_scenario_parses() {
        for name in model_names() {
            assert!(model(name).is_ok(), "{name}");
        }
        assert_eq!(scenarios().len(), SCENARIO_FILES.len());
        for s in scenarios() {
            for m in &s.models {
                assert!(model_with_scenario(m, Some(&s.name)).is_ok(), "{} on {m}", s.name);
            }
            // A model-specific change or claim names a model the scenario lists.
            let listed = |models: &[String]| models.iter().all(|m| s.models.contains(m));
            assert!(s.changes.iter().all(|c| listed(&c.models)), "{}: change for an unlisted model", s.name);
            assert!(s.expect.iter().all(|e| listed(&e.models)), "{}: claim for an unlisted model", s.name);
            // The menu needs a group and a one-line summary.
            assert!(SCENARIO_GROUPS.contains(&s.group.as_str()), "{}: group {:?}", s.name, s.group);
            assert!(!s.summary.is_empty() && s.summary.len() <= 90, "{}: summary {:?}", s.name, s.summary);
        }
    }

    #[test]
    fn menus_are_grouped_and_sorted() {
        let menu = model_menu();
        assert_eq!(menu.len(), MODEL_FILES.len());
        let tests: Vec<&str> = menu.iter().filter(|e| e.group == TEST_GROUP).map(|e| e.name).collect();
        assert_eq!(tests, ["single-passive", "single-inertia", "single-active"]);
        assert!(menu.iter().rev().take(3).all(|e| e.group == TEST_GROUP), "the test beds come last");
        assert!(menu.iter().all(|e| !e.summary.is_empty() && e.summary.len() <= 90), "{menu:?}");
        let list = scenarios_for("smith");
        let groups: Vec<&str> = list.iter().map(|s| s.menu_group()).collect();
        let mut expected = groups.clone();
        expected.dedup();
        // Smith has every group but the reflex's, the posture's and the fitted
        // patients' (ursino's and heldt's).
        let known: Vec<&str> =
            SCENARIO_GROUPS.iter().copied().filter(|g| !["Reflex", "Posture", "Fitted patients"].contains(g)).collect();
        assert_eq!(expected, known, "groups in order, each once");
        assert!(scenarios_for("ursino").iter().any(|s| s.group == "Reflex"), "ursino lists its reflex scenarios");
        assert!(scenarios_for("ursino").iter().any(|s| s.group == "Fitted patients"), "and its fitted patients");
        for pair in list.windows(2) {
            if pair[0].group == pair[1].group {
                assert!(pair[0].title.to_lowercase() <= pair[1].title.to_lowercase(), "{pair:?}");
            }
        }
        // A new group (a new model's) slots in after the known ones, ungrouped last.
        let mut extra = list.clone();
        let mut reflex = list[0].clone();
        reflex.group = "Reflex".into();
        let mut loose = list[0].clone();
        loose.group = String::new();
        extra.push(loose);
        extra.push(reflex);
        sort_for_menu(&mut extra);
        let tail: Vec<&str> = extra.iter().rev().take(2).map(|s| s.menu_group()).collect();
        assert_eq!(tail, [OTHER_GROUP, "Reflex"]);
    }
}
