//! The model description: a serde netlist of compartments and connections.
//!
//! A model is data. The presets in `assets/models/*.json` use this format, and
//! so do the files a user saves and loads. [`Netlist::validate`] checks it and
//! names the offending element in every error; the engine never panics on a
//! bad netlist. Adding a compartment (a carotid segment, an atrium) is one
//! more entry in `compartments` and the connections that join it.
//!
//! ```json
//! { "name": "three", "heart_rate_bpm": 80,
//!   "driver": { "kind": "gaussian", "terms": [{ "a": 1, "b": 80, "c": 0.27 }] },
//!   "stressed_volume_ml": 350,
//!   "compartments": [
//!     { "name": "lv", "law": { "kind": "chamber", "ees": 0.6376,
//!                              "edpvr": { "kind": "linear", "eed": 0.001125 } } },
//!     ... ],
//!   "connections": [
//!     { "name": "av", "from": "lv", "to": "ao", "law": { "kind": "valve", "resistance": 0.0506 } },
//!     ... ] }
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use serde::{Deserialize, Serialize};

use super::driver::DriverShape;
use super::elements::{
    CompartmentLaw, ConnectionLaw, ControllerLaw, CouplingLaw, ExternalPressure, ParamInfo, ParamScale, Posture,
};
use super::units::Unit;

/// Model menu group of the thesis's numerical test beds (no clinical read-outs).
pub const TEST_GROUP: &str = "Numerical tests";

/// Heart rate (model-wide `heart_rate`): 10–300 bpm. Below 10 bpm one beat
/// lasts longer than six seconds and a run of "ten beats" minutes; above 300
/// the activation no longer fits its beat.
pub const HEART_RATE: ParamInfo = ParamInfo::new("heart_rate", "Heart rate", Unit::HeartRate, ParamScale::Positive);
/// Stressed volume (model-wide `stressed_volume`) \[ml\].
pub const STRESSED_VOLUME: ParamInfo =
    ParamInfo::new("stressed_volume", "Stressed volume", Unit::Volume, ParamScale::Positive).range(10.0, 6000.0);

/// A compartment entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompartmentSpec {
    /// Short unique name (`lv`, `ao`); also the prefix of its parameters.
    pub name: String,
    /// Human label.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// Pressure–volume law.
    pub law: CompartmentLaw,
    /// Starting volume \[ml\]; when absent the engine fills the compartment
    /// at the common resting pressure (see [`Netlist::stressed_volume_ml`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_volume_ml: Option<f64>,
}

/// A connection entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectionSpec {
    /// Short unique name (`av`, `sys`); also the prefix of its parameters.
    pub name: String,
    /// Human label.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// Upstream compartment.
    pub from: String,
    /// Downstream compartment.
    pub to: String,
    /// Flow law.
    pub law: ConnectionLaw,
}

/// An external pressure acting on a group of compartments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    /// Unique name (`thorax`); also the prefix of its parameters.
    pub name: String,
    /// Human label.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// The pressure and its group.
    #[serde(flatten)]
    pub law: ExternalPressure,
}

/// A coupling element acting on the pressures of several compartments
/// (Smith's septum and pericardium).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// Unique name (`spt`, `pcd`); also the prefix of its parameters.
    pub name: String,
    /// Human label.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// The coupling law and the compartments it joins.
    pub law: CouplingLaw,
}

/// A controller that senses the state and writes parameters (a reflex).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Unique name (`baroreflex`); also the prefix of its parameters.
    pub name: String,
    /// Human label.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// The controller law, what it senses and what it writes.
    pub law: ControllerLaw,
}

