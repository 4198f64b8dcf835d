//! Injection (pure): sensor noise, actuator errors, the unknown
//! perturbation f_p of eq 5, and the sails' timing faults, all drawn from
//! counter-based seeded streams.
//!
//! Every draw is a function of (scenario seed, what, sail, tick) alone —
//! never of the order in which processes ask — so the plant, each sail
//! process and the in-process simulation compute the same injected
//! sequence, and a run can be replayed bit for bit. The one stateful
//! injector, the random walk of f_p, advances once per tick in tick order.
//!
//! Semantics (docs in config/README.md):
//! - noise models each sail's navigation sensor: the state of sail j that
//!   every controller is sent is r_j + bias + σ_j·N(0,1) per component,
//!   then rounded to the quantization step;
//! - a dropout means the state of tick k is not delivered to sail i: it
//!   computes nothing and answers nothing for that tick, and the plant
//!   applies its on-late policy;
//! - the actuator applies u·(1 + ε) + a per component (ε ~ N(0, scale_sigma),
//!   a ~ N(0, additive_sigma)), then scales the vector down to the
//!   saturation magnitude;
//! - f_p is added to the plant's acceleration (eq 5), held over each step.
//!
//! [`network`] holds the faults of the cross-host link (`[network]`), which
//! the relay between two hosts applies to each message it carries.

pub mod network;

use crate::model::SailState;
use crate::rng::Rng;
use crate::scenario::{
    ActuatorSection, DelayKind, FaultsSection, NoiseSection, PerturbationKind, PerturbationSection, Scenario,
};
use nalgebra::Vector3;

/// What a sail does with the state of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SailFault {
    /// It answers, after this extra delay [ns] (0: none).
    Answer {
        /// Extra compute delay [ns].
        delay_ns: u64,
    },
    /// The state is not delivered to it (`[noise] dropout`).
    Dropout,
    /// It computes, but its reply is not sent.
    DropReply,
    /// It is frozen: no answer.
    Freeze,
    /// Its process exits before answering (status [`CRASH_EXIT_CODE`]).
    Crash,
}

/// Exit status of a sail process that crashes on purpose.
pub const CRASH_EXIT_CODE: u8 = 5;

impl SailFault {
    /// Whether the plant gets no control from the sail for this tick.
    #[must_use]
    pub fn silent(self) -> bool {
        !matches!(self, Self::Answer { .. })
    }

    /// The word of faults.csv.
    #[must_use]
    pub fn kind(self) -> &'static str {
        match self {
            Self::Answer { delay_ns: 0 } => "none",
            Self::Answer { .. } => "delay",
            Self::Dropout => "dropout",
            Self::DropReply => "drop_reply",
            Self::Freeze => "freeze",
            Self::Crash => "crash",
        }
    }
}

// Stream tags: one per kind of draw.
const T_NOISE: u64 = 1;
const T_DROPOUT: u64 = 2;
const T_ACT: u64 = 3;
const T_WALK: u64 = 4;
const T_DELAY: u64 = 5;
const T_DROP: u64 = 6;
const T_JITTER: u64 = 7;

/// The generator of draw `tag` for sail `sail` at tick `k`.
fn stream(seed: u64, tag: u64, sail: usize, k: u64) -> Rng {
    let key = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((sail as u64) << 48) ^ (tag << 56);
    Rng::stream(seed, key)
}

fn quantize(x: f64, q: f64) -> f64 {
    if q > 0.0 { (x / q).round() * q } else { x }
}

/// The injectors of one scenario.
#[derive(Debug, Clone)]
pub struct Injector {
    noise: NoiseSection,
    actuator: ActuatorSection,
    perturbation: PerturbationSection,
    faults: FaultsSection,
    n: usize,
    dt_s: f64,
    noisy: bool,
    walk: Vec<Vector3<f64>>,
    walk_k: u64,
}

impl Injector {
    /// The injectors of `s`.
    #[must_use]
    pub fn new(s: &Scenario) -> Self {
        let n = s.sail.count;
        Self {
            noise: s.noise.clone(),
            actuator: s.actuator.clone(),
            perturbation: s.perturbation.clone(),
            faults: s.faults.clone(),
            n,
            dt_s: s.dynamics.dt_s,
            noisy: s.noise.is_active(n),
            walk: vec![Vector3::zeros(); n],
            walk_k: 0,
        }
    }

    /// Whether the sensed state differs from the true one.
    #[must_use]
    pub fn has_noise(&self) -> bool {
        self.noisy
    }

    /// The state every controller is sent at tick k: the true states with
    /// each sail's sensor noise (noise model above).
    pub fn sense(&self, k: u64, truth: &[SailState], out: &mut [SailState]) {
        let nz = &self.noise;
        for (j, (t, o)) in truth.iter().zip(out.iter_mut()).enumerate() {
            let (sp, sv) = (nz.position_sigma_of(j), nz.velocity_sigma_of(j));
            let mut g = stream(nz.seed, T_NOISE, j, k);
            let mut r = t.r_m + Vector3::from(nz.position_bias_m);
            let mut v = t.v_m_s + Vector3::from(nz.velocity_bias_m_s);
            for c in 0..3 {
                // Always six draws, so σ = 0 for one sail shifts nothing.
                let (a, b) = (g.normal(), g.normal());
                r[c] = quantize(r[c] + sp * a, nz.position_quantum_m);
                v[c] = quantize(v[c] + sv * b, nz.velocity_quantum_m_s);
            }
            *o = SailState { r_m: r, v_m_s: v };
        }
    }

