//! Loose formation (Section 5): z-only thrust modulation (eqs 29, 32, 33).

use super::{ControlModel, Controller, CtrlContext};
use crate::model::SailState;
use crate::model::dynamics::asteroid_gravity;
use crate::scenario::AvoidRule;
use nalgebra::Vector3;

/// eq 29: f_z = μa z/r³ − a_s(t) − 2λz ż − λz² (z − z0) [m/s²]. With it
/// the altitude obeys z̈ = −2λz ż − λz² (z − z0) (critically damped).
#[must_use]
pub fn altitude_control_m_s2(
    mu_a: f64,
    a_s_m_s2: f64,
    lambda_z: f64,
    z0_m: f64,
    r_m: &Vector3<f64>,
    v_m_s: &Vector3<f64>,
) -> f64 {
    -asteroid_gravity(mu_a, r_m).z - a_s_m_s2 - 2.0 * lambda_z * v_m_s.z - lambda_z * lambda_z * (r_m.z - z0_m)
}

/// Which sail of the pair (i, j) is lifted by eq 32 under `rule`.
#[must_use]
pub fn lifted(rule: AvoidRule, i: usize, j: usize, states: &[SailState]) -> usize {
    let (a, b) = if i < j { (i, j) } else { (j, i) };
    match rule {
        AvoidRule::Index => b,
        AvoidRule::Upper => {
            if states[a].r_m.z > states[b].r_m.z {
                a
            } else {
                b
            }
        }
    }
}

/// The loose-formation law, eq 33 = eq 29 + eq 32.
#[derive(Debug, Clone, PartialEq)]
pub struct Loose {
    /// The controller's model of the environment.
    pub model: ControlModel,
    /// Target altitude z0 [m].
    pub z0_m: f64,
    /// λz [1/s], typically 1e-4 … 1e-3 (ω3 ≈ 4.4e-4 for the paper's orbit).
    pub lambda_z: f64,
    /// Avoidance gain w [1/s²], typically 1e-5.
    pub w: f64,
    /// Avoidance distance L [m].
    pub l_m: f64,
    /// Which sail of a close pair is lifted.
    pub rule: AvoidRule,
}

impl Loose {
    /// eq 32 summed over the pairs in which sail i is the lifted one [m/s²].
    #[must_use]
    pub fn avoidance_m_s2(&self, i: usize, states: &[SailState]) -> f64 {
        let ri = states[i].r_m;
        // d < L only where d² is below L² with a margin for its rounding:
        // the √ is taken for the near pairs alone, with the same result.
        let near = self.l_m * (1.0 + 1e-9);
        let near2 = near * near;
        let mut f = 0.0;
        for (j, s) in states.iter().enumerate() {
            if j == i {
                continue;
            }
            let d2 = (ri - s.r_m).norm_squared();
            if d2 >= near2 {
                continue;
            }
            let d = d2.sqrt();
            if d < self.l_m && lifted(self.rule, i, j, states) == i {
                f += self.w * (self.l_m - d);
            }
        }
        f
    }
}

impl Controller for Loose {
    fn context(&self, t_s: f64) -> CtrlContext {
        self.model.context(t_s)
    }

    fn control(&self, ctx: &CtrlContext, i: usize, states: &[SailState]) -> Vector3<f64> {
        let s = &states[i];
        let m = &self.model;
        let altitude = if ctx.env.is_some() {
            // controller.model = "full": eq 29 with eq 10's natural z
            // acceleration in place of −μa z/r³ + a_s(t).
            let nz = m.natural_accel(ctx, &s.r_m, &s.v_m_s).z;
            -nz - 2.0 * self.lambda_z * s.v_m_s.z - self.lambda_z * self.lambda_z * (s.r_m.z - self.z0_m)
        } else {
            altitude_control_m_s2(m.mu_a_m3_s2, ctx.a_s_m_s2, self.lambda_z, self.z0_m, &s.r_m, &s.v_m_s)
        };
        Vector3::new(0.0, 0.0, altitude + self.avoidance_m_s2(i, states))
    }
}
