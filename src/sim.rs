//! The in-process simulation (pure): the plant and the controllers by
//! direct calls in simulated time. Deterministic: the same scenario gives
//! the same bits. The real-time loop reuses [`Setup`] and [`Plant`].

use crate::control::tight::{FieldGains, consistent_b};
use crate::control::{ControlModel, Controller, FormationController, Loose, Tight};
use crate::design::DisplacedOrbit;
use crate::inject::Injector;
use crate::metrics::{FormationSummary, MetricsConfig};
use crate::model::constants::{AU_M, MU_SUN_M3_S2};
use crate::model::{Asteroid, Dynamics, Elements, Geometry, KeplerOrbit, Rk4, Sail, SailState};
use crate::rng::Rng;
use crate::scenario::{
    AvoidGain, ControlMode, ControllerKind, InitialOffsets, InitialVelocity, OnLate, RandomShape, Scenario,
};
use crate::tick::{Counts, Tick, TickSink};
use nalgebra::Vector3;

/// Everything a run needs, built from a validated scenario.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The plant's equations of motion.
    pub dynamics: Dynamics,
    /// The formation law (with the controller's model).
    pub controller: FormationController,
    /// Reference points / targets ξ.
    pub targets: Vec<Vector3<f64>>,
    /// Initial states.
    pub initial: Vec<SailState>,
    /// Step [s].
    pub dt_s: f64,
    /// Number of steps: [`Scenario::run_ticks`], the run length of every command.
    pub n_steps: u64,
    /// Output every this many steps.
    pub output_every_steps: u64,
    /// Continuous or sampled control.
    pub mode: ControlMode,
    /// Metrics settings.
    pub metrics: MetricsConfig,
    /// The avoidance gain b actually used (tight; eq 41 solved if asked).
    pub tight_b: Option<f64>,
    /// Noise, actuator, perturbation and fault injectors.
    pub injector: Injector,
    /// What a sail that sends no control for a tick gets.
    pub on_late: OnLate,
}

/// The asteroid described by a scenario.
#[must_use]
pub fn asteroid(s: &Scenario) -> Asteroid {
    let m = &s.mission;
    Asteroid {
        elements: Elements {
            a_m: m.a_au * AU_M,
            e: m.e,
            i_rad: m.i_deg.to_radians(),
            argp_rad: m.argp_deg.to_radians(),
            raan_rad: m.raan_deg.to_radians(),
        },
        mass_kg: m.mass_kg,
    }
}

/// The sail described by a scenario.
#[must_use]
pub fn sail(s: &Scenario) -> Sail {
    Sail { mass_kg: s.sail.mass_kg, side_m: s.sail.side_m, gamma_rad: s.sail.gamma_deg.to_radians() }
}

/// Initial states: reference points plus offsets, with the chosen velocity.
#[must_use]
pub fn initial_states(s: &Scenario, targets: &[Vector3<f64>], omega3: f64) -> Vec<SailState> {
    let n = targets.len();
    let offsets: Vec<[f64; 3]> = match &s.initial.offsets {
        InitialOffsets::Given(v) => v.clone(),
        InitialOffsets::Random { radius_m, seed, shape } => {
            let mut rng = Rng::new(*seed);
            (0..n)
                .map(|_| match shape {
                    RandomShape::Disc => rng.in_disc(*radius_m),
                    RandomShape::Ball => rng.in_ball(*radius_m),
                })
                .collect()
        }
    };
    targets
        .iter()
        .zip(&offsets)
        .map(|(xi, o)| {
            let off = Vector3::from(*o);
            let phi = xi.y.atan2(xi.x);
            let radial = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let v = match s.initial.velocity {
                InitialVelocity::Zero => Vector3::zeros(),
                // MODEL.md §6: tangential −2ω3·δρ removes the secular drift.
                InitialVelocity::DriftFree => {
                    -2.0 * omega3 * off.dot(&radial) * Vector3::new(-phi.sin(), phi.cos(), 0.0)
                }
            };
            SailState { r_m: xi + off, v_m_s: v }
        })
        .collect()
}

