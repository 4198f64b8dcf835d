//! `sailtow montecarlo`: many seeds of the in-process simulation,
//! aggregated. Each run's seed is recorded so any one can be re-run with
//! `sailtow sim --set initial.seed=S`.

use super::default_jobs;
use super::sim::{ScenarioArgs, run_dir};
use crate::metrics::FormationSummary;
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
    /// Run the full iceoryx2 loop for each seed instead (not yet supported).
    #[arg(long = "loop")]
    pub full_loop: bool,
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
    collision_threshold_m: f64,
    collisions: u64,
    converged_runs: u64,
    min_pair_distance_m: Stat,
    avoidance_triggers: Stat,
    dv_ctrl_m_s_mean_per_sail: Stat,
    convergence_time_s: Option<Stat>,
    worst_seed: u64,
}

/// Run `sailtow montecarlo`.
///
/// # Errors
/// Scenario problems and file errors.
pub fn run_mc(a: &MonteCarloArgs) -> anyhow::Result<()> {
    if a.full_loop {
        bail!(super::sim::BadScenario(
            "--loop: Monte Carlo over the full iceoryx2 loop is not implemented yet; drop --loop for the in-process simulation".into()
        ));
    }
    let base = a.input.load()?;
    if !matches!(base.initial.offsets, InitialOffsets::Random { .. }) {
        bail!(super::sim::BadScenario(
            "initial: Monte Carlo varies initial.seed, so the scenario needs initial.random_radius_m (it gives initial.offsets_m)".into()
        ));
    }
    let dir = run_dir(a.out.as_deref(), "montecarlo")?;
    let seeds: Vec<u64> = (0..a.seeds).map(|k| a.first_seed + k).collect();
    let jobs = a.jobs.unwrap_or_else(default_jobs).clamp(1, seeds.len());
    let chunk = seeds.len().div_ceil(jobs);
    let mut results: Vec<(u64, FormationSummary)> = std::thread::scope(|sc| {
        let hs: Vec<_> = seeds
            .chunks(chunk)
            .map(|c| {
                let base = &base;
                sc.spawn(move || {
                    c.iter()
                        .map(|seed| {
                            let mut s = base.clone();
                            if let InitialOffsets::Random { seed: sd, .. } = &mut s.initial.offsets {
                                *sd = *seed;
                            }
                            (*seed, run(&Setup::from_scenario(&s), &mut Quiet))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().expect("Monte Carlo thread panicked")).collect()
    });
    results.sort_by_key(|r| r.0);
    let threshold = base.sail.side_m;
    let mut csv = String::from(
        "seed,min_pair_distance_m,avoidance_triggers,close_approaches,dv_mean_m_s,converged_after_s,final_altitude_error_m,trajectory_hash\n",
    );
    for (seed, f) in &results {
        let dv = f.dv_ctrl_m_s.iter().sum::<f64>() / f.dv_ctrl_m_s.len() as f64;
        let _ = writeln!(
            csv,
            "{seed},{},{},{},{dv},{},{},{}",
            f.min_pair_distance_m,
            f.avoidance_triggers,
            f.close_approaches,
            f.converged_after_s.map_or(String::new(), |t| t.to_string()),
            f.final_altitude_error_m,
            f.trajectory_hash
        );
    }
    let p = dir.join("montecarlo.csv");
    std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))?;
    let mut minp: Vec<f64> = results.iter().map(|r| r.1.min_pair_distance_m).collect();
    let mut trig: Vec<f64> = results.iter().map(|r| r.1.avoidance_triggers as f64).collect();
    let mut dv: Vec<f64> =
        results.iter().map(|r| r.1.dv_ctrl_m_s.iter().sum::<f64>() / r.1.dv_ctrl_m_s.len() as f64).collect();
    let mut conv: Vec<f64> = results.iter().filter_map(|r| r.1.converged_after_s).collect();
    let worst =
        results.iter().min_by(|x, y| x.1.min_pair_distance_m.total_cmp(&y.1.min_pair_distance_m)).map_or(0, |r| r.0);
    let agg = Aggregate {
        runs: results.len() as u64,
        first_seed: a.first_seed,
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
    }
    let s = &agg;
    println!(
        "montecarlo: {} seeds ({}..{}) of {} on {jobs} threads",
        s.runs,
        a.first_seed,
        a.first_seed + a.seeds - 1,
        base.name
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
    println!("  worst seed {worst}: re-run with `sailtow sim --set initial.seed={worst}`");
    println!("run folder: {}", dir.display());
    Ok(())
}
