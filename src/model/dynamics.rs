//! Relative dynamics of N sails about the asteroid in oxyz (MODEL.md §4):
//! the full model (eq 10) and the simplified model (eqs 17/18).

use super::constants::MU_SUN_M3_S2;
use super::frames::{FrameAt, Geometry};
use nalgebra::{Matrix3, Vector3};

/// Position and velocity of one sail in oxyz; also used for its derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SailState {
    /// Position r [m] (derivative: velocity [m/s]).
    pub r_m: Vector3<f64>,
    /// Velocity ṙ [m/s] (derivative: acceleration [m/s²]).
    pub v_m_s: Vector3<f64>,
}

impl SailState {
    /// A state from position and velocity arrays.
    #[must_use]
    pub fn new(r_m: [f64; 3], v_m_s: [f64; 3]) -> Self {
        Self { r_m: Vector3::from(r_m), v_m_s: Vector3::from(v_m_s) }
    }
}

/// Which equations of motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// eq 10: rotating-frame terms with ḟ and f̈, Sun tidal term, full SRP.
    Full,
    /// eqs 17/18: ω3 only, no tidal term, a_s(t) along z.
    Simplified,
}

/// The environment at one instant, shared by all sails.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Env {
    /// Time [s].
    pub t_s: f64,
    /// The frame at t.
    pub frame: FrameAt,
    /// a_s(t) = β μs cos²γ / R(t)² (eq 18) [m/s²].
    pub a_s_m_s2: f64,
    /// μs/|r0|³ of the tidal term [1/s²].
    pub sun_k_s2: f64,
    /// 1/|r0|² [1/m²].
    pub inv_r0sq_m2: f64,
    /// The position part of eq 10's frame terms as one matrix,
    /// −([ω]×[ω]× + [ω̇]×): −ω×(ω×r) − ω̇×r = `frame_r_s2 · r` [1/s²].
    pub frame_r_s2: Matrix3<f64>,
}

/// The sails' equations of motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// Full or simplified.
    pub kind: ModelKind,
    /// The asteroid's orbit, γ and ω3.
    pub geometry: Geometry,
    /// μa = G·M of the asteroid [m³/s²].
    pub mu_a_m3_s2: f64,
    /// Lightness number β of each sail.
    pub beta: f64,
}

/// 1 − (1 + x)^{-3/2} without cancellation. For |x| < 1e-4 (a sail a few
/// km from the asteroid has |x| ≈ 1e-8) the binomial series through x⁵,
/// whose first omitted term is below 2e-20 of the result; otherwise
/// −expm1(−1.5 log1p(x)) (MODEL.md §4, Encke's method of §8).
#[must_use]
#[inline]
pub fn one_minus_inv_pow_3_2(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        // 3/2 x − 15/8 x² + 35/16 x³ − 315/128 x⁴ + 693/256 x⁵
        x * (1.5 - x * (1.875 - x * (2.1875 - x * (2.460_937_5 - x * 2.707_031_25))))
    } else {
        -(-1.5 * x.ln_1p()).exp_m1()
    }
}

/// μ r0/|r0|³ − μ (r0+r)/|r0+r|³ without cancellation (MODEL.md §4, and
/// Encke's method of §8): (μ/|r0|³)[−r + (1 − q)(r0 + r)],
/// q = (1 + x)^{-3/2}, x = (2 r0·r + r²)/|r0|² ([`one_minus_inv_pow_3_2`]).
#[must_use]
pub fn tidal_accel(mu_m3_s2: f64, r0_m: &Vector3<f64>, r_m: &Vector3<f64>) -> Vector3<f64> {
    let r0sq = r0_m.norm_squared();
    let k = mu_m3_s2 / (r0sq * r0sq.sqrt());
    tidal_accel_pre(k, 1.0 / r0sq, r0_m, r_m)
}

/// [`tidal_accel`] with k = μ/|r0|³ and 1/|r0|² already evaluated (once per
/// instant for all sails).
#[must_use]
#[inline]
fn tidal_accel_pre(k: f64, inv_r0sq: f64, r0_m: &Vector3<f64>, r_m: &Vector3<f64>) -> Vector3<f64> {
    let x = (2.0 * r0_m.dot(r_m) + r_m.norm_squared()) * inv_r0sq;
    k * (one_minus_inv_pow_3_2(x) * (r0_m + r_m) - r_m)
}

