//! Every scenario key, declared once: its dotted path, kind and range,
//! default, unit and meaning.
//!
//! [`SCHEMA`] is the single source of truth. Validation
//! (`validate.rs`) walks a parsed TOML table against it, fills defaults
//! from it and nowhere else; `config/README.md` documents it (a unit test
//! checks that every key, unit and default appears there). A new section
//! ([loop], [noise], [faults] …) is a row in [`SECTIONS`] and one row per
//! key in [`SCHEMA`], plus the field that carries it in the validated
//! [`Scenario`](super::Scenario).

use std::fmt::Write as _;

use super::{MAX_SAILS, MAX_TICKS};

/// One end of a range of numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// No limit at this end (still finite: NaN and ±inf are never allowed).
    Unbounded,
    /// The end belongs to the range (≥ or ≤).
    Incl(f64),
    /// The end does not belong to the range (> or <).
    Excl(f64),
}

impl Bound {
    /// Whether `x` is on the allowed side of this bound, taken as the lower one.
    #[must_use]
    pub fn admits_from_below(self, x: f64) -> bool {
        match self {
            Self::Unbounded => true,
            Self::Incl(lo) => x >= lo,
            Self::Excl(lo) => x > lo,
        }
    }

    /// Whether `x` is on the allowed side of this bound, taken as the upper one.
    #[must_use]
    pub fn admits_from_above(self, x: f64) -> bool {
        match self {
            Self::Unbounded => true,
            Self::Incl(hi) => x <= hi,
            Self::Excl(hi) => x < hi,
        }
    }
}

/// What a key accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KeyKind {
    /// A finite number (a TOML integer is fine) within `lo` .. `hi`.
    Float {
        /// Lower end.
        lo: Bound,
        /// Upper end.
        hi: Bound,
    },
    /// A TOML integer in `min ..= max`.
    Int {
        /// Smallest allowed.
        min: i64,
        /// Largest allowed.
        max: i64,
    },
    /// One of these strings.
    Enum(&'static [&'static str]),
    /// `true` or `false`.
    Bool,
    /// A finite number within `lo` .. `hi`, or exactly the string `word`.
    FloatOrWord {
        /// Lower end.
        lo: Bound,
        /// Upper end.
        hi: Bound,
        /// The one string accepted instead of a number.
        word: &'static str,
    },
    /// An array of `[x, y, z]` arrays of finite numbers.
    Vec3List,
    /// One `[x, y, z]` array of finite numbers.
    Vec3,
    /// An array of finite numbers within `lo` .. `hi` (one per sail).
    FloatList {
        /// Lower end.
        lo: Bound,
        /// Upper end.
        hi: Bound,
    },
    /// An array of TOML integers in `min ..= max` (sail indices).
    IntList {
        /// Smallest allowed.
        min: i64,
        /// Largest allowed.
        max: i64,
    },
    /// A generator seed: a TOML integer ≥ 0 (TOML integers stop at 2^63 − 1).
    Seed,
}

impl KeyKind {
    /// What is allowed, for messages: "a finite number > 0",
    /// "one of: full | simplified", ….
    #[must_use]
    pub fn allowed(&self) -> String {
        match *self {
            Self::Float { lo, hi } => format!("a finite number{}", range_text(lo, hi)),
            Self::Int { min, max } => format!("an integer from {min} to {max}"),
            Self::Enum(words) => format!("one of: {}", words.join(" | ")),
            Self::Bool => "true or false".to_owned(),
            Self::FloatOrWord { lo, hi, word } => format!("a finite number{} or \"{word}\"", range_text(lo, hi)),
            Self::Vec3List => "an array of [x, y, z] arrays of finite numbers".to_owned(),
            Self::Vec3 => "[x, y, z]: 3 finite numbers".to_owned(),
            Self::FloatList { lo, hi } => format!("an array of finite numbers{}", range_text(lo, hi)),
            Self::IntList { min, max } => format!("an array of integers from {min} to {max}"),
            Self::Seed => "an integer ≥ 0".to_owned(),
        }
    }

    /// Whether the finite number `x` lies in this kind's range (false for
    /// kinds that take no number, and for NaN and ±inf).
    #[must_use]
    pub fn admits(&self, x: f64) -> bool {
        match *self {
            Self::Float { lo, hi } | Self::FloatOrWord { lo, hi, .. } | Self::FloatList { lo, hi } => {
                x.is_finite() && lo.admits_from_below(x) && hi.admits_from_above(x)
            }
            _ => false,
        }
    }
}

