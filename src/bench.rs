//! The bench's measurements, apart from its command line: the loop
//! against its floors, interleaved in one run on the same machine — the
//! timer floor, the IPC floor (same processes, trivial compute), the full
//! loop, the same loop on threads over crossbeam channels, the full loop
//! with one controller process for every sail (and the IPC floor so too),
//! and the library's floor in both layouts
//! (`sailtow-floor`: the same processes and messages directly on iceoryx2,
//! `src/floor.rs`) — and lockstep throughput, CPU and context switches per
//! tick (getrusage of the loop's processes), syscalls per tick (`perf
//! stat`, when it runs here).
//! [`Bench`] runs them; `sailtow bench` prints them.

use crate::clock::{TimerFd, monotonic_ns};
use crate::floor::FloorResult;
use crate::load::{BadScenario, load_scenario};
use crate::measure::{Percentiles, histogram_from_hlog, new_histogram};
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

pub mod compute;
pub mod link;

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
    /// Each round's own p99 [µs] (its run's histogram alone), in order:
    /// what a ratio of neighbouring runs is taken of.
    pub per_round_p99_us: Vec<f64>,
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
    /// The IPC floor with one sail process for all sails.
    pub ipc_floor_one_process: Measured,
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
    /// The library's floor with one sail process for all sails.
    pub library_floor_one_process: Measured,
    /// The library's floor a second time each round, two runs from its
    /// first: the floor against itself, how far apart two runs of one loop
    /// come out here (the resolution of the p99 ratios).
    pub library_floor_again: Measured,
    /// The one-process library floor a second time each round, the same way.
    pub library_floor_one_process_again: Measured,
    /// full_loop p99 / library_floor p99 (uncensored round trips): the
    /// median of the rounds' ratios, each of two neighbouring runs.
    pub full_over_library_floor_p99: f64,
    /// full_loop p99 / library_floor p99 of the histograms of all rounds
    /// pooled: the few rounds that met a stall of the machine weigh most.
    pub full_over_library_floor_p99_pooled: f64,
    /// full_loop_one_process p99 / library_floor_one_process p99 (the
    /// median of the rounds' ratios).
    pub one_process_over_library_floor_p99: f64,
    /// The same of the pooled histograms.
    pub one_process_over_library_floor_p99_pooled: f64,
    /// full_loop p99 / ipc_floor p99 (the median of the rounds' ratios).
    pub full_over_ipc_floor_p99: f64,
    /// ipc_floor p99 / timer_floor p99 (the median of the rounds' ratios).
    pub ipc_floor_over_timer_floor_p99: f64,
}

/// A p99 ratio of two loops at one rate: each round's ratio of its two
/// neighbouring runs, their median, and the ratio of the pooled histograms.
#[derive(Debug, Clone)]
struct P99Ratio {
    /// The median of the rounds' ratios.
    median: f64,
    /// Each round's ratio, in order.
    per_round: Vec<f64>,
    /// Of the histograms of all rounds pooled.
    pooled: f64,
}

impl P99Ratio {
    /// `a` over `b`.
    fn of(a: &Measured, b: &Measured) -> Self {
        let per_round: Vec<f64> = a.per_round_p99_us.iter().zip(&b.per_round_p99_us).map(|(x, y)| x / y).collect();
        Self { median: median(per_round.iter().copied()), per_round, pooled: a.latency.p99_us / b.latency.p99_us }
    }
}

/// One lockstep loop's cost per steady-state tick: each round runs it for
/// N and for N/10 ticks, and the difference of the two (CPU, context
/// switches, syscalls) over the difference in ticks leaves out what a run
/// costs once (process start, connection, the final files). The figures are
/// the medians over the rounds.
#[derive(Debug, Clone, Serialize)]
pub struct PerTick {
    /// Ticks per wall second of the loop (the N-tick run; the median).
    pub lockstep_ticks_per_s: f64,
    /// User + system CPU of all its processes per tick [µs] (the median).
    pub cpu_us_per_tick: f64,
    /// Voluntary + involuntary context switches of all its processes per
    /// tick (the median).
    pub ctx_switches_per_tick: f64,
    /// Of those, the involuntary ones (a process preempted while it could
    /// still run, as by the peer it just woke on its CPU) per tick (the
    /// median; the difference of the two runs' counts, which noise can
    /// leave a little below zero where there are next to none). On one
    /// CPU this tells whether a hand-over to the peer is a preemption (the
    /// waker stays runnable and is never woken back) or a sleep and a
    /// wake-up on each side.
    pub involuntary_switches_per_tick: f64,
    /// Syscalls of all its processes per tick (`perf stat -e
    /// raw_syscalls:sys_enter`, N − N/10 ticks once; None where perf does
    /// not run here).
    pub syscalls_per_tick: Option<f64>,
    /// Each round's ticks/s, in order.
    pub per_round_ticks_per_s: Vec<f64>,
    /// Each round's CPU per tick [µs], in order (null: that round did
    /// not resolve it).
    pub per_round_cpu_us_per_tick: Vec<f64>,
}

