//! `sailtow run`: the real-time loop — plant and per-sail controller
//! processes over iceoryx2 — and its run folder.

use super::sim::{ScenarioArgs, run_dir};
use crate::finish::finish_run;
pub use crate::orchestrate::run_id_or_new;
use crate::orchestrate::{RunOptions, RunOutcome, orchestrate};
use crate::runfolder::{EndedBy, LoopSummary};
use crate::scenario::LoopMode;
use anyhow::bail;
use clap::Args;
use std::path::{Path, PathBuf};

/// Flags of `sailtow run`.
#[derive(Debug, Clone, Args, Default)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Run folder (default: runs/run-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run id (default: a fresh one); service names are sailtow/<run id>/…
    #[arg(long)]
    pub run_id: Option<String>,
    /// No live status line; print only the run folder.
    #[arg(long)]
    pub quiet: bool,
    /// Sails to leave to foreign controllers (e.g. 1,3): they are not
    /// started; the plant waits `loop.connect_timeout_s` for a process to
    /// play each, and standard error says the command line and run id.
    #[arg(long, value_name = "LIST", value_delimiter = ',', num_args = 1)]
    pub external_sails: Vec<usize>,
    /// Sails played on another host (e.g. 0,1,2,3,4,5): not started here; the link
    /// (`sailtow-bridge`, over Zenoh TCP) relays them, and standard error says the
    /// `sailtow sails` command to start there. Needs --listen.
    #[arg(long, value_name = "LIST", value_delimiter = ',', num_args = 1, requires = "listen")]
    pub remote_sails: Vec<usize>,
    /// With --remote-sails: where the link listens for the sail host, tcp/ADDR:PORT
    /// (an IP address of this host; it listens there only).
    #[arg(long, value_name = "tcp/ADDR:PORT", value_parser = super::args::link_endpoint, requires = "remote_sails")]
    pub listen: Option<String>,
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
    #[command(flatten)]
    pub live: super::sim::LiveArgs,
}

/// `--external-sails` against the scenario's sails: each exists, once.
///
/// # Errors
/// [`crate::load::BadScenario`] naming the flag, the value and the range.
pub fn check_external_sails(list: &[usize], n: usize) -> Result<Vec<usize>, crate::load::BadScenario> {
    let mut out: Vec<usize> = Vec::with_capacity(list.len());
    for &i in list {
        if i >= n {
            return Err(crate::load::BadScenario(format!(
                "--external-sails {i}: sail {i} does not exist; sail.count = {n}, so sails are 0 to {}",
                n - 1
            )));
        }
        if out.contains(&i) {
            return Err(crate::load::BadScenario(format!("--external-sails: sail {i} is listed twice")));
        }
        out.push(i);
    }
    out.sort_unstable();
    Ok(out)
}

/// `loop.mode` as the scenario and summary.json spell it.
fn mode_name(m: LoopMode) -> &'static str {
    match m {
        LoopMode::Realtime => "realtime",
        LoopMode::Lockstep => "lockstep",
    }
}

