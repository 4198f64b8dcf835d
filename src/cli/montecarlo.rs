//! `sailtow montecarlo`: many seeds of the in-process simulation (or of
//! the full loop with `--loop`), aggregated. Run k uses seed S = first + k
//! for every generator of the scenario (`initial.seed` for random offsets,
//! and the seeds of `[noise]`, `[actuator]`, `[perturbation]`, `[faults]`);
//! each run's seed is recorded so any one can be re-run with the `--set`
//! line the table prints. `--shard K/N` runs one block of the seeds, and
//! `sailtow montecarlo merge DIR…` checks the shards' folders and writes
//! what one run of every seed writes. The campaign is `crate::montecarlo`'s.

use super::default_jobs;
use super::sim::{ScenarioArgs, run_dir};
use crate::load::BadScenario;
use crate::montecarlo::{
    Aggregate, Case, McRow, Shard, ShardManifest, Status, seed_list, seed_sets, seeds_named, sh_quote,
};
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// Flags of `sailtow montecarlo`.
#[derive(Debug, Clone, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct MonteCarloArgs {
    /// Merge the folders of a campaign's shards.
    #[command(subcommand)]
    pub command: Option<McCommand>,
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Number of seeds (runs) of the campaign, all shards together.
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
    /// Run only shard K of N (K from 1 to N, N at most --seeds): the K-th of N
    /// contiguous blocks of the seeds, sizes within one; merge the N folders
    /// with `sailtow montecarlo merge`.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Stop a try of a case that runs longer than S seconds of wall time, in
    /// (0, 2592000]; after its retries its row says `timeout` (default: no limit).
    #[arg(long, value_name = "S", value_parser = super::args::case_timeout_s)]
    pub case_timeout_s: Option<f64>,
    /// Try a case again, up to R more times (0 to 100), when a try timed out
    /// or, with --loop, its processes failed.
    #[arg(long, value_name = "R", default_value_t = 0, value_parser = super::args::retries)]
    pub retries: u32,
    /// Write each case's input (cases/<seed>/input.json, scenario.toml and
    /// command.sh, which runs it alone) and run nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// Subcommands of `sailtow montecarlo`.
#[derive(Debug, Clone, Subcommand)]
pub enum McCommand {
    /// Check the folders of a campaign's shards (seeds without gap or overlap,
    /// one scenario hash, one sailtow version) and write what one run of every
    /// seed writes: the table, montecarlo.csv, summary.json, plots.
    Merge(MergeArgs),
}

/// Flags of `sailtow montecarlo merge`.
#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The shards' folders (`--out` of each `sailtow montecarlo --shard K/N`), in any order.
    #[arg(value_name = "DIR", required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// Run folder of the merged campaign (default: runs/montecarlo-<unix time>); not a shard's.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Run `sailtow montecarlo` (or `montecarlo merge`).
