//! `sailtow montecarlo`: many seeds of the in-process simulation (or of
//! the full loop with `--loop`), aggregated. Run k uses seed S = first + k
//! for every generator of the scenario (`initial.seed` for random offsets,
//! and the seeds of `[noise]`, `[actuator]`, `[perturbation]`, `[faults]`);
//! each run's seed is recorded so any one can be re-run with the `--set`
//! line the table prints.

use super::default_jobs;
use super::sim::{ScenarioArgs, run_dir};
use crate::plot::{LinePlot, Series};
use crate::scenario::InitialOffsets;
use crate::sim::{Quiet, Setup, run};
use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Flags of `sailtow montecarlo`.
#[derive(Debug, Clone, Args)]
pub struct MonteCarloArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Number of seeds (runs).
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub seeds: u64,
    /// First seed; run k uses first + k.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Threads (default: the CPUs available).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run folder (default: runs/montecarlo-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run the full iceoryx2 loop (`sailtow run`, plant and sail processes)
    /// for each seed, one after another, instead of the in-process simulation.
    #[arg(long = "loop")]
    pub full_loop: bool,
}

/// The seed keys a Monte Carlo run sets.
const SEED_KEYS: [&str; 5] = ["initial.seed", "noise.seed", "actuator.seed", "perturbation.seed", "faults.seed"];

/// The overrides of run seed `seed`.
fn seed_sets(seed: u64) -> Vec<String> {
    SEED_KEYS.iter().map(|k| format!("{k}={seed}")).collect()
}

/// The figures of one run that Monte Carlo aggregates.
struct McRow {
    seed: u64,
    min_pair_distance_m: f64,
    avoidance_triggers: u64,
    close_approaches: u64,
    dv_mean_m_s: f64,
    converged_after_s: Option<f64>,
    final_altitude_error_m: f64,
    trajectory_hash: String,
}

impl McRow {
    fn of(seed: u64, f: &serde_json::Value) -> Self {
        let num = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
        let dv: Vec<f64> = f["dv_ctrl_m_s"]
            .as_array()
            .map_or_else(Vec::new, |a| a.iter().filter_map(serde_json::Value::as_f64).collect());
        Self {
            seed,
            min_pair_distance_m: num("min_pair_distance_m"),
            avoidance_triggers: f["avoidance_triggers"].as_u64().unwrap_or(0),
            close_approaches: f["close_approaches"].as_u64().unwrap_or(0),
            dv_mean_m_s: dv.iter().sum::<f64>() / dv.len().max(1) as f64,
            converged_after_s: f["converged_after_s"].as_f64(),
            final_altitude_error_m: num("final_altitude_error_m"),
            trajectory_hash: f["trajectory_hash"].as_str().unwrap_or("").to_string(),
        }
    }
}

