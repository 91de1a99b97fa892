//! The pure simulation core: no UI, no web, no clock, no randomness.
//!
//! Data flow: [`netlist::Netlist`] (serde model) → [`network::Network`]
//! (validated, index-based) → a [`schemes::Scheme`] steps the
//! [`network::State`] → [`beat::BeatAnalyzer`] turns steps into per-beat
//! read-outs. [`simulation::Simulation`] bundles them; [`presets`] holds the
//! thesis's models and the scenarios as data.

pub mod arteries;
pub mod beat;
pub mod driver;
pub mod elements;
pub mod fit;
pub mod limits;
pub mod linalg;
pub mod manoeuvre;
pub mod netlist;
pub mod network;
pub mod presets;
pub mod priors;
pub mod protocol;
mod reflex_fit;
pub mod schemes;
pub mod shooting;
pub mod simulation;
pub mod steady_states;
pub mod units;

pub use beat::BeatSummary;
pub use netlist::{ModelError, Netlist};
pub use network::{Network, State};
pub use schemes::Scheme;
pub use shooting::{SettleMethod, SettleReport};
pub use simulation::{AnalysedRun, SettleJob, SimError, Simulation};