/// One round of one lockstep loop.
#[derive(Debug, Clone, Copy)]
struct Steady {
    ticks_per_s: f64,
    cpu_us_per_tick: f64,
    ctx_switches_per_tick: f64,
    involuntary_switches_per_tick: f64,
}

impl PerTick {
    fn of(rounds: &[Steady], syscalls_per_tick: Option<f64>) -> Self {
        Self {
            lockstep_ticks_per_s: median(rounds.iter().map(|x| x.ticks_per_s)),
            cpu_us_per_tick: median(rounds.iter().map(|x| x.cpu_us_per_tick)),
            ctx_switches_per_tick: median(rounds.iter().map(|x| x.ctx_switches_per_tick)),
            involuntary_switches_per_tick: median(rounds.iter().map(|x| x.involuntary_switches_per_tick)),
            syscalls_per_tick,
            per_round_ticks_per_s: rounds.iter().map(|x| x.ticks_per_s).collect(),
            per_round_cpu_us_per_tick: rounds.iter().map(|x| x.cpu_us_per_tick).collect(),
        }
    }
}

/// The targets of a loop against the library floor: lockstep
/// ticks/s at least this share of the floor's,
pub const TARGET_LOCKSTEP_AT_LEAST: f64 = 0.95;
/// CPU per tick at most this multiple of the floor's,
pub const TARGET_CPU_AT_MOST: f64 = 1.10;
/// and the 1 kHz uncensored round-trip p99 at most this multiple.
pub const TARGET_P99_AT_MOST: f64 = 1.10;

/// The three targets, as bench JSON records them (`targets`), so that
/// BENCHMARKS.md judges by the same ones.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Targets {
    /// [`TARGET_LOCKSTEP_AT_LEAST`].
    pub lockstep_at_least: f64,
    /// [`TARGET_CPU_AT_MOST`].
    pub cpu_at_most: f64,
    /// [`TARGET_P99_AT_MOST`].
    pub p99_at_most: f64,
}

impl Targets {
    /// The targets of this build.
    pub const OF_THIS_BUILD: Self = Self {
        lockstep_at_least: TARGET_LOCKSTEP_AT_LEAST,
        cpu_at_most: TARGET_CPU_AT_MOST,
        p99_at_most: TARGET_P99_AT_MOST,
    };
}

/// The median of the finite values (NaN, written as null, for none: a
/// round whose figure was not resolved does not count).
pub(crate) fn median(xs: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = xs.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// A loop against the library's floor: each round's ratio of the two runs
/// next to each other, and the median of those.
#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    /// Lockstep ticks/s, loop ÷ floor (the median of the rounds').
    pub lockstep: f64,
    /// CPU per tick, loop ÷ floor (the median of the rounds').
    pub cpu: f64,
    /// 1 kHz uncensored round-trip p99, loop ÷ floor: the median of the
    /// rounds' ratios, each of two neighbouring runs (None: 1 kHz not
    /// measured).
    pub p99_1khz: Option<f64>,
    /// The same of the histograms of all rounds pooled, where the rounds
    /// that met a stall of the machine weigh most.
    pub p99_1khz_pooled: Option<f64>,
    /// Each round's lockstep ratio.
    pub per_round_lockstep: Vec<f64>,
    /// Each round's CPU ratio (null: that round did not resolve it).
    pub per_round_cpu: Vec<f64>,
    /// Each round's 1 kHz p99 ratio (empty: 1 kHz not measured).
    pub per_round_p99_1khz: Vec<f64>,
}

impl Ratios {
    fn of(lp: &[Steady], floor: &[Steady], p99_1khz: Option<P99Ratio>) -> Self {
        let per_round_lockstep: Vec<f64> = lp.iter().zip(floor).map(|(a, f)| a.ticks_per_s / f.ticks_per_s).collect();
        let per_round_cpu: Vec<f64> =
            lp.iter().zip(floor).map(|(a, f)| a.cpu_us_per_tick / f.cpu_us_per_tick).collect();
        Self {
            lockstep: median(per_round_lockstep.iter().copied()),
            cpu: median(per_round_cpu.iter().copied()),
            p99_1khz: p99_1khz.as_ref().map(|r| r.median),
            p99_1khz_pooled: p99_1khz.as_ref().map(|r| r.pooled),
            per_round_lockstep,
            per_round_cpu,
            per_round_p99_1khz: p99_1khz.map(|r| r.per_round).unwrap_or_default(),
        }
    }
}

/// The loops measured in lockstep (a discriminant indexes its samples).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LockLoop {
    Full = 0,
    Threads = 1,
    One = 2,
    Floor = 3,
    FloorOne = 4,
    Ipc = 5,
    IpcOne = 6,
    /// The one-process library floor a second time: the floor against
    /// itself, which shows how far apart two runs of the same loop come
    /// out on this host (the resolution of the one-process ratios).
    FloorOneAgain = 7,
    /// The library floor with a process per sail a second time: that
    /// layout's floor against itself (the resolution of its ratios).
    FloorAgain = 8,
}

