//! Displaced-orbit design and stability (MODEL.md §5, paper §4–5.2) (pure).

use crate::control::loose::altitude_control_m_s2;
use crate::model::constants::{AU_M, G_M3_KG_S2, OMEGA_EARTH_RAD_S};
use crate::model::dynamics::simplified_accel;
use crate::model::{Asteroid, Sail};
use nalgebra::{Complex, Matrix6, Vector3, Vector6};
use serde::Serialize;

/// A displaced orbit of radius ρ0 at height z0 above the asteroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisplacedOrbit {
    /// Radius ρ0 [m].
    pub rho0_m: f64,
    /// Displacement z0 [m].
    pub z0_m: f64,
    /// μa of the asteroid [m³/s²].
    pub mu_a_m3_s2: f64,
}

impl DisplacedOrbit {
    /// r0 = √(ρ0² + z0²) [m].
    #[must_use]
    pub fn r0_m(&self) -> f64 {
        self.rho0_m.hypot(self.z0_m)
    }

    /// eq 11: ω3 = √(μa / r0³) [rad/s].
    #[must_use]
    pub fn omega3_rad_s(&self) -> f64 {
        (self.mu_a_m3_s2 / self.r0_m().powi(3)).sqrt()
    }

    /// eq 12: f_c0 = μa z0 / r0³, the z acceleration the orbit needs [m/s²].
    #[must_use]
    pub fn fc0_m_s2(&self) -> f64 {
        self.mu_a_m3_s2 * self.z0_m / self.r0_m().powi(3)
    }

    /// Period 2π/ω3 [s].
    #[must_use]
    pub fn period_s(&self) -> f64 {
        std::f64::consts::TAU / self.omega3_rad_s()
    }

    /// cos ϑ = z0/r0.
    #[must_use]
    pub fn cos_theta(&self) -> f64 {
        self.z0_m / self.r0_m()
    }

    /// sin ϑ = ρ0/r0.
    #[must_use]
    pub fn sin_theta(&self) -> f64 {
        self.rho0_m / self.r0_m()
    }

    /// eq 20 (necessary condition for natural stability): ρ0 ≥ 2√2 z0.
    #[must_use]
    pub fn stable_natural(&self) -> bool {
        self.rho0_m >= rho0_min_natural_m(self.z0_m)
    }

    /// Net pull of N sails of mass m spread uniformly on the orbit on the
    /// asteroid: N·G·m·z0/r0³ along e3 (MODEL.md §8) [m/s²].
    #[must_use]
    pub fn tow_accel_m_s2(&self, n_sails: u32, sail_mass_kg: f64) -> f64 {
        f64::from(n_sails) * G_M3_KG_S2 * sail_mass_kg * self.z0_m / self.r0_m().powi(3)
    }
}

/// eq 20: the smallest naturally stable radius ρ0 = 2√2 z0 [m].
#[must_use]
pub fn rho0_min_natural_m(z0_m: f64) -> f64 {
    2.0 * std::f64::consts::SQRT_2 * z0_m
}

/// The Sun angle that maximises the along-track solar thrust
/// 2PA cos²γ sin γ: tan γ = 1/√2 [rad].
#[must_use]
pub fn gamma_opt_rad() -> f64 {
    (1.0 / std::f64::consts::SQRT_2).atan()
}

/// eq 19: λ²[λ⁴ + 2ω3²λ² + (1 − 9cos²ϑ)ω3⁴].
#[must_use]
pub fn eq19_poly(lambda: Complex<f64>, omega3: f64, cos_theta: f64) -> Complex<f64> {
    let l2 = lambda * lambda;
    let w2 = omega3 * omega3;
    l2 * (l2 * l2 + 2.0 * w2 * l2 + (1.0 - 9.0 * cos_theta * cos_theta) * w2 * w2)
}

