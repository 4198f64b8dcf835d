//! `sailtow bench`: the loop against its floors, interleaved in one run on
//! the same machine: the timer floor, the IPC floor (same processes,
//! trivial compute), the full loop, the same loop on threads over
//! crossbeam channels, the full loop with one controller process for every
//! sail, and lockstep throughput. The measurements are `crate::bench`'s.

use super::args;
use super::sim::{ScenarioArgs, run_dir};
use crate::bench::{
    Bench, BenchConfig, BenchReport, Measured, TARGET_CPU_AT_MOST, TARGET_LOCKSTEP_AT_LEAST, TARGET_P99_AT_MOST,
};
use crate::gate::{Baseline, Report};
use crate::load::BadScenario;
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;

/// Flags of `sailtow bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Tick rates to measure [Hz], comma-separated: 1 to 16 rates, each in [1, 100000].
    #[arg(long, value_delimiter = ',', default_value = "1000,10000", value_parser = args::rate_hz, allow_negative_numbers = true)]
    pub rate_hz: Vec<f64>,
    /// Wall time of each measurement at each rate, split over the rounds [s], in (0, 3600];
    /// each round's share must be at least 10 ticks at every rate.
    #[arg(long, default_value_t = 10.0, value_parser = args::measure_s, allow_negative_numbers = true)]
    pub duration_s: f64,
    /// Rounds: the five measurements are interleaved this many times (1 to 100).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub rounds: u32,
    /// Controls are due this fraction of a period after the slot, in (0, 1] (default:
    /// the scenario's loop.deadline_fraction, as a run has it).
    #[arg(long, value_parser = args::deadline_fraction, allow_negative_numbers = true)]
    pub deadline_fraction: Option<f64>,
    /// Ticks of each lockstep throughput measurement (20 to 10^8; a round also runs a tenth of them).
    #[arg(long, default_value_t = 50_000, value_parser = clap::value_parser!(u64).range(20..=100_000_000))]
    pub lockstep_ticks: u64,
    /// Write the results as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write a percentile plot (SVG).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// A bench --json report to compare with (needs --max-regression): the ratios of the loops to
    /// their floors, each measured interleaved in its own run; exit 7 when one is worse by more.
    #[arg(long, value_name = "FILE", requires = "max_regression")]
    pub baseline: Option<PathBuf>,
    /// The change against --baseline allowed per ratio, in % of its value, in [0, 1000].
    #[arg(long, value_name = "PCT", value_parser = args::regression_pct, allow_negative_numbers = true, requires = "baseline")]
    pub max_regression: Option<f64>,
    /// With --baseline: measure nothing, gate this stored bench --json report instead (a CI
    /// job that keeps its reports compares them so).
    #[arg(long, value_name = "FILE", requires = "baseline")]
    pub compare: Option<PathBuf>,
    /// Also measure the loop across two hosts (network namespaces on this machine, joined by a
    /// veth pair) against a bare Zenoh ping-pong of the same payloads between them, interleaved,
    /// at 1 kHz, each round's share of --duration-s: root only, and sailtow-bridge beside sailtow
    /// (cargo build --release -p sailtow-bridge).
    #[arg(long)]
    pub link: bool,
    /// Folder for the runs' own folders (default: runs/bench-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Real-time settings: for the plant and sail processes, and for this
    /// process too (the timer floor and the threads loop run in it).
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

fn row(name: &str, m: &Measured) {
    let l = &m.latency;
    println!(
        "  {name:<21} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>9.3}% {:>6.2}",
        l.p50_us,
        l.p90_us,
        l.p99_us,
        l.p999_us,
        l.max_us,
        100.0 * m.complete_fraction,
        m.cpu_cores
    );
}

/// The most rates one bench measures.
const MAX_RATES: usize = 16;

/// Flags that are each in range but do not fit together: too many rates,
/// or a round's share of `--duration-s` under 10 ticks at some rate.
fn check_sizes(a: &BenchArgs) -> Result<(), BadScenario> {
    if a.rate_hz.is_empty() || a.rate_hz.len() > MAX_RATES {
        return Err(BadScenario(format!(
            "invalid value for '--rate-hz': {} rates given; 1 to {MAX_RATES} are allowed",
            a.rate_hz.len()
        )));
    }
    for r in &a.rate_hz {
        let ticks = (a.duration_s / f64::from(a.rounds) * r).round();
        if ticks < 10.0 {
            return Err(BadScenario(format!(
                "--duration-s {} over --rounds {} at --rate-hz {r} is {ticks} ticks per round; at least 10 are needed \
                 (raise --duration-s or lower --rounds)",
                a.duration_s, a.rounds
            )));
        }
    }
    Ok(())
}

