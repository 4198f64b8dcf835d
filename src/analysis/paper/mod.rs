//! The paper replication report: one row per quantitative claim of Gong,
//! Li & BaoYin (2009) (MODEL.md §8–9, docs/PAPER.md).
//!
//! Every row holds the paper's value, sailtow's value under one reading
//! chosen a priori (written in the row with the reason it was chosen), a
//! relative tolerance and a verdict computed from those numbers by
//! [`verdict`]. Other readings are informational lines
//! ([`Alternative`]) and never change a verdict.

use super::deflection::{DeflectParams, DeflectSummary, Tow, TowDirection, TowMagnitude, deflect, sweep_m0};
use crate::control::tight::{FieldGains, consistent_b, ring_radius_for_b};
use crate::design::{DisplacedOrbit, eigenvalues, gamma_opt_rad, jacobian_simplified};
use crate::metrics::{Event, EventKind};
use crate::model::constants::{AU_M, G0_M_S2, MU_SUN_M3_S2, OMEGA_EARTH_RAD_S, YEAR_S};
use crate::model::integrate::GbsError;
use crate::model::{Asteroid, KeplerOrbit, Sail, SailState};
use crate::scenario::{DEFAULT_SCENARIO_NAME, DEFAULT_SCENARIO_TOML, ScenarioError, parse_with_overrides};
use crate::sim::{self, Setup, SimObserver};
use crate::tick::TickSink;
use nalgebra::Vector3;
use serde::Serialize;

/// The paper's tight example (§6.3), compiled in.
const TIGHT_SCENARIO_TOML: &str = include_str!("../../../config/tight.toml");

/// How a claim fared ([`verdict`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Within tolerance under the paper's literal statement.
    Reproduced,
    /// Within tolerance under the row's a-priori reading.
    ReproducedUnderReading,
    /// Within tolerance under a reading solved from the paper's own number.
    ExplainedBy,
    /// Outside the tolerance, or not computable.
    NotReproduced,
}

impl ReadingKind {
    /// The JSON word, also used in the table.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Literal => "literal",
            Self::APriori => "a_priori",
            Self::SolvedFromPaper => "solved_from_paper",
            Self::NotComputable => "not_computable",
        }
    }
}

impl Verdict {
    /// The JSON word, also used in the table.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::ReproducedUnderReading => "reproduced_under_reading",
            Self::ExplainedBy => "explained_by",
            Self::NotReproduced => "not_reproduced",
        }
    }
}

/// What the row's computed value rests on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadingKind {
    /// Only what the paper states, in MODEL.md's model.
    Literal,
    /// A choice the paper leaves open, made before looking at the result.
    APriori,
    /// A choice solved from the paper's own number.
    SolvedFromPaper,
    /// The claim is outside sailtow's model: nothing computed.
    NotComputable,
}

/// |computed − paper| / |paper|.
#[must_use]
pub fn rel_err(computed: f64, paper: f64) -> f64 {
    ((computed - paper) / paper).abs()
}

/// The verdict of a row from its numbers alone: not reproduced unless a
/// value was computed and |computed − paper|/|paper| ≤ `tolerance`; then
/// reproduced (literal), reproduced under reading (a priori) or explained
/// by (solved from the paper's number), after the reading's kind.
#[must_use]
pub fn verdict(paper: f64, computed: Option<f64>, tolerance: f64, kind: ReadingKind) -> Verdict {
    match computed {
        Some(c) if rel_err(c, paper) <= tolerance => match kind {
            ReadingKind::Literal => Verdict::Reproduced,
            ReadingKind::APriori => Verdict::ReproducedUnderReading,
            ReadingKind::SolvedFromPaper => Verdict::ExplainedBy,
            ReadingKind::NotComputable => Verdict::NotReproduced,
        },
        _ => Verdict::NotReproduced,
    }
}

/// The relative tolerance a printed figure carries: half a unit of its
/// last significant digit over its value. With a decimal point every
/// printed digit counts ("0.056" → 0.0005/0.056, "95.6" → 0.05/95.6);
/// without one, trailing zeros do not ("2300" → 50/2300, "30" → 5/30,
/// "7" → 0.5/7). Thousands separators are ignored.
///
/// # Panics
/// When `printed` is not a number (a programming error in a row).
#[must_use]
pub fn printed_rtol(printed: &str) -> f64 {
    let s: String = printed.chars().filter(|c| *c != ',').collect();
    let value: f64 = s.parse().expect("a printed number");
    let unit = match s.split_once('.') {
        Some((_, frac)) => 10f64.powi(-(frac.len() as i32)),
        None => {
            let digits = s.trim_start_matches('-');
            let trailing = digits.len() - digits.trim_end_matches('0').len();
            10f64.powi(trailing as i32)
        }
    };
    0.5 * unit / value.abs()
}

/// Another reading, for information only: it never sets a verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Alternative {
    /// The reading.
    pub reading: String,
    /// sailtow's value under it, in the row's unit (None: see `note`).
    pub computed_value: Option<f64>,
    /// What it shows.
    pub note: String,
}

/// One claim of the paper.
#[derive(Debug, Clone, Serialize)]
pub struct PaperRow {
    /// Short identifier.
    pub id: &'static str,
    /// The claim, with where the paper makes it.
    pub claim: &'static str,
    /// The paper's value, in `unit`.
    pub paper_value: f64,
    /// The paper's value as printed.
    pub paper_text: &'static str,
    /// sailtow's value under `reading`, in `unit` (None: not computable).
    pub computed_value: Option<f64>,
    /// Unit of `paper_value` and `computed_value` ("ratio": a pure number).
    pub unit: &'static str,
    /// Relative tolerance on |computed − paper| / |paper|.
    pub tolerance: f64,
    /// Where the tolerance comes from.
    pub tolerance_basis: String,
    /// |computed − paper| / |paper| (None: not computable).
    pub rel_error: Option<f64>,
    /// The verdict, from the numbers above ([`verdict`]).
    pub verdict: Verdict,
    /// The one reading the computed value rests on.
    pub reading: String,
    /// What kind of reading it is.
    pub reading_kind: ReadingKind,
    /// Why this reading, from the paper's text or MODEL.md (not from the result).
    pub reading_basis: String,
    /// What the figure is and how it was computed.
    pub note: String,
    /// Other readings, informational.
    pub alternatives: Vec<Alternative>,
}

/// The parts of a row before its verdict is worked out.
struct RowSpec {
    id: &'static str,
    claim: &'static str,
    paper_value: f64,
    paper_text: &'static str,
    computed_value: Option<f64>,
    unit: &'static str,
    tolerance: f64,
    tolerance_basis: String,
    reading: String,
    reading_kind: ReadingKind,
    reading_basis: String,
    note: String,
    alternatives: Vec<Alternative>,
}