/// Closed-form roots of eq 19: λ² = ω3²(−1 ± 3 cos ϑ) and a double zero.
#[must_use]
pub fn eig_uncontrolled(omega3: f64, cos_theta: f64) -> [Complex<f64>; 6] {
    let w2 = omega3 * omega3;
    let a = Complex::new(w2 * (-1.0 + 3.0 * cos_theta), 0.0).sqrt();
    let b = Complex::new(w2 * (-1.0 - 3.0 * cos_theta), 0.0).sqrt();
    let z = Complex::new(0.0, 0.0);
    [a, -a, b, -b, z, z]
}

/// Closed-form eigenvalues with the eq 29 altitude controller: −λz
/// (double), ±i√(4 − 3 sin²ϑ) ω3 and a double zero (MODEL.md §5).
#[must_use]
pub fn eig_controlled(omega3: f64, sin_theta: f64, lambda_z: f64) -> [Complex<f64>; 6] {
    let w = (4.0 - 3.0 * sin_theta * sin_theta).sqrt() * omega3;
    let z = Complex::new(0.0, 0.0);
    [Complex::new(-lambda_z, 0.0), Complex::new(-lambda_z, 0.0), Complex::new(0.0, w), Complex::new(0.0, -w), z, z]
}

/// Numerical Jacobian of the nonlinear simplified dynamics (eqs 17/18) of
/// one sail about (ρ0, 0, z0) at rest, with a_s = f_c0 (circular-orbit
/// reading of §5.1), optionally closed by the eq 29 controller with gain
/// λz. Central differences with one Richardson extrapolation (error
/// O(h⁴), h = 1e-3 r0).
#[must_use]
pub fn jacobian_simplified(orbit: &DisplacedOrbit, lambda_z: Option<f64>) -> Matrix6<f64> {
    let w3 = orbit.omega3_rad_s();
    let mu = orbit.mu_a_m3_s2;
    let a_s = orbit.fc0_m_s2();
    let rhs = |x: &Vector6<f64>| -> Vector6<f64> {
        let r = Vector3::new(x[0], x[1], x[2]);
        let v = Vector3::new(x[3], x[4], x[5]);
        let mut a = simplified_accel(w3, mu, a_s, &r, &v);
        if let Some(lz) = lambda_z {
            a.z += altitude_control_m_s2(mu, a_s, lz, orbit.z0_m, &r, &v);
        }
        Vector6::new(v.x, v.y, v.z, a.x, a.y, a.z)
    };
    let x0 = Vector6::new(orbit.rho0_m, 0.0, orbit.z0_m, 0.0, 0.0, 0.0);
    let r0 = orbit.r0_m();
    let mut j = Matrix6::zeros();
    for k in 0..6 {
        // Positions in m, velocities in m/s: scale the step to each.
        let h = if k < 3 { 1e-3 * r0 } else { 1e-3 * r0 * w3 };
        let d = |h: f64| {
            let mut xp = x0;
            let mut xm = x0;
            xp[k] += h;
            xm[k] -= h;
            (rhs(&xp) - rhs(&xm)) / (2.0 * h)
        };
        let col = (4.0 * d(h / 2.0) - d(h)) / 3.0;
        j.set_column(k, &col);
    }
    j
}

/// Eigenvalues of a 6×6 state Jacobian (positions in m, velocities in m/s)
/// whose natural time scale is 1/ω, sorted by real then imaginary part.
///
/// The matrix is made dimensionless first (velocities scaled by ω, time by
/// 1/ω) so that its entries are O(1); the Schur iteration is capped, and
/// `None` means it did not converge.
#[must_use]
pub fn eigenvalues_scaled(m: &Matrix6<f64>, omega_rad_s: f64) -> Option<[Complex<f64>; 6]> {
    let mut d = *m;
    for i in 0..6 {
        for j in 0..6 {
            // D J D⁻¹ / ω with D = diag(1, 1, 1, 1/ω, 1/ω, 1/ω).
            let si = if i < 3 { 1.0 } else { 1.0 / omega_rad_s };
            let sj = if j < 3 { 1.0 } else { omega_rad_s };
            d[(i, j)] = m[(i, j)] * si * sj / omega_rad_s;
        }
    }
    let schur = nalgebra::linalg::Schur::try_new(d, f64::EPSILON, 10_000)?;
    let ev = schur.complex_eigenvalues();
    let mut out = [Complex::new(0.0, 0.0); 6];
    for (o, e) in out.iter_mut().zip(ev.iter()) {
        *o = *e * omega_rad_s;
    }
    sort_eigs(&mut out);
    Some(out)
}

