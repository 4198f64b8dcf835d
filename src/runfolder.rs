//! The run folder: every file a run writes, its format, its writer and its
//! reader, in one place.
//!
//! | file | written by | format |
//! |---|---|---|
//! | `trajectory.csv` | sim, plant ([`RunFiles`]) | [`TRAJECTORY_HEADER`], one row per sail per output step |
//! | `controller_io.csv` | sim, plant ([`RunFiles`]) | [`CONTROLLER_IO_HEADER`], one row per sail per output step, at trajectory.csv's instants: the state each controller was sent (after `[noise]`), the control it commanded, how the applied control came about ([`crate::tick::IoStatus`]) |
//! | `events.csv` | sim, plant ([`RunFiles`]) | [`EVENTS_HEADER`] |
//! | `faults.csv` | plant ([`RunFiles`]); read by replay ([`read_late_rows`]) | [`FAULTS_HEADER`] |
//! | `intervals.csv` | the plant's report thread ([`write_interval_row`]); followed by soak | [`INTERVALS_HEADER`] |
//! | `input.json` | plant ([`write_input`]); read by replay ([`read_input`]) | [`Input`] |
//! | `summary.json` | plant ([`write_summary`]), augmented by run/soak (`finish::augment_summary`); read typed ([`read_summary`]) | [`LoopSummary`]; sim: [`SimReport`] |
//! | `supervision.csv` | run, soak (`finish::write_supervision`) | [`SUPERVISION_HEADER`] |
//! | `procs.csv`, `soak.json` | soak (`soak::Sampler`, `soak::conclude`) | [`PROCS_HEADER`], [`SOAK_FILE`] |
//! | `*.svg` | sim, run, soak (`finish::plots`) | SVG |
//! | `run.mcap` | sim, run, soak, replay (`finish::write_recording`), after the run, from the files above | MCAP (`crate::recording`) |
//! | `live.json` | sim, run, soak with `--live` (`crate::live`), at the end | JSON: messages published, superseded, dropped per topic |
//!
//! One trajectory writer serves `sim` and the plant, so "lockstep equals
//! sim byte for byte" holds by construction.

use crate::measure::Percentiles;
use crate::metrics::{Event, FormationSummary};
use crate::model::SailState;
use crate::scenario::{LoopMode, Scenario};
use crate::tick::{Counts, InjectedCounts, SailIo, TickSink};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Header of trajectory.csv.
pub const TRAJECTORY_HEADER: &str = "t_s,sail,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,fx_m_s2,fy_m_s2,fz_m_s2";
/// Header of controller_io.csv: per sail and output instant (the rows of
/// trajectory.csv, in its order), the state its controller was sent
/// (`sensed_*`: through `[noise]`), the control it commanded and the plant
/// accepted for the tick (`cmd_*`; empty when none came), `status` (one
/// of [`crate::tick::IoStatus::as_str`]) and `saturated` (1: the actuator
/// limited what it was given). Not part of the trajectory hash.
pub const CONTROLLER_IO_HEADER: &str = "t_s,sail,sensed_x_m,sensed_y_m,sensed_z_m,sensed_vx_m_s,sensed_vy_m_s,sensed_vz_m_s,cmd_fx_m_s2,cmd_fy_m_s2,cmd_fz_m_s2,status,saturated";
/// controller_io.csv.
pub const CONTROLLER_IO_FILE: &str = "controller_io.csv";
/// Header of events.csv.
pub const EVENTS_HEADER: &str = "t_s,kind,i,j,distance_m";
/// Header of faults.csv.
pub const FAULTS_HEADER: &str = "tick,sail,kind,value";
/// Header of intervals.csv: one row per report period; counts in the
/// interval except `ticks` (so far); the uncensored round trip of the
/// ticks whose controls all came in the interval (empty when none did).
pub const INTERVALS_HEADER: &str = "t_s,interval_s,ticks,interval_ticks,interval_incomplete,interval_missed,interval_late,rtt_p50_us,rtt_p99_us,rtt_max_us";
/// Header of ticks.csv (the tick log, `run.tick_log = true`): one row per
/// tick; an empty field means "never" (no deadline in lockstep; a control
/// that never came).
pub const TICKS_HEADER: &str =
    "tick,scheduled_ns,published_ns,deadline_ns,last_sent_ns,all_seen_ns,complete,late_sails";
