//! Scenarios: TOML files → raw table → validated [`Scenario`] (pure: the
//! caller reads the file and passes its text).
//!
//! Every key, its unit, default and range is declared once in
//! [`schema::SCHEMA`]; validation reports every problem at once with its
//! key path, value and allowed range. The validated type has no `Default`
//! and no setters.

pub mod schema;
mod validate;

pub use validate::{Problem, ScenarioError, parse, parse_with_overrides};

/// The paper's loose example (§5.4), embedded in the binary: the default
/// scenario when no file is given.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../config/loose.toml");
/// Name of the embedded default scenario.
pub const DEFAULT_SCENARIO_NAME: &str = "loose (embedded)";

/// Maximum number of sails (fixed-size arrays in messages).
pub const MAX_SAILS: usize = 32;

/// The most ticks a run may have (`run.duration_s / dynamics.dt_s`, and so
/// `loop.ticks` too): 10^9, 11.6 days at 1 kHz, 4.6 h of a 6-sail `sim`.
pub const MAX_TICKS: u64 = 1_000_000_000;

/// The longest injected delay [µs]: 10 s (a sail's compute delay
/// `faults.delay_us`, `delay_max_us`, the link's `network.delay_us`,
/// `delay_max_us`, and every lognormal draw of either, clipped to it).
pub const MAX_DELAY_US: f64 = 1e7;

/// The longest wall time of a realtime run, ticks / `loop.rate_hz`: 30 days.
pub const MAX_REALTIME_S: f64 = 30.0 * 86_400.0;

/// The most trajectory rows a run may write (one per sail per output
/// instant, the instant t = 0 included): every command that plots keeps
/// them in memory (about 80 bytes each) and trajectory.csv holds them.
pub const MAX_TRAJECTORY_ROWS: u64 = 2_000_000;

/// `[dynamics] model`.
pub use crate::model::ModelKind;

/// `[controller] kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Section 5: z-only thrust modulation (eqs 29, 32, 33).
    Loose,
    /// Section 6: equilibrium shaping + sliding mode (eqs 35–51).
    Tight,
}

/// `[controller] control`: where the law is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// At every RK4 stage (the paper's continuous closed loop).
    Continuous,
    /// Once per step from the state at its start, held (zero-order hold).
    Sampled,
}

/// `[controller.loose] rule`: which sail of a close pair is lifted (eq 32).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AvoidRule {
    /// The higher index j of the pair i < j.
    Index,
    /// The sail that is currently higher (larger z; ties: higher index).
    Upper,
}

/// `[controller.tight] b`: a number, or solve eq 41.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AvoidGain {
    /// The given b [1/s].
    Value(f64),
    /// The b that makes the regular ring of targets an equilibrium (eq 41).
    Consistent,
}

/// `[initial] velocity`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialVelocity {
    /// Zero velocity in oxyz (the literal reading).
    Zero,
    /// Tangential −2ω3·δρ that removes the secular drift (MODEL.md §6).
    DriftFree,
}

/// `[initial] random_shape`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RandomShape {
    /// Uniform in a disc in the displaced-orbit plane ("the circle of
    /// radius 10 m around the reference point", §5.4).
    Disc,
    /// Uniform in a ball.
    Ball,
}

/// Where the sails start, relative to their reference points.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialOffsets {
    /// One [x, y, z] offset per sail [m].
    Given(Vec<[f64; 3]>),
    /// Random within a radius, from a seeded generator.
    Random {
        /// Radius [m].
        radius_m: f64,
        /// Seed of the generator.
        seed: u64,
        /// Disc or ball.
        shape: RandomShape,
    },
}

/// `[mission]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Mission {
    /// Semi-major axis [AU].
    pub a_au: f64,
    /// Eccentricity, [0, 1).
    pub e: f64,
    /// Inclination [deg].
    pub i_deg: f64,
    /// Argument of perihelion [deg].
    pub argp_deg: f64,
    /// Longitude of the ascending node [deg].
    pub raan_deg: f64,
    /// Asteroid mass [kg].
    pub mass_kg: f64,
    /// Asteroid radius, for plots and collision checks [m].
    pub radius_m: f64,
    /// True anomaly at t = 0 [deg].
    pub f0_deg: f64,
}