impl RowSpec {
    fn row(self) -> PaperRow {
        let v = verdict(self.paper_value, self.computed_value, self.tolerance, self.reading_kind);
        PaperRow {
            id: self.id,
            claim: self.claim,
            paper_value: self.paper_value,
            paper_text: self.paper_text,
            computed_value: self.computed_value,
            unit: self.unit,
            tolerance: self.tolerance,
            tolerance_basis: self.tolerance_basis,
            rel_error: self.computed_value.map(|c| rel_err(c, self.paper_value)),
            verdict: v,
            reading: self.reading,
            reading_kind: self.reading_kind,
            reading_basis: self.reading_basis,
            note: self.note,
            alternatives: self.alternatives,
        }
    }
}

fn printed_basis(printed: &str) -> String {
    format!("half a unit of the last significant digit of the printed '{printed}'")
}

fn alt(reading: impl Into<String>, computed_value: Option<f64>, note: impl Into<String>) -> Alternative {
    Alternative { reading: reading.into(), computed_value, note: note.into() }
}

/// Failures of the report's computations.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    /// A deflection integration failed.
    #[error(transparent)]
    Gbs(#[from] GbsError),
    /// A compiled-in scenario did not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

// ---------------------------------------------------------------------------
// The a-priori readings, one per example (docs/PAPER.md).

/// Initial mean anomaly of every deflection row [deg]: the paper gives no
/// epoch; sailtow's scenarios start at perihelion (config/*.toml
/// `f0_deg = 0`), so the deflection rows do too.
pub const DEFLECT_M0_DEG: f64 = 0.0;

/// Isp of the station-keeping rows [s]: the paper gives none for the
/// sails; the only Isp its text quotes for a gravity tractor's thruster
/// is 3,000 s (§1, after McInnes 2007), the value of the scenarios' `run.isp_s`.
pub const ISP_S: f64 = 3000.0;

/// Radius of Apophis [m] for Wie's "altitude of 340 m above Apophis"
/// read as height above the surface: the scenarios' `mission.radius_m`.
pub const APOPHIS_RADIUS_M: f64 = 170.0;

/// Seeds of the loose-formation rows (§5.4): the paper shows one random
/// draw; five draws, seeds 1–5, fixed before the rows were written.
pub const LOOSE_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// The paper's six-sail deflection example (230 m / 167 m, γ = 35°, 5 + 3
/// years) under one tow reading and initial mean anomaly.
#[must_use]
pub fn paper_deflect_params(magnitude: TowMagnitude, direction: TowDirection, m0_deg: f64) -> DeflectParams {
    DeflectParams {
        asteroid: Asteroid::apophis(),
        tow: Tow { n_sails: 6, sail: Sail::paper(), rho0_m: 230.0, z0_m: 167.0, magnitude, direction },
        m0_rad: m0_deg.to_radians(),
        tow_s: 5.0 * YEAR_S,
        coast_s: 3.0 * YEAR_S,
        isp_s: Some(ISP_S),
        output_step_s: 10.0 * 86_400.0,
    }
}

/// Wie's (2007) single sail as §2 describes it: 2500 kg, 90 m × 90 m, its
/// centre `d_m` from Apophis' on the Sun-side axis e3, pulling G·m/d².
#[must_use]
pub fn wie_deflect_params(d_m: f64, m0_deg: f64) -> DeflectParams {
    let mut p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, m0_deg);
    p.tow = Tow { n_sails: 1, sail: Sail { side_m: 90.0, ..Sail::paper() }, rho0_m: 0.0, z0_m: d_m, ..p.tow };
    p
}

/// What a tight or loose run leaves for the rows: the avoidance events and
/// the last row (the commands at the final state).
#[derive(Debug, Clone, Default)]
pub struct RunCapture {
    /// Avoidance events (eq 32 switched on for a pair).
    pub avoidance_events: u64,
    /// Time of the last row [s].
    pub t_end_s: f64,
    /// States of the last row.
    pub states: Vec<SailState>,
    /// Commands at the final state.
    pub ctrl: Vec<Vector3<f64>>,
}

impl TickSink for RunCapture {
    fn output(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
        self.t_end_s = t_s;
        self.states = states.to_vec();
        self.ctrl = ctrl.to_vec();
    }
    fn event(&mut self, e: &Event) {
        if e.kind == EventKind::Avoidance {
            self.avoidance_events += 1;
        }
    }
}
impl SimObserver for RunCapture {}

/// Run a compiled-in scenario with overrides in process.
///
/// # Errors
/// When the scenario does not validate.
pub fn run_scenario(toml: &str, name: &str, overrides: &[String]) -> Result<RunCapture, ScenarioError> {
    let s = parse_with_overrides(toml, name, overrides)?;
    let setup = Setup::from_scenario(&s);
    let mut cap = RunCapture::default();
    sim::run(&setup, &mut cap);
    Ok(cap)
}

/// `f` over `items` on `jobs` threads, each taking the next item as it
/// finishes one; results in the order of the items.
fn par_map<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, items.len().max(1)) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(k) else { break };
                    let r = f(item);
                    out.lock().expect("no thread panicked holding it")[k] = Some(r);
                }
            });
        }
    });
    out.into_inner().expect("no thread panicked holding it").into_iter().map(|r| r.expect("every item ran")).collect()
}

/// The loose example's run [s]: two days, as §5.4 shows it.
pub const LOOSE_DURATION_S: f64 = 172_800.0;

/// The tight example's run [s]: one day, as §6.3 shows it.
pub const TIGHT_DURATION_S: f64 = 86_400.0;

