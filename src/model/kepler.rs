//! The asteroid's Kepler orbit (MODEL.md §2): anomalies, R(t), ḟ (eq 3),
//! f̈ (eq 4) and the heliocentric ecliptic state.

use super::body::Elements;
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::TAU;

/// A two-body orbit about a central mass, timed from t = 0 at mean anomaly M0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeplerOrbit {
    /// Elements.
    pub elements: Elements,
    /// Gravitational parameter of the central body [m³/s²].
    pub mu_m3_s2: f64,
    /// Mean anomaly at t = 0 [rad].
    pub m0_rad: f64,
    /// Mean motion n = √(μ/a³) [rad/s].
    pub n_rad_s: f64,
    /// Perifocal → ecliptic rotation R3(Ω) R1(i) R3(ω).
    pub rot: Matrix3<f64>,
    /// √(1 − e²).
    sqrt_1me2: f64,
    /// n / (1 − e²)^{3/2}, the factor of eq 3.
    fdot_k: f64,
    /// 2 n² e / (1 − e²)³, the factor of eq 4.
    fddot_k: f64,
    /// √(μ/p), the speed scale of the perifocal velocity.
    v_k: f64,
}

/// A Kepler solve at one instant (see [`KeplerOrbit::solve`]).
#[derive(Debug, Clone, Copy)]
struct Solved {
    /// Eccentric anomaly E (unwrapped) [rad].
    ea: f64,
    /// sin E.
    se: f64,
    /// cos E.
    ce: f64,
    /// cos f.
    cos_f: f64,
    /// sin f.
    sin_f: f64,
    /// R [m].
    r_m: f64,
}

/// Where the body is on its orbit at one instant, without f itself
/// (what eqs 3 and 4 and R need; see [`KeplerOrbit::point_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitPoint {
    /// sin f.
    pub sin_f: f64,
    /// cos f.
    pub cos_f: f64,
    /// Distance from the central body R [m].
    pub r_m: f64,
}

/// Where the body is on its orbit at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anomaly {
    /// True anomaly f (continuous in t, not wrapped) [rad].
    pub f_rad: f64,
    /// sin f.
    pub sin_f: f64,
    /// cos f.
    pub cos_f: f64,
    /// Distance from the central body R [m].
    pub r_m: f64,
}

/// Eccentric anomaly E from the mean anomaly M (Kepler's equation
/// M = E − e sin E), by Newton's method to machine precision.
#[must_use]
pub fn eccentric_from_mean(m_rad: f64, e: f64) -> f64 {
    eccentric_sin_cos_from_mean(m_rad, e).0
}

/// [`eccentric_from_mean`] with sin E and cos E (evaluated on E reduced to
/// [0, 2π), so free of the rounding of a large unwrapped E). Once a Newton correction d
/// is below 1e-4 rad, sin and cos are carried through it by the angle
/// difference formulas with sin d and 1 − cos d to fourth order (the first
/// omitted terms are below 1e-20) instead of being evaluated again.
#[must_use]
pub fn eccentric_sin_cos_from_mean(m_rad: f64, e: f64) -> (f64, f64, f64) {
    let m = m_rad.rem_euclid(TAU);
    let mut ea = if e < 0.8 {
        // Second-order start: Newton then needs two or three steps.
        let (sm, cm) = m.sin_cos();
        m + e * sm / (1.0 - e * cm).max(0.2)
    } else {
        std::f64::consts::PI
    };
    let (mut s, mut c) = ea.sin_cos();
    for _ in 0..50 {
        let d = (ea - e * s - m) / (1.0 - e * c);
        ea -= d;
        if d.abs() < 1e-4 {
            // E − d: sin(E − d) = s cos d − c sin d, cos(E − d) = c cos d + s sin d.
            let d2 = d * d;
            let sin_d = d * (1.0 - d2 / 6.0);
            let one_m_cos_d = d2 * (0.5 - d2 / 24.0);
            (s, c) = (s - (s * one_m_cos_d + c * sin_d), c - (c * one_m_cos_d - s * sin_d));
        } else {
            (s, c) = ea.sin_cos();
        }
        // Newton's next correction is at most e/(2(1 − e))·d² (|f''| ≤ e,
        // |f'| ≥ 1 − e): stop once that is below 1e-17 of E, or d itself is.
        if d.abs() < 1e-15 * (1.0 + ea.abs()) || d * d * e < 2e-17 * (1.0 - e) * (1.0 + ea.abs()) {
            break;
        }
    }
    // Keep the winding of the input: E and M differ by less than e.
    (ea + (m_rad - m), s, c)
}