/// `[sail]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SailSection {
    /// Number of sails, 1 ..= MAX_SAILS.
    pub count: usize,
    /// Mass of each [kg].
    pub mass_kg: f64,
    /// Side of each square sail [m].
    pub side_m: f64,
    /// Sun angle γ [deg].
    pub gamma_deg: f64,
}

/// `[orbit]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OrbitSection {
    /// Radius ρ0 [m].
    pub rho0_m: f64,
    /// Displacement z0 [m].
    pub z0_m: f64,
}

/// `[dynamics]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DynamicsSection {
    /// Full (eq 10) or simplified (eqs 17/18).
    #[serde(serialize_with = "ser_model")]
    pub model: ModelKind,
    /// Step [s].
    pub dt_s: f64,
}

fn ser_model<S: serde::Serializer>(m: &ModelKind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(match m {
        ModelKind::Full => "full",
        ModelKind::Simplified => "simplified",
    })
}

/// `[controller.loose]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LooseSection {
    /// λz of eq 29 [1/s].
    pub lambda_z: f64,
    /// w of eq 32 [1/s²].
    pub w: f64,
    /// L of eq 32 [m].
    pub l_m: f64,
    /// Which sail of a pair is lifted.
    pub rule: AvoidRule,
}

/// `[controller.tight]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TightSection {
    /// Gather gain c (eq 35) [1/s].
    pub c: f64,
    /// Dock gain d (eq 37) [1/s].
    pub d: f64,
    /// Avoid gain b (eq 39) [1/s], or consistent with eq 41.
    pub b: AvoidGain,
    /// kA of eq 39 [m^p].
    pub k_a: f64,
    /// kD of eq 37 [m²].
    pub k_d: f64,
    /// Exponent p of eq 39.
    pub p: f64,
    /// Sliding-mode gain f_ε (eq 51) [m/s²].
    pub f_eps: f64,
    /// Boundary layer φ [m/s]; 0 means sign().
    pub phi: f64,
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ControllerSection {
    /// Loose or tight.
    pub kind: ControllerKind,
    /// Continuous or sampled.
    pub control: ControlMode,
    /// The laws' own model of the natural acceleration.
    #[serde(serialize_with = "ser_model")]
    pub model: ModelKind,
    /// Loose-law parameters.
    pub loose: LooseSection,
    /// Tight-law parameters.
    pub tight: TightSection,
}

/// `[initial]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InitialSection {
    /// Offsets from the reference points.
    pub offsets: InitialOffsets,
    /// Initial velocity.
    pub velocity: InitialVelocity,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSection {
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Output spacing [s] (a multiple of dt_s, rounded to whole steps).
    pub output_every_s: f64,
    /// Specific impulse for propellant figures [s].
    pub isp_s: f64,
    /// A pair closer than this is logged as a close approach [m].
    pub close_approach_m: f64,
    /// Tight formation: converged when every sail is within this of a target [m].
    pub converged_tol_m: f64,
    /// Loop runs write ticks.csv, one row per tick.
    pub tick_log: bool,
}

/// `[loop] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopMode {
    /// Ticks on an absolute monotonic schedule at `rate_hz`.
    Realtime,
    /// No wall clock: the plant waits for every sail (deterministic).
    Lockstep,
}

/// `[loop] on_late`: what a sail whose control missed the deadline gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnLate {
    /// Its last accepted control.
    HoldLast,
    /// Zero control.
    Zero,
}

/// `duration_s / dt_s` rounded to whole ticks, at least 1 (the length of a
/// run without `loop.ticks`; validation keeps it at most [`MAX_TICKS`]).
#[must_use]
pub fn duration_ticks(duration_s: f64, dt_s: f64) -> u64 {
    (duration_s / dt_s).round().clamp(1.0, MAX_TICKS as f64) as u64
}

