//! The sails' gravitational pull on the asteroid (MODEL.md §8).

use crate::model::constants::G_M3_KG_S2;
use nalgebra::Vector3;

/// Net acceleration of the asteroid due to sails of mass m at positions
/// `r_m` (oxyz, asteroid at the origin): Σ G m rᵢ/|rᵢ|³ [m/s²].
#[must_use]
pub fn pull_on_asteroid(sail_mass_kg: f64, r_m: &[Vector3<f64>]) -> Vector3<f64> {
    r_m.iter().fold(Vector3::zeros(), |acc, r| acc + G_M3_KG_S2 * sail_mass_kg / r.norm().powi(3) * r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{DisplacedOrbit, ring_points};

    #[test]
    fn val_uniform_ring_in_plane_pull_cancels_and_is_linear_in_n() {
        let (rho, z) = (230.0, 167.0);
        let o = DisplacedOrbit { rho0_m: rho, z0_m: z, mu_a_m3_s2: 1.0 };
        for n in 2..=24 {
            let p = pull_on_asteroid(2500.0, &ring_points(n, rho, z));
            let a = o.tow_accel_m_s2(n as u32, 2500.0);
            assert!(p.xy().norm() < 1e-13 * a, "n={n}: in-plane {:e}", p.xy().norm());
            assert!((p.z - a).abs() < 1e-12 * a, "n={n}: {} vs {a}", p.z);
        }
        // Linear: twelve sails pull exactly twice as hard as six.
        let p6 = pull_on_asteroid(2500.0, &ring_points(6, rho, z)).z;
        let p12 = pull_on_asteroid(2500.0, &ring_points(12, rho, z)).z;
        assert!((p12 / p6 - 2.0).abs() < 1e-12);
    }

    #[test]
    fn single_sail_pull_is_not_along_z() {
        let p = pull_on_asteroid(2500.0, &ring_points(1, 230.0, 167.0));
        assert!(p.x > 0.0 && p.x > p.z);
    }
}
