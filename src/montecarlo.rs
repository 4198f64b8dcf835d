//! Monte Carlo campaigns, apart from their command line: run k uses seed
//! S = first + k for every generator of the scenario (`initial.seed` for
//! random offsets, and the seeds of `[noise]`, `[actuator]`,
//! `[perturbation]`, `[faults]`), in process on threads or one loop run
//! after another; the rows aggregated, montecarlo.csv, summary.json and the
//! distribution plots.
//!
//! A campaign can be split across machines: shard K of N ([`Shard`]) runs
//! the K-th of N contiguous blocks of the seeds, and its folder records in
//! shard.json ([`ShardManifest`]) what [`merge`] needs to check the shards
//! against each other (the scenario's hash, the sailtow version, the
//! campaign's seeds, which block). Every case has a wall-time limit and a
//! number of retries ([`CasePolicy`]); cases.csv logs how each went
//! (attempts, wall time, host), montecarlo.csv keeps only what the seeds
//! determine.

use crate::finish::as_read_back;
use crate::load::{BadScenario, load_scenario, scenario_text};
use crate::metrics::FormationSummary;
pub use crate::orchestrate::sh_quote;
use crate::orchestrate::{RunOptions, WallLimit, run_id_or_new};
use crate::plot::{LinePlot, Series};
use crate::runfolder::{Input, LoopSummary};
use crate::scenario::{InitialOffsets, Scenario};
use crate::sim::{Setup, SimObserver, run};
use crate::tick::TickSink;
use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The seed keys a Monte Carlo run sets.
pub const SEED_KEYS: [&str; 5] = ["initial.seed", "noise.seed", "actuator.seed", "perturbation.seed", "faults.seed"];

/// The version of sailtow that ran a campaign (shard.json): shards merge
/// only with the version that ran them.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// shard.json's `format`.
pub const SHARD_FORMAT: &str = "sailtow.montecarlo.shard.v1";

/// montecarlo.csv's first line.
pub const CSV_HEADER: &str = "seed,min_pair_distance_m,avoidance_triggers,close_approaches,dv_mean_m_s,converged_after_s,final_altitude_error_m,trajectory_hash,status";

/// cases.csv's first line.
pub const CASES_HEADER: &str = "seed,status,attempts,wall_s,host";

/// The overrides of run seed `seed`.
#[must_use]
pub fn seed_sets(seed: u64) -> Vec<String> {
    SEED_KEYS.iter().map(|k| format!("{k}={seed}")).collect()
}

/// Shard K of N (K counted from 1, as Slurm's `--array=1-N` and GNU
/// parallel's `{#}` count): the K-th of N contiguous blocks of a
/// campaign's seeds, whose sizes differ by at most one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which block, 1 ..= n.
    pub k: u64,
    /// How many blocks, ≥ 1.
    pub n: u64,
}

impl Shard {
    /// The whole campaign.
    pub const ALL: Self = Self { k: 1, n: 1 };

    /// Parse `K/N`.
    ///
    /// # Errors
    /// A message naming the value and what is allowed.
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("must be K/N, shard K of N counted from 1 (1 ≤ K ≤ N, e.g. 2/8), got '{s}'");
        let (k, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let (Ok(k), Ok(n)) = (k.trim().parse::<u64>(), n.trim().parse::<u64>()) else { return Err(bad()) };
        if n == 0 || k == 0 || k > n { Err(bad()) } else { Ok(Self { k, n }) }
    }

    /// The indices k of its runs among `count` (seed first + k): from
    /// ⌊(K − 1)·count / N⌋ up to, not including, ⌊K·count / N⌋.
    #[must_use]
    pub fn indices(&self, count: u64) -> std::ops::Range<u64> {
        let at = |k: u64| (u128::from(k) * u128::from(count) / u128::from(self.n)) as u64;
        at(self.k - 1)..at(self.k)
    }

    /// Its seeds of the campaign `first`, `first` + 1, …, `first` + `count` − 1.
    #[must_use]
    pub fn seeds(&self, first: u64, count: u64) -> Vec<u64> {
        self.indices(count).map(|k| first + k).collect()
    }

    /// Refuse more shards than seeds (a shard would run nothing).
    ///
    /// # Errors
    /// [`BadScenario`] (status 2) naming `--shard`.
    pub fn check(&self, count: u64) -> Result<(), BadScenario> {
        if self.n > count {
            return Err(BadScenario(format!(
                "--shard {self}: {} shards of {count} seeds would leave a shard with none: N must be from 1 to --seeds ({count})",
                self.n
            )));
        }
        Ok(())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// How a case ended (montecarlo.csv's `status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// It ran to its end.
    Ok,
    /// It passed `--case-timeout-s` on every try.
    Timeout,
    /// Its loop run failed on every try (`--loop` only).
    Failed,
}

impl Status {
    /// As montecarlo.csv writes it.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Timeout => "timeout",
            Self::Failed => "failed",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [Self::Ok, Self::Timeout, Self::Failed].into_iter().find(|x| x.as_str() == s)
    }
}

/// The figures of one run that Monte Carlo aggregates.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    /// Smallest pair distance [m].
    pub min_pair_distance_m: f64,
    /// Times a pair came closer than L.
    pub avoidance_triggers: u64,
    /// Close approaches.
    pub close_approaches: u64,
    /// Δv, mean per sail [m/s].
    pub dv_mean_m_s: f64,
    /// When it converged [s].
    pub converged_after_s: Option<f64>,
    /// max |z − z0| at the end [m].
    pub final_altitude_error_m: f64,
    /// The trajectory hash.
    pub trajectory_hash: String,
}