impl Setup {
    /// Build everything from a validated scenario.
    #[must_use]
    pub fn from_scenario(s: &Scenario) -> Self {
        let ast = asteroid(s);
        let sail = sail(s);
        let mu_a = ast.mu_m3_s2();
        let orbit = KeplerOrbit::from_true_anomaly(ast.elements, MU_SUN_M3_S2, s.mission.f0_deg.to_radians());
        let disp = DisplacedOrbit { rho0_m: s.orbit.rho0_m, z0_m: s.orbit.z0_m, mu_a_m3_s2: mu_a };
        let omega3 = disp.omega3_rad_s();
        // The plant's truth differs from the controllers' model by the
        // [perturbation] errors; the frame rate ω3 is the design's.
        let p = &s.perturbation;
        let dynamics = Dynamics {
            kind: s.dynamics.model,
            geometry: Geometry::new(orbit, sail.gamma_rad, omega3),
            mu_a_m3_s2: mu_a * (1.0 + p.mass_error),
            beta: sail.beta() * p.srp_efficiency * (1.0 + p.beta_error),
        };
        let model = ControlModel::new(mu_a, omega3, sail.beta(), sail.gamma_rad, orbit).with_kind(s.controller.model);
        let n = s.sail.count;
        let targets = crate::design::ring_points(n, s.orbit.rho0_m, s.orbit.z0_m);
        let mut tight_b = None;
        let controller = match s.controller.kind {
            ControllerKind::Loose => {
                let l = &s.controller.loose;
                FormationController::Loose(Loose {
                    model,
                    z0_m: s.orbit.z0_m,
                    lambda_z: l.lambda_z,
                    w: l.w,
                    l_m: l.l_m,
                    rule: l.rule,
                })
            }
            ControllerKind::Tight => {
                let t = &s.controller.tight;
                let mut gains = FieldGains { c: t.c, d: t.d, b: 0.0, k_a: t.k_a, k_d: t.k_d, p: t.p };
                gains.b = match t.b {
                    AvoidGain::Value(b) => b,
                    AvoidGain::Consistent => consistent_b(n, s.orbit.rho0_m, s.orbit.z0_m, &gains),
                };
                tight_b = Some(gains.b);
                FormationController::Tight(Tight { model, targets: targets.clone(), gains, f_eps: t.f_eps, phi: t.phi })
            }
        };
        let dt_s = s.dynamics.dt_s;
        let initial = initial_states(s, &targets, omega3);
        let metrics = MetricsConfig {
            targets: targets.clone(),
            z0_m: s.orbit.z0_m,
            l_m: s.controller.loose.l_m,
            close_approach_m: s.run.close_approach_m,
            converged_tol_m: s.run.converged_tol_m,
            sail_mass_kg: s.sail.mass_kg,
            isp_s: s.run.isp_s,
        };
        Self {
            dynamics,
            controller,
            targets,
            initial,
            dt_s,
            n_steps: s.run_ticks(),
            output_every_steps: (s.run.output_every_s / dt_s).round().max(1.0) as u64,
            mode: s.controller.control,
            metrics,
            tight_b,
            injector: Injector::new(s),
            on_late: s.run_loop.on_late,
        }
    }
}

/// The sails' motion, one step at a time. Time is `k·dt`, never a running
/// sum, so every mode computes the same instants.
#[derive(Debug, Clone)]
pub struct Plant {
    /// Equations of motion.
    pub dynamics: Dynamics,
    rk: Rk4,
    x: Vec<SailState>,
    buf: Vec<Vector3<f64>>,
    k: u64,
    dt_s: f64,
    cache: crate::model::dynamics::EnvCache,
    /// f_p of eq 5 over the next step (None: zero).
    f_p: Option<Vec<Vector3<f64>>>,
    sum: Vec<Vector3<f64>>,
}

impl Plant {
    /// A plant at step 0 with the given states.
    #[must_use]
    pub fn new(dynamics: Dynamics, initial: &[SailState], dt_s: f64) -> Self {
        let n = initial.len();
        Self {
            dynamics,
            rk: Rk4::new(n),
            x: initial.to_vec(),
            buf: vec![Vector3::zeros(); n],
            k: 0,
            dt_s,
            cache: crate::model::dynamics::EnvCache::default(),
            f_p: None,
            sum: vec![Vector3::zeros(); n],
        }
    }

    /// The unknown perturbation f_p of eq 5 for the next step, per sail
    /// (added to the control, held over the step).
    pub fn set_perturbation(&mut self, f_p: &[Vector3<f64>]) {
        match &mut self.f_p {
            Some(v) => v.copy_from_slice(f_p),
            None => self.f_p = Some(f_p.to_vec()),
        }
    }

    /// Current time k·dt [s].
    #[must_use]
    pub fn t_s(&self) -> f64 {
        self.k as f64 * self.dt_s
    }

    /// Steps taken.
    #[must_use]
    pub fn step_index(&self) -> u64 {
        self.k
    }

    /// Current states.
    #[must_use]
    pub fn states(&self) -> &[SailState] {
        &self.x
    }

    /// Compute the environment the next step needs now (a plant waiting
    /// for its controls has the time; the step then solves no Kepler
    /// equation). The step's bits do not change.
    pub fn prefetch_env(&mut self) {
        self.cache.prefetch(&self.dynamics, self.t_s(), self.dt_s);
    }