/// Header of supervision.csv.
pub const SUPERVISION_HEADER: &str = "t_wall_s,process,event,detail";
/// Header of procs.csv (soak: each process sampled from /proc at each report).
pub const PROCS_HEADER: &str = "t_s,process,pid,rss_kb,minflt,majflt,voluntary_ctxt,nonvoluntary_ctxt,cpu_s";
/// soak.json: thresholds, measured values, per-process figures, verdict.
pub const SOAK_FILE: &str = "soak.json";
/// input.json: the scenario text as read and the overrides.
pub const INPUT_FILE: &str = "input.json";
/// summary.json.
pub const SUMMARY_FILE: &str = "summary.json";

/// A run-folder error: which file, and why.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {source}")]
pub struct FileError {
    /// The file (path) and what was done.
    pub what: String,
    /// The OS or format error.
    pub source: std::io::Error,
}

/// The error of `what` (made into a String only when there is an error:
/// flushing in a tick allocates nothing).
fn err<S: Into<String>>(what: S) -> impl FnOnce(std::io::Error) -> FileError {
    move |source| FileError { what: what.into(), source }
}

/// Create `dir/name` for buffered writing.
///
/// # Errors
/// When it cannot be created.
pub fn create(dir: &Path, name: &str) -> Result<BufWriter<File>, FileError> {
    let p = dir.join(name);
    Ok(BufWriter::new(File::create(&p).map_err(err(format!("cannot create {}", p.display())))?))
}

/// One trajectory row per sail: `t,i,r,v,f`.
///
/// # Errors
/// Write errors.
pub fn write_trajectory_rows(
    w: &mut impl Write,
    t_s: f64,
    states: &[SailState],
    ctrl: &[Vector3<f64>],
) -> std::io::Result<()> {
    for (i, (s, u)) in states.iter().zip(ctrl).enumerate() {
        writeln!(
            w,
            "{t_s},{i},{},{},{},{},{},{},{},{},{}",
            s.r_m.x, s.r_m.y, s.r_m.z, s.v_m_s.x, s.v_m_s.y, s.v_m_s.z, u.x, u.y, u.z
        )?;
    }
    Ok(())
}

/// A float, or nothing for None (a CSV field), written without allocating.
struct BlankF(Option<f64>);

impl fmt::Display for BlankF {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(x) => write!(f, "{x}"),
            None => Ok(()),
        }
    }
}

/// One controller_io.csv row per sail ([`CONTROLLER_IO_HEADER`]).
///
/// # Errors
/// Write errors.
pub fn write_controller_io_rows(w: &mut impl Write, t_s: f64, io: &[SailIo]) -> std::io::Result<()> {
    for (i, r) in io.iter().enumerate() {
        let (s, c) = (&r.sensed, r.commanded);
        writeln!(
            w,
            "{t_s},{i},{},{},{},{},{},{},{},{},{},{},{}",
            s.r_m.x,
            s.r_m.y,
            s.r_m.z,
            s.v_m_s.x,
            s.v_m_s.y,
            s.v_m_s.z,
            BlankF(c.map(|u| u.x)),
            BlankF(c.map(|u| u.y)),
            BlankF(c.map(|u| u.z)),
            r.status.as_str(),
            u8::from(r.saturated)
        )?;
    }
    Ok(())
}

/// The header of stalls.csv.
pub const STALLS_HEADER: &str = "stall,tick,sail,published_ns,republished,received_ns,sent_ns,seen_ns,noticed_ns,sail_queued_ns,plant_queued_ns,steal_ns";