/// Run `sailtow bench`.
///
/// # Errors
/// Scenario problems, failed runs, file errors.
pub fn run_bench(a: &BenchArgs) -> anyhow::Result<std::process::ExitCode> {
    if let (Some(new), Some(old), Some(pct)) = (&a.compare, &a.baseline, a.max_regression) {
        return Ok(crate::gate::compare_stored(Report::Bench, new, old, pct).map_err(BadScenario)?);
    }
    let s = a.input.load()?;
    crate::load::refuse_in_loop(&s, "sailtow bench")?;
    check_sizes(a)?;
    if a.link {
        crate::bench::link::check()?;
    }
    // A bad baseline fails now, not after the measurements.
    let baseline = match (&a.baseline, a.max_regression) {
        (Some(p), Some(pct)) => {
            Some(Baseline::load(Report::Bench, p, pct, s.sail.count, a.rate_hz[0]).map_err(BadScenario)?)
        }
        _ => None,
    };
    // The in-process measurements (timer floor, threads) run here.
    let refused = a.rt.apply("sailtow bench");
    let dir = run_dir(a.out.as_deref(), "bench")?;
    let cfg = BenchConfig {
        scenario: a.input.scenario.clone(),
        set: a.input.set.clone(),
        duration_s: a.duration_s,
        rounds: a.rounds,
        deadline_fraction: a.deadline_fraction.unwrap_or(s.run_loop.deadline_fraction),
        lockstep_ticks: a.lockstep_ticks,
        rt: a.rt.clone(),
        dir,
    };
    let layout = match s.run_loop.sail_processes {
        crate::scenario::SailProcesses::PerSail => "one process per sail",
        crate::scenario::SailProcesses::One => "one process for every sail",
    };
    let deadline_fraction = cfg.deadline_fraction;
    let link_cfg = a.link.then(|| (cfg.clone(), s.clone()));
    let mut bench = Bench::new(cfg, s, refused);
    let rounds = bench.rounds();
    for &rate in &a.rate_hz {
        bench.measure_rate(rate, &mut |round| {
            eprintln!("bench: {rate} Hz, round {}/{rounds}: {}", round + 1, crate::bench::rate_round_order(round));
        })?;
    }
    eprintln!("bench: lockstep throughput, {} ticks each", a.lockstep_ticks);
    let mut report = bench.finish()?;
    if let Some((cfg, s)) = &link_cfg {
        let ticks = (a.duration_s / f64::from(rounds) * crate::bench::link::LINK_RATE_HZ).round() as u64;
        match crate::bench::link::measure(cfg, s, rounds, ticks) {
            Ok(l) => report.link = Some(l),
            // What was measured before stays: the report is still printed
            // and written, and the exit status says the link failed.
            Err(e) => {
                eprintln!("sailtow bench: error: --link: {e:#}; the other figures are still written");
                report.link_error = Some(format!("{e:#}"));
            }
        }
    }
    print_report(a, &report, deadline_fraction, layout);
    let mut json = serde_json::to_value(&report)?;
    let comparison = baseline.map(|b| b.compare(Report::Bench, &json));
    if let Some(c) = &comparison {
        println!("{}", c.table());
        json["baseline_comparison"] = serde_json::to_value(c)?;
    }
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
        println!("JSON written to {}", p.display());
    }
    if let Some(p) = &a.plot {
        crate::bench::write_plot(p, &report.rates)?;
        println!("plot written to {}", p.display());
    }
    if report.link_error.is_some() {
        return Ok(std::process::ExitCode::from(1));
    }
    Ok(crate::gate::exit_status(Report::Bench, comparison.as_ref()))
}

