//! `sailtow bench`: the loop against its floors, interleaved in one run on
//! the same machine: the timer floor, the IPC floor (same processes,
//! trivial compute), the full loop, the same loop on threads over
//! crossbeam channels, the full loop with one controller process for every
//! sail, and lockstep throughput.

use super::sim::{ScenarioArgs, run_dir};
use crate::clock::{TimerFd, monotonic_ns};
use crate::measure::{Percentiles, Recorder, histogram_from_hlog, new_histogram};

use crate::orchestrate::{RunOptions, new_run_id, orchestrate, this_exe};
use crate::plot::{LinePlot, Series};
use crate::sim::Setup;
use anyhow::{Context, bail};
use clap::Args;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Flags of `sailtow bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Tick rates to measure [Hz], comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000")]
    pub rate_hz: Vec<f64>,
    /// Wall time of each measurement at each rate, split over the rounds [s].
    #[arg(long, default_value_t = 10.0)]
    pub duration_s: f64,
    /// Rounds: the five measurements are interleaved this many times.
    #[arg(long, default_value_t = 2)]
    pub rounds: u32,
    /// Controls are due this fraction of a period after the state (overrides
    /// the scenario's loop.deadline_fraction; 0.9 leaves the plant a tenth
    /// of the period to step).
    #[arg(long, default_value_t = 0.9)]
    pub deadline_fraction: f64,
    /// Ticks of each lockstep throughput measurement.
    #[arg(long, default_value_t = 50_000)]
    pub lockstep_ticks: u64,
    /// Write the results as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write a percentile plot (SVG).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Folder for the runs' own folders (default: runs/bench-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Real-time settings: for the plant and sail processes, and for this
    /// process too (the timer floor and the threads loop run in it).
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Measured {
    /// Latency percentiles [µs] (round trip; for the timer floor, lateness).
    #[serde(flatten)]
    pub latency: Percentiles,
    /// Ticks complete in time / ticks scheduled.
    pub complete_fraction: f64,
    /// CPU time / wall time [cores].
    pub cpu_cores: f64,
    /// Tick lateness of this configuration [µs].
    pub tick_lateness: Percentiles,
    #[serde(skip)]
    hist: Histogram<u64>,
}

/// All measurements at one rate.
#[derive(Debug, Clone, Serialize)]
pub struct RateResult {
    /// Tick rate [Hz].
    pub rate_hz: f64,
    /// Absolute-timer wake-up lateness, nothing else running.
    pub timer_floor: Measured,
    /// Plant + N sail processes over iceoryx2, trivial compute.
    pub ipc_floor: Measured,
    /// `sailtow run`: physics, control and recording.
    pub full_loop: Measured,
    /// The full loop on threads over crossbeam channels in one process.
    pub threads_loop: Measured,
    /// The full loop with one controller process playing every sail
    /// (`loop.sail_processes = "one"`): two processes to wake per tick.
    pub full_loop_one_process: Measured,
    /// full_loop p99 / ipc_floor p99.
    pub full_over_ipc_floor_p99: f64,
    /// ipc_floor p99 / timer_floor p99.
    pub ipc_floor_over_timer_floor_p99: f64,
}

/// Lockstep throughput.
#[derive(Debug, Clone, Serialize)]
pub struct Lockstep {
    /// Over iceoryx2 with N sail processes [ticks/s].
    pub lockstep_ipc_ticks_per_s: f64,
    /// Threads over crossbeam in one process [ticks/s].
    pub lockstep_inprocess_ticks_per_s: f64,
    /// Over iceoryx2 with one controller process playing every sail [ticks/s].
    pub lockstep_ipc_one_process_ticks_per_s: f64,
    /// Ticks per measurement.
    pub ticks: u64,
}

/// The JSON of `sailtow bench`: the first rate's figures at the top level.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// First rate [Hz].
    pub rate_hz: f64,
    /// First rate: timer floor.
    pub timer_floor: Measured,
    /// First rate: IPC floor.
    pub ipc_floor: Measured,
    /// First rate: full loop.
    pub full_loop: Measured,
    /// First rate: threads loop.
    pub threads_loop: Measured,
    /// First rate: full / IPC floor, p99.
    pub full_over_ipc_floor_p99: f64,
    /// First rate: IPC floor / timer floor, p99.
    pub ipc_floor_over_timer_floor_p99: f64,
    /// Every rate.
    pub rates: Vec<RateResult>,
    /// Lockstep throughput.
    pub lockstep: Lockstep,
    /// Sails.
    pub sails: usize,
    /// Host facts.
    pub host: crate::runfolder::HostFacts,
    /// Wall time of each measurement at each rate [s].
    pub duration_s: f64,
    /// Interleaved rounds.
    pub rounds: u32,
    /// The real-time settings asked for, what the kernel refused to this
    /// process, and what /proc said for the processes of the first full
    /// loop (each run's own summary.json has its own).
    pub realtime_settings: serde_json::Value,
}

fn cpu_s(who: i32) -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage fills the struct.
    unsafe { libc::getrusage(who, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

#[derive(Default)]
struct Acc {
    hist: Option<Histogram<u64>>,
    late: Option<Histogram<u64>>,
    complete: u64,
    scheduled: u64,
    cpu_s: f64,
    wall_s: f64,
}

impl Acc {
    fn add(&mut self, h: &Histogram<u64>, late: &Histogram<u64>, complete: u64, scheduled: u64, cpu: f64, wall: f64) {
        self.hist.get_or_insert_with(new_histogram).add(h).ok();
        self.late.get_or_insert_with(new_histogram).add(late).ok();
        self.complete += complete;
        self.scheduled += scheduled;
        self.cpu_s += cpu;
        self.wall_s += wall;
    }

    fn done(self) -> Measured {
        let h = self.hist.unwrap_or_else(new_histogram);
        let l = self.late.unwrap_or_else(new_histogram);
        Measured {
            latency: Percentiles::of(&h),
            complete_fraction: if self.scheduled == 0 { 0.0 } else { self.complete as f64 / self.scheduled as f64 },
            cpu_cores: self.cpu_s / self.wall_s.max(1e-9),
            tick_lateness: Percentiles::of(&l),
            hist: h,
        }
    }
}

fn timer_floor(rate_hz: f64, duration_s: f64, acc: &mut Acc) -> anyhow::Result<()> {
    let period = (1e9 / rate_hz).round() as u64;
    let ticks = (duration_s * rate_hz) as u64;
    let mut r = Recorder::new("timer");
    let t0 = monotonic_ns() + 2_000_000;
    let timer = TimerFd::periodic(t0, period).context("timerfd")?;
    let (cpu0, w0) = (cpu_s(libc::RUSAGE_SELF), monotonic_ns());
    let mut slot = 0;
    let mut scheduled = 0;
    let mut in_time = 0;
    while slot < ticks {
        let mut p = libc::pollfd { fd: timer.raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        unsafe { libc::poll(&mut p, 1, 100) };
        let e = timer.expirations();
        if e == 0 {
            continue;
        }
        slot += e;
        scheduled += e;
        let late = monotonic_ns().saturating_sub(t0 + (slot - 1) * period);
        if e == 1 && late < period {
            in_time += 1;
        }
        r.record_correct(late, period);
    }
    let wall = (monotonic_ns() - w0) as f64 / 1e9;
    acc.add(&r.total, &r.total, in_time, scheduled, cpu_s(libc::RUSAGE_SELF) - cpu0, wall);
    Ok(())
}

/// One run of the loop's processes. `one_process`: one controller process
/// plays every sail (else the scenario's `loop.sail_processes`).
fn process_run(
    a: &BenchArgs,
    s: &crate::scenario::Scenario,
    dir: &Path,
    sets: &[String],
    trivial: bool,
    one_process: bool,
    acc: &mut Acc,
) -> anyhow::Result<serde_json::Value> {
    let mut set = a.input.set.clone();
    set.extend(sets.iter().cloned());
    let mut sail_processes = s.run_loop.sail_processes;
    if one_process {
        set.push("loop.sail_processes=one".into());
        sail_processes = crate::scenario::SailProcesses::One;
    }
    let o = RunOptions {
        scenario: a.input.scenario.clone(),
        set,
        sails: s.sail.count,
        sail_processes,
        out_dir: dir.to_path_buf(),
        run_id: new_run_id(),
        status_line: false,
        exe: this_exe()?,
        sail_extra_args: Vec::new(),
        extra_args: if trivial { vec!["--trivial".into()] } else { Vec::new() },
        plant_extra_args: Vec::new(),
        rt: a.rt.clone(),
        on_sail_exit: crate::scenario::OnSailExit::Abort,
        max_restarts: 0,
        peer_timeout_s: 5.0,
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let cpu0 = cpu_s(libc::RUSAGE_CHILDREN);
    let out = orchestrate(&o)?;
    if !out.failures.is_empty() {
        bail!("bench run in {} failed: {}", dir.display(), out.failures.join("; "));
    }
    let cpu = cpu_s(libc::RUSAGE_CHILDREN) - cpu0;
    let Some(s) = super::run::augment_summary(dir, None, &o, &out)? else {
        bail!("bench run in {}: the plant wrote no summary", dir.display());
    };
    let log = std::fs::read(dir.join("latency.hlog"))?;
    let c = &s["counts"];
    let g = |k: &str| c[k].as_u64().unwrap_or(0);
    let wall = s["wall_s"].as_f64().unwrap_or(0.0);
    acc.add(
        &histogram_from_hlog(&log, "round_trip"),
        &histogram_from_hlog(&log, "tick_lateness"),
        g("complete"),
        g("ticks") + g("missed"),
        cpu,
        wall,
    );
    Ok(s)
}

fn plot(path: &Path, rates: &[RateResult]) -> anyhow::Result<()> {
    let mut p = LinePlot::new("sailtow bench: round trip against its floors", "percentile", "latency [µs]");
    p.log_x = true;
    p.x_ticks = [(1.0, "0%"), (2.0, "50%"), (10.0, "90%"), (100.0, "99%"), (1000.0, "99.9%"), (10000.0, "99.99%")]
        .iter()
        .map(|(x, l)| (*x, (*l).to_string()))
        .collect();
    for r in rates {
        for (name, m) in [
            ("timer floor", &r.timer_floor),
            ("IPC floor", &r.ipc_floor),
            ("full loop", &r.full_loop),
            ("threads", &r.threads_loop),
            ("one process", &r.full_loop_one_process),
        ] {
            let pts: Vec<(f64, f64)> = if m.hist.is_empty() {
                Vec::new()
            } else {
                m.hist
                    .iter_quantiles(5)
                    .filter(|v| v.quantile_iterated_to() < 1.0)
                    .map(|v| (1.0 / (1.0 - v.quantile_iterated_to()), v.value_iterated_to() as f64 / 1e3))
                    .collect()
            };
            p.add(Series::new(format!("{name} @ {} Hz", r.rate_hz), pts));
        }
    }
    std::fs::write(path, p.render()).with_context(|| format!("cannot write {}", path.display()))
}

fn row(name: &str, m: &Measured) {
    let l = &m.latency;
    println!(
        "  {name:<14} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>9.3}% {:>6.2}",
        l.p50_us,
        l.p90_us,
        l.p99_us,
        l.p999_us,
        l.max_us,
        100.0 * m.complete_fraction,
        m.cpu_cores
    );
}

/// The full loop on threads in this process (crossbeam channels), with
/// the scenario and `sets`, writing its run folder to `dir`.
fn threads_run(
    a: &BenchArgs,
    dir: &Path,
    sets: &[String],
) -> anyhow::Result<(crate::runfolder::LoopSummary, crate::node::report::Meas)> {
    let s = super::sim::load_scenario(a.input.scenario.as_deref(), &[a.input.set.clone(), sets.to_vec()].concat())?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let setup = Setup::from_scenario(&s);
    let o = crate::node::plant::PlantOptions {
        run_id: new_run_id(),
        out_dir: dir.to_path_buf(),
        loop_cfg: s.run_loop.clone(),
        scenario: s.clone(),
        status_line: false,
        report_every_s: 1.0,
        trivial: false,
        replay_late: None,
        tick_log: s.run.tick_log,
    };
    let sail = |i: usize| crate::node::sail::SailOptions {
        run_id: o.run_id.clone(),
        sails: vec![i],
        connect_timeout_s: s.run_loop.connect_timeout_s,
        peer_timeout_s: s.run_loop.peer_timeout_s,
        trivial: false,
        injector: Some(setup.injector.clone()),
        incarnation: 0,
    };
    Ok(crate::node::channel::run_threads(&setup, &o, sail)?)
}

/// Run `sailtow bench`.
///
/// # Errors
/// Scenario problems, failed runs, file errors.
pub fn run_bench(a: &BenchArgs) -> anyhow::Result<()> {
    let s = a.input.load()?;
    // The in-process measurements (timer floor, threads) run here.
    let refused = a.rt.apply("sailtow bench");
    let mut first_full_rt: Option<serde_json::Value> = None;
    let sails = s.sail.count;
    let dir = run_dir(a.out.as_deref(), "bench")?;
    let rounds = a.rounds.max(1);
    let mut rates = Vec::new();
    for &rate in &a.rate_hz {
        if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) {
            bail!(super::sim::BadScenario(format!("--rate-hz {rate}: must be in (0, 100000]")));
        }
        let per = a.duration_s / f64::from(rounds);
        let ticks = ((per * rate).round() as u64).max(10);
        let sets = vec![
            "loop.mode=realtime".to_string(),
            format!("loop.rate_hz={rate}"),
            format!("loop.deadline_fraction={}", a.deadline_fraction),
            format!("loop.ticks={ticks}"),
            format!("run.duration_s={}", ticks as f64 * s.dynamics.dt_s),
        ];
        let (mut tf, mut ipc, mut full, mut thr, mut one) =
            (Acc::default(), Acc::default(), Acc::default(), Acc::default(), Acc::default());
        for round in 0..rounds {
            eprintln!(
                "bench: {rate} Hz, round {}/{rounds}: timer floor, IPC floor, full loop, threads, one process",
                round + 1
            );
            timer_floor(rate, per, &mut tf)?;
            process_run(a, &s, &dir.join(format!("ipc-{rate}-{round}")), &sets, true, false, &mut ipc)?;
            let fs = process_run(a, &s, &dir.join(format!("full-{rate}-{round}")), &sets, false, false, &mut full)?;
            if first_full_rt.is_none() {
                first_full_rt = Some(fs["realtime_settings"]["processes"].clone());
            }
            let cpu0 = cpu_s(libc::RUSAGE_SELF);
            let (r, m) = threads_run(a, &dir.join(format!("threads-{rate}-{round}")), &sets)?;
            let cpu = cpu_s(libc::RUSAGE_SELF) - cpu0;
            let c = &r.counts;
            thr.add(&m.round_trip.total, &m.lateness.total, c.complete, c.ticks + c.missed, cpu, r.wall_s);
            process_run(a, &s, &dir.join(format!("one-{rate}-{round}")), &sets, false, true, &mut one)?;
        }
        let (tf, ipc, full, thr, one) = (tf.done(), ipc.done(), full.done(), thr.done(), one.done());
        rates.push(RateResult {
            rate_hz: rate,
            full_over_ipc_floor_p99: full.latency.p99_us / ipc.latency.p99_us,
            ipc_floor_over_timer_floor_p99: ipc.latency.p99_us / tf.latency.p99_us,
            timer_floor: tf,
            ipc_floor: ipc,
            full_loop: full,
            threads_loop: thr,
            full_loop_one_process: one,
        });
    }
    eprintln!("bench: lockstep throughput, {} ticks each", a.lockstep_ticks);
    let lock_sets = vec![
        "loop.mode=lockstep".to_string(),
        format!("loop.ticks={}", a.lockstep_ticks),
        format!("run.duration_s={}", a.lockstep_ticks as f64 * s.dynamics.dt_s),
    ];
    let ls = process_run(a, &s, &dir.join("lockstep-ipc"), &lock_sets, false, false, &mut Acc::default())?;
    let (lt, _) = threads_run(a, &dir.join("lockstep-threads"), &lock_sets)?;
    let l1 = process_run(a, &s, &dir.join("lockstep-one-process"), &lock_sets, false, true, &mut Acc::default())?;
    let lockstep = Lockstep {
        lockstep_ipc_ticks_per_s: ls["achieved_rate_hz"].as_f64().unwrap_or(0.0),
        lockstep_inprocess_ticks_per_s: lt.achieved_rate_hz,
        lockstep_ipc_one_process_ticks_per_s: l1["achieved_rate_hz"].as_f64().unwrap_or(0.0),
        ticks: a.lockstep_ticks,
    };
    let Some(first) = rates.first().cloned() else { bail!("--rate-hz names no rate") };
    let report = BenchReport {
        rate_hz: first.rate_hz,
        timer_floor: first.timer_floor.clone(),
        ipc_floor: first.ipc_floor.clone(),
        full_loop: first.full_loop.clone(),
        threads_loop: first.threads_loop.clone(),
        full_over_ipc_floor_p99: first.full_over_ipc_floor_p99,
        ipc_floor_over_timer_floor_p99: first.ipc_floor_over_timer_floor_p99,
        lockstep,
        sails,
        host: crate::runfolder::host_facts(),
        duration_s: a.duration_s,
        rounds,
        rates: rates.clone(),
        realtime_settings: serde_json::json!({
            "requested": a.rt,
            "refused_to_bench_process": refused,
            "full_loop_processes": first_full_rt,
        }),
    };
    let h = &report.host;
    println!(
        "sailtow bench: {sails} sails, {} s per measurement in {rounds} interleaved rounds; kernel {}, {} CPUs, {}",
        a.duration_s, h.kernel, h.cpus, h.sched_policy
    );
    for r in &rates {
        println!(
            "{} Hz                    p50       p90       p99     p99.9        max  complete   cpu [µs, cores]",
            r.rate_hz
        );
        row("timer floor", &r.timer_floor);
        row("IPC floor", &r.ipc_floor);
        row("full loop", &r.full_loop);
        row("threads", &r.threads_loop);
        row("one process", &r.full_loop_one_process);
        println!(
            "  p99 ratios: full / IPC floor = {:.2}, IPC floor / timer floor = {:.2}",
            r.full_over_ipc_floor_p99, r.ipc_floor_over_timer_floor_p99
        );
    }
    println!(
        "lockstep: {:.0} ticks/s over iceoryx2 ({sails} sail processes), {:.0} ticks/s over iceoryx2 (one process for {sails} sails), {:.0} ticks/s on threads in one process",
        report.lockstep.lockstep_ipc_ticks_per_s,
        report.lockstep.lockstep_ipc_one_process_ticks_per_s,
        report.lockstep.lockstep_inprocess_ticks_per_s
    );
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
        println!("JSON written to {}", p.display());
    }
    if let Some(p) = &a.plot {
        plot(p, &rates)?;
        println!("plot written to {}", p.display());
    }
    Ok(())
}
