//! The bench's measurements, apart from its command line: the loop
//! against its floors, interleaved in one run on the same machine — the
//! timer floor, the IPC floor (same processes, trivial compute), the full
//! loop, the same loop on threads over crossbeam channels, the full loop
//! with one controller process for every sail, and the library's floor
//! (`sailtow-floor`: the same processes and messages directly on iceoryx2,
//! `src/floor.rs`) — and lockstep throughput, CPU and context switches per
//! tick (getrusage of the loop's processes), syscalls per tick (`perf
//! stat`, when it runs here).
//! [`Bench`] runs them; `sailtow bench` prints them.

use crate::clock::{TimerFd, monotonic_ns};
use crate::floor::FloorResult;
use crate::load::{BadScenario, load_scenario};
use crate::measure::{Percentiles, Recorder, histogram_from_hlog, new_histogram};
use crate::orchestrate::{RunOptions, new_run_id, orchestrate, this_exe};
use crate::plot::{LinePlot, Series};
use crate::rt::RtSettings;
use crate::runfolder::LoopSummary;
use crate::scenario::Scenario;
use crate::sim::Setup;
use anyhow::{Context, bail};
use hdrhistogram::Histogram;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Scenario file (None: the embedded default).
    pub scenario: Option<PathBuf>,
    /// Its `--set` overrides.
    pub set: Vec<String>,
    /// Wall time of each measurement at each rate, split over the rounds [s].
    pub duration_s: f64,
    /// Rounds: the five measurements are interleaved this many times.
    pub rounds: u32,
    /// Controls are due this fraction of a period after the state.
    pub deadline_fraction: f64,
    /// Ticks of each lockstep throughput measurement.
    pub lockstep_ticks: u64,
    /// Real-time settings of the plant and sail processes.
    pub rt: RtSettings,
    /// The folder for the runs' own folders.
    pub dir: PathBuf,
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
    /// The library's floor: the same processes and messages directly on
    /// iceoryx2.
    pub library_floor: Measured,
    /// full_loop p99 / library_floor p99 (uncensored round trips).
    pub full_over_library_floor_p99: f64,
    /// full_loop p99 / ipc_floor p99.
    pub full_over_ipc_floor_p99: f64,
    /// ipc_floor p99 / timer_floor p99.
    pub ipc_floor_over_timer_floor_p99: f64,
}

/// One lockstep loop's cost per tick.
#[derive(Debug, Clone, Serialize)]
pub struct PerTick {
    /// Ticks per wall second.
    pub lockstep_ticks_per_s: f64,
    /// User + system CPU of all its processes per tick [µs].
    pub cpu_us_per_tick: f64,
    /// Voluntary + involuntary context switches of all its processes per tick.
    pub ctx_switches_per_tick: f64,
    /// Syscalls of all its processes per tick (`perf stat -e
    /// raw_syscalls:sys_enter`; None where perf does not run here).
    pub syscalls_per_tick: Option<f64>,
}

/// The library's floor, and the full loops against it.
#[derive(Debug, Clone, Serialize)]
pub struct LibraryFloor {
    /// Lockstep throughput, CPU, context switches and syscalls per tick.
    #[serde(flatten)]
    pub per_tick: PerTick,
    /// The 1 kHz round trip (None: 1 kHz not measured) [µs].
    pub round_trip_1khz: Option<Percentiles>,
    /// Why syscalls_per_tick is missing, if it is.
    pub perf: String,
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
    /// The full loop (N sail processes), per tick.
    pub full_loop: PerTick,
    /// The full loop with one controller process, per tick.
    pub full_loop_one_process: PerTick,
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
    /// The library's floor.
    pub library_floor: LibraryFloor,
    /// Lockstep ticks/s: full loop ÷ floor (target ≥ 0.95).
    pub full_over_library_floor_lockstep: f64,
    /// Lockstep CPU per tick: full loop ÷ floor (target ≤ 1.10).
    pub full_over_library_floor_cpu: f64,
    /// 1 kHz uncensored round-trip p99: full loop ÷ floor (target ≤ 1.10).
    pub full_over_library_floor_p99_1khz: Option<f64>,
    /// The same three for one controller process playing every sail.
    pub one_process_over_library_floor: serde_json::Value,
}