/// Eigenvalues of the Jacobian of a displaced orbit (time scale 1/ω3);
/// NaN where the eigen solver did not converge.
#[must_use]
pub fn eigenvalues(m: &Matrix6<f64>, orbit: &DisplacedOrbit) -> [Complex<f64>; 6] {
    eigenvalues_scaled(m, orbit.omega3_rad_s()).unwrap_or([Complex::new(f64::NAN, f64::NAN); 6])
}

/// Sort eigenvalues by real part, then imaginary part (a stable order for
/// reports and comparisons).
pub fn sort_eigs(e: &mut [Complex<f64>]) {
    e.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
}

/// Everything `sailtow design` reports.
#[derive(Debug, Clone, Serialize)]
pub struct DesignReport {
    /// Radius ρ0 [m].
    pub rho0_m: f64,
    /// Displacement z0 [m].
    pub z0_m: f64,
    /// r0 [m].
    pub r0_m: f64,
    /// Sun angle γ [deg].
    pub gamma_deg: f64,
    /// Number of sails.
    pub sails: u32,
    /// Sail mass [kg].
    pub mass_kg: f64,
    /// Sail side [m].
    pub side_m: f64,
    /// ω3 (eq 11) [rad/s].
    pub omega3_rad_s: f64,
    /// ω3/ωE with ωE Earth's mean motion.
    pub omega3_over_omega_e: f64,
    /// f_c0 (eq 12) [m/s²].
    pub fc0_m_s2: f64,
    /// 2π/ω3 [s].
    pub period_s: f64,
    /// Lightness number β.
    pub beta: f64,
    /// 2·P0·A·cos²γ at 1 AU [N].
    pub srp_force_1au_n: f64,
    /// 2·P(a)·A·cos²γ at the asteroid's semi-major axis [N].
    pub srp_force_at_a_n: f64,
    /// a_s at R = a (eq 18) [m/s²].
    pub srp_accel_at_a_m_s2: f64,
    /// a_s(a)/f_c0: how SRP at R = a compares with what the orbit needs.
    pub srp_over_fc0_at_a: f64,
    /// The γ maximising the along-track thrust [deg].
    pub gamma_opt_deg: f64,
    /// eq 20 holds.
    pub stable_natural: bool,
    /// 2√2 z0 [m].
    pub rho0_min_natural_m: f64,
    /// Net pull of the N sails on the asteroid [m/s²].
    pub tow_accel_m_s2: f64,
    /// Gain λz of eq 29 used for the controlled eigenvalues [1/s].
    pub lambda_z: f64,
    /// Closed-form roots of eq 19, [re, im] [1/s].
    pub eig_uncontrolled: Vec<[f64; 2]>,
    /// Closed-form eigenvalues with eq 29, [re, im] [1/s].
    pub eig_controlled: Vec<[f64; 2]>,
    /// Eigenvalues of the numerical Jacobian, uncontrolled.
    pub eig_numeric_uncontrolled: Vec<[f64; 2]>,
    /// Eigenvalues of the numerical Jacobian, with eq 29.
    pub eig_numeric_controlled: Vec<[f64; 2]>,
    /// Largest distance between a numerical and its closed-form eigenvalue,
    /// relative to ω3.
    pub eig_max_mismatch_over_omega3: f64,
}

