//! What the app knows, without drawing: the running core and its traces, the
//! trend, the baseline, settings, budgets, links/CSV/PNG, the comparison, the
//! fit and manoeuvre state, and the value types the commands carry. Imports
//! `sim` and itself only.

pub mod baseline;
pub mod budgets;
pub mod clock;
pub mod compare;
pub mod core;
pub mod embed;
pub mod fit;
pub mod manoeuvre;
pub mod readouts;
pub mod settings;
pub mod share;
pub mod text;
pub mod traces;
pub mod trend;
