//! Formation metrics (pure): separations, avoidance triggers and close
//! approaches, control effort, tracking, and the trajectory hash. Used by
//! `sim` and by the real-time plant alike, so both score the same way.

use crate::model::SailState;
use crate::model::constants::G0_M_S2;
use nalgebra::Vector3;
use serde::Serialize;

/// What happened between two sails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The pair came closer than L (eq 32 switched on).
    Avoidance,
    /// The pair came closer than `run.close_approach_m`.
    CloseApproach,
}

impl EventKind {
    /// Name in events.csv.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Avoidance => "avoidance",
            Self::CloseApproach => "close_approach",
        }
    }
}

/// One logged event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Event {
    /// Time [s].
    pub t_s: f64,
    /// Kind.
    pub kind: EventKind,
    /// Lower sail index.
    pub i: usize,
    /// Higher sail index.
    pub j: usize,
    /// Their distance [m].
    pub distance_m: f64,
}

/// FNV-1a over 64-bit words: the trajectory hash. Every step contributes
/// t, then each sail's r, ṙ and control, as IEEE-754 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrajectoryHash(u64);

impl Default for TrajectoryHash {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl TrajectoryHash {
    /// Mix one word.
    pub fn word(&mut self, w: u64) {
        self.0 ^= w;
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
    }

    /// Mix one float by its bits.
    pub fn f64(&mut self, x: f64) {
        self.word(x.to_bits());
    }

    /// Mix one step.
    pub fn step(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
        self.f64(t_s);
        for (s, u) in states.iter().zip(ctrl) {
            for k in 0..3 {
                self.f64(s.r_m[k]);
            }
            for k in 0..3 {
                self.f64(s.v_m_s[k]);
            }
            for k in 0..3 {
                self.f64(u[k]);
            }
        }
    }

    /// As 16 hex digits.
    #[must_use]
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// Settings of the metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    /// Targets / reference points ξ.
    pub targets: Vec<Vector3<f64>>,
    /// z0 [m].
    pub z0_m: f64,
    /// Avoidance distance L [m] (loose law; for tight, informative).
    pub l_m: f64,
    /// Close-approach threshold [m].
    pub close_approach_m: f64,
    /// Convergence tolerance on the nearest-target error [m].
    pub converged_tol_m: f64,
    /// Sail mass [kg].
    pub sail_mass_kg: f64,
    /// Specific impulse [s].
    pub isp_s: f64,
}

/// Running formation metrics.
#[derive(Debug, Clone)]
pub struct FormationMetrics {
    cfg: MetricsConfig,
    n: usize,
    min_pair_m: f64,
    min_pair_t_s: f64,
    min_pair: (usize, usize),
    in_avoid: Vec<bool>,
    in_close: Vec<bool>,
    avoidance_triggers: u64,
    close_approaches: u64,
    dv_m_s: Vec<f64>,
    last_unconverged_t_s: Option<f64>,
    /// The smallest |r|² so far (its √ is the minimum distance: √ is
    /// monotonic and correctly rounded, so the bits are those of min |r|).
    min_asteroid_distance2_m2: f64,
    steps: u64,
    hash: TrajectoryHash,
    not_finite: Option<NotFinite>,
}

/// The first step whose state or control was not finite (NaN or ±inf):
/// the scenario's magnitudes overflowed the model or made it unstable.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct NotFinite {
    /// The step's time [s].
    pub t_s: f64,
    /// The first sail with a value that is not finite.
    pub sail: usize,
    /// `"state"` (position or velocity) or `"control"`.
    pub what: NotFiniteWhat,
}

/// Which value of a step was not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NotFiniteWhat {
    /// Position or velocity.
    State,
    /// The applied control.
    Control,
}