/// The Sun's tidal term of eq 10, μs r0/|r0|³ − μs (r0+r)/|r0+r|³.
#[must_use]
pub fn sun_tidal_accel(r0_m: &Vector3<f64>, r_m: &Vector3<f64>) -> Vector3<f64> {
    tidal_accel(MU_SUN_M3_S2, r0_m, r_m)
}

/// SRP on a sail with normal n = z at r (oxyz), Sun → asteroid r0:
/// a = β μs/|r0+r|² (n·s)² n with n·s clipped at 0 (MODEL.md §4), written
/// β μs d_z²/|d|⁴ for d = r0 + r, d_z > 0 (no square root).
#[must_use]
#[inline]
pub fn srp_accel(beta: f64, r0_m: &Vector3<f64>, r_m: &Vector3<f64>) -> Vector3<f64> {
    let d = r0_m + r_m;
    if d.z <= 0.0 {
        return Vector3::zeros();
    }
    let dsq = d.norm_squared();
    Vector3::new(0.0, 0.0, beta * MU_SUN_M3_S2 * (d.z * d.z) / (dsq * dsq))
}

/// Point-mass gravity of the asteroid −μa r/|r|³.
#[must_use]
pub fn asteroid_gravity(mu_a: f64, r_m: &Vector3<f64>) -> Vector3<f64> {
    let rsq = r_m.norm_squared();
    -mu_a / (rsq * rsq.sqrt()) * r_m
}

/// eqs 17/18: natural acceleration of the simplified model for frame rate
/// ω3 and SRP acceleration a_s along z.
#[must_use]
pub fn simplified_accel(
    omega3: f64,
    mu_a: f64,
    a_s_m_s2: f64,
    r_m: &Vector3<f64>,
    v_m_s: &Vector3<f64>,
) -> Vector3<f64> {
    let w2 = omega3 * omega3;
    let g = asteroid_gravity(mu_a, r_m);
    Vector3::new(2.0 * omega3 * v_m_s.y + w2 * r_m.x + g.x, -2.0 * omega3 * v_m_s.x + w2 * r_m.y + g.y, a_s_m_s2 + g.z)
}

impl Dynamics {
    /// The environment at time t (one Kepler solve, shared by all sails).
    #[must_use]
    pub fn env(&self, t_s: f64) -> Env {
        let frame = self.geometry.frame_at(t_s);
        let c = self.geometry.sin_cos_gamma().1;
        let a_s = self.beta * MU_SUN_M3_S2 * c * c / (frame.r_sun_m * frame.r_sun_m);
        let r0sq = frame.r0_m.norm_squared();
        let sun_k_s2 = MU_SUN_M3_S2 / (r0sq * r0sq.sqrt());
        let w = frame.omega.cross_matrix();
        let frame_r_s2 = -(w * w + frame.omega_dot.cross_matrix());
        Env { t_s, frame, a_s_m_s2: a_s, sun_k_s2, inv_r0sq_m2: 1.0 / r0sq, frame_r_s2 }
    }

    /// Natural acceleration (no control, no perturbation) of a sail at (r, ṙ).
    #[must_use]
    pub fn natural_accel(&self, env: &Env, r_m: &Vector3<f64>, v_m_s: &Vector3<f64>) -> Vector3<f64> {
        match self.kind {
            ModelKind::Simplified => {
                simplified_accel(self.geometry.omega3_rad_s, self.mu_a_m3_s2, env.a_s_m_s2, r_m, v_m_s)
            }
            ModelKind::Full => {
                let fr = &env.frame;
                let w = &fr.omega;
                env.frame_r_s2 * r_m - 2.0 * w.cross(v_m_s)
                    + asteroid_gravity(self.mu_a_m3_s2, r_m)
                    + tidal_accel_pre(env.sun_k_s2, env.inv_r0sq_m2, &fr.r0_m, r_m)
                    + srp_accel(self.beta, &fr.r0_m, r_m)
            }
        }
    }

    /// Derivatives of all sails: ẋ = (ṙ, natural + control). `ctrl` holds
    /// the control acceleration of each sail (fci + fpi) [m/s²].
    pub fn derivs(&self, t_s: f64, x: &[SailState], ctrl: &[Vector3<f64>], out: &mut [SailState]) {
        self.derivs_env(&self.env(t_s), x, ctrl, out);
    }