/// " > 0", " in [0, 1)", " ≥ 0", "" …
fn range_text(lo: Bound, hi: Bound) -> String {
    match (lo, hi) {
        (Bound::Unbounded, Bound::Unbounded) => String::new(),
        (Bound::Incl(a), Bound::Unbounded) => format!(" ≥ {}", fmt_num(a)),
        (Bound::Excl(a), Bound::Unbounded) => format!(" > {}", fmt_num(a)),
        (Bound::Unbounded, Bound::Incl(b)) => format!(" ≤ {}", fmt_num(b)),
        (Bound::Unbounded, Bound::Excl(b)) => format!(" < {}", fmt_num(b)),
        (lo, hi) => {
            let (open, a) = match lo {
                Bound::Incl(a) => ('[', a),
                Bound::Excl(a) => ('(', a),
                Bound::Unbounded => unreachable!("handled above"),
            };
            let (close, b) = match hi {
                Bound::Incl(b) => (']', b),
                Bound::Excl(b) => (')', b),
                Bound::Unbounded => unreachable!("handled above"),
            };
            format!(" in {open}{}, {}{close}", fmt_num(a), fmt_num(b))
        }
    }
}

/// A number as the docs and messages write it: plain for ordinary
/// magnitudes, `4.7e10` / `2e-4` for very large or small ones.
#[must_use]
pub fn fmt_num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && (x.abs() >= 1e6 || x.abs() < 1e-3) { format!("{x:e}") } else { format!("{x}") }
}

/// The default of a key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KeyDefault {
    /// No default: the key must be given.
    Required,
    /// No default: the key may be left out, and then means "not given".
    Optional,
    /// A number (for `Float` and `FloatOrWord`).
    Float(f64),
    /// An integer (for `Int`).
    Int(i64),
    /// A string (for `Enum`, or the word of `FloatOrWord`).
    Word(&'static str),
    /// A boolean (for `Bool`).
    Bool(bool),
    /// A seed (for `Seed`).
    Seed(u64),
    /// A vector (for `Vec3`).
    Vec3([f64; 3]),
}

impl KeyDefault {
    /// How the docs write it: `2500`, `"full"`, `required`, `none`.
    #[must_use]
    pub fn text(&self) -> String {
        match *self {
            Self::Required => "required".to_owned(),
            Self::Optional => "none".to_owned(),
            Self::Float(x) => fmt_num(x),
            Self::Int(n) => n.to_string(),
            Self::Word(w) => format!("\"{w}\""),
            Self::Bool(b) => b.to_string(),
            Self::Seed(s) => s.to_string(),
            Self::Vec3([x, y, z]) => format!("[{}, {}, {}]", fmt_num(x), fmt_num(y), fmt_num(z)),
        }
    }
}

/// One key of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeySpec {
    /// Dotted path: section(s), then key (`"controller.loose.lambda_z"`).
    pub path: &'static str,
    /// What it accepts.
    pub kind: KeyKind,
    /// Its default.
    pub default: KeyDefault,
    /// Unit (`"m"`, `"1/s"`; `""` for a pure number or a word).
    pub unit: &'static str,
    /// One line: what it means.
    pub doc: &'static str,
}

impl KeySpec {
    /// The section part of the path (`"controller.loose"`).
    #[must_use]
    pub fn section(&self) -> &'static str {
        self.path.rsplit_once('.').map_or("", |(s, _)| s)
    }

    /// The last part of the path (`"lambda_z"`).
    #[must_use]
    pub fn name(&self) -> &'static str {
        self.path.rsplit_once('.').map_or(self.path, |(_, k)| k)
    }
}

/// One `[section]` of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SectionSpec {
    /// Dotted path (`"controller.tight"`).
    pub path: &'static str,
    /// One line: what it holds.
    pub doc: &'static str,
}

/// Every section, in the order the docs and the shipped files use.
pub const SECTIONS: &[SectionSpec] = &[
    SectionSpec { path: "mission", doc: "the asteroid: heliocentric orbit, mass, size (default: Apophis)" },
    SectionSpec { path: "sail", doc: "the sails: how many, mass, size, Sun angle" },
    SectionSpec { path: "orbit", doc: "the displaced orbit of the formation (MODEL.md §5)" },
    SectionSpec { path: "dynamics", doc: "equations of motion and integrator" },
    SectionSpec { path: "controller", doc: "which control law, and where it is evaluated" },
    SectionSpec { path: "controller.loose", doc: "loose formation, Section 5: z-only thrust (eqs 29, 32, 33)" },
    SectionSpec { path: "controller.tight", doc: "tight formation, Section 6: shaping + sliding mode (eqs 35–51)" },
    SectionSpec { path: "initial", doc: "where the sails start, relative to their reference points" },
    SectionSpec { path: "run", doc: "how long to run, output spacing, reporting thresholds" },
    SectionSpec {
        path: "loop",
        doc: "the real-time loop of `sailtow run`: plant and sail processes over shared memory",
    },
    SectionSpec { path: "supervision", doc: "what `sailtow run` does when a sail process dies" },
    SectionSpec { path: "noise", doc: "sensor noise on the state each sail is sent (seeded; sim and run alike)" },
    SectionSpec { path: "actuator", doc: "thrust errors and saturation between a control and the plant" },
    SectionSpec {
        path: "perturbation",
        doc: "what the controllers' model does not know: f_p of eq 5, SRP and mass errors",
    },
    SectionSpec { path: "faults", doc: "timing faults of the sail processes and the plant clock, per sail" },
    SectionSpec {
        path: "network",
        doc: "faults of the cross-host link (delay, loss, duplicates, reordering, an outage), injected by its relay",
    },
];

