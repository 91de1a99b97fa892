//! Circuit elements, one per file, each documenting its equations.
//!
//! Compartments (nodes holding a volume and a pressure) and connections
//! (edges carrying a flow) are tagged enums so a netlist names them by `kind`
//! and the network dispatches without virtual calls in its hot loop.

mod arctan_compartment;
mod carotid_baroreflex;
mod caval_junction;
mod elastance_chamber;
mod exponential_compartment;
mod external_pressure;
mod heldt_reflex;
mod inertial_resistor;
mod inertial_valve;
mod leaky_valve;
mod linear_compartment;
mod pericardium;
mod posture;
mod pressure_boundary;
mod resistor;
mod septal_coupling;
mod valve;

pub use arctan_compartment::ArctanCompartment;
pub use carotid_baroreflex::{
    CONTROL_INTERVAL_S, Cardiopulmonary, CarotidBaroreflex, ControllerParam, ControllerState, DelayLine, Drive,
    Effector, HISTORY_INTERVAL_S, MAX_DELAY_S, Rates,
};
pub use caval_junction::{JunctionBranch, junction_pressure};
pub use elastance_chamber::{Edpvr, ElastanceChamber, voigt_outflow, voigt_pressure};
pub use exponential_compartment::ExponentialCompartment;
pub use external_pressure::ExternalPressure;
pub use heldt_reflex::{
    CES_FLOOR_LV, CES_FLOOR_RV, HELDT_REFLEX_PARAMS, HeldtReflex, HeldtReflexState, REFLEX_INTERVAL_S, ReflexBed,
    Triangle, history_len as heldt_history_len,
};
pub use inertial_resistor::InertialResistor;
pub use inertial_valve::InertialValve;
pub use leaky_valve::LeakyValve;
pub use linear_compartment::LinearCompartment;
pub use pericardium::Pericardium;
pub use posture::{
    HydrostaticBias, LBNP, PMAX, POSTURE_PREFIXES, Posture, Ramp, SEQ_ENABLED, SEQ_TAU, SEQ_V70, SEQ_V85,
    SequestrationSite, THORACIC_DROP, TILT_ANGLE, TILT_RAMP, lag_step,
};
pub use pressure_boundary::PressureBoundary;
pub use resistor::Resistor;
pub use septal_coupling::{
    SEPTUM_MAX_ITERATIONS, SEPTUM_TOLERANCE_ML, SeptalCoupling, SeptumCache, SeptumSolution, WarmStart,
};
pub use valve::Valve;

use serde::{Deserialize, Serialize};

use crate::sim::units::Unit;

/// Which values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamScale {
    /// Strictly positive, often spanning decades (resistances, compliances).
    Positive,
    /// Zero or positive (volumes).
    NonNegative,
    /// Any finite value (intercepts, pressures).
    Any,
}

/// Description of one settable parameter of an element.
///
/// Its allowed range `[min, max]` (clinical units) is stated here, in the
/// element's parameter table, and nowhere else: [`ParamInfo::check`] enforces it
/// for netlist files, share links, sliders, the scripting hook and `--set`
/// alike, and the sliders span it. [`ParamInfo::new`] gives the range of
/// [`default_range`] for the unit and scale; an element narrows or widens it with
/// [`ParamInfo::range`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamInfo {
    /// Key within the element, e.g. `resistance`.
    pub key: &'static str,
    /// Human label.
    pub label: &'static str,
    /// Clinical unit.
    pub unit: Unit,
    /// Admissible values.
    pub scale: ParamScale,
    /// Smallest allowed value (clinical unit).
    pub min: f64,
    /// Largest allowed value (clinical unit).
    pub max: f64,
}

