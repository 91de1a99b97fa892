//! Elastic tube law of one vessel cross-section, and the vessel's lumped R, L, C.
//!
//! ```text
//! P = P_ref + β (√A − √A_ref),        β = (4/3) √π E h / A_ref      [Pa/m]
//! √A = √A_ref + (P − P_ref)/β          (needs P > P_ref − β √A_ref)
//! C_A = ∂A/∂P = 2√A/β                  area compliance per length [m²/Pa]
//! c² = A/(ρ C_A) = β √A/(2ρ)           wave speed; at A_ref: c₀² = (2/3) E h/(ρ r_ref)
//! Z = ρ c/A                            characteristic impedance
//! ```
//! This is Formaggia and Veneziani's law P − P_ext = β₀(√A − √A₀)/A₀, β₀ = √π h E/(1 − ξ²),
//! with Poisson ratio ξ = ½ [thesis 2.9], written about a reference state (P_ref, A_ref)
//! so that a radius measured at diastole (or at 10 kPa) can be used as it is.
//!
//! Wall thickness when a network does not give one (the ADAN56 law, radius r in m):
//! `h = r (a e^{b r} + c e^{d r})`, a = 0.2802, b = −505.3 m⁻¹, c = 0.1324, d = −11.14 m⁻¹.
//!
//! Lumped reduction of a uniform vessel of radius r and length l [thesis 2.12–2.14]:
//! `R = 8 μ l/(π r⁴)`, `L = ρ l/(π r²)`, `C = 3π r³ l/(2 E h)`. The last one is exactly
//! `∫ C_A dx` at A_ref (same ξ = ½), which the tests check.
//!
//! All quantities in SI (Pa, m, m², kg/m³, Pa·s).

use std::f64::consts::PI;

/// The tube law's parameters at one point of a vessel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TubeLaw {
    /// β \[Pa/m\].
    pub beta: f64,
    /// √A_ref \[m\].
    pub sqrt_a_ref: f64,
    /// P_ref \[Pa\]: the pressure at which the area is A_ref.
    pub p_ref: f64,
}

impl TubeLaw {
    /// The law of an elastic wall of Young's modulus `e` \[Pa\], thickness `h` \[m\] and
    /// lumen radius `r_ref` \[m\] at pressure `p_ref` \[Pa\].
    pub fn elastic(e: f64, h: f64, r_ref: f64, p_ref: f64) -> Self {
        let a_ref = PI * r_ref * r_ref;
        Self { beta: beta_elastic(e, h, a_ref), sqrt_a_ref: a_ref.sqrt(), p_ref }
    }

    /// Pressure \[Pa\] at area `a` \[m²\].
    #[inline]
    pub fn pressure(&self, a: f64) -> f64 {
        self.p_ref + self.beta * (a.sqrt() - self.sqrt_a_ref)
    }

    /// Area \[m²\] at pressure `p` \[Pa\]; `None` where the lumen would close
    /// (p ≤ P_ref − β √A_ref) or the value is not finite.
    #[inline]
    pub fn area(&self, p: f64) -> Option<f64> {
        let s = self.sqrt_a_ref + (p - self.p_ref) / self.beta;
        (s > 0.0 && s.is_finite()).then_some(s * s)
    }

    /// Area compliance per length ∂A/∂P \[m²/Pa\] at area `a`.
    #[inline]
    pub fn area_compliance(&self, a: f64) -> f64 {
        2.0 * a.sqrt() / self.beta
    }

    /// Wave speed c \[m/s\] at area `a`, blood density `rho`.
    #[inline]
    pub fn wave_speed(&self, a: f64, rho: f64) -> f64 {
        (self.beta * a.sqrt() / (2.0 * rho)).sqrt()
    }

    /// Reference area A_ref \[m²\].
    pub fn a_ref(&self) -> f64 {
        self.sqrt_a_ref * self.sqrt_a_ref
    }
}

/// β = (4/3) √π E h / A_ref \[Pa/m\] (Poisson ratio ½).
pub fn beta_elastic(e: f64, h: f64, a_ref: f64) -> f64 {
    4.0 / 3.0 * PI.sqrt() * e * h / a_ref
}

/// Moens–Korteweg wave speed at the reference state, √(2 E h/(3 ρ r)) \[m/s\].
pub fn moens_korteweg(e: f64, h: f64, r: f64, rho: f64) -> f64 {
    (2.0 * e * h / (3.0 * rho * r)).sqrt()
}

/// Wall thickness \[m\] of a vessel of radius `r` \[m\] when none is given (ADAN56 law).
pub fn wall_thickness(r: f64) -> f64 {
    const A: f64 = 0.2802;
    const B: f64 = -505.3;
    const C: f64 = 0.1324;
    const D: f64 = -11.14;
    r * (A * (B * r).exp() + C * (D * r).exp())
}

/// Friction coefficient K_R = 2π(ζ+2) μ/ρ \[m²/s\] of the power-law velocity profile
/// s(y) = ((ζ+2)/ζ)(1 − y^ζ): 8πμ/ρ for the parabola (ζ = 2).
pub fn friction_coefficient(zeta: f64, mu: f64, rho: f64) -> f64 {
    2.0 * PI * (zeta + 2.0) * mu / rho
}

/// Momentum-flux coefficient α = (ζ+2)/(ζ+1) of the same profile (4/3 for ζ = 2).
pub fn momentum_flux_coefficient(zeta: f64) -> f64 {
    (zeta + 2.0) / (zeta + 1.0)
}

/// Lumped resistance, inertance and compliance of one uniform vessel [thesis 2.12–2.14].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lumped {
    /// R = 8 μ l/(π r⁴) \[Pa·s/m³\].
    pub resistance: f64,
    /// L = ρ l/(π r²) \[Pa·s²/m³\].
    pub inertance: f64,
    /// C = 3π r³ l/(2 E h) \[m³/Pa\].
    pub compliance: f64,
}

/// The lumped R, L, C of a uniform vessel: radius `r`, length `l` \[m\], Young's modulus `e`
/// \[Pa\], wall thickness `h` \[m\], viscosity `mu` \[Pa·s\], density `rho` \[kg/m³\].
pub fn lumped(r: f64, l: f64, e: f64, h: f64, mu: f64, rho: f64) -> Lumped {
    Lumped {
        resistance: 8.0 * mu * l / (PI * r.powi(4)),
        inertance: rho * l / (PI * r * r),
        compliance: 3.0 * PI * r.powi(3) * l / (2.0 * e * h),
    }
}
