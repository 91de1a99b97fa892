//! HaemoLab: a lumped-parameter (0D) circulation simulator.
//!
//! - [`sim`]: the pure simulation core (netlists, elements, schemes, beat analysis).
//! - `app` (feature `gui`): the egui front end, shared by the web and desktop builds.
//! - `cli` (native): the `haemolab` command-line runner.
//! - `batch` (native): many parameter sets to the steady state in parallel (`haemolab batch`, the Python package).

pub mod sim;

#[cfg(feature = "gui")]
pub mod app;

#[cfg(all(target_arch = "wasm32", feature = "gui"))]
pub mod web;

#[cfg(all(target_arch = "wasm32", feature = "gui"))]
pub mod web_mirror;

#[cfg(not(target_arch = "wasm32"))]
pub mod cli;

#[cfg(not(target_arch = "wasm32"))]
pub mod batch;