impl LockLoop {
    const ALL: [Self; 9] = [
        Self::Full,
        Self::Threads,
        Self::One,
        Self::Floor,
        Self::FloorOne,
        Self::Ipc,
        Self::IpcOne,
        Self::FloorOneAgain,
        Self::FloorAgain,
    ];

    /// The order of a round: each loop next to the floor it is divided by
    /// (the full loop and the IPC floor beside the library's floor, the
    /// one-process loops beside its one-process floor), so that a ratio
    /// compares two runs seconds apart, not a round apart; each floor's
    /// second run two places from its first (the IPC floor sits between
    /// the library floor's two runs, the one-process full loop and IPC
    /// floor take both places beside the one-process floor).
    /// Odd rounds run it backwards, so that neither of a pair always runs
    /// first.
    const ORDER: [Self; 9] = [
        Self::Full,
        Self::Floor,
        Self::Ipc,
        Self::FloorAgain,
        Self::Threads,
        Self::IpcOne,
        Self::FloorOne,
        Self::One,
        Self::FloorOneAgain,
    ];

    /// The `k`-th loop of round `round`.
    fn in_round(round: u32, k: usize) -> Self {
        in_round(&Self::ORDER, round, k)
    }

    fn name(self) -> &'static str {
        match self {
            Self::Full => "full",
            Self::Threads => "threads",
            Self::One => "one-process",
            Self::Floor => "floor",
            Self::FloorOne => "floor-one-process",
            Self::Ipc => "ipc-floor",
            Self::IpcOne => "ipc-floor-one-process",
            Self::FloorOneAgain => "floor-one-process-again",
            Self::FloorAgain => "floor-again",
        }
    }
}

/// The `k`-th entry of round `round` of `order`: even rounds run it
/// forwards, odd rounds backwards, so that neither of two neighbours
/// always runs first.
fn in_round<T: Copy>(order: &[T], round: u32, k: usize) -> T {
    order[if round.is_multiple_of(2) { k } else { order.len() - 1 - k }]
}

/// The loops measured at each realtime rate: every lockstep loop, and the
/// bare timer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RateLoop {
    Loop(LockLoop),
    Timer,
}

impl RateLoop {
    /// The order of a round: lockstep's ([`LockLoop::ORDER`]: each loop
    /// beside the floor its p99 is divided by, each floor's second run two
    /// places from its first), then the timer floor.
    const ORDER: [Self; LockLoop::ORDER.len() + 1] = {
        let mut order = [Self::Timer; LockLoop::ORDER.len() + 1];
        let mut k = 0;
        while k < LockLoop::ORDER.len() {
            order[k] = Self::Loop(LockLoop::ORDER[k]);
            k += 1;
        }
        order
    };

    /// In words, for the progress line.
    fn label(self) -> &'static str {
        match self {
            Self::Loop(LockLoop::Full) => "full loop",
            Self::Loop(LockLoop::Floor) => "library floor",
            Self::Loop(LockLoop::Ipc) => "IPC floor",
            Self::Loop(LockLoop::One) => "one process",
            Self::Loop(LockLoop::FloorOne) => "library floor with one process",
            Self::Loop(LockLoop::IpcOne) => "IPC floor with one process",
            Self::Loop(LockLoop::Threads) => "threads",
            Self::Loop(LockLoop::FloorAgain) => "library floor again",
            Self::Loop(LockLoop::FloorOneAgain) => "library floor with one process again",
            Self::Timer => "timer floor",
        }
    }

    /// Its run folders' prefix.
    fn name(self) -> &'static str {
        match self {
            Self::Loop(LockLoop::Full) => "full",
            Self::Loop(LockLoop::Floor) => "floor",
            Self::Loop(LockLoop::Ipc) => "ipc",
            Self::Loop(LockLoop::One) => "one",
            Self::Loop(LockLoop::FloorOne) => "floor-one",
            Self::Loop(LockLoop::IpcOne) => "ipc-one",
            Self::Loop(LockLoop::Threads) => "threads",
            Self::Loop(LockLoop::FloorAgain) => "floor-again",
            Self::Loop(LockLoop::FloorOneAgain) => "floor-one-again",
            Self::Timer => "timer",
        }
    }
}

/// The loops of round `round` (0-based) at a realtime rate, in the order
/// they run, in words.
#[must_use]
pub fn rate_round_order(round: u32) -> String {
    let order: Vec<&str> = (0..RateLoop::ORDER.len()).map(|k| in_round(&RateLoop::ORDER, round, k).label()).collect();
    order.join(", ")
}