/// `[loop]`: the real-time loop of `sailtow run`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LoopSection {
    /// Realtime or lockstep.
    pub mode: LoopMode,
    /// Tick rate in realtime mode [Hz].
    pub rate_hz: f64,
    /// Controls are due this fraction of a period after the state.
    pub deadline_fraction: f64,
    /// Policy for a late control.
    pub on_late: OnLate,
    /// Run only the first this many ticks of `run.duration_s / dt_s`
    /// (validation refuses more); see [`Scenario::run_ticks`].
    pub ticks: Option<u64>,
    /// How long the plant waits for every sail to connect [s].
    pub connect_timeout_s: f64,
    /// A sail that gets no state for this long assumes the plant is dead [s].
    pub peer_timeout_s: f64,
    /// Controls with a larger magnitude are rejected [m/s²].
    pub max_control_m_s2: f64,
    /// One controller process per sail, or one for all.
    pub sail_processes: SailProcesses,
}

/// `[loop] sail_processes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SailProcesses {
    /// A process per sail (N + 1 processes).
    PerSail,
    /// One process plays every sail (2 processes): fewer wake-ups per
    /// tick; an injected delay or crash in it reaches every sail.
    One,
}

/// `[supervision] on_sail_exit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnSailExit {
    /// Start the sail again (up to `max_restarts` times per sail).
    Restart,
    /// Stop the run.
    Abort,
}

/// `[supervision]`: what `sailtow run` does when a sail process dies.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SupervisionSection {
    /// Restart or abort.
    pub on_sail_exit: OnSailExit,
    /// Restarts allowed per sail.
    pub max_restarts: u64,
    /// Wait before a sail process's first restart [s]; it doubles with
    /// each further restart ([`SupervisionSection::backoff_s`]).
    pub restart_backoff_s: f64,
    /// The longest wait [s]; a process that ran this long without dying
    /// starts again from `restart_backoff_s`.
    pub restart_backoff_max_s: f64,
}

impl SupervisionSection {
    /// The wait before restart number `streak` (1: the first since the
    /// process last ran `restart_backoff_max_s`) [s]: `restart_backoff_s`
    /// doubled `streak − 1` times, at most `restart_backoff_max_s`.
    ///
    /// ```
    /// let s = sailtow::scenario::parse("[supervision]\nrestart_backoff_s = 0.1\nrestart_backoff_max_s = 0.5\n", "b").unwrap();
    /// let waits: Vec<f64> = (1..=5).map(|n| s.supervision.backoff_s(n)).collect();
    /// assert_eq!(waits, [0.1, 0.2, 0.4, 0.5, 0.5]);
    /// ```
    #[must_use]
    pub fn backoff_s(&self, streak: u64) -> f64 {
        let doublings = streak.saturating_sub(1).min(62) as i32;
        (self.restart_backoff_s * 2f64.powi(doublings)).min(self.restart_backoff_max_s)
    }
}

/// `[noise]`: what each sail is sent is the true state plus this (eq 5's
/// sensing, which the paper takes as perfect).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NoiseSection {
    /// Seed of the generator.
    pub seed: u64,
    /// Position σ per component [m].
    pub position_sigma_m: f64,
    /// Velocity σ per component [m/s].
    pub velocity_sigma_m_s: f64,
    /// Constant position bias [m].
    pub position_bias_m: [f64; 3],
    /// Constant velocity bias [m/s].
    pub velocity_bias_m_s: [f64; 3],
    /// Position quantization step (0: none) [m].
    pub position_quantum_m: f64,
    /// Velocity quantization step (0: none) [m/s].
    pub velocity_quantum_m_s: f64,
    /// Probability that a tick's state is not delivered to a sail.
    pub dropout: f64,
    /// Per-sail position σ [m].
    pub position_sigma_per_sail_m: Option<Vec<f64>>,
    /// Per-sail velocity σ [m/s].
    pub velocity_sigma_per_sail_m_s: Option<Vec<f64>>,
    /// Per-sail dropout probability.
    pub dropout_per_sail: Option<Vec<f64>>,
}

fn per_sail(v: Option<&Vec<f64>>, all: f64, i: usize) -> f64 {
    v.and_then(|v| v.get(i).copied()).unwrap_or(all)
}

