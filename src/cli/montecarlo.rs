//! `sailtow montecarlo`: many seeds of the in-process simulation (or of
//! the full loop with `--loop`), aggregated. Run k uses seed S = first + k
//! for every generator of the scenario (`initial.seed` for random offsets,
//! and the seeds of `[noise]`, `[actuator]`, `[perturbation]`, `[faults]`);
//! each run's seed is recorded so any one can be re-run with the `--set`
//! line the table prints. The campaign is `crate::montecarlo`'s.

use super::default_jobs;
use super::sim::{ScenarioArgs, run_dir};
use crate::montecarlo::{Aggregate, McRow, seed_sets};
use clap::Args;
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
    #[arg(long, value_parser = super::args::jobs)]
    pub jobs: Option<usize>,
    /// Run folder (default: runs/montecarlo-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run the full iceoryx2 loop (`sailtow run`, plant and sail processes)
    /// for each seed, one after another, instead of the in-process simulation.
    #[arg(long = "loop")]
    pub full_loop: bool,
}

/// Run `sailtow montecarlo`.
///
/// # Errors
/// Scenario problems and file errors.
pub fn run_mc(a: &MonteCarloArgs) -> anyhow::Result<()> {
    let base = a.input.load()?;
    if a.full_loop {
        crate::load::refuse_in_loop(&base, "sailtow montecarlo --loop")?;
        if let Some(j) = a.jobs {
            return Err(crate::load::BadScenario(format!(
                "--jobs {j} cannot be used with --loop: the loop runs one after another (each is a plant and its sail processes)"
            ))
            .into());
        }
    }
    crate::montecarlo::check(&base, a.first_seed, a.seeds)?;
    let dir = run_dir(a.out.as_deref(), "montecarlo")?;
    let seeds: Vec<u64> = (0..a.seeds).map(|k| a.first_seed + k).collect();
    let jobs = if a.full_loop { 1 } else { a.jobs.unwrap_or_else(default_jobs).clamp(1, seeds.len()) };
    let (scenario, set) = (a.input.scenario.as_deref(), &a.input.set);
    let mut results: Vec<McRow> = if a.full_loop {
        crate::montecarlo::loop_runs(scenario, set, &dir, &seeds, &mut |k, seed, sub, o, s| {
            eprintln!(
                "montecarlo: run {} of {} (seed {seed}, {:?} loop) → {}",
                k + 1,
                seeds.len(),
                base.run_loop.mode,
                sub.display()
            );
            super::run::execute(o, s, true)
        })?
    } else {
        crate::montecarlo::sim_runs(scenario, set, &seeds, jobs)?
    };
    let agg = crate::montecarlo::aggregate(&mut results, a.first_seed, a.full_loop, base.sail.side_m);
    crate::montecarlo::write_files(&dir, &results, &agg)?;
    print_aggregate(a, &base.name, jobs, &agg);
    println!("run folder: {}", dir.display());
    Ok(())
}

/// The table, and how to re-run the worst seed.
fn print_aggregate(a: &MonteCarloArgs, name: &str, jobs: usize, s: &Aggregate) {
    println!(
        "montecarlo: {} seeds ({}..{}) of {} {}",
        s.runs,
        a.first_seed,
        a.first_seed + a.seeds - 1,
        name,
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
        "  collisions (pair closer than the sail side, {} m): {} of {} runs; converged: {}",
        s.collision_threshold_m, s.collisions, s.runs, s.converged_runs
    );
    let worst = s.worst_seed;
    let mut again: Vec<String> = a.input.scenario.iter().map(|p| p.display().to_string()).collect();
    again.extend(a.input.set.iter().chain(&seed_sets(worst)).map(|s| format!("--set {s}")));
    println!(
        "  worst seed {worst}: re-run with `sailtow {} {}`",
        if a.full_loop { "run" } else { "sim" },
        again.join(" ")
    );
}