/// The library's floor, and the full loops against it.
#[derive(Debug, Clone, Serialize)]
pub struct LibraryFloor {
    /// Lockstep throughput, CPU, context switches and syscalls per tick.
    #[serde(flatten)]
    pub per_tick: PerTick,
    /// The 1 kHz round trip (None: 1 kHz not measured) [µs].
    pub round_trip_1khz: Option<Percentiles>,
    /// The floor with one sail process for all sails, per tick.
    pub one_process: PerTick,
    /// Its 1 kHz round trip [µs].
    pub round_trip_1khz_one_process: Option<Percentiles>,
    /// The one-process floor against itself: a second run of it in each
    /// round, two runs from the first, divided by the first (lockstep
    /// ticks/s and CPU per tick). How far from 1 these come is how far
    /// apart two runs of one loop come out on this host: a ratio to the
    /// floor closer to its target than that is not resolved.
    pub one_process_against_itself: Ratios,
    /// The floor with a process per sail against itself, the same way:
    /// the resolution of the ratios with N sail processes.
    pub against_itself: Ratios,
    /// How syscalls_per_tick was counted, or why it is missing.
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
    /// The full loop on threads over crossbeam in the bench's own process,
    /// per tick (its CPU: getrusage of that process).
    pub threads_loop: PerTick,
    /// The full loop with one controller process, per tick.
    pub full_loop_one_process: PerTick,
    /// The IPC floor (sailtow's own plant and sail code, trivial compute:
    /// no dynamics, no law), N sail processes, per tick (syscalls not
    /// counted).
    pub ipc_floor: PerTick,
    /// The IPC floor with one controller process, per tick.
    pub ipc_floor_one_process: PerTick,
}

/// The JSON of `sailtow bench`: the first rate's figures at the top level.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The targets against the library floor the ratios are judged by.
    pub targets: Targets,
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
    /// The full loop against the floor, with each round's ratios.
    pub full_over_library_floor: Ratios,
    /// The same for one controller process playing every sail.
    pub one_process_over_library_floor: Ratios,
    /// sailtow's own node code against the library's: the IPC floor
    /// (trivial compute) ÷ the library floor, N sail processes. The full
    /// loop ÷ this is what the dynamics and the law cost on top.
    pub ipc_floor_over_library_floor: Ratios,
    /// The same with one controller process (no 1 kHz figure: the IPC
    /// floor runs at 1 kHz with N sail processes only).
    pub ipc_floor_one_process_over_library_floor: Ratios,
    /// The pure core's compute per lockstep tick (the plant's step, the
    /// law), timed in this process after each round's lockstep loops, and
    /// from it the best ratios against the library floor any node code
    /// could reach.
    pub compute: compute::Compute,
    /// The loop across two hosts against a bare Zenoh ping-pong between
    /// them (`--link`; None: not asked for).
    pub link: Option<link::LinkBench>,
    /// Why `--link` gave no figures (the rest of the report stands).
    pub link_error: Option<String>,
}

/// Syscalls per steady-state lockstep tick (None: not counted), and how
/// they were counted or why not.
struct Syscalls {
    full: Option<f64>,
    one: Option<f64>,
    floor: Option<f64>,
    floor_one: Option<f64>,
    how: String,
}