/// The formation figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct FormationSummary {
    /// Smallest distance between two sails [m].
    pub min_pair_distance_m: f64,
    /// When it happened [s].
    pub min_pair_distance_t_s: f64,
    /// Which pair.
    pub min_pair: [usize; 2],
    /// Why `min_pair_distance_m` is null (JSON has no ∞) and `min_pair`
    /// means nothing: one sail has no pair. Absent when there are pairs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_pair_distance_null_reason: Option<String>,
    /// Times a pair came closer than L.
    pub avoidance_triggers: u64,
    /// Times a pair came closer than `run.close_approach_m`.
    pub close_approaches: u64,
    /// ∫|f_c| dt per sail [m/s].
    pub dv_ctrl_m_s: Vec<f64>,
    /// Propellant per sail m·Δv/(Isp g0) [kg].
    pub propellant_kg: Vec<f64>,
    /// max |z − z0| at the end [m].
    pub final_altitude_error_m: f64,
    /// Mean in-plane radius at the end [m].
    pub final_radius_m: f64,
    /// In-plane radius of each sail at the end [m].
    pub final_radius_per_sail_m: Vec<f64>,
    /// Largest distance of a sail from its nearest target at the end [m].
    pub max_target_error_m: f64,
    /// When every sail was last within `converged_tol_m` of a target for
    /// good [s]; None if not converged at the end.
    pub converged_after_s: Option<f64>,
    /// Smallest distance of a sail from the asteroid's centre [m].
    pub min_asteroid_distance_m: f64,
    /// Steps observed.
    pub steps: u64,
    /// FNV-1a hash of every step (t, r, ṙ, control bits).
    pub trajectory_hash: String,
    /// The first step with a state or control that is not finite; absent
    /// when every value was finite. The commands fail (exit 1) when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_finite: Option<NotFinite>,
}

impl FormationSummary {
    /// The error text of a run whose trajectory is not finite, if it is not.
    #[must_use]
    pub fn not_finite_error(&self) -> Option<String> {
        self.not_finite.map(|nf| {
            let what = match nf.what {
                NotFiniteWhat::State => "state",
                NotFiniteWhat::Control => "control",
            };
            format!(
                "the trajectory is not finite from t = {} s on (sail {}'s {what} is NaN or infinite): the scenario's \
                 magnitudes overflow the model or make the control unstable (summary.json: not_finite)",
                nf.t_s, nf.sail
            )
        })
    }
}

fn pair_index(n: usize, i: usize, j: usize) -> usize {
    // i < j; row-major upper triangle.
    i * n - i * (i + 1) / 2 + (j - i - 1)
}

impl FormationMetrics {
    /// Metrics for `n` sails.
    #[must_use]
    pub fn new(n: usize, cfg: MetricsConfig) -> Self {
        let pairs = n * n.saturating_sub(1) / 2;
        Self {
            cfg,
            n,
            min_pair_m: f64::INFINITY,
            min_pair_t_s: 0.0,
            min_pair: (0, 0),
            in_avoid: vec![false; pairs],
            in_close: vec![false; pairs],
            avoidance_triggers: 0,
            close_approaches: 0,
            dv_m_s: vec![0.0; n],
            last_unconverged_t_s: None,
            min_asteroid_distance2_m2: f64::INFINITY,
            steps: 0,
            hash: TrajectoryHash::default(),
            not_finite: None,
        }
    }

    /// Record that the state at `t_s` is not finite (sail `sail` first),
    /// unless an earlier step already was: the run ends there.
    pub fn mark_not_finite(&mut self, t_s: f64, sail: usize) {
        self.not_finite.get_or_insert(NotFinite { t_s, sail, what: NotFiniteWhat::State });
    }

    fn target_error_m(&self, r: &Vector3<f64>) -> f64 {
        self.target_error2_m2(r).sqrt()
    }

    /// The square of [`Self::target_error_m`]: √ is monotonic and correctly
    /// rounded, so √(min d²) = min √(d²) bit for bit.
    fn target_error2_m2(&self, r: &Vector3<f64>) -> f64 {
        self.cfg.targets.iter().map(|x| (x - r).norm_squared()).fold(f64::INFINITY, f64::min)
    }

