//! The plant process: integrates the sails, publishes each tick's state,
//! collects the controls, measures the loop, writes the run folder.

use super::{
    LoopError, catch_termination, cleanup_dead_nodes, create_node, io, ipc, service_name, termination_requested,
};
use crate::clock::{Epoll, TimerFd, monotonic_ns};
use crate::inject::SailFault;
use crate::measure::{HlogWriter, Percentiles, Recorder, hgrm, new_histogram};
use crate::metrics::{Event, FormationMetrics, FormationSummary};
use crate::msg::{
    FLAG_FINAL, FLAG_STOP, MAX_SAILS, PlantState, SailControl, WIRE_VERSION, control_event, control_service,
    state_service,
};
use crate::scenario::{LoopMode, LoopSection, Scenario};
use crate::sim::{Plant, Setup};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use nalgebra::Vector3;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// How the plant is set up.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Run id.
    pub run_id: String,
    /// Run folder (created by the caller).
    pub out_dir: PathBuf,
    /// The validated scenario.
    pub scenario: Scenario,
    /// The loop settings.
    pub loop_cfg: LoopSection,
    /// Print a live status line on standard error.
    pub status_line: bool,
    /// Length of one latency.hlog interval and one row of intervals.csv
    /// [s] (1 s by default; `sailtow soak --report-every`).
    pub report_every_s: f64,
    /// The IPC floor of `sailtow bench`: publish and collect only, no
    /// dynamics, scoring or recording.
    pub trivial: bool,
    /// Called with k at the start of every tick (the allocation test).
    pub on_tick: Option<fn(u64)>,
    /// `sailtow replay`: the (tick, sail) pairs whose control was late in
    /// the recorded run, sorted; the plant treats them as not sent.
    pub replay_late: Option<Vec<(u64, usize)>>,
}

/// Counts of the loop. They add up: `complete + incomplete = ticks`;
/// every late control either arrived later (`stale`) or never (`lost`).
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct Counts {
    /// Ticks run (states published and stepped).
    pub ticks: u64,
    /// Ticks with every control in time.
    pub complete: u64,
    /// Ticks with at least one control late.
    pub incomplete: u64,
    /// Late (deadline missed) per sail.
    pub late_per_sail: Vec<u64>,
    /// Timer periods skipped after an overrun (realtime).
    pub missed: u64,
    /// Controls for an earlier tick, discarded, per sail.
    pub stale_per_sail: Vec<u64>,
    /// All stale controls.
    pub stale: u64,
    /// Late controls that never arrived, per sail.
    pub lost_per_sail: Vec<u64>,
    /// Second controls for the same tick, discarded.
    pub duplicate: u64,
    /// Controls for a future tick, discarded.
    pub wrong_tick: u64,
    /// Controls naming another sail than their service's, discarded.
    pub wrong_sail: u64,
    /// Controls with NaN, infinity or a magnitude above the maximum, rejected.
    pub rejected: u64,
    /// Lockstep waits that outlasted one poll period without progress.
    pub stalls: u64,
    /// Longest wait without progress in lockstep [µs].
    pub max_stall_us: u64,
    /// States published again in lockstep because a sail went silent
    /// (e.g. restarted) and may have missed it.
    pub republished: u64,
    /// Ticks on which a sail was scheduled by `[faults]`/`[noise]` to send
    /// nothing (crash, freeze, dropout, dropped reply), per sail; the
    /// plant did not wait for them and applied `on_late`.
    pub injected_silent_per_sail: Vec<u64>,
    /// Controls that came although the sail was scheduled to be silent
    /// (0 unless a sail ignores its faults), discarded.
    pub injected_but_answered: u64,
    /// Replay: controls treated as not sent because they were late in the
    /// recording (equals the recording's `injected.late`).
    pub replay_late_applied: u64,
    /// Replay: of those, the ones that came anyway and were discarded.
    pub replay_discarded: u64,
    /// Controls the actuator saturated, per sail.
    pub saturated_per_sail: Vec<u64>,
}

/// What the injectors did (the rows of faults.csv, by kind).
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct InjectedCounts {
    /// States not delivered.
    pub dropout: u64,
    /// Replies not sent.
    pub drop_reply: u64,
    /// Frozen sail-ticks.
    pub freeze: u64,
    /// Crashes.
    pub crash: u64,
    /// Delayed answers.
    pub delay: u64,
    /// Ticks with clock jitter.
    pub clock_jitter: u64,
    /// Saturated controls.
    pub saturated: u64,
    /// Late controls (timing, not injected; what a replay re-applies; in
    /// a replay, the ones it re-applied).
    pub late: u64,
}

/// Facts about the host that shape the figures.
#[derive(Debug, Clone, Serialize)]
pub struct HostFacts {
    /// `uname -r`.
    pub kernel: String,
    /// CPUs this process may use.
    pub cpus: usize,
    /// Scheduling policy of the plant.
    pub sched_policy: String,
    /// Timer slack of the plant thread [ns].
    pub timer_slack_ns: u64,
}