/// One row of stalls.csv: a sail's control that ended a lockstep stall
/// (a wait of more than a poll period without a control), with the
/// stamps that say where the time went (CLOCK_MONOTONIC, one clock for
/// every process): `received_ns − published_ns` is the state's way to the
/// sail (delivery, the sail's wake-up and scheduling), `sent_ns −
/// received_ns` the sail's compute, `seen_ns − sent_ns` the control's way
/// back (delivery, the plant's wake-up and scheduling).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StallRow {
    /// Which stall of the run (1, 2, …: `counts.stalls` when it ended).
    pub stall: u64,
    /// The tick.
    pub tick: u64,
    /// The sail whose control ended the stall.
    pub sail: usize,
    /// When the tick's state first went out.
    pub published_ns: u64,
    /// How often the state had been published again by then.
    pub republished: u64,
    /// When the sail received the state (its stamp).
    pub received_ns: u64,
    /// When the sail sent the control (its stamp).
    pub sent_ns: u64,
    /// When the plant drained it.
    pub seen_ns: u64,
    /// When the plant noticed the stall (a poll period without a control;
    /// None: it ended at the first wake-up after that).
    pub noticed_ns: Option<u64>,
    /// From `noticed_ns` to `seen_ns`: how long the sail's process was
    /// runnable but waiting for a CPU (/proc/PID/schedstat; None: not
    /// noticed, or not readable). Near the whole window: scheduling; near
    /// 0 with `seen − sent` or `received − published` of about one poll
    /// period: a wake-up that did not come.
    pub sail_queued_ns: Option<u64>,
    /// The same for the plant's tick thread.
    pub plant_queued_ns: Option<u64>,
    /// From `noticed_ns` to `seen_ns`: time the hypervisor took this
    /// machine's CPUs, summed over them (/proc/stat steal, 10 ms
    /// resolution): a wait for it is no run-queue wait in the guest.
    pub steal_ns: Option<u64>,
}

/// A number, or nothing for None (a CSV field), written without allocating.
struct Blank(Option<u64>);

impl fmt::Display for Blank {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(x) => write!(f, "{x}"),
            None => Ok(()),
        }
    }
}

/// stalls.csv of a lockstep run, a row per control that ended a stall
/// ([`StallRow`]); written on the tick thread, which only stalls rarely,
/// without allocating. A write error is kept and reported by `finish`.
#[derive(Debug)]
pub struct StallLog {
    w: BufWriter<File>,
    err: Option<std::io::Error>,
}

impl StallLog {
    /// Create `dir`/stalls.csv with its header.
    ///
    /// # Errors
    /// When it cannot be created or written.
    pub fn create(dir: &Path) -> Result<Self, FileError> {
        let mut w = create(dir, "stalls.csv")?;
        writeln!(w, "{STALLS_HEADER}").map_err(err("stalls.csv"))?;
        Ok(Self { w, err: None })
    }

    /// Append a row.
    pub fn row(&mut self, r: &StallRow) {
        let res = writeln!(
            self.w,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.stall,
            r.tick,
            r.sail,
            r.published_ns,
            r.republished,
            r.received_ns,
            r.sent_ns,
            r.seen_ns,
            Blank(r.noticed_ns),
            Blank(r.sail_queued_ns),
            Blank(r.plant_queued_ns),
            Blank(r.steal_ns)
        );
        if let Err(e) = res {
            self.err.get_or_insert(e);
        }
    }

    /// Flush what is buffered.
    ///
    /// # Errors
    /// The first write error.
    pub fn flush(&mut self) -> Result<(), FileError> {
        if let Some(source) = self.err.take() {
            return Err(FileError { what: "stalls.csv".into(), source });
        }
        self.w.flush().map_err(err("stalls.csv"))
    }

    /// Flush everything; the first write error, if any.
    ///
    /// # Errors
    /// The first write error.
    pub fn finish(&mut self) -> Result<(), FileError> {
        self.flush()
    }
}

/// trajectory.csv, controller_io.csv, events.csv and (for loop runs) faults.csv of a run,
/// streamed as the ticks go: a [`TickSink`]. A write error is kept (the
/// first of each file) and reported by [`RunFiles::finish`], so a tick
/// never stops half way.
#[derive(Debug)]
pub struct RunFiles {
    traj: BufWriter<File>,
    io: BufWriter<File>,
    events: BufWriter<File>,
    faults: Option<BufWriter<File>>,
    traj_err: Option<std::io::Error>,
    io_err: Option<std::io::Error>,
    event_err: Option<std::io::Error>,
    fault_err: Option<std::io::Error>,
}

impl RunFiles {
    /// Create the files in `dir` with their headers (faults.csv only with
    /// `faults`).
    ///
    /// # Errors
    /// When a file cannot be created or written.
    pub fn create(dir: &Path, faults: bool) -> Result<Self, FileError> {
        let mut traj = create(dir, "trajectory.csv")?;
        let mut io = create(dir, CONTROLLER_IO_FILE)?;
        let mut events = create(dir, "events.csv")?;
        writeln!(traj, "{TRAJECTORY_HEADER}").map_err(err("trajectory.csv"))?;
        writeln!(io, "{CONTROLLER_IO_HEADER}").map_err(err(CONTROLLER_IO_FILE))?;
        writeln!(events, "{EVENTS_HEADER}").map_err(err("events.csv"))?;
        let faults = if faults {
            let mut f = create(dir, "faults.csv")?;
            writeln!(f, "{FAULTS_HEADER}").map_err(err("faults.csv"))?;
            Some(f)
        } else {
            None
        };
        Ok(Self { traj, io, events, faults, traj_err: None, io_err: None, event_err: None, fault_err: None })
    }

