//! Integrators: fixed-step RK4 over the sails (deterministic, no allocation
//! per step) and an adaptive Gragg–Bulirsch–Stoer extrapolation integrator
//! (orders up to 16) for the multi-year heliocentric orbit.

use super::dynamics::SailState;

/// Classical fixed-step fourth-order Runge–Kutta over a set of sails.
///
/// All stage buffers are allocated once in [`Rk4::new`]; [`Rk4::step`]
/// performs the same operations in the same order every call, so the same
/// input gives the same bits.
#[derive(Debug, Clone)]
pub struct Rk4 {
    k1: Vec<SailState>,
    k2: Vec<SailState>,
    k3: Vec<SailState>,
    k4: Vec<SailState>,
    tmp: Vec<SailState>,
}

impl Rk4 {
    /// Buffers for `n` sails.
    #[must_use]
    pub fn new(n: usize) -> Self {
        let z = vec![SailState::default(); n];
        Self { k1: z.clone(), k2: z.clone(), k3: z.clone(), k4: z.clone(), tmp: z }
    }

    /// Number of sails the buffers hold.
    #[must_use]
    pub fn len(&self) -> usize {
        self.tmp.len()
    }

    /// Whether the buffers hold no sail.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.tmp.is_empty()
    }

    /// One step of size `dt_s` from `t_s`; `f(t, x, dxdt)` writes the
    /// derivatives. Panics if `x` has another length than the buffers.
    pub fn step<F>(&mut self, t_s: f64, dt_s: f64, x: &mut [SailState], mut f: F)
    where
        F: FnMut(f64, &[SailState], &mut [SailState]),
    {
        assert_eq!(x.len(), self.tmp.len(), "rk4: state length differs from buffers");
        let h2 = 0.5 * dt_s;
        f(t_s, x, &mut self.k1);
        axpy(&mut self.tmp, x, h2, &self.k1);
        f(t_s + h2, &self.tmp, &mut self.k2);
        axpy(&mut self.tmp, x, h2, &self.k2);
        f(t_s + h2, &self.tmp, &mut self.k3);
        axpy(&mut self.tmp, x, dt_s, &self.k3);
        f(t_s + dt_s, &self.tmp, &mut self.k4);
        let h6 = dt_s / 6.0;
        for i in 0..x.len() {
            let s = &mut x[i];
            let (a, b, c, d) = (&self.k1[i], &self.k2[i], &self.k3[i], &self.k4[i]);
            s.r_m += h6 * (a.r_m + 2.0 * b.r_m + 2.0 * c.r_m + d.r_m);
            s.v_m_s += h6 * (a.v_m_s + 2.0 * b.v_m_s + 2.0 * c.v_m_s + d.v_m_s);
        }
    }
}

fn axpy(out: &mut [SailState], x: &[SailState], h: f64, k: &[SailState]) {
    for ((o, s), d) in out.iter_mut().zip(x).zip(k) {
        o.r_m = s.r_m + h * d.r_m;
        o.v_m_s = s.v_m_s + h * d.v_m_s;
    }
}

/// Tolerances and limits of the extrapolation integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GbsConfig<const N: usize> {
    /// Relative tolerance per component.
    pub rtol: f64,
    /// Absolute tolerance per component (in the component's unit).
    pub atol: [f64; N],
    /// Largest step [s].
    pub h_max_s: f64,
    /// Smallest step before giving up [s].
    pub h_min_s: f64,
}

/// Counters of an adaptive integration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GbsStats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub evals: u64,
}

/// Failure of the adaptive integrator.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GbsError {
    /// The step fell below the smallest allowed one.
    #[error("step size {h_s:e} s at t = {t_s} s is below the minimum: the problem is too stiff or not finite")]
    StepTooSmall {
        /// Time of the failure [s].
        t_s: f64,
        /// The step that was too small [s].
        h_s: f64,
    },
}

/// Step-number sequence of the extrapolation tableau (Deuflhard's).
const SEQ: [usize; 8] = [2, 4, 6, 8, 10, 12, 14, 16];

/// The Gragg–Bulirsch–Stoer integrator for a state of N components.
#[derive(Debug, Clone)]
pub struct Gbs<const N: usize> {
    /// Tolerances.
    pub cfg: GbsConfig<N>,
    /// The step size to try next [s].
    pub h_s: f64,
    /// Counters.
    pub stats: GbsStats,
    table: [[f64; N]; 8],
}

impl<const N: usize> Gbs<N> {
    /// A new integrator that tries `h0_s` first.
    #[must_use]
    pub fn new(cfg: GbsConfig<N>, h0_s: f64) -> Self {
        Self { cfg, h_s: h0_s, stats: GbsStats::default(), table: [[0.0; N]; 8] }
    }

    /// Integrate `x` from `t0_s` to `t1_s` (t1 > t0), adapting the step;
    /// `f(t, x)` returns dx/dt.
    ///
    /// # Errors
    /// [`GbsError::StepTooSmall`] when the step collapses (non-finite rhs).
    pub fn integrate<F>(&mut self, mut f: F, t0_s: f64, x: &mut [f64; N], t1_s: f64) -> Result<(), GbsError>
    where
        F: FnMut(f64, &[f64; N]) -> [f64; N],
    {
        let mut t = t0_s;
        while t < t1_s {
            let last = t + self.h_s >= t1_s;
            let h = if last { t1_s - t } else { self.h_s.min(self.cfg.h_max_s) };
            let dx0 = f(t, x);
            self.stats.evals += 1;
            let (accepted, fac) = self.try_step(&mut f, t, x, &dx0, h);
            if accepted {
                t = if last { t1_s } else { t + h };
                self.stats.accepted += 1;
                // Do not let the last, clipped step shrink the next guess.
                if !last || fac > 1.0 {
                    self.h_s = (h * fac).min(self.cfg.h_max_s);
                }
            } else {
                self.stats.rejected += 1;
                self.h_s = h * fac;
                if self.h_s < self.cfg.h_min_s || !self.h_s.is_finite() {
                    return Err(GbsError::StepTooSmall { t_s: t, h_s: self.h_s });
                }
            }
        }
        Ok(())
    }