    /// Observe one step: the state at its start and the control applied
    /// over it (held for `dt_s`). New events go to `on_event`.
    pub fn observe(
        &mut self,
        t_s: f64,
        dt_s: f64,
        states: &[SailState],
        ctrl: &[Vector3<f64>],
        mut on_event: impl FnMut(&Event),
    ) {
        self.steps += 1;
        self.hash.step(t_s, states, ctrl);
        if self.not_finite.is_none() {
            let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
            let bad = states.iter().zip(ctrl).enumerate().find_map(|(i, (s, u))| {
                if !(finite(&s.r_m) && finite(&s.v_m_s)) {
                    Some((i, NotFiniteWhat::State))
                } else if !finite(u) {
                    Some((i, NotFiniteWhat::Control))
                } else {
                    None
                }
            });
            self.not_finite = bad.map(|(sail, what)| NotFinite { t_s, sail, what });
        }
        let n = self.n;
        // The largest nearest-target error², its √ taken once (as above).
        let mut worst2 = 0.0_f64;
        let far = self.min_pair_m.max(self.cfg.l_m).max(self.cfg.close_approach_m) * (1.0 + 1e-9);
        let far2 = far * far;
        for i in 0..n {
            self.dv_m_s[i] += ctrl[i].norm() * dt_s;
            let ri = states[i].r_m;
            self.min_asteroid_distance2_m2 = self.min_asteroid_distance2_m2.min(ri.norm_squared());
            worst2 = worst2.max(self.target_error2_m2(&ri));
            for j in i + 1..n {
                let d2 = (ri - states[j].r_m).norm_squared();
                if d2 > far2 {
                    // Farther than the closest pair so far and both limits: no
                    // minimum, no event, outside both (the margin keeps that
                    // exact against the rounding of far2).
                    let p = pair_index(n, i, j);
                    self.in_avoid[p] = false;
                    self.in_close[p] = false;
                    continue;
                }
                let d = d2.sqrt();
                if d < self.min_pair_m {
                    self.min_pair_m = d;
                    self.min_pair_t_s = t_s;
                    self.min_pair = (i, j);
                }
                let p = pair_index(n, i, j);
                for (flag, limit, kind) in [
                    (&mut self.in_avoid[p], self.cfg.l_m, EventKind::Avoidance),
                    (&mut self.in_close[p], self.cfg.close_approach_m, EventKind::CloseApproach),
                ] {
                    let inside = d < limit;
                    if inside && !*flag {
                        match kind {
                            EventKind::Avoidance => self.avoidance_triggers += 1,
                            EventKind::CloseApproach => self.close_approaches += 1,
                        }
                        on_event(&Event { t_s, kind, i, j, distance_m: d });
                    }
                    *flag = inside;
                }
            }
        }
        if worst2.sqrt() > self.cfg.converged_tol_m {
            self.last_unconverged_t_s = Some(t_s);
        }
    }