    /// Flush what is buffered (once a report period), keeping the files open.
    ///
    /// # Errors
    /// The first write error of any file.
    pub fn flush(&mut self) -> Result<(), FileError> {
        self.take_error()?;
        self.traj.flush().map_err(err("trajectory.csv"))?;
        self.io.flush().map_err(err(CONTROLLER_IO_FILE))?;
        self.events.flush().map_err(err("events.csv"))?;
        if let Some(f) = &mut self.faults {
            f.flush().map_err(err("faults.csv"))?;
        }
        Ok(())
    }

    fn take_error(&mut self) -> Result<(), FileError> {
        for (e, what) in [
            (&mut self.traj_err, "trajectory.csv"),
            (&mut self.io_err, CONTROLLER_IO_FILE),
            (&mut self.fault_err, "faults.csv"),
            (&mut self.event_err, "events.csv"),
        ] {
            if let Some(source) = e.take() {
                return Err(FileError { what: what.into(), source });
            }
        }
        Ok(())
    }

    /// Flush everything; the first write error, if any.
    ///
    /// # Errors
    /// The first write error of any file.
    pub fn finish(&mut self) -> Result<(), FileError> {
        self.flush()
    }
}

impl TickSink for RunFiles {
    fn output(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
        if self.traj_err.is_none()
            && let Err(e) = write_trajectory_rows(&mut self.traj, t_s, states, ctrl)
        {
            self.traj_err = Some(e);
        }
    }

    fn io(&mut self, t_s: f64, io: &[SailIo]) {
        if self.io_err.is_none()
            && let Err(e) = write_controller_io_rows(&mut self.io, t_s, io)
        {
            self.io_err = Some(e);
        }
    }

    fn event(&mut self, e: &Event) {
        if let Err(x) = writeln!(self.events, "{},{},{},{},{}", e.t_s, e.kind.as_str(), e.i, e.j, e.distance_m) {
            self.event_err.get_or_insert(x);
        }
    }

    fn fault(&mut self, k: u64, sail: Option<usize>, kind: &'static str, value: f64) {
        let Some(w) = &mut self.faults else { return };
        let r = match sail {
            Some(i) => writeln!(w, "{k},{i},{kind},{value}"),
            None => writeln!(w, "{k},plant,{kind},{value}"),
        };
        if let Err(e) = r {
            self.fault_err.get_or_insert(e);
        }
    }
}

/// The cumulative counts behind a row of intervals.csv.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntervalCounts {
    /// Ticks so far.
    pub ticks: u64,
    /// Incomplete ticks so far.
    pub incomplete: u64,
    /// Missed timer periods so far.
    pub missed: u64,
    /// Late controls so far.
    pub late: u64,
}

impl IntervalCounts {
    /// From the loop's counts.
    #[must_use]
    pub fn of(c: &Counts) -> Self {
        Self { ticks: c.ticks, incomplete: c.incomplete, missed: c.missed, late: c.late_per_sail.iter().sum() }
    }
}

/// One row of intervals.csv: the interval ending `t_s` after the tick
/// loop started and lasting `interval_s`; counts at its end and at the
/// previous row's; the round trip's (p50, p99, max) in µs, None when no
/// tick of the interval had one.
///
/// # Errors
/// Write errors.
pub fn write_interval_row(
    w: &mut impl Write,
    t_s: f64,
    interval_s: f64,
    at: &IntervalCounts,
    prev: &IntervalCounts,
    rtt_us: Option<(f64, f64, f64)>,
) -> std::io::Result<()> {
    write!(
        w,
        "{t_s:.6},{interval_s:.6},{},{},{},{},{},",
        at.ticks,
        at.ticks - prev.ticks,
        at.incomplete - prev.incomplete,
        at.missed - prev.missed,
        at.late - prev.late
    )?;
    match rtt_us {
        None => writeln!(w, ",,")?,
        Some((p50, p99, max)) => writeln!(w, "{p50:.3},{p99:.3},{max:.3}")?,
    }
    w.flush()
}