impl Figures {
    /// Figures `f`, read as summary.json gives them back (a non-finite
    /// figure is NaN; a non-finite Δv is left out; a non-finite convergence
    /// time is none), so that in-process and loop runs aggregate alike.
    #[must_use]
    pub fn of(f: &FormationSummary) -> Self {
        let dv: Vec<f64> = f.dv_ctrl_m_s.iter().copied().filter(|v| v.is_finite()).collect();
        Self {
            min_pair_distance_m: as_read_back(f.min_pair_distance_m),
            avoidance_triggers: f.avoidance_triggers,
            close_approaches: f.close_approaches,
            dv_mean_m_s: dv.iter().sum::<f64>() / dv.len().max(1) as f64,
            converged_after_s: f.converged_after_s.filter(|t| t.is_finite()),
            final_altitude_error_m: as_read_back(f.final_altitude_error_m),
            trajectory_hash: f.trajectory_hash.clone(),
        }
    }
}

/// One row of montecarlo.csv: a seed, how it ended and, if it ran to its
/// end, its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct McRow {
    /// The seed of every generator.
    pub seed: u64,
    /// How it ended.
    pub status: Status,
    /// Its figures (Some exactly when `status` is ok).
    pub figures: Option<Figures>,
}

impl McRow {
    /// The row of run `seed` that ended with figures `f`.
    #[must_use]
    pub fn of(seed: u64, f: &FormationSummary) -> Self {
        Self { seed, status: Status::Ok, figures: Some(Figures::of(f)) }
    }

    /// The row of a case that did not end.
    #[must_use]
    pub fn not_done(seed: u64, status: Status) -> Self {
        Self { seed, status, figures: None }
    }

    /// Its line of montecarlo.csv (an empty field: no figure).
    #[must_use]
    pub fn csv_line(&self) -> String {
        let st = self.status.as_str();
        match &self.figures {
            Some(f) => format!(
                "{},{},{},{},{},{},{},{},{st}",
                self.seed,
                f.min_pair_distance_m,
                f.avoidance_triggers,
                f.close_approaches,
                f.dv_mean_m_s,
                f.converged_after_s.map_or(String::new(), |t| t.to_string()),
                f.final_altitude_error_m,
                f.trajectory_hash
            ),
            None => format!("{},,,,,,,,{st}", self.seed),
        }
    }

    /// A line of montecarlo.csv read back: every number as it was written
    /// (Rust writes the shortest text that reads back to the same f64).
    ///
    /// # Errors
    /// What is wrong with it, naming the column.
    pub fn parse_csv_line(line: &str) -> Result<Self, String> {
        let c: Vec<&str> = line.split(',').collect();
        if c.len() != 9 {
            return Err(format!("{} fields, expected 9 ({CSV_HEADER})", c.len()));
        }
        let u = |k: usize, name: &str| c[k].parse::<u64>().map_err(|_| format!("{name} = {:?} is not a count", c[k]));
        let f = |k: usize, name: &str| c[k].parse::<f64>().map_err(|_| format!("{name} = {:?} is not a number", c[k]));
        let seed = u(0, "seed")?;
        let status =
            Status::parse(c[8]).ok_or_else(|| format!("status = {:?}: expected ok | timeout | failed", c[8]))?;
        if status != Status::Ok {
            if c[1..8].iter().any(|x| !x.is_empty()) {
                return Err(format!("status = {}, yet the row has figures", c[8]));
            }
            return Ok(Self::not_done(seed, status));
        }
        let hash = c[7];
        if hash.is_empty() || !hash.chars().all(|ch| ch.is_ascii_hexdigit()) {
            return Err(format!("trajectory_hash = {hash:?} is not a hexadecimal hash"));
        }
        let figures = Figures {
            min_pair_distance_m: f(1, "min_pair_distance_m")?,
            avoidance_triggers: u(2, "avoidance_triggers")?,
            close_approaches: u(3, "close_approaches")?,
            dv_mean_m_s: f(4, "dv_mean_m_s")?,
            converged_after_s: if c[5].is_empty() { None } else { Some(f(5, "converged_after_s")?) },
            final_altitude_error_m: f(6, "final_altitude_error_m")?,
            trajectory_hash: hash.to_string(),
        };
        // A NaN reads back with its sign bit clear, as `as_read_back` writes it.
        Ok(Self { seed, status, figures: Some(figures) })
    }
}

/// One case as it went: its row, how many tries it took, its wall time
/// over all of them (cases.csv).
#[derive(Debug, Clone)]
pub struct Case {
    /// Its row of montecarlo.csv.
    pub row: McRow,
    /// Tries (1: the first went through).
    pub attempts: u32,
    /// Wall time over all tries [s].
    pub wall_s: f64,
}

/// How long a case may run, and how often it is tried again.
#[derive(Debug, Clone, Copy, Default)]
pub struct CasePolicy {
    /// Wall time after which a try is stopped [s] (None: no limit).
    pub timeout_s: Option<f64>,
    /// Tries after the first, for a try that timed out (or, with `--loop`,
    /// whose processes failed).
    pub retries: u32,
}

