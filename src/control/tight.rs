//! Tight formation (Section 6): equilibrium shaping (eqs 34–41) and
//! sliding-mode control (eqs 44–51).

use super::{ControlModel, Controller, CtrlContext};
use crate::design::ring_points as ring;
use crate::model::SailState;
use nalgebra::{DMatrix, Vector3};

/// Gains of the desired velocity field g (eq 40).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldGains {
    /// Gather gain c (eq 35) [1/s].
    pub c: f64,
    /// Dock gain d (eq 37) [1/s].
    pub d: f64,
    /// Avoid gain b (eq 39) [1/s].
    pub b: f64,
    /// kA (eq 39) [m^p].
    pub k_a: f64,
    /// kD (eq 37) [m²].
    pub k_d: f64,
    /// Exponent p of eq 39 (MODEL.md §7: default 2).
    pub p: f64,
}

impl FieldGains {
    /// |w|^p from |w|² (p = 2 needs no power).
    fn pow_p(&self, w2: f64) -> f64 {
        if self.p == 2.0 { w2 } else { w2.powf(0.5 * self.p) }
    }

    /// Desired velocity of sail i, ṙd = g(r, ξ) (eqs 35, 37, 39, 40) [m/s].
    #[must_use]
    pub fn field(&self, targets: &[Vector3<f64>], i: usize, r: &[Vector3<f64>]) -> Vector3<f64> {
        let ri = r[i];
        let mut g = Vector3::zeros();
        for xi in targets {
            let u = xi - ri;
            g += self.c * u + self.d * (-u.norm_squared() / self.k_d).exp() * u;
        }
        for (j, rj) in r.iter().enumerate() {
            if j != i {
                let w = ri - rj;
                g += self.b * (-self.pow_p(w.norm_squared()) / self.k_a).exp() * w;
            }
        }
        g
    }

    /// r̈d = (∂g/∂r)·ṙ, the time derivative of the field along the motion of
    /// all sails, analytically [m/s²]:
    /// gather −c ṙi per target; dock e(u)[u̇ − (2 u·u̇/kD) u] with u = ξj − ri;
    /// avoid b e(w)[ẇ − (p |w|^{p−2} (w·ẇ)/kA) w] with w = ri − rj.
    #[must_use]
    pub fn field_rate(
        &self,
        targets: &[Vector3<f64>],
        i: usize,
        r: &[Vector3<f64>],
        v: &[Vector3<f64>],
    ) -> Vector3<f64> {
        let (ri, vi) = (r[i], v[i]);
        let mut a = Vector3::zeros();
        for xi in targets {
            let u = xi - ri;
            let du = -vi;
            let e = (-u.norm_squared() / self.k_d).exp();
            a += self.c * du + self.d * e * (du - (2.0 * u.dot(&du) / self.k_d) * u);
        }
        for (j, (rj, vj)) in r.iter().zip(v).enumerate() {
            if j != i {
                let w = ri - rj;
                let dw = vi - vj;
                let w2 = w.norm_squared();
                let e = (-self.pow_p(w2) / self.k_a).exp();
                // d|w|^p/dt = p |w|^{p−2} (w·ẇ)
                let dpow =
                    if self.p == 2.0 { 2.0 * w.dot(&dw) } else { self.p * w2.powf(0.5 * self.p - 1.0) * w.dot(&dw) };
                a += self.b * e * (dw - (dpow / self.k_a) * w);
            }
        }
        a
    }
}

/// eq 41 for a regular N-gon: the b that makes the targets an equilibrium
/// of the field, g(ξ, ξ) = 0. The field at a target is radial, and linear
/// in b: g = g0 + b·g1, so b = −g0·ρ̂ / g1·ρ̂.
#[must_use]
pub fn consistent_b(n: usize, rho0_m: f64, z0_m: f64, gains: &FieldGains) -> f64 {
    let xi = ring(n, rho0_m, z0_m);
    let g0 = FieldGains { b: 0.0, ..*gains }.field(&xi, 0, &xi);
    let g1 = FieldGains { b: 1.0, ..*gains }.field(&xi, 0, &xi) - g0;
    -g0.x / g1.x
}

/// Radial field at sail 0 when all sails sit on a regular ring of radius
/// ρ at the targets' angles and height [m/s].
#[must_use]
pub fn ring_radial_field(n: usize, rho0_m: f64, z0_m: f64, rho_m: f64, gains: &FieldGains) -> f64 {
    gains.field(&ring(n, rho0_m, z0_m), 0, &ring(n, rho_m, z0_m)).x
}