/// One row of ticks.csv.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickRow {
    /// Tick k.
    pub tick: u64,
    /// When its slot began (realtime) [ns].
    pub scheduled_ns: Option<u64>,
    /// When its state went out [ns].
    pub published_ns: u64,
    /// When its controls were due (realtime) [ns].
    pub deadline_ns: Option<u64>,
    /// When the last expected control was sent (None: one never came;
    /// every sail silent: `published_ns`) [ns].
    pub last_sent_ns: Option<u64>,
    /// When the plant had seen every expected control (None: never) [ns].
    pub all_seen_ns: Option<u64>,
    /// Every expected control seen before the plant decided, and sent by
    /// the deadline.
    pub complete: bool,
    /// The sails whose control was late, a bit each.
    pub late_sails: u64,
}

/// Write the header of ticks.csv.
///
/// # Errors
/// Write errors.
pub fn write_tick_header(w: &mut impl Write) -> Result<(), FileError> {
    writeln!(w, "{TICKS_HEADER}").map_err(err("ticks.csv"))
}

/// One row of ticks.csv.
///
/// # Errors
/// Write errors.
pub fn write_tick_row(w: &mut impl Write, r: &TickRow) -> std::io::Result<()> {
    write!(
        w,
        "{},{},{},{},{},{},{},",
        r.tick,
        Blank(r.scheduled_ns),
        r.published_ns,
        Blank(r.deadline_ns),
        Blank(r.last_sent_ns),
        Blank(r.all_seen_ns),
        u8::from(r.complete),
    )?;
    let mut sep = "";
    for j in (0..64).filter(|j| r.late_sails & (1 << j) != 0) {
        write!(w, "{sep}{j}")?;
        sep = ";";
    }
    writeln!(w)
}

/// Facts about the host that shape the figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
        kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()).unwrap_or_default(),
        cpus: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
        sched_policy,
        // SAFETY: PR_GET_TIMERSLACK takes no pointer.
        timer_slack_ns: unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) } as u64,
    }
}

/// A value written typed and read back as JSON: the scenario in a
/// summary is written from the validated [`Scenario`] and, read back, kept
/// as the JSON it was (the validated type is only ever built by
/// validation).
#[derive(Debug, Clone)]
pub enum Echo<T> {
    /// As written.
    Typed(T),
    /// As read back.
    Read(serde_json::Value),
}

impl<T: Serialize> Serialize for Echo<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Typed(t) => t.serialize(s),
            Self::Read(v) => v.serialize(s),
        }
    }
}

impl<'de, T> Deserialize<'de> for Echo<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        serde_json::Value::deserialize(d).map(Self::Read)
    }
}

/// How a loop run ended (summary.json `ended_by`, docs/ICD.md "How a run
/// ends"). The plant writes every value but `sail_failed`, which the
/// orchestrator writes over `interrupted` when it stopped the plant
/// because a sail process failed for good.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndedBy {
    /// Every planned tick ran.
    Completed,
    /// SIGINT or SIGTERM before the last tick.
    Interrupted,
    /// A sail's state stopped being finite (`formation.not_finite` says
    /// which and when); the run ends as `sim` does (exit 1).
    NotFinite,
    /// A sail spoke another message version (plant exit 2).
    VersionMismatch,
    /// A sail process exited and was not restarted (`[supervision]`): the
    /// orchestrator stopped the plant.
    SailFailed,
    /// Lockstep: a sail sent no control within `loop.peer_timeout_s`
    /// (plant exit 4).
    Timeout,
    /// The sails did not connect within `loop.connect_timeout_s`; no tick
    /// ran (plant exit 4).
    ConnectFailed,
    /// An iceoryx2 or file error (plant exit 1).
    Error,
}

impl EndedBy {
    /// The name summary.json gives it.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Interrupted => "interrupted",
            Self::NotFinite => "not_finite",
            Self::VersionMismatch => "version_mismatch",
            Self::SailFailed => "sail_failed",
            Self::Timeout => "timeout",
            Self::ConnectFailed => "connect_failed",
            Self::Error => "error",
        }
    }

    /// How a plant that failed with `e` ended.
    #[must_use]
    pub fn of(e: &crate::node::LoopError) -> Self {
        use crate::node::LoopError as E;
        match e {
            E::Version(_) => Self::VersionMismatch,
            E::Timeout(_) => Self::Timeout,
            E::Protocol(_) | E::SlotHeld(_) | E::PlantGone(_) | E::InjectedCrash(_) | E::Ipc { .. } | E::Io { .. } => {
                Self::Error
            }
        }
    }
}