const GT0: KeyKind = KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Unbounded };
const GE0: KeyKind = KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Unbounded };
const FINITE: KeyKind = KeyKind::Float { lo: Bound::Unbounded, hi: Bound::Unbounded };
const PROB: KeyKind = KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(1.0) };
const SAILS: KeyKind = KeyKind::IntList { min: 0, max: MAX_SAILS as i64 - 1 };
const TICK: KeyKind = KeyKind::Int { min: 0, max: MAX_TICKS as i64 };
/// An injected compute delay: at most 10 s.
const DELAY_US: KeyKind = KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(super::MAX_DELAY_US) };
/// A wait of the loop: up to an hour, so every conversion to a
/// `Duration` or to nanoseconds stays far from overflow.
const WAIT_S: KeyKind = KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Incl(3600.0) };

const fn key(path: &'static str, kind: KeyKind, default: KeyDefault, unit: &'static str, doc: &'static str) -> KeySpec {
    KeySpec { path, kind, default, unit, doc }
}

use KeyDefault::{Float as F, Int as I, Optional, Seed as S, Word as W};
const ZERO3: KeyDefault = KeyDefault::Vec3([0.0, 0.0, 0.0]);

/// Every key of a scenario file, grouped by section in [`SECTIONS`] order.
pub const SCHEMA: &[KeySpec] = &[
    // [mission]
    key("mission.a_au", GT0, F(0.92239), "AU", "semi-major axis of the asteroid's orbit"),
    key(
        "mission.e",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Excl(1.0) },
        F(0.19104),
        "",
        "eccentricity (a closed orbit)",
    ),
    key("mission.i_deg", FINITE, F(3.3312), "deg", "inclination"),
    key("mission.argp_deg", FINITE, F(126.365), "deg", "argument of perihelion ω"),
    key("mission.raan_deg", FINITE, F(204.462), "deg", "longitude of the ascending node Ω"),
    key("mission.mass_kg", GT0, F(4.7e10), "kg", "asteroid mass M (μa = G·M)"),
    key("mission.radius_m", GE0, F(170.0), "m", "asteroid radius, for plots and collision checks only"),
    key("mission.f0_deg", FINITE, F(0.0), "deg", "true anomaly f0 at t = 0 (the paper gives no epoch)"),
    // [sail]
    key("sail.count", KeyKind::Int { min: 1, max: MAX_SAILS as i64 }, I(6), "", "number of sails N on the ring"),
    key("sail.mass_kg", GT0, F(2500.0), "kg", "mass of each sail"),
    key("sail.side_m", GT0, F(100.0), "m", "side of each square sail (area side_m²)"),
    key(
        "sail.gamma_deg",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Excl(90.0) },
        F(35.0),
        "deg",
        "tilt γ of the displaced-orbit axis from the Sun line (the Sun angle)",
    ),
    // [orbit]
    key("orbit.rho0_m", GE0, F(206.0), "m", "radius ρ0 of the displaced orbit"),
    key("orbit.z0_m", GT0, F(146.0), "m", "displacement z0 of the orbit plane from the asteroid"),
    // [dynamics]
    key(
        "dynamics.model",
        KeyKind::Enum(&["full", "simplified"]),
        W("full"),
        "",
        "full (eq 10) or simplified (eqs 17/18) equations of motion",
    ),
    key(
        "dynamics.integrator",
        KeyKind::Enum(&["rk4"]),
        W("rk4"),
        "",
        "fixed-step integrator: RK4, the only one (sim and the plant step it)",
    ),
    key(
        "dynamics.dt_s",
        KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Incl(600.0) },
        F(1.0),
        "s",
        "integration step",
    ),
    // [controller]
    key(
        "controller.kind",
        KeyKind::Enum(&["loose", "tight"]),
        W("loose"),
        "",
        "loose (Section 5) or tight (Section 6)",
    ),
    key(
        "controller.control",
        KeyKind::Enum(&["continuous", "sampled"]),
        W("sampled"),
        "",
        "law evaluated at every RK4 stage (sim and in-process montecarlo only), or once per step and held",
    ),
    key(
        "controller.model",
        KeyKind::Enum(&["simplified", "full"]),
        W("simplified"),
        "",
        "the laws' own model of the natural acceleration: eqs 17/18 (a_s(t) along z), or eq 10 with the controller's μa and β",
    ),
    // [controller.loose]
    key("controller.loose.lambda_z", GT0, F(2e-4), "1/s", "altitude gain λz of eq 29"),
    key("controller.loose.w", GE0, F(1e-5), "1/s²", "avoidance gain w of eq 32"),
    key("controller.loose.l_m", GE0, F(100.0), "m", "avoidance range L of eq 32"),
    key(
        "controller.loose.rule",
        KeyKind::Enum(&["index", "upper"]),
        W("index"),
        "",
        "which sail of a close pair is lifted: the higher index, or the higher sail",
    ),
    // [controller.tight]
    key("controller.tight.c", GE0, F(0.01), "1/s", "gather gain c of eq 35"),
    key("controller.tight.d", GE0, F(0.03), "1/s", "dock gain d of eq 37"),
    key(
        "controller.tight.b",
        KeyKind::FloatOrWord { lo: Bound::Incl(0.0), hi: Bound::Unbounded, word: "consistent" },
        F(0.0171),
        "1/s",
        "avoid gain b of eq 39, or \"consistent\" to solve eq 41 for it",
    ),
    key("controller.tight.k_a", GT0, F(4e5), "m^p", "avoid length scale kA of eq 39"),
    key("controller.tight.k_d", GT0, F(3e4), "m²", "dock length scale kD of eq 37"),
    key("controller.tight.p", GT0, F(2.0), "", "exponent p of eq 39"),
    key("controller.tight.f_eps", GT0, F(1e-3), "m/s²", "sliding-mode gain f_ε of eq 51"),
    key("controller.tight.phi", GE0, F(1e-3), "m/s", "boundary layer φ of sat(σ/φ); 0 means sign(σ)"),
    // [initial]
    key(
        "initial.offsets_m",
        KeyKind::Vec3List,
        Optional,
        "m",
        "one [x, y, z] offset per sail (not with random_radius_m; neither: all zero)",
    ),
    key("initial.random_radius_m", GE0, Optional, "m", "random offsets within this radius (not with offsets_m)"),
    key("initial.seed", KeyKind::Seed, S(1), "", "seed of the generator for random offsets"),
    key(
        "initial.random_shape",
        KeyKind::Enum(&["disc", "ball"]),
        W("disc"),
        "",
        "random offsets uniform in a disc in the orbit plane, or in a ball",
    ),
    key(
        "initial.velocity",
        KeyKind::Enum(&["zero", "drift_free"]),
        W("zero"),
        "",
        "zero velocity in oxyz, or the tangential −2ω3·δρ that removes the drift",
    ),
    // [run]
    key(
        "run.duration_s",
        GT0,
        F(172_800.0),
        "s",
        "simulated duration (172800 s = 2 days): every command runs duration_s / dynamics.dt_s ticks (at most 1e9), or loop.ticks of them",
    ),
    key(
        "run.output_every_s",
        GT0,
        F(60.0),
        "s",
        "output spacing, ≥ dynamics.dt_s (rounded to whole steps); at most 2e6 trajectory rows (outputs × sails)",
    ),
    key("run.isp_s", GT0, F(3000.0), "s", "specific impulse, for propellant figures"),
    key("run.close_approach_m", GE0, F(50.0), "m", "a pair closer than this is logged as a close approach"),
    key(
        "run.converged_tol_m",
        GT0,
        F(1.0),
        "m",
        "tight formation: converged when every sail is this close to a target",
    ),
    key(
        "run.tick_log",
        KeyKind::Bool,
        KeyDefault::Bool(false),
        "",
        "loop runs write ticks.csv: one row per tick (scheduled, published, deadline, last sent, all seen, complete, late sails)",
    ),
    // [loop]
    key(
        "loop.mode",
        KeyKind::Enum(&["realtime", "lockstep"]),
        W("realtime"),
        "",
        "ticks on a wall-clock schedule, or as fast as the sails answer (deterministic)",
    ),
    key(
        "loop.rate_hz",
        KeyKind::Float { lo: Bound::Incl(1.0), hi: Bound::Incl(100_000.0) },
        F(1000.0),
        "Hz",
        "tick rate in realtime mode; its period must be shorter than peer_timeout_s, and the run at most 30 days of wall time",
    ),
    key(
        "loop.deadline_fraction",
        KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Incl(1.0) },
        F(0.5),
        "",
        "controls are due this fraction of a period after the state is published",
    ),
    key(
        "loop.on_late",
        KeyKind::Enum(&["hold_last", "zero"]),
        W("hold_last"),
        "",
        "what a sail whose control is late gets",
    ),
    key(
        "loop.ticks",
        KeyKind::Int { min: 1, max: MAX_TICKS as i64 },
        Optional,
        "",
        "run only the first this many ticks of run.duration_s / dynamics.dt_s, in every command (sim too); more is refused",
    ),
    key("loop.connect_timeout_s", WAIT_S, F(20.0), "s", "how long the plant waits for every sail to connect"),
    key(
        "loop.peer_timeout_s",
        WAIT_S,
        F(5.0),
        "s",
        "no state (sail) or no control in lockstep (plant) for this long: the peer is gone",
    ),
    key("loop.max_control_m_s2", GT0, F(1.0), "m/s²", "controls of a larger magnitude are rejected and counted"),
    key(
        "loop.sail_processes",
        KeyKind::Enum(&["per_sail", "one"]),
        W("per_sail"),
        "",
        "one controller process per sail, or one playing every sail (2 processes to wake per tick instead of N + 1)",
    ),
    // [supervision]
    key(
        "supervision.on_sail_exit",
        KeyKind::Enum(&["restart", "abort"]),
        W("restart"),
        "",
        "start a dead sail again, or stop the run",
    ),
    key("supervision.max_restarts", KeyKind::Int { min: 0, max: 1_000_000 }, I(10), "", "restarts allowed per sail"),
    key(
        "supervision.restart_backoff_s",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(60.0) },
        F(0.05),
        "s",
        "wait before a dead sail process's first restart; it doubles with each further restart",
    ),
    key(
        "supervision.restart_backoff_max_s",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(3600.0) },
        F(2.0),
        "s",
        "longest wait before a restart; a process that ran this long starts again from restart_backoff_s",
    ),
    // [noise]
    key("noise.seed", KeyKind::Seed, S(1), "", "seed of the sensor-noise generator"),
    key("noise.position_sigma_m", GE0, F(0.0), "m", "σ of the Gaussian noise on each position component"),
    key("noise.velocity_sigma_m_s", GE0, F(0.0), "m/s", "σ of the Gaussian noise on each velocity component"),
    key("noise.position_bias_m", KeyKind::Vec3, ZERO3, "m", "constant bias added to every sensed position (oxyz)"),
    key("noise.velocity_bias_m_s", KeyKind::Vec3, ZERO3, "m/s", "constant bias added to every sensed velocity (oxyz)"),
    key("noise.position_quantum_m", GE0, F(0.0), "m", "sensed positions are rounded to this step (0: not quantized)"),
    key(
        "noise.velocity_quantum_m_s",
        GE0,
        F(0.0),
        "m/s",
        "sensed velocities are rounded to this step (0: not quantized)",
    ),
    key("noise.dropout", PROB, F(0.0), "", "probability that a tick's state is not delivered to a sail"),
    key(
        "noise.position_sigma_per_sail_m",
        KeyKind::FloatList { lo: Bound::Incl(0.0), hi: Bound::Unbounded },
        Optional,
        "m",
        "per-sail position σ, one per sail (overrides position_sigma_m)",
    ),
    key(
        "noise.velocity_sigma_per_sail_m_s",
        KeyKind::FloatList { lo: Bound::Incl(0.0), hi: Bound::Unbounded },
        Optional,
        "m/s",
        "per-sail velocity σ, one per sail (overrides velocity_sigma_m_s)",
    ),
    key(
        "noise.dropout_per_sail",
        KeyKind::FloatList { lo: Bound::Incl(0.0), hi: Bound::Incl(1.0) },
        Optional,
        "",
        "per-sail dropout probability, one per sail (overrides dropout)",
    ),
    // [actuator]
    key("actuator.seed", KeyKind::Seed, S(2), "", "seed of the thrust-noise generator"),
    key("actuator.scale_sigma", GE0, F(0.0), "", "σ of the multiplicative error of each thrust component (u·(1+ε))"),
    key("actuator.additive_sigma_m_s2", GE0, F(0.0), "m/s²", "σ of the additive error of each thrust component"),
    key(
        "actuator.max_accel_m_s2",
        GT0,
        Optional,
        "m/s²",
        "saturation: a larger control is scaled down to this magnitude (none: no limit)",
    ),
    // [perturbation]
    key("perturbation.seed", KeyKind::Seed, S(3), "", "seed of the random-walk generator"),
    key(
        "perturbation.kind",
        KeyKind::Enum(&["none", "constant", "sinusoid", "random_walk"]),
        W("none"),
        "",
        "the unknown acceleration f_p of eq 5: none, constant, sinusoid or a random walk",
    ),
    key("perturbation.f_pm_m_s2", GE0, F(0.0), "m/s²", "bound f_pm of eq 5: the norm of f_p never exceeds it"),
    key(
        "perturbation.direction",
        KeyKind::Vec3,
        KeyDefault::Vec3([0.0, 0.0, 1.0]),
        "",
        "direction of a constant or sinusoidal f_p in oxyz (normalized; not all zero)",
    ),
    key("perturbation.period_s", GT0, F(86_400.0), "s", "period of a sinusoidal f_p"),
    key(
        "perturbation.walk_sigma_m_s2",
        GE0,
        F(0.0),
        "m/s²",
        "random walk: σ of each component's step per √s (clipped to the f_pm ball)",
    ),
    key(
        "perturbation.srp_efficiency",
        KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Incl(2.0) },
        F(1.0),
        "",
        "the plant's SRP is this times the model's (sail reflectivity the controllers do not know)",
    ),
    key(
        "perturbation.beta_error",
        KeyKind::Float { lo: Bound::Excl(-1.0), hi: Bound::Incl(1.0) },
        F(0.0),
        "",
        "relative error of the lightness number β: the plant's β = (1 + error)·β",
    ),
    key(
        "perturbation.mass_error",
        KeyKind::Float { lo: Bound::Excl(-1.0), hi: Bound::Incl(1.0) },
        F(0.0),
        "",
        "relative error of the asteroid mass: the plant's μa = (1 + error)·μa",
    ),
    // [faults]
    key("faults.seed", KeyKind::Seed, S(4), "", "seed of the fault generator"),
    key(
        "faults.delay",
        KeyKind::Enum(&["none", "fixed", "uniform", "lognormal"]),
        W("none"),
        "",
        "extra compute delay of a sail before it answers",
    ),
    key(
        "faults.delay_us",
        DELAY_US,
        F(0.0),
        "µs",
        "fixed delay; uniform: the lower end; lognormal: the median (a draw is at most 1e7 µs = 10 s)",
    ),
    key("faults.delay_max_us", DELAY_US, F(0.0), "µs", "uniform delay: the upper end (≥ delay_us)"),
    key(
        "faults.delay_log_sigma",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(3.0) },
        F(0.5),
        "",
        "lognormal delay: σ of ln(delay)",
    ),
    key("faults.delay_sails", SAILS, Optional, "", "sails that get the delay (none given: all)"),
    key("faults.drop_probability", PROB, F(0.0), "", "probability that a sail's reply is not sent"),
    key("faults.drop_sails", SAILS, Optional, "", "sails whose replies may be dropped (none given: all)"),
    key("faults.freeze_sails", SAILS, Optional, "", "sails that freeze (answer nothing) for freeze_ticks"),
    key("faults.freeze_at_tick", TICK, I(0), "", "first tick of the freeze"),
    key("faults.freeze_ticks", TICK, I(0), "", "length of the freeze in ticks"),
    key("faults.crash_sails", SAILS, Optional, "", "sails whose process exits (status 5) on crash_at_tick"),
    key("faults.crash_at_tick", TICK, I(0), "", "the tick on which they exit, before answering"),
    key(
        "faults.clock_jitter_us",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(1e6) },
        F(0.0),
        "µs",
        "realtime: each tick's state is published uniform [0, jitter] after the tick",
    ),
    key(
        "faults.lost_notify_sails",
        SAILS,
        Optional,
        "",
        "sails whose controls go out without notifying the plant (a lost wake-up: the plant's poll finds them)",
    ),
    key(
        "faults.lost_state_notify",
        KeyKind::Bool,
        KeyDefault::Bool(false),
        "",
        "the plant publishes its states without notifying the sails (a lost wake-up: each sail's poll finds them)",
    ),
    // [network]
    key("network.seed", KeyKind::Seed, S(5), "", "seed of the link-fault generator"),
    key(
        "network.delay",
        KeyKind::Enum(&["none", "fixed", "uniform", "lognormal"]),
        W("none"),
        "",
        "one-way delay the link adds to each delivered copy of a message",
    ),
    key(
        "network.delay_us",
        DELAY_US,
        F(0.0),
        "µs",
        "fixed delay; uniform: the lower end; lognormal: the median (a draw is at most 1e7 µs = 10 s)",
    ),
    key("network.delay_max_us", DELAY_US, F(0.0), "µs", "uniform delay: the upper end (≥ delay_us)"),
    key(
        "network.delay_log_sigma",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(3.0) },
        F(0.5),
        "",
        "lognormal delay: σ of ln(delay)",
    ),
    key("network.loss_probability", PROB, F(0.0), "", "probability that a message is lost (lockstep: re-sent)"),
    key(
        "network.duplicate_probability",
        PROB,
        F(0.0),
        "",
        "probability that a delivered message is delivered twice, each copy with its own delay",
    ),
    key(
        "network.reorder_probability",
        PROB,
        F(0.0),
        "",
        "probability that a delivered message is held until the next message of its direction has been sent",
    ),
    key(
        "network.outage_at_tick",
        TICK,
        I(0),
        "",
        "the outage starts when this tick's state (or, where the relay never got it, the first later one) is published",
    ),
    key(
        "network.outage_s",
        KeyKind::Float { lo: Bound::Incl(0.0), hi: Bound::Incl(3600.0) },
        F(0.0),
        "s",
        "length of the link outage: every message sent in it is lost, both directions (0: no outage)",
    ),
    key(
        "network.direction",
        KeyKind::Enum(&["both", "state", "control"]),
        W("both"),
        "",
        "which messages the per-message faults hit: states (plant → sails), controls (sails → plant) or both",
    ),
    key(
        "network.resend_after_us",
        KeyKind::Float { lo: Bound::Excl(0.0), hi: Bound::Incl(super::MAX_DELAY_US) },
        F(2000.0),
        "µs",
        "lockstep: a lost message is re-sent, and a held one released, after this long (realtime: lost is lost)",
    ),
];