/// CPU seconds, context switches and of those the involuntary ones of
/// `who` (getrusage) so far.
fn usage(who: i32) -> (f64, f64, f64) {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage fills the struct.
    unsafe { libc::getrusage(who, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (tv(u.ru_utime) + tv(u.ru_stime), (u.ru_nvcsw + u.ru_nivcsw) as f64, u.ru_nivcsw as f64)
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
    per_round_p99_us: Vec<f64>,
}

impl Acc {
    fn add(&mut self, h: &Histogram<u64>, late: &Histogram<u64>, complete: u64, scheduled: u64, cpu: f64, wall: f64) {
        self.per_round_p99_us.push(Percentiles::of(h).p99_us);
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
            per_round_p99_us: self.per_round_p99_us,
            hist: h,
        }
    }
}

fn timer_floor(rate_hz: f64, duration_s: f64, acc: &mut Acc) -> anyhow::Result<()> {
    let period = (1e9 / rate_hz).round() as u64;
    let ticks = (duration_s * rate_hz) as u64;
    let mut r = new_histogram();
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
        let _ = r.record_correct(late.clamp(1, r.high()), period);
    }
    let wall = (monotonic_ns() - w0) as f64 / 1e9;
    acc.add(&r, &r, in_time, scheduled, cpu_s(libc::RUSAGE_SELF) - cpu0, wall);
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
    /// A rate out of [1, 100000] ([`BadScenario`]), failed runs, file errors.
    pub fn measure_rate(&mut self, rate: f64, on_round: &mut dyn FnMut(u32)) -> anyhow::Result<()> {
        if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
            bail!(BadScenario(format!("--rate-hz {rate}: must be in [1, 100000]")));
        }
        let rounds = self.rounds();
        let per = self.cfg.duration_s / f64::from(rounds);
        // `sailtow bench` refuses fewer than 10 ticks per round.
        let ticks = (per * rate).round() as u64;
        let sets = vec![
            "loop.mode=realtime".to_string(),
            format!("loop.rate_hz={rate}"),
            format!("loop.deadline_fraction={}", self.cfg.deadline_fraction),
            format!("loop.ticks={ticks}"),
            format!("run.duration_s={}", ticks as f64 * self.s.dynamics.dt_s),
        ];
        // One accumulator per loop, indexed as the lockstep samples are.
        let mut accs: [Acc; LockLoop::ALL.len()] = Default::default();
        let mut tf = Acc::default();
        let dir = self.cfg.dir.clone();
        for round in 0..rounds {
            on_round(round);
            for k in 0..RateLoop::ORDER.len() {
                let which = in_round(&RateLoop::ORDER, round, k);
                let at = dir.join(format!("{}-{rate}-{round}", which.name()));
                let RateLoop::Loop(l) = which else {
                    timer_floor(rate, per, &mut tf)?;
                    continue;
                };
                let acc = &mut accs[l as usize];
                match l {
                    LockLoop::Full => {
                        let fs = self.process_run(&at, &sets, false, false, acc)?;
                        if self.first_full_rt.is_none() {
                            self.first_full_rt = Some(
                                fs.extra
                                    .get("realtime_settings")
                                    .and_then(|r| r.get("processes"))
                                    .cloned()
                                    .unwrap_or_default(),
                            );
                        }
                    }
                    LockLoop::Floor | LockLoop::FloorAgain => {
                        self.floor_run(&at, (ticks, Some(rate), false), acc)?;
                    }
                    LockLoop::FloorOne | LockLoop::FloorOneAgain => {
                        self.floor_run(&at, (ticks, Some(rate), true), acc)?;
                    }
                    LockLoop::Ipc => {
                        self.process_run(&at, &sets, true, false, acc)?;
                    }
                    LockLoop::One => {
                        self.process_run(&at, &sets, false, true, acc)?;
                    }
                    LockLoop::IpcOne => {
                        self.process_run(&at, &sets, true, true, acc)?;
                    }
                    LockLoop::Threads => {
                        let cpu0 = cpu_s(libc::RUSAGE_SELF);
                        let (r, m) = self.threads_run(&at, &sets)?;
                        let cpu = cpu_s(libc::RUSAGE_SELF) - cpu0;
                        let c = &r.counts;
                        acc.add(&m.round_trip.total, &m.lateness.total, c.complete, c.ticks + c.missed, cpu, r.wall_s);
                    }
                }
            }
        }
        let [full, thr, one, lib, lib1, ipc, ipc1, lib12, lib2] = accs.map(Acc::done);
        let tf = tf.done();
        let (full_lib, one_lib) = (P99Ratio::of(&full, &lib), P99Ratio::of(&one, &lib1));
        self.rates.push(RateResult {
            rate_hz: rate,
            full_over_library_floor_p99: full_lib.median,
            full_over_library_floor_p99_pooled: full_lib.pooled,
            one_process_over_library_floor_p99: one_lib.median,
            one_process_over_library_floor_p99_pooled: one_lib.pooled,
            library_floor: lib,
            library_floor_one_process: lib1,
            library_floor_again: lib2,
            library_floor_one_process_again: lib12,
            full_over_ipc_floor_p99: P99Ratio::of(&full, &ipc).median,
            ipc_floor_over_timer_floor_p99: P99Ratio::of(&ipc, &tf).median,
            timer_floor: tf,
            ipc_floor: ipc,
            ipc_floor_one_process: ipc1,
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
        let mut samples: [Vec<Steady>; LockLoop::ALL.len()] = Default::default();
        let setup = Setup::from_scenario(&self.s);
        let compute_ticks = (n as usize).clamp(compute::STEPS_PER_PLANT, 20_000);
        let mut compute_rounds = Vec::new();
        for round in 0..self.rounds() {
            // Interleaved, each loop beside its floor (LockLoop::ORDER).
            for k in 0..LockLoop::ALL.len() {
                let which = LockLoop::in_round(round, k);
                samples[which as usize].push(self.steady(which, round, n)?);
            }
            compute_rounds.push(compute::measure(&setup, compute_ticks));
        }
        let [full, threads, one, floor, floor_one, ipc, ipc_one, floor_one_again, floor_again] = &samples;
        let sys = self.syscalls(&self.cfg.dir.join("perf"))?;
        let (full_loop, threads_loop, one_loop) =
            (PerTick::of(full, sys.full), PerTick::of(threads, None), PerTick::of(one, sys.one));
        let lockstep = Lockstep {
            lockstep_ipc_ticks_per_s: full_loop.lockstep_ticks_per_s,
            lockstep_inprocess_ticks_per_s: threads_loop.lockstep_ticks_per_s,
            lockstep_ipc_one_process_ticks_per_s: one_loop.lockstep_ticks_per_s,
            ticks: n,
            full_loop,
            threads_loop,
            full_loop_one_process: one_loop,
            ipc_floor: PerTick::of(ipc, None),
            ipc_floor_one_process: PerTick::of(ipc_one, None),
        };
        let at_1k = self.rates.iter().find(|r| r.rate_hz == 1000.0);
        let lib = LibraryFloor {
            per_tick: PerTick::of(floor, sys.floor),
            round_trip_1khz: at_1k.map(|r| r.library_floor.latency.clone()),
            one_process: PerTick::of(floor_one, sys.floor_one),
            round_trip_1khz_one_process: at_1k.map(|r| r.library_floor_one_process.latency.clone()),
            one_process_against_itself: Ratios::of(
                floor_one_again,
                floor_one,
                at_1k.map(|r| P99Ratio::of(&r.library_floor_one_process_again, &r.library_floor_one_process)),
            ),
            against_itself: Ratios::of(
                floor_again,
                floor,
                at_1k.map(|r| P99Ratio::of(&r.library_floor_again, &r.library_floor)),
            ),
            perf: sys.how,
        };
        let p99 =
            |a: fn(&RateResult) -> &Measured, b: fn(&RateResult) -> &Measured| at_1k.map(|r| P99Ratio::of(a(r), b(r)));
        let full_ratios = Ratios::of(full, floor, p99(|r| &r.full_loop, |r| &r.library_floor));
        let one_ratios =
            Ratios::of(one, floor_one, p99(|r| &r.full_loop_one_process, |r| &r.library_floor_one_process));
        let ipc_ratios = Ratios::of(ipc, floor, p99(|r| &r.ipc_floor, |r| &r.library_floor));
        let ipc_one_ratios =
            Ratios::of(ipc_one, floor_one, p99(|r| &r.ipc_floor_one_process, |r| &r.library_floor_one_process));
        let compute =
            compute::Compute::of(&compute_rounds, compute_ticks, self.s.sail.count, &lib.per_tick, &lib.one_process);
        let Some(first) = self.rates.first().cloned() else { bail!("--rate-hz names no rate") };
        Ok(BenchReport {
            targets: Targets::OF_THIS_BUILD,
            compute,
            full_over_library_floor_lockstep: full_ratios.lockstep,
            full_over_library_floor_cpu: full_ratios.cpu,
            full_over_library_floor_p99_1khz: full_ratios.p99_1khz,
            full_over_library_floor: full_ratios,
            one_process_over_library_floor: one_ratios,
            ipc_floor_over_library_floor: ipc_ratios,
            ipc_floor_one_process_over_library_floor: ipc_one_ratios,
            link: None,
            link_error: None,
            library_floor: lib,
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
                "cpu_latency_target_us": crate::rt::cpu_latency_target_us(),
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
            supervision: crate::scenario::SupervisionSection {
                on_sail_exit: crate::scenario::OnSailExit::Abort,
                max_restarts: 0,
                ..self.s.supervision.clone()
            },
            peer_timeout_s: 5.0,
            external_sails: Vec::new(),
            remote: None,
            connect_timeout_s: self.s.run_loop.connect_timeout_s,
            wall_limit_s: None,
            supervision_tap: None,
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
    fn floor_run(
        &self,
        dir: &Path,
        (ticks, rate, one): (u64, Option<f64>, bool),
        acc: &mut Acc,
    ) -> anyhow::Result<FloorResult> {
        let mut cmd = self.floor_command(dir, ticks, rate, one)?;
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

    /// `sailtow-floor run`: `ticks` ticks at `rate` (None: lockstep), one
    /// sail process for all sails when `one`.
    fn floor_command(
        &self,
        dir: &Path,
        ticks: u64,
        rate: Option<f64>,
        one: bool,
    ) -> anyhow::Result<std::process::Command> {
        let exe = this_exe()?.with_file_name("sailtow-floor");
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["run", "--run-id", &new_run_id(), "--sails", &self.s.sail.count.to_string()]);
        cmd.args(["--ticks", &ticks.to_string(), "--deadline-fraction", &self.cfg.deadline_fraction.to_string()]);
        cmd.arg("--out").arg(dir);
        if let Some(r) = rate {
            cmd.args(["--rate-hz", &r.to_string()]);
        }
        if one {
            cmd.arg("--one-process");
        }
        Ok(cmd)
    }

    /// The `--set`s of a lockstep run of `ticks` ticks.
    fn lockstep_sets(&self, ticks: u64) -> Vec<String> {
        vec![
            "loop.mode=lockstep".to_string(),
            format!("loop.ticks={ticks}"),
            format!("run.duration_s={}", ticks as f64 * self.s.dynamics.dt_s),
        ]
    }

    /// Round `round` of lockstep loop `which`: an N/10-tick and an N-tick
    /// run, and what the longer one cost more per extra tick.
    fn steady(&self, which: LockLoop, round: u32, n: u64) -> anyhow::Result<Steady> {
        let short = (n / 10).max(10);
        // The threads loop runs in this process; the others are children.
        let who = if which == LockLoop::Threads { libc::RUSAGE_SELF } else { libc::RUSAGE_CHILDREN };
        // Per run: CPU [s], context switches, involuntary ones, ticks/s.
        let mut at = [(0.0, 0.0, 0.0, 0.0); 2];
        for (k, ticks) in [short, n].into_iter().enumerate() {
            let dir = self.cfg.dir.join(format!("lockstep-{}-{round}-{ticks}", which.name()));
            let (cpu0, ctx0, inv0) = usage(who);
            let rate = self.lockstep_run(which, &dir, ticks)?;
            let (cpu1, ctx1, inv1) = usage(who);
            at[k] = (cpu1 - cpu0, ctx1 - ctx0, inv1 - inv0, rate);
        }
        let extra = (n - short) as f64;
        // A longer run that cost no more than the shorter one has not
        // resolved the per-tick cost at this N (its start-up varied by
        // more than the extra ticks cost): no figure, and say so.
        let per = |what: &str, long: f64, short_: f64, scale: f64| {
            if long > short_ {
                (long - short_) * scale / extra
            } else {
                eprintln!(
                    "bench: warning: {} round {round}: the {n}-tick run's {what} ({long}) is not above the {short}-tick run's ({short_}); no per-tick {what} from this round (raise --lockstep-ticks)",
                    which.name()
                );
                f64::NAN
            }
        };
        Ok(Steady {
            ticks_per_s: at[1].3,
            cpu_us_per_tick: per("CPU [s]", at[1].0, at[0].0, 1e6),
            ctx_switches_per_tick: per("context switches", at[1].1, at[0].1, 1.0),
            // Where a loop's processes are next to never preempted the two
            // counts are equal or a few apart either way: the difference
            // as it is, never "not resolved".
            involuntary_switches_per_tick: (at[1].2 - at[0].2) / extra,
        })
    }

    /// One lockstep run of `which`, `ticks` ticks, into `dir`: its ticks
    /// per second (a figure summary.json has as null counts as 0).
    fn lockstep_run(&self, which: LockLoop, dir: &Path, ticks: u64) -> anyhow::Result<f64> {
        let sets = self.lockstep_sets(ticks);
        let or_zero = |x: f64| if x.is_nan() { 0.0 } else { x };
        Ok(match which {
            LockLoop::Full | LockLoop::One | LockLoop::Ipc | LockLoop::IpcOne => {
                let one = matches!(which, LockLoop::One | LockLoop::IpcOne);
                let trivial = matches!(which, LockLoop::Ipc | LockLoop::IpcOne);
                or_zero(self.process_run(dir, &sets, trivial, one, &mut Acc::default())?.achieved_rate_hz)
            }
            LockLoop::Threads => self.threads_run(dir, &sets)?.0.achieved_rate_hz,
            LockLoop::Floor | LockLoop::FloorAgain | LockLoop::FloorOne | LockLoop::FloorOneAgain => {
                let one = matches!(which, LockLoop::FloorOne | LockLoop::FloorOneAgain);
                self.floor_run(dir, (ticks, None, one), &mut Acc::default())?.ticks_per_s
            }
        })
    }

    /// Syscalls per steady-state lockstep tick of the full loop, of it with
    /// one controller process, and of the floor, each under `perf stat`
    /// for N/10 and N ticks; and why not, where perf does not run.
    fn syscalls(&self, dir: &Path) -> anyhow::Result<Syscalls> {
        std::fs::create_dir_all(dir)?;
        let n = self.cfg.lockstep_ticks;
        let short = (n / 10).max(10);
        let run = |one: bool, ticks: u64| -> anyhow::Result<std::process::Command> {
            let mut c = std::process::Command::new(this_exe()?);
            let name = format!("{}-{ticks}", if one { "one" } else { "full" });
            c.args(["run", "--quiet", "--out"]).arg(dir.join(name));
            if let Some(p) = &self.cfg.scenario {
                c.arg(p);
            }
            for s in self.cfg.set.iter().chain(&self.lockstep_sets(ticks)) {
                c.args(["--set", s]);
            }
            if one {
                c.args(["--set", "loop.sail_processes=one"]);
            }
            Ok(c)
        };
        let floor = |ticks: u64, one: bool| {
            let name = format!("floor-{}{ticks}", if one { "one-" } else { "" });
            self.floor_command(&dir.join(name), ticks, None, one)
        };
        let count = |mut c: std::process::Command, name: String| perf_syscalls(&mut c, &dir.join(name));
        let per = |long: Result<f64, String>, short_: Result<f64, String>| -> Result<f64, String> {
            Ok((long? - short_?) / (n - short) as f64)
        };
        let full = per(count(run(false, n)?, "full.perf".into()), count(run(false, short)?, "full-short.perf".into()));
        let one = per(count(run(true, n)?, "one.perf".into()), count(run(true, short)?, "one-short.perf".into()));
        let fl =
            per(count(floor(n, false)?, "floor.perf".into()), count(floor(short, false)?, "floor-short.perf".into()));
        let fl1 = per(
            count(floor(n, true)?, "floor-one.perf".into()),
            count(floor(short, true)?, "floor-one-short.perf".into()),
        );
        let how = [&full, &one, &fl, &fl1].iter().find_map(|r| r.as_ref().err().cloned()).unwrap_or_else(|| {
            format!(
                "perf stat -e raw_syscalls:sys_enter over all the processes of a {n}- and a {short}-tick run, the difference per tick"
            )
        });
        Ok(Syscalls { full: full.ok(), one: one.ok(), floor: fl.ok(), floor_one: fl1.ok(), how })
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
            ("IPC floor, one process", &r.ipc_floor_one_process),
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

#[cfg(test)]
mod tests {
    use super::{Acc, LockLoop, P99Ratio, RateLoop, in_round};
    use crate::measure::new_histogram;

    /// A loop's run of 1000 ticks: `tail` of them at `tail_ns`, the rest
    /// at `base_ns`.
    fn run_of(acc: &mut Acc, base_ns: u64, (tail, tail_ns): (u64, u64)) {
        let mut h = new_histogram();
        h.record_n(base_ns, 1000 - tail).unwrap();
        h.record_n(tail_ns, tail).unwrap();
        acc.add(&h, &new_histogram(), 1000, 1000, 0.0, 1.0);
    }

    #[test]
    fn a_p99_ratio_is_the_median_of_the_rounds_ratios_and_one_stalled_round_does_not_make_it() {
        // Three rounds: the loop's tail 1.05 × the floor's in two, and in
        // the middle one a stall of the machine under the loop alone.
        let (mut lp, mut floor) = (Acc::default(), Acc::default());
        for tail in [(20, 210_000), (40, 4_000_000), (20, 210_000)] {
            run_of(&mut lp, 100_000, tail);
            run_of(&mut floor, 100_000, (20, 200_000));
        }
        let (lp, floor) = (lp.done(), floor.done());
        assert_eq!(lp.per_round_p99_us.len(), 3);
        let r = P99Ratio::of(&lp, &floor);
        let each: Vec<f64> = (0..3).map(|k| lp.per_round_p99_us[k] / floor.per_round_p99_us[k]).collect();
        assert_eq!(r.per_round, each);
        // The median is the unstalled rounds' ratio (1.05 by the
        // histogram's resolution), the stalled round's 20 times that.
        assert_eq!((r.median, r.median), (each[0], each[2]));
        assert!(each[1] > 15.0, "{r:?}");
        assert!((r.median - 1.05).abs() < 0.01, "{r:?}");
        // Pooled, the stalled round's 40 ticks are more than the 1 % of
        // all 3000: the p99 is the stall's.
        assert!(r.pooled > 15.0, "{r:?}");
        assert_eq!(r.pooled, lp.latency.p99_us / floor.latency.p99_us);
    }

    #[test]
    fn every_loop_runs_once_a_round_beside_the_floor_it_is_divided_by() {
        for round in 0..4 {
            let order: Vec<LockLoop> = (0..LockLoop::ALL.len()).map(|k| LockLoop::in_round(round, k)).collect();
            for l in LockLoop::ALL {
                assert_eq!(order.iter().filter(|x| **x == l).count(), 1, "round {round}: {order:?}");
            }
            let at = |l: LockLoop| order.iter().position(|x| *x == l).unwrap();
            let pairs = [
                (LockLoop::Full, LockLoop::Floor),
                (LockLoop::Ipc, LockLoop::Floor),
                (LockLoop::One, LockLoop::FloorOne),
                (LockLoop::IpcOne, LockLoop::FloorOne),
            ];
            for (a, f) in pairs {
                assert_eq!(at(a).abs_diff(at(f)), 1, "round {round}: {a:?} beside {f:?} in {order:?}");
            }
            // Each floor against itself: its second run two places from its first.
            assert_eq!(at(LockLoop::FloorOneAgain).abs_diff(at(LockLoop::FloorOne)), 2, "{order:?}");
            assert_eq!(at(LockLoop::FloorAgain).abs_diff(at(LockLoop::Floor)), 2, "{order:?}");
            // Odd rounds run the even rounds' order backwards.
            assert_eq!(at(LockLoop::Full) < at(LockLoop::Floor), round % 2 == 0);
        }
    }

    #[test]
    fn every_rate_loop_runs_once_a_round_beside_the_floor_its_p99_is_divided_by() {
        use RateLoop::Loop;
        for round in 0..4 {
            let order: Vec<RateLoop> =
                (0..RateLoop::ORDER.len()).map(|k| in_round(&RateLoop::ORDER, round, k)).collect();
            let names: std::collections::BTreeSet<&str> = order.iter().map(|l| l.name()).collect();
            assert_eq!(names.len(), RateLoop::ORDER.len(), "round {round}: {order:?}");
            let at = |l: RateLoop| order.iter().position(|x| *x == l).unwrap();
            let pairs = [
                (Loop(LockLoop::Full), Loop(LockLoop::Floor)),
                (Loop(LockLoop::Ipc), Loop(LockLoop::Floor)),
                (Loop(LockLoop::One), Loop(LockLoop::FloorOne)),
                (Loop(LockLoop::IpcOne), Loop(LockLoop::FloorOne)),
            ];
            for (a, f) in pairs {
                assert_eq!(at(a).abs_diff(at(f)), 1, "round {round}: {a:?} beside {f:?} in {order:?}");
            }
            // Each floor against itself: its second run two places from its first.
            assert_eq!(at(Loop(LockLoop::FloorAgain)).abs_diff(at(Loop(LockLoop::Floor))), 2, "{order:?}");
            assert_eq!(at(Loop(LockLoop::FloorOneAgain)).abs_diff(at(Loop(LockLoop::FloorOne))), 2, "{order:?}");
            assert_eq!(at(Loop(LockLoop::Full)) < at(Loop(LockLoop::Floor)), round % 2 == 0);
        }
        // The progress line names them in the order they run.
        assert!(super::rate_round_order(0).starts_with("full loop, library floor, IPC floor, library floor again"));
        assert!(
            super::rate_round_order(1)
                .starts_with("timer floor, library floor with one process again, one process, library floor with one")
        );
    }
}