/// True anomaly f from the eccentric anomaly E.
#[must_use]
pub fn true_from_eccentric(ea_rad: f64, e: f64) -> f64 {
    let (s, c) = (ea_rad / 2.0).sin_cos();
    2.0 * ((1.0 + e).sqrt() * s).atan2((1.0 - e).sqrt() * c)
}

/// Eccentric anomaly E from the true anomaly f.
#[must_use]
pub fn eccentric_from_true(f_rad: f64, e: f64) -> f64 {
    let (s, c) = (f_rad / 2.0).sin_cos();
    2.0 * ((1.0 - e).sqrt() * s).atan2((1.0 + e).sqrt() * c)
}

/// Mean anomaly M from the true anomaly f.
#[must_use]
pub fn mean_from_true(f_rad: f64, e: f64) -> f64 {
    let ea = eccentric_from_true(f_rad, e);
    ea - e * ea.sin()
}

/// Perifocal → ecliptic rotation for the 3-1-3 sequence (Ω, i, ω).
#[must_use]
pub fn perifocal_rotation(el: &Elements) -> Matrix3<f64> {
    let (so, co) = el.raan_rad.sin_cos();
    let (si, ci) = el.i_rad.sin_cos();
    let (sw, cw) = el.argp_rad.sin_cos();
    Matrix3::new(
        co * cw - so * sw * ci,
        -co * sw - so * cw * ci,
        so * si,
        so * cw + co * sw * ci,
        -so * sw + co * cw * ci,
        -co * si,
        sw * si,
        cw * si,
        ci,
    )
}

impl KeplerOrbit {
    /// An orbit with mean anomaly `m0_rad` at t = 0.
    #[must_use]
    pub fn new(elements: Elements, mu_m3_s2: f64, m0_rad: f64) -> Self {
        let n_rad_s = (mu_m3_s2 / elements.a_m.powi(3)).sqrt();
        let e = elements.e;
        let one_me2 = 1.0 - e * e;
        Self {
            elements,
            mu_m3_s2,
            m0_rad,
            n_rad_s,
            rot: perifocal_rotation(&elements),
            sqrt_1me2: one_me2.sqrt(),
            fdot_k: n_rad_s / (one_me2 * one_me2.sqrt()),
            fddot_k: 2.0 * n_rad_s * n_rad_s * e / (one_me2 * one_me2 * one_me2),
            // The same expression as `(μ / p_m()).sqrt()`, so the same bits.
            v_k: (mu_m3_s2 / (elements.a_m * (1.0 - e * e))).sqrt(),
        }
    }

    /// An orbit with true anomaly `f0_rad` at t = 0.
    #[must_use]
    pub fn from_true_anomaly(elements: Elements, mu_m3_s2: f64, f0_rad: f64) -> Self {
        Self::new(elements, mu_m3_s2, mean_from_true(f0_rad, elements.e))
    }

    /// Semi-latus rectum p = a(1 − e²) [m].
    #[must_use]
    pub fn p_m(&self) -> f64 {
        self.elements.a_m * (1.0 - self.elements.e * self.elements.e)
    }

    /// Orbital period [s].
    #[must_use]
    pub fn period_s(&self) -> f64 {
        TAU / self.n_rad_s
    }

    /// Mean anomaly M(t) = M0 + n t (not wrapped).
    #[must_use]
    pub fn mean_anomaly(&self, t_s: f64) -> f64 {
        self.m0_rad + self.n_rad_s * t_s
    }