/// Pair each closed-form eigenvalue with the nearest unused numerical one;
/// returns the largest distance.
#[must_use]
pub fn eig_mismatch(closed: &[Complex<f64>], numeric: &[Complex<f64>]) -> f64 {
    let mut used = vec![false; numeric.len()];
    let mut worst = 0.0_f64;
    for c in closed {
        let mut best = (f64::INFINITY, usize::MAX);
        for (k, n) in numeric.iter().enumerate() {
            let d = (c - n).norm();
            if !used[k] && d < best.0 {
                best = (d, k);
            }
        }
        if best.1 != usize::MAX {
            used[best.1] = true;
        }
        worst = worst.max(best.0);
    }
    worst
}

fn pairs(e: &[Complex<f64>]) -> Vec<[f64; 2]> {
    let mut v = e.to_vec();
    sort_eigs(&mut v);
    v.iter().map(|c| [c.re, c.im]).collect()
}

/// The design report for one displaced orbit.
#[must_use]
pub fn design_report(
    asteroid: &Asteroid,
    sail: &Sail,
    sails: u32,
    rho0_m: f64,
    z0_m: f64,
    lambda_z: Option<f64>,
) -> DesignReport {
    let orbit = DisplacedOrbit { rho0_m, z0_m, mu_a_m3_s2: asteroid.mu_m3_s2() };
    let w3 = orbit.omega3_rad_s();
    let lz = lambda_z.unwrap_or(w3);
    let a_m = asteroid.elements.a_m;
    let eu = eig_uncontrolled(w3, orbit.cos_theta());
    let ec = eig_controlled(w3, orbit.sin_theta(), lz);
    let nu = eigenvalues(&jacobian_simplified(&orbit, None), &orbit);
    let nc = eigenvalues(&jacobian_simplified(&orbit, Some(lz)), &orbit);
    let mism = eig_mismatch(&eu, &nu).max(eig_mismatch(&ec, &nc)) / w3;
    DesignReport {
        rho0_m,
        z0_m,
        r0_m: orbit.r0_m(),
        gamma_deg: sail.gamma_rad.to_degrees(),
        sails,
        mass_kg: sail.mass_kg,
        side_m: sail.side_m,
        omega3_rad_s: w3,
        omega3_over_omega_e: w3 / OMEGA_EARTH_RAD_S,
        fc0_m_s2: orbit.fc0_m_s2(),
        period_s: orbit.period_s(),
        beta: sail.beta(),
        srp_force_1au_n: sail.srp_force_n(AU_M),
        srp_force_at_a_n: sail.srp_force_n(a_m),
        srp_accel_at_a_m_s2: sail.srp_accel_m_s2(a_m),
        srp_over_fc0_at_a: sail.srp_accel_m_s2(a_m) / orbit.fc0_m_s2(),
        gamma_opt_deg: gamma_opt_rad().to_degrees(),
        stable_natural: orbit.stable_natural(),
        rho0_min_natural_m: rho0_min_natural_m(z0_m),
        tow_accel_m_s2: orbit.tow_accel_m_s2(sails, sail.mass_kg),
        lambda_z: lz,
        eig_uncontrolled: pairs(&eu),
        eig_controlled: pairs(&ec),
        eig_numeric_uncontrolled: pairs(&nu),
        eig_numeric_controlled: pairs(&nc),
        eig_max_mismatch_over_omega3: mism,
    }
}

/// Reference points of a regular ring of N sails:
/// ξk = (ρ0 cos 2πk/N, ρ0 sin 2πk/N, z0), k = 0..N−1 (MODEL.md §6).
#[must_use]
pub fn ring_points(n: usize, rho0_m: f64, z0_m: f64) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|k| {
            let phi = std::f64::consts::TAU * k as f64 / n as f64;
            Vector3::new(rho0_m * phi.cos(), rho0_m * phi.sin(), z0_m)
        })
        .collect()
}

#[cfg(test)]
mod tests;