/// summary.json of a loop run (the plant's part; `sailtow run` and soak
/// add the orchestrator's keys, which [`read_summary`] keeps in `extra`).
#[derive(Debug, Clone, Serialize, Deserialize)]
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
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_s: f64,
    /// Ticks per wall second.
    #[serde(deserialize_with = "f64_or_nan")]
    pub achieved_rate_hz: f64,
    /// Ended by SIGINT/SIGTERM before the last tick.
    pub interrupted: bool,
    /// How the run ended.
    pub ended_by: EndedBy,
    /// What went wrong, in words (None: completed or interrupted).
    #[serde(default)]
    pub error: Option<String>,
    /// The counts.
    pub counts: Counts,
    /// What the injectors did (faults.csv by kind).
    pub injected: InjectedCounts,
    /// State published → every expected control seen, for every tick whose
    /// controls all came, late ones included (uncensored; `counts.censored`
    /// ticks had one that never came) [µs].
    pub round_trip: Percentiles,
    /// The same with HdrHistogram's coordinated-omission correction
    /// (expected interval: the period; lockstep: as measured) [µs].
    pub round_trip_co_corrected: Percentiles,
    /// The round trip of the complete ticks alone [µs].
    pub round_trip_complete: Percentiles,
    /// The same with the coordinated-omission correction [µs].
    pub round_trip_complete_co_corrected: Percentiles,
    /// Tick-log rows dropped because the writer was behind (0 without the log).
    #[serde(default)]
    pub tick_log_dropped: u64,
    /// State published → this sail's control in, per sail [µs].
    pub round_trip_per_sail: Vec<Percentiles>,
    /// Sail receive − plant publish (same monotonic clock) [µs].
    pub state_one_way: Percentiles,
    /// The sails' compute time [µs].
    pub sail_compute: Percentiles,
    /// Timer wake − scheduled tick (realtime) [µs].
    pub tick_lateness: Percentiles,
    /// Formation figures (as in `sim`).
    #[serde(deserialize_with = "formation_or_nan")]
    pub formation: FormationSummary,
    /// Trajectory hash (equals `sim` with control = "sampled" in lockstep).
    pub trajectory_hash: String,
    /// Host facts.
    pub host: HostFacts,
    /// The scenario.
    pub scenario: Echo<Scenario>,
    /// Keys the orchestrator added (restarts, supervision, baseline, …).
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// summary.json of `sim`.
#[derive(Debug, Serialize)]
pub struct SimReport<'a> {
    /// Scenario name.
    pub scenario_name: &'a str,
    /// Sails.
    pub sails: usize,
    /// Steps.
    pub steps: u64,
    /// Steps × sails.
    pub sail_steps: u64,
    /// Wall-clock time of the integration [s].
    pub wall_s: f64,
    /// Sail-steps per wall-clock second.
    pub sail_steps_per_s: f64,
    /// The avoidance gain b used (tight).
    pub tight_b: Option<f64>,
    /// Formation figures.
    #[serde(flatten)]
    pub formation: &'a FormationSummary,
    /// The validated scenario.
    pub scenario: &'a Scenario,
    /// With injection: the same run without it (what injection cost).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<serde_json::Value>,
}