/// summary.json of a loop run.
#[derive(Debug, Clone, Serialize)]
pub struct LoopSummary {
    /// Run id.
    pub run_id: String,
    /// Lockstep or realtime.
    pub mode: LoopMode,
    /// Tick rate [Hz] (realtime).
    pub rate_hz: f64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Wall time of the tick loop [s].
    pub wall_s: f64,
    /// Ticks per wall second.
    pub achieved_rate_hz: f64,
    /// Ended by SIGINT/SIGTERM before the last tick.
    pub interrupted: bool,
    /// The counts.
    pub counts: Counts,
    /// What the injectors did (faults.csv by kind).
    pub injected: InjectedCounts,
    /// State published → all controls in [µs].
    pub round_trip: Percentiles,
    /// State published → this sail's control in, per sail [µs].
    pub round_trip_per_sail: Vec<Percentiles>,
    /// Sail receive − plant publish (same monotonic clock) [µs].
    pub state_one_way: Percentiles,
    /// The sails' compute time [µs].
    pub sail_compute: Percentiles,
    /// Timer wake − scheduled tick (realtime) [µs].
    pub tick_lateness: Percentiles,
    /// Formation figures (as in `sim`).
    pub formation: FormationSummary,
    /// Trajectory hash (equals `sim` with control = "sampled" in lockstep).
    pub trajectory_hash: String,
    /// Host facts.
    pub host: HostFacts,
    /// The scenario.
    pub scenario: Scenario,
}

fn read_trim(p: &str) -> String {
    std::fs::read_to_string(p).map(|s| s.trim().to_string()).unwrap_or_default()
}

/// Host facts of this process.
#[must_use]
pub fn host_facts() -> HostFacts {
    // SAFETY: sched_getscheduler(0) queries this process.
    let pol = unsafe { libc::sched_getscheduler(0) };
    let sched_policy = match pol {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
    .to_string();
    HostFacts {
        kernel: read_trim("/proc/sys/kernel/osrelease"),
        cpus: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        sched_policy,
        // SAFETY: PR_GET_TIMERSLACK takes no pointer.
        timer_slack_ns: unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) } as u64,
    }
}

struct Files {
    traj: BufWriter<File>,
    events: BufWriter<File>,
    faults: BufWriter<File>,
}

/// One report period of interval histograms, and the counts at its end,
/// on its way to the writer thread (latency.hlog, intervals.csv).
struct Snapshot {
    hists: Vec<Histogram<u64>>,
    from: SystemTime,
    len: Duration,
    /// Seconds since the tick loop started, at the end of the interval.
    t_s: f64,
    /// Cumulative counts at the end of the interval.
    at: IntervalCounts,
}

impl Snapshot {
    /// Take the interval from `from_ns` (wall `from`) to `now_ns` out of
    /// `meas` (which starts a new interval), with the counts so far.
    fn fill(&mut self, meas: &mut Meas, from: SystemTime, from_ns: u64, now_ns: u64, start_ns: u64, c: &Counts) {
        meas.snapshot_into(&mut self.hists);
        self.from = from;
        self.len = Duration::from_nanos(now_ns - from_ns);
        self.t_s = (now_ns - start_ns) as f64 / 1e9;
        self.at = IntervalCounts::of(c);
    }
}

/// The cumulative counts behind a row of intervals.csv.
#[derive(Debug, Clone, Copy, Default)]
struct IntervalCounts {
    ticks: u64,
    incomplete: u64,
    missed: u64,
    late: u64,
}

impl IntervalCounts {
    fn of(c: &Counts) -> Self {
        Self { ticks: c.ticks, incomplete: c.incomplete, missed: c.missed, late: c.late_per_sail.iter().sum() }
    }
}

/// Header of intervals.csv: one row per report period; counts in the
/// interval except `ticks` (so far); the round trip of the interval's
/// complete ticks (empty when there were none).
pub const INTERVALS_HEADER: &str = "t_s,interval_s,ticks,interval_ticks,interval_incomplete,interval_missed,interval_late,rtt_p50_us,rtt_p99_us,rtt_max_us";

/// One row of intervals.csv (on the writer thread; `rtt` is the interval's
/// round-trip histogram).
fn write_interval(
    w: &mut impl Write,
    snap: &Snapshot,
    prev: &IntervalCounts,
    rtt: &Histogram<u64>,
) -> std::io::Result<()> {
    let (a, p) = (&snap.at, prev);
    write!(
        w,
        "{:.6},{:.6},{},{},{},{},{},",
        snap.t_s,
        snap.len.as_secs_f64(),
        a.ticks,
        a.ticks - p.ticks,
        a.incomplete - p.incomplete,
        a.missed - p.missed,
        a.late - p.late
    )?;
    if rtt.is_empty() {
        writeln!(w, ",,")?;
    } else {
        let q = |x: f64| rtt.value_at_quantile(x) as f64 / 1e3;
        writeln!(w, "{:.3},{:.3},{:.3}", q(0.5), q(0.99), rtt.max() as f64 / 1e3)?;
    }
    w.flush()
}