impl NoiseSection {
    /// Position σ of sail i [m].
    #[must_use]
    pub fn position_sigma_of(&self, i: usize) -> f64 {
        per_sail(self.position_sigma_per_sail_m.as_ref(), self.position_sigma_m, i)
    }
    /// Velocity σ of sail i [m/s].
    #[must_use]
    pub fn velocity_sigma_of(&self, i: usize) -> f64 {
        per_sail(self.velocity_sigma_per_sail_m_s.as_ref(), self.velocity_sigma_m_s, i)
    }
    /// Dropout probability of sail i.
    #[must_use]
    pub fn dropout_of(&self, i: usize) -> f64 {
        per_sail(self.dropout_per_sail.as_ref(), self.dropout, i)
    }
    /// Whether it changes anything.
    #[must_use]
    pub fn is_active(&self, n: usize) -> bool {
        self.position_bias_m != [0.0; 3]
            || self.velocity_bias_m_s != [0.0; 3]
            || self.position_quantum_m > 0.0
            || self.velocity_quantum_m_s > 0.0
            || (0..n).any(|i| self.position_sigma_of(i) > 0.0 || self.velocity_sigma_of(i) > 0.0)
            || self.has_dropout(n)
    }
    /// Whether any sail may lose a state.
    #[must_use]
    pub fn has_dropout(&self, n: usize) -> bool {
        (0..n).any(|i| self.dropout_of(i) > 0.0)
    }
}

/// `[actuator]`: what the plant applies is the control with these errors.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ActuatorSection {
    /// Seed of the generator.
    pub seed: u64,
    /// σ of the multiplicative error per component.
    pub scale_sigma: f64,
    /// σ of the additive error per component [m/s²].
    pub additive_sigma_m_s2: f64,
    /// Saturation magnitude [m/s²].
    pub max_accel_m_s2: Option<f64>,
}

impl ActuatorSection {
    /// Whether it changes anything.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.scale_sigma > 0.0 || self.additive_sigma_m_s2 > 0.0 || self.max_accel_m_s2.is_some()
    }
}

/// `[perturbation] kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PerturbationKind {
    /// f_p = 0.
    None,
    /// f_p = f_pm · direction.
    Constant,
    /// f_p = f_pm · direction · sin(2π t / period).
    Sinusoid,
    /// A random walk per sail, clipped to |f_p| ≤ f_pm.
    RandomWalk,
}

/// `[perturbation]`: the plant differs from the controllers' model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PerturbationSection {
    /// Seed of the random walk.
    pub seed: u64,
    /// Shape of f_p.
    pub kind: PerturbationKind,
    /// Bound f_pm [m/s²].
    pub f_pm_m_s2: f64,
    /// Direction (normalized when used).
    pub direction: [f64; 3],
    /// Sinusoid period [s].
    pub period_s: f64,
    /// Random-walk σ per √s [m/s²].
    pub walk_sigma_m_s2: f64,
    /// Plant SRP / model SRP.
    pub srp_efficiency: f64,
    /// Plant β = (1 + beta_error) β.
    pub beta_error: f64,
    /// Plant μa = (1 + mass_error) μa.
    pub mass_error: f64,
}

impl PerturbationSection {
    /// Whether f_p is nonzero.
    #[must_use]
    pub fn has_f_p(&self) -> bool {
        self.kind != PerturbationKind::None && self.f_pm_m_s2 > 0.0
    }
    /// Whether it changes anything.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.has_f_p() || self.srp_efficiency != 1.0 || self.beta_error != 0.0 || self.mass_error != 0.0
    }
}

/// `[faults] delay`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DelayKind {
    /// No extra delay.
    None,
    /// `delay_us` every tick.
    Fixed,
    /// Uniform in [`delay_us`, `delay_max_us`].
    Uniform,
    /// Lognormal with median `delay_us` and σ `delay_log_sigma`.
    Lognormal,
}