/// Syscalls per tick: full loop, one process, floor; and how they were
/// counted (or why not).
type Syscalls = (Option<f64>, Option<f64>, Option<f64>, String);

/// CPU seconds and context switches of `who` (getrusage) so far.
fn usage(who: i32) -> (f64, f64) {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage fills the struct.
    unsafe { libc::getrusage(who, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(u.ru_utime) + tv(u.ru_stime), (u.ru_nvcsw + u.ru_nivcsw) as f64)
}

/// Syscalls of `cmd` and its children, by `perf stat`; Err: why not.
fn perf_syscalls(cmd: &mut std::process::Command, out: &Path) -> Result<f64, String> {
    let program = cmd.get_program().to_owned();
    let args: Vec<std::ffi::OsString> = cmd.get_args().map(ToOwned::to_owned).collect();
    let o = std::process::Command::new("perf")
        .args(["stat", "-x,", "-e", "raw_syscalls:sys_enter", "-o"])
        .arg(out)
        .arg("--")
        .arg(program)
        .args(args)
        .stdout(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("perf not available: {e}"))?;
    if !o.status.success() {
        return Err(format!("perf stat failed: {}", String::from_utf8_lossy(&o.stderr).trim()));
    }
    let text = std::fs::read_to_string(out).map_err(|e| format!("perf output: {e}"))?;
    text.lines()
        .filter(|l| l.contains("raw_syscalls:sys_enter"))
        .find_map(|l| l.split(',').next()?.trim().parse::<f64>().ok())
        .ok_or_else(|| format!("perf counted no syscalls: {}", text.trim()))
}

fn cpu_s(who: i32) -> f64 {
    usage(who).0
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

/// The bench in progress: the measurements of each rate so far.
#[derive(Debug)]
pub struct Bench {
    cfg: BenchConfig,
    s: Scenario,
    /// What the kernel refused to this process's real-time settings.
    refused: Vec<String>,
    first_full_rt: Option<serde_json::Value>,
    rates: Vec<RateResult>,
}

impl Bench {
    /// A bench of scenario `s` (loaded from `cfg.scenario` and `cfg.set`);
    /// `refused`: what [`RtSettings::apply`] on this process returned.
    #[must_use]
    pub fn new(cfg: BenchConfig, s: Scenario, refused: Vec<String>) -> Self {
        Self { cfg, s, refused, first_full_rt: None, rates: Vec::new() }
    }

    /// Rounds, at least one.
    #[must_use]
    pub fn rounds(&self) -> u32 {
        self.cfg.rounds.max(1)
    }

    /// Measure every configuration at `rate` Hz, `rounds` times interleaved;
    /// `on_round(k)` before round k (0-based).
    ///
    /// # Errors
    /// A rate out of (0, 100000] ([`BadScenario`]), failed runs, file errors.
    pub fn measure_rate(&mut self, rate: f64, on_round: &mut dyn FnMut(u32)) -> anyhow::Result<()> {
        if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) {
            bail!(BadScenario(format!("--rate-hz {rate}: must be in (0, 100000]")));
        }
        let rounds = self.rounds();
        let per = self.cfg.duration_s / f64::from(rounds);
        let ticks = ((per * rate).round() as u64).max(10);
        let sets = vec![
            "loop.mode=realtime".to_string(),
            format!("loop.rate_hz={rate}"),
            format!("loop.deadline_fraction={}", self.cfg.deadline_fraction),
            format!("loop.ticks={ticks}"),
            format!("run.duration_s={}", ticks as f64 * self.s.dynamics.dt_s),
        ];
        let (mut tf, mut ipc, mut full, mut thr, mut one, mut lib) =
            (Acc::default(), Acc::default(), Acc::default(), Acc::default(), Acc::default(), Acc::default());
        let dir = self.cfg.dir.clone();
        for round in 0..rounds {
            on_round(round);
            timer_floor(rate, per, &mut tf)?;
            self.process_run(&dir.join(format!("ipc-{rate}-{round}")), &sets, true, false, &mut ipc)?;
            let fs = self.process_run(&dir.join(format!("full-{rate}-{round}")), &sets, false, false, &mut full)?;
            if self.first_full_rt.is_none() {
                self.first_full_rt = Some(
                    fs.extra.get("realtime_settings").and_then(|r| r.get("processes")).cloned().unwrap_or_default(),
                );
            }
            let cpu0 = cpu_s(libc::RUSAGE_SELF);
            let (r, m) = self.threads_run(&dir.join(format!("threads-{rate}-{round}")), &sets)?;
            let cpu = cpu_s(libc::RUSAGE_SELF) - cpu0;
            let c = &r.counts;
            thr.add(&m.round_trip.total, &m.lateness.total, c.complete, c.ticks + c.missed, cpu, r.wall_s);
            self.process_run(&dir.join(format!("one-{rate}-{round}")), &sets, false, true, &mut one)?;
            self.floor_run(&dir.join(format!("floor-{rate}-{round}")), ticks, Some(rate), &mut lib)?;
        }
        let (tf, ipc, full, thr, one, lib) = (tf.done(), ipc.done(), full.done(), thr.done(), one.done(), lib.done());
        self.rates.push(RateResult {
            rate_hz: rate,
            full_over_library_floor_p99: full.latency.p99_us / lib.latency.p99_us,
            library_floor: lib,
            full_over_ipc_floor_p99: full.latency.p99_us / ipc.latency.p99_us,
            ipc_floor_over_timer_floor_p99: ipc.latency.p99_us / tf.latency.p99_us,
            timer_floor: tf,
            ipc_floor: ipc,
            full_loop: full,
            threads_loop: thr,
            full_loop_one_process: one,
        });
        Ok(())
    }

    /// Lockstep throughput (over iceoryx2, on threads, with one controller
    /// process), then the report.
    ///
    /// # Errors
    /// Failed runs; no rate measured.
    pub fn finish(self) -> anyhow::Result<BenchReport> {
        let n = self.cfg.lockstep_ticks;
        let lock_sets = vec![
            "loop.mode=lockstep".to_string(),
            format!("loop.ticks={n}"),
            format!("run.duration_s={}", n as f64 * self.s.dynamics.dt_s),
        ];
        let dir = self.cfg.dir.clone();
        let u0 = usage(libc::RUSAGE_CHILDREN);
        let ls = self.process_run(&dir.join("lockstep-ipc"), &lock_sets, false, false, &mut Acc::default())?;
        let u1 = usage(libc::RUSAGE_CHILDREN);
        let (lt, _) = self.threads_run(&dir.join("lockstep-threads"), &lock_sets)?;
        let u2 = usage(libc::RUSAGE_CHILDREN);
        let l1 = self.process_run(&dir.join("lockstep-one-process"), &lock_sets, false, true, &mut Acc::default())?;
        let u3 = usage(libc::RUSAGE_CHILDREN);
        let fl = self.floor_run(&dir.join("lockstep-floor"), n, None, &mut Acc::default())?;
        let u4 = usage(libc::RUSAGE_CHILDREN);
        let per = |a: (f64, f64), b: (f64, f64), rate: f64, sys: Option<f64>| PerTick {
            lockstep_ticks_per_s: rate,
            cpu_us_per_tick: (b.0 - a.0) * 1e6 / n as f64,
            ctx_switches_per_tick: (b.1 - a.1) / n as f64,
            syscalls_per_tick: sys,
        };
        let (sys_full, sys_one, sys_floor, perf) = self.syscalls(&dir.join("perf"))?;
        // A figure summary.json has as null (not a number) counts as 0 here.
        let or_zero = |x: f64| if x.is_nan() { 0.0 } else { x };
        let lockstep = Lockstep {
            lockstep_ipc_ticks_per_s: or_zero(ls.achieved_rate_hz),
            lockstep_inprocess_ticks_per_s: lt.achieved_rate_hz,
            lockstep_ipc_one_process_ticks_per_s: or_zero(l1.achieved_rate_hz),
            ticks: n,
            full_loop: per(u0, u1, or_zero(ls.achieved_rate_hz), sys_full),
            full_loop_one_process: per(u2, u3, or_zero(l1.achieved_rate_hz), sys_one),
        };
        let floor = LibraryFloor {
            per_tick: per(u3, u4, fl.ticks_per_s, sys_floor),
            round_trip_1khz: self.rates.iter().find(|r| r.rate_hz == 1000.0).map(|r| r.library_floor.latency.clone()),
            perf,
        };
        let p99 = |f: fn(&RateResult) -> f64| self.rates.iter().find(|r| r.rate_hz == 1000.0).map(f);
        let ratios = |l: &PerTick, p: Option<f64>| {
            serde_json::json!({
                "lockstep": l.lockstep_ticks_per_s / floor.per_tick.lockstep_ticks_per_s,
                "cpu": l.cpu_us_per_tick / floor.per_tick.cpu_us_per_tick,
                "p99_1khz": p,
            })
        };
        let one_process_over_library_floor = ratios(
            &lockstep.full_loop_one_process,
            p99(|r| r.full_loop_one_process.latency.p99_us / r.library_floor.latency.p99_us),
        );
        let Some(first) = self.rates.first().cloned() else { bail!("--rate-hz names no rate") };
        Ok(BenchReport {
            full_over_library_floor_lockstep: lockstep.full_loop.lockstep_ticks_per_s
                / floor.per_tick.lockstep_ticks_per_s,
            full_over_library_floor_cpu: lockstep.full_loop.cpu_us_per_tick / floor.per_tick.cpu_us_per_tick,
            full_over_library_floor_p99_1khz: p99(|r| r.full_over_library_floor_p99),
            one_process_over_library_floor,
            library_floor: floor,
            rate_hz: first.rate_hz,
            timer_floor: first.timer_floor.clone(),
            ipc_floor: first.ipc_floor.clone(),
            full_loop: first.full_loop.clone(),
            threads_loop: first.threads_loop.clone(),
            full_over_ipc_floor_p99: first.full_over_ipc_floor_p99,
            ipc_floor_over_timer_floor_p99: first.ipc_floor_over_timer_floor_p99,
            lockstep,
            sails: self.s.sail.count,
            host: crate::runfolder::host_facts(),
            duration_s: self.cfg.duration_s,
            rounds: self.rounds(),
            rates: self.rates,
            realtime_settings: serde_json::json!({
                "requested": self.cfg.rt,
                "refused_to_bench_process": self.refused,
                "full_loop_processes": self.first_full_rt,
            }),
        })
    }

    /// One run of the loop's processes into `dir`. `one_process`: one
    /// controller process plays every sail (else the scenario's
    /// `loop.sail_processes`).
    fn process_run(
        &self,
        dir: &Path,
        sets: &[String],
        trivial: bool,
        one_process: bool,
        acc: &mut Acc,
    ) -> anyhow::Result<LoopSummary> {
        let mut set = self.cfg.set.clone();
        set.extend(sets.iter().cloned());
        let mut sail_processes = self.s.run_loop.sail_processes;
        if one_process {
            set.push("loop.sail_processes=one".into());
            sail_processes = crate::scenario::SailProcesses::One;
        }
        let o = RunOptions {
            scenario: self.cfg.scenario.clone(),
            set,
            sails: self.s.sail.count,
            sail_processes,
            out_dir: dir.to_path_buf(),
            run_id: new_run_id(),
            status_line: false,
            exe: this_exe()?,
            extra_args: if trivial { vec!["--trivial".into()] } else { Vec::new() },
            plant_extra_args: Vec::new(),
            rt: self.cfg.rt.clone(),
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
        let Some(s) = crate::finish::augment_summary(dir, None, &o, &out)? else {
            bail!("bench run in {}: the plant wrote no summary", dir.display());
        };
        let log = std::fs::read(dir.join("latency.hlog"))?;
        let c = &s.counts;
        let wall = if s.wall_s.is_nan() { 0.0 } else { s.wall_s };
        acc.add(
            &histogram_from_hlog(&log, "round_trip"),
            &histogram_from_hlog(&log, "tick_lateness"),
            c.complete,
            c.ticks + c.missed,
            cpu,
            wall,
        );
        Ok(s)
    }

    /// One run of the library's floor into `dir` (`rate`: realtime; None:
    /// lockstep), its round trip and CPU into `acc`.
    fn floor_run(&self, dir: &Path, ticks: u64, rate: Option<f64>, acc: &mut Acc) -> anyhow::Result<FloorResult> {
        let mut cmd = self.floor_command(dir, ticks, rate)?;
        let cpu0 = cpu_s(libc::RUSAGE_CHILDREN);
        let st = cmd.status().context("start sailtow-floor")?;
        if !st.success() {
            bail!("the library floor in {} failed: {st}", dir.display());
        }
        let cpu = cpu_s(libc::RUSAGE_CHILDREN) - cpu0;
        let r: FloorResult = serde_json::from_str(&std::fs::read_to_string(dir.join("floor.json"))?)?;
        let log = std::fs::read(dir.join("latency.hlog"))?;
        acc.add(
            &histogram_from_hlog(&log, "round_trip"),
            &new_histogram(),
            r.complete,
            r.ticks + r.missed,
            cpu,
            r.wall_s,
        );
        Ok(r)
    }

    fn floor_command(&self, dir: &Path, ticks: u64, rate: Option<f64>) -> anyhow::Result<std::process::Command> {
        let exe = this_exe()?.with_file_name("sailtow-floor");
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["run", "--run-id", &new_run_id(), "--sails", &self.s.sail.count.to_string()]);
        cmd.args(["--ticks", &ticks.to_string(), "--deadline-fraction", &self.cfg.deadline_fraction.to_string()]);
        cmd.arg("--out").arg(dir);
        if let Some(r) = rate {
            cmd.args(["--rate-hz", &r.to_string()]);
        }
        Ok(cmd)
    }

    /// Syscalls per lockstep tick of the full loop, of it with one
    /// controller process, and of the floor, each under `perf stat`; and
    /// why not, where perf does not run.
    fn syscalls(&self, dir: &Path) -> anyhow::Result<Syscalls> {
        std::fs::create_dir_all(dir)?;
        let n = self.cfg.lockstep_ticks;
        let run = |one: bool| -> anyhow::Result<std::process::Command> {
            let mut c = std::process::Command::new(this_exe()?);
            c.args(["run", "--quiet", "--out"]).arg(dir.join(if one { "one" } else { "full" }));
            if let Some(p) = &self.cfg.scenario {
                c.arg(p);
            }
            for s in &self.cfg.set {
                c.args(["--set", s]);
            }
            c.args(["--set", "loop.mode=lockstep", "--set", &format!("loop.ticks={n}")]);
            c.args(["--set", &format!("run.duration_s={}", n as f64 * self.s.dynamics.dt_s)]);
            if one {
                c.args(["--set", "loop.sail_processes=one"]);
            }
            Ok(c)
        };
        let per = |r: Result<f64, String>| r.map(|x| x / n as f64);
        let full = per(perf_syscalls(&mut run(false)?, &dir.join("full.perf")));
        let one = per(perf_syscalls(&mut run(true)?, &dir.join("one.perf")));
        let floor = per(perf_syscalls(&mut self.floor_command(&dir.join("floor"), n, None)?, &dir.join("floor.perf")));
        let why = [&full, &one, &floor].iter().find_map(|r| r.as_ref().err().cloned()).unwrap_or_else(|| {
            "perf stat -e raw_syscalls:sys_enter over each lockstep run (the orchestrator of sailtow run included)"
                .into()
        });
        Ok((full.ok(), one.ok(), floor.ok(), why))
    }

    /// The full loop on threads in this process (crossbeam channels), with
    /// the scenario and `sets`, writing its run folder to `dir`.
    fn threads_run(
        &self,
        dir: &Path,
        sets: &[String],
    ) -> anyhow::Result<(crate::runfolder::LoopSummary, crate::node::report::Meas)> {
        let s = load_scenario(self.cfg.scenario.as_deref(), &[self.cfg.set.clone(), sets.to_vec()].concat())?;
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let setup = Setup::from_scenario(&s);
        let o = crate::node::plant::PlantOptions::new(new_run_id(), dir, &s);
        let sail = |i: usize| crate::node::sail::SailOptions::new(&o.run_id, vec![i], &s, setup.injector.clone());
        Ok(crate::node::channel::run_threads(&setup, &o, sail)?)
    }
}

/// A percentile plot of every configuration at every rate, to `path`.
///
/// # Errors
/// When it cannot be written.
pub fn write_plot(path: &Path, rates: &[RateResult]) -> anyhow::Result<()> {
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
