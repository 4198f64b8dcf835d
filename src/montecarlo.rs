//! Monte Carlo campaigns, apart from their command line: run k uses seed
//! S = first + k for every generator of the scenario (`initial.seed` for
//! random offsets, and the seeds of `[noise]`, `[actuator]`,
//! `[perturbation]`, `[faults]`), in process on threads or one loop run
//! after another; the rows aggregated, montecarlo.csv, summary.json and the
//! distribution plots.

use crate::finish::as_read_back;
use crate::load::{BadScenario, load_scenario};
use crate::metrics::FormationSummary;
use crate::orchestrate::{RunOptions, run_id_or_new};
use crate::plot::{LinePlot, Series};
use crate::runfolder::LoopSummary;
use crate::scenario::{InitialOffsets, Scenario};
use crate::sim::{Quiet, Setup, run};
use anyhow::{Context, bail};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// The seed keys a Monte Carlo run sets.
pub const SEED_KEYS: [&str; 5] = ["initial.seed", "noise.seed", "actuator.seed", "perturbation.seed", "faults.seed"];

/// The overrides of run seed `seed`.
#[must_use]
pub fn seed_sets(seed: u64) -> Vec<String> {
    SEED_KEYS.iter().map(|k| format!("{k}={seed}")).collect()
}

/// The figures of one run that Monte Carlo aggregates.
pub struct McRow {
    /// The seed of every generator.
    pub seed: u64,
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

impl McRow {
    /// The row of run `seed` with figures `f`, read as summary.json gives
    /// them back (a non-finite figure is NaN; a non-finite Δv is left out;
    /// a non-finite convergence time is none), so that in-process and loop
    /// runs aggregate alike.
    #[must_use]
    pub fn of(seed: u64, f: &FormationSummary) -> Self {
        let dv: Vec<f64> = f.dv_ctrl_m_s.iter().copied().filter(|v| v.is_finite()).collect();
        Self {
            seed,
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
    /// Runs.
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

/// The in-process simulation of every seed, on `jobs` threads.
///
/// # Errors
/// Scenario problems.
pub fn sim_runs(scenario: Option<&Path>, set: &[String], seeds: &[u64], jobs: usize) -> anyhow::Result<Vec<McRow>> {
    let chunk = seeds.len().div_ceil(jobs);
    let rows = std::thread::scope(|sc| {
        let hs: Vec<_> = seeds
            .chunks(chunk)
            .map(|c| {
                sc.spawn(move || {
                    c.iter()
                        .map(|seed| {
                            let mut set = set.to_vec();
                            set.extend(seed_sets(*seed));
                            let s = load_scenario(scenario, &set)?;
                            let f = run(&Setup::from_scenario(&s), &mut Quiet);
                            if let Some(e) = f.not_finite_error() {
                                bail!("seed {seed}: {e}");
                            }
                            Ok(McRow::of(*seed, &f))
                        })
                        .collect::<anyhow::Result<Vec<_>>>()
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().expect("Monte Carlo thread panicked"))
            .collect::<anyhow::Result<Vec<Vec<McRow>>>>()
    })?;
    Ok(rows.into_iter().flatten().collect())
}

/// Runs one loop run of a campaign: (k, seed, its folder, its options, its
/// scenario) → its summary.
pub type ExecuteRun<'a> = dyn FnMut(usize, u64, &Path, &RunOptions, &Scenario) -> anyhow::Result<LoopSummary> + 'a;

/// One loop run per seed into `dir/seed-<S>`, one after another:
/// `execute(k, seed, folder, options, scenario)` runs it (the CLI's
/// `sailtow run`, quiet) and returns its summary.
///
/// # Errors
/// Scenario problems, failed runs (named with their seed), file errors.
pub fn loop_runs(
    scenario: Option<&Path>,
    set: &[String],
    dir: &Path,
    seeds: &[u64],
    execute: &mut ExecuteRun<'_>,
) -> anyhow::Result<Vec<McRow>> {
    let mut rows = Vec::with_capacity(seeds.len());
    for (k, seed) in seeds.iter().enumerate() {
        let mut set = set.to_vec();
        set.extend(seed_sets(*seed));
        let s = load_scenario(scenario, &set)?;
        let sub = dir.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
        let scenario = scenario.map(Path::to_path_buf);
        let o =
            RunOptions::for_scenario(scenario, set, &s, &sub, run_id_or_new(None)?, &crate::rt::RtSettings::default())?;
        let summary = execute(k, *seed, &sub, &o, &s).with_context(|| format!("seed {seed}"))?;
        if let Some(e) = summary.formation.not_finite_error() {
            bail!("seed {seed}: {e}");
        }
        rows.push(McRow::of(*seed, &summary.formation));
    }
    Ok(rows)
}

/// The aggregate of the rows (sorted by seed here), with collisions below
/// `threshold_m`.
#[must_use]
pub fn aggregate(results: &mut [McRow], first_seed: u64, full_loop: bool, threshold_m: f64) -> Aggregate {
    results.sort_by_key(|r| r.seed);
    let mut minp: Vec<f64> = results.iter().map(|r| r.min_pair_distance_m).collect();
    let mut trig: Vec<f64> = results.iter().map(|r| r.avoidance_triggers as f64).collect();
    let mut dv: Vec<f64> = results.iter().map(|r| r.dv_mean_m_s).collect();
    let mut conv: Vec<f64> = results.iter().filter_map(|r| r.converged_after_s).collect();
    let worst =
        results.iter().min_by(|x, y| x.min_pair_distance_m.total_cmp(&y.min_pair_distance_m)).map_or(0, |r| r.seed);
    Aggregate {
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
    }
}

/// montecarlo.csv (a row per seed), summary.json (the aggregate) and, per
/// figure, an empirical CDF and a histogram (SVG), into `dir`.
///
/// # Errors
/// When a file cannot be written.
pub fn write_files(dir: &Path, results: &[McRow], agg: &Aggregate) -> anyhow::Result<()> {
    let mut csv = String::from(
        "seed,min_pair_distance_m,avoidance_triggers,close_approaches,dv_mean_m_s,converged_after_s,final_altitude_error_m,trajectory_hash\n",
    );
    for f in results {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            f.seed,
            f.min_pair_distance_m,
            f.avoidance_triggers,
            f.close_approaches,
            f.dv_mean_m_s,
            f.converged_after_s.map_or(String::new(), |t| t.to_string()),
            f.final_altitude_error_m,
            f.trajectory_hash
        );
    }
    let p = dir.join("montecarlo.csv");
    std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))?;
    let p = dir.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(agg)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    let sorted = |f: fn(&McRow) -> f64| -> Vec<f64> {
        let mut v: Vec<f64> = results.iter().map(f).collect();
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