/// The allowed range of a parameter of a unit and scale, unless its element
/// states another: physiological values with a wide margin (about a decade
/// beyond the presets and scenarios, which sit well inside), cut where the
/// numbers stop meaning anything (a zero resistance, a negative compliance).
pub const fn default_range(unit: Unit, scale: ParamScale) -> (f64, f64) {
    match (unit, scale) {
        (Unit::Resistance, _) => (1e-4, 100.0),
        (Unit::Compliance, _) => (0.01, 1e4),
        (Unit::Elastance, _) => (1e-5, 1e3),
        (Unit::Inertance, _) => (1e-7, 1.0),
        (Unit::Stiffness, _) => (1e-4, 1.0),
        (Unit::Pressure, ParamScale::Any) => (-100.0, 300.0),
        (Unit::Pressure, _) => (1e-4, 100.0),
        (Unit::Volume, ParamScale::Any) => (-500.0, 2000.0),
        (Unit::Volume, ParamScale::NonNegative) => (0.0, 5000.0),
        (Unit::Volume, ParamScale::Positive) => (1.0, 10000.0),
        (Unit::Time, _) => (1e-3, 10.0),
        (Unit::PerSecondSquared, _) => (0.1, 1e5),
        (Unit::HeartRate, _) => (10.0, 300.0),
        (_, ParamScale::NonNegative) => (0.0, 1e6),
        (_, ParamScale::Positive) => (1e-6, 1e6),
        (_, ParamScale::Any) => (-1e6, 1e6),
    }
}

impl ParamInfo {
    /// Builds a parameter description with the [`default_range`] of its unit and scale.
    pub const fn new(key: &'static str, label: &'static str, unit: Unit, scale: ParamScale) -> Self {
        let (min, max) = default_range(unit, scale);
        Self { key, label, unit, scale, min, max }
    }

    /// The same parameter with the allowed range `[min, max]`.
    pub const fn range(self, min: f64, max: f64) -> Self {
        Self { min, max, ..self }
    }

    /// The allowed range as text with its unit, e.g. `[10, 300] bpm`.
    pub fn range_text(&self) -> String {
        range_text(self.min, self.max, self.unit)
    }

    /// True for a valve's backflow factor, where +∞ (a competent valve) is allowed too.
    pub fn allows_infinity(&self) -> bool {
        self.key == "backflow_factor"
    }

    /// Checks a value against this parameter's allowed range; the message
    /// names the parameter, the range and the unit.
    pub fn check(&self, value: f64) -> Result<(), String> {
        let ok = (value >= self.min && value <= self.max) || (self.allows_infinity() && value == f64::INFINITY);
        if ok {
            Ok(())
        } else {
            let competent = if self.allows_infinity() { " (or inf: a competent valve)" } else { "" };
            Err(format!("{} must be within {}{competent}, got {}", self.key, self.range_text(), show_value(value)))
        }
    }
}

/// `[min, max] unit` as printed in messages and by `haemolab models`.
pub fn range_text(min: f64, max: f64, unit: Unit) -> String {
    let unit = unit.symbol();
    let sep = if unit.is_empty() { "" } else { " " };
    format!("[{}, {}]{sep}{unit}", show_value(min), show_value(max))
}

/// A number as a message shows it: plainly between 10⁻⁴ and 10⁷, else in
/// exponent form (`8e-5`, `1e-300`), so a tiny or huge value stays short.
pub fn show_value(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e7).contains(&v.abs()) { format!("{v}") } else { format!("{v:e}") }
}

/// A compartment's pressure–volume law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CompartmentLaw {
    /// Linear vessel.
    Linear(LinearCompartment),
    /// Exponential vessel.
    Exponential(ExponentialCompartment),
    /// Arctan (saturating) vessel (Heldt's veins).
    Arctan(ArctanCompartment),
    /// Time-varying elastance chamber (ventricle).
    Chamber(ElastanceChamber),
    /// Fixed-pressure boundary.
    Boundary(PressureBoundary),
}

impl CompartmentLaw {
    /// P(V, e) \[mmHg\] before any external pressure.
    #[inline]
    pub fn pressure(&self, volume: f64, activation: f64) -> f64 {
        match self {
            CompartmentLaw::Linear(c) => c.pressure(volume),
            CompartmentLaw::Exponential(c) => c.pressure(volume),
            CompartmentLaw::Arctan(c) => c.pressure(volume),
            CompartmentLaw::Chamber(c) => c.pressure(volume, activation),
            CompartmentLaw::Boundary(b) => b.pressure,
        }
    }