/// A closed-loop (or boundary-driven) circulation model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Netlist {
    /// Model name (`three`, `six`, ...).
    pub name: String,
    /// One line on what it is.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Model menu group (`Clinical models`; the thesis's test beds:
    /// [`TEST_GROUP`], which get no clinical read-outs).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub group: String,
    /// One line for the model menu (else the description).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub summary: String,
    /// Heart rate \[bpm\].
    pub heart_rate_bpm: f64,
    /// Cardiac activation shape.
    pub driver: DriverShape,
    /// Stressed blood volume \[ml\]: the blood in the loop above the vessels'
    /// unstressed volumes. Compartments without an `initial_volume_ml` share
    /// what the others leave at one common resting pressure (the mean
    /// filling pressure with the heart relaxed). Without it, those
    /// compartments start relaxed at 0 mmHg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stressed_volume_ml: Option<f64>,
    /// Nodes.
    pub compartments: Vec<CompartmentSpec>,
    /// Edges.
    pub connections: Vec<ConnectionSpec>,
    /// External pressures on groups of compartments.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external_pressures: Vec<ExternalSpec>,
    /// Couplings between compartments (septum, pericardium).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub couplings: Vec<CouplingSpec>,
    /// Controllers (reflexes) writing parameters during the run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub controllers: Vec<ControllerSpec>,
    /// Total blood volume \[ml\], unstressed volumes included (the
    /// `blood.total_volume` parameter). Compartments without an
    /// `initial_volume_ml` are filled at one common relaxed pressure to meet
    /// it; if every compartment has one, the difference goes to (or comes
    /// from) `venous_compartments`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_volume_ml: Option<f64>,
    /// Where blood is added or removed when the total volume changes, in
    /// proportion to compliance (empty: every vessel compartment).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub venous_compartments: Vec<String>,
    /// Tilt, LBNP and sequestration (Heldt), whose parameters are
    /// `tilt.*`, `lbnp.*`, `sequestration.*`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posture: Option<Posture>,
}

/// A parameter a controller writes, resolved to its slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlTarget {
    /// A chamber's Ees (compartment index).
    ChamberEes(usize),
    /// A non-valve connection's resistance (connection index).
    Resistance(usize),
    /// A vessel's unstressed volume (compartment index).
    UnstressedVolume(usize),
    /// The heart period T = 60/HR.
    HeartPeriod,
}

impl Netlist {
    /// True for the thesis's numerical test beds ([`TEST_GROUP`]).
    pub fn is_numerical_test(&self) -> bool {
        self.group == TEST_GROUP
    }
}

/// A netlist error, naming the element at fault.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ModelError {
    /// The element (`connection "av"`) or field at fault.
    pub element: String,
    /// What is wrong.
    pub message: String,
}

impl ModelError {
    /// Builds an error. Each part is cut to [`MAX_ERROR_CHARS`] characters, so
    /// a message quoting a huge name or value from a file stays one short line.
    pub fn new(element: impl Into<String>, message: impl Into<String>) -> Self {
        Self { element: shorten(element.into()), message: shorten(message.into()) }
    }
}

/// Longest element name or message of a [`ModelError`] \[characters\].
pub const MAX_ERROR_CHARS: usize = 240;

fn shorten(text: String) -> String {
    let text = if text.contains(['\n', '\r']) { text.replace(['\n', '\r'], " ") } else { text };
    match text.char_indices().nth(MAX_ERROR_CHARS) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text,
    }
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.element, self.message)
    }
}

impl std::error::Error for ModelError {}

/// Largest initial volume a compartment may be given \[ml\].
pub const MAX_INITIAL_VOLUME_ML: f64 = 1e5;

/// Largest model file or link payload \[bytes\] (the presets are about 10 kB).
pub const MAX_NETLIST_BYTES: usize = 1 << 20;
/// Most compartments, connections, external pressures or couplings in a model.
pub const MAX_ELEMENTS: usize = 1000;

/// Names that parameters use for model-wide settings; no element may take them.
pub const RESERVED_NAMES: &[&str] = &["heart_rate", "stressed_volume", "driver", "blood", "heart"];