/// The status line (stderr, rewritten in place), on the writer thread.
fn print_status(snap: &Snapshot, ticks_planned: u64, rtt_so_far: &Histogram<u64>) {
    let p = Percentiles::of(rtt_so_far);
    eprint!(
        "\rtick {}/{ticks_planned}  {:.0} ticks/s  rtt p50 {:.1} µs p99 {:.1} µs  late {} missed {}   ",
        snap.at.ticks,
        snap.at.ticks as f64 / snap.t_s.max(1e-9),
        p.p50_us,
        p.p99_us,
        snap.at.late,
        snap.at.missed
    );
}

fn create(dir: &Path, name: &str) -> Result<BufWriter<File>, LoopError> {
    let p = dir.join(name);
    Ok(BufWriter::new(io(File::create(&p), || format!("cannot create {}", p.display()))?))
}

/// The plant's measurement state.
struct Meas {
    round_trip: Recorder,
    per_sail: Vec<Recorder>,
    one_way: Recorder,
    compute: Recorder,
    lateness: Recorder,
}

impl Meas {
    fn new(n: usize) -> Self {
        Self {
            round_trip: Recorder::new("round_trip"),
            per_sail: (0..n).map(|i| Recorder::new(format!("round_trip_sail{i}"))).collect(),
            one_way: Recorder::new("state_one_way"),
            compute: Recorder::new("sail_compute"),
            lateness: Recorder::new("tick_lateness"),
        }
    }

    /// Move every interval histogram into `dst` (same order as
    /// [`Self::all`]) and start the intervals anew with `dst`'s, which the
    /// writer thread has emptied. A swap per histogram: copying or resetting
    /// one (55,000 buckets, 440 kB) on the tick thread took long enough to
    /// make the report tick late.
    fn snapshot_into(&mut self, dst: &mut [Histogram<u64>]) {
        let mut k = 0;
        let mut put = |r: &mut Recorder| {
            if let Some(d) = dst.get_mut(k) {
                std::mem::swap(d, &mut r.interval);
            }
            k += 1;
        };
        put(&mut self.round_trip);
        put(&mut self.one_way);
        put(&mut self.compute);
        put(&mut self.lateness);
        for r in &mut self.per_sail {
            put(r);
        }
    }

    fn tags(&mut self) -> Vec<String> {
        self.all().iter().map(|r| r.tag.clone()).collect()
    }

    fn all(&mut self) -> Vec<&mut Recorder> {
        let mut v = vec![&mut self.round_trip, &mut self.one_way, &mut self.compute, &mut self.lateness];
        v.extend(self.per_sail.iter_mut());
        v
    }
}

