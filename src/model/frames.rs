//! Rotating frames of MODEL.md §3 and their angular velocity (eqs 1–2).
//!
//! oxyz: origin at the asteroid, z along the displaced-orbit axis
//! e3 = cos γ r̂ + sin γ θ̂, rotating about e3 at ω3 relative to
//! o x2 y2 z2 (e1 = ĥ, e2 = e3 × e1), with which it coincides at t = 0.

use super::kepler::KeplerOrbit;
use nalgebra::{Matrix3, Vector3};

/// The asteroid's orbit, the Sun angle γ and the frame rate ω3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// The asteroid's heliocentric orbit (t = 0 at its anomaly M0).
    pub orbit: KeplerOrbit,
    /// Rotation rate of oxyz about e3, ω3 (eq 11) [rad/s].
    pub omega3_rad_s: f64,
    /// Sun angle γ [rad], with its sine and cosine (constant: evaluated once).
    gamma_rad: f64,
    sin_gamma: f64,
    cos_gamma: f64,
}

/// What the frame is doing at one instant, in oxyz components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameAt {
    /// Heliocentric distance R [m].
    pub r_sun_m: f64,
    /// ḟ (eq 3) [rad/s].
    pub fdot_rad_s: f64,
    /// f̈ (eq 4) [rad/s²].
    pub fddot_rad_s2: f64,
    /// e1, e2 (e3 = z) in oxyz components.
    pub e1: Vector3<f64>,
    /// e2 in oxyz components.
    pub e2: Vector3<f64>,
    /// ω = ḟ e1 + ω3 e3 (eq 1) [rad/s].
    pub omega: Vector3<f64>,
    /// ω̇ = f̈ e1 − ω3 ḟ e2 (eq 2) [rad/s²].
    pub omega_dot: Vector3<f64>,
    /// Sun → asteroid vector r0 = R (sin γ e2 + cos γ e3) [m].
    pub r0_m: Vector3<f64>,
}

impl Geometry {
    /// The geometry of an orbit, a Sun angle γ and a frame rate ω3.
    #[must_use]
    pub fn new(orbit: KeplerOrbit, gamma_rad: f64, omega3_rad_s: f64) -> Self {
        let (sin_gamma, cos_gamma) = gamma_rad.sin_cos();
        Self { orbit, omega3_rad_s, gamma_rad, sin_gamma, cos_gamma }
    }

    /// Sun angle γ [rad].
    #[must_use]
    pub fn gamma_rad(&self) -> f64 {
        self.gamma_rad
    }

    /// (sin γ, cos γ), the same bits as `gamma_rad().sin_cos()`.
    #[must_use]
    pub fn sin_cos_gamma(&self) -> (f64, f64) {
        (self.sin_gamma, self.cos_gamma)
    }

    /// The frame at time t.
    #[must_use]
    pub fn frame_at(&self, t_s: f64) -> FrameAt {
        let an = self.orbit.point_at(t_s);
        let r_sun_m = an.r_m;
        let fdot = self.orbit.fdot_at(&an);
        let fddot = self.orbit.fddot_at(&an);
        let (s, c) = (self.omega3_rad_s * t_s).sin_cos();
        let e1 = Vector3::new(c, -s, 0.0);
        let e2 = Vector3::new(s, c, 0.0);
        let e3 = Vector3::z();
        let (sg, cg) = (self.sin_gamma, self.cos_gamma);
        FrameAt {
            r_sun_m,
            fdot_rad_s: fdot,
            fddot_rad_s2: fddot,
            e1,
            e2,
            omega: fdot * e1 + self.omega3_rad_s * e3,
            omega_dot: fddot * e1 - self.omega3_rad_s * fdot * e2,
            r0_m: r_sun_m * (sg * e2 + cg * e3),
        }
    }

    /// Columns: the oxyz axes x̂, ŷ, ẑ in heliocentric ecliptic components at
    /// time t; multiplies oxyz components into ecliptic ones.
    #[must_use]
    pub fn oxyz_to_ecliptic(&self, t_s: f64) -> Matrix3<f64> {
        let f = self.orbit.true_anomaly(t_s);
        let (r, v) = self.orbit.state_at_true(f);
        let rhat = r.normalize();
        let hhat = r.cross(&v).normalize();
        let that = hhat.cross(&rhat);
        let (sg, cg) = (self.sin_gamma, self.cos_gamma);
        let e1 = hhat;
        let e3 = cg * rhat + sg * that;
        let e2 = e3.cross(&e1);
        let (s, c) = (self.omega3_rad_s * t_s).sin_cos();
        let x = c * e1 + s * e2;
        let y = -s * e1 + c * e2;
        Matrix3::from_columns(&[x, y, e3])
    }
}