/// One in-process run the rows need.
#[derive(Debug, Clone, Copy)]
enum ExampleRun {
    /// The loose example (§5.4, the embedded default scenario, two days)
    /// with this `initial.velocity` and seed.
    Loose(&'static str, u64),
    /// The tight example (§6.3, config/tight.toml, one day) with this b.
    Tight(&'static str),
}

impl ExampleRun {
    fn run(self) -> Result<RunCapture, ScenarioError> {
        match self {
            Self::Loose(velocity, seed) => {
                // §5.4's two days (the scenario file runs the main job's
                // 20000 s).
                let o = [
                    format!("initial.seed={seed}"),
                    format!("initial.velocity={velocity}"),
                    format!("run.duration_s={LOOSE_DURATION_S}"),
                ];
                run_scenario(DEFAULT_SCENARIO_TOML, DEFAULT_SCENARIO_NAME, &o)
            }
            Self::Tight(b) => run_scenario(
                TIGHT_SCENARIO_TOML,
                "config/tight.toml (compiled in)",
                &[format!("controller.tight.b={b}"), format!("run.duration_s={TIGHT_DURATION_S}")],
            ),
        }
    }
}

/// The loose example (§5.4, the embedded default scenario, two days) with
/// `initial.velocity = velocity` for each seed, on `jobs` threads:
/// the avoidance events of each run, in the order of the seeds.
///
/// # Errors
/// When the scenario does not validate.
pub fn loose_avoidance_events(velocity: &'static str, seeds: &[u64], jobs: usize) -> Result<Vec<u64>, ScenarioError> {
    par_map(seeds, jobs, |seed| ExampleRun::Loose(velocity, *seed).run().map(|r| r.avoidance_events))
        .into_iter()
        .collect()
}

/// The median of counts (the mean of the middle two for an even number).
#[must_use]
pub fn median(counts: &[u64]) -> f64 {
    let mut v: Vec<f64> = counts.iter().map(|c| *c as f64).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The steady control the paper predicts (§6.3, §7, MODEL.md §9): the
/// asteroid's z pull on the design orbit minus the SRP at `t_s` from
/// perihelion, f_c0 − a_s(t) = μa z0/r0³ − β μs cos²γ/R(t)² [m/s²].
#[must_use]
pub fn steady_fz_m_s2(rho0_m: f64, z0_m: f64, t_s: f64) -> f64 {
    let ast = Asteroid::apophis();
    let orbit = DisplacedOrbit { rho0_m, z0_m, mu_a_m3_s2: ast.mu_m3_s2() };
    let r_sun = KeplerOrbit::new(ast.elements, MU_SUN_M3_S2, 0.0).state_at(t_s).0.norm();
    orbit.fc0_m_s2() - Sail::paper().srp_accel_m_s2(r_sun)
}

/// What the rows share, computed once.
struct Inputs {
    sweep_step_deg: f64,
    jobs: usize,
    mu: f64,
    /// The six-sail example under the a-priori reading (physical tow, m0 = 0°).
    six: DeflectSummary,
    /// The same tow over the initial mean anomaly (informational ranges).
    six_sweep: Vec<DeflectSummary>,
    /// Wie's sail under the a-priori reading (centre 510 m, m0 = 0°).
    wie: DeflectSummary,
    /// The tight example with the paper's b.
    tight: RunCapture,
    /// The tight example with the b of eq 41.
    tight_consistent: RunCapture,
    /// Avoidance events of the loose example per seed of [`LOOSE_SEEDS`],
    /// zero initial velocity (the literal reading).
    loose_literal: Vec<u64>,
    /// The same with the drift-free initial velocity.
    loose_drift_free: Vec<u64>,
}

impl Inputs {
    fn new(sweep_step_deg: f64, jobs: usize) -> Result<Self, PaperError> {
        let mu = Asteroid::apophis().mu_m3_s2();
        let physical = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, DEFLECT_M0_DEG);
        let six = deflect(&physical)?.summary;
        let six_sweep = sweep_m0(&physical, sweep_step_deg, jobs)?;
        let wie = deflect(&wie_deflect_params(340.0 + APOPHIS_RADIUS_M, DEFLECT_M0_DEG))?.summary;
        // The in-process runs, the longest first, on every thread.
        let mut runs = vec![ExampleRun::Tight("0.0171"), ExampleRun::Tight("consistent")];
        for velocity in ["zero", "drift_free"] {
            runs.extend(LOOSE_SEEDS.iter().map(|s| ExampleRun::Loose(velocity, *s)));
        }
        let mut done = par_map(&runs, jobs, |r| r.run()).into_iter().collect::<Result<Vec<_>, _>>()?.into_iter();
        let mut take = || done.next().expect("one capture per run");
        let (tight, tight_consistent) = (take(), take());
        let n = LOOSE_SEEDS.len();
        let loose_literal = (0..n).map(|_| take().avoidance_events).collect();
        let loose_drift_free = (0..n).map(|_| take().avoidance_events).collect();
        Ok(Self {
            sweep_step_deg,
            jobs,
            mu,
            six,
            six_sweep,
            wie,
            tight,
            tight_consistent,
            loose_literal,
            loose_drift_free,
        })
    }
}

/// One row of the report, from the shared inputs.
type Claim = fn(&Inputs) -> Result<PaperRow, PaperError>;

/// The report: one row per quantitative claim of the paper, in the
/// paper's order (docs/PAPER.md lists them).
const CLAIMS: [Claim; 28] = [
    standoff_energy_row,
    sail_impact_velocity_row,
    solar_collector_row,
    mcinnes_tractor_row,
    mcinnes_propellant_450_row,
    mcinnes_propellant_3000_row,
    wie_attitude_propellant_row,
    srp_force_row,
    srp_cancels_gravity_row,
    deflection_5y_row,
    dv_5y_row,
    deflection_8y_row,
    ratio_to_wie_row,
    wie_single_sail_row,
    propellant_row,
    propellant_per_year_row,
    gamma_opt_row,
    eq4_row,
    omega3_ratio_row,
    eq19_row,
    eq20_row,
    eq31_row,
    loose_jumps_row,
    tight_b_row,
    tight_ring_radius_row,
    steady_control_z_row,
    steady_control_along_z_row,
    linear_in_sails_row,
];

/// Build the replication report. `sweep_step_deg` is the spacing of the
/// initial mean anomalies of the informational m0 ranges; `jobs` threads
/// share the sweeps and the loose runs.
///
/// # Errors
/// When a deflection integration fails or a compiled-in scenario does not validate.
pub fn replication_report(sweep_step_deg: f64, jobs: usize) -> Result<Vec<PaperRow>, PaperError> {
    let inputs = Inputs::new(sweep_step_deg, jobs)?;
    CLAIMS.iter().map(|claim| claim(&inputs)).collect()
}

// ---------------------------------------------------------------------------
// §1: figures the paper quotes from other work.

fn outside_model(
    id: &'static str,
    claim: &'static str,
    paper_value: f64,
    paper_text: &'static str,
    unit: &'static str,
    why: &str,
) -> PaperRow {
    RowSpec {
        id,
        claim,
        paper_value,
        paper_text,
        computed_value: None,
        unit,
        tolerance: printed_rtol(paper_text),
        tolerance_basis: printed_basis(paper_text),
        reading: "none".into(),
        reading_kind: ReadingKind::NotComputable,
        reading_basis: "the claim is another work's result; the paper gives none of its model".into(),
        note: format!("not computed: {why}"),
        alternatives: Vec::new(),
    }
    .row()
}

/// §1 (Ahrens & Harris 1992): a stand-off blast needs 0.01–0.1 kton for
/// 1 cm/s on a 100 m asteroid.
fn standoff_energy_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    Ok(outside_model(
        "standoff_energy",
        "§1 (Ahrens & Harris 1992): 1 cm/s for a 100 m asteroid needs about 0.01–0.1 kton of stand-off blast",
        0.1,
        "0.1",
        "kton",
        "nuclear stand-off ablation is not in sailtow's model",
    ))
}

/// §1 (McInnes 2004): a retrograde sail impacts at up to 60 km/s.
fn sail_impact_velocity_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    Ok(outside_model(
        "sail_impact_velocity",
        "§1 (McInnes 2004): a sail on a retrograde orbit impacts at as much as 60 km/s",
        60.0,
        "60",
        "km/s",
        "heliocentric sail trajectories are not in sailtow's model",
    ))
}

