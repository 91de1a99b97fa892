//! 1D arterial blood flow: Formaggia and Veneziani's one-dimensional model of a tree of
//! elastic vessels [thesis §2.2–2.3], the benchmark networks of Boileau et al. (2015) and
//! ADAN56 as data (`assets/arteries/*.json`).
//!
//! * [`tube_law`]: the elastic wall (pressure ↔ area, wave speed, compliance) and a
//!   vessel's lumped R, L, C [thesis 2.12–2.14];
//! * [`network`](mod@network): the JSON format, its validation and the tree's connectivity;
//! * [`tree`]: the grids, the two-step Lax–Wendroff scheme, the characteristic boundary
//!   relation and its closures (inflow, junction, Windkessel, absorbing);
//! * [`readout`]: waveforms at sites, beat read-outs, arrival times, pulse-wave velocity;
//! * [`closed_loop`](mod@closed_loop): a tree in a closed loop with a beating heart (the thesis's
//!   six-compartment circulation with a tree for its aorta), or with the tree's lumped
//!   reduction in its place.
//!
//! SI units inside (Pa, m, m³/s); clinical units in the files and the read-outs.
//! The networks are open-loop (a prescribed inflow or pressure at the root); the closed
//! loops around them (`assets/arteries/loops/*.json`) have a registry of their own
//! ([`closed_loops`]). Both live apart from the 0D models of the app.

pub mod closed_loop;
pub mod network;
pub mod readout;
pub mod tree;
pub mod tube_law;

pub use closed_loop::{ArterialModel, ClosedLoop, ClosedLoopFile};
pub use network::{JunctionLaw, NetworkFile};
pub use tree::{ArterialTree, BuildOptions, Probe};

/// A failure of a 1D network: bad input or a run that broke down (state kept).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArteryError(pub String);

impl ArteryError {
    /// An error with this message.
    pub fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }
}

impl std::fmt::Display for ArteryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ArteryError {}

/// The built-in 1D networks: (name, JSON text).
pub const NETWORKS: &[(&str, &str)] = &[
    ("formaggia-single", include_str!("../../../assets/arteries/formaggia-single.json")),
    ("boileau-single-pulse", include_str!("../../../assets/arteries/boileau-single-pulse.json")),
    ("boileau-aortic-bifurcation", include_str!("../../../assets/arteries/boileau-aortic-bifurcation.json")),
    ("adan56", include_str!("../../../assets/arteries/adan56.json")),
];

/// Names of the built-in networks.
pub fn networks() -> impl Iterator<Item = &'static str> {
    NETWORKS.iter().map(|(name, _)| *name)
}

/// A built-in network by name, parsed and validated.
pub fn network(name: &str) -> Result<NetworkFile, ArteryError> {
    let (_, text) = NETWORKS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        ArteryError::new(format!(
            "unknown network \"{name}\" (built in: {})",
            networks().collect::<Vec<_>>().join(", ")
        ))
    })?;
    NetworkFile::from_json(text)
}

/// The built-in closed loops: (name, JSON text).
pub const CLOSED_LOOPS: &[(&str, &str)] =
    &[("six-adan56", include_str!("../../../assets/arteries/loops/six-adan56.json"))];

/// Names of the built-in closed loops.
pub fn closed_loops() -> impl Iterator<Item = &'static str> {
    CLOSED_LOOPS.iter().map(|(name, _)| *name)
}

/// A built-in closed loop by name, parsed and validated.
pub fn closed_loop(name: &str) -> Result<ClosedLoopFile, ArteryError> {
    let (_, text) = CLOSED_LOOPS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        ArteryError::new(format!(
            "unknown closed loop \"{name}\" (built in: {})",
            closed_loops().collect::<Vec<_>>().join(", ")
        ))
    })?;
    ClosedLoopFile::from_json(text)
}
