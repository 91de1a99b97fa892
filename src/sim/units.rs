//! Unit conversions, all in one place.
//!
//! The simulation core works in **clinical units** throughout:
//! pressure mmHg, volume ml, flow ml/s, time s, elastance mmHg/ml,
//! compliance ml/mmHg, resistance mmHg·s/ml, inertance mmHg·s²/ml.
//! The thesis states its parameters in SI (Pa, m³, Pa·s/m³, ...); the
//! functions here convert those, and the display units (kPa, L/min) a user
//! may choose.

/// Pascals in one mmHg.
pub const PA_PER_MMHG: f64 = 133.322;
/// Cubic metres in one millilitre.
pub const M3_PER_ML: f64 = 1e-6;
/// Kilopascals in one mmHg.
pub const KPA_PER_MMHG: f64 = PA_PER_MMHG / 1000.0;

/// Elastance Pa/m³ → mmHg/ml (e.g. Ees 100e6 → 0.750).
pub fn elastance_from_si(pa_per_m3: f64) -> f64 {
    pa_per_m3 * M3_PER_ML / PA_PER_MMHG
}

/// Compliance m³/Pa → ml/mmHg (the reciprocal of [`elastance_from_si`]).
pub fn compliance_from_si(m3_per_pa: f64) -> f64 {
    m3_per_pa / M3_PER_ML * PA_PER_MMHG
}

/// Resistance Pa·s/m³ → mmHg·s/ml (e.g. Rsys 170e6 → 1.275).
pub fn resistance_from_si(pa_s_per_m3: f64) -> f64 {
    pa_s_per_m3 * M3_PER_ML / PA_PER_MMHG
}

/// Inertance Pa·s²/m³ → mmHg·s²/ml.
pub fn inertance_from_si(pa_s2_per_m3: f64) -> f64 {
    pa_s2_per_m3 * M3_PER_ML / PA_PER_MMHG
}

/// Pressure Pa → mmHg.
pub fn pressure_from_si(pa: f64) -> f64 {
    pa / PA_PER_MMHG
}

/// Exponential stiffness λ in m⁻³ → ml⁻¹.
pub fn stiffness_from_si(per_m3: f64) -> f64 {
    per_m3 * M3_PER_ML
}

/// mmHg → kPa, for the display toggle.
pub fn mmhg_to_kpa(mmhg: f64) -> f64 {
    mmhg * KPA_PER_MMHG
}

/// kPa → mmHg.
pub fn kpa_to_mmhg(kpa: f64) -> f64 {
    kpa / KPA_PER_MMHG
}

/// Flow ml/s → L/min (cardiac output).
pub fn ml_per_s_to_l_per_min(ml_per_s: f64) -> f64 {
    ml_per_s * 60.0 / 1000.0
}

/// A percentage (EF typed as 35 %) as a fraction (0.35).
pub fn percent_to_fraction(percent: f64) -> f64 {
    percent / 100.0
}

/// A fraction (0.35) as a percentage (35 %).
pub fn fraction_to_percent(fraction: f64) -> f64 {
    fraction * 100.0
}

/// Heart rate bpm → beat period s.
pub fn period_from_bpm(bpm: f64) -> f64 {
    60.0 / bpm
}

/// LV end-diastolic volume \[ml\] from the M-mode/2-D internal diameter
/// LVIDd \[cm\] by Teichholz (1976): V = 7/(2.4 + D) · D³.
pub fn teichholz_volume_ml(diameter_cm: f64) -> f64 {
    7.0 / (2.4 + diameter_cm) * diameter_cm.powi(3)
}

/// Body surface area \[m²\] by Mosteller (1987): √(height \[cm\] · weight \[kg\] / 3600).
pub fn mosteller_bsa_m2(height_cm: f64, weight_kg: f64) -> f64 {
    (height_cm * weight_kg / 3600.0).sqrt()
}

/// Pulmonary wedge (mean left-atrial) pressure \[mmHg\] estimated from the
/// Doppler ratio E/e′ of early mitral inflow to early annular velocity, by
/// Nagueh et al. (1997): PCWP = 1.24 · E/e′ + 1.9.
pub fn wedge_from_e_over_e_prime_mmhg(ratio: f64) -> f64 {
    1.24f64.mul_add(ratio, 1.9)
}

/// Cardiac output \[L/min\] from the cardiac index \[L/min/m²\] and the BSA \[m²\].
pub fn cardiac_output_from_index(index_l_min_m2: f64, bsa_m2: f64) -> f64 {
    index_l_min_m2 * bsa_m2
}