    /// One extrapolated step; returns (accepted, step factor).
    fn try_step<F>(&mut self, f: &mut F, t: f64, x: &mut [f64; N], dx0: &[f64; N], h: f64) -> (bool, f64)
    where
        F: FnMut(f64, &[f64; N]) -> [f64; N],
    {
        for j in 0..SEQ.len() {
            let n = SEQ[j];
            self.table[j] = self.midpoint(f, t, x, dx0, h, n);
            // Aitken–Neville extrapolation in h².
            for k in (0..j).rev() {
                let ratio = (n as f64 / SEQ[k] as f64).powi(2) - 1.0;
                for i in 0..N {
                    self.table[k][i] = self.table[k + 1][i] + (self.table[k + 1][i] - self.table[k][i]) / ratio;
                }
            }
            if j == 0 {
                continue;
            }
            // table[0] is the best estimate, table[1] the one before.
            let mut acc = 0.0;
            for i in 0..N {
                let sc = self.cfg.atol[i] + self.cfg.rtol * x[i].abs().max(self.table[0][i].abs());
                let d = (self.table[0][i] - self.table[1][i]) / sc;
                acc += d * d;
            }
            let err = (acc / N as f64).sqrt();
            let expo = 1.0 / (2 * j + 1) as f64;
            let fac = if err == 0.0 { 4.0 } else { (0.94 * (0.65 / err).powf(expo)).clamp(0.2, 4.0) };
            if err <= 1.0 && err.is_finite() {
                *x = self.table[0];
                // Converging early means the step can grow.
                let grow = if j < 4 {
                    fac.clamp(1.5, 4.0)
                } else if j >= 6 {
                    fac.min(1.0)
                } else {
                    fac
                };
                return (true, grow);
            }
            if j == SEQ.len() - 1 {
                return (false, if err.is_finite() { fac.min(0.7) } else { 0.2 });
            }
        }
        (false, 0.5)
    }

    /// Gragg's modified midpoint rule with `n` substeps and smoothing.
    fn midpoint<F>(&mut self, f: &mut F, t: f64, x: &[f64; N], dx0: &[f64; N], h_big: f64, n: usize) -> [f64; N]
    where
        F: FnMut(f64, &[f64; N]) -> [f64; N],
    {
        let h = h_big / n as f64;
        let mut zm = *x;
        let mut z = [0.0; N];
        for i in 0..N {
            z[i] = x[i] + h * dx0[i];
        }
        for m in 1..n {
            let d = f(t + m as f64 * h, &z);
            self.stats.evals += 1;
            for i in 0..N {
                let next = zm[i] + 2.0 * h * d[i];
                zm[i] = z[i];
                z[i] = next;
            }
        }
        let d = f(t + h_big, &z);
        self.stats.evals += 1;
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = 0.5 * (z[i] + zm[i] + h * d[i]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn val_rk4_harmonic_oscillator_fourth_order() {
        // ẍ = −x; error after one period scales as dt⁴.
        let run = |dt: f64| {
            let mut rk = Rk4::new(1);
            let mut x = [SailState::new([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])];
            let n = (std::f64::consts::TAU / dt).round() as usize;
            let mut t = 0.0;
            for _ in 0..n {
                rk.step(t, dt, &mut x, |_, s, d| {
                    d[0].r_m = s[0].v_m_s;
                    d[0].v_m_s = -s[0].r_m;
                });
                t += dt;
            }
            (x[0].r_m - Vector3::new(t.cos(), 0.0, 0.0)).norm() + (x[0].v_m_s - Vector3::new(-t.sin(), 0.0, 0.0)).norm()
        };
        let e1 = run(std::f64::consts::TAU / 100.0);
        let e2 = run(std::f64::consts::TAU / 200.0);
        let order = (e1 / e2).log2();
        assert!((order - 4.0).abs() < 0.1, "order {order}");
    }

    #[test]
    fn val_gbs_exponential_and_oscillator() {
        let cfg = GbsConfig { rtol: 1e-13, atol: [1e-15; 2], h_max_s: 10.0, h_min_s: 1e-12 };
        let mut g = Gbs::new(cfg, 0.1);
        let mut x = [1.0, 0.0];
        g.integrate(|_, s| [s[1], -s[0]], 0.0, &mut x, 20.0).unwrap();
        assert!((x[0] - 20f64.cos()).abs() < 1e-11, "{}", x[0]);
        assert!((x[1] + 20f64.sin()).abs() < 1e-11);
        assert!(g.stats.rejected < g.stats.accepted);
    }

    #[test]
    fn gbs_reports_non_finite_rhs() {
        let cfg = GbsConfig { rtol: 1e-10, atol: [1e-12; 1], h_max_s: 1.0, h_min_s: 1e-6 };
        let mut g = Gbs::new(cfg, 0.5);
        let mut x = [1.0];
        let r = g.integrate(|_, _| [f64::NAN], 0.0, &mut x, 1.0);
        assert!(matches!(r, Err(GbsError::StepTooSmall { .. })));
    }
}