/// The ring radius at which the field settles for the given b: the root of
/// the radial field nearest to ρ0 with a stable (decreasing) crossing,
/// searched on (0, 10 ρ0].
#[must_use]
pub fn ring_radius_for_b(n: usize, rho0_m: f64, z0_m: f64, gains: &FieldGains) -> Option<f64> {
    let f = |rho: f64| ring_radial_field(n, rho0_m, z0_m, rho, gains);
    let steps = 4000;
    let (lo, hi) = (1e-3 * rho0_m, 10.0 * rho0_m);
    let mut best: Option<f64> = None;
    let mut prev = (lo, f(lo));
    for k in 1..=steps {
        let x = lo + (hi - lo) * k as f64 / steps as f64;
        let y = f(x);
        if prev.1 > 0.0 && y <= 0.0 {
            // Bisection on the bracket.
            let (mut a, mut b) = (prev.0, x);
            for _ in 0..80 {
                let m = 0.5 * (a + b);
                if f(m) > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            let root = 0.5 * (a + b);
            if best.is_none_or(|r| (root - rho0_m).abs() < (r - rho0_m).abs()) {
                best = Some(root);
            }
        }
        prev = (x, y);
    }
    best
}

/// Largest real part of the eigenvalues of ∂g/∂r (3N × 3N) for the sails
/// on a ring of radius ρ: negative means ṙ = g(r) is locally stable there
/// [1/s]. `None` if the eigen solver did not converge.
#[must_use]
pub fn ring_stability(n: usize, rho0_m: f64, z0_m: f64, rho_m: f64, gains: &FieldGains) -> Option<f64> {
    let xi = ring(n, rho0_m, z0_m);
    let r0 = ring(n, rho_m, z0_m);
    let dim = 3 * n;
    let mut j = DMatrix::<f64>::zeros(dim, dim);
    let h = 1e-4 * rho0_m.max(1.0);
    for col in 0..dim {
        let mut rp = r0.clone();
        let mut rm = r0.clone();
        rp[col / 3][col % 3] += h;
        rm[col / 3][col % 3] -= h;
        for i in 0..n {
            let d = (gains.field(&xi, i, &rp) - gains.field(&xi, i, &rm)) / (2.0 * h);
            for k in 0..3 {
                j[(3 * i + k, col)] = d[k];
            }
        }
    }
    let schur = nalgebra::linalg::Schur::try_new(j, f64::EPSILON, 100_000)?;
    Some(schur.complex_eigenvalues().iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max))
}

/// sat(x) = x clipped to [−1, 1]; with φ = 0, sign(x).
#[must_use]
pub fn sat_or_sign(sigma: f64, phi: f64) -> f64 {
    if phi > 0.0 {
        (sigma / phi).clamp(-1.0, 1.0)
    } else if sigma > 0.0 {
        1.0
    } else if sigma < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The tight-formation law: f_c = r̈d − f_g + f_ε sat(σ/φ), σ = ṙd − ṙ
/// (eq 51), with f_g the natural acceleration of the controller's model
/// (eqs 17/18, or eq 10 under `controller.model = "full"`).
#[derive(Debug, Clone, PartialEq)]
pub struct Tight {
    /// The controller's model of the environment.
    pub model: ControlModel,
    /// Targets ξj (a regular ring at ρ0, z0).
    pub targets: Vec<Vector3<f64>>,
    /// Field gains (b already resolved).
    pub gains: FieldGains,
    /// f_ε [m/s²], default 1e-3.
    pub f_eps: f64,
    /// Boundary layer φ [m/s]; 0 means sign().
    pub phi: f64,
}

/// Positions and velocities of at most this many sails fit on the stack.
const MAX: usize = crate::scenario::MAX_SAILS;

impl Tight {
    /// σ = ṙd − ṙ of sail i.
    #[must_use]
    pub fn sigma(&self, i: usize, states: &[SailState]) -> Vector3<f64> {
        let (r, _) = split(states);
        self.gains.field(&self.targets, i, &r[..states.len()]) - states[i].v_m_s
    }
}

fn split(states: &[SailState]) -> ([Vector3<f64>; MAX], [Vector3<f64>; MAX]) {
    let mut r = [Vector3::zeros(); MAX];
    let mut v = [Vector3::zeros(); MAX];
    for (k, s) in states.iter().enumerate().take(MAX) {
        r[k] = s.r_m;
        v[k] = s.v_m_s;
    }
    (r, v)
}

impl Controller for Tight {
    fn context(&self, t_s: f64) -> CtrlContext {
        self.model.context(t_s)
    }

    fn control(&self, ctx: &CtrlContext, i: usize, states: &[SailState]) -> Vector3<f64> {
        let n = states.len().min(MAX);
        let (r, v) = split(states);
        let (r, v) = (&r[..n], &v[..n]);
        let rd_dot = self.gains.field(&self.targets, i, r);
        let rd_ddot = self.gains.field_rate(&self.targets, i, r, v);
        let fg = self.model.natural_accel(ctx, &r[i], &v[i]);
        let sigma = rd_dot - v[i];
        let s = Vector3::new(
            sat_or_sign(sigma.x, self.phi),
            sat_or_sign(sigma.y, self.phi),
            sat_or_sign(sigma.z, self.phi),
        );
        rd_ddot - fg + self.f_eps * s
    }
}