/// `[faults]`: timing faults, applied at tick boundaries.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FaultsSection {
    /// Seed of the generator.
    pub seed: u64,
    /// Delay distribution.
    pub delay: DelayKind,
    /// Fixed / lower end / median [µs].
    pub delay_us: f64,
    /// Upper end (uniform) [µs].
    pub delay_max_us: f64,
    /// σ of ln(delay) (lognormal).
    pub delay_log_sigma: f64,
    /// Sails with the delay (None: all).
    pub delay_sails: Option<Vec<usize>>,
    /// Probability that a reply is dropped.
    pub drop_probability: f64,
    /// Sails whose replies may be dropped (None: all).
    pub drop_sails: Option<Vec<usize>>,
    /// Sails that freeze.
    pub freeze_sails: Option<Vec<usize>>,
    /// First frozen tick.
    pub freeze_at_tick: u64,
    /// Frozen ticks.
    pub freeze_ticks: u64,
    /// Sails that crash.
    pub crash_sails: Option<Vec<usize>>,
    /// The crash tick.
    pub crash_at_tick: u64,
    /// Plant clock jitter [µs].
    pub clock_jitter_us: f64,
    /// Sails whose controls go out without a notification: the plant's
    /// event never fires for them, so each of their controls is found by
    /// the plant's poll (a lost wake-up on every tick they answer last).
    pub lost_notify_sails: Option<Vec<usize>>,
    /// The plant publishes its states without notifying the sails: each
    /// sail's poll finds them (a lost wake-up for every sail, every tick).
    pub lost_state_notify: bool,
}

fn listed(v: Option<&Vec<usize>>, i: usize, default: bool) -> bool {
    v.map_or(default, |v| v.contains(&i))
}

impl FaultsSection {
    /// Whether sail i gets the delay.
    #[must_use]
    pub fn delays(&self, i: usize) -> bool {
        self.delay != DelayKind::None && listed(self.delay_sails.as_ref(), i, true)
    }
    /// Whether sail i's replies may be dropped.
    #[must_use]
    pub fn drops(&self, i: usize) -> bool {
        self.drop_probability > 0.0 && listed(self.drop_sails.as_ref(), i, true)
    }
    /// Whether sail i freezes.
    #[must_use]
    pub fn freezes(&self, i: usize) -> bool {
        self.freeze_ticks > 0 && listed(self.freeze_sails.as_ref(), i, false)
    }
    /// Whether sail i crashes.
    #[must_use]
    pub fn crashes(&self, i: usize) -> bool {
        listed(self.crash_sails.as_ref(), i, false)
    }
    /// Whether sail i's notifications are lost.
    #[must_use]
    pub fn loses_notify(&self, i: usize) -> bool {
        listed(self.lost_notify_sails.as_ref(), i, false)
    }
    /// Whether a fault of this section can touch sail i (a delayed or
    /// dropped reply, a freeze, a crash, a lost notification).
    #[must_use]
    pub fn touches_sail(&self, i: usize) -> bool {
        self.delays(i) || self.drops(i) || self.freezes(i) || self.crashes(i) || self.loses_notify(i)
    }
    /// Whether it changes anything.
    #[must_use]
    pub fn is_active(&self, n: usize) -> bool {
        self.clock_jitter_us > 0.0 || self.lost_state_notify || (0..n).any(|i| self.touches_sail(i))
    }
}

/// `[network] direction`: which direction of the cross-host link the
/// per-message faults (delay, loss, duplicate, reorder) hit; an outage
/// always hits both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkDirection {
    /// States (plant → sails) and controls (sails → plant).
    Both,
    /// States only.
    State,
    /// Controls only.
    Control,
}

/// `[network]`: faults of the cross-host link between the plant's host
/// and the sails' host, injected in user space by the relaying process
/// (`inject::network`). Not part of [`Scenario::has_injection`]: in
/// lockstep a lost message is re-sent, so the run still equals `sim`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NetworkSection {
    /// Seed of the generator.
    pub seed: u64,
    /// Delay distribution of a delivered copy.
    pub delay: DelayKind,
    /// Fixed / lower end / median [µs].
    pub delay_us: f64,
    /// Upper end (uniform) [µs].
    pub delay_max_us: f64,
    /// σ of ln(delay) (lognormal).
    pub delay_log_sigma: f64,
    /// Probability that a message is lost.
    pub loss_probability: f64,
    /// Probability that a delivered message is delivered twice.
    pub duplicate_probability: f64,
    /// Probability that a delivered message is held until the next one of
    /// its direction has been sent.
    pub reorder_probability: f64,
    /// The tick whose state's publish starts the outage.
    pub outage_at_tick: u64,
    /// Length of the outage (0: none) [s].
    pub outage_s: f64,
    /// Which direction the per-message faults hit.
    pub direction: NetworkDirection,
    /// Lockstep: a lost message is re-sent (and a held one released) after
    /// this long [µs].
    pub resend_after_us: f64,
}