    /// The figures, given the final state at `t_end_s`.
    #[must_use]
    pub fn summary(&self, t_end_s: f64, dt_s: f64, final_states: &[SailState]) -> FormationSummary {
        let z0 = self.cfg.z0_m;
        let radii: Vec<f64> = final_states.iter().map(|s| s.r_m.xy().norm()).collect();
        let err = final_states.iter().map(|s| self.target_error_m(&s.r_m)).fold(0.0, f64::max);
        let converged = if err <= self.cfg.converged_tol_m {
            Some(self.last_unconverged_t_s.map_or(0.0, |t| (t + dt_s).min(t_end_s)))
        } else {
            None
        };
        let k = self.cfg.sail_mass_kg / (self.cfg.isp_s * G0_M_S2);
        FormationSummary {
            min_pair_distance_m: self.min_pair_m,
            min_pair_distance_t_s: self.min_pair_t_s,
            min_pair: [self.min_pair.0, self.min_pair.1],
            min_pair_distance_null_reason: (self.n < 2)
                .then(|| format!("{} sail: no pair of sails, so no smallest pair distance", self.n)),
            avoidance_triggers: self.avoidance_triggers,
            close_approaches: self.close_approaches,
            dv_ctrl_m_s: self.dv_m_s.clone(),
            propellant_kg: self.dv_m_s.iter().map(|dv| k * dv).collect(),
            final_altitude_error_m: final_states.iter().map(|s| (s.r_m.z - z0).abs()).fold(0.0, f64::max),
            final_radius_m: radii.iter().sum::<f64>() / radii.len().max(1) as f64,
            final_radius_per_sail_m: radii,
            max_target_error_m: err,
            converged_after_s: converged,
            min_asteroid_distance_m: self.min_asteroid_distance2_m2.sqrt(),
            steps: self.steps,
            trajectory_hash: self.hash.hex(),
            not_finite: self.not_finite,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_index_is_dense() {
        let n = 6;
        let mut seen = [false; 15];
        for i in 0..n {
            for j in i + 1..n {
                let p = pair_index(n, i, j);
                assert!(!seen[p]);
                seen[p] = true;
            }
        }
        assert!(seen.iter().all(|s| *s));
    }

    #[test]
    fn events_fire_on_entry_only_and_hash_depends_on_bits() {
        let cfg = MetricsConfig {
            targets: vec![Vector3::zeros(), Vector3::x()],
            z0_m: 0.0,
            l_m: 10.0,
            close_approach_m: 5.0,
            converged_tol_m: 1.0,
            sail_mass_kg: 1.0,
            isp_s: 1.0,
        };
        let mut m = FormationMetrics::new(2, cfg.clone());
        let u = [Vector3::new(0.0, 0.0, 1.0); 2];
        let mut events = Vec::new();
        for (k, d) in [20.0, 8.0, 7.0, 12.0, 4.0].iter().enumerate() {
            let s = [SailState::new([0.0; 3], [0.0; 3]), SailState::new([*d, 0.0, 0.0], [0.0; 3])];
            m.observe(k as f64, 1.0, &s, &u, |e| events.push(*e));
        }
        let kinds: Vec<_> = events.iter().map(|e| (e.t_s as u32, e.kind)).collect();
        assert_eq!(kinds, vec![(1, EventKind::Avoidance), (4, EventKind::Avoidance), (4, EventKind::CloseApproach)]);
        let s = m.summary(5.0, 1.0, &[SailState::default(), SailState::new([1.0, 0.0, 0.0], [0.0; 3])]);
        assert_eq!(s.avoidance_triggers, 2);
        assert_eq!(s.min_pair_distance_m, 4.0);
        assert_eq!(s.dv_ctrl_m_s, vec![5.0, 5.0]);
        let mut m2 = FormationMetrics::new(2, cfg);
        let s2 = [SailState::new([0.0; 3], [0.0; 3]), SailState::new([20.0 + 1e-12, 0.0, 0.0], [0.0; 3])];
        m2.observe(0.0, 1.0, &s2, &u, |_| {});
        let mut m3 = m2.clone();
        m3.hash = TrajectoryHash::default();
        assert_ne!(m2.summary(1.0, 1.0, &s2).trajectory_hash, m3.summary(1.0, 1.0, &s2).trajectory_hash);
    }

    #[test]
    fn skipping_far_pairs_changes_nothing() {
        // The square-root-free skip of observe() against the plain
        // definition: every pair's distance by norm(), the minimum, and an
        // event on each entry inside L and inside the close-approach limit.
        // Sails on a line one step apart cross both limits, some exactly.
        let (l, close) = (10.0, 5.0);
        let cfg = MetricsConfig {
            targets: vec![Vector3::zeros(); 4],
            z0_m: 0.0,
            l_m: l,
            close_approach_m: close,
            converged_tol_m: 1.0,
            sail_mass_kg: 1.0,
            isp_s: 1.0,
        };
        let n = 4;
        let mut m = FormationMetrics::new(n, cfg);
        let mut rng = crate::rng::Rng::new(7);
        let u = vec![Vector3::zeros(); n];
        let mut events = Vec::new();
        let mut expected = Vec::new();
        let mut inside = [[false; 2]; 6];
        let mut min = f64::INFINITY;
        for k in 0..4000 {
            let s: Vec<SailState> = (0..n)
                .map(|i| {
                    let x = if k % 7 == 0 { [10.0, 5.0, 0.0, 20.0][i] } else { rng.uniform_in(0.0, 25.0) };
                    SailState::new([x, rng.uniform_in(-1e-6, 1e-6), 0.0], [0.0; 3])
                })
                .collect();
            let t = f64::from(k);
            m.observe(t, 1.0, &s, &u, |e| events.push((e.t_s, e.kind, e.i, e.j, e.distance_m.to_bits())));
            for i in 0..n {
                for j in i + 1..n {
                    let d = (s[i].r_m - s[j].r_m).norm();
                    min = min.min(d);
                    for (q, (lim, kind)) in
                        [(l, EventKind::Avoidance), (close, EventKind::CloseApproach)].into_iter().enumerate()
                    {
                        let p = pair_index(n, i, j);
                        if d < lim && !inside[p][q] {
                            expected.push((t, kind, i, j, d.to_bits()));
                        }
                        inside[p][q] = d < lim;
                    }
                }
            }
        }
        assert!(expected.len() > 1000, "the walk crossed the limits {} times", expected.len());
        assert_eq!(events, expected);
        assert_eq!(m.min_pair_m.to_bits(), min.to_bits());
    }
}
