//! The asteroid and the sails as parameter sets.

use super::constants::*;

/// Keplerian elements of the asteroid's heliocentric orbit (MODEL.md §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elements {
    /// Semi-major axis a [m].
    pub a_m: f64,
    /// Eccentricity e, 0 ≤ e < 1.
    pub e: f64,
    /// Inclination i [rad].
    pub i_rad: f64,
    /// Argument of perihelion ω [rad].
    pub argp_rad: f64,
    /// Longitude of the ascending node Ω [rad].
    pub raan_rad: f64,
}

impl Elements {
    /// Apophis as used by the paper.
    #[must_use]
    pub fn apophis() -> Self {
        Self {
            a_m: APOPHIS_A_AU * AU_M,
            e: APOPHIS_E,
            i_rad: APOPHIS_I_DEG.to_radians(),
            argp_rad: APOPHIS_ARGP_DEG.to_radians(),
            raan_rad: APOPHIS_RAAN_DEG.to_radians(),
        }
    }
}

/// The asteroid: its orbit and its mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Asteroid {
    /// Heliocentric elements.
    pub elements: Elements,
    /// Mass M [kg].
    pub mass_kg: f64,
}

impl Asteroid {
    /// Apophis as used by the paper.
    #[must_use]
    pub fn apophis() -> Self {
        Self { elements: Elements::apophis(), mass_kg: APOPHIS_MASS_KG }
    }

    /// μa = G·M [m³/s²].
    #[must_use]
    pub fn mu_m3_s2(&self) -> f64 {
        G_M3_KG_S2 * self.mass_kg
    }
}

/// An ideal flat square sail whose normal is fixed along z of oxyz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sail {
    /// Mass m [kg].
    pub mass_kg: f64,
    /// Side length [m]; area A = side².
    pub side_m: f64,
    /// Sun angle γ between the displaced-orbit axis e3 and the Sun line [rad].
    pub gamma_rad: f64,
}

impl Sail {
    /// The paper's 100 m, 2500 kg sail at γ = 35°.
    #[must_use]
    pub fn paper() -> Self {
        Self { mass_kg: SAIL_MASS_KG, side_m: SAIL_SIDE_M, gamma_rad: SAIL_GAMMA_DEG.to_radians() }
    }

    /// Area A [m²].
    #[must_use]
    pub fn area_m2(&self) -> f64 {
        self.side_m * self.side_m
    }

    /// Lightness number β = 2·P0·A·AU² / (m·μs) (MODEL.md §1).
    #[must_use]
    pub fn beta(&self) -> f64 {
        2.0 * P0_N_M2 * self.area_m2() * AU_M * AU_M / (self.mass_kg * MU_SUN_M3_S2)
    }

    /// SRP force along the normal at distance `r_sun_m` from the Sun, for the
    /// Sun angle γ: F = 2·P(R)·A·cos²γ [N], with P(R) = P0 (AU/R)².
    #[must_use]
    pub fn srp_force_n(&self, r_sun_m: f64) -> f64 {
        let c = self.gamma_rad.cos();
        2.0 * P0_N_M2 * (AU_M / r_sun_m).powi(2) * self.area_m2() * c * c
    }

    /// Simplified-model SRP acceleration a_s = β μs cos²γ / R² (eq 18) [m/s²].
    #[must_use]
    pub fn srp_accel_m_s2(&self, r_sun_m: f64) -> f64 {
        let c = self.gamma_rad.cos();
        self.beta() * MU_SUN_M3_S2 * c * c / (r_sun_m * r_sun_m)
    }
}
