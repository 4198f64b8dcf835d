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
use crate::model::dynamics::{Dynamics, Env, simplified_accel};
use crate::model::{Geometry, KeplerOrbit, ModelKind, SailState};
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
    /// `controller.model = "full"`: the equations of motion of eq 10 with
    /// the controller's μa, β, γ and orbit (None: eqs 17/18).
    full: Option<Dynamics>,
}

impl ControlModel {
    /// A simplified model (eqs 17/18) from μa, ω3, β, γ and the orbit.
    #[must_use]
    pub fn new(mu_a_m3_s2: f64, omega3_rad_s: f64, beta: f64, gamma_rad: f64, orbit: KeplerOrbit) -> Self {
        let c = gamma_rad.cos();
        let a_s_k_m3_s2 = beta * MU_SUN_M3_S2 * c * c;
        Self { mu_a_m3_s2, omega3_rad_s, beta, gamma_rad, orbit, a_s_k_m3_s2, full: None }
    }

    /// The same beliefs under `kind`: with [`ModelKind::Full`] the laws
    /// cancel eq 10's natural acceleration (rotating-frame terms with ḟ and
    /// f̈, the Sun's tidal term, the full SRP vector) instead of eqs 17/18's.
    #[must_use]
    pub fn with_kind(self, kind: ModelKind) -> Self {
        let full = (kind == ModelKind::Full).then(|| Dynamics {
            kind: ModelKind::Full,
            geometry: Geometry::new(self.orbit, self.gamma_rad, self.omega3_rad_s),
            mu_a_m3_s2: self.mu_a_m3_s2,
            beta: self.beta,
        });
        Self { full, ..self }
    }

    /// Which model the laws use.
    #[must_use]
    pub fn kind(&self) -> ModelKind {
        if self.full.is_some() { ModelKind::Full } else { ModelKind::Simplified }
    }

    /// a_s(t) = β μs cos²γ / R(t)² (eq 18) [m/s²].
    #[must_use]
    pub fn a_s_m_s2(&self, t_s: f64) -> f64 {
        let r = self.orbit.point_at(t_s).r_m;
        self.a_s_k_m3_s2 / (r * r)
    }

    /// The per-instant context at t: one Kepler solve, for a_s(t) (eq 18)
    /// or, under the full model, for the whole frame of eq 10.
    #[must_use]
    pub fn context(&self, t_s: f64) -> CtrlContext {
        match &self.full {
            None => CtrlContext { t_s, a_s_m_s2: self.a_s_m_s2(t_s), env: None },
            Some(d) => {
                let env = d.env(t_s);
                CtrlContext { t_s, a_s_m_s2: env.a_s_m_s2, env: Some(env) }
            }
        }
    }

    /// f_g: the natural acceleration the laws cancel at (r, ṙ), eqs 17/18
    /// or eq 10 [m/s²].
    #[must_use]
    pub fn natural_accel(&self, ctx: &CtrlContext, r_m: &Vector3<f64>, v_m_s: &Vector3<f64>) -> Vector3<f64> {
        match (&self.full, &ctx.env) {
            (Some(d), Some(env)) => d.natural_accel(env, r_m, v_m_s),
            _ => simplified_accel(self.omega3_rad_s, self.mu_a_m3_s2, ctx.a_s_m_s2, r_m, v_m_s),
        }
    }
}

/// Per-instant quantities shared by all sails' control at time t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CtrlContext {
    /// Time [s].
    pub t_s: f64,
    /// The controller's a_s(t) [m/s²].
    pub a_s_m_s2: f64,
    /// Under `controller.model = "full"`: the frame at t (None: simplified).
    pub env: Option<Env>,
}

/// A formation control law.
pub trait Controller {
    /// The per-instant context at time t (one Kepler solve). A function
    /// of t alone: a sail process evaluates it ahead, at the time it
    /// expects the next state to carry, and uses it for the state that
    /// carries exactly that time.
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