/// The key at `path`, if there is one.
#[must_use]
pub fn find(path: &str) -> Option<&'static KeySpec> {
    SCHEMA.iter().find(|k| k.path == path)
}

/// Whether `path` names a section (`""` is the top level).
#[must_use]
pub fn is_section(path: &str) -> bool {
    path.is_empty() || SECTIONS.iter().any(|s| s.path == path)
}

/// Where a problem at `path` sorts: keys in schema order, an unknown
/// key or subsection just after the keys of the section that holds it,
/// anything under no known section last.
#[must_use]
pub fn order(path: &str) -> usize {
    if let Some(i) = SCHEMA.iter().position(|k| k.path == path) {
        return 2 * i;
    }
    let mut section = path;
    while let Some((parent, _)) = section.rsplit_once('.') {
        section = parent;
        if let Some(last) = SCHEMA.iter().rposition(|k| k.section() == section) {
            return 2 * last + 1;
        }
    }
    usize::MAX
}

/// What may appear directly in section `section` (`""`: the top level):
/// its keys by name, then its subsections as `[path]`.
#[must_use]
pub fn allowed_in(section: &str) -> Vec<String> {
    let mut out: Vec<String> = SCHEMA.iter().filter(|k| k.section() == section).map(|k| k.name().to_owned()).collect();
    for s in SECTIONS {
        let parent = s.path.rsplit_once('.').map_or("", |(p, _)| p);
        if parent == section {
            out.push(format!("[{}]", s.path));
        }
    }
    out
}