    /// Volume of the relaxed (e = 0) compartment at a pressure; `None` for a boundary.
    pub fn relaxed_volume_at(&self, pressure: f64) -> Option<f64> {
        match self {
            CompartmentLaw::Linear(c) => Some(c.volume_at(pressure)),
            CompartmentLaw::Exponential(c) => Some(c.volume_at(pressure)),
            CompartmentLaw::Arctan(c) => Some(c.volume_at(pressure)),
            CompartmentLaw::Chamber(c) => Some(c.edpvr.volume_at(pressure)),
            CompartmentLaw::Boundary(_) => None,
        }
    }

    /// Unstressed volume counted outside the stressed volume (vessels only).
    pub fn unstressed_volume(&self) -> f64 {
        match self {
            CompartmentLaw::Linear(c) => c.unstressed_volume,
            CompartmentLaw::Exponential(c) => c.unstressed_volume,
            CompartmentLaw::Arctan(c) => c.unstressed_volume,
            CompartmentLaw::Chamber(_) | CompartmentLaw::Boundary(_) => 0.0,
        }
    }

    /// The unstressed volume's slot (vessels only).
    pub(crate) fn unstressed_volume_mut(&mut self) -> Option<&mut f64> {
        match self {
            CompartmentLaw::Linear(c) => Some(&mut c.unstressed_volume),
            CompartmentLaw::Exponential(c) => Some(&mut c.unstressed_volume),
            CompartmentLaw::Arctan(c) => Some(&mut c.unstressed_volume),
            CompartmentLaw::Chamber(_) | CompartmentLaw::Boundary(_) => None,
        }
    }

    /// dV/dP of a vessel at a volume \[ml/mmHg\] (`None` for chambers and boundaries).
    pub fn vessel_compliance_at(&self, volume: f64) -> Option<f64> {
        match self {
            CompartmentLaw::Linear(c) => Some(c.compliance_at(volume)),
            CompartmentLaw::Exponential(c) => Some(c.compliance_at(volume)),
            CompartmentLaw::Arctan(c) => Some(c.compliance_at(volume)),
            CompartmentLaw::Chamber(_) | CompartmentLaw::Boundary(_) => None,
        }
    }

    /// True for a fixed-pressure boundary (its volume is not blood in the loop).
    pub fn is_boundary(&self) -> bool {
        matches!(self, CompartmentLaw::Boundary(_))
    }

    /// True for a time-varying elastance chamber.
    pub fn is_chamber(&self) -> bool {
        matches!(self, CompartmentLaw::Chamber(_))
    }

    /// The element kind's name, as in the netlist.
    pub fn kind_name(&self) -> &'static str {
        match self {
            CompartmentLaw::Linear(_) => "linear",
            CompartmentLaw::Exponential(_) => "exponential",
            CompartmentLaw::Arctan(_) => "arctan",
            CompartmentLaw::Chamber(_) => "chamber",
            CompartmentLaw::Boundary(_) => "boundary",
        }
    }

    /// Parameters this law has.
    pub fn params(&self) -> &'static [ParamInfo] {
        match self {
            CompartmentLaw::Linear(_) => LinearCompartment::PARAMS,
            CompartmentLaw::Exponential(_) => ExponentialCompartment::PARAMS,
            CompartmentLaw::Arctan(_) => ArctanCompartment::PARAMS,
            CompartmentLaw::Chamber(c) => c.params(),
            CompartmentLaw::Boundary(_) => PressureBoundary::PARAMS,
        }
    }

    /// Mutable access to a parameter by key.
    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match self {
            CompartmentLaw::Linear(c) => c.param_mut(key),
            CompartmentLaw::Exponential(c) => c.param_mut(key),
            CompartmentLaw::Arctan(c) => c.param_mut(key),
            CompartmentLaw::Chamber(c) => c.param_mut(key),
            CompartmentLaw::Boundary(b) => b.param_mut(key),
        }
    }

    /// Every parameter value, in [`Self::params`] order.
    pub fn values(&self) -> Vec<(ParamInfo, f64)> {
        let mut copy = self.clone();
        self.params().iter().filter_map(|info| copy.param_mut(info.key).map(|v| (*info, *v))).collect()
    }
}