///
/// # Errors
/// Scenario problems and bad flags (status 2), file errors, cases that did
/// not end (after writing everything).
pub fn run_mc(a: &MonteCarloArgs) -> anyhow::Result<()> {
    if let Some(McCommand::Merge(m)) = &a.command {
        return run_merge(m);
    }
    let base = a.input.load()?;
    if a.full_loop {
        crate::load::refuse_in_loop(&base, "sailtow montecarlo --loop")?;
        if let Some(j) = a.jobs {
            return Err(BadScenario(format!(
                "--jobs {j} cannot be used with --loop: the loop runs one after another (each is a plant and its sail processes)"
            ))
            .into());
        }
    }
    crate::montecarlo::check(&base, a.first_seed, a.seeds)?;
    let shard = a.shard.unwrap_or(Shard::ALL);
    shard.check(a.seeds)?;
    let seeds = shard.seeds(a.first_seed, a.seeds);
    let dir = run_dir(a.out.as_deref(), "montecarlo")?;
    let (scenario, set) = (a.input.scenario.as_deref(), &a.input.set);
    let policy = crate::montecarlo::CasePolicy { timeout_s: a.case_timeout_s, retries: a.retries };
    if a.dry_run {
        let cases = crate::montecarlo::write_case_inputs(&dir, scenario, set, &seeds, a.full_loop, policy)?;
        println!(
            "montecarlo --dry-run: {} case(s), {}{}, of {}: nothing ran",
            cases.len(),
            seeds_named(&seeds),
            if a.shard.is_some() { format!(" (shard {shard})") } else { String::new() },
            base.name
        );
        if let Some(c) = cases.first() {
            println!("  run one alone: sh {}", c.join("command.sh").display());
        }
        println!("case folders: {}", dir.join("cases").display());
        return Ok(());
    }
    let manifest = ShardManifest::new(&base, scenario, set, a.full_loop, (a.first_seed, a.seeds), shard);
    // First, so that the folder of a shard that died says what it was.
    manifest.write(&dir)?;
    let jobs = if a.full_loop { 1 } else { a.jobs.unwrap_or_else(default_jobs).clamp(1, seeds.len()) };
    let cases: Vec<Case> = if a.full_loop {
        crate::montecarlo::loop_runs(scenario, set, &dir, &seeds, policy, &mut |k, seed, sub, o, s| {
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
        crate::montecarlo::sim_runs(scenario, set, &seeds, jobs, policy)?
    };
    let lines = crate::montecarlo::case_lines(&cases, &crate::montecarlo::host_name());
    let how = if a.full_loop {
        "over the full loop, one run after another".to_string()
    } else {
        format!("on {jobs} threads")
    };
    finish(&dir, &manifest, cases.into_iter().map(|c| c.row).collect(), &lines, &how)
}

/// `sailtow montecarlo merge`.
fn run_merge(m: &MergeArgs) -> anyhow::Result<()> {
    if let Some(out) = &m.out
        && let Ok(o) = out.canonicalize()
        && m.dirs.iter().any(|d| d.canonicalize().is_ok_and(|c| c == o))
    {
        return Err(BadScenario(format!(
            "--out {}: is one of the shard folders; merge into a folder of its own",
            out.display()
        ))
        .into());
    }
    let merged = crate::montecarlo::merge(&m.dirs)?;
    let dir = run_dir(m.out.as_deref(), "montecarlo")?;
    merged.manifest.write(&dir)?;
    let how = format!("merged from {} shard folder(s)", m.dirs.len());
    finish(&dir, &merged.manifest, merged.rows, &merged.case_lines, &how)
}

/// Aggregate, write the files, print the table; fail (after all that)
/// when a case did not end.
fn finish(
    dir: &std::path::Path,
    m: &ShardManifest,
    mut rows: Vec<McRow>,
    lines: &[String],
    how: &str,
) -> anyhow::Result<()> {
    let first = m.shard_first_seed;
    let agg = crate::montecarlo::aggregate(&mut rows, first, m.full_loop, m.collision_threshold_m);
    crate::montecarlo::write_files(dir, &rows, agg.as_ref(), lines)?;
    print_aggregate(m, how, agg.as_ref(), &rows);
    println!("run folder: {}", dir.display());
    let with = |st: Status| rows.iter().filter(|r| r.status == st).map(|r| r.seed).collect::<Vec<_>>();
    let (timed_out, failed) = (with(Status::Timeout), with(Status::Failed));
    if !timed_out.is_empty() || !failed.is_empty() {
        let mut what = Vec::new();
        if !timed_out.is_empty() {
            what.push(format!("{} timed out", seeds_named(&timed_out)));
        }
        if !failed.is_empty() {
            what.push(format!("{} failed", seeds_named(&failed)));
        }
        anyhow::bail!(
            "{} of {} case(s) did not end on any try ({}): montecarlo.csv says so in their rows, cases.csv has their tries",
            timed_out.len() + failed.len(),
            rows.len(),
            what.join("; ")
        );
    }
    Ok(())
}

/// The table, and how to re-run the worst seed.
fn print_aggregate(m: &ShardManifest, how: &str, agg: Option<&Aggregate>, rows: &[McRow]) {
    let last = m.first_seed + m.seeds - 1;
    let which = if m.shard == Shard::ALL {
        format!("{} seeds ({}..{last})", m.seeds, m.first_seed)
    } else {
        format!(
            "shard {}: {} of {} seeds ({} of {}..{last})",
            m.shard,
            m.shard_seed_count,
            m.seeds,
            seed_list(&m.shard_seeds()),
            m.first_seed
        )
    };
    println!("montecarlo: {which} of {} {how}", m.scenario_name);
    let Some(s) = agg else {
        println!("  no case ended: no figure to aggregate");
        return;
    };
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
    let done = rows.iter().filter(|r| r.status == Status::Ok).count();
    println!(
        "  collisions (pair closer than the sail side, {} m): {} of {done} runs; converged: {}",
        s.collision_threshold_m, s.collisions, s.converged_runs
    );
    for (what, seeds) in [("timed out", &s.timed_out_seeds), ("failed", &s.failed_seeds)] {
        if !seeds.is_empty() {
            println!("  {what} on every try, left out of the figures: {}", seeds_named(seeds));
        }
    }
    let worst = s.worst_seed;
    let mut again: Vec<String> = m.scenario.iter().map(|p| sh_quote(&p.display().to_string())).collect();
    again.extend(m.set.iter().chain(&seed_sets(worst)).map(|s| format!("--set {}", sh_quote(s))));
    println!(
        "  worst seed {worst}: re-run with `sailtow {} {}`",
        if m.full_loop { "run" } else { "sim" },
        again.join(" ")
    );
}