/// Run the plant to the end (or until SIGINT/SIGTERM) and write the run
/// folder. Returns the summary it wrote.
///
/// # Errors
/// Sails that do not connect, a protocol mismatch, iceoryx2 or file errors.
#[allow(clippy::too_many_lines)]
pub fn run_plant(o: &PlantOptions) -> Result<LoopSummary, LoopError> {
    catch_termination();
    let s = &o.scenario;
    let lc = &o.loop_cfg;
    let setup = Setup::from_scenario(s);
    let n = setup.initial.len();
    let run = &o.run_id;
    // SAFETY: isatty only inspects the descriptor.
    let status_line = o.status_line && unsafe { libc::isatty(2) } == 1;
    let node = create_node(&format!("sailtow-plant-{run}"))?;
    let _ = cleanup_dead_nodes(&node);
    let st_name = service_name(&state_service(run))?;
    let ev_name = service_name(&control_event(run))?;
    let already = |what: &str| format!("create {what} (is another plant running with run id '{run}'?)");
    let state = ipc(
        node.service_builder(&st_name)
            .publish_subscribe::<PlantState>()
            .max_publishers(1)
            .max_subscribers(n + 4)
            .subscriber_max_buffer_size(1)
            .history_size(0)
            .enable_safe_overflow(true)
            .create(),
        || already(&format!("service {st_name}")),
    )?;
    let state_ev = ipc(node.service_builder(&st_name).event().max_notifiers(1).max_listeners(n + 4).create(), || {
        already(&format!("event service {st_name}"))
    })?;
    let ctl_ev = ipc(node.service_builder(&ev_name).event().max_notifiers(n + 2).max_listeners(2).create(), || {
        already(&format!("event service {ev_name}"))
    })?;
    let mut ctl_services = Vec::with_capacity(n);
    for i in 0..n {
        let name = service_name(&control_service(run, i))?;
        let svc = ipc(
            node.service_builder(&name)
                .publish_subscribe::<SailControl>()
                .max_publishers(1)
                .max_subscribers(2)
                .subscriber_max_buffer_size(8)
                .history_size(0)
                .enable_safe_overflow(true)
                .create(),
            || already(&format!("service {name}")),
        )?;
        ctl_services.push((name, svc));
    }
    let publisher = ipc(state.publisher_builder().create(), || format!("publisher on {st_name}"))?;
    let notifier = ipc(state_ev.notifier_builder().create(), || format!("notifier on {st_name}"))?;
    let listener = ipc(ctl_ev.listener_builder().create(), || format!("listener on {ev_name}"))?;
    let mut subs = Vec::with_capacity(n);
    for (name, svc) in &ctl_services {
        subs.push(ipc(svc.subscriber_builder().create(), || format!("subscriber on {name}"))?);
    }

    // Wait for every sail to connect (publisher on its control service,
    // subscriber on the state service: one per sail process), with a deadline.
    let t_conn = monotonic_ns();
    let subs_wanted = match lc.sail_processes {
        crate::scenario::SailProcesses::PerSail => n,
        crate::scenario::SailProcesses::One => 1,
    };
    loop {
        let missing: Vec<usize> =
            (0..n).filter(|i| ctl_services[*i].1.dynamic_config().number_of_publishers() == 0).collect();
        let subs = state.dynamic_config().number_of_subscribers();
        // Interrupted while waiting: go on to write an (empty) run folder.
        if (missing.is_empty() && subs >= subs_wanted) || termination_requested() {
            break;
        }
        if (monotonic_ns() - t_conn) as f64 > lc.connect_timeout_s * 1e9 {
            return Err(LoopError::Timeout(format!(
                "sails {missing:?} did not connect within {} s ({subs} of {subs_wanted} sail processes subscribed to the state; run id '{run}')",
                lc.connect_timeout_s
            )));
        }
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
    }

    let dir = &o.out_dir;
    let start_wall = SystemTime::now();
    let mut files = Files {
        traj: create(dir, "trajectory.csv")?,
        events: create(dir, "events.csv")?,
        faults: create(dir, "faults.csv")?,
    };
    let report_ns = ((o.report_every_s * 1e9).round() as u64).max(1);
    let mut hlog = io(
        HlogWriter::new(create(dir, "latency.hlog")?, start_wall, &format!("sailtow run {run}"), o.report_every_s),
        || "cannot write latency.hlog".into(),
    )?;
    let mut intervals = create(dir, "intervals.csv")?;
    io(writeln!(intervals, "{INTERVALS_HEADER}"), || "intervals.csv".into())?;
    io(writeln!(files.traj, "{}", crate::cli::sim::TRAJECTORY_HEADER), || "trajectory.csv".into())?;
    io(writeln!(files.events, "t_s,kind,i,j,distance_m"), || "events.csv".into())?;
    io(writeln!(files.faults, "{FAULTS_HEADER}"), || "faults.csv".into())?;

    let period_ns = (1e9 / lc.rate_hz).round() as u64;
    let realtime = lc.mode == LoopMode::Realtime;
    let t0_ns = monotonic_ns() + 2_000_000;
    let tick_timer = io(TimerFd::periodic(t0_ns, period_ns), || "tick timerfd".into())?;
    let deadline_timer = io(TimerFd::periodic(u64::MAX / 2, 0), || "deadline timerfd".into())?;
    // Realtime waits on the tick timer, the deadline timer and the controls'
    // listener at once (epoll: no allocation per wait, unlike the WaitSet).
    let waiter = io(Epoll::new(), || "epoll".into())?;
    if realtime {
        io(waiter.add(&listener), || "epoll: add the control listener".into())?;
        io(waiter.add(&tick_timer), || "epoll: add the tick timer".into())?;
        io(waiter.add(&deadline_timer), || "epoll: add the deadline timer".into())?;
    }

    let mut plant = Plant::new(setup.dynamics, &setup.initial, setup.dt_s);
    let mut metrics = FormationMetrics::new(n, setup.metrics.clone());
    let mut meas = Meas::new(n);
    // The interval log is written by its own thread from a pool of
    // preallocated snapshots, so a tick never allocates (nor compresses).
    let tags = meas.tags();
    let (full_tx, full_rx) = crossbeam_channel::bounded::<Snapshot>(4);
    let (free_tx, free_rx) = crossbeam_channel::bounded::<Snapshot>(4);
    for _ in 0..4 {
        let _ = free_tx.send(Snapshot {
            hists: (0..tags.len()).map(|_| new_histogram()).collect(),
            from: start_wall,
            len: Duration::ZERO,
            t_s: 0.0,
            at: IntervalCounts::default(),
        });
    }
    let ticks_planned = lc.ticks.unwrap_or(setup.n_steps).min(setup.n_steps).max(1);
    // The round trip is the first histogram of a snapshot (Meas::snapshot_into).
    // The writer also keeps the round trip so far for the status line, and
    // empties every histogram before the snapshot goes back to the pool.
    let hlog_thread = std::thread::spawn(move || -> std::io::Result<()> {
        // Compressing the interval log is a burst of CPU once a report
        // period: off the CPUs the loop needs (a refusal only costs timing).
        let _ = crate::rt::background_thread();
        let mut result = Ok(());
        let mut prev = IntervalCounts::default();
        let mut rtt_so_far = new_histogram();
        for mut snap in full_rx {
            if let Some(rtt) = snap.hists.first() {
                if result.is_ok() {
                    result = write_interval(&mut intervals, &snap, &prev, rtt)
                        .map_err(|e| std::io::Error::other(format!("intervals.csv: {e}")));
                }
                let _ = rtt_so_far.add(rtt);
            }
            prev = snap.at;
            if status_line {
                print_status(&snap, ticks_planned, &rtt_so_far);
            }
            if result.is_ok() {
                result = hlog.interval_hists(&tags, &mut snap.hists, snap.from, snap.len);
            }
            for h in snap.hists.iter_mut().filter(|h| !h.is_empty()) {
                h.reset();
            }
            let _ = free_tx.send(snap);
        }
        if status_line {
            eprintln!();
        }
        result
    });
    let mut counts = Counts {
        late_per_sail: vec![0; n],
        stale_per_sail: vec![0; n],
        lost_per_sail: vec![0; n],
        injected_silent_per_sail: vec![0; n],
        saturated_per_sail: vec![0; n],
        ..Counts::default()
    };
    let mut injected = InjectedCounts::default();
    let mut inj = setup.injector.clone();
    let mut apply = crate::sim::Apply::new(n);
    let mut sensed = setup.initial.clone();
    let mut fp = vec![Vector3::<f64>::zeros(); n];
    let mut silent = vec![false; n];
    let mut forced = vec![false; n];
    let replay_late: &[(u64, usize)] = o.replay_late.as_deref().unwrap_or(&[]);
    let mut replay_at = 0usize;
    let mut fault_err: Option<std::io::Error> = None;
    let mut ctrl = vec![Vector3::<f64>::zeros(); n];
    let mut got = vec![false; n];
    let mut seq = 0u64;
    let mut interrupted = false;
    let mut slot: u64 = 0; // timer periods elapsed
    let mut last_interval_ns = monotonic_ns();
    let mut last_report_ns = last_interval_ns;
    let mut last_interval_wall = SystemTime::now();
    let loop_start_ns = monotonic_ns();
    let mut event_err: Option<std::io::Error> = None;
    let max_u = lc.max_control_m_s2;
    let mut events_buf: Vec<Event> = Vec::with_capacity(64);

    let mut publish = |k: u64, t_sim_s: f64, states: &[crate::model::SailState], flags: u32, deadline_ns: u64| {
        let mut m = PlantState::empty();
        m.flags = flags;
        m.tick = k;
        m.seq = seq;
        seq += 1;
        m.t_sim_s = t_sim_s;
        m.deadline_ns = deadline_ns;
        m.n_sails = n as u32;
        for (i, st) in states.iter().enumerate().take(MAX_SAILS) {
            m.pos_m[i] = st.r_m.into();
            m.vel_m_s[i] = st.v_m_s.into();
        }
        let t_pub_ns = monotonic_ns();
        m.t_pub_ns = t_pub_ns;
        let sample = ipc(publisher.loan_uninit(), || format!("loan on {st_name}"))?;
        ipc(sample.write_payload(m).send(), || format!("send on {st_name}"))?;
        ipc(notifier.notify(), || format!("notify {st_name}"))?;
        Ok::<u64, LoopError>(t_pub_ns)
    };

    // Take every control waiting in the subscribers for tick k.
    let drain = |k: u64,
                 t_pub_ns: u64,
                 silent: &[bool],
                 forced: &[bool],
                 got: &mut [bool],
                 ctrl: &mut [Vector3<f64>],
                 counts: &mut Counts,
                 meas: &mut Meas|
     -> Result<(), LoopError> {
        for (i, sub) in subs.iter().enumerate() {
            while let Some(sample) = ipc(sub.receive(), || format!("receive on {}", ctl_services[i].0))? {
                let c: SailControl = *sample;
                let now = monotonic_ns();
                if c.version != WIRE_VERSION {
                    return Err(LoopError::Protocol(format!(
                        "sail {i} speaks message version {}, the plant speaks version {WIRE_VERSION}: refusing",
                        c.version
                    )));
                }
                if c.sail as usize != i {
                    counts.wrong_sail += 1;
                    continue;
                }
                let u = Vector3::from(c.accel_m_s2);
                if !(u.iter().all(|x| x.is_finite()) && u.norm() <= max_u) {
                    counts.rejected += 1;
                    continue;
                }
                if c.tick < k {
                    counts.stale_per_sail[i] += 1;
                    counts.stale += 1;
                    continue;
                }
                if c.tick > k {
                    counts.wrong_tick += 1;
                    continue;
                }
                if silent[i] {
                    if forced[i] {
                        counts.replay_discarded += 1;
                    } else {
                        counts.injected_but_answered += 1;
                    }
                    continue;
                }
                if got[i] {
                    counts.duplicate += 1;
                    continue;
                }
                got[i] = true;
                ctrl[i] = u;
                meas.per_sail[i].record(now.saturating_sub(t_pub_ns));
                meas.one_way.record(c.t_recv_ns.saturating_sub(t_pub_ns));
                meas.compute.record(c.compute_ns);
            }
        }
        Ok(())
    };

    // One realtime wait: the tick timer, the deadline timer or a control
    // wakes it, 10 ms at most (the poll behind every wait: iceoryx2 can lose
    // a wakeup); true on SIGINT/SIGTERM.
    let wait_realtime = || -> Result<bool, LoopError> {
        io(waiter.wait(POLL_MS), || "epoll wait".into())?;
        Ok(termination_requested())
    };
    let mut k: u64 = 0;
    while k < ticks_planned {
        if let Some(f) = o.on_tick {
            f(k);
        }
        if termination_requested() {
            interrupted = true;
            break;
        }
        // 1. Wait for the tick (realtime) — late controls arriving now are stale.
        let mut scheduled_ns = 0;
        if realtime {
            loop {
                let term = wait_realtime()?;
                let _ = listener.try_wait(|_| {});
                // The last tick's deadline has passed: read its timer, or
                // the level-triggered wait would wake at once until the next
                // tick.
                let _ = deadline_timer.expirations();
                got.iter_mut().for_each(|g| *g = true); // everything now is for an earlier tick
                drain(k, 0, &silent, &forced, &mut got, &mut ctrl, &mut counts, &mut meas)?;
                if term {
                    interrupted = true;
                    break;
                }
                let e = tick_timer.expirations();
                if e > 0 {
                    slot += e;
                    counts.missed += e - 1;
                    scheduled_ns = t0_ns + (slot - 1) * period_ns;
                    break;
                }
            }
            if interrupted {
                break;
            }
            let wake = monotonic_ns();
            meas.lateness.record_correct(wake.saturating_sub(scheduled_ns), period_ns);
            if inj.has_clock_jitter() {
                // The injected plant clock jitter: publish this much later
                // (a row per tick, also for a draw of 0 ns).
                let jitter_ns = inj.clock_jitter_ns(k);
                if jitter_ns > 0 {
                    std::thread::sleep(Duration::from_nanos(jitter_ns));
                }
                injected.clock_jitter += 1;
                log_fault(&mut files.faults, &mut fault_err, k, None, "clock_jitter", jitter_ns as f64 / 1e3);
            }
        }
        // Who will send nothing this tick: injected faults, and in a replay
        // the controls that were late in the recording.
        while replay_at < replay_late.len() && replay_late[replay_at].0 < k {
            replay_at += 1;
        }
        forced.iter_mut().for_each(|f| *f = false);
        while replay_at < replay_late.len() && replay_late[replay_at].0 == k {
            if let Some(f) = forced.get_mut(replay_late[replay_at].1)
                && !*f
            {
                *f = true;
                counts.replay_late_applied += 1;
            }
            replay_at += 1;
        }
        for i in 0..n {
            let fault = inj.sail_fault(k, i);
            silent[i] = fault.silent() || forced[i];
            match fault {
                SailFault::Answer { delay_ns: 0 } => {}
                SailFault::Answer { delay_ns } => {
                    injected.delay += 1;
                    log_fault(&mut files.faults, &mut fault_err, k, Some(i), "delay", delay_ns as f64 / 1e3);
                }
                f => {
                    match f {
                        SailFault::Dropout => injected.dropout += 1,
                        SailFault::DropReply => injected.drop_reply += 1,
                        SailFault::Freeze => injected.freeze += 1,
                        _ => injected.crash += 1,
                    }
                    counts.injected_silent_per_sail[i] += 1;
                    log_fault(&mut files.faults, &mut fault_err, k, Some(i), f.kind(), 0.0);
                }
            }
        }
        // 2. Publish the state of tick k.
        let t = plant.t_s();
        let deadline_ns = if realtime { scheduled_ns + (lc.deadline_fraction * period_ns as f64) as u64 } else { 0 };
        got.copy_from_slice(&silent);
        let seen: &[crate::model::SailState] = if inj.has_noise() {
            inj.sense(k, plant.states(), &mut sensed);
            &sensed
        } else {
            plant.states()
        };
        let t_pub_ns = publish(k, t, seen, 0, deadline_ns)?;
        if realtime {
            let _ = deadline_timer.expirations();
            io(deadline_timer.arm_once(deadline_ns), || "arm deadline timer".into())?;
        }
        // 3. Collect the controls until all are in (or the deadline).
        let mut last_progress = monotonic_ns();
        let mut republished_at: (u64, u64) = (k, 0);
        loop {
            drain(k, t_pub_ns, &silent, &forced, &mut got, &mut ctrl, &mut counts, &mut meas)?;
            if got.iter().all(|g| *g) {
                break;
            }
            let now = monotonic_ns();
            if realtime && now >= deadline_ns {
                break;
            }
            if realtime {
                if wait_realtime()? {
                    interrupted = true;
                    break;
                }
            } else {
                // Lockstep waits on the listener alone (µs timeout).
                // timed_wait drains the wakeups itself.
                let _ = listener.timed_wait(|_| {}, POLL);
                if termination_requested() {
                    interrupted = true;
                    break;
                }
            }
            if realtime {
                // The epoll wait does not drain the listener.
                let _ = listener.try_wait(|_| {});
            }
            let before = got.iter().filter(|g| **g).count();
            drain(k, t_pub_ns, &silent, &forced, &mut got, &mut ctrl, &mut counts, &mut meas)?;
            let after = got.iter().filter(|g| **g).count();
            let now = monotonic_ns();
            if after > before {
                if !realtime && now - last_progress > STALL_NS {
                    counts.stalls += 1;
                }
                counts.max_stall_us = counts.max_stall_us.max((now - last_progress) / 1000);
                last_progress = now;
            } else if !realtime && now - last_progress > REPUBLISH_NS * (1 + counts_since(&republished_at, k)) {
                // A restarted sail subscribed after the state went out:
                // publish it again (sails answer each tick once).
                let _ = publish(k, t, seen, 0, 0)?;
                counts.republished += 1;
                republished_at = (k, counts_since(&republished_at, k) + 1);
            }
            if !realtime && (now - t_pub_ns) as f64 > lc.peer_timeout_s * 1e9 {
                let missing: Vec<usize> = (0..n).filter(|i| !got[*i]).collect();
                let _ = files.faults.flush();
                return Err(LoopError::Timeout(format!(
                    "lockstep: sails {missing:?} sent no control for tick {k} within {} s",
                    lc.peer_timeout_s
                )));
            }
        }
        if interrupted {
            break;
        }
        let t_in = monotonic_ns();
        // 4. Silent and late sails get the on_late policy; the actuator
        //    turns each command into the applied acceleration.
        let mut complete = true;
        for i in 0..n {
            let sent = (got[i] && !silent[i]).then_some(ctrl[i]);
            if !got[i] {
                complete = false;
                counts.late_per_sail[i] += 1;
            }
            // A late control, or in a replay one that was late in the
            // recording: the row a (further) replay re-applies.
            if !got[i] || forced[i] {
                injected.late += 1;
                log_fault(&mut files.faults, &mut fault_err, k, Some(i), "late", 0.0);
            }
            let u = apply.command(i, sent, lc.on_late);
            let (a, sat) = apply.actuate(&inj, k, i, u);
            if sat {
                injected.saturated += 1;
                counts.saturated_per_sail[i] += 1;
                log_fault(&mut files.faults, &mut fault_err, k, Some(i), "saturated", u.norm());
            }
            ctrl[i] = a;
        }
        if complete {
            counts.complete += 1;
            if realtime {
                meas.round_trip.record_correct(t_in - t_pub_ns, period_ns);
            } else {
                meas.round_trip.record(t_in - t_pub_ns);
            }
        } else {
            counts.incomplete += 1;
        }
        // 5. Score, record, step (exactly as sim does).
        if o.trivial {
            counts.ticks += 1;
            k += 1;
            continue;
        }
        events_buf.clear();
        metrics.observe(t, setup.dt_s, plant.states(), &ctrl, |e| events_buf.push(*e));
        for e in &events_buf {
            if let Err(err) = writeln!(files.events, "{},{},{},{},{}", e.t_s, e.kind.as_str(), e.i, e.j, e.distance_m) {
                event_err.get_or_insert(err);
            }
        }
        if k.is_multiple_of(setup.output_every_steps) {
            write_rows(&mut files.traj, t, plant.states(), &ctrl)
                .map_err(|e| LoopError::Io { what: "trajectory.csv".into(), source: e })?;
        }
        if inj.has_f_p() {
            inj.f_p(k, &mut fp);
            plant.set_perturbation(&fp);
        }
        plant.step_held(&ctrl);
        counts.ticks += 1;
        k += 1;
        // 6. Once a report period (1 s by default): an hlog interval, a
        // row of intervals.csv (both on the writer thread), the status line.
        let now = monotonic_ns();
        if now - last_report_ns >= report_ns {
            last_report_ns = now;
            // If the writer is behind, the interval goes on into the next period.
            if let Ok(mut snap) = free_rx.try_recv() {
                snap.fill(&mut meas, last_interval_wall, last_interval_ns, now, loop_start_ns, &counts);
                let _ = full_tx.send(snap);
                last_interval_ns = now;
                last_interval_wall = SystemTime::now();
            }
            io(files.traj.flush(), || "trajectory.csv".into())?;
            io(files.events.flush(), || "events.csv".into())?;
            io(files.faults.flush(), || "faults.csv".into())?;
        }
    }
    let wall_s = (monotonic_ns() - loop_start_ns) as f64 / 1e9;

    // Final row: ask for the controls at the final state (not applied), as
    // sim's last output row does; then stop the sails.
    let t = plant.t_s();
    if !interrupted {
        got.iter_mut().for_each(|g| *g = false);
        silent.iter_mut().for_each(|g| *g = false);
        forced.iter_mut().for_each(|g| *g = false);
        let seen: &[crate::model::SailState] = if inj.has_noise() {
            inj.sense(k, plant.states(), &mut sensed);
            &sensed
        } else {
            plant.states()
        };
        let t_pub_ns = publish(k, t, seen, FLAG_FINAL, 0)?;
        let t_end = monotonic_ns() + (lc.peer_timeout_s.min(2.0) * 1e9) as u64;
        let mut scratch = counts.clone();
        let mut m2 = Meas::new(n);
        while !got.iter().all(|g| *g) && monotonic_ns() < t_end {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(5));
            drain(k, t_pub_ns, &silent, &forced, &mut got, &mut ctrl, &mut scratch, &mut m2)?;
        }
        for i in 0..n {
            if !got[i] {
                ctrl[i] = apply.last[i];
            }
        }
    }
    write_rows(&mut files.traj, t, plant.states(), &ctrl)
        .map_err(|e| LoopError::Io { what: "trajectory.csv".into(), source: e })?;
    let _ = publish(k, t, plant.states(), FLAG_STOP, 0);
    for i in 0..n {
        counts.lost_per_sail[i] = counts.late_per_sail[i].saturating_sub(counts.stale_per_sail[i]);
    }
    let end_ns = monotonic_ns();
    if let Ok(mut snap) = free_rx.recv_timeout(Duration::from_secs(10)) {
        snap.fill(&mut meas, last_interval_wall, last_interval_ns, end_ns, loop_start_ns, &counts);
        let _ = full_tx.send(snap);
    }
    drop(full_tx);
    match hlog_thread.join() {
        Ok(r) => io(r, || "latency.hlog".into())?,
        Err(_) => {
            return Err(LoopError::Io {
                what: "latency.hlog".into(),
                source: std::io::Error::other("writer thread panicked"),
            });
        }
    }
    io(files.traj.flush(), || "trajectory.csv".into())?;
    io(files.events.flush(), || "events.csv".into())?;
    io(files.faults.flush(), || "faults.csv".into())?;
    if let Some(e) = fault_err {
        return Err(LoopError::Io { what: "faults.csv".into(), source: e });
    }
    if let Some(e) = event_err {
        return Err(LoopError::Io { what: "events.csv".into(), source: e });
    }
    let formation = metrics.summary(t, setup.dt_s, plant.states());
    let summary = LoopSummary {
        run_id: run.clone(),
        mode: lc.mode,
        rate_hz: lc.rate_hz,
        ticks_planned,
        wall_s,
        achieved_rate_hz: counts.ticks as f64 / wall_s.max(1e-9),
        interrupted,
        trajectory_hash: formation.trajectory_hash.clone(),
        round_trip: Percentiles::of(&meas.round_trip.total),
        round_trip_per_sail: meas.per_sail.iter().map(|r| Percentiles::of(&r.total)).collect(),
        state_one_way: Percentiles::of(&meas.one_way.total),
        sail_compute: Percentiles::of(&meas.compute.total),
        tick_lateness: Percentiles::of(&meas.lateness.total),
        counts,
        injected,
        formation,
        host: host_facts(),
        scenario: s.clone(),
    };
    for r in meas.all() {
        let p = dir.join(format!("{}.hgrm", r.tag));
        io(std::fs::write(&p, hgrm(&r.total)), || format!("cannot write {}", p.display()))?;
    }
    let p = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
    io(std::fs::write(&p, text), || format!("cannot write {}", p.display()))?;
    Ok(summary)
}