/// §1 (Melosh 1993): a 0.5 km collector for a year deflects a 2.2 km asteroid.
fn solar_collector_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    Ok(outside_model(
        "solar_collector",
        "§1 (Melosh 1993): a 0.5 km solar collector for a year can deflect an asteroid up to 2.2 km across",
        2.2,
        "2.2",
        "km",
        "surface vaporisation is not in sailtow's model",
    ))
}

/// §1 (McInnes 2007): a 20 t tractor for a year, 20 years of lead time,
/// deflects a ~200 m asteroid.
fn mcinnes_tractor_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    Ok(outside_model(
        "mcinnes_tractor",
        "§1 (McInnes 2007): a 20 t tractor hovering a year deflects a ~200 m asteroid given ~20 years of lead time",
        20.0,
        "20",
        "t",
        "the paper gives neither the asteroid's mass nor the miss distance the claim counts as a deflection",
    ))
}

/// Propellant of a thruster of constant force F for time T: F·T/(Isp g0) [kg].
#[must_use]
pub fn propellant_constant_thrust_kg(force_n: f64, time_s: f64, isp_s: f64) -> f64 {
    force_n * time_s / (isp_s * G0_M_S2)
}

/// §1 (McInnes 2007): about 7 t of propellant a year at 1 N, Isp = 450 s.
fn mcinnes_propellant_450_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let kg = propellant_constant_thrust_kg(1.0, YEAR_S, 450.0);
    Ok(RowSpec {
        id: "mcinnes_propellant_450",
        claim: "§1 (McInnes 2007): about 7 t of propellant for a year of hovering at 1 N with Isp = 450 s",
        paper_value: 7.0,
        paper_text: "7",
        computed_value: Some(kg * 1e-3),
        unit: "t",
        tolerance: printed_rtol("7"),
        tolerance_basis: printed_basis("7"),
        reading: "none: m = F·T/(Isp·g0), F = 1 N, T = 1 Julian year".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "every input is in the sentence; the propellant is small against the tractor's 20 t, so the \
                        mass flow F/(Isp g0) is constant"
            .into(),
        note: format!("{kg:.0} kg"),
        alternatives: Vec::new(),
    }
    .row())
}

/// §1 (McInnes 2007): about 1 t at Isp = 3000 s.
fn mcinnes_propellant_3000_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let kg = propellant_constant_thrust_kg(1.0, YEAR_S, 3000.0);
    Ok(RowSpec {
        id: "mcinnes_propellant_3000",
        claim: "§1 (McInnes 2007): the propellant falls to about 1 t with Isp = 3,000 s",
        paper_value: 1.0,
        paper_text: "1",
        computed_value: Some(kg * 1e-3),
        unit: "t",
        tolerance: printed_rtol("1"),
        tolerance_basis: printed_basis("1"),
        reading: "none: m = F·T/(Isp·g0), F = 1 N, T = 1 Julian year".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "every input is in the sentence".into(),
        note: format!("{kg:.0} kg"),
        alternatives: Vec::new(),
    }
    .row())
}

/// §1 (Wie 2007): the attitude control of an SRP-balanced sail takes
/// several kilograms of propellant a year.
fn wie_attitude_propellant_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    Ok(outside_model(
        "wie_attitude_propellant",
        "§1 (Wie 2007): only attitude control is needed, about several kilograms of propellant a year",
        5.0,
        "5",
        "kg/yr",
        "sailtow has no attitude dynamics (the sail normal is fixed along z, MODEL.md §3); 'several' is read as 5",
    ))
}

// ---------------------------------------------------------------------------
// §2: deflection capability.

/// §2: "A 100 m sail will generate a solar thrust of about 0.056 N".
fn srp_force_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let sail = Sail::paper();
    let at_1au = sail.srp_force_n(AU_M);
    let at_a = sail.srp_force_n(Asteroid::apophis().elements.a_m);
    let normal = Sail { gamma_rad: 0.0, ..sail }.srp_force_n(AU_M);
    let eta = 0.056 / at_1au;
    Ok(RowSpec {
        id: "srp_force",
        claim: "§2: a 100 m sail generates a solar thrust of about 0.056 N",
        paper_value: 0.056,
        paper_text: "0.056",
        computed_value: Some(at_1au),
        unit: "N",
        tolerance: printed_rtol("0.056"),
        tolerance_basis: printed_basis("0.056"),
        reading: "ideal flat sail, F = 2·P0·A·cos²γ at R = 1 AU, γ = 35°".into(),
        reading_kind: ReadingKind::APriori,
        reading_basis: "the sentence names no distance; P0 is the 1 AU pressure (MODEL.md §1) and every sail of the \
                        paper is at γ = 35° (§3); MODEL.md §4's sail is ideal"
            .into(),
        note: "the SRP force along the sail normal (MODEL.md §4)".into(),
        alternatives: vec![
            alt("at R = a = 0.92239 AU (P at the asteroid's distance, §3)", Some(at_a), ""),
            alt("at 1 AU, normal incidence (γ = 0)", Some(normal), ""),
            alt(
                "sail efficiency η solved from 0.056 N",
                None,
                format!("η = {eta:.3}: explained_by, not a verdict; the paper states no efficiency"),
            ),
        ],
    }
    .row())
}

/// §2: the 0.056 N cancels the gravity on a 2500 kg sail at ρ0 = 197 m,
/// z0 = 200 m: m·f_c0 (eq 12).
fn srp_cancels_gravity_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let o = DisplacedOrbit { rho0_m: 197.0, z0_m: 200.0, mu_a_m3_s2: inp.mu };
    let f = Sail::paper().mass_kg * o.fc0_m_s2();
    Ok(RowSpec {
        id: "srp_cancels_gravity",
        claim: "§2: 0.056 N cancels the gravity on a 2,500 kg sail on the 197 m radius, 200 m displacement orbit",
        paper_value: 0.056,
        paper_text: "0.056",
        computed_value: Some(f),
        unit: "N",
        tolerance: printed_rtol("0.056"),
        tolerance_basis: printed_basis("0.056"),
        reading: "none: m·f_c0 with f_c0 = μa z0/r0³ (eq 12), μa = G·4.7e10 kg".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "every input is in the sentence and §1".into(),
        note: "the z gravity the SRP must cancel on that orbit".into(),
        alternatives: Vec::new(),
    }
    .row())
}

/// The common a-priori reading of the six-sail example's rows.
fn six_sail_reading() -> String {
    format!("physical tow N·G·m·z0/r0³ along e3 (zgrav/vector), m0 = {DEFLECT_M0_DEG}°, Isp = {ISP_S} s")
}