/// A figure as JSON gives it back: serde_json writes a non-finite f64 as
/// `null`, and a summary read back has NaN there (the figure was not a
/// number), as the CLI printed it when it read summary.json untyped.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The formation figures read back, a `null` figure (a non-finite one, e.g.
/// the smallest pair distance of a run with no step) as NaN.
fn formation_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<FormationSummary, D::Error> {
    use serde::de::Error as _;
    const FIGURES: [&str; 6] = [
        "min_pair_distance_m",
        "min_pair_distance_t_s",
        "final_altitude_error_m",
        "final_radius_m",
        "max_target_error_m",
        "min_asteroid_distance_m",
    ];
    /// Per-sail figures: a `null` entry (a trajectory that is not finite) reads as NaN.
    const PER_SAIL: [&str; 3] = ["dv_ctrl_m_s", "propellant_kg", "final_radius_per_sail_m"];
    let mut v = serde_json::Value::deserialize(d)?;
    let mut nulls = Vec::new();
    let mut entry_nulls = Vec::new();
    if let serde_json::Value::Object(m) = &mut v {
        for k in FIGURES {
            if let Some(x) = m.get_mut(k).filter(|x| x.is_null()) {
                *x = serde_json::json!(0.0);
                nulls.push(k);
            }
        }
        for k in PER_SAIL {
            if let Some(serde_json::Value::Array(a)) = m.get_mut(k) {
                for (i, x) in a.iter_mut().enumerate().filter(|(_, x)| x.is_null()) {
                    *x = serde_json::json!(0.0);
                    entry_nulls.push((k, i));
                }
            }
        }
    }
    let mut f: FormationSummary = serde_json::from_value(v).map_err(D::Error::custom)?;
    for (k, i) in entry_nulls {
        let list = match k {
            "dv_ctrl_m_s" => &mut f.dv_ctrl_m_s,
            "propellant_kg" => &mut f.propellant_kg,
            _ => &mut f.final_radius_per_sail_m,
        };
        list[i] = f64::NAN;
    }
    for k in nulls {
        *match k {
            "min_pair_distance_m" => &mut f.min_pair_distance_m,
            "min_pair_distance_t_s" => &mut f.min_pair_distance_t_s,
            "final_altitude_error_m" => &mut f.final_altitude_error_m,
            "final_radius_m" => &mut f.final_radius_m,
            "max_target_error_m" => &mut f.max_target_error_m,
            _ => &mut f.min_asteroid_distance_m,
        } = f64::NAN;
    }
    Ok(f)
}

/// Write summary.json.
///
/// # Errors
/// When it cannot be written.
pub fn write_summary(dir: &Path, s: &impl Serialize) -> Result<PathBuf, FileError> {
    let p = dir.join(SUMMARY_FILE);
    let text = serde_json::to_string_pretty(s)
        .map_err(|e| FileError { what: format!("cannot write {}", p.display()), source: std::io::Error::other(e) })?
        + "\n";
    std::fs::write(&p, text).map_err(err(format!("cannot write {}", p.display())))?;
    Ok(p)
}

/// Read a loop run's summary.json, typed.
///
/// # Errors
/// A missing file, or one that is not a loop summary (named with the path).
pub fn read_summary(dir: &Path) -> Result<LoopSummary, FileError> {
    let p = dir.join(SUMMARY_FILE);
    let text = std::fs::read_to_string(&p).map_err(err(format!("cannot read {}", p.display())))?;
    serde_json::from_str(&text).map_err(|e| FileError {
        what: format!("{}: not a loop run's summary", p.display()),
        source: std::io::Error::other(e),
    })
}

/// input.json of a run folder: the scenario text as read and the
/// overrides, so `sailtow replay` rebuilds exactly this scenario.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct Input {
    /// The file's name (or the embedded default's).
    pub scenario_name: String,
    /// The scenario text as read.
    pub scenario_text: String,
    /// The `--set` overrides, in order.
    pub set: Vec<String>,
}

/// Write input.json.
///
/// # Errors
/// When it cannot be written.
pub fn write_input(dir: &Path, input: &Input) -> Result<(), FileError> {
    let p = dir.join(INPUT_FILE);
    let text = serde_json::to_string_pretty(input).unwrap_or_default() + "\n";
    std::fs::write(&p, text).map_err(err(format!("cannot write {}", p.display())))
}

/// Read input.json.
///
/// # Errors
/// A missing or malformed file (named with its path).
pub fn read_input(dir: &Path) -> Result<Input, FileError> {
    let p = dir.join(INPUT_FILE);
    let text = std::fs::read_to_string(&p)
        .map_err(err(format!("cannot read {} (is it a run folder of sailtow run?)", p.display())))?;
    serde_json::from_str(&text).map_err(|e| FileError {
        what: format!("{}: not a run's input.json", p.display()),
        source: std::io::Error::other(e),
    })
}