    /// True anomaly f(t) (continuous in t, not wrapped).
    #[must_use]
    pub fn true_anomaly(&self, t_s: f64) -> f64 {
        let m = self.mean_anomaly(t_s);
        let e = self.elements.e;
        let ea = eccentric_from_mean(m, e);
        // f − E is periodic; add it to the unwrapped E.
        let f = true_from_eccentric(ea, e);
        let d = (f - ea + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
        ea + d
    }

    /// The anomaly at time t in one Kepler solve: f, sin f, cos f and R
    /// from the eccentric anomaly E (cos f = (cos E − e)/(1 − e cos E),
    /// sin f = √(1−e²) sin E/(1 − e cos E), R = a(1 − e cos E)).
    #[must_use]
    pub fn anomaly_at(&self, t_s: f64) -> Anomaly {
        let s = self.solve(t_s);
        // f − E is periodic and small: add it to the unwrapped E.
        let f_rad = s.ea + (s.sin_f * s.ce - s.cos_f * s.se).atan2(s.cos_f * s.ce + s.sin_f * s.se);
        Anomaly { f_rad, sin_f: s.sin_f, cos_f: s.cos_f, r_m: s.r_m }
    }

    /// [`KeplerOrbit::anomaly_at`] without f (its atan2): the same bits
    /// for sin f, cos f and R.
    #[must_use]
    pub fn point_at(&self, t_s: f64) -> OrbitPoint {
        let s = self.solve(t_s);
        OrbitPoint { sin_f: s.sin_f, cos_f: s.cos_f, r_m: s.r_m }
    }

    /// One Kepler solve at time t: E, sin E, cos E and from them
    /// cos f = (cos E − e)/(1 − e cos E), sin f = √(1−e²) sin E/(1 − e cos E),
    /// R = a(1 − e cos E); f itself (an atan2) is left to the caller.
    fn solve(&self, t_s: f64) -> Solved {
        let e = self.elements.e;
        let (ea, se, ce) = eccentric_sin_cos_from_mean(self.mean_anomaly(t_s), e);
        let den = 1.0 - e * ce;
        Solved { ea, se, ce, cos_f: (ce - e) / den, sin_f: self.sqrt_1me2 * se / den, r_m: self.elements.a_m * den }
    }

    /// eq 3 from an [`OrbitPoint`] [rad/s].
    #[must_use]
    pub fn fdot_at(&self, an: &OrbitPoint) -> f64 {
        let k = 1.0 + self.elements.e * an.cos_f;
        self.fdot_k * k * k
    }

    /// eq 4 (power 3) from an [`OrbitPoint`] [rad/s²].
    #[must_use]
    pub fn fddot_at(&self, an: &OrbitPoint) -> f64 {
        let k = 1.0 + self.elements.e * an.cos_f;
        -self.fddot_k * an.sin_f * k * k * k
    }

    /// Heliocentric distance R = a(1 − e²)/(1 + e cos f) [m].
    #[must_use]
    pub fn radius_m(&self, f_rad: f64) -> f64 {
        self.p_m() / (1.0 + self.elements.e * f_rad.cos())
    }

    /// eq 3: ḟ = n (1 + e cos f)² / (1 − e²)^{3/2} [rad/s].
    #[must_use]
    pub fn fdot(&self, f_rad: f64) -> f64 {
        let k = 1.0 + self.elements.e * f_rad.cos();
        self.fdot_k * k * k
    }

    /// eq 4 with the power 3 (MODEL.md §2; the dump prints 4):
    /// f̈ = −2 n² e sin f (1 + e cos f)³ / (1 − e²)³ [rad/s²].
    #[must_use]
    pub fn fddot(&self, f_rad: f64) -> f64 {
        let k = 1.0 + self.elements.e * f_rad.cos();
        -self.fddot_k * f_rad.sin() * k * k * k
    }

    /// Heliocentric ecliptic position and velocity at true anomaly f.
    #[must_use]
    pub fn state_at_true(&self, f_rad: f64) -> (Vector3<f64>, Vector3<f64>) {
        let e = self.elements.e;
        let r = self.radius_m(f_rad);
        let (s, c) = f_rad.sin_cos();
        let k = (self.mu_m3_s2 / self.p_m()).sqrt();
        let r_pf = Vector3::new(r * c, r * s, 0.0);
        let v_pf = Vector3::new(-k * s, k * (e + c), 0.0);
        (self.rot * r_pf, self.rot * v_pf)
    }

    /// Heliocentric ecliptic position and velocity at time t.
    #[must_use]
    pub fn state_at(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        // The same figures as `anomaly_at` without its atan2 (f is not needed).
        let an = self.solve(t_s);
        let k = self.v_k;
        let r_pf = Vector3::new(an.r_m * an.cos_f, an.r_m * an.sin_f, 0.0);
        let v_pf = Vector3::new(-k * an.sin_f, k * (self.elements.e + an.cos_f), 0.0);
        (self.rot * r_pf, self.rot * v_pf)
    }

    /// Unit orbit normal ĥ (ecliptic components).
    #[must_use]
    pub fn normal(&self) -> Vector3<f64> {
        self.rot.column(2).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::constants::MU_SUN_M3_S2;

    fn orbit() -> KeplerOrbit {
        KeplerOrbit::new(Elements::apophis(), MU_SUN_M3_S2, 0.3)
    }

    #[test]
    fn val_kepler_equation_inverts() {
        for e in [0.0, 0.19104, 0.7, 0.95] {
            for k in 0..40 {
                let m = -7.0 + 0.37 * f64::from(k);
                let ea = eccentric_from_mean(m, e);
                let back = ea - e * ea.sin();
                assert!((back - m).abs() < 1e-12 * (1.0 + m.abs()), "e={e} m={m}");
                let f = true_from_eccentric(ea, e);
                let m2 = mean_from_true(f, e);
                let d = (m2 - m).rem_euclid(TAU);
                assert!(d.min(TAU - d) < 1e-12, "e={e} m={m}");
            }
        }
    }

    #[test]
    fn sin_and_cos_carried_through_newton_match_a_fresh_evaluation() {
        // The angle-difference update of eccentric_sin_cos_from_mean against
        // sin_cos of the E it returns: within a few ulps of 1 on [0, 2π),
        // within the rounding of the unwrapped argument elsewhere.
        for e in [0.0, 0.01, 0.19104, 0.5, 0.7, 0.95] {
            for k in 0..2000 {
                let m = -40.0 + 0.0417 * f64::from(k);
                let (ea, s, c) = eccentric_sin_cos_from_mean(m, e);
                let (s0, c0) = ea.sin_cos();
                let tol = if (0.0..TAU).contains(&m) { 1e-15 } else { 1e-15 * (1.0 + m.abs()) };
                assert!((s - s0).abs() < tol && (c - c0).abs() < tol, "e={e} m={m}: {s} {c} vs {s0} {c0}");
                assert!((ea - e * s0 - m).abs() < 1e-13 * (1.0 + m.abs()), "e={e} m={m}");
            }
        }
    }

    #[test]
    fn val_eq4_is_derivative_of_eq3() {
        let o = orbit();
        for k in 0..24 {
            let t = f64::from(k) * 1.3e6;
            let h = 200.0;
            let fp = o.fdot(o.true_anomaly(t + h));
            let fm = o.fdot(o.true_anomaly(t - h));
            let num = (fp - fm) / (2.0 * h);
            let ana = o.fddot(o.true_anomaly(t));
            let scale = o.n_rad_s.powi(2) * 0.19104;
            assert!((num - ana).abs() < 1e-7 * scale, "t={t} num={num} ana={ana}");
        }
    }

    #[test]
    fn val_eq4_power_4_is_wrong() {
        // The dump's power 4 differs from the derivative of eq 3 by (1+e cos f).
        let o = orbit();
        let f = 1.0;
        let e = o.elements.e;
        let k = 1.0 + e * f64::cos(f);
        let with4 = o.fddot(f) * k;
        let h = 200.0;
        let t = {
            // time at which the true anomaly is f
            (mean_from_true(f, e) - o.m0_rad) / o.n_rad_s
        };
        let num = (o.fdot(o.true_anomaly(t + h)) - o.fdot(o.true_anomaly(t - h))) / (2.0 * h);
        assert!((num - o.fddot(f)).abs() < 1e-9 * num.abs());
        assert!((num - with4).abs() > 1e-2 * num.abs());
    }

    #[test]
    fn val_fdot_matches_true_anomaly_rate() {
        let o = orbit();
        for k in 0..10 {
            let t = f64::from(k) * 2.9e6;
            let h = 10.0;
            let num = (o.true_anomaly(t + h) - o.true_anomaly(t - h)) / (2.0 * h);
            let ana = o.fdot(o.true_anomaly(t));
            assert!((num - ana).abs() < 1e-8 * ana, "num={num} ana={ana}");
        }
    }

    #[test]
    fn val_anomaly_at_agrees_with_the_true_anomaly_route() {
        let o = orbit();
        for k in -30..30 {
            let t = f64::from(k) * 3.3e6;
            let an = o.anomaly_at(t);
            let f = o.true_anomaly(t);
            assert!((an.f_rad - f).abs() < 1e-12 * (1.0 + f.abs()), "t={t}");
            assert!((an.r_m - o.radius_m(f)).abs() < 1e-12 * an.r_m);
            let p = o.point_at(t);
            assert_eq!((p.sin_f, p.cos_f, p.r_m), (an.sin_f, an.cos_f, an.r_m), "t={t}");
            assert!((o.fdot_at(&p) - o.fdot(f)).abs() < 1e-12 * o.fdot(f));
            assert!((o.fddot_at(&p) - o.fddot(f)).abs() < 1e-12 * o.fdot(0.0).powi(2));
        }
    }

    #[test]
    fn state_at_is_the_anomaly_at_route_bit_for_bit() {
        // state_at skips anomaly_at's atan2 and caches √(μ/p): same bits.
        let o = orbit();
        for k in -20..20 {
            let t = f64::from(k) * 2.1e6 + 0.37;
            let an = o.anomaly_at(t);
            let kv = (o.mu_m3_s2 / o.p_m()).sqrt();
            let r = o.rot * Vector3::new(an.r_m * an.cos_f, an.r_m * an.sin_f, 0.0);
            let v = o.rot * Vector3::new(-kv * an.sin_f, kv * (o.elements.e + an.cos_f), 0.0);
            assert_eq!(o.state_at(t), (r, v), "t={t}");
        }
    }

    #[test]
    fn val_state_energy_and_momentum() {
        let o = orbit();
        let a = o.elements.a_m;
        let h_exp = (o.mu_m3_s2 * o.p_m()).sqrt();
        for k in 0..20 {
            let (r, v) = o.state_at(f64::from(k) * 1.7e6);
            let energy = v.norm_squared() / 2.0 - o.mu_m3_s2 / r.norm();
            let exp = -o.mu_m3_s2 / (2.0 * a);
            assert!((energy - exp).abs() < 1e-9 * exp.abs());
            let h = r.cross(&v);
            assert!((h.norm() - h_exp).abs() < 1e-9 * h_exp);
            assert!((h.normalize() - o.normal()).norm() < 1e-12);
        }
    }

    #[test]
    fn val_position_derivative_is_velocity() {
        let o = orbit();
        let t = 5.0e6;
        let h = 1.0;
        let (rp, _) = o.state_at(t + h);
        let (rm, _) = o.state_at(t - h);
        let (_, v) = o.state_at(t);
        let num = (rp - rm) / (2.0 * h);
        assert!((num - v).norm() < 1e-7 * v.norm());
    }
}