/// The tables: each rate against its floors, then lockstep throughput.
fn print_report(a: &BenchArgs, report: &BenchReport, deadline_fraction: f64, layout: &str) {
    let (h, sails, rounds) = (&report.host, report.sails, report.rounds);
    println!(
        "sailtow bench: {sails} sails, {} s per measurement in {rounds} interleaved rounds; kernel {}, {} CPUs, {}",
        a.duration_s, h.kernel, h.cpus, h.sched_policy
    );
    // The CPU latency request holds for the whole machine, and this
    // process held it for the whole bench, where it was applied: the
    // machine's target as the JSON records it.
    let target_us = report.realtime_settings["cpu_latency_target_us"].as_i64();
    let idle = match (a.rt.cpu_dma_latency_us, target_us) {
        (Some(0), Some(0)) => "; idle CPUs poll (a CPU latency request of 0 µs held)".to_string(),
        (Some(us), Some(t)) if t <= i64::from(us) => format!("; a CPU latency request of {us} µs held"),
        (Some(us), _) => format!("; --cpu-dma-latency-us {us} asked for, not in force"),
        (None, _) => String::new(),
    };
    println!(
        "deadline {deadline_fraction} of a period after the slot; full loop: {layout}; scheduling of this process {}{idle}",
        h.sched_policy
    );
    for r in &report.rates {
        println!(
            "{} Hz                           p50       p90       p99     p99.9        max  complete   cpu [µs, cores]",
            r.rate_hz
        );
        row("timer floor", &r.timer_floor);
        row("IPC floor", &r.ipc_floor);
        row("full loop", &r.full_loop);
        row("threads", &r.threads_loop);
        row("one process", &r.full_loop_one_process);
        row("IPC floor, one proc.", &r.ipc_floor_one_process);
        row("library floor", &r.library_floor);
        row("lib. floor again", &r.library_floor_again);
        row("lib. floor, one proc.", &r.library_floor_one_process);
        row("lib. floor one, again", &r.library_floor_one_process_again);
        println!(
            "  p99 ratios (the median of the rounds' ratios; of the rounds pooled): full / library floor = {:.2} ({:.2}), one process / library floor with one process = {:.2} ({:.2}), full / IPC floor = {:.2}, IPC floor / timer floor = {:.2}",
            r.full_over_library_floor_p99,
            r.full_over_library_floor_p99_pooled,
            r.one_process_over_library_floor_p99,
            r.one_process_over_library_floor_p99_pooled,
            r.full_over_ipc_floor_p99,
            r.ipc_floor_over_timer_floor_p99
        );
    }
    println!(
        "lockstep: {:.0} ticks/s over iceoryx2 ({sails} sail processes), {:.0} ticks/s over iceoryx2 (one process for {sails} sails), {:.0} ticks/s on threads in one process",
        report.lockstep.lockstep_ipc_ticks_per_s,
        report.lockstep.lockstep_ipc_one_process_ticks_per_s,
        report.lockstep.lockstep_inprocess_ticks_per_s
    );
    let opt = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.1}"));
    let n = report.lockstep.ticks;
    println!(
        "lockstep per steady-state tick ({n} − {} ticks, median of {rounds} interleaved rounds)\n                           ticks/s   cpu [µs]  ctx switches  involuntary  syscalls",
        (n / 10).max(10)
    );
    for (name, p) in [
        ("full loop", &report.lockstep.full_loop),
        ("threads", &report.lockstep.threads_loop),
        ("one process", &report.lockstep.full_loop_one_process),
        ("library floor", &report.library_floor.per_tick),
        ("lib. floor, one proc.", &report.library_floor.one_process),
        ("IPC floor", &report.lockstep.ipc_floor),
        ("IPC floor, one proc.", &report.lockstep.ipc_floor_one_process),
    ] {
        println!(
            "  {name:<21} {:>10.0} {:>10.2} {:>13.2} {:>12.2} {:>9}",
            p.lockstep_ticks_per_s,
            p.cpu_us_per_tick,
            p.ctx_switches_per_tick,
            p.involuntary_switches_per_tick,
            opt(p.syscalls_per_tick)
        );
    }
    let list = |v: &[f64]| v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(", ");
    // A 1 kHz p99 ratio: the median of the rounds', the rounds', the pooled.
    let p99 = |r: &crate::bench::Ratios| match (r.p99_1khz, r.p99_1khz_pooled) {
        (Some(m), Some(p)) => format!("{m:.2} (rounds {}; pooled {p:.2})", list(&r.per_round_p99_1khz)),
        _ => "–".into(),
    };
    // One process is measured against the floor with one sail process. The
    // IPC floor rows are sailtow's own node code (trivial compute) against
    // the library's: what of the gap is not the dynamics and the law.
    for (name, r, node_code) in [
        ("full", &report.full_over_library_floor, false),
        ("one process", &report.one_process_over_library_floor, false),
        ("IPC floor", &report.ipc_floor_over_library_floor, true),
        ("IPC floor, one process", &report.ipc_floor_one_process_over_library_floor, true),
    ] {
        let (what, t) = if node_code {
            (" (sailtow's node code, no dynamics, no law)", [String::new(), String::new(), String::new()])
        } else {
            (
                "",
                [
                    format!("; target ≥ {TARGET_LOCKSTEP_AT_LEAST:.2}"),
                    format!("; target ≤ {TARGET_CPU_AT_MOST:.2}"),
                    format!(" (target ≤ {TARGET_P99_AT_MOST:.2})"),
                ],
            )
        };
        println!(
            "  {name} / library floor{what}: lockstep {:.2} (rounds {}{}), cpu {:.2} (rounds {}{}), 1 kHz p99 {}{}",
            r.lockstep,
            list(&r.per_round_lockstep),
            t[0],
            r.cpu,
            list(&r.per_round_cpu),
            t[1],
            p99(r),
            t[2],
        );
    }
    // Each layout's floor against itself (a second run each round, two
    // runs from the first): how far apart two runs of one loop come here.
    for (layout, aa) in [
        (format!("{sails} sail processes"), &report.library_floor.against_itself),
        ("one process".to_string(), &report.library_floor.one_process_against_itself),
    ] {
        println!(
            "  library floor, {layout}, against itself (a second run each round, two runs from the first: how far apart two runs of one loop come here): lockstep {:.2} (rounds {}), cpu {:.2} (rounds {}), 1 kHz p99 {}",
            aa.lockstep,
            list(&aa.per_round_lockstep),
            aa.cpu,
            list(&aa.per_round_cpu),
            p99(aa)
        );
    }
    let c = &report.compute;
    println!(
        "  compute per tick (the pure core, timed warm in this process, {} ticks after each round's loops): plant step {:.2} µs (rounds {}), scoring {:.2} µs (rounds {}), law {:.2} µs with one sail process (rounds {}), {:.2} µs with a process per sail (rounds {})",
        c.ticks,
        c.step_us,
        list(&c.per_round_step_us),
        c.score_us,
        list(&c.per_round_score_us),
        c.law_one_process_us,
        list(&c.per_round_law_one_process_us),
        c.law_per_sail_us,
        list(&c.per_round_law_per_sail_us)
    );
    let k = &c.cold;
    println!(
        "  compute per tick cold ({} KiB written before each call, as the other processes of a tick leave the core's caches; {} ticks a round): plant step {:.2} µs, scoring {:.2} µs, law {:.2} µs with one sail process, {:.2} µs with a process per sail",
        c.cold_evict_bytes >> 10,
        crate::bench::compute::COLD_TICKS,
        k.step_us,
        k.score_us,
        k.law_one_process_us,
        k.law_per_sail_us
    );
    let (full, one) = (&report.full_over_library_floor, &report.one_process_over_library_floor);
    for (name, how, b, measured) in [
        ("a process per sail", "", &c.bound, full),
        ("one sail process", "", &c.bound_one_process, one),
        ("a process per sail", ", cold", &c.bound_cold, full),
        ("one sail process", ", cold", &c.bound_cold_one_process, one),
    ] {
        println!(
            "  best any node code could reach with {name} (the library floor plus the compute{how}): lockstep {:.3}, cpu {:.3}{}",
            b.lockstep_at_most,
            b.cpu_at_least,
            bound_note(b, measured)
        );
    }
    println!("  syscalls: {} (not counted for the IPC floor)", report.library_floor.perf);
    if let Some(l) = &report.link {
        print_link(l);
    }
}