/// A connection's flow law.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ConnectionLaw {
    /// Linear resistor.
    Resistor(Resistor),
    /// Resistor with inertance.
    InertialResistor(InertialResistor),
    /// Ideal valve.
    Valve(Valve),
    /// Valve with regurgitant backflow.
    LeakyValve(LeakyValve),
    /// Valve with inertia, closing on zero flow (optionally regurgitant).
    InertialValve(InertialValve),
    /// A branch into a zero-capacitance caval junction with one inlet valve.
    Junction(JunctionBranch),
}

impl ConnectionLaw {
    /// True if the flow is a state variable (it has an inertance).
    pub fn is_inertial(&self) -> bool {
        matches!(self, ConnectionLaw::InertialResistor(_) | ConnectionLaw::InertialValve(_))
    }

    /// True for the valve kinds (they open and close).
    pub fn is_valve(&self) -> bool {
        matches!(self, ConnectionLaw::Valve(_) | ConnectionLaw::LeakyValve(_) | ConnectionLaw::InertialValve(_))
    }

    /// The element kind's name, as in the netlist.
    pub fn kind_name(&self) -> &'static str {
        match self {
            ConnectionLaw::Resistor(_) => "resistor",
            ConnectionLaw::InertialResistor(_) => "inertial_resistor",
            ConnectionLaw::Valve(_) => "valve",
            ConnectionLaw::LeakyValve(_) => "leaky_valve",
            ConnectionLaw::InertialValve(_) => "inertial_valve",
            ConnectionLaw::Junction(_) => "junction",
        }
    }

    /// The forward resistance every connection has \[mmHg·s/ml\].
    pub fn resistance(&self) -> f64 {
        match self {
            ConnectionLaw::Resistor(c) => c.resistance,
            ConnectionLaw::InertialResistor(c) => c.resistance,
            ConnectionLaw::Valve(c) => c.resistance,
            ConnectionLaw::LeakyValve(c) => c.resistance,
            ConnectionLaw::InertialValve(c) => c.resistance,
            ConnectionLaw::Junction(c) => c.resistance,
        }
    }

    /// The forward resistance's slot.
    pub(crate) fn resistance_mut(&mut self) -> Option<&mut f64> {
        Some(match self {
            ConnectionLaw::Resistor(c) => &mut c.resistance,
            ConnectionLaw::InertialResistor(c) => &mut c.resistance,
            ConnectionLaw::Valve(c) => &mut c.resistance,
            ConnectionLaw::LeakyValve(c) => &mut c.resistance,
            ConnectionLaw::InertialValve(c) => &mut c.resistance,
            ConnectionLaw::Junction(c) => &mut c.resistance,
        })
    }

    /// Parameters this law has.
    pub fn params(&self) -> &'static [ParamInfo] {
        match self {
            ConnectionLaw::Resistor(_) => Resistor::PARAMS,
            ConnectionLaw::InertialResistor(_) => InertialResistor::PARAMS,
            ConnectionLaw::Valve(_) => Valve::PARAMS,
            ConnectionLaw::LeakyValve(_) => LeakyValve::PARAMS,
            ConnectionLaw::InertialValve(_) => InertialValve::PARAMS,
            ConnectionLaw::Junction(_) => JunctionBranch::PARAMS,
        }
    }

    /// Current value of a parameter; a competent valve's backflow factor is +∞.
    pub fn param(&self, key: &str) -> Option<f64> {
        match (self, key) {
            (ConnectionLaw::Valve(_), "backflow_factor") => Some(f64::INFINITY),
            (ConnectionLaw::InertialValve(v), "backflow_factor") => Some(v.backflow_factor_or_infinity()),
            _ => self.clone().param_mut(key).map(|v| *v),
        }
    }

    /// Sets a parameter. Setting a finite `backflow_factor` on an ideal valve
    /// makes it leak; setting it to +∞ makes a leaky valve competent again.
    pub fn set_param(&mut self, key: &str, value: f64) -> Result<(), String> {
        match (&*self, key) {
            (ConnectionLaw::Valve(v), "backflow_factor") => {
                if value.is_finite() {
                    *self = ConnectionLaw::LeakyValve(LeakyValve { resistance: v.resistance, backflow_factor: value });
                }
                Ok(())
            }
            (ConnectionLaw::LeakyValve(v), "backflow_factor") if value.is_infinite() => {
                *self = ConnectionLaw::Valve(Valve { resistance: v.resistance });
                Ok(())
            }
            (ConnectionLaw::InertialValve(_), "backflow_factor") => {
                if let ConnectionLaw::InertialValve(v) = self {
                    v.set_backflow_factor(value);
                }
                Ok(())
            }
            _ => match self.param_mut(key) {
                Some(slot) => {
                    *slot = value;
                    Ok(())
                }
                None => Err(format!("a {} has no parameter {key}", self.kind_name())),
            },
        }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match self {
            ConnectionLaw::Resistor(c) => c.param_mut(key),
            ConnectionLaw::InertialResistor(c) => c.param_mut(key),
            ConnectionLaw::Valve(c) => c.param_mut(key),
            ConnectionLaw::LeakyValve(c) => c.param_mut(key),
            ConnectionLaw::InertialValve(c) => c.param_mut(key),
            ConnectionLaw::Junction(c) => c.param_mut(key),
        }
    }

    /// Algebraic flow \[ml/s\] for a non-inertial connection in a given valve mode.
    #[inline]
    pub fn algebraic_flow(&self, pressure_drop: f64, open: bool) -> f64 {
        match self {
            ConnectionLaw::Resistor(c) => c.flow(pressure_drop),
            ConnectionLaw::Valve(c) => c.flow(pressure_drop, open),
            ConnectionLaw::LeakyValve(c) => c.flow(pressure_drop, open),
            // A lone branch (the network evaluates whole junctions).
            ConnectionLaw::Junction(c) => pressure_drop.max(0.0) / c.resistance,
            ConnectionLaw::InertialResistor(_) | ConnectionLaw::InertialValve(_) => 0.0,
        }
    }

    /// dQ/dt \[ml/s²\] for an inertial connection in a given mode (0 otherwise).
    #[inline]
    pub fn flow_rate_of_change(&self, pressure_drop: f64, flow: f64, open: bool) -> f64 {
        match self {
            ConnectionLaw::InertialResistor(c) => c.flow_rate_of_change(pressure_drop, flow),
            ConnectionLaw::InertialValve(c) => c.flow_rate_of_change(pressure_drop, flow, open),
            _ => 0.0,
        }
    }

    /// The flow after one Gauss–Seidel/Jacobi-like step, from the pressure drop
    /// the scheme supplies; updates the valve's open state.
    #[inline]
    pub fn explicit_step(&self, pressure_drop: f64, flow: f64, open: &mut bool, dt: f64) -> f64 {
        match self {
            ConnectionLaw::Resistor(c) => c.flow(pressure_drop),
            ConnectionLaw::Valve(c) => {
                *open = pressure_drop > 0.0;
                c.flow(pressure_drop, *open)
            }
            ConnectionLaw::LeakyValve(c) => {
                *open = pressure_drop > 0.0;
                c.flow(pressure_drop, *open)
            }
            ConnectionLaw::InertialResistor(c) => flow + dt * c.flow_rate_of_change(pressure_drop, flow),
            ConnectionLaw::InertialValve(c) => c.step(pressure_drop, flow, open, dt),
            ConnectionLaw::Junction(c) => {
                *open = pressure_drop > 0.0;
                pressure_drop.max(0.0) / c.resistance
            }
        }
    }

    /// The valve mode consistent with a state (used at start and after jumps).
    pub fn consistent_mode(&self, pressure_drop: f64, flow: f64, open: bool) -> bool {
        match self {
            ConnectionLaw::Resistor(_) | ConnectionLaw::InertialResistor(_) => true,
            ConnectionLaw::Valve(_) | ConnectionLaw::LeakyValve(_) | ConnectionLaw::Junction(_) => pressure_drop > 0.0,
            ConnectionLaw::InertialValve(v) => v.consistent_mode(pressure_drop, flow, open),
        }
    }

    /// True if the flow state is held at zero while shut (a competent inertial
    /// valve); a leaking inertial valve carries its backflow while shut.
    #[inline]
    pub fn seals_when_shut(&self) -> bool {
        matches!(self, ConnectionLaw::InertialValve(v) if !v.leaks())
    }

    /// Switching function for event location: its sign change ends the mode.
    /// Positive while the current mode stays valid.
    #[inline]
    pub fn switching_function(&self, pressure_drop: f64, flow: f64, open: bool) -> f64 {
        match self {
            // A junction's flows are continuous in the pressures: no event.
            ConnectionLaw::Resistor(_) | ConnectionLaw::InertialResistor(_) | ConnectionLaw::Junction(_) => 1.0,
            ConnectionLaw::Valve(_) | ConnectionLaw::LeakyValve(_) => {
                if open {
                    pressure_drop
                } else {
                    -pressure_drop
                }
            }
            ConnectionLaw::InertialValve(v) => v.switching_function(pressure_drop, flow, open),
        }
    }
}