/// The (tick, sail) pairs of the `late` rows of a faults.csv, sorted.
///
/// # Errors
/// An unreadable file or a malformed row, named with its line.
pub fn read_late_rows(path: &Path) -> Result<Vec<(u64, usize)>, FileError> {
    let bad = |msg: String| FileError { what: path.display().to_string(), source: std::io::Error::other(msg) };
    let text = std::fs::read_to_string(path).map_err(err(format!("cannot read {}", path.display())))?;
    let mut lines = text.lines();
    if lines.next() != Some(FAULTS_HEADER) {
        return Err(bad(format!("not a faults.csv (the first line must be {FAULTS_HEADER})")));
    }
    let mut out = Vec::new();
    for (no, l) in lines.enumerate() {
        let c: Vec<&str> = l.split(',').collect();
        if c.len() != 4 {
            return Err(bad(format!("line {}: {l:?} is not tick,sail,kind,value", no + 2)));
        }
        if c[2] == "late" {
            let (Ok(k), Ok(i)) = (c[0].parse(), c[1].parse()) else {
                return Err(bad(format!("line {}: {l:?}: tick and sail must be integers", no + 2)));
            };
            out.push((k, i));
        }
    }
    out.sort_unstable();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_row_leaves_never_empty_and_lists_the_late_sails() {
        let mut row = TickRow {
            tick: 7,
            scheduled_ns: Some(100),
            published_ns: 120,
            deadline_ns: Some(600),
            last_sent_ns: Some(550),
            all_seen_ns: Some(580),
            complete: true,
            late_sails: 0,
        };
        let text = |r: &TickRow| {
            let mut w = Vec::new();
            write_tick_row(&mut w, r).unwrap();
            String::from_utf8(w).unwrap()
        };
        assert_eq!(text(&row), "7,100,120,600,550,580,1,\n");
        row = TickRow {
            scheduled_ns: None,
            deadline_ns: None,
            last_sent_ns: None,
            all_seen_ns: None,
            complete: false,
            late_sails: (1 << 0) | (1 << 3) | (1 << 63),
            ..row
        };
        assert_eq!(text(&row), "7,,120,,,,0,0;3;63\n");
        // The header names the same eight fields.
        assert_eq!(TICKS_HEADER.split(',').count(), 8);
    }

    #[test]
    fn ended_by_is_written_under_the_name_it_prints_and_each_plant_error_has_one() {
        use crate::node::LoopError as E;
        for e in [
            EndedBy::Completed,
            EndedBy::Interrupted,
            EndedBy::NotFinite,
            EndedBy::VersionMismatch,
            EndedBy::SailFailed,
            EndedBy::Timeout,
            EndedBy::ConnectFailed,
            EndedBy::Error,
        ] {
            assert_eq!(serde_json::to_value(e).unwrap(), serde_json::json!(e.as_str()));
            assert_eq!(serde_json::from_value::<EndedBy>(serde_json::json!(e.as_str())).unwrap(), e);
        }
        assert_eq!(EndedBy::of(&E::Version("v2".into())), EndedBy::VersionMismatch);
        assert_eq!(EndedBy::of(&E::Timeout("t".into())), EndedBy::Timeout);
        assert_eq!(EndedBy::of(&E::Ipc { what: "w".into(), detail: "d".into() }), EndedBy::Error);
    }

    #[test]
    fn late_rows_are_read_sorted_and_a_bad_file_is_named_with_its_line() {
        let d = std::env::temp_dir().join(format!("sailtow-runfolder-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("faults.csv");
        std::fs::write(&p, format!("{FAULTS_HEADER}\n3,1,late,0\n2,plant,clock_jitter,1.5\n1,0,late,0\n")).unwrap();
        assert_eq!(read_late_rows(&p).unwrap(), vec![(1, 0), (3, 1)]);
        std::fs::write(&p, format!("{FAULTS_HEADER}\nx,1,late,0\n")).unwrap();
        let e = read_late_rows(&p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("must be integers"), "{e}");
        std::fs::write(&p, "tick,kind\n").unwrap();
        assert!(read_late_rows(&p).unwrap_err().to_string().contains("not a faults.csv"));
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn an_interval_row_without_round_trips_leaves_its_percentiles_empty() {
        let mut out = Vec::new();
        let at = IntervalCounts { ticks: 10, incomplete: 3, missed: 1, late: 4 };
        let prev = IntervalCounts { ticks: 4, incomplete: 1, missed: 0, late: 1 };
        write_interval_row(&mut out, 2.0, 1.0, &at, &prev, None).unwrap();
        write_interval_row(&mut out, 3.0, 1.0, &at, &prev, Some((1.0, 2.5, 3.25))).unwrap();
        assert_eq!(
            String::from_utf8(out).unwrap(),
            "2.000000,1.000000,10,6,2,1,3,,,\n3.000000,1.000000,10,6,2,1,3,1.000,2.500,3.250\n"
        );
    }
}
