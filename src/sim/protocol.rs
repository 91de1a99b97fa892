//! Protocols: timed parameter changes over a run (tilt to 75° at 60 s, back
//! at 360 s), as data (`assets/protocols/*.json` or a user's file).
//!
//! ```json
//! { "name": "tilt-75", "description": "…", "model": "heldt",
//!   "duration_s": 600, "dt_s": 5e-4,
//!   "events": [ { "time_s": 60, "set": { "tilt.angle": 75, "sequestration.enabled": 1 } },
//!               { "time_s": 360, "set": { "tilt.angle": 0 } } ] }
//! ```
//! Times count from the protocol's start. The run starts from the model's
//! periodic steady state with its reflex frozen (`reflex.enabled` = 0, if it
//! has one; shooting), then the reflex is switched back on with an empty
//! history — with neutral set points that is the closed loop's steady state
//! (Heldt's protocol: the reflex history starts at zero error; docs/models/heldt.md).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::netlist::ModelError;
use super::simulation::{SimError, Simulation};
use super::{BeatSummary, SettleMethod};

/// Longest protocol \[s\] (a day).
pub const MAX_PROTOCOL_S: f64 = 86_400.0;
/// Most events in a protocol.
pub const MAX_EVENTS: usize = 1000;

/// One timed change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolEvent {
    /// When \[s from the protocol's start\].
    pub time_s: f64,
    /// Parameter path → value (clinical units), applied in path order.
    pub set: BTreeMap<String, f64>,
}

/// A protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// Name.
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// The model it is written for (a hint; any model with the parameters runs it).
    #[serde(default)]
    pub model: String,
    /// Length \[s\].
    pub duration_s: f64,
    /// Step \[s\] (the CLI's `--dt` overrides it).
    #[serde(default)]
    pub dt_s: Option<f64>,
    /// The changes, in time order.
    pub events: Vec<ProtocolEvent>,
}

/// (name, JSON) of the built-in protocols.
pub const PROTOCOL_FILES: &[(&str, &str)] = &[
    ("tilt-75", include_str!("../../assets/protocols/tilt-75.json")),
    ("lbnp-40", include_str!("../../assets/protocols/lbnp-40.json")),
    ("stand-and-sit", include_str!("../../assets/protocols/stand-and-sit.json")),
];

impl Protocol {
    /// Parses and checks a protocol.
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        if text.len() > super::netlist::MAX_NETLIST_BYTES {
            return Err(ModelError::new("protocol", "file too large"));
        }
        let p: Protocol = serde_json::from_str(text).map_err(|e| ModelError::new("protocol", e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// A built-in protocol by name.
    pub fn builtin(name: &str) -> Option<Result<Self, ModelError>> {
        PROTOCOL_FILES.iter().find(|(n, _)| *n == name).map(|(_, text)| Self::from_json(text))
    }

    /// Checks times and sizes.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.duration_s > 0.0 && self.duration_s <= MAX_PROTOCOL_S) {
            return Err(ModelError::new(
                "protocol",
                format!("duration_s must be within (0, {MAX_PROTOCOL_S}] s, got {}", self.duration_s),
            ));
        }
        if self.events.len() > MAX_EVENTS {
            return Err(ModelError::new("protocol", format!("at most {MAX_EVENTS} events")));
        }
        let mut last = 0.0;
        for e in &self.events {
            if !(e.time_s >= last && e.time_s <= self.duration_s) {
                return Err(ModelError::new(
                    "protocol",
                    format!("event times must be in order within [0, duration_s], got {}", e.time_s),
                ));
            }
            if e.set.values().any(|v| !v.is_finite()) {
                return Err(ModelError::new("protocol", format!("event at {} s: values must be finite", e.time_s)));
            }
            last = e.time_s;
        }
        Ok(())
    }

    /// Checks every event's parameters against a simulation's model
    /// (without changing it): unknown paths and out-of-range values.
    pub fn check_against(&self, sim: &Simulation) -> Result<(), ModelError> {
        let params = sim.network().params();
        for e in &self.events {
            for (path, &value) in &e.set {
                let p = params.iter().find(|p| &p.path == path).ok_or_else(|| {
                    ModelError::new(
                        format!("protocol event at {} s", e.time_s),
                        format!("unknown parameter \"{path}\""),
                    )
                })?;
                p.info().check(value).map_err(|m| ModelError::new(format!("protocol event at {} s", e.time_s), m))?;
            }
        }
        Ok(())
    }

    /// Settles `sim` (reflex frozen, see the module doc) and runs the
    /// protocol, calling `beat(time from the protocol's start, summary, sim)`
    /// at every beat end.
    pub fn run(
        &self,
        sim: &mut Simulation,
        mut beat: impl FnMut(f64, &BeatSummary, &Simulation),
    ) -> Result<(), ProtocolError> {
        self.check_against(sim).map_err(ProtocolError::Model)?;
        let reflex = sim.network().param("reflex.enabled").ok();
        if reflex.is_some() {
            sim.set_param("reflex.enabled", 0.0).map_err(ProtocolError::Model)?;
        }
        sim.reach_steady_state(SettleMethod::Shooting, 2000, super::beat::STEADY_STATE_TOLERANCE)
            .map_err(ProtocolError::Sim)?;
        if let Some(v) = reflex {
            sim.set_param("reflex.enabled", v).map_err(ProtocolError::Model)?;
        }
        let t0 = sim.state().time;
        let mut next = 0;
        while sim.state().time - t0 < self.duration_s - 1e-12 {
            while let Some(e) = self.events.get(next).filter(|e| e.time_s <= sim.state().time - t0 + 1e-12) {
                for (path, &value) in &e.set {
                    sim.set_param(path, value).map_err(ProtocolError::Model)?;
                }
                next += 1;
            }
            let finished = sim.step().cloned();
            if let Some(err) = sim.instability().cloned() {
                return Err(ProtocolError::Sim(err));
            }
            if let Some(b) = finished {
                beat(sim.state().time - t0, &b, sim);
            }
        }
        sim.check_health().map_err(ProtocolError::Sim)
    }
}

/// Why a protocol stopped.
#[derive(Clone, Debug)]
pub enum ProtocolError {
    /// A bad parameter path or value.
    Model(ModelError),
    /// The run became unstable.
    Sim(SimError),
}

impl std::fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProtocolError::Model(e) => write!(f, "{e}"),
            ProtocolError::Sim(e) => write!(f, "{e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_protocols_parse_and_fit_heldt() {
        let sim =
            Simulation::new(crate::sim::presets::model("heldt").expect("heldt"), crate::sim::Scheme::GaussSeidel, 1e-4)
                .expect("sim");
        for (name, _) in PROTOCOL_FILES {
            let p = Protocol::builtin(name).expect("listed").expect("parses");
            p.check_against(&sim).expect("fits heldt");
        }
        assert!(Protocol::from_json(r#"{"name":"x","duration_s":10,"events":[{"time_s":20,"set":{}}]}"#).is_err());
    }
}