/// Metres in one millimetre (vessel lengths and radii of the 1D arterial networks).
pub const M_PER_MM: f64 = 1e-3;

/// mmHg → Pa.
pub fn pressure_to_si(mmhg: f64) -> f64 {
    mmhg * PA_PER_MMHG
}

/// Resistance mmHg·s/ml → Pa·s/m³ (the reciprocal of [`resistance_from_si`]).
pub fn resistance_to_si(mmhg_s_per_ml: f64) -> f64 {
    mmhg_s_per_ml * PA_PER_MMHG / M3_PER_ML
}

/// Compliance ml/mmHg → m³/Pa (the reciprocal of [`compliance_from_si`]).
pub fn compliance_to_si(ml_per_mmhg: f64) -> f64 {
    ml_per_mmhg * M3_PER_ML / PA_PER_MMHG
}

/// Flow ml/s → m³/s.
pub fn flow_to_si(ml_per_s: f64) -> f64 {
    ml_per_s * M3_PER_ML
}

/// Flow m³/s → ml/s.
pub fn flow_from_si(m3_per_s: f64) -> f64 {
    m3_per_s / M3_PER_ML
}

/// Volume ml → m³.
pub fn volume_to_si(ml: f64) -> f64 {
    ml * M3_PER_ML
}

/// Hydraulic conductance m³/(s·Pa) → ml/(s·mmHg) (a 1D vessel end's flow per pressure).
pub fn conductance_from_si(m3_per_s_pa: f64) -> f64 {
    m3_per_s_pa * PA_PER_MMHG / M3_PER_ML
}

/// Volume m³ → ml.
pub fn volume_from_si(m3: f64) -> f64 {
    m3 / M3_PER_ML
}

/// Length mm → m.
pub fn length_to_si(mm: f64) -> f64 {
    mm * M_PER_MM
}

/// Length m → mm.
pub fn length_from_si(m: f64) -> f64 {
    m / M_PER_MM
}

/// Young's modulus (or any stress) kPa → Pa.
pub fn kpa_to_pa(kpa: f64) -> f64 {
    kpa * 1e3
}

/// Dynamic viscosity mPa·s → Pa·s.
pub fn viscosity_to_si(mpa_s: f64) -> f64 {
    mpa_s * 1e-3
}

/// A quantity's clinical unit, printed next to every number a person sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// mmHg
    Pressure,
    /// ml
    Volume,
    /// ml/s
    Flow,
    /// L/min
    CardiacOutput,
    /// mmHg/ml
    Elastance,
    /// ml/mmHg
    Compliance,
    /// mmHg·s/ml
    Resistance,
    /// mmHg·s²/ml
    Inertance,
    /// 1/ml
    Stiffness,
    /// s
    Time,
    /// s⁻²
    PerSecondSquared,
    /// beats/min
    HeartRate,
    /// no unit (a ratio or factor)
    Ratio,
    /// mmHg·ml
    StrokeWork,
    /// s² (Ursino's systole shortening k_sys)
    TimeSquared,
    /// s/ml (a Voigt wall's viscosity k_R)
    Viscosity,
    /// spikes/s (nerve firing rate)
    SpikeRate,
    /// s per spikes/s (a heart-period gain on a firing rate)
    SecondsPerSpikeRate,
    /// s/spike (the slope of an exponential in a firing rate)
    SecondsPerSpike,
    /// 0 = off, 1 = on
    Switch,
    /// degrees (a tilt angle)
    Angle,
}