fn six_sail_basis() -> String {
    "MODEL.md §8 calls the net z pull along e3 the physical model; the paper gives no epoch, and sailtow's \
     scenarios start at perihelion (m0 = 0°); Isp: the 3,000 s the paper quotes in §1"
        .into()
}

/// The range of a figure over the initial mean anomaly, as an alternative.
fn m0_range(
    sweep: &[DeflectSummary],
    step_deg: f64,
    (scale, unit): (f64, &str),
    fig: fn(&DeflectSummary) -> f64,
) -> Alternative {
    let (lo, hi) = sweep.iter().map(fig).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    alt(
        format!("same tow, m0 over 0–360° in {step_deg}° steps"),
        None,
        format!("{:.4} to {:.4} {unit}", lo * scale, hi * scale),
    )
}

/// The six-sail figure under other tow readings at the same m0.
fn tow_alternatives(scale: f64, fig: fn(&DeflectSummary) -> f64) -> Result<Vec<Alternative>, PaperError> {
    let mut out = Vec::new();
    for (m, d) in [
        (TowMagnitude::Zgrav, TowDirection::AlongSin),
        (TowMagnitude::Gravmag, TowDirection::Vector),
        (TowMagnitude::Srp, TowDirection::Vector),
    ] {
        let s = deflect(&paper_deflect_params(m, d, DEFLECT_M0_DEG))?.summary;
        out.push(alt(format!("tow {m}/{d}, m0 = {DEFLECT_M0_DEG}°"), Some(fig(&s) * scale), ""));
    }
    Ok(out)
}

/// §2, Fig. 2b: 95.6 km after 5 years of towing.
fn deflection_5y_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let fig: fn(&DeflectSummary) -> f64 = |s| s.deflection_tow_end_m;
    let mut alternatives = vec![m0_range(&inp.six_sweep, inp.sweep_step_deg, (1e-3, "km"), fig)];
    alternatives.extend(tow_alternatives(1e-3, fig)?);
    Ok(RowSpec {
        id: "deflection_5y",
        claim: "§2, Fig. 2b: six 2,500 kg sails on the 230 m / 167 m orbit deflect Apophis by 95.6 km in 5 years",
        paper_value: 95.6,
        paper_text: "95.6",
        computed_value: Some(fig(&inp.six) * 1e-3),
        unit: "km",
        tolerance: printed_rtol("95.6"),
        tolerance_basis: printed_basis("95.6"),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: six_sail_basis(),
        note: "|Δr| of the towed orbit from the untowed one at the end of the tow (Encke integration)".into(),
        alternatives,
    }
    .row())
}

/// §2, Fig. 2c: about 2.453 mm/s after 5 years.
fn dv_5y_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let fig: fn(&DeflectSummary) -> f64 = |s| s.dv_tow_end_m_s;
    let mut alternatives = vec![
        alt("∫a·v̂ dt over the tow (same tow)", Some(inp.six.int_at_tow_end_m_s * 1e3), ""),
        alt(
            "3∫a·v̂ dt, the linearised along-track drift rate (same tow)",
            Some(inp.six.three_int_at_tow_end_m_s * 1e3),
            "MODEL.md §8 found this reading by matching 2.453 mm/s: an explained_by reading, not a verdict",
        ),
        m0_range(&inp.six_sweep, inp.sweep_step_deg, (1e3, "mm/s"), fig),
    ];
    alternatives.extend(tow_alternatives(1e3, fig)?);
    Ok(RowSpec {
        id: "dv_5y",
        claim: "§2, Fig. 2c: the 5-year tow gives a velocity increment of about 2.453 mm/s",
        paper_value: 2.453,
        paper_text: "2.453",
        computed_value: Some(fig(&inp.six) * 1e3),
        unit: "mm/s",
        tolerance: printed_rtol("2.453"),
        tolerance_basis: printed_basis("2.453"),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: format!(
            "{}; 'velocity increment' is read as |Δv| of the towed orbit from the untowed one",
            six_sail_basis()
        ),
        note: "|Δv| at the end of the tow".into(),
        alternatives,
    }
    .row())
}

/// §2: 328.14 km after 3 more years of coasting.
fn deflection_8y_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let fig: fn(&DeflectSummary) -> f64 = |s| s.deflection_end_m;
    let linear = 95.6 + 2.453e-3 * 3.0 * YEAR_S * 1e-3;
    let mut alternatives = vec![
        alt(
            "the paper's 95.6 km + 2.453 mm/s × 3 years (a linear coast)",
            Some(linear),
            "built from the paper's own figures: explained_by, not a verdict",
        ),
        m0_range(&inp.six_sweep, inp.sweep_step_deg, (1e-3, "km"), fig),
    ];
    alternatives.extend(tow_alternatives(1e-3, fig)?);
    Ok(RowSpec {
        id: "deflection_8y",
        claim: "§2: an additional 3-year coast brings the deflection to 328.14 km",
        paper_value: 328.14,
        paper_text: "328.14",
        computed_value: Some(fig(&inp.six) * 1e-3),
        unit: "km",
        tolerance: printed_rtol("328.14"),
        tolerance_basis: printed_basis("328.14"),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: six_sail_basis(),
        note: "|Δr| at the end of the coast".into(),
        alternatives,
    }
    .row())
}

fn wie_reading() -> String {
    format!(
        "one 90 m, 2500 kg sail, centre {} m from Apophis' (340 m above a {APOPHIS_RADIUS_M} m radius) on e3, pull \
         G·m/d²; m0 = {DEFLECT_M0_DEG}°",
        340.0 + APOPHIS_RADIUS_M
    )
}

fn wie_basis() -> String {
    "'altitude' is height above the surface; Apophis' radius is the scenarios' mission.radius_m; Wie's sail is \
     tilted by the same γ = 35°; m0 as the six-sail rows"
        .into()
}

/// §2: about 10 times Wie's single sail.
fn ratio_to_wie_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let ratio = inp.six.deflection_end_m / inp.wie.deflection_end_m;
    Ok(RowSpec {
        id: "ratio_to_wie",
        claim: "§2: the six-sail deflection after 5 + 3 years is about 10 times that of Wie's single sail",
        paper_value: 10.0,
        paper_text: "10",
        computed_value: Some(ratio),
        unit: "ratio",
        tolerance: printed_rtol("10"),
        tolerance_basis: printed_basis("10"),
        reading: format!("{}; {}", six_sail_reading(), wie_reading()),
        reading_kind: ReadingKind::APriori,
        reading_basis: format!("{}; {}", six_sail_basis(), wie_basis()),
        note: "deflection_8y over wie_single_sail".into(),
        alternatives: vec![alt("the paper's own 328.14 km / 30 km", Some(328.14 / 30.0), "")],
    }
    .row())
}

