//! Formation control laws (pure): the loose formation of Section 5 and the
//! tight formation of Section 6, behind one [`Controller`] interface.
//!
//! A sail's control is computable from the time and the sensed states of
//! all sails alone (what the plant's state message carries), plus the
//! controller's own model of the environment ([`ControlModel`]): the same
//! code runs in `sim` and in the per-sail processes.

pub mod loose;
pub mod tight;

use crate::model::constants::MU_SUN_M3_S2;
use crate::model::{KeplerOrbit, SailState};
use nalgebra::Vector3;

pub use loose::Loose;
pub use tight::Tight;

/// What the controller believes about the environment. It may differ from
/// the plant (mass or SRP errors are injected that way).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlModel {
    /// μa [m³/s²].
    pub mu_a_m3_s2: f64,
    /// ω3 of the frame (eq 11) [rad/s].
    pub omega3_rad_s: f64,
    /// Lightness number β.
    pub beta: f64,
    /// Sun angle γ [rad].
    pub gamma_rad: f64,
    /// The asteroid's heliocentric orbit (for R(t)).
    pub orbit: KeplerOrbit,
    /// β μs cos²γ, the numerator of eq 18 (from the fields above).
    a_s_k_m3_s2: f64,
}

impl ControlModel {
    /// A model from μa, ω3, β, γ and the orbit.
    #[must_use]
    pub fn new(mu_a_m3_s2: f64, omega3_rad_s: f64, beta: f64, gamma_rad: f64, orbit: KeplerOrbit) -> Self {
        let c = gamma_rad.cos();
        let a_s_k_m3_s2 = beta * MU_SUN_M3_S2 * c * c;
        Self { mu_a_m3_s2, omega3_rad_s, beta, gamma_rad, orbit, a_s_k_m3_s2 }
    }

    /// a_s(t) = β μs cos²γ / R(t)² (eq 18) [m/s²].
    #[must_use]
    pub fn a_s_m_s2(&self, t_s: f64) -> f64 {
        let r = self.orbit.point_at(t_s).r_m;
        self.a_s_k_m3_s2 / (r * r)
    }
}

/// Per-instant quantities shared by all sails' control at time t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CtrlContext {
    /// Time [s].
    pub t_s: f64,
    /// The controller's a_s(t) [m/s²].
    pub a_s_m_s2: f64,
}

/// A formation control law.
pub trait Controller {
    /// The per-instant context at time t (one Kepler solve).
    fn context(&self, t_s: f64) -> CtrlContext;

    /// Control acceleration of sail `i` in oxyz [m/s²] from the sensed
    /// states of all sails.
    fn control(&self, ctx: &CtrlContext, i: usize, states: &[SailState]) -> Vector3<f64>;

    /// Controls of all sails at time t into `out`.
    fn control_all(&self, t_s: f64, states: &[SailState], out: &mut [Vector3<f64>]) {
        let ctx = self.context(t_s);
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.control(&ctx, i, states);
        }
    }
}

/// The paper's two laws (static dispatch; a user's own law implements
/// [`Controller`] directly).
#[derive(Debug, Clone, PartialEq)]
pub enum FormationController {
    /// Section 5.
    Loose(Loose),
    /// Section 6.
    Tight(Tight),
}

impl Controller for FormationController {
    fn context(&self, t_s: f64) -> CtrlContext {
        match self {
            Self::Loose(c) => c.context(t_s),
            Self::Tight(c) => c.context(t_s),
        }
    }

    fn control(&self, ctx: &CtrlContext, i: usize, states: &[SailState]) -> Vector3<f64> {
        match self {
            Self::Loose(c) => c.control(ctx, i, states),
            Self::Tight(c) => c.control(ctx, i, states),
        }
    }
}

#[cfg(test)]
mod tests;