#[derive(Debug, Serialize)]
struct Stat {
    min: f64,
    p10: f64,
    median: f64,
    p90: f64,
    max: f64,
    mean: f64,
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

#[derive(Debug, Serialize)]
struct Aggregate {
    runs: u64,
    first_seed: u64,
    full_loop: bool,
    seed_keys: [&'static str; 5],
    collision_threshold_m: f64,
    collisions: u64,
    converged_runs: u64,
    min_pair_distance_m: Stat,
    avoidance_triggers: Stat,
    dv_ctrl_m_s_mean_per_sail: Stat,
    convergence_time_s: Option<Stat>,
    worst_seed: u64,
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

/// One `sailtow run` per seed into `dir/seed-<S>`, one after another.
fn loop_runs(
    a: &MonteCarloArgs,
    base: &crate::scenario::Scenario,
    dir: &std::path::Path,
    seeds: &[u64],
) -> anyhow::Result<Vec<McRow>> {
    let mut rows = Vec::with_capacity(seeds.len());
    for (k, seed) in seeds.iter().enumerate() {
        let mut set = a.input.set.clone();
        set.extend(seed_sets(*seed));
        let s = super::sim::load_scenario(a.input.scenario.as_deref(), &set)?;
        let sub = dir.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
        let input = super::sim::ScenarioArgs { scenario: a.input.scenario.clone(), set };
        let o = super::run::loop_options(
            &input,
            &s,
            &sub,
            super::run::run_id_or_new(None)?,
            &crate::rt::RtSettings::default(),
        )?;
        eprintln!(
            "montecarlo: run {} of {} (seed {seed}, {:?} loop) → {}",
            k + 1,
            seeds.len(),
            base.run_loop.mode,
            sub.display()
        );
        let summary = super::run::execute(&o, &s, true).with_context(|| format!("seed {seed}"))?;
        rows.push(McRow::of(*seed, &summary["formation"]));
    }
    Ok(rows)
}

/// Run `sailtow montecarlo`.
///
/// # Errors
/// Scenario problems and file errors.
pub fn run_mc(a: &MonteCarloArgs) -> anyhow::Result<()> {
    let base = a.input.load()?;
    if !matches!(base.initial.offsets, InitialOffsets::Random { .. }) && !base.has_injection() {
        bail!(super::sim::BadScenario(
            "initial: Monte Carlo varies the seeds, but this scenario draws nothing at random: give initial.random_radius_m (instead of initial.offsets_m) or turn on an injector ([noise], [actuator], [perturbation], [faults])".into()
        ));
    }
    if a.first_seed.checked_add(a.seeds).is_none_or(|e| e > i64::MAX as u64) {
        bail!(super::sim::BadScenario(format!(
            "--first-seed {}: seeds up to first + seeds − 1 must be ≤ 2^63 − 1",
            a.first_seed
        )));
    }
    let dir = run_dir(a.out.as_deref(), "montecarlo")?;
    let seeds: Vec<u64> = (0..a.seeds).map(|k| a.first_seed + k).collect();
    let jobs = if a.full_loop { 1 } else { a.jobs.unwrap_or_else(default_jobs).clamp(1, seeds.len()) };
    let mut results: Vec<McRow> = if a.full_loop {
        loop_runs(a, &base, &dir, &seeds)?
    } else {
        let chunk = seeds.len().div_ceil(jobs);
        std::thread::scope(|sc| {
            let hs: Vec<_> = seeds
                .chunks(chunk)
                .map(|c| {
                    let input = &a.input;
                    sc.spawn(move || {
                        c.iter()
                            .map(|seed| {
                                let mut set = input.set.clone();
                                set.extend(seed_sets(*seed));
                                let s = super::sim::load_scenario(input.scenario.as_deref(), &set)?;
                                let f = run(&Setup::from_scenario(&s), &mut Quiet);
                                Ok(McRow::of(*seed, &serde_json::to_value(&f)?))
                            })
                            .collect::<anyhow::Result<Vec<_>>>()
                    })
                })
                .collect();
            hs.into_iter()
                .map(|h| h.join().expect("Monte Carlo thread panicked"))
                .collect::<anyhow::Result<Vec<Vec<McRow>>>>()
        })?
        .into_iter()
        .flatten()
        .collect()
    };
    results.sort_by_key(|r| r.seed);
    let threshold = base.sail.side_m;
    let mut csv = String::from(
        "seed,min_pair_distance_m,avoidance_triggers,close_approaches,dv_mean_m_s,converged_after_s,final_altitude_error_m,trajectory_hash\n",
    );
    for f in &results {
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
    let mut minp: Vec<f64> = results.iter().map(|r| r.min_pair_distance_m).collect();
    let mut trig: Vec<f64> = results.iter().map(|r| r.avoidance_triggers as f64).collect();
    let mut dv: Vec<f64> = results.iter().map(|r| r.dv_mean_m_s).collect();
    let mut conv: Vec<f64> = results.iter().filter_map(|r| r.converged_after_s).collect();
    let worst =
        results.iter().min_by(|x, y| x.min_pair_distance_m.total_cmp(&y.min_pair_distance_m)).map_or(0, |r| r.seed);
    let agg = Aggregate {
        runs: results.len() as u64,
        first_seed: a.first_seed,
        full_loop: a.full_loop,
        seed_keys: SEED_KEYS,
        collision_threshold_m: threshold,
        collisions: minp.iter().filter(|d| **d < threshold).count() as u64,
        converged_runs: conv.len() as u64,
        min_pair_distance_m: stat(&mut minp),
        avoidance_triggers: stat(&mut trig),
        dv_ctrl_m_s_mean_per_sail: stat(&mut dv),
        convergence_time_s: if conv.is_empty() { None } else { Some(stat(&mut conv)) },
        worst_seed: worst,
    };
    let p = dir.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(&agg)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    // Distribution plots: sorted values against their rank (an empirical CDF).
    for (name, vals, unit) in
        [("min_pair_distance", &minp, "m"), ("dv_mean_per_sail", &dv, "m/s"), ("avoidance_triggers", &trig, "")]
    {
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
        std::fs::write(&path, h.render()).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let s = &agg;
    println!(
        "montecarlo: {} seeds ({}..{}) of {} {}",
        s.runs,
        a.first_seed,
        a.first_seed + a.seeds - 1,
        base.name,
        if a.full_loop {
            "over the full loop, one run after another".to_string()
        } else {
            format!("on {jobs} threads")
        }
    );
    println!("  {:<28} {:>10} {:>10} {:>10} {:>10} {:>10}", "", "min", "p10", "median", "p90", "max");
    for (k, st) in [
        ("min pair distance [m]", &s.min_pair_distance_m),
        ("avoidance triggers", &s.avoidance_triggers),
        ("Δv per sail, mean [m/s]", &s.dv_ctrl_m_s_mean_per_sail),
    ] {
        println!("  {k:<28} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>10.3}", st.min, st.p10, st.median, st.p90, st.max);
    }
    if let Some(c) = &s.convergence_time_s {
        println!(
            "  {:<28} {:>10.0} {:>10.0} {:>10.0} {:>10.0} {:>10.0}",
            "convergence time [s]", c.min, c.p10, c.median, c.p90, c.max
        );
    }
    println!(
        "  collisions (pair closer than the sail side, {threshold} m): {} of {} runs; converged: {}",
        s.collisions, s.runs, s.converged_runs
    );
    let mut again: Vec<String> = a.input.scenario.iter().map(|p| p.display().to_string()).collect();
    again.extend(a.input.set.iter().chain(&seed_sets(worst)).map(|s| format!("--set {s}")));
    println!(
        "  worst seed {worst}: re-run with `sailtow {} {}`",
        if a.full_loop { "run" } else { "sim" },
        again.join(" ")
    );
    println!("run folder: {}", dir.display());
    Ok(())
}