/// What a bound of the compute says of the targets, against the loop's
/// measured ratios: a target it leaves no room for is out of reach, unless
/// the loop measured beyond the bound, and then the bound's premise (that
/// much compute on the tick's path, that cold) did not hold in this run.
fn bound_note(b: &crate::bench::compute::Bound, measured: &crate::bench::Ratios) -> String {
    let beats: Vec<String> = [
        (measured.lockstep > b.lockstep_at_most, "lockstep", measured.lockstep),
        (measured.cpu < b.cpu_at_least, "cpu", measured.cpu),
    ]
    .into_iter()
    .filter(|(beat, _, _)| *beat)
    .map(|(_, what, x)| format!("{what} {x:.3}"))
    .collect();
    if !beats.is_empty() {
        return format!(
            " (the loop measured {}, beyond this bound: its compute did not all run on the tick's path as timed here)",
            beats.join(" and ")
        );
    }
    let beyond: Vec<&str> =
        [(b.lockstep_at_most < TARGET_LOCKSTEP_AT_LEAST, "lockstep"), (b.cpu_at_least > TARGET_CPU_AT_MOST, "cpu")]
            .into_iter()
            .filter_map(|(out, what)| out.then_some(what))
            .collect();
    if beyond.is_empty() {
        String::new()
    } else {
        format!(" ({} target out of reach here: it leaves the compute no room)", beyond.join(" and "))
    }
}