impl Unit {
    /// The unit as printed.
    pub fn symbol(self) -> &'static str {
        match self {
            Unit::Pressure => "mmHg",
            Unit::Volume => "ml",
            Unit::Flow => "ml/s",
            Unit::CardiacOutput => "L/min",
            Unit::Elastance => "mmHg/ml",
            Unit::Compliance => "ml/mmHg",
            Unit::Resistance => "mmHg·s/ml",
            Unit::Inertance => "mmHg·s²/ml",
            Unit::Stiffness => "1/ml",
            Unit::Time => "s",
            Unit::PerSecondSquared => "1/s²",
            Unit::HeartRate => "bpm",
            Unit::Ratio => "",
            Unit::StrokeWork => "mmHg·ml",
            Unit::TimeSquared => "s²",
            Unit::Viscosity => "s/ml",
            Unit::SpikeRate => "spikes/s",
            Unit::SecondsPerSpikeRate => "s/(spikes/s)",
            Unit::SecondsPerSpike => "s/spike",
            Unit::Switch => "0/1",
            Unit::Angle => "°",
        }
    }

    /// The power of pressure in the unit (mmHg¹ in an elastance, mmHg⁻¹ in a
    /// compliance): what the mmHg/kPa display toggle converts.
    pub fn pressure_power(self) -> i32 {
        match self {
            Unit::Pressure | Unit::Elastance | Unit::Resistance | Unit::Inertance | Unit::StrokeWork => 1,
            Unit::Compliance => -1,
            _ => 0,
        }
    }

    /// The unit as printed when pressures are shown in kPa (kPa·ml = mJ).
    pub fn kpa_symbol(self) -> &'static str {
        match self {
            Unit::Pressure => "kPa",
            Unit::Elastance => "kPa/ml",
            Unit::Compliance => "ml/kPa",
            Unit::Resistance => "kPa·s/ml",
            Unit::Inertance => "kPa·s²/ml",
            Unit::StrokeWork => "mJ",
            other => other.symbol(),
        }
    }

    /// A value in this (clinical, mmHg-based) unit expressed in its kPa-based unit.
    pub fn to_kpa_based(self, value: f64) -> f64 {
        value * KPA_PER_MMHG.powi(self.pressure_power())
    }

    /// A value in the kPa-based unit back in the clinical unit.
    pub fn from_kpa_based(self, value: f64) -> f64 {
        value / KPA_PER_MMHG.powi(self.pressure_power())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_conversions() {
        assert!((elastance_from_si(100e6) - 0.750_064).abs() < 1e-6);
        assert!((resistance_from_si(170e6) - 1.275_108).abs() < 1e-6);
        assert!((compliance_from_si(1.0 / 98e6) * elastance_from_si(98e6) - 1.0).abs() < 1e-12);
        assert!((stiffness_from_si(33000.0) - 0.033).abs() < 1e-15);
        assert!((kpa_to_mmhg(mmhg_to_kpa(93.0)) - 93.0).abs() < 1e-12);
        assert!((ml_per_s_to_l_per_min(100.0) - 6.0).abs() < 1e-12);
    }

    #[test]
    fn the_kpa_toggle_converts_every_pressure_bearing_unit() {
        // 1 mmHg·ml = 0.133322 mJ; 1 mmHg/ml = 0.133322 kPa/ml; 1 ml/mmHg = 7.5006 ml/kPa.
        assert!((Unit::StrokeWork.to_kpa_based(1000.0) - 133.322).abs() < 1e-9);
        assert!((Unit::Elastance.to_kpa_based(2.0) - 0.266_644).abs() < 1e-12);
        assert!((Unit::Compliance.to_kpa_based(1.0) - 1.0 / 0.133_322).abs() < 1e-9);
        assert_eq!(Unit::Volume.to_kpa_based(70.0), 70.0);
        assert_eq!(Unit::Pressure.to_kpa_based(120.0), mmhg_to_kpa(120.0));
        for unit in [Unit::Pressure, Unit::Elastance, Unit::Compliance, Unit::Resistance, Unit::StrokeWork] {
            assert!((unit.from_kpa_based(unit.to_kpa_based(3.7)) - 3.7).abs() < 1e-12, "{unit:?}");
            assert!(!unit.kpa_symbol().contains("mmHg"), "{unit:?}");
        }
    }
}

#[cfg(test)]
mod clinical_tests {
    use super::*;

    #[test]
    fn teichholz_and_mosteller_give_their_published_figures() {
        // D = 5 cm: 7/7.4 · 125 = 118.243 ml; 170 cm, 70 kg: √(11900/3600) = 1.8181 m².
        assert!((teichholz_volume_ml(5.0) - 118.243_243).abs() < 1e-5, "{}", teichholz_volume_ml(5.0));
        assert!((mosteller_bsa_m2(170.0, 70.0) - 1.818_118).abs() < 1e-5, "{}", mosteller_bsa_m2(170.0, 70.0));
        assert!((cardiac_output_from_index(2.5, 2.0) - 5.0).abs() < 1e-12);
        // E/e′ 15 (the guidelines' "raised filling pressure" cut-off): 1.24·15 + 1.9 = 20.5 mmHg.
        assert!((wedge_from_e_over_e_prime_mmhg(15.0) - 20.5).abs() < 1e-12);
        assert!((wedge_from_e_over_e_prime_mmhg(8.0) - 11.82).abs() < 1e-12);
    }
}