    /// One step with the controls held over it (zero-order hold).
    pub fn step_held(&mut self, ctrl: &[Vector3<f64>]) {
        let t = self.t_s();
        let d = &self.dynamics;
        let cache = &mut self.cache;
        let u: &[Vector3<f64>] = match &self.f_p {
            Some(fp) => {
                for ((s, c), p) in self.sum.iter_mut().zip(ctrl).zip(fp) {
                    *s = c + p;
                }
                &self.sum
            }
            None => ctrl,
        };
        self.rk.step(t, self.dt_s, &mut self.x, |tt, s, out| d.derivs_env(cache.get(d, tt), s, u, out));
        self.k += 1;
    }

    /// One step with the law evaluated at every RK4 stage (continuous).
    pub fn step_continuous<C: Controller + ?Sized>(&mut self, controller: &C) {
        let t = self.t_s();
        let d = &self.dynamics;
        let buf = &mut self.buf;
        let cache = &mut self.cache;
        let fp = &self.f_p;
        self.rk.step(t, self.dt_s, &mut self.x, |tt, s, out| {
            controller.control_all(tt, s, buf);
            if let Some(fp) = fp {
                buf.iter_mut().zip(fp).for_each(|(b, p)| *b += p);
            }
            d.derivs_env(cache.get(d, tt), s, buf, out);
        });
        self.k += 1;
    }
}

/// What a simulation reports while it runs: a tick's records
/// ([`TickSink`]) and progress.
pub trait SimObserver: TickSink {
    /// Progress: steps done of total.
    fn progress(&mut self, _done: u64, _total: u64) {}
    /// Asked right after each [`progress`](Self::progress) report: true
    /// ends the run there (Monte Carlo's case timeout). The summary is then
    /// of the steps done, and the caller that asked throws it away.
    fn stop(&mut self) -> bool {
        false
    }
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct Quiet;
impl TickSink for Quiet {}
impl SimObserver for Quiet {}

/// One tick of the sampled loop with injection, shared by `sim` and the
/// plant: from the controls each sail sent (None: nothing came) to the
/// accelerations applied, through the on-late policy and the actuator.
/// `last` keeps each sail's last accepted command.
#[derive(Debug, Clone)]
pub struct Apply {
    /// Last accepted command per sail.
    pub last: Vec<Vector3<f64>>,
    /// Saturations per sail.
    pub saturated: Vec<u64>,
}

impl Apply {
    /// For n sails.
    #[must_use]
    pub fn new(n: usize) -> Self {
        Self { last: vec![Vector3::zeros(); n], saturated: vec![0; n] }
    }

    /// The command of sail i given what it sent (`Some`) or not.
    pub fn command(&mut self, i: usize, sent: Option<Vector3<f64>>, on_late: OnLate) -> Vector3<f64> {
        match sent {
            Some(u) => {
                self.last[i] = u;
                u
            }
            None => match on_late {
                OnLate::HoldLast => self.last[i],
                OnLate::Zero => Vector3::zeros(),
            },
        }
    }

    /// The acceleration applied for command `u` of sail i at tick k
    /// (`saturated` is true when the actuator limited it).
    pub fn actuate(&mut self, inj: &Injector, k: u64, i: usize, u: Vector3<f64>) -> (Vector3<f64>, bool) {
        let (a, sat) = inj.actuate(k, i, u);
        if sat {
            self.saturated[i] += 1;
        }
        (a, sat)
    }
}

/// Run the whole simulation: [`Tick`]'s rules with the controllers called
/// directly (every control arrives; injected faults still silence sails).
pub fn run<O: SimObserver>(setup: &Setup, obs: &mut O) -> FormationSummary {
    let n = setup.initial.len();
    let mut tick = Tick::new(setup, Vec::new());
    let mut counts = Counts::new(n);
    let mut cmd = vec![Vector3::zeros(); n];
    let mut arrived = vec![None; n];
    let progress_every = (setup.n_steps / 200).max(1);
    for k in 0..setup.n_steps {
        if tick.state_not_finite(obs) {
            break;
        }
        match setup.mode {
            ControlMode::Sampled => {
                // What the controllers see, what they send, what is applied.
                let t = tick.t_s();
                let seen = tick.begin(&mut counts, obs);
                setup.controller.control_all(t, seen, &mut cmd);
                for (a, u) in arrived.iter_mut().zip(&cmd) {
                    *a = Some(*u);
                }
                let _ = tick.settle(&arrived, &mut counts, obs);
                tick.advance(&mut counts, obs);
            }
            ControlMode::Continuous => tick.advance_continuous(&setup.controller, &mut counts, obs),
        }
        if k % progress_every == 0 {
            obs.progress(k, setup.n_steps);
            if obs.stop() {
                break;
            }
        }
    }
    // The last row: the commands at the final (sensed) state, not applied;
    // every controller answers it.
    let t = tick.t_s();
    let sampled = setup.mode == ControlMode::Sampled;
    let seen = tick.final_states(sampled);
    setup.controller.control_all(t, seen, &mut cmd);
    tick.final_row(&cmd, &vec![true; n], sampled, obs);
    obs.progress(setup.n_steps, setup.n_steps);
    tick.summary()
}