impl NetworkSection {
    /// Whether it changes anything.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.delay != DelayKind::None
            || self.loss_probability > 0.0
            || self.duplicate_probability > 0.0
            || self.reorder_probability > 0.0
            || self.outage_s > 0.0
    }
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scenario {
    /// Where it came from (file path or "loose (embedded)").
    pub name: String,
    /// `[mission]`.
    pub mission: Mission,
    /// `[sail]`.
    pub sail: SailSection,
    /// `[orbit]`.
    pub orbit: OrbitSection,
    /// `[dynamics]`.
    pub dynamics: DynamicsSection,
    /// `[controller]`.
    pub controller: ControllerSection,
    /// `[initial]`.
    pub initial: InitialSection,
    /// `[run]`.
    pub run: RunSection,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub run_loop: LoopSection,
    /// `[supervision]`.
    pub supervision: SupervisionSection,
    /// `[noise]`.
    pub noise: NoiseSection,
    /// `[actuator]`.
    pub actuator: ActuatorSection,
    /// `[perturbation]`.
    pub perturbation: PerturbationSection,
    /// `[faults]`.
    pub faults: FaultsSection,
    /// `[network]`.
    pub network: NetworkSection,
}

impl Scenario {
    /// The run's length in ticks, the one rule of every command (`sim`,
    /// `run`, `soak`, `replay`, `montecarlo`, `bench`): `loop.ticks` when
    /// given, else `run.duration_s / dynamics.dt_s` rounded (at least 1).
    /// Validation refuses a `loop.ticks` above that, so `loop.ticks` only
    /// ever shortens the run, and the same for every command.
    #[must_use]
    pub fn run_ticks(&self) -> u64 {
        self.run_loop.ticks.unwrap_or_else(|| duration_ticks(self.run.duration_s, self.dynamics.dt_s))
    }

    /// Whether any injector is on.
    #[must_use]
    pub fn has_injection(&self) -> bool {
        let n = self.sail.count;
        self.noise.is_active(n)
            || self.actuator.is_active()
            || self.perturbation.is_active()
            || self.faults.is_active(n)
    }

    /// The same scenario with every injector off (the baseline of a run).
    #[must_use]
    pub fn without_injection(&self) -> Self {
        let mut s = self.clone();
        s.noise = NoiseSection {
            position_sigma_m: 0.0,
            velocity_sigma_m_s: 0.0,
            position_bias_m: [0.0; 3],
            velocity_bias_m_s: [0.0; 3],
            position_quantum_m: 0.0,
            velocity_quantum_m_s: 0.0,
            dropout: 0.0,
            position_sigma_per_sail_m: None,
            velocity_sigma_per_sail_m_s: None,
            dropout_per_sail: None,
            ..s.noise
        };
        s.actuator = ActuatorSection { scale_sigma: 0.0, additive_sigma_m_s2: 0.0, max_accel_m_s2: None, ..s.actuator };
        s.perturbation = PerturbationSection {
            kind: PerturbationKind::None,
            srp_efficiency: 1.0,
            beta_error: 0.0,
            mass_error: 0.0,
            ..s.perturbation.clone()
        };
        s.faults = FaultsSection {
            delay: DelayKind::None,
            drop_probability: 0.0,
            freeze_sails: None,
            crash_sails: None,
            clock_jitter_us: 0.0,
            lost_notify_sails: None,
            lost_state_notify: false,
            ..s.faults.clone()
        };
        s.network = NetworkSection {
            delay: DelayKind::None,
            loss_probability: 0.0,
            duplicate_probability: 0.0,
            reorder_probability: 0.0,
            outage_s: 0.0,
            ..s.network.clone()
        };
        s
    }
}