/// Order statistics of one figure over the runs.
#[derive(Debug, Serialize)]
pub struct Stat {
    /// Smallest.
    pub min: f64,
    /// 10th percentile (nearest rank).
    pub p10: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

fn stat(v: &mut [f64]) -> Stat {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    Stat {
        min: v[0],
        p10: q(0.1),
        median: q(0.5),
        p90: q(0.9),
        max: v[v.len() - 1],
        mean: v.iter().sum::<f64>() / v.len() as f64,
    }
}

/// summary.json of a Monte Carlo run.
#[derive(Debug, Serialize)]
pub struct Aggregate {
    /// Cases (rows of montecarlo.csv), ended or not.
    pub runs: u64,
    /// The first seed.
    pub first_seed: u64,
    /// Over the process loop (else in process).
    pub full_loop: bool,
    /// The keys each seed sets.
    pub seed_keys: [&'static str; 5],
    /// A pair closer than this collided [m] (the sail side).
    pub collision_threshold_m: f64,
    /// Runs with a collision.
    pub collisions: u64,
    /// Runs that converged.
    pub converged_runs: u64,
    /// Smallest pair distance [m].
    pub min_pair_distance_m: Stat,
    /// Avoidance triggers.
    pub avoidance_triggers: Stat,
    /// Δv, mean per sail [m/s].
    pub dv_ctrl_m_s_mean_per_sail: Stat,
    /// Convergence time of the runs that converged [s].
    pub convergence_time_s: Option<Stat>,
    /// The seed with the smallest pair distance.
    pub worst_seed: u64,
    /// Cases that timed out on every try (left out of every figure above).
    pub timed_out_seeds: Vec<u64>,
    /// Loop runs that failed on every try (left out of every figure above).
    pub failed_seeds: Vec<u64>,
}

/// A histogram of sorted `v` as the corners of its step outline: about
/// √n bins (5 to 40) of equal width over [min, max].
fn histogram_steps(v: &[f64]) -> Vec<(f64, f64)> {
    let (lo, hi) = (v.first().copied().unwrap_or(0.0), v.last().copied().unwrap_or(0.0));
    let bins = ((v.len() as f64).sqrt().round() as usize).clamp(5, 40);
    let w = if hi > lo { (hi - lo) / bins as f64 } else { 1.0 };
    let mut counts = vec![0u64; bins];
    for x in v {
        let k = (((x - lo) / w) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let mut pts = vec![(lo, 0.0)];
    for (k, c) in counts.iter().enumerate() {
        let (a, b) = (lo + k as f64 * w, lo + (k + 1) as f64 * w);
        pts.extend([(a, *c as f64), (b, *c as f64)]);
    }
    pts.push((lo + bins as f64 * w, 0.0));
    pts
}

/// Refuse a campaign that varies nothing, or whose seeds overflow.
///
/// # Errors
/// [`BadScenario`] (status 2).
pub fn check(base: &Scenario, first_seed: u64, seeds: u64) -> anyhow::Result<()> {
    if !matches!(base.initial.offsets, InitialOffsets::Random { .. }) && !base.has_injection() {
        bail!(BadScenario(
            "initial: Monte Carlo varies the seeds, but this scenario draws nothing at random: give initial.random_radius_m (instead of initial.offsets_m) or turn on an injector ([noise], [actuator], [perturbation], [faults])".into()
        ));
    }
    if first_seed.checked_add(seeds).is_none_or(|e| e > i64::MAX as u64) {
        bail!(BadScenario(format!("--first-seed {first_seed}: seeds up to first + seeds − 1 must be ≤ 2^63 − 1")));
    }
    Ok(())
}

/// The hash shards compare: FNV-1a (64 bits) of the validated scenario as
/// JSON, every key with its value, defaults included, its name (the path
/// it was read from, which differs between machines) left out.
#[must_use]
pub fn scenario_hash(s: &Scenario) -> String {
    let mut v = serde_json::to_value(s).unwrap_or_default();
    if let Some(m) = v.as_object_mut() {
        m.remove("name");
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in v.to_string().bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// shard.json: what a Monte Carlo folder ran, for [`merge`] to check. A
/// run without `--shard` is shard 1 of 1; a merged folder is too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardManifest {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// The sailtow that ran it ([`VERSION`]).
    pub sailtow_version: String,
    /// The scenario's name (its path as given, or the embedded default's).
    pub scenario_name: String,
    /// [`scenario_hash`] of the scenario with the `--set` overrides.
    pub scenario_hash: String,
    /// The scenario file as given (None: the embedded default).
    pub scenario: Option<PathBuf>,
    /// The `--set` overrides, in order (the seed keys come on top).
    pub set: Vec<String>,
    /// Over the process loop (else in process).
    pub full_loop: bool,
    /// The campaign's first seed.
    pub first_seed: u64,
    /// The campaign's seeds (all shards).
    pub seeds: u64,
    /// This shard, K of N.
    pub shard: Shard,
    /// This shard's first seed.
    pub shard_first_seed: u64,
    /// This shard's seeds: `shard_first_seed` and the ones after it.
    pub shard_seed_count: u64,
    /// A pair closer than this collided [m].
    pub collision_threshold_m: f64,
}

/// shard.json's file name.
pub const SHARD_FILE: &str = "shard.json";

impl ShardManifest {
    /// The manifest of shard `shard` of the campaign `first_seed`,
    /// `seeds` of scenario `base` (`scenario` with `set`).
    #[must_use]
    pub fn new(
        base: &Scenario,
        scenario: Option<&Path>,
        set: &[String],
        full_loop: bool,
        (first_seed, seeds): (u64, u64),
        shard: Shard,
    ) -> Self {
        let r = shard.indices(seeds);
        Self {
            format: SHARD_FORMAT.into(),
            sailtow_version: VERSION.into(),
            scenario_name: base.name.clone(),
            scenario_hash: scenario_hash(base),
            scenario: scenario.map(Path::to_path_buf),
            set: set.to_vec(),
            full_loop,
            first_seed,
            seeds,
            shard,
            shard_first_seed: first_seed + r.start,
            shard_seed_count: r.end - r.start,
            collision_threshold_m: base.sail.side_m,
        }
    }

    /// This shard's seeds, in order.
    #[must_use]
    pub fn shard_seeds(&self) -> Vec<u64> {
        (0..self.shard_seed_count).map(|k| self.shard_first_seed.saturating_add(k)).collect()
    }

    /// Write it into `dir`.
    ///
    /// # Errors
    /// When it cannot be written.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let p = dir.join(SHARD_FILE);
        std::fs::write(&p, serde_json::to_string_pretty(self)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))
    }

    /// Read the one in `dir`, checked: its format and this sailtow's
    /// version first (a shard of another version may have other fields).
    ///
    /// # Errors
    /// [`BadScenario`] naming the file and what is wrong.
    pub fn read(dir: &Path) -> Result<Self, BadScenario> {
        let p = dir.join(SHARD_FILE);
        let text = std::fs::read_to_string(&p).map_err(|e| {
            BadScenario(format!(
                "{}: cannot read it ({e}): is {} the --out folder of a `sailtow montecarlo` run?",
                p.display(),
                dir.display()
            ))
        })?;
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| BadScenario(format!("{}: not JSON ({e})", p.display())))?;
        if v["format"] != SHARD_FORMAT {
            return Err(BadScenario(format!("{}: format = {}, expected \"{SHARD_FORMAT}\"", p.display(), v["format"])));
        }
        if v["sailtow_version"] != VERSION {
            return Err(BadScenario(format!(
                "{}: sailtow_version = {}, this sailtow is \"{VERSION}\": merge the shards with the sailtow that ran them, and run every shard with one version",
                p.display(),
                v["sailtow_version"]
            )));
        }
        let m: Self = serde_json::from_value(v).map_err(|e| BadScenario(format!("{}: {e}", p.display())))?;
        let fits = m.shard.k >= 1
            && m.shard.k <= m.shard.n
            && m.shard.n <= m.seeds
            && m.seeds <= 100_000
            && m.first_seed.checked_add(m.seeds).is_some_and(|e| e <= i64::MAX as u64);
        let r = if fits { m.shard.indices(m.seeds) } else { 0..0 };
        if !fits || (m.shard_first_seed, m.shard_seed_count) != (m.first_seed + r.start, r.end - r.start) {
            return Err(BadScenario(format!(
                "{}: shard_first_seed = {}, shard_seed_count = {}: not shard {} of {} seeds from {}: the file was changed",
                p.display(),
                m.shard_first_seed,
                m.shard_seed_count,
                m.shard,
                m.seeds,
                m.first_seed
            )));
        }
        Ok(m)
    }
}

/// "seed 4" or "seeds 1..3, 7".
#[must_use]
pub fn seeds_named(seeds: &[u64]) -> String {
    format!("seed{} {}", if seeds.len() == 1 { "" } else { "s" }, seed_list(seeds))
}

/// Seeds as ranges: `1..3, 7, 9..12`.
#[must_use]
pub fn seed_list(seeds: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < seeds.len() {
        let mut j = k;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        parts.push(if j == k { seeds[k].to_string() } else { format!("{}..{}", seeds[k], seeds[j]) });
        k = j + 1;
    }
    if parts.is_empty() { "none".into() } else { parts.join(", ") }
}

/// An observer that stops a run past its wall-time limit.
struct Deadline {
    watch: crate::clock::Stopwatch,
    limit_s: Option<f64>,
    passed: bool,
}

impl TickSink for Deadline {}

impl SimObserver for Deadline {
    fn stop(&mut self) -> bool {
        self.passed = self.limit_s.is_some_and(|l| self.watch.elapsed_s() > l);
        self.passed
    }
}

/// One in-process case of the scenario (`text`, `name`): tried until it
/// ends within the limit, at most 1 + retries times.
fn sim_case((text, name): (&str, &str), set: &[String], seed: u64, policy: CasePolicy) -> anyhow::Result<Case> {
    let mut set = set.to_vec();
    set.extend(seed_sets(seed));
    let s = crate::scenario::parse_with_overrides(text, name, &set).map_err(|e| BadScenario(e.to_string()))?;
    let setup = Setup::from_scenario(&s);
    let watch = crate::clock::Stopwatch::start();
    for attempt in 1..=policy.retries + 1 {
        let mut d = Deadline { watch: crate::clock::Stopwatch::start(), limit_s: policy.timeout_s, passed: false };
        let f = run(&setup, &mut d);
        if d.passed {
            continue;
        }
        if let Some(e) = f.not_finite_error() {
            bail!("seed {seed}: {e}");
        }
        return Ok(Case { row: McRow::of(seed, &f), attempts: attempt, wall_s: watch.elapsed_s() });
    }
    Ok(Case { row: McRow::not_done(seed, Status::Timeout), attempts: policy.retries + 1, wall_s: watch.elapsed_s() })
}

/// The in-process simulation of every seed, on `jobs` threads, of the
/// scenario file as read once (a file that changes while a campaign runs
/// changes none of its cases).
///
/// # Errors
/// Scenario problems, a run that is not finite.
pub fn sim_runs(
    scenario: Option<&Path>,
    set: &[String],
    seeds: &[u64],
    jobs: usize,
    policy: CasePolicy,
) -> anyhow::Result<Vec<Case>> {
    let chunk = seeds.len().div_ceil(jobs.max(1)).max(1);
    let (text, name) = scenario_text(scenario)?;
    let input = (text.as_str(), name.as_str());
    let cases = std::thread::scope(|sc| {
        let hs: Vec<_> = seeds
            .chunks(chunk)
            .map(|c| {
                sc.spawn(move || {
                    c.iter().map(|seed| sim_case(input, set, *seed, policy)).collect::<anyhow::Result<Vec<_>>>()
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().expect("Monte Carlo thread panicked"))
            .collect::<anyhow::Result<Vec<Vec<Case>>>>()
    })?;
    Ok(cases.into_iter().flatten().collect())
}

/// Runs one loop run of a campaign: (k, seed, its folder, its options, its
/// scenario) → its summary.
pub type ExecuteRun<'a> = dyn FnMut(usize, u64, &Path, &RunOptions, &Scenario) -> anyhow::Result<LoopSummary> + 'a;

/// One loop run per seed into `dir/seed-<S>`, one after another:
/// `execute(k, seed, folder, options, scenario)` runs it (the CLI's
/// `sailtow run`, quiet) and returns its summary. A try that passes the
/// policy's limit (the orchestrator stops it: [`WallLimit`]) or whose
/// processes fail is tried again in an emptied folder, at most 1 + retries
/// times in all; then the row says `timeout` or `failed`.
///
/// # Errors
/// Scenario problems, a run that is not finite (named with their seed),
/// SIGINT/SIGTERM, file errors.
pub fn loop_runs(
    scenario: Option<&Path>,
    set: &[String],
    dir: &Path,
    seeds: &[u64],
    policy: CasePolicy,
    execute: &mut ExecuteRun<'_>,
) -> anyhow::Result<Vec<Case>> {
    let mut cases = Vec::with_capacity(seeds.len());
    for (k, seed) in seeds.iter().enumerate() {
        let mut set = set.to_vec();
        set.extend(seed_sets(*seed));
        let s = load_scenario(scenario, &set)?;
        let sub = dir.join(format!("seed-{seed}"));
        let watch = crate::clock::Stopwatch::start();
        let mut case = None;
        let mut status = Status::Failed;
        for attempt in 1..=policy.retries + 1 {
            if sub.exists() {
                std::fs::remove_dir_all(&sub).with_context(|| format!("cannot empty {}", sub.display()))?;
            }
            std::fs::create_dir_all(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
            let mut o = RunOptions::for_scenario(
                scenario.map(Path::to_path_buf),
                set.clone(),
                &s,
                &sub,
                run_id_or_new(None)?,
                &crate::rt::RtSettings::default(),
            )?;
            o.wall_limit_s = policy.timeout_s;
            match execute(k, *seed, &sub, &o, &s) {
                Ok(summary) => {
                    if let Some(e) = summary.formation.not_finite_error() {
                        bail!("seed {seed}: {e}");
                    }
                    case = Some(Case { row: McRow::of(*seed, &summary.formation), attempts: attempt, wall_s: 0.0 });
                    break;
                }
                Err(e) if crate::node::termination_requested() || e.downcast_ref::<BadScenario>().is_some() => {
                    return Err(e.context(format!("seed {seed}")));
                }
                Err(e) => {
                    // A run that is not finite ends the same way every time.
                    if let Ok(sum) = crate::runfolder::read_summary(&sub)
                        && let Some(nf) = sum.formation.not_finite_error()
                    {
                        bail!("seed {seed}: {nf}");
                    }
                    status = if e.downcast_ref::<WallLimit>().is_some() { Status::Timeout } else { Status::Failed };
                    eprintln!(
                        "montecarlo: seed {seed}, try {attempt} of {}: {} ({e:#})",
                        policy.retries + 1,
                        status.as_str()
                    );
                }
            }
        }
        let mut case =
            case.unwrap_or(Case { row: McRow::not_done(*seed, status), attempts: policy.retries + 1, wall_s: 0.0 });
        case.wall_s = watch.elapsed_s();
        cases.push(case);
    }
    Ok(cases)
}

/// The aggregate of the rows (sorted by seed here) that ended, with
/// collisions below `threshold_m`; None when none ended.
#[must_use]
pub fn aggregate(results: &mut [McRow], first_seed: u64, full_loop: bool, threshold_m: f64) -> Option<Aggregate> {
    results.sort_by_key(|r| r.seed);
    let done: Vec<(u64, &Figures)> = results.iter().filter_map(|r| r.figures.as_ref().map(|f| (r.seed, f))).collect();
    if done.is_empty() {
        return None;
    }
    let mut minp: Vec<f64> = done.iter().map(|(_, r)| r.min_pair_distance_m).collect();
    let mut trig: Vec<f64> = done.iter().map(|(_, r)| r.avoidance_triggers as f64).collect();
    let mut dv: Vec<f64> = done.iter().map(|(_, r)| r.dv_mean_m_s).collect();
    let mut conv: Vec<f64> = done.iter().filter_map(|(_, r)| r.converged_after_s).collect();
    let worst =
        done.iter().min_by(|x, y| x.1.min_pair_distance_m.total_cmp(&y.1.min_pair_distance_m)).map_or(0, |r| r.0);
    let with = |st: Status| results.iter().filter(|r| r.status == st).map(|r| r.seed).collect();
    Some(Aggregate {
        runs: results.len() as u64,
        first_seed,
        full_loop,
        seed_keys: SEED_KEYS,
        collision_threshold_m: threshold_m,
        collisions: minp.iter().filter(|d| **d < threshold_m).count() as u64,
        converged_runs: conv.len() as u64,
        min_pair_distance_m: stat(&mut minp),
        avoidance_triggers: stat(&mut trig),
        dv_ctrl_m_s_mean_per_sail: stat(&mut dv),
        convergence_time_s: if conv.is_empty() { None } else { Some(stat(&mut conv)) },
        worst_seed: worst,
        timed_out_seeds: with(Status::Timeout),
        failed_seeds: with(Status::Failed),
    })
}

/// The host name for cases.csv.
#[must_use]
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().replace(',', "_"))
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// The lines of cases.csv (no header) for `cases` run on `host`.
#[must_use]
pub fn case_lines(cases: &[Case], host: &str) -> Vec<String> {
    cases
        .iter()
        .map(|c| format!("{},{},{},{:.3},{host}", c.row.seed, c.row.status.as_str(), c.attempts, c.wall_s))
        .collect()
}

/// montecarlo.csv (a row per seed, sorted), cases.csv (`case_lines`,
/// sorted by seed by the caller) and, when some case ended, summary.json
/// (the aggregate) and, per figure, an empirical CDF and a histogram (SVG)
/// of the cases that ended, into `dir`.
///
/// # Errors
/// When a file cannot be written.
pub fn write_files(
    dir: &Path,
    results: &[McRow],
    agg: Option<&Aggregate>,
    case_lines: &[String],
) -> anyhow::Result<()> {
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    for f in results {
        let _ = writeln!(csv, "{}", f.csv_line());
    }
    let p = dir.join("montecarlo.csv");
    std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))?;
    let p = dir.join("cases.csv");
    std::fs::write(&p, format!("{CASES_HEADER}\n{}", case_lines.iter().map(|l| format!("{l}\n")).collect::<String>()))
        .with_context(|| format!("cannot write {}", p.display()))?;
    let Some(agg) = agg else {
        // No figure to show: nothing of an earlier run in this folder may stand for one.
        for name in ["summary.json"].into_iter().chain(PLOTS.iter().flat_map(|p| [p.0, p.1])) {
            let p = dir.join(name);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
            }
        }
        return Ok(());
    };
    let p = dir.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(agg)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    let done: Vec<&Figures> = results.iter().filter_map(|r| r.figures.as_ref()).collect();
    let sorted = |f: fn(&Figures) -> f64| -> Vec<f64> {
        let mut v: Vec<f64> = done.iter().map(|r| f(r)).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (minp, dv, trig) =
        (sorted(|r| r.min_pair_distance_m), sorted(|r| r.dv_mean_m_s), sorted(|r| r.avoidance_triggers as f64));
    // Distribution plots: sorted values against their rank (an empirical CDF).
    for (name, vals, unit) in
        [("min_pair_distance", &minp, "m"), ("dv_mean_per_sail", &dv, "m/s"), ("avoidance_triggers", &trig, "")]
    {
        write_distribution(dir, name, vals, unit)?;
    }
    Ok(())
}

/// The plots [`write_files`] writes.
const PLOTS: [(&str, &str); 3] = [
    ("min_pair_distance.svg", "min_pair_distance_hist.svg"),
    ("dv_mean_per_sail.svg", "dv_mean_per_sail_hist.svg"),
    ("avoidance_triggers.svg", "avoidance_triggers_hist.svg"),
];

/// `<name>.svg` (empirical CDF) and `<name>_hist.svg` of sorted `vals`.
fn write_distribution(dir: &Path, name: &str, vals: &[f64], unit: &str) -> anyhow::Result<()> {
    let n = vals.len() as f64;
    let mut pl = LinePlot::new(
        format!("Monte Carlo over {} seeds: {name}", vals.len()),
        format!("{name} [{unit}]"),
        "fraction of runs ≤ x",
    );
    pl.add(Series::new(name, vals.iter().enumerate().map(|(k, v)| (*v, (k + 1) as f64 / n)).collect()));
    let path = dir.join(format!("{name}.svg"));
    std::fs::write(&path, pl.render()).with_context(|| format!("cannot write {}", path.display()))?;
    let mut h = LinePlot::new(
        format!("Monte Carlo over {} seeds: {name}", vals.len()),
        format!("{name} [{unit}]"),
        "runs per bin",
    );
    h.add(Series::new(name, histogram_steps(vals)));
    let path = dir.join(format!("{name}_hist.svg"));
    std::fs::write(&path, h.render()).with_context(|| format!("cannot write {}", path.display()))
}

/// `--dry-run`: for every seed, `dir/cases/<seed>/` with input.json (the
/// scenario text and every override, the seed keys included: the run
/// folder's [`Input`]), scenario.toml (that text) and command.sh, which
/// runs that case alone (`sailtow sim`, or `sailtow run` for the loop) from
/// those files. Each case's scenario is validated; nothing runs. Returns
/// the case folders.
///
/// # Errors
/// Scenario problems ([`BadScenario`]), file errors.
pub fn write_case_inputs(
    dir: &Path,
    scenario: Option<&Path>,
    set: &[String],
    seeds: &[u64],
    full_loop: bool,
    policy: CasePolicy,
) -> anyhow::Result<Vec<PathBuf>> {
    let (text, name) = scenario_text(scenario)?;
    let mut out = Vec::with_capacity(seeds.len());
    for seed in seeds {
        let mut all = set.to_vec();
        all.extend(seed_sets(*seed));
        crate::scenario::parse_with_overrides(&text, &name, &all).map_err(|e| BadScenario(e.to_string()))?;
        let case = dir.join("cases").join(seed.to_string());
        std::fs::create_dir_all(&case).with_context(|| format!("cannot create {}", case.display()))?;
        std::fs::write(case.join("scenario.toml"), &text)
            .with_context(|| format!("cannot write {}", case.join("scenario.toml").display()))?;
        let sets =
            |list: &[String]| list.iter().map(|s| format!("--set {}", sh_quote(s))).collect::<Vec<_>>().join(" ");
        let (cmd, folder) = if full_loop { ("run --quiet", "run") } else { ("sim --quiet", "sim") };
        let mut mc_flags = if full_loop { String::from(" --loop") } else { String::new() };
        if let Some(t) = policy.timeout_s {
            let _ = write!(mc_flags, " --case-timeout-s {t}");
        }
        if policy.retries > 0 {
            let _ = write!(mc_flags, " --retries {}", policy.retries);
        }
        let script = format!(
            "#!/bin/sh\n\
             # Seed {seed} of a Monte Carlo campaign of sailtow {VERSION} ({name}), alone, from the\n\
             # files beside this script: its trajectory hash is montecarlo.csv's for seed {seed}.\n\
             # SAILTOW names the executable (default: sailtow on PATH); arguments go to it.\n\
             # Its montecarlo.csv row alone (the case's timeout and retries with it):\n\
             #   \"${{SAILTOW:-sailtow}}\" montecarlo scenario.toml {} --first-seed {seed} --seeds 1{} --out row\n\
             cd \"$(dirname \"$0\")\" || exit 2\n\
             exec \"${{SAILTOW:-sailtow}}\" {cmd} scenario.toml {} --out {folder} \"$@\"\n",
            sets(set),
            mc_flags,
            sets(&all),
        );
        let p = case.join("command.sh");
        std::fs::write(&p, script).with_context(|| format!("cannot write {}", p.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755));
        }
        crate::runfolder::write_input(
            &case,
            &Input { scenario_name: name.clone(), scenario_text: text.clone(), set: all },
        )?;
        out.push(case);
    }
    Ok(out)
}

/// Shards merged: the campaign's shard.json (shard 1 of 1), its rows in
/// seed order and its cases.csv lines.
#[derive(Debug)]
pub struct Merged {
    /// As a single run of the campaign writes it.
    pub manifest: ShardManifest,
    /// Every seed's row, in seed order.
    pub rows: Vec<McRow>,
    /// cases.csv's lines (no header), in seed order.
    pub case_lines: Vec<String>,
}

/// The data lines of `dir/<file>` under `header`.
fn data_lines(dir: &Path, file: &str, header: &str) -> Result<Vec<String>, BadScenario> {
    let p = dir.join(file);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| BadScenario(format!("{}: cannot read it ({e}): the shard did not finish", p.display())))?;
    let mut lines = text.lines();
    if lines.next() != Some(header) {
        return Err(BadScenario(format!("{}: the first line must be {header}", p.display())));
    }
    Ok(lines.map(str::to_string).collect())
}

/// Check shard folders against each other and merge them.
///
/// Refused (with the folder and the field): a folder that is not a
/// finished shard; another sailtow version; another scenario hash, loop
/// mode, first seed or number of seeds than the first folder's; rows that
/// are not the shard's seeds; a seed in two folders (overlap); a seed in
/// none (a gap: the missing shard named).
///
/// # Errors
/// [`BadScenario`] (status 2).
pub fn merge(dirs: &[PathBuf]) -> Result<Merged, BadScenario> {
    let Some(d0) = dirs.first() else { return Err(BadScenario("montecarlo merge: no shard folder given".into())) };
    let m0 = ShardManifest::read(d0)?;
    let mut owner: BTreeMap<u64, &Path> = BTreeMap::new();
    let mut rows = Vec::with_capacity(m0.seeds as usize);
    let mut case_lines = Vec::with_capacity(m0.seeds as usize);
    let mut shards = Vec::with_capacity(dirs.len());
    for d in dirs {
        let m = if d == d0 { m0.clone() } else { ShardManifest::read(d)? };
        let differs = |field: &str, this: String, first: String, why: &str| {
            BadScenario(format!(
                "{}: {field} = {this}, but {}'s is {first}: {why}",
                d.join(SHARD_FILE).display(),
                d0.join(SHARD_FILE).display()
            ))
        };
        if m.scenario_hash != m0.scenario_hash {
            return Err(differs(
                "scenario_hash",
                m.scenario_hash,
                m0.scenario_hash.clone(),
                "the shards ran different scenarios (another file or other --set overrides)",
            ));
        }
        if m.full_loop != m0.full_loop {
            return Err(differs(
                "full_loop",
                m.full_loop.to_string(),
                m0.full_loop.to_string(),
                "run every shard with --loop or none",
            ));
        }
        if (m.first_seed, m.seeds) != (m0.first_seed, m0.seeds) {
            return Err(differs(
                "first_seed, seeds",
                format!("{}, {}", m.first_seed, m.seeds),
                format!("{}, {}", m0.first_seed, m0.seeds),
                "the shards split different campaigns (give every shard the same --first-seed and --seeds)",
            ));
        }
        let lines = data_lines(d, "montecarlo.csv", CSV_HEADER)?;
        let mut these = Vec::with_capacity(lines.len());
        for (no, l) in lines.iter().enumerate() {
            let r = McRow::parse_csv_line(l)
                .map_err(|e| BadScenario(format!("{} line {}: {e}", d.join("montecarlo.csv").display(), no + 2)))?;
            these.push(r);
        }
        let seeds: Vec<u64> = these.iter().map(|r| r.seed).collect();
        if seeds != m.shard_seeds() {
            return Err(BadScenario(format!(
                "{}: its seeds are {}, but shard {} of {} is seeds {}",
                d.join("montecarlo.csv").display(),
                seed_list(&seeds),
                m.shard,
                d.join(SHARD_FILE).display(),
                seed_list(&m.shard_seeds())
            )));
        }
        let cl = data_lines(d, "cases.csv", CASES_HEADER)?;
        let cseeds: Vec<Option<u64>> = cl.iter().map(|l| l.split(',').next().and_then(|s| s.parse().ok())).collect();
        if cseeds != seeds.iter().map(|s| Some(*s)).collect::<Vec<_>>() {
            return Err(BadScenario(format!(
                "{}: its seeds are not montecarlo.csv's ({})",
                d.join("cases.csv").display(),
                seed_list(&seeds)
            )));
        }
        for s in &seeds {
            if let Some(other) = owner.insert(*s, d) {
                return Err(BadScenario(format!(
                    "seed {s} is in both {} and {} (overlap: shard {} given twice, or shards of another split?)",
                    other.display(),
                    d.display(),
                    m.shard
                )));
            }
        }
        shards.push(m.shard);
        rows.extend(these);
        case_lines.extend(seeds.into_iter().zip(cl));
    }
    let missing: Vec<u64> = (0..m0.seeds).map(|k| m0.first_seed + k).filter(|s| !owner.contains_key(s)).collect();
    if !missing.is_empty() {
        let n = m0.shard.n;
        let which: Vec<String> = if shards.iter().all(|s| s.n == n) {
            (1..=n)
                .filter(|k| !shards.iter().any(|s| s.k == *k))
                .map(|k| format!("shard {k}/{n} (seeds {})", seed_list(&Shard { k, n }.seeds(m0.first_seed, m0.seeds))))
                .collect()
        } else {
            Vec::new()
        };
        return Err(BadScenario(format!(
            "gap: seeds {} of the campaign {}..{} are in none of the {} folder(s){}",
            seed_list(&missing),
            m0.first_seed,
            m0.first_seed + m0.seeds - 1,
            dirs.len(),
            if which.is_empty() { String::new() } else { format!(": missing {}", which.join(", ")) }
        )));
    }
    rows.sort_by_key(|r| r.seed);
    case_lines.sort_by_key(|(s, _)| *s);
    let manifest =
        ShardManifest { shard: Shard::ALL, shard_first_seed: m0.first_seed, shard_seed_count: m0.seeds, ..m0 };
    Ok(Merged { manifest, rows, case_lines: case_lines.into_iter().map(|(_, l)| l).collect() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_tile_the_seeds_in_order_with_sizes_within_one() {
        for count in 1..=40u64 {
            for n in 1..=count {
                let mut all = Vec::new();
                let mut sizes = Vec::new();
                for k in 1..=n {
                    let s = Shard { k, n }.seeds(10, count);
                    sizes.push(s.len());
                    all.extend(s);
                }
                assert_eq!(all, (10..10 + count).collect::<Vec<_>>(), "{count} seeds in {n} shards");
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1 && *lo >= 1, "{count}/{n}: {sizes:?}");
            }
        }
        assert_eq!(Shard { k: 2, n: 3 }.seeds(1, 7), vec![3, 4]);
        assert!(Shard { k: 1, n: 8 }.check(7).unwrap_err().0.contains("--shard 1/8"));
    }

    #[test]
    fn shard_values_are_k_of_n_from_one() {
        assert_eq!(Shard::parse("2/8"), Ok(Shard { k: 2, n: 8 }));
        assert_eq!(Shard::parse("1/1"), Ok(Shard::ALL));
        for bad in ["0/3", "4/3", "1/0", "3", "", "a/b", "-1/3", "1/3/5", "1.5/3", "18446744073709551616/1"] {
            let e = Shard::parse(bad).unwrap_err();
            assert!(e.contains("K/N") && e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn a_row_reads_back_as_it_was_written() {
        let f = Figures {
            min_pair_distance_m: 1.0 / 3.0,
            avoidance_triggers: 4,
            close_approaches: 0,
            dv_mean_m_s: 1e-300,
            converged_after_s: None,
            final_altitude_error_m: f64::NAN,
            trajectory_hash: "e3b3e47de4645a0c".into(),
        };
        let rows = [
            McRow { seed: 7, status: Status::Ok, figures: Some(f.clone()) },
            McRow { seed: 8, status: Status::Ok, figures: Some(Figures { converged_after_s: Some(1234.5), ..f }) },
            McRow::not_done(9, Status::Timeout),
            McRow::not_done(10, Status::Failed),
        ];
        for r in rows {
            let line = r.csv_line();
            let back = McRow::parse_csv_line(&line).unwrap();
            assert_eq!(back.csv_line(), line);
            assert_eq!(back.seed, r.seed);
            assert_eq!(back.status, r.status);
        }
        assert!(McRow::parse_csv_line("9,1,,,,,,,timeout").unwrap_err().contains("figures"));
        assert!(McRow::parse_csv_line("9,1,2,3,4,,5,zz,ok").unwrap_err().contains("trajectory_hash"));
        assert!(McRow::parse_csv_line("9,,,,,,,,done").unwrap_err().contains("status"));
    }

    #[test]
    fn seed_lists_are_ranges() {
        assert_eq!(seed_list(&[1, 2, 3, 7, 9, 10]), "1..3, 7, 9..10");
        assert_eq!(seed_list(&[]), "none");
    }

    #[test]
    fn the_scenario_hash_ignores_the_name_and_sees_every_key() {
        let p = |name: &str, set: &[&str]| {
            let set: Vec<String> = set.iter().map(ToString::to_string).collect();
            crate::scenario::parse_with_overrides(crate::scenario::DEFAULT_SCENARIO_TOML, name, &set).unwrap()
        };
        let h = scenario_hash(&p("a", &[]));
        assert_eq!(h, scenario_hash(&p("/elsewhere/b.toml", &[])));
        assert_ne!(h, scenario_hash(&p("a", &["run.duration_s=50"])));
    }

    #[test]
    fn shell_words_are_quoted_when_they_must_be() {
        assert_eq!(sh_quote("run.duration_s=50"), "run.duration_s=50");
        assert_eq!(sh_quote("controller.kind=\"tight\""), "'controller.kind=\"tight\"'");
        assert_eq!(sh_quote("it's"), "'it'\\''s'");
        assert_eq!(sh_quote(""), "''");
    }
}