    /// [`Dynamics::derivs`] with the environment already evaluated.
    pub fn derivs_env(&self, env: &Env, x: &[SailState], ctrl: &[Vector3<f64>], out: &mut [SailState]) {
        for ((s, u), d) in x.iter().zip(ctrl).zip(out.iter_mut()) {
            d.r_m = s.v_m_s;
            d.v_m_s = self.natural_accel(env, &s.r_m, &s.v_m_s) + u;
        }
    }
}

/// The environment at the last instants asked for. RK4 asks for t,
/// t + h/2 twice and t + h, and the next step starts at t + h: with the
/// cache that is two Kepler solves per step instead of four, and none
/// once [`EnvCache::prefetch`] has computed the next step's. `env(t)` is a
/// pure function of t, so the bits do not change.
#[derive(Debug, Clone, Copy, Default)]
pub struct EnvCache {
    slots: [Option<Env>; 4],
    next: usize,
    computed: u64,
}

impl EnvCache {
    /// The environment at `t_s`, computed once.
    pub fn get(&mut self, d: &Dynamics, t_s: f64) -> &Env {
        let i = self.slot(d, t_s);
        self.slots[i].as_ref().expect("the slot was just filled")
    }

    /// Compute the environment of an RK4 step of `dt_s` from `t_s` now (t,
    /// t + h/2, t + h, as [`crate::model::Rk4::step`] forms them), so that
    /// the step itself finds all three.
    pub fn prefetch(&mut self, d: &Dynamics, t_s: f64, dt_s: f64) {
        for t in [t_s, t_s + 0.5 * dt_s, t_s + dt_s] {
            let _ = self.slot(d, t);
        }
    }

    /// Environments computed so far (each a Kepler solve).
    #[must_use]
    pub fn computed(&self) -> u64 {
        self.computed
    }