/// The names that may appear directly in `section`, bare (for "did you mean").
#[must_use]
pub fn names_in(section: &str) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = SCHEMA.iter().filter(|k| k.section() == section).map(KeySpec::name).collect();
    for s in SECTIONS {
        let (parent, name) = s.path.rsplit_once('.').unwrap_or(("", s.path));
        if parent == section {
            out.push(name);
        }
    }
    out
}

/// A Markdown table of one section's keys (key, unit, default, allowed,
/// meaning), the shape `config/README.md` uses.
#[must_use]
pub fn markdown_table(section: &str) -> String {
    let mut s = String::from("| key | unit | default | allowed | meaning |\n|---|---|---|---|---|\n");
    for k in SCHEMA.iter().filter(|k| k.section() == section) {
        let unit = if k.unit.is_empty() { "–" } else { k.unit };
        let allowed = k.kind.allowed().replace('|', "\\|");
        let _ = writeln!(s, "| `{}` | {unit} | {} | {allowed} | {} |", k.path, k.default.text(), k.doc);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_unique_and_live_in_declared_sections() {
        for (i, k) in SCHEMA.iter().enumerate() {
            assert!(SCHEMA[..i].iter().all(|o| o.path != k.path), "duplicate key {}", k.path);
            assert!(is_section(k.section()) && !k.section().is_empty(), "{}: section not in SECTIONS", k.path);
            assert!(!is_section(k.path), "{} is both a key and a section", k.path);
            assert!(k.doc.chars().next().is_some_and(char::is_lowercase), "{}: doc must start lower-case", k.path);
            assert!(!k.doc.ends_with('.'), "{}: doc must not end with a period", k.path);
        }
        for s in SECTIONS {
            assert!(SCHEMA.iter().any(|k| k.section() == s.path), "section [{}] has no keys", s.path);
        }
    }

    #[test]
    fn keys_are_grouped_in_section_order() {
        let pos = |sec: &str| SECTIONS.iter().position(|s| s.path == sec).unwrap();
        for w in SCHEMA.windows(2) {
            assert!(pos(w[0].section()) <= pos(w[1].section()), "{} listed after {}", w[1].path, w[0].path);
        }
    }

    #[test]
    fn defaults_have_the_kind_of_their_key_and_lie_in_range() {
        for k in SCHEMA {
            let ok = match (k.kind, k.default) {
                (_, KeyDefault::Required | KeyDefault::Optional) => true,
                (KeyKind::Float { .. } | KeyKind::FloatOrWord { .. }, KeyDefault::Float(x)) => k.kind.admits(x),
                (KeyKind::FloatOrWord { word, .. }, KeyDefault::Word(w)) => w == word,
                (KeyKind::Int { min, max }, KeyDefault::Int(n)) => (min..=max).contains(&n),
                (KeyKind::Enum(words), KeyDefault::Word(w)) => words.contains(&w),
                (KeyKind::Bool, KeyDefault::Bool(_))
                | (KeyKind::Seed, KeyDefault::Seed(_))
                | (KeyKind::Vec3, KeyDefault::Vec3(_)) => true,
                _ => false,
            };
            assert!(ok, "{}: default {:?} does not fit {:?}", k.path, k.default, k.kind);
        }
    }

    #[test]
    fn allowed_texts_read_as_intended() {
        assert_eq!(find("sail.mass_kg").unwrap().kind.allowed(), "a finite number > 0");
        assert_eq!(find("mission.e").unwrap().kind.allowed(), "a finite number in [0, 1)");
        assert_eq!(find("dynamics.dt_s").unwrap().kind.allowed(), "a finite number in (0, 600]");
        assert_eq!(find("dynamics.model").unwrap().kind.allowed(), "one of: full | simplified");
        assert_eq!(find("sail.count").unwrap().kind.allowed(), "an integer from 1 to 32");
        assert_eq!(find("controller.tight.b").unwrap().kind.allowed(), "a finite number ≥ 0 or \"consistent\"");
        assert_eq!(fmt_num(4.7e10), "4.7e10");
        assert_eq!(fmt_num(2e-4), "2e-4");
        assert_eq!(fmt_num(172800.0), "172800");
        assert!(!GT0.admits(f64::NAN) && !FINITE.admits(f64::INFINITY) && !GT0.admits(0.0) && GE0.admits(0.0));
    }

    #[test]
    fn allowed_in_lists_keys_then_subsections() {
        assert_eq!(allowed_in("controller"), ["kind", "control", "model", "[controller.loose]", "[controller.tight]"]);
        assert_eq!(allowed_in("orbit"), ["rho0_m", "z0_m"]);
        assert!(allowed_in("").iter().all(|s| s.starts_with('[')));
    }

    /// config/README.md holds each section's table exactly as the schema
    /// renders it, and documents no key that does not exist.
    #[test]
    fn readme_documents_every_key_as_the_schema_says() {
        let readme = include_str!("../../config/README.md");
        for s in SECTIONS {
            assert!(readme.contains(&format!("## [{}]\n", s.path)), "config/README.md lacks a heading ## [{}]", s.path);
            let table = markdown_table(s.path);
            assert!(
                readme.contains(&table),
                "config/README.md: the table of [{}] differs from the schema; it should read:\n\n{table}",
                s.path
            );
        }
        for k in SCHEMA {
            assert!(readme.contains(&format!("| `{}` |", k.path)), "config/README.md lacks `{}`", k.path);
        }
        // Rows of the key tables (those under a "| key | unit |" header).
        let mut in_key_table = false;
        for l in readme.lines() {
            in_key_table = (in_key_table && l.starts_with('|')) || l.starts_with("| key | unit |");
            if in_key_table && l.starts_with("| `") {
                let path = l.trim_start_matches("| `").split('`').next().unwrap_or("");
                assert!(find(path).is_some(), "config/README.md documents `{path}`, which is not a key");
            }
        }
    }
}
