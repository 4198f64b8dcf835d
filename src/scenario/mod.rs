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
}

/// `[loop] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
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
    /// Run at most this many ticks (default: run.duration_s / dt_s).
    pub ticks: Option<u64>,
    /// How long the plant waits for every sail to connect [s].
    pub connect_timeout_s: f64,
    /// A sail that gets no state for this long assumes the plant is dead [s].
    pub peer_timeout_s: f64,
    /// Controls with a larger magnitude are rejected [m/s²].
    pub max_control_m_s2: f64,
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
}