impl Netlist {
    /// Parses a netlist from JSON and validates it.
    /// A file or link over [`MAX_NETLIST_BYTES`] is refused before it is
    /// parsed; a parse error names the field where it failed
    /// (`compartments[2].law: missing field `compliance``).
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        if text.len() > MAX_NETLIST_BYTES {
            return Err(ModelError::new(
                "model file",
                format!(
                    "is {:.1} kB; a HaemoLab model is at most {} kB",
                    text.len() as f64 / 1024.0,
                    MAX_NETLIST_BYTES / 1024
                ),
            ));
        }
        let mut json = serde_json::Deserializer::from_str(text);
        let netlist: Netlist = serde_path_to_error::deserialize(&mut json).map_err(|e| {
            let path = e.path().to_string();
            let field = if path.is_empty() || path == "." { "model file".to_string() } else { format!("field {path}") };
            ModelError::new(field, e.into_inner().to_string())
        })?;
        netlist.validate()?;
        Ok(netlist)
    }

    /// Pretty JSON of this netlist.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Index of a compartment by name.
    pub fn compartment_index(&self, name: &str) -> Option<usize> {
        self.compartments.iter().position(|c| c.name == name)
    }

    /// Index of a connection by name.
    pub fn connection_index(&self, name: &str) -> Option<usize> {
        self.connections.iter().position(|c| c.name == name)
    }

    /// Checks everything the engine relies on.
    pub fn validate(&self) -> Result<(), ModelError> {
        let model = format!("model \"{}\"", self.name);
        if self.compartments.is_empty() {
            return Err(ModelError::new(model, "has no compartments (empty loop)"));
        }
        if self.connections.is_empty() {
            return Err(ModelError::new(model, "has no connections (empty loop)"));
        }
        for (what, n) in [
            ("compartments", self.compartments.len()),
            ("connections", self.connections.len()),
            ("external pressures", self.external_pressures.len()),
            ("couplings", self.couplings.len()),
        ] {
            if n > MAX_ELEMENTS {
                return Err(ModelError::new(model, format!("has {n} {what}; at most {MAX_ELEMENTS} are allowed")));
            }
        }
        HEART_RATE
            .check(self.heart_rate_bpm)
            .map_err(|m| ModelError::new("heart_rate_bpm", m.replacen("heart_rate", "heart rate", 1)))?;
        self.driver.validate().map_err(|m| ModelError::new("driver", m))?;
        if let Some(v) = self.stressed_volume_ml {
            STRESSED_VOLUME.check(v).map_err(|m| {
                ModelError::new("stressed_volume_ml", m.replacen("stressed_volume", "stressed volume", 1))
            })?;
        }

        let mut names = BTreeSet::new();
        let mut check_name = |kind: &str, name: &str| -> Result<(), ModelError> {
            let element = format!("{kind} \"{name}\"");
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(ModelError::new(element, "names use letters, digits, '_' and '-' only"));
            }
            if RESERVED_NAMES.contains(&name) {
                return Err(ModelError::new(element, "this name is reserved for model-wide parameters"));
            }
            if !names.insert(name.to_string()) {
                return Err(ModelError::new(element, "duplicated name"));
            }
            Ok(())
        };
        for c in &self.compartments {
            check_name("compartment", &c.name)?;
        }
        for c in &self.connections {
            check_name("connection", &c.name)?;
        }
        for x in &self.external_pressures {
            check_name("external pressure", &x.name)?;
        }
        for x in &self.couplings {
            check_name("coupling", &x.name)?;
        }
        for x in &self.controllers {
            check_name("controller", &x.name)?;
        }
        if let Some(v) = self.total_volume_ml
            && !(v > 0.0 && v.is_finite())
        {
            return Err(ModelError::new("total_volume_ml", format!("must be a positive volume, got {v}")));
        }
        for name in &self.venous_compartments {
            let ok = self.compartment_index(name).is_some_and(|i| {
                matches!(
                    self.compartments[i].law,
                    CompartmentLaw::Linear(_) | CompartmentLaw::Exponential(_) | CompartmentLaw::Arctan(_)
                )
            });
            if !ok {
                return Err(ModelError::new(
                    "venous_compartments",
                    format!("\"{name}\" is not a vessel compartment of the model"),
                ));
            }
        }

        for c in &self.compartments {
            let element = format!("compartment \"{}\"", c.name);
            for (info, value) in c.law.values() {
                info.check(value).map_err(|m| ModelError::new(&element, m))?;
            }
            if let Some(v) = c.initial_volume_ml
                && !(0.0..=MAX_INITIAL_VOLUME_ML).contains(&v)
            {
                return Err(ModelError::new(
                    element,
                    format!("initial_volume_ml must be within [0, {MAX_INITIAL_VOLUME_ML}] ml, got {v}"),
                ));
            }
        }

        let mut degree: BTreeMap<&str, usize> = BTreeMap::new();
        let mut pairs = BTreeSet::new();
        for c in &self.connections {
            let element = format!("connection \"{}\"", c.name);
            for end in [&c.from, &c.to] {
                if self.compartment_index(end).is_none() {
                    return Err(ModelError::new(element, format!("unknown compartment \"{end}\"")));
                }
            }
            if c.from == c.to {
                return Err(ModelError::new(element, "joins a compartment to itself"));
            }
            if !pairs.insert((c.from.as_str(), c.to.as_str())) {
                return Err(ModelError::new(
                    element,
                    format!("duplicated connection {} → {} (combine parallel elements into one)", c.from, c.to),
                ));
            }
            let voigt_outflow = c.law.is_valve() && self.is_voigt_chamber(&c.from);
            for info in c.law.params() {
                if let Some(value) = c.law.param(info.key) {
                    // A Voigt chamber's outflow valve may be ideal (R = 0):
                    // the wall's viscosity k_R·P_max is its resistance.
                    if voigt_outflow && info.key == "resistance" && value == 0.0 {
                        continue;
                    }
                    info.check(value).map_err(|m| ModelError::new(&element, m))?;
                }
            }
            *degree.entry(c.from.as_str()).or_default() += 1;
            *degree.entry(c.to.as_str()).or_default() += 1;
        }
        for c in &self.compartments {
            let n = degree.get(c.name.as_str()).copied().unwrap_or(0);
            let needed = if c.law.is_boundary() { 1 } else { 2 };
            if n < needed {
                return Err(ModelError::new(
                    format!("compartment \"{}\"", c.name),
                    format!("is dangling: it has {n} connection(s), blood needs a way in and a way out"),
                ));
            }
        }
        self.check_connected()?;

        for x in &self.external_pressures {
            let element = format!("external pressure \"{}\"", x.name);
            if !x.law.pressure.is_finite() {
                return Err(ModelError::new(element, "pressure must be finite"));
            }
            for name in &x.law.compartments {
                if self.compartment_index(name).is_none() {
                    return Err(ModelError::new(element, format!("unknown compartment \"{name}\"")));
                }
            }
        }
        self.validate_couplings()?;
        self.validate_voigt()?;
        self.validate_controllers()?;
        self.validate_posture()?;
        Ok(())
    }

    /// Posture: sane values, known vessel compartments, no element named
    /// like its parameter prefixes; junction branches: no other connection
    /// into a junction's compartment is a junction of another kind.
    fn validate_posture(&self) -> Result<(), ModelError> {
        let Some(p) = &self.posture else { return Ok(()) };
        p.validate().map_err(|m| ModelError::new("posture", m))?;
        let names = p
            .hydrostatic
            .iter()
            .map(|h| &h.compartment)
            .chain(&p.lbnp)
            .chain(p.sequestration_sites.iter().map(|s| &s.compartment));
        for name in names {
            let ok = self
                .compartment_index(name)
                .is_some_and(|i| self.compartments[i].law.vessel_compliance_at(0.0).is_some());
            if !ok {
                return Err(ModelError::new("posture", format!("\"{name}\" is not a vessel compartment of the model")));
            }
        }
        if let Some(t) = &p.thoracic
            && !self.external_pressures.iter().any(|x| &x.name == t)
        {
            return Err(ModelError::new(
                "posture",
                format!("thoracic: \"{t}\" is not an external pressure of the model"),
            ));
        }
        let taken = |n: &str| {
            self.compartment_index(n).is_some()
                || self.connection_index(n).is_some()
                || self.external_pressures.iter().any(|x| x.name == n)
                || self.couplings.iter().any(|x| x.name == n)
                || self.controllers.iter().any(|x| x.name == n)
        };
        if let Some(n) = super::elements::POSTURE_PREFIXES.iter().find(|n| taken(n)) {
            return Err(ModelError::new(
                format!("element \"{n}\""),
                "this name is reserved for the posture's parameters",
            ));
        }
        Ok(())
    }

    /// True if `name` is a chamber with a Voigt viscoelastic wall.
    pub fn is_voigt_chamber(&self, name: &str) -> bool {
        self.compartment_index(name)
            .is_some_and(|i| matches!(&self.compartments[i].law, CompartmentLaw::Chamber(c) if c.is_voigt()))
    }

    /// A Voigt chamber has exactly one outflow valve (ideal or leaky) and is
    /// in no septum (a septum solves its chambers' own laws; a pericardium or
    /// external pressure only adds to the chamber's pressure).
    fn validate_voigt(&self) -> Result<(), ModelError> {
        for c in self.compartments.iter().filter(|c| self.is_voigt_chamber(&c.name)) {
            let element = format!("compartment \"{}\"", c.name);
            let valves = self
                .connections
                .iter()
                .filter(|x| x.from == c.name && matches!(x.law, ConnectionLaw::Valve(_) | ConnectionLaw::LeakyValve(_)))
                .count();
            if valves != 1 {
                return Err(ModelError::new(
                    element,
                    format!(
                        "a Voigt chamber (k_r > 0) needs exactly one outflow valve (ideal or leaky), it has {valves}"
                    ),
                ));
            }
            let in_septum = self
                .couplings
                .iter()
                .any(|x| matches!(x.law, CouplingLaw::Septum(_)) && x.law.compartments().contains(&c.name.as_str()));
            if in_septum {
                return Err(ModelError::new(element, "a Voigt chamber (k_r > 0) cannot be in a septum"));
            }
        }
        Ok(())
    }

    /// Controllers: known sensed compartment, resolvable targets, sane values.
    fn validate_controllers(&self) -> Result<(), ModelError> {
        for x in &self.controllers {
            let element = format!("controller \"{}\"", x.name);
            match &x.law {
                ControllerLaw::HeldtReflex(h) => {
                    h.validate().map_err(|m| ModelError::new(&element, m))?;
                    let heldt =
                        self.controllers.iter().filter(|c| matches!(c.law, ControllerLaw::HeldtReflex(_))).count();
                    if heldt > 1 {
                        return Err(ModelError::new(element, "a model has at most one Heldt reflex"));
                    }
                    let chamber =
                        |n: &str| self.compartment_index(n).is_some_and(|i| self.compartments[i].law.is_chamber());
                    if !chamber(&h.lv) || !chamber(&h.rv) {
                        return Err(ModelError::new(element, "lv and rv must name chambers"));
                    }
                    if self.compartment_index(&h.arterial_sensed).is_none() {
                        return Err(ModelError::new(
                            element,
                            format!("senses unknown compartment \"{}\"", h.arterial_sensed),
                        ));
                    }
                    if !self.external_pressures.iter().any(|x| x.name == h.thoracic_pressure) {
                        return Err(ModelError::new(
                            element,
                            format!("unknown external pressure \"{}\"", h.thoracic_pressure),
                        ));
                    }
                    if !self.connections.iter().any(|c| matches!(c.law, ConnectionLaw::Junction(_))) {
                        return Err(ModelError::new(element, "senses a caval junction the model does not have"));
                    }
                    for b in &h.beds {
                        self.controller_target(&format!("{}.resistance", b.resistance))
                            .and_then(|_| self.controller_target(&format!("{}.unstressed_volume", b.veins)))
                            .map_err(|m| ModelError::new(&element, format!("bed: {m}")))?;
                    }
                }
                ControllerLaw::CarotidBaroreflex(b) => {
                    b.validate().map_err(|m| ModelError::new(&element, m))?;
                    if self.compartment_index(&b.sensed).is_none() {
                        return Err(ModelError::new(element, format!("senses unknown compartment \"{}\"", b.sensed)));
                    }
                    if let Some(cp) = &b.cardiopulmonary
                        && self.compartment_index(&cp.sensed).is_none()
                    {
                        return Err(ModelError::new(
                            element,
                            format!("cardiopulmonary afferent senses unknown compartment \"{}\"", cp.sensed),
                        ));
                    }
                    for e in &b.effectors {
                        self.controller_target(&e.target)
                            .map_err(|m| ModelError::new(&element, format!("effector \"{}\": {m}", e.name)))?;
                    }
                }
            }
        }
        Ok(())
    }

    /// What a controller's target path (`lv.ees`, `sp.resistance`,
    /// `sv.unstressed_volume`, `heart_period`) writes.
    pub fn controller_target(&self, path: &str) -> Result<ControlTarget, String> {
        if path == "heart_period" {
            return Ok(ControlTarget::HeartPeriod);
        }
        let (name, key) = path.split_once('.').ok_or_else(|| format!("bad target \"{path}\""))?;
        if let Some(i) = self.compartment_index(name) {
            return match (&self.compartments[i].law, key) {
                (CompartmentLaw::Chamber(_), "ees") => Ok(ControlTarget::ChamberEes(i)),
                (
                    CompartmentLaw::Linear(_) | CompartmentLaw::Exponential(_) | CompartmentLaw::Arctan(_),
                    "unstressed_volume",
                ) => Ok(ControlTarget::UnstressedVolume(i)),
                _ => Err(format!("\"{path}\" cannot be controlled (chamber ees, vessel unstressed_volume)")),
            };
        }
        if let Some(j) = self.connection_index(name) {
            return match key {
                "resistance" if !self.connections[j].law.is_valve() => Ok(ControlTarget::Resistance(j)),
                _ => Err(format!("\"{path}\" cannot be controlled (a resistor's or inertial resistor's resistance)")),
            };
        }
        Err(format!("unknown target \"{path}\""))
    }

    /// Couplings: known chambers, sane parameters, no double counting.
    fn validate_couplings(&self) -> Result<(), ModelError> {
        let mut in_septum = BTreeSet::new();
        let mut in_sac = BTreeSet::new();
        for x in &self.couplings {
            let element = format!("coupling \"{}\"", x.name);
            for (info, value) in x.law.values() {
                info.check(value).map_err(|m| ModelError::new(&element, m))?;
            }
            let names = x.law.compartments();
            if names.is_empty() {
                return Err(ModelError::new(element, "couples no compartments"));
            }
            for name in &names {
                let Some(i) = self.compartment_index(name) else {
                    return Err(ModelError::new(element, format!("unknown compartment \"{name}\"")));
                };
                if self.compartments[i].law.is_boundary() {
                    return Err(ModelError::new(element, format!("\"{name}\" is a fixed-pressure boundary")));
                }
            }
            match &x.law {
                CouplingLaw::Septum(s) => {
                    if s.left == s.right {
                        return Err(ModelError::new(element, "joins a chamber to itself"));
                    }
                    for name in [&s.left, &s.right] {
                        let i = self.compartment_index(name).unwrap_or(0);
                        match &self.compartments[i].law {
                            CompartmentLaw::Chamber(_) => {}
                            other => {
                                return Err(ModelError::new(
                                    element,
                                    format!(
                                        "\"{name}\" must be a chamber (its law is the free wall), not {}",
                                        other.kind_name()
                                    ),
                                ));
                            }
                        }
                        if !in_septum.insert(name.clone()) {
                            return Err(ModelError::new(element, format!("\"{name}\" already shares a septum")));
                        }
                    }
                }
                CouplingLaw::Pericardium(p) => {
                    for name in p.compartments.iter().chain(&p.atria) {
                        if !in_sac.insert(name.clone()) {
                            return Err(ModelError::new(
                                element,
                                format!("\"{name}\" is already inside a pericardium"),
                            ));
                        }
                    }
                    if let Some(ext) = &p.external {
                        let Some(x) = self.external_pressures.iter().find(|x| &x.name == ext) else {
                            return Err(ModelError::new(element, format!("unknown external pressure \"{ext}\"")));
                        };
                        if let Some(dup) =
                            p.compartments.iter().chain(&p.atria).find(|c| x.law.compartments.contains(c))
                        {
                            return Err(ModelError::new(
                                element,
                                format!(
                                    "\"{dup}\" is in external pressure \"{ext}\"'s group too: the pericardium passes that pressure on, so it would count twice"
                                ),
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Every compartment must be reachable from the first one.
    fn check_connected(&self) -> Result<(), ModelError> {
        let n = self.compartments.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for c in &self.connections {
            if let (Some(a), Some(b)) = (self.compartment_index(&c.from), self.compartment_index(&c.to)) {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                parent[ra] = rb;
            }
        }
        let first = root(&mut parent, 0);
        for i in 1..n {
            if root(&mut parent, i) != first {
                return Err(ModelError::new(
                    format!("compartment \"{}\"", self.compartments[i].name),
                    format!(
                        "is not connected to \"{}\" (the model falls apart into separate loops)",
                        self.compartments[0].name
                    ),
                ));
            }
        }
        Ok(())
    }
}
