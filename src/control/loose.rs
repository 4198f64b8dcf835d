//! Loose formation (Section 5): z-only thrust modulation (eqs 29, 32, 33).

use crate::model::dynamics::asteroid_gravity;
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