    fn slot(&mut self, d: &Dynamics, t_s: f64) -> usize {
        match self.slots.iter().position(|e| e.is_some_and(|e| e.t_s.to_bits() == t_s.to_bits())) {
            Some(i) => i,
            None => {
                let i = self.next;
                self.slots[i] = Some(d.env(t_s));
                self.next = (self.next + 1) % self.slots.len();
                self.computed += 1;
                i
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::DisplacedOrbit;
    use crate::model::constants::MU_SUN_M3_S2;
    use crate::model::{Asteroid, KeplerOrbit, Rk4, Sail};

    fn dynamics(kind: ModelKind, f0: f64) -> Dynamics {
        let ast = Asteroid::apophis();
        let sail = Sail::paper();
        let o = DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: ast.mu_m3_s2() };
        Dynamics {
            kind,
            geometry: Geometry::new(
                KeplerOrbit::from_true_anomaly(ast.elements, MU_SUN_M3_S2, f0),
                sail.gamma_rad,
                o.omega3_rad_s(),
            ),
            mu_a_m3_s2: ast.mu_m3_s2(),
            beta: sail.beta(),
        }
    }

    #[test]
    fn tidal_term_without_cancellation_matches_extended_precision() {
        // Compare with the direct difference computed on offsets small
        // enough that f64 keeps it: scale r0 down, keep the ratio |r|/|r0|.
        let r0: Vector3<f64> = Vector3::new(3.0e3, -1.0e3, 2.0e3);
        let r: Vector3<f64> = Vector3::new(0.3, 0.2, -0.1);
        let mu = 1.0e12;
        let direct = mu * r0 / r0.norm().powi(3) - mu * (r0 + r) / (r0 + r).norm().powi(3);
        let ours = tidal_accel(mu, &r0, &r);
        assert!((ours - direct).norm() < 1e-9 * direct.norm(), "{ours:?} vs {direct:?}");
        // And the leading-order tidal tensor at the real scale.
        let r0: Vector3<f64> = Vector3::new(0.0, 0.8e11, 1.1e11);
        let r = Vector3::new(200.0, -50.0, 146.0);
        let k = MU_SUN_M3_S2 / r0.norm().powi(3);
        let u = r0.normalize();
        let lin = k * (3.0 * u * u.dot(&r) - r);
        let ours = sun_tidal_accel(&r0, &r);
        assert!((ours - lin).norm() < 1e-6 * lin.norm(), "{ours:?} vs {lin:?}");
    }

    #[test]
    fn binomial_series_of_the_tidal_factor_matches_the_log_form() {
        // 1 − (1 + x)^{-3/2}: the series (|x| < 1e-4) against
        // −expm1(−1.5 log1p x), both free of cancellation, across the range
        // and at the switch, where the two branches must join.
        let log_form = |x: f64| -(-1.5 * x.ln_1p()).exp_m1();
        let mut x = 1e-16;
        while x < 1e-4 {
            for x in [x, -x] {
                let (a, b) = (one_minus_inv_pow_3_2(x), log_form(x));
                assert!((a - b).abs() <= 4e-16 * b.abs(), "x={x:e}: {a:e} vs {b:e}");
            }
            x *= 1.37;
        }
        for x in [1e-4 * (1.0 - 1e-12), -1e-4 * (1.0 - 1e-12)] {
            assert!((one_minus_inv_pow_3_2(x) - log_form(x)).abs() <= 4e-16 * log_form(x).abs(), "x={x:e}");
        }
        // Beyond the switch it is the log form itself.
        assert_eq!(one_minus_inv_pow_3_2(0.3), log_form(0.3));
        // The closed form at x = 3: 1 − 4^{-3/2} = 7/8.
        assert!((one_minus_inv_pow_3_2(3.0) - 0.875).abs() < 1e-15);
    }

    #[test]
    fn precomputed_environment_terms_match_their_definitions() {
        // frame_r_s2 · r = −ω×(ω×r) − ω̇×r (eq 10), and SRP without its √ is
        // β μs/|d|² (d_z/|d|)² (MODEL.md §4), to rounding.
        let d = dynamics(ModelKind::Full, 0.7);
        for k in 0..50 {
            let t = f64::from(k) * 7.3e5;
            let env = d.env(t);
            let fr = &env.frame;
            let r = Vector3::new(206.0 - f64::from(k), 3.0 * f64::from(k), 146.0);
            let exp = -fr.omega.cross(&fr.omega.cross(&r)) - fr.omega_dot.cross(&r);
            assert!((env.frame_r_s2 * r - exp).norm() <= 1e-14 * exp.norm(), "t={t}");
            let r0sq = fr.r0_m.norm_squared();
            assert!((env.sun_k_s2 - MU_SUN_M3_S2 / r0sq.powf(1.5)).abs() <= 1e-15 * env.sun_k_s2);
            let dd = fr.r0_m + r;
            let ns = dd.z / dd.norm();
            let exp_srp = d.beta * MU_SUN_M3_S2 * ns * ns / dd.norm_squared();
            assert!((srp_accel(d.beta, &fr.r0_m, &r).z - exp_srp).abs() <= 1e-15 * exp_srp, "t={t}");
        }
    }

    #[test]
    fn a_prefetched_step_finds_its_three_instants_and_the_bits_of_each() {
        let d = dynamics(ModelKind::Full, 0.7);
        let mut c = EnvCache::default();
        // 0.1 s is not a binary fraction: t + h/2 and t + h round.
        let (t, dt) = (12.3, 0.1);
        c.prefetch(&d, t, dt);
        assert_eq!(c.computed(), 3);
        for tt in [t, t + 0.5 * dt, t + 0.5 * dt, t + dt] {
            assert_eq!(*c.get(&d, tt), d.env(tt), "t = {tt}");
        }
        assert_eq!(c.computed(), 3, "the step solved no Kepler equation");
        // The next step starts at t + h: one instant is held already.
        c.prefetch(&d, t + dt, dt);
        assert_eq!(c.computed(), 5);
    }

    #[test]
    fn a_plant_whose_environment_is_prefetched_moves_bit_for_bit_as_one_that_is_not() {
        use crate::sim::Plant;
        let init =
            [SailState::new([206.0, 0.0, 146.5], [0.0, 0.01, 0.0]), SailState::new([-206.0, 1.0, 146.0], [0.0; 3])];
        let ctrl = [Vector3::new(1e-9, 0.0, 2e-9), Vector3::new(0.0, -1e-9, 0.0)];
        for dt in [1.0, 0.1] {
            let (mut a, mut b) = (
                Plant::new(dynamics(ModelKind::Full, 0.7), &init, dt),
                Plant::new(dynamics(ModelKind::Full, 0.7), &init, dt),
            );
            for _ in 0..200 {
                a.prefetch_env();
                a.step_held(&ctrl);
                b.step_held(&ctrl);
            }
            for (x, y) in a.states().iter().zip(b.states()) {
                for (p, q) in x.r_m.iter().chain(x.v_m_s.iter()).zip(y.r_m.iter().chain(y.v_m_s.iter())) {
                    assert_eq!(p.to_bits(), q.to_bits(), "dt = {dt}");
                }
            }
        }
    }

    #[test]
    fn srp_is_zero_on_the_dark_side() {
        let r0 = Vector3::new(0.0, 0.0, -1.0e11);
        assert_eq!(srp_accel(0.01, &r0, &Vector3::new(1.0, 2.0, 3.0)).z, 0.0);
        let lit = srp_accel(0.01, &-r0, &Vector3::zeros()).z;
        assert!((lit - 0.01 * MU_SUN_M3_S2 / 1.0e22).abs() < 1e-12 * lit);
    }

    #[test]
    fn val_full_rotating_frame_agrees_with_inertial_integration_over_4h() {
        // Rotating frame (eq 10) against Newton in asteroid-centred axes
        // that do not rotate: Sun tidal pull + asteroid + SRP on a normal
        // along e3 = cos γ r̂ + sin γ θ̂.
        let d = dynamics(ModelKind::Full, 1.1);
        let g = d.geometry;
        let dt = 1.0;
        let n = 4 * 3600;
        let mut rot = [SailState::new([206.0, 3.0, 146.0], [0.01, -0.02, 0.005])];
        let c0 = g.oxyz_to_ecliptic(0.0);
        let w0 = d.env(0.0).frame.omega;
        let mut ine = [SailState { r_m: c0 * rot[0].r_m, v_m_s: c0 * (rot[0].v_m_s + w0.cross(&rot[0].r_m)) }];
        let mut rk = Rk4::new(1);
        let zero = [Vector3::zeros()];
        let mut t = 0.0;
        let (sg, cg) = g.gamma_rad().sin_cos();
        let mut worst = 0.0_f64;
        for k in 0..n {
            rk.step(t, dt, &mut rot, |tt, x, out| d.derivs(tt, x, &zero, out));
            rk.step(t, dt, &mut ine, |tt, x, out| {
                let (rs, vs) = g.orbit.state_at(tt);
                let rhat = rs.normalize();
                let that = rs.cross(&vs).normalize().cross(&rhat);
                let nrm = cg * rhat + sg * that;
                let p = x[0].r_m;
                let dsun = rs + p;
                let ns = (nrm.dot(&dsun) / dsun.norm()).max(0.0);
                let srp = d.beta * MU_SUN_M3_S2 * ns * ns / dsun.norm_squared() * nrm;
                out[0].r_m = x[0].v_m_s;
                out[0].v_m_s = asteroid_gravity(d.mu_a_m3_s2, &p) + sun_tidal_accel(&rs, &p) + srp;
            });
            t += dt;
            if k % 600 == 599 {
                let back = g.oxyz_to_ecliptic(t).transpose() * ine[0].r_m;
                worst = worst.max((back - rot[0].r_m).norm());
            }
        }
        assert!(worst < 1e-6, "rotating vs inertial differ by {worst:e} m");
        // The sail really moved: the check is not trivial.
        assert!((rot[0].r_m - Vector3::new(206.0, 3.0, 146.0)).norm() > 10.0);
    }

    #[test]
    fn full_and_simplified_agree_near_the_displaced_orbit() {
        // The simplified model drops terms ~ḟ/ω3 ≈ 1e-3: over one orbit
        // the two stay within a few metres of each other.
        let mut a = [SailState::new([206.0, 0.0, 146.0], [0.0; 3])];
        let mut b = a;
        let full = dynamics(ModelKind::Full, 0.0);
        let simp = dynamics(ModelKind::Simplified, 0.0);
        let mut rk = Rk4::new(1);
        let zero = [Vector3::zeros()];
        let mut t = 0.0;
        for _ in 0..1400 {
            rk.step(t, 10.0, &mut a, |tt, x, o| full.derivs(tt, x, &zero, o));
            rk.step(t, 10.0, &mut b, |tt, x, o| simp.derivs(tt, x, &zero, o));
            t += 10.0;
        }
        let d = (a[0].r_m - b[0].r_m).norm();
        assert!(d > 1e-6 && d < 10.0, "full vs simplified after one orbit: {d} m");
    }
}