/// Print the final table of a loop run.
pub fn print_table(s: &LoopSummary) {
    let c = &s.counts;
    println!(
        "run {}: {} mode, {} ticks in {:.2} s ({:.0} ticks/s){}",
        s.run_id,
        mode_name(s.mode),
        c.ticks,
        s.wall_s,
        s.achieved_rate_hz,
        if s.ended_by == EndedBy::Completed {
            String::new()
        } else {
            format!(" — {}", s.ended_by.as_str().to_uppercase())
        }
    );
    println!(
        "  {:<24} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency [µs]", "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    );
    for (k, h) in [
        ("round_trip", &s.round_trip),
        ("round_trip_complete", &s.round_trip_complete),
        ("round_trip_co_corrected", &s.round_trip_co_corrected),
        ("state_one_way", &s.state_one_way),
        ("sail_compute", &s.sail_compute),
        ("tick_lateness", &s.tick_lateness),
    ] {
        println!(
            // The count unpadded, as it was printed from the JSON value.
            "  {:<24} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {}",
            k, h.p50_us, h.p90_us, h.p99_us, h.p999_us, h.p9999_us, h.max_us, h.count
        );
    }
    println!(
        "  ticks {}  complete {}  incomplete {}  late {}  missed {}  stale {}  lost {}  censored {}  duplicate {}  rejected {}  stalls {}",
        c.ticks,
        c.complete,
        c.incomplete,
        c.late_per_sail.iter().sum::<u64>(),
        c.missed,
        c.stale,
        c.lost_per_sail.iter().sum::<u64>(),
        c.censored,
        c.duplicate,
        c.rejected,
        c.stalls
    );
    let fm = &s.formation;
    println!(
        "  formation: min pair {:.2} m, avoidance triggers {}, final altitude error {:.3e} m, max target error {:.2} m",
        fm.min_pair_distance_m, fm.avoidance_triggers, fm.final_altitude_error_m, fm.max_target_error_m
    );
    let inj = &s.injected;
    let kinds = [
        ("dropout", inj.dropout),
        ("drop_reply", inj.drop_reply),
        ("freeze", inj.freeze),
        ("crash", inj.crash),
        ("delay", inj.delay),
        ("clock_jitter", inj.clock_jitter),
        ("saturated", inj.saturated),
    ];
    if kinds.iter().any(|(_, n)| *n > 0) {
        let parts: Vec<String> = kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!("  injected: {} (faults.csv)", parts.join("  "));
    }
    println!("  trajectory hash {}", s.trajectory_hash);
}

/// One line per process of what /proc said about its real-time settings,
/// when any were asked for.
pub fn print_realtime(rt: &crate::rt::RtSettings, out: &RunOutcome) {
    if !rt.any() {
        return;
    }
    let asked = rt.to_args().join(" ");
    println!("  realtime settings asked for: {asked}; in force (/proc):");
    let w = out.realtime.iter().map(|p| p.process.chars().count()).max().unwrap_or(8).max(8);
    for p in &out.realtime {
        let r = &p.rt;
        println!(
            "    {:<w$} pid {:<7} {} priority {}  CPUs {}  VmLck {} kB  timer slack {}{}",
            p.process,
            p.pid,
            r.policy,
            r.rt_priority,
            r.cpus_allowed_list,
            r.vm_lck_kb,
            r.timer_slack_ns.map_or("?".into(), |n| format!("{n} ns")),
            match (r.holds_cpu_latency_request, r.cpu_latency_target_us) {
                (true, Some(us)) => format!("  CPU latency request held (machine's target {us} µs)"),
                (true, None) => "  CPU latency request held".into(),
                (false, _) => String::new(),
            }
        );
    }
}

/// The loop options of a run of scenario `s` into `dir`.
///
/// # Errors
/// When the running executable cannot be found.
pub fn loop_options(
    input: &ScenarioArgs,
    s: &crate::scenario::Scenario,
    dir: &Path,
    run_id: String,
    rt: &crate::rt::RtSettings,
) -> anyhow::Result<RunOptions> {
    RunOptions::for_scenario(input.scenario.clone(), input.set.clone(), s, dir, run_id, rt)
}

/// Run `sailtow run`; returns the process exit code.
///
/// # Errors
/// Scenario problems (status 2), failed processes, file errors.
pub fn run_loop(a: &RunArgs) -> anyhow::Result<()> {
    let s = a.input.load()?;
    crate::load::refuse_in_loop(&s, "sailtow run")?;
    let dir = run_dir(a.out.as_deref(), "run")?;
    let run_id = run_id_or_new(a.run_id.as_deref())?;
    let external = check_external_sails(&a.external_sails, s.sail.count)?;
    let mut o = loop_options(&a.input, &s, &dir, run_id, &a.rt)?;
    o.status_line = !a.quiet;
    let remote = check_external_sails(&a.remote_sails, s.sail.count)
        .map_err(|e| crate::load::BadScenario(e.0.replace("--external-sails", "--remote-sails")))?;
    if let Some(i) = remote.iter().find(|i| external.contains(i)) {
        bail!(crate::load::BadScenario(format!(
            "sail {i} is in both --external-sails and --remote-sails: a sail is played in one place"
        )));
    }
    o.external_sails = external;
    if let Some(listen) = &a.listen {
        o.remote = Some(crate::orchestrate::RemoteSails { sails: remote, listen: listen.clone() });
    }
    let live = a.live.start(&dir, &s)?;
    if let Some(l) = &live {
        o.supervision_tap = Some(l.supervision_tap());
        o.plant_extra_args.extend(["--flush-every-s".into(), crate::live::FLUSH_EVERY_S.to_string()]);
    }
    let r = execute(&o, &s, a.quiet);
    super::sim::finish_live(live, a.quiet)?;
    r.map(|_| ())
}

/// Run the processes, complete the run folder ([`finish_run`]) and print
/// the table (or, quiet, the folder). Returns summary.json as written.
///
/// # Errors
/// Failed or interrupted processes (after writing everything), file
/// errors; [`crate::orchestrate::WallLimit`] for a run that passed
/// `o.wall_limit_s`.
pub fn execute(o: &RunOptions, s: &crate::scenario::Scenario, quiet: bool) -> anyhow::Result<LoopSummary> {
    let dir = &o.out_dir;
    let out = orchestrate(o)?;
    let summary = finish_run(dir, s, o, &out)?;
    if let Some(sum) = &summary {
        if quiet {
            println!("{}", dir.display());
        } else {
            print_table(sum);
            if let Some(b) = sum.extra.get("baseline") {
                super::sim::print_baseline(b);
            }
            print_realtime(&o.rt, &out);
            println!("run folder: {}", dir.display());
        }
    }
    if out.timed_out {
        return Err(
            crate::orchestrate::WallLimit { run_id: o.run_id.clone(), limit_s: o.wall_limit_s.unwrap_or(0.0) }.into()
        );
    }
    if !out.failures.is_empty() {
        bail!("run {} failed: {}", o.run_id, out.failures.join("; "));
    }
    let Some(summary) = summary else {
        bail!("the plant wrote no summary ({})", dir.join("summary.json").display());
    };
    if let Some(e) = summary.formation.not_finite_error() {
        bail!("run {}: {e}; run folder {}", o.run_id, dir.display());
    }
    if out.restarts.iter().any(|r| *r > 0) && !quiet {
        println!("  restarts per sail {:?} (supervision.csv)", out.restarts);
    }
    if out.interrupted {
        bail!("interrupted: what was measured so far is in {}", dir.display());
    }
    Ok(summary)
}