/// §2: Wie's single sail, 30 km after 5 + 3 years.
fn wie_single_sail_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let fig: fn(&DeflectSummary) -> f64 = |s| s.deflection_end_m;
    let centre340 = deflect(&wie_deflect_params(340.0, DEFLECT_M0_DEG))?.summary;
    Ok(RowSpec {
        id: "wie_single_sail",
        claim: "§2 (Wie 2007): a 90 m, 2,500 kg sail hovering 340 m above Apophis, 5 years of tow and 3 of coast: 30 km",
        paper_value: 30.0,
        paper_text: "30",
        computed_value: Some(fig(&inp.wie) * 1e-3),
        unit: "km",
        tolerance: printed_rtol("30"),
        tolerance_basis: printed_basis("30"),
        reading: wie_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: wie_basis(),
        note: "|Δr| at the end of the coast".into(),
        alternatives: vec![
            alt("centre distance 340 m", Some(fig(&centre340) * 1e-3), ""),
            m0_range(
                &sweep_m0(&wie_deflect_params(340.0 + APOPHIS_RADIUS_M, 0.0), inp.sweep_step_deg, inp.jobs)?,
                inp.sweep_step_deg,
                (1e-3, "km"),
                fig,
            ),
        ],
    }
    .row())
}

/// §2, Fig. 2d: about 90 kg per sail for 5 years of station keeping.
fn propellant_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let imp = inp.six.impulse_per_sail_n_s;
    let kg = imp / (ISP_S * G0_M_S2);
    let isp_90 = imp / (90.0 * G0_M_S2);
    Ok(RowSpec {
        id: "propellant",
        claim: "§2, Fig. 2d: about 90 kg of propellant per sail for 5 years of station keeping",
        paper_value: 90.0,
        paper_text: "90",
        computed_value: Some(kg),
        unit: "kg",
        tolerance: printed_rtol("90"),
        tolerance_basis: printed_basis("90"),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: six_sail_basis(),
        note: format!("m∫|f_c0 − a_s(t)| dt = {imp:.4e} N s per sail over 5 years, over Isp·g0"),
        alternatives: vec![alt(
            "Isp solved from 90 kg",
            None,
            format!("Isp = {isp_90:.0} s: explained_by, not a verdict; the paper gives no Isp"),
        )],
    }
    .row())
}

/// §2: "about 15 kg every year".
fn propellant_per_year_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let kg_per_year = inp.six.impulse_per_sail_n_s / (ISP_S * G0_M_S2) / 5.0;
    Ok(RowSpec {
        id: "propellant_per_year",
        claim: "§2: about 15 kg of propellant per sail every year",
        paper_value: 15.0,
        paper_text: "15",
        computed_value: Some(kg_per_year),
        unit: "kg/yr",
        tolerance: printed_rtol("15"),
        tolerance_basis: printed_basis("15"),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: six_sail_basis(),
        note: "the 5-year propellant over 5".into(),
        alternatives: vec![alt("the paper's own 90 kg / 5 years", Some(18.0), "the paper's two figures disagree")],
    }
    .row())
}

// ---------------------------------------------------------------------------
// §3–5: dynamics, displaced orbit, stability.

/// §3: 2PA cos²γ sin γ is largest at γ ≈ 35°.
fn gamma_opt_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let g = gamma_opt_rad().to_degrees();
    Ok(RowSpec {
        id: "gamma_opt",
        claim: "§3: the along-track thrust 2PA cos²γ sin γ is largest at γ ≈ 35°",
        paper_value: 35.0,
        paper_text: "35",
        computed_value: Some(g),
        unit: "deg",
        tolerance: printed_rtol("35"),
        tolerance_basis: printed_basis("35"),
        reading: "none: d/dγ (cos²γ sin γ) = 0".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "the function is in the sentence".into(),
        note: "tan γ = 1/√2".into(),
        alternatives: Vec::new(),
    }
    .row())
}

/// f̈ by central differences of eq 3 along the Kepler orbit at mean anomaly
/// `m_rad` (step `h_s`), and eq 4 with the power `p` on (1 + e cos f).
#[must_use]
pub fn eq4_check(m_rad: f64, p: i32) -> (f64, f64) {
    let ast = Asteroid::apophis();
    let orbit = KeplerOrbit::new(ast.elements, MU_SUN_M3_S2, m_rad);
    let (e, n) = (ast.elements.e, orbit.n_rad_s);
    let fdot = |t: f64| {
        let f = orbit.true_anomaly(t);
        n * (1.0 + e * f.cos()).powi(2) / (1.0 - e * e).powf(1.5)
    };
    let h = 600.0;
    let numeric = (fdot(h) - fdot(-h)) / (2.0 * h);
    let f = orbit.true_anomaly(0.0);
    let printed = -2.0 * n * n * e * f.sin() * (1.0 + e * f.cos()).powi(p) / (1.0 - e * e).powi(3);
    (numeric, printed)
}

/// §3, eq 4: f̈ as printed (power 4 on 1 + e cos f) against eq 3 differentiated.
fn eq4_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    // Where sin f ≠ 0 and cos f ≠ 0 the power on (1 + e cos f) shows.
    let m = 60f64.to_radians();
    let (numeric, printed4) = eq4_check(m, 4);
    let (_, printed3) = eq4_check(m, 3);
    Ok(RowSpec {
        id: "eq4",
        claim: "§3, eq 4: f̈ = −2n² e sin f (1 + e cos f)⁴ / (1 − e²)³ (as printed), the derivative of eq 3",
        paper_value: printed4,
        paper_text: "eq 4",
        computed_value: Some(numeric),
        unit: "rad/s²",
        tolerance: 1e-6,
        tolerance_basis: "an identity; central differences of eq 3 (h = 600 s) are good to ~1e-9".into(),
        reading: "none: Apophis' orbit at mean anomaly 60°".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "any point with sin f ≠ 0 and cos f ≠ 0 tests the power; 60° fixed before computing".into(),
        note: "the paper value is eq 4 evaluated as printed; the computed value is dḟ/dt of eq 3".into(),
        alternatives: vec![alt(
            "eq 4 with the power 3 (MODEL.md §2)",
            Some(printed3),
            format!("relative difference from dḟ/dt {:.1e}", rel_err(printed3, numeric)),
        )],
    }
    .row())
}