/// The `--link` table: each round's link against its floor (and on the
/// lines below its round the same with one sail process on the sail host,
/// and with the sails in its bridge).
fn print_link(l: &crate::bench::link::LinkBench) {
    let layout = match l.sail_processes {
        crate::scenario::SailProcesses::One => "in one process",
        crate::scenario::SailProcesses::PerSail => "a process each",
    };
    println!(
        "across two hosts ({}): {} Hz, {} ticks per round, {} sails on the sail host ({layout})\n  round  first   link round trip p50/p99   link delay δ p50/p99   bare Zenoh p50/p99   rt p99 ÷ floor  δ p99 ÷ floor  complete",
        l.hosts, l.rate_hz, l.ticks, l.sails
    );
    let row = |round: &str, first: &str, r: &crate::bench::link::LinkRun, floor: &crate::measure::Percentiles| {
        println!(
            "  {:>5}  {:<6} {:>11.1} / {:>9.1} {:>11.1} / {:>8.1} {:>9.1} / {:>8.1} {:>15.2} {:>14.2} {:>8.2}%",
            round,
            first,
            r.round_trip.p50_us,
            r.round_trip.p99_us,
            r.link_delay.p50_us,
            r.link_delay.p99_us,
            floor.p50_us,
            floor.p99_us,
            r.round_trip_over_floor_p99,
            r.delay_over_floor_p99,
            100.0 * r.complete_fraction
        );
    };
    for (k, r) in l.rounds.iter().enumerate() {
        row(&(k + 1).to_string(), if r.link_first { "link" } else { "floor" }, &r.link, &r.floor_round_trip);
        if let Some(one) = &r.one_process {
            row("", "1 proc", one, &r.floor_round_trip);
        }
        row("", "bridge", &r.in_bridge, &r.floor_round_trip);
    }
    let verdict = |what: &str, v: &crate::bench::link::LinkVerdict| {
        println!(
            "  median{what}: link round trip p99 ÷ bare Zenoh p99 = {:.2} (goal ≤ {}: {}); δ p99 ÷ bare Zenoh p99 = {:.2}",
            v.round_trip_over_floor_p99,
            l.goal_p99_ratio,
            if v.goal_met { "met" } else { "not met" },
            v.delay_over_floor_p99
        );
    };
    verdict("", &l.verdict);
    if let Some(one) = &l.one_process {
        verdict(", one sail process on the sail host", one);
    }
    verdict(", the sails in the sail host's bridge", &l.in_bridge);
}

#[cfg(test)]
mod tests {
    use super::bound_note;
    use crate::bench::Ratios;
    use crate::bench::compute::Bound;

    fn ratios(lockstep: f64, cpu: f64) -> Ratios {
        Ratios {
            lockstep,
            cpu,
            p99_1khz: None,
            p99_1khz_pooled: None,
            per_round_lockstep: vec![lockstep],
            per_round_cpu: vec![cpu],
            per_round_p99_1khz: Vec::new(),
        }
    }

    #[test]
    fn a_bound_the_loop_measured_beyond_is_not_called_out_of_reach() {
        let b = Bound { lockstep_at_most: 0.932, cpu_at_least: 1.085 };
        // Measured below the bound: the lockstep target is out of reach.
        let n = bound_note(&b, &ratios(0.90, 1.12));
        assert!(n.contains("lockstep target out of reach here") && !n.contains("cpu target"), "{n}");
        // Measured beyond it: the bound's premise did not hold, and it says
        // which figure beat it.
        let n = bound_note(&b, &ratios(0.940, 1.107));
        assert!(n.contains("measured lockstep 0.940, beyond this bound") && !n.contains("out of reach"), "{n}");
        let n = bound_note(&b, &ratios(0.90, 1.05));
        assert!(n.contains("measured cpu 1.050, beyond this bound"), "{n}");
        // Within reach of both targets: nothing to say.
        assert_eq!(bound_note(&Bound { lockstep_at_most: 0.99, cpu_at_least: 1.02 }, &ratios(0.9, 1.2)), "");
    }
}