/// The header of faults.csv.
pub const FAULTS_HEADER: &str = "tick,sail,kind,value";

/// One row of faults.csv (sail None: the plant). Keeps the first error.
fn log_fault(
    w: &mut impl Write,
    err: &mut Option<std::io::Error>,
    k: u64,
    sail: Option<usize>,
    kind: &str,
    value: f64,
) {
    let r = match sail {
        Some(i) => writeln!(w, "{k},{i},{kind},{value}"),
        None => writeln!(w, "{k},plant,{kind},{value}"),
    };
    if let Err(e) = r {
        err.get_or_insert(e);
    }
}

/// Every lockstep wait ends after this, and the subscribers are polled:
/// a lost wakeup costs at most one poll period.
const POLL: Duration = Duration::from_millis(10);
/// The same poll period for the realtime epoll wait [ms].
const POLL_MS: i32 = POLL.as_millis() as i32;
/// A lockstep wait longer than this without progress is a stall.
const STALL_NS: u64 = 10_000_000;
/// In lockstep, publish the state again after this long without progress.
const REPUBLISH_NS: u64 = 100_000_000;

fn counts_since(at: &(u64, u64), k: u64) -> u64 {
    if at.0 == k { at.1 } else { 0 }
}

fn write_rows(
    w: &mut impl Write,
    t: f64,
    states: &[crate::model::SailState],
    ctrl: &[Vector3<f64>],
) -> std::io::Result<()> {
    for (i, (s, u)) in states.iter().zip(ctrl).enumerate() {
        writeln!(
            w,
            "{t},{i},{},{},{},{},{},{},{},{},{}",
            s.r_m.x, s.r_m.y, s.r_m.z, s.v_m_s.x, s.v_m_s.y, s.v_m_s.z, u.x, u.y, u.z
        )?;
    }
    Ok(())
}