/// §4: ω3/ωE is about 2,300 for ρ0 = 197 m, z0 = 200 m.
fn omega3_ratio_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let w = |rho: f64, z: f64| DisplacedOrbit { rho0_m: rho, z0_m: z, mu_a_m3_s2: inp.mu }.omega3_rad_s();
    let lit = w(197.0, 200.0) / OMEGA_EARTH_RAD_S;
    let alt146 = w(197.0, 146.0) / OMEGA_EARTH_RAD_S;
    Ok(RowSpec {
        id: "omega3_ratio",
        claim: "§4: ω3/ωE is about 2,300 for the displaced orbit of ρ0 = 197 m and z0 = 200 m",
        paper_value: 2300.0,
        paper_text: "2,300",
        computed_value: Some(lit),
        unit: "ratio",
        tolerance: printed_rtol("2,300"),
        tolerance_basis: printed_basis("2,300"),
        reading: "none: eq 11 with μa = G·4.7e10 kg, ωE = 2π / Julian year".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "every input is in the sentence, ωE in the list of symbols".into(),
        note: "ω3 = √(μa/r0³)".into(),
        alternatives: vec![alt(
            "z0 = 146 m (the §5.4 displacement)",
            Some(alt146),
            "found by searching for 2,300: explained_by, not a verdict",
        )],
    }
    .row())
}

/// The displaced orbit of §5.4 (ρ0 = 206 m, z0 = 146 m), whose
/// linearisation rows eq19 and eq31 check.
fn example_orbit(mu: f64) -> DisplacedOrbit {
    DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: mu }
}

/// §5.1, eq 19: λ² = ω3²(−1 ± 3 cos ϑ); about the §5.4 orbit (cos ϑ >
/// 1/3) the real root √(3 cos ϑ − 1) ω3, against the eigenvalues of the
/// finite-difference Jacobian of eqs 17/18.
fn eq19_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let o = example_orbit(inp.mu);
    let w3 = o.omega3_rad_s();
    let paper = (3.0 * o.z0_m / o.r0_m() - 1.0).sqrt();
    let numeric =
        eigenvalues(&jacobian_simplified(&o, None), &o).iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max) / w3;
    Ok(RowSpec {
        id: "eq19",
        claim: "§5.1, eq 19: about (ρ0, 0, z0) the uncontrolled roots are λ² = ω3²(−1 ± 3 cos ϑ)",
        paper_value: paper,
        paper_text: "eq 19",
        computed_value: Some(numeric),
        unit: "ω3",
        tolerance: 1e-6,
        tolerance_basis: "an exact relation; the Richardson-extrapolated Jacobian is good to ~1e-9".into(),
        reading: "none: eqs 17/18 linearised about (206 m, 0, 146 m) with a_s = f_c0 (circular orbit, §5.1)".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "§5.1 states the circular-orbit linearisation; the §5.4 orbit is the paper's example".into(),
        note: "the largest real part: the paper value is √(3 cos ϑ − 1) from eq 19, the computed value the \
               eigenvalues of the numerical Jacobian of the nonlinear equations"
            .into(),
        alternatives: Vec::new(),
    }
    .row())
}

/// The natural stability boundary in ρ0 for displacement `z0_m` (eq 20):
/// 60 bisections on [50, 2000] m of "some eigenvalue of the numerical
/// Jacobian has real part > 1e-3 ω3"; the stable end.
#[must_use]
pub fn stability_boundary_rho0_m(z0_m: f64, mu: f64) -> f64 {
    let unstable = |rho: f64| {
        let o = DisplacedOrbit { rho0_m: rho, z0_m, mu_a_m3_s2: mu };
        let w = o.omega3_rad_s();
        eigenvalues(&jacobian_simplified(&o, None), &o).iter().any(|l| l.re > 1e-3 * w)
    };
    let (mut lo, mut hi) = (50.0, 2000.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// §5.1, eq 20: naturally stable only if ρ0 ≥ 2√2 z0.
fn eq20_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let z0 = 146.0;
    Ok(RowSpec {
        id: "eq20",
        claim: "§5.1, eq 20: the displaced orbit is naturally stable only if ρ0 ≥ 2√2 z0 (z0 = 146 m)",
        paper_value: 2.0 * 2f64.sqrt() * z0,
        paper_text: "eq 20",
        computed_value: Some(stability_boundary_rho0_m(z0, inp.mu)),
        unit: "m",
        tolerance: 1e-5,
        tolerance_basis: "an exact relation; the bisection's threshold (real part > 1e-3 ω3) moves the boundary by \
                          ~1e-6"
            .into(),
        reading: "none: the smallest ρ0 whose numerical Jacobian has no eigenvalue with real part > 1e-3 ω3".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "eq 20 is the boundary of eq 19's real roots".into(),
        note: "paper value 2√2·146 m".into(),
        alternatives: Vec::new(),
    }
    .row())
}

/// §5.2, eq 31: with eq 29 and λz = ω3 the in-plane pair is
/// ±i√(4 − 3 sin²ϑ) ω3.
fn eq31_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let o = example_orbit(inp.mu);
    let w3 = o.omega3_rad_s();
    let paper = (4.0 - 3.0 * (o.rho0_m / o.r0_m()).powi(2)).sqrt();
    let eig = eigenvalues(&jacobian_simplified(&o, Some(w3)), &o);
    let numeric = eig.iter().map(|l| l.im.abs()).fold(0.0, f64::max) / w3;
    let damping = eig.iter().map(|l| l.re).fold(f64::INFINITY, f64::min) / w3;
    Ok(RowSpec {
        id: "eq31",
        claim: "§5.2, eq 31: with eq 29 and λz = ω3 the eigenvalues are −ω3 (double) and ±i√(4 − 3 sin²ϑ) ω3",
        paper_value: paper,
        paper_text: "eq 31",
        computed_value: Some(numeric),
        unit: "ω3",
        tolerance: 1e-6,
        tolerance_basis: "an exact relation; the Richardson-extrapolated Jacobian is good to ~1e-9".into(),
        reading: "none: eqs 28/29 linearised about (206 m, 0, 146 m), λz = ω3".into(),
        reading_kind: ReadingKind::Literal,
        reading_basis: "§5.2 states λz = ω3; the §5.4 orbit is the paper's example".into(),
        note: format!(
            "the in-plane frequency; the most negative real part is {damping:.6} ω3 (the paper's −ω3), and a double \
             zero (drift along the orbit) that the paper's dimension reduction removes"
        ),
        alternatives: Vec::new(),
    }
    .row())
}

/// §5.4: "one sail jumps once from the plane to avoid the collision;
/// other sails vibrate … without any collision warning".
fn loose_jumps_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let (literal, drift_free) = (&inp.loose_literal, &inp.loose_drift_free);
    Ok(RowSpec {
        id: "loose_jumps",
        claim: "§5.4, Fig. 5: in the loose example one sail jumps once out of the plane; the others never trigger \
                avoidance",
        paper_value: 1.0,
        paper_text: "1",
        computed_value: Some(median(literal)),
        unit: "events",
        tolerance: 0.0,
        tolerance_basis: "a count".into(),
        reading: format!(
            "the loose example (embedded scenario: full dynamics, 2 days), zero initial velocity (the literal \
             reading), median over seeds {LOOSE_SEEDS:?}"
        ),
        reading_kind: ReadingKind::APriori,
        reading_basis: "MODEL.md §6: zero velocity in oxyz is the literal reading of §5.4's unstated velocity; the \
                        duration is the scenario's own; one jump = one pair entering d < L (eq 32)"
            .into(),
        note: format!("avoidance events per seed: {literal:?}"),
        alternatives: vec![alt(
            "drift-free initial velocity (MODEL.md §6), same seeds",
            Some(median(drift_free)),
            format!("avoidance events per seed: {drift_free:?}"),
        )],
    }
    .row())
}