// ---- Couplings between compartments (Smith 2004: septum, pericardium) ----

/// An element that couples the pressures of several compartments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CouplingLaw {
    /// Interventricular septum between two chambers.
    Septum(SeptalCoupling),
    /// Pericardial sac around a group of compartments.
    Pericardium(Pericardium),
}

impl CouplingLaw {
    /// The element kind's name, as in the netlist.
    pub fn kind_name(&self) -> &'static str {
        match self {
            CouplingLaw::Septum(_) => "septum",
            CouplingLaw::Pericardium(_) => "pericardium",
        }
    }

    /// Parameters this law has.
    pub fn params(&self) -> &'static [ParamInfo] {
        match self {
            CouplingLaw::Septum(_) => SeptalCoupling::PARAMS,
            CouplingLaw::Pericardium(_) => Pericardium::PARAMS,
        }
    }

    /// Names of the compartments it couples (a pericardium's switched atria included).
    pub fn compartments(&self) -> Vec<&str> {
        match self {
            CouplingLaw::Septum(s) => vec![s.left.as_str(), s.right.as_str()],
            CouplingLaw::Pericardium(p) => p.compartments.iter().chain(&p.atria).map(String::as_str).collect(),
        }
    }

    /// The compartments it couples now (a pericardium's switched atria only while on).
    pub fn members(&self) -> Vec<&str> {
        match self {
            CouplingLaw::Pericardium(p) => p.enclosed(),
            CouplingLaw::Septum(_) => self.compartments(),
        }
    }

    /// Mutable access to a parameter by key.
    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match self {
            CouplingLaw::Septum(s) => s.param_mut(key),
            CouplingLaw::Pericardium(p) => p.param_mut(key),
        }
    }

    /// Every parameter value, in [`Self::params`] order.
    pub fn values(&self) -> Vec<(ParamInfo, f64)> {
        let mut copy = self.clone();
        self.params().iter().filter_map(|info| copy.param_mut(info.key).map(|v| (*info, *v))).collect()
    }
}

// ---- Controllers (Ursino 1998: carotid baroreflex) ----

/// An element that senses the state and writes parameters every step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerLaw {
    /// Ursino's carotid baroreflex.
    CarotidBaroreflex(CarotidBaroreflex),
    /// Heldt's arterial and cardiopulmonary reflexes.
    HeldtReflex(HeldtReflex),
}

impl ControllerLaw {
    /// The element kind's name, as in the netlist.
    pub fn kind_name(&self) -> &'static str {
        match self {
            ControllerLaw::CarotidBaroreflex(_) => "carotid_baroreflex",
            ControllerLaw::HeldtReflex(_) => "heldt_reflex",
        }
    }
}