    /// Whether any fault a sail process applies to itself can touch sail i:
    /// a crash, a freeze, a dropout, a dropped or delayed reply, a lost
    /// notification. When false, [`Injector::sail_fault`] is an answer
    /// without delay on every tick, and [`Injector::crash_due`] and
    /// [`Injector::loses_notify`] are false.
    #[must_use]
    pub fn acts_on_sail(&self, i: usize) -> bool {
        self.faults.touches_sail(i) || self.noise.dropout_of(i) > 0.0
    }

    /// What sail i does with tick k's state (crash, freeze, dropout, a
    /// dropped reply, or an answer with a delay, in that precedence).
    #[must_use]
    pub fn sail_fault(&self, k: u64, i: usize) -> SailFault {
        let f = &self.faults;
        if f.crashes(i) && k == f.crash_at_tick {
            return SailFault::Crash;
        }
        if f.freezes(i) && k >= f.freeze_at_tick && k - f.freeze_at_tick < f.freeze_ticks {
            return SailFault::Freeze;
        }
        let p = self.noise.dropout_of(i);
        if p > 0.0 && stream(self.noise.seed, T_DROPOUT, i, k).uniform() < p {
            return SailFault::Dropout;
        }
        if f.drops(i) && stream(f.seed, T_DROP, i, k).uniform() < f.drop_probability {
            return SailFault::DropReply;
        }
        if !f.delays(i) {
            return SailFault::Answer { delay_ns: 0 };
        }
        let mut g = stream(f.seed, T_DELAY, i, k);
        let us = match f.delay {
            DelayKind::None => 0.0,
            DelayKind::Fixed => f.delay_us,
            DelayKind::Uniform => g.uniform_in(f.delay_us, f.delay_max_us),
            DelayKind::Lognormal => {
                (f.delay_us * (f.delay_log_sigma * g.normal()).exp()).min(crate::scenario::MAX_DELAY_US)
            }
        };
        SailFault::Answer { delay_ns: (us * 1e3).round().max(0.0) as u64 }
    }

    /// Whether sail i, seeing tick k, is past its injected crash (a sail
    /// may never see the crash tick itself: nobody waits for it then).
    #[must_use]
    pub fn crash_due(&self, k: u64, i: usize) -> bool {
        self.faults.crashes(i) && k >= self.faults.crash_at_tick
    }

    /// Whether sail i sends its controls without notifying the plant.
    #[must_use]
    pub fn loses_notify(&self, i: usize) -> bool {
        self.faults.loses_notify(i)
    }

    /// Whether the plant's clock jitters.
    #[must_use]
    pub fn has_clock_jitter(&self) -> bool {
        self.faults.clock_jitter_us > 0.0
    }

    /// The plant's clock jitter at tick k [ns]: uniform in [0, jitter].
    #[must_use]
    pub fn clock_jitter_ns(&self, k: u64) -> u64 {
        let j = self.faults.clock_jitter_us;
        if j > 0.0 { (stream(self.faults.seed, T_JITTER, 0, k).uniform() * j * 1e3) as u64 } else { 0 }
    }

    /// The acceleration the actuator of sail i produces at tick k for the
    /// command `u`, and whether it saturated.
    #[must_use]
    pub fn actuate(&self, k: u64, i: usize, u: Vector3<f64>) -> (Vector3<f64>, bool) {
        let a = &self.actuator;
        let mut out = u;
        if a.scale_sigma > 0.0 || a.additive_sigma_m_s2 > 0.0 {
            let mut g = stream(a.seed, T_ACT, i, k);
            for c in 0..3 {
                let (e, d) = (g.normal(), g.normal());
                out[c] = u[c] * (1.0 + a.scale_sigma * e) + a.additive_sigma_m_s2 * d;
            }
        }
        match a.max_accel_m_s2 {
            Some(m) if out.norm() > m => (out * (m / out.norm()), true),
            _ => (out, false),
        }
    }

    /// Whether f_p is nonzero.
    #[must_use]
    pub fn has_f_p(&self) -> bool {
        self.perturbation.has_f_p()
    }

    /// f_p of eq 5 for each sail over step k (t = k·dt), into `out`. The
    /// random walk advances here: call once per tick, in tick order.
    pub fn f_p(&mut self, k: u64, out: &mut [Vector3<f64>]) {
        let p = &self.perturbation;
        let t = k as f64 * self.dt_s;
        let dir = Vector3::from(p.direction);
        let unit = if dir.norm() > 0.0 { dir / dir.norm() } else { dir };
        match p.kind {
            _ if !p.has_f_p() => out.iter_mut().for_each(|o| *o = Vector3::zeros()),
            PerturbationKind::None => out.iter_mut().for_each(|o| *o = Vector3::zeros()),
            PerturbationKind::Constant => out.iter_mut().for_each(|o| *o = p.f_pm_m_s2 * unit),
            PerturbationKind::Sinusoid => {
                let s = (std::f64::consts::TAU * t / p.period_s).sin();
                out.iter_mut().for_each(|o| *o = p.f_pm_m_s2 * s * unit);
            }
            PerturbationKind::RandomWalk => {
                // Steps k = walk_k .. k (normally one): w ← clip(w + σ√dt·N).
                while self.walk_k <= k {
                    let step = p.walk_sigma_m_s2 * self.dt_s.sqrt();
                    for (i, w) in self.walk.iter_mut().enumerate() {
                        let mut g = stream(p.seed, T_WALK, i, self.walk_k);
                        let d = Vector3::new(g.normal(), g.normal(), g.normal());
                        *w += step * d;
                        let m = w.norm();
                        if m > p.f_pm_m_s2 {
                            *w *= p.f_pm_m_s2 / m;
                        }
                    }
                    self.walk_k += 1;
                }
                out.copy_from_slice(&self.walk[..out.len()]);
            }
        }
    }

    /// Number of sails.
    #[must_use]
    pub fn sails(&self) -> usize {
        self.n
    }
}

#[cfg(test)]
mod tests;