// ---------------------------------------------------------------------------
// §6–7: tight formation, conclusions.

fn paper_gains(p: f64) -> FieldGains {
    FieldGains { c: 0.01, d: 0.03, b: 0.0171, k_a: 4e5, k_d: 3e4, p }
}

/// §6.3: b = 0.0171 makes the hexagon at ρ0 = 206 m an equilibrium (eq 41).
fn tight_b_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let b2 = consistent_b(6, 206.0, 146.0, &paper_gains(2.0));
    let b1 = consistent_b(6, 206.0, 146.0, &paper_gains(1.0));
    Ok(RowSpec {
        id: "tight_b",
        claim: "§6.3: kA = 4e5, kD = 3e4, c = 0.01, d = 0.03, b = 0.0171 make the hexagon at ρ0 = 206 m, z0 = 146 m \
                an equilibrium (eq 41)",
        paper_value: 0.0171,
        paper_text: "0.0171",
        computed_value: Some(b2),
        unit: "1/s",
        tolerance: printed_rtol("0.0171"),
        tolerance_basis: printed_basis("0.0171"),
        reading: "p = 2 in eq 39".into(),
        reading_kind: ReadingKind::APriori,
        reading_basis: "MODEL.md §7: with kA = 4e5 m² only p = 2 shapes anything at 200 m spacings".into(),
        note: "the b that solves g(ξ, ξ, λ) = 0 for the regular hexagon (g is linear in b)".into(),
        alternatives: vec![alt("p = 1 as printed in the dump", Some(b1), "")],
    }
    .row())
}

/// §6.3: with the paper's gains the ring settles at ρ0 = 206 m.
fn tight_ring_radius_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let rho = ring_radius_for_b(6, 206.0, 146.0, &paper_gains(2.0));
    Ok(RowSpec {
        id: "tight_ring_radius",
        claim: "§6.3, Fig. 6: with those gains the sails converge to the hexagon of ρ0 = 206 m",
        paper_value: 206.0,
        paper_text: "206",
        computed_value: rho,
        unit: "m",
        tolerance: printed_rtol("206"),
        tolerance_basis: printed_basis("206"),
        reading: "p = 2 in eq 39; b = 0.0171".into(),
        reading_kind: ReadingKind::APriori,
        reading_basis: "MODEL.md §7 (p = 2)".into(),
        note: "the radius at which the regular hexagon is an equilibrium of the field (eq 40) with the paper's b"
            .into(),
        alternatives: Vec::new(),
    }
    .row())
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n as f64
}

/// §6.3 and §7: the steady control is the difference between the
/// asteroid's pull and the SRP.
fn steady_control_z_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let t = &inp.tight;
    let fz = mean(t.ctrl.iter().map(|u| u.z));
    let paper = steady_fz_m_s2(206.0, 146.0, t.t_end_s);
    let fz_c = mean(inp.tight_consistent.ctrl.iter().map(|u| u.z));
    Ok(RowSpec {
        id: "steady_control_z",
        claim: "§6.3, §7: the steady control converges to the difference between the asteroid's gravity and the SRP, \
                f_c0 − a_s(t)",
        paper_value: paper * 1e6,
        paper_text: "f_c0 − a_s",
        computed_value: Some(fz * 1e6),
        unit: "µm/s²",
        tolerance: 0.01,
        tolerance_basis: "'converge to the same value': 1 %, stated here".into(),
        reading: "the tight example (config/tight.toml: full dynamics, 1 day from perihelion) with the paper's b = \
                  0.0171; the sails' mean f_z of the last command"
            .into(),
        reading_kind: ReadingKind::APriori,
        reading_basis: "the paper's gains as printed; the run's length is the scenario's own (the paper says 'final \
                        configuration'); the paper value is μa z0/r0³ − β μs cos²γ/R(t)² on the design \
                        orbit at the run's end (MODEL.md §9)"
            .into(),
        note: format!("at t = {:.0} s", t.t_end_s),
        alternatives: vec![alt("b = consistent (eq 41)", Some(fz_c * 1e6), "")],
    }
    .row())
}

/// §6.3 and §7: the steady control is (almost) purely along z.
fn steady_control_along_z_row(inp: &Inputs) -> Result<PaperRow, PaperError> {
    let share = |c: &RunCapture| mean(c.ctrl.iter().map(|u| u.z.abs() / u.norm()));
    Ok(RowSpec {
        id: "steady_control_along_z",
        claim: "§6.3, §7: in the final configuration only control along z is required (|f_z|/|f| = 1)",
        paper_value: 1.0,
        paper_text: "1",
        computed_value: Some(share(&inp.tight)),
        unit: "ratio",
        tolerance: 0.01,
        tolerance_basis: "'almost perpendicular to the displaced orbit plane' (§7): 1 %, stated here".into(),
        reading: "the tight example with the paper's b = 0.0171, the sails' mean |f_z|/|f| of the last command".into(),
        reading_kind: ReadingKind::APriori,
        reading_basis: "the paper's gains as printed; the run's length is the scenario's own (the paper says 'final \
                        configuration')"
            .into(),
        note: "the loose law's control is along z by construction (eq 29)".into(),
        alternatives: vec![alt("b = consistent (eq 41)", Some(share(&inp.tight_consistent)), "")],
    }
    .row())
}

/// §7: the deflection grows linearly with the number of sails.
fn linear_in_sails_row(_: &Inputs) -> Result<PaperRow, PaperError> {
    let d = |n: u32| {
        let mut p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, DEFLECT_M0_DEG);
        p.tow.n_sails = n;
        deflect(&p).map(|r| r.summary.deflection_end_m)
    };
    let (d1, d24) = (d(1)?, d(24)?);
    Ok(RowSpec {
        id: "linear_in_sails",
        claim: "§7: the deflection capability increases linearly with the number of sails (24 sails against 1)",
        paper_value: 24.0,
        paper_text: "24",
        computed_value: Some(d24 / d1),
        unit: "ratio",
        tolerance: 1e-3,
        tolerance_basis: "'linearly': 0.1 %, stated here".into(),
        reading: six_sail_reading(),
        reading_kind: ReadingKind::APriori,
        reading_basis: six_sail_basis(),
        note: "d(24 sails)/d(1 sail) after 5 + 3 years from two integrations".into(),
        alternatives: Vec::new(),
    }
    .row())
}

#[cfg(test)]
mod tests;
