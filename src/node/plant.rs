//! The plant: publishes each tick's state, collects the controls, runs
//! [`Tick`]'s rules, measures the loop and writes the run folder. The loop
//! ([`run_loop`]) is written once, generic over the transport
//! ([`PlantPort`]) and the pacing ([`Pacing`]); [`run_plant`] runs it over
//! iceoryx2 as the `sailtow-plant` process.
//!
//! Where a tick is decided late: a control is accepted when it is drained
//! before the collection ends ([`Inbox::drain`]); the collection ends when
//! every control is in or the pacing says the deadline passed
//! ([`Pacing::wait`]); what is missing then is late ([`Tick::settle`]).

use super::ipc::IpcPlantPort;
use super::pacing::{Lockstep, Next, Pacing, Realtime, TickStart};
use super::report::{Meas, Reporter};
use super::timing::{Arrival, Flights};
use super::transport::PlantPort;
use super::{LoopError, catch_termination, termination_requested};
use crate::clock::Clock;
use crate::measure::hgrm;
use crate::msg::{FLAG_FINAL, FLAG_STOP, MAX_SAILS, PlantState, SailControl, WIRE_VERSION};
use crate::runfolder::{Echo, EndedBy, LoopSummary, RunFiles, host_facts, write_summary};
use crate::scenario::{LoopMode, LoopSection, Scenario};
use crate::sim::Setup;
use crate::tick::{Counts, Tick};
use nalgebra::Vector3;
use std::path::PathBuf;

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
    /// `sailtow replay`: the (tick, sail) pairs whose control was late in
    /// the recorded run, sorted; the plant treats them as not sent.
    pub replay_late: Option<Vec<(u64, usize)>>,
    /// Write ticks.csv, one row per tick (`run.tick_log`).
    pub tick_log: bool,
    /// Flush the run-folder files at least this often [s] (`--live`: the
    /// live view reads them as they grow); None: when a buffer fills and
    /// every report period.
    pub flush_every_s: Option<f64>,
}

impl PlantOptions {
    /// Run `run_id` of scenario `s` into `out_dir`: the scenario's loop and
    /// `run.tick_log`, a report a second, no status line, no replay.
    #[must_use]
    pub fn new(run_id: impl Into<String>, out_dir: impl Into<PathBuf>, s: &Scenario) -> Self {
        Self {
            run_id: run_id.into(),
            out_dir: out_dir.into(),
            loop_cfg: s.run_loop.clone(),
            scenario: s.clone(),
            status_line: false,
            report_every_s: 1.0,
            trivial: false,
            replay_late: None,
            tick_log: s.run.tick_log,
            flush_every_s: None,
        }
    }
}

/// What a test may watch of a loop (the allocation test counts between
/// two ticks). Production passes [`NoHooks`].
pub trait LoopHooks {
    /// At the start of the plant's tick k, or after a sail answered tick k.
    fn tick(&mut self, _k: u64) {}
}

/// No hooks.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoHooks;
impl LoopHooks for NoHooks {}

/// A function of the tick as hooks.
impl<F: FnMut(u64)> LoopHooks for F {
    fn tick(&mut self, k: u64) {
        self(k);
    }
}

/// Run the plant process over iceoryx2 to the end (or until SIGINT/SIGTERM)
/// and write the run folder. Returns the summary it wrote.
///
/// # Errors
/// Sails that do not connect, a protocol mismatch, iceoryx2 or file errors.
pub fn run_plant(o: &PlantOptions) -> Result<LoopSummary, LoopError> {
    run_plant_with(o, &mut NoHooks)
}

/// [`run_plant`] with hooks.
///
/// # Errors
/// As [`run_plant`].
pub fn run_plant_with(o: &PlantOptions, hooks: &mut impl LoopHooks) -> Result<LoopSummary, LoopError> {
    catch_termination();
    let setup = Setup::from_scenario(&o.scenario);
    let lc = &o.loop_cfg;
    let mut port = IpcPlantPort::create(&o.run_id, setup.initial.len())?;
    if o.scenario.faults.lost_state_notify {
        port.lose_state_notifications();
    }
    let connected = port.wait_connected(&o.run_id, lc.connect_timeout_s);
    Ok(run_paced_after(&mut port, &setup, o, hooks, connected)?.0)
}

/// [`run_loop`] with the pacing of `o.loop_cfg.mode`.
///
/// # Errors
/// As [`run_loop`].
pub fn run_paced<P: PlantPort>(
    port: &mut P,
    setup: &Setup,
    o: &PlantOptions,
    hooks: &mut impl LoopHooks,
) -> Result<(LoopSummary, Meas), LoopError>
where
    P::Clock: Clone,
{
    run_paced_after(port, setup, o, hooks, Ok(()))
}

/// [`run_loop_after`] with the pacing of `o.loop_cfg.mode`.
///
/// # Errors
/// As [`run_loop_after`].
pub fn run_paced_after<P: PlantPort>(
    port: &mut P,
    setup: &Setup,
    o: &PlantOptions,
    hooks: &mut impl LoopHooks,
    connected: Result<(), LoopError>,
) -> Result<(LoopSummary, Meas), LoopError>
where
    P::Clock: Clone,
{
    let lc = &o.loop_cfg;
    match lc.mode {
        LoopMode::Lockstep => run_loop_after(port, |_| Lockstep::new(lc.peer_timeout_s), setup, o, hooks, connected),
        LoopMode::Realtime => {
            let period_ns = (1e9 / lc.rate_hz).round() as u64;
            // The first tick 2 ms after the loop is ready.
            let pace = |now_ns: u64| Realtime::new(now_ns + 2_000_000, period_ns, lc.deadline_fraction);
            run_loop_after(port, pace, setup, o, hooks, connected)
        }
    }
}

/// What the plant knows of one accepted control (for stalls.csv).
#[derive(Debug, Clone, Copy, Default)]
struct Answer {
    recv_ns: u64,
    send_ns: u64,
    seen_ns: u64,
}

/// The controls of the tick being collected.
struct Inbox {
    got: Vec<bool>,
    ctrl: Vec<Vector3<f64>>,
    /// Per sail, of the control accepted for this tick: its receive and
    /// send stamps, and when the plant saw it [ns].
    answer: Vec<Answer>,
    arrived: Vec<Option<Vector3<f64>>>,
    late: Vec<bool>,
    max_u: f64,
}

impl Inbox {
    /// Take every control waiting; `k` is the tick being collected (or,
    /// between ticks, the next one). A control is accepted once, from a
    /// sail that was due to send, seen before the tick is decided and sent
    /// by its deadline ([`Flights::arrival`]). Returns how many were
    /// accepted.
    fn drain<P: PlantPort>(
        &mut self,
        port: &mut P,
        k: u64,
        flights: &mut Flights,
        counts: &mut Counts,
        meas: &mut Meas,
    ) -> Result<usize, LoopError>
    where
        P::Clock: Clone,
    {
        let clock = port.clock().clone();
        let mut accepted = 0;
        port.drain(|i, c: &SailControl| {
            let now = clock.now_ns();
            if c.version != WIRE_VERSION {
                return Err(LoopError::Version(format!(
                    "sail {i} speaks message version {}, the plant speaks version {WIRE_VERSION}: refusing",
                    c.version
                )));
            }
            let u = Vector3::from(c.accel_m_s2);
            if c.sail as usize != i {
                counts.wrong_sail += 1;
            } else if !(u.iter().all(|x| x.is_finite()) && u.norm() <= self.max_u) {
                counts.rejected += 1;
            } else if c.tick > k {
                counts.wrong_tick += 1;
            } else {
                match flights.arrival(c, i, now, meas) {
                    Arrival::OnTime => {
                        self.got[i] = true;
                        self.ctrl[i] = u;
                        self.answer[i] = Answer { recv_ns: c.t_recv_ns, send_ns: c.t_send_ns, seen_ns: now };
                        accepted += 1;
                    }
                    Arrival::Stale => {
                        counts.stale_per_sail[i] += 1;
                        counts.stale += 1;
                    }
                    Arrival::Duplicate => counts.duplicate += 1,
                    Arrival::InjectedSilent => counts.injected_but_answered += 1,
                    Arrival::ReplayForced => counts.replay_discarded += 1,
                    Arrival::Untracked => counts.stale_untracked += 1,
                }
            }
            Ok(())
        })?;
        Ok(accepted)
    }

    /// The controls for the final state (tick `k`, nothing applied): the
    /// first of each sail.
    fn drain_final<P: PlantPort>(&mut self, port: &mut P, k: u64) -> Result<(), LoopError> {
        port.drain(|i, c: &SailControl| {
            let u = Vector3::from(c.accel_m_s2);
            let good = c.version == WIRE_VERSION && c.sail as usize == i && c.tick == k;
            if good && !self.got[i] && u.iter().all(|x| x.is_finite()) && u.norm() <= self.max_u {
                self.got[i] = true;
                self.ctrl[i] = u;
            }
            Ok(())
        })
    }

    fn all(&self) -> bool {
        self.got.iter().all(|g| *g)
    }

    /// What came in time (None: late or silent), and who was late.
    fn arrived(&mut self) -> &[Option<Vector3<f64>>] {
        for (((a, l), g), u) in self.arrived.iter_mut().zip(&mut self.late).zip(&self.got).zip(&self.ctrl) {
            *a = g.then_some(*u);
            *l = !g;
        }
        &self.arrived
    }
}

/// The state message of tick k (time stamp and sequence set by the caller).
fn state_msg(m: &mut PlantState, k: u64, t_sim_s: f64, states: &[crate::model::SailState], flags: u32) {
    m.flags = flags;
    m.tick = k;
    m.t_sim_s = t_sim_s;
    m.n_sails = states.len().min(MAX_SAILS) as u32;
    for (i, st) in states.iter().enumerate().take(MAX_SAILS) {
        m.pos_m[i] = st.r_m.into();
        m.vel_m_s[i] = st.v_m_s.into();
    }
}

/// Publish `m` now with the next sequence number; returns the time stamp.
fn send<P: PlantPort>(port: &mut P, m: &mut PlantState, seq: &mut u64) -> Result<u64, LoopError> {
    m.seq = *seq;
    *seq += 1;
    m.t_pub_ns = port.clock().now_ns();
    port.publish(m)?;
    Ok(m.t_pub_ns)
}

/// Lockstep stalls as they happen (stalls.csv): when a wait has gone a
/// poll period without a control, how long each process has queued for a
/// CPU so far is read; when a control ends the stall, again, and a row per
/// sail that ended it says where the time went.
struct StallTrace {
    log: crate::runfolder::StallLog,
    /// Who had answered before the current drain.
    got_before: Vec<bool>,
    published_ns: u64,
    /// The seq the tick's state first went out with.
    seq0: u64,
    last_progress_ns: u64,
    /// When the stall was noticed (0: none open).
    noticed_ns: u64,
    /// Run-queue delays [ns] when it was noticed and when it ended: one
    /// per sail, then the plant's, then the machine's steal time.
    at_notice: Vec<Option<u64>>,
    at_end: Vec<Option<u64>>,
}

impl StallTrace {
    fn new(dir: &std::path::Path, n: usize) -> Result<Self, LoopError> {
        Ok(Self {
            log: crate::runfolder::StallLog::create(dir)?,
            got_before: vec![false; n],
            published_ns: 0,
            seq0: 0,
            last_progress_ns: 0,
            noticed_ns: 0,
            at_notice: vec![None; n + 2],
            at_end: vec![None; n + 2],
        })
    }

    fn published(&mut self, t_pub_ns: u64, seq: u64) {
        (self.published_ns, self.seq0, self.last_progress_ns, self.noticed_ns) = (t_pub_ns, seq, t_pub_ns, 0);
    }

    fn before_drain(&mut self, got: &[bool]) {
        self.got_before.copy_from_slice(got);
    }

    /// After a drain at `now_ns` of tick `k` (the state's last seq `seq`):
    /// notice a stall, or write the rows of the one that ended (`ended`:
    /// its number).
    fn after_drain<P: PlantPort>(
        &mut self,
        port: &mut P,
        (k, seq): (u64, u64),
        now_ns: u64,
        progressed: bool,
        ended: Option<u64>,
        inbox: &Inbox,
    ) {
        if !progressed {
            if self.noticed_ns == 0 && now_ns - self.last_progress_ns > super::pacing::STALL_NS {
                self.noticed_ns = now_ns;
                port.run_delays_ns(&mut self.at_notice);
            }
            return;
        }
        if let Some(stall) = ended {
            let n = self.got_before.len();
            let noticed = self.noticed_ns != 0;
            if noticed {
                port.run_delays_ns(&mut self.at_end);
            }
            let queued = |j: usize| match (noticed, self.at_notice[j], self.at_end[j]) {
                (true, Some(a), Some(b)) if b >= a => Some(b - a),
                _ => None,
            };
            for i in (0..n).filter(|i| inbox.got[*i] && !self.got_before[*i]) {
                let a = inbox.answer[i];
                self.log.row(&crate::runfolder::StallRow {
                    stall,
                    tick: k,
                    sail: i,
                    published_ns: self.published_ns,
                    republished: seq - self.seq0,
                    received_ns: a.recv_ns,
                    sent_ns: a.send_ns,
                    seen_ns: a.seen_ns,
                    noticed_ns: noticed.then_some(self.noticed_ns),
                    sail_queued_ns: queued(i),
                    plant_queued_ns: queued(n),
                    steal_ns: queued(n + 1),
                });
            }
        }
        self.last_progress_ns = now_ns;
        self.noticed_ns = 0;
    }
}

/// The plant's state over a run: the tick's rules, the counts, the
/// controls being collected, the histograms, the files and the message.
struct PlantRun {
    tick: Tick,
    flights: Flights,
    counts: Counts,
    inbox: Inbox,
    meas: Meas,
    files: RunFiles,
    msg: PlantState,
    seq: u64,
    tick_log_dropped: u64,
    /// Lockstep: stalls.csv, who ended each stall and where its time went.
    stalls: Option<StallTrace>,
}

impl PlantRun {
    /// Step 1: wait for the tick (controls arriving meanwhile are stale); the
    /// lateness of the wake and the injected clock jitter. None: stopped.
    fn start<P: PlantPort, Pc: Pacing>(&mut self, port: &mut P, pacing: &mut Pc) -> Result<Option<TickStart>, LoopError>
    where
        P::Clock: Clone,
    {
        let k = self.tick.k();
        let (inbox, flights, meas) = (&mut self.inbox, &mut self.flights, &mut self.meas);
        let mut stale = |p: &mut P, c: &mut Counts| inbox.drain(p, k, flights, c, meas).map(|_| ());
        let Some(start) = pacing.start(port, &mut self.counts, &mut stale, &termination_requested)? else {
            return Ok(None);
        };
        if let Some(period_ns) = pacing.period_ns() {
            self.meas.lateness.record_correct(start.woke_ns.saturating_sub(start.scheduled_ns), period_ns);
            // The injected plant clock jitter: publish this much later.
            let jitter_ns = self.tick.clock_jitter_ns(&mut self.files);
            if jitter_ns > 0 {
                port.clock().sleep_ns(jitter_ns);
            }
        }
        Ok(Some(start))
    }

    /// Step 2: who is silent; publish the (sensed) state of the tick. Returns
    /// when it went out.
    fn publish<P: PlantPort>(&mut self, port: &mut P, start: &TickStart) -> Result<u64, LoopError> {
        let (k, t) = (self.tick.k(), self.tick.t_s());
        state_msg(&mut self.msg, k, t, self.tick.begin(&mut self.counts, &mut self.files), 0);
        self.msg.deadline_ns = start.deadline_ns;
        self.inbox.got.copy_from_slice(self.tick.silent());
        let t_pub_ns = send(port, &mut self.msg, &mut self.seq)?;
        if let Some(st) = &mut self.stalls {
            st.published(t_pub_ns, self.msg.seq);
        }
        let who = (self.tick.silent(), self.tick.forced());
        self.flights.open(k, (start.scheduled_ns, t_pub_ns, start.deadline_ns), who, &mut self.counts);
        Ok(t_pub_ns)
    }

    /// Step 3: collect the controls until all are in or the pacing ends the
    /// wait. Returns true when SIGINT/SIGTERM came.
    ///
    /// # Errors
    /// In lockstep, a sail silent for `peer_timeout_s`; transport errors.
    fn collect<P: PlantPort, Pc: Pacing>(
        &mut self,
        port: &mut P,
        pacing: &mut Pc,
        t_pub_ns: u64,
        peer_timeout_s: f64,
    ) -> Result<bool, LoopError>
    where
        P::Clock: Clone,
    {
        let k = self.tick.k();
        pacing.published(t_pub_ns);
        // One drain per wake-up: each one reads every control subscriber.
        // None before the first wait: no control for this tick can be in
        // before its state went out, and one that came meanwhile left a
        // wake-up that ends the first wait at once.
        loop {
            if self.inbox.all() || pacing.wait(port)? == Next::Deadline {
                return Ok(false);
            }
            if termination_requested() {
                return Ok(true);
            }
            if let Some(st) = &mut self.stalls {
                st.before_drain(&self.inbox.got);
            }
            let progressed = self.inbox.drain(port, k, &mut self.flights, &mut self.counts, &mut self.meas)? > 0;
            if progressed && port.last_wait_timed_out() {
                self.counts.lost_wakeups += 1;
            }
            let stalls = self.counts.stalls;
            let now_ns = port.clock().now_ns();
            let next = pacing.after_wait(now_ns, progressed, &mut self.counts);
            if let Some(st) = &mut self.stalls {
                let ended = (self.counts.stalls > stalls).then_some(self.counts.stalls);
                st.after_drain(&mut *port, (k, self.seq - 1), now_ns, progressed, ended, &self.inbox);
            }
            match next {
                Next::Republish => {
                    self.msg.deadline_ns = 0;
                    let _ = send(port, &mut self.msg, &mut self.seq)?;
                }
                Next::PeerTimeout => {
                    let missing: Vec<usize> = (0..self.inbox.got.len()).filter(|i| !self.inbox.got[*i]).collect();
                    let _ = self.files.flush();
                    let rejected = match self.counts.rejected {
                        0 => String::new(),
                        r => format!(" ({r} rejected so far: NaN, infinite or above loop.max_control_m_s2)"),
                    };
                    return Err(LoopError::Timeout(format!(
                        "lockstep: sails {missing:?} sent no control for tick {k} within {peer_timeout_s} s{rejected}"
                    )));
                }
                Next::Wait | Next::Deadline => {}
            }
        }
    }

    /// Steps 4 and 5: the on-late policy and the actuator, the tick
    /// decided (its round trip recorded once all its controls are in);
    /// step (or, for the IPC floor, only count the tick). The tick is
    /// scored and recorded later ([`Tick::score_pending`]): in lockstep
    /// once the next state is out, in realtime in the wait for the next
    /// slot; off the round trip's path either way.
    fn settle(&mut self, trivial: bool) {
        let k = self.tick.k();
        let complete = self.tick.settle(self.inbox.arrived(), &mut self.counts, &mut self.files);
        self.flights.decide(k, complete, &self.inbox.late, &mut self.meas);
        if trivial {
            self.tick.skip(&mut self.counts);
        } else {
            self.tick.step(&mut self.counts);
        }
    }

    /// Score the tick [`Self::settle`] stepped, and put the histogram
    /// values held so far into their intervals where half a list is taken;
    /// the next step's environment computed ahead of it (none for the IPC
    /// floor, which does not step).
    fn score(&mut self, trivial: bool) {
        self.tick.score_pending(&mut self.files);
        self.meas.flush_half_full();
        if !trivial {
            self.tick.prefetch();
        }
    }

    /// The final row (after a completed run, the controls at the final
    /// state, not applied; the last accepted command of a sail that did not
    /// answer), then stop the sails (STOP goes out in every case).
    fn finish<P: PlantPort>(&mut self, port: &mut P, interrupted: bool, peer_timeout_s: f64) -> Result<(), LoopError>
    where
        P::Clock: Clone,
    {
        let mut commands = self.tick.applied().to_vec();
        let mut answered = vec![false; commands.len()];
        let mut asked = Ok(());
        if !interrupted {
            asked = finish_controls(port, self, peer_timeout_s);
            answered.copy_from_slice(&self.inbox.got);
            for (i, c) in commands.iter_mut().enumerate() {
                *c = if self.inbox.got[i] { self.inbox.ctrl[i] } else { self.tick.last_command(i) };
            }
        }
        self.tick.final_row(&commands, &answered, true, &mut self.files);
        // STOP goes out whatever happened before.
        let (k, t) = (self.tick.k(), self.tick.t_s());
        state_msg(&mut self.msg, k, t, self.tick.plant.states(), FLAG_STOP);
        let _ = send(port, &mut self.msg, &mut self.seq);
        asked
    }

    /// summary.json and the .hgrm files.
    fn summary(
        self,
        o: &PlantOptions,
        ticks_planned: u64,
        wall_s: f64,
        ended_by: EndedBy,
        error: Option<String>,
    ) -> Result<(LoopSummary, Meas), LoopError> {
        let (mut meas, counts, lc) = (self.meas, self.counts, &o.loop_cfg);
        let formation = self.tick.summary();
        let error = error.or_else(|| formation.not_finite_error());
        let summary = LoopSummary {
            run_id: o.run_id.clone(),
            mode: lc.mode,
            rate_hz: lc.rate_hz,
            ticks_planned,
            wall_s,
            achieved_rate_hz: counts.ticks as f64 / wall_s.max(1e-9),
            interrupted: ended_by == EndedBy::Interrupted,
            ended_by,
            error,
            trajectory_hash: formation.trajectory_hash.clone(),
            round_trip: Meas::percentiles(&meas.round_trip),
            round_trip_co_corrected: Meas::percentiles(&meas.round_trip_co),
            round_trip_complete: Meas::percentiles(&meas.round_trip_complete),
            round_trip_complete_co_corrected: Meas::percentiles(&meas.round_trip_complete_co),
            tick_log_dropped: self.tick_log_dropped,
            round_trip_per_sail: meas.per_sail.iter().map(Meas::percentiles).collect(),
            state_one_way: Meas::percentiles(&meas.one_way),
            sail_compute: Meas::percentiles(&meas.compute),
            tick_lateness: Meas::percentiles(&meas.lateness),
            counts,
            injected: self.tick.injected.clone(),
            formation,
            host: host_facts(),
            scenario: Echo::Typed(o.scenario.clone()),
            extra: serde_json::Map::new(),
        };
        for r in meas.all() {
            let p = o.out_dir.join(format!("{}.hgrm", r.tag));
            std::fs::write(&p, hgrm(&r.total))
                .map_err(|source| LoopError::Io { what: format!("cannot write {}", p.display()), source })?;
        }
        write_summary(&o.out_dir, &summary)?;
        Ok((summary, meas))
    }
}

/// The loop: tick after tick as `make_pacing` (given the clock's now when
/// the loop is ready) paces them, over `port`, writing `o.out_dir`.
/// Returns the summary it wrote and the whole run's histograms.
///
/// # Errors
/// A protocol mismatch, a silent sail in lockstep, transport or file errors
/// (the run folder is written all the same: [`run_loop_after`]).
pub fn run_loop<P: PlantPort, Pc: Pacing>(
    port: &mut P,
    make_pacing: impl FnOnce(u64) -> Pc,
    setup: &Setup,
    o: &PlantOptions,
    hooks: &mut impl LoopHooks,
) -> Result<(LoopSummary, Meas), LoopError>
where
    P::Clock: Clone,
{
    run_loop_after(port, make_pacing, setup, o, hooks, Ok(()))
}

/// [`run_loop`] once the wait for the sails ended as `connected`. Every
/// end, a failure too, sends STOP and writes the whole run folder with
/// summary.json's `ended_by` ([`EndedBy`]) and `error`; then the first
/// error is returned. When `connected` failed no tick runs: the sails that
/// did connect are stopped, and the run says `connect_failed`.
///
/// # Errors
/// `connected`'s error; as [`run_loop`].
pub fn run_loop_after<P: PlantPort, Pc: Pacing>(
    port: &mut P,
    make_pacing: impl FnOnce(u64) -> Pc,
    setup: &Setup,
    o: &PlantOptions,
    hooks: &mut impl LoopHooks,
    connected: Result<(), LoopError>,
) -> Result<(LoopSummary, Meas), LoopError>
where
    P::Clock: Clone,
{
    let clock = port.clock().clone();
    let n = setup.initial.len();
    let lc = &o.loop_cfg;
    // The run's length is the scenario's (`Scenario::run_ticks`, as in `sim`).
    let ticks_planned = setup.n_steps;
    let writer = match lc.mode {
        LoopMode::Lockstep => crate::rt::WriterClass::TimeShared,
        LoopMode::Realtime => crate::rt::WriterClass::Background,
    };
    let mut run = PlantRun {
        tick: Tick::new(setup, o.replay_late.clone().unwrap_or_default()),
        counts: Counts::new(n),
        inbox: Inbox {
            got: vec![false; n],
            ctrl: vec![Vector3::zeros(); n],
            answer: vec![Answer::default(); n],
            arrived: vec![None; n],
            late: vec![false; n],
            max_u: lc.max_control_m_s2,
        },
        stalls: match lc.mode {
            LoopMode::Lockstep => Some(StallTrace::new(&o.out_dir, n)?),
            LoopMode::Realtime => None,
        },
        flights: Flights::new(o.tick_log.then_some(o.out_dir.as_path()), writer)?,
        meas: Meas::new(n),
        files: RunFiles::create(&o.out_dir, true)?,
        msg: PlantState::empty(),
        seq: 0,
        tick_log_dropped: 0,
    };
    // SAFETY: isatty only inspects the descriptor.
    let status = (o.status_line && unsafe { libc::isatty(2) } == 1).then_some(ticks_planned);
    let mut reporter = Reporter::start(
        &o.out_dir,
        &o.run_id,
        &mut run.meas,
        o.report_every_s,
        status,
        (clock.wall_now(), clock.now_ns()),
        writer,
    )?;
    let mut pacing = make_pacing(clock.now_ns());
    run.flights.set_period(pacing.period_ns());
    let ended = match connected {
        Err(e) => Err((EndedBy::ConnectFailed, e)),
        Ok(()) => {
            run.ticks(port, &mut pacing, &mut reporter, ticks_planned, o, hooks).map_err(|e| (EndedBy::of(&e), e))
        }
    };
    // However the ticks ended, the last one stepped is scored and written.
    run.tick.score_pending(&mut run.files);
    let wall_s = (clock.now_ns() - reporter.loop_start_ns()) as f64 / 1e9;
    let (ended_by, failure) = match ended {
        Ok(by) => (by, None),
        Err((by, e)) => (by, Some(e)),
    };
    // Each step runs whatever failed before it; the first error is kept.
    let mut first: Result<(), LoopError> = Ok(());
    let mut keep = |r: Result<(), LoopError>| {
        if first.is_ok() {
            first = r;
        }
    };
    keep(run.finish(port, ended_by != EndedBy::Completed, lc.peer_timeout_s));
    keep(run.flights.finish(&mut run.counts).map(|dropped| run.tick_log_dropped = dropped).map_err(Into::into));
    keep(reporter.finish(clock.now_ns(), &mut run.meas, &run.counts).map_err(Into::into));
    keep(run.files.finish().map_err(Into::into));
    if let Some(st) = &mut run.stalls {
        keep(st.log.finish().map_err(Into::into));
    }
    let error = failure.as_ref().map(ToString::to_string);
    let summary = run.summary(o, ticks_planned, wall_s, ended_by, error);
    match failure {
        Some(e) => Err(e),
        None => first.and(summary),
    }
}

impl PlantRun {
    /// The ticks until the last planned one (completed), SIGINT/SIGTERM
    /// (interrupted) or a state that is not finite (not_finite).
    ///
    /// # Errors
    /// What a tick's steps return.
    fn ticks<P: PlantPort, Pc: Pacing>(
        &mut self,
        port: &mut P,
        pacing: &mut Pc,
        reporter: &mut Reporter,
        ticks_planned: u64,
        o: &PlantOptions,
        hooks: &mut impl LoopHooks,
    ) -> Result<EndedBy, LoopError>
    where
        P::Clock: Clone,
    {
        let clock = port.clock().clone();
        let realtime = pacing.period_ns().is_some();
        let flush_every_ns = o.flush_every_s.map(|s| (s * 1e9) as u64);
        let mut next_flush_ns = 0;
        while self.tick.k() < ticks_planned {
            // A state that is not finite ends the run, as in `sim`
            // (summary.json: formation.not_finite).
            if self.tick.state_not_finite(&mut self.files) {
                return Ok(EndedBy::NotFinite);
            }
            hooks.tick(self.tick.k());
            let Some(start) = self.start(port, pacing)? else {
                return Ok(EndedBy::Interrupted);
            };
            let t_pub_ns = self.publish(port, &start)?;
            // Lockstep scores the last tick now that this state is out,
            // while the sails compute; realtime scored it at once, since
            // its wait for the slot is idle time.
            if !realtime {
                self.score(o.trivial);
            }
            if self.collect(port, pacing, t_pub_ns, o.loop_cfg.peer_timeout_s)? {
                return Ok(EndedBy::Interrupted);
            }
            self.settle(o.trivial);
            if realtime {
                self.score(o.trivial);
            }
            // Step 6: once a report period: an interval to the writer thread.
            // One clock read for the report and the flush (none for the
            // IPC floor, which does neither).
            let now_ns = if o.trivial && flush_every_ns.is_none() { 0 } else { clock.now_ns() };
            if !o.trivial && reporter.tick(now_ns, || clock.wall_now(), &mut self.meas, &self.counts) {
                self.files.flush()?;
                if let Some(st) = &mut self.stalls {
                    st.log.flush()?;
                }
            }
            // With a live view: what was written reaches the files at
            // least every flush_every_s (a write of what the buffers hold;
            // nothing is allocated).
            if let Some(every_ns) = flush_every_ns
                && now_ns >= next_flush_ns
            {
                self.files.flush()?;
                next_flush_ns = now_ns + every_ns;
            }
        }
        Ok(EndedBy::Completed)
    }
}

/// Ask for the controls at the final state (flag FINAL; nothing is
/// applied) and wait for them, at most `peer_timeout_s` (2 s at most).
fn finish_controls<P: PlantPort>(port: &mut P, run: &mut PlantRun, peer_timeout_s: f64) -> Result<(), LoopError>
where
    P::Clock: Clone,
{
    let (k, t) = (run.tick.k(), run.tick.t_s());
    state_msg(&mut run.msg, k, t, run.tick.final_states(true), FLAG_FINAL);
    run.msg.deadline_ns = 0;
    run.inbox.got.iter_mut().for_each(|g| *g = false);
    let _ = send(port, &mut run.msg, &mut run.seq)?;
    let t_end = port.clock().now_ns() + (peer_timeout_s.min(2.0) * 1e9) as u64;
    // Nobody is silent for the final state; what comes is not counted.
    while !run.inbox.all() && port.clock().now_ns() < t_end {
        port.wait(None)?;
        run.inbox.drain_final(port, k)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The realtime accounting on the mock clock: the real loop, scripted
    //! sails, no processes, no real time.
    use super::*;
    use crate::clock::MockClock;
    use crate::node::mock::{MockPort, Script};

    const T0: u64 = 1_000_000_000;
    /// The first slot: 2 ms after the loop is ready (the mock clock does not
    /// move while the loop sets up).
    const SLOT0: u64 = T0 + 2_000_000;
    const PERIOD: u64 = 1_000_000;

    fn slot(k: u64) -> u64 {
        SLOT0 + k * PERIOD
    }

    struct Ran {
        result: Result<(LoopSummary, Meas), LoopError>,
        port: MockPort,
        dir: PathBuf,
    }

    impl Ran {
        fn summary(&self) -> &LoopSummary {
            &self.result.as_ref().expect("the loop ran").0
        }
        fn file(&self, name: &str) -> String {
            std::fs::read_to_string(self.dir.join(name)).unwrap()
        }
        /// fx, fy of sail i in the trajectory row of tick k (a row every step).
        fn applied(&self, k: u64, i: usize) -> [f64; 2] {
            let text = self.file("trajectory.csv");
            let row = text.lines().nth(1 + k as usize * 2 + i).unwrap();
            let c: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(c[1] as usize, i);
            [c[8], c[9]]
        }
    }

    impl Drop for Ran {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    /// Two sails, 1 kHz, controls due half a period after the slot, a
    /// trajectory row every tick.
    fn run(name: &str, sets: &[&str], script: Script, oversleep: &[(u64, u64)]) -> Ran {
        run_with(name, sets, script, oversleep, 0)
    }

    fn run_with(name: &str, sets: &[&str], script: Script, oversleep: &[(u64, u64)], transit_ns: u64) -> Ran {
        let mut all = vec!["sail.count=2", "loop.mode=realtime", "loop.rate_hz=1000", "loop.deadline_fraction=0.5"];
        all.extend(["run.output_every_s=1", "dynamics.dt_s=1"]);
        all.extend(sets);
        let all: Vec<String> = all.iter().map(ToString::to_string).collect();
        let s = crate::scenario::parse_with_overrides(crate::scenario::DEFAULT_SCENARIO_TOML, "mock", &all).unwrap();
        let dir = std::env::temp_dir().join(format!("sailtow-mock-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let o = PlantOptions { tick_log: true, ..PlantOptions::new(name, &dir, &s) };
        let mut port = MockPort::new(MockClock::at(T0), 2, script);
        port.oversleep = oversleep.to_vec();
        port.transit_ns = transit_ns;
        let result = run_paced(&mut port, &Setup::from_scenario(&s), &o, &mut NoHooks);
        Ran { result, port, dir }
    }

    #[test]
    fn a_control_by_the_deadline_counts_and_one_just_after_is_late_then_stale() {
        // Deadline: 500 µs after the slot (the state goes out at the slot).
        let script: Script = Box::new(|k, i| {
            Some(match (k, i) {
                (2, 1) => 500_000,
                (3, 1) => 500_001,
                (4, 0) => 499_999,
                _ => 400_000,
            })
        });
        let r = run("deadline", &["loop.ticks=6"], script, &[]);
        let c = &r.summary().counts;
        assert_eq!((c.ticks, c.complete, c.incomplete, c.missed), (6, 5, 1, 0));
        assert_eq!(c.late_per_sail, vec![0, 1], "only sail 1 at tick 3 was late");
        assert_eq!((c.stale, c.stale_per_sail.clone(), c.lost_per_sail.clone()), (1, vec![0, 1], vec![0, 0]));
        let s = r.summary();
        assert_eq!(s.round_trip.count, 6, "uncensored: tick 3 too, at its true round trip");
        assert_eq!(s.round_trip_complete.count, 5);
        assert_eq!(s.counts.censored, 0);
        let rtt_max_us = s.round_trip.max_us;
        // Tick 3's last control came 500.001 µs after the state went out,
        // seen while the plant waited for tick 4 (3 significant digits).
        assert!((rtt_max_us - 500.001).abs() < 0.5, "the largest round trip: {rtt_max_us} µs");
        assert_eq!(r.file("faults.csv"), "tick,sail,kind,value\n3,1,late,0\n");
        // Every state went out at its slot with its deadline.
        for st in r.port.published.iter().take(6) {
            assert_eq!((st.t_pub_ns, st.deadline_ns), (slot(st.tick), slot(st.tick) + 500_000), "tick {}", st.tick);
        }
    }

    /// Row k of ticks.csv, split.
    fn tick_row(r: &Ran, k: usize) -> Vec<String> {
        let text = r.file("ticks.csv");
        assert_eq!(text.lines().next(), Some(crate::runfolder::TICKS_HEADER));
        text.lines().nth(1 + k).unwrap().split(',').map(String::from).collect()
    }

    #[test]
    fn a_control_sent_in_time_but_seen_after_the_plant_decided_is_late_and_the_tick_log_shows_it() {
        // Sail 1 sends 400 µs after the state of tick 2; it takes 200 µs to
        // be seen: after the deadline (500 µs), when the plant has decided.
        let script: Script = Box::new(|k, i| Some(if (k, i) == (2, 1) { 400_000 } else { 100_000 }));
        let r = run_with("seen-late", &["loop.ticks=4", "run.tick_log=true"], script, &[], 200_000);
        let c = &r.summary().counts;
        assert_eq!((c.complete, c.incomplete, c.late_per_sail.clone(), c.stale), (3, 1, vec![0, 1], 1));
        let row = tick_row(&r, 2);
        let ns = |x: u64| x.to_string();
        assert_eq!(
            row[..6],
            [ns(2), ns(slot(2)), ns(slot(2)), ns(slot(2) + 500_000), ns(slot(2) + 400_000), ns(slot(2) + 600_000)]
        );
        assert_eq!(row[6..], ["0".to_string(), "1".to_string()], "not complete; sail 1 late");
        assert_eq!(tick_row(&r, 1)[6..], ["1".to_string(), String::new()]);
        assert_eq!(r.summary().tick_log_dropped, 0);
    }

    #[test]
    fn a_late_wake_charges_the_plant_and_never_makes_a_late_sail_look_on_time() {
        // The plant oversleeps tick 2's deadline by 100 µs. Sail 0 sent at
        // 450 µs (in time), sail 1 at 550 µs (late): both seen before it decides.
        let script: Script = Box::new(|k, i| Some(if k == 2 { [450_000, 550_000][i] } else { 100_000 }));
        let r = run("late-wake", &["loop.ticks=4", "loop.on_late=zero"], script, &[(slot(2) + 500_000, 100_000)]);
        let c = &r.summary().counts;
        assert_eq!(c.late_per_sail, vec![0, 1], "sail 1 sent after the deadline: late although it was seen in time");
        assert_eq!((c.stale, c.lost_per_sail.clone(), c.incomplete), (1, vec![0, 0], 1));
        assert_eq!(r.applied(2, 0), [MockPort::accel(2, 0)[0], MockPort::accel(2, 0)[1]], "sail 0 was on time");
        assert_eq!(r.applied(2, 1), [0.0, 0.0], "sail 1's late control was not applied");
    }

    #[test]
    fn a_control_that_never_comes_censors_its_tick_and_is_lost_exactly() {
        // Tick 1: sail 0 never answers.
        let script: Script = Box::new(|k, i| if (k, i) == (1, 0) { None } else { Some(100_000) });
        let r = run("censored", &["loop.ticks=4"], script, &[]);
        let s = r.summary();
        let c = &s.counts;
        assert_eq!(
            (c.censored, c.lost_per_sail.clone(), c.stale, c.late_per_sail.clone()),
            (1, vec![1, 0], 0, vec![1, 0])
        );
        assert_eq!(s.round_trip.count, 3, "the censored tick is not in the histogram");
        assert!(s.round_trip.count >= c.complete);
    }

    #[test]
    fn a_plant_that_wakes_late_publishes_late_and_its_controls_miss_the_deadline() {
        let r = run("wakes-late", &["loop.ticks=5"], Box::new(|_, _| Some(400_000)), &[(slot(2), 300_000)]);
        let s = r.summary();
        let c = &s.counts;
        assert_eq!((c.complete, c.incomplete, c.missed), (4, 1, 0));
        assert_eq!(c.late_per_sail, vec![1, 1], "published 300 µs late, answered 400 µs later: past the deadline");
        assert_eq!(c.stale, 2, "both arrive while the plant waits for tick 3");
        let st = r.port.published[2];
        assert_eq!((st.t_pub_ns, st.deadline_ns), (slot(2) + 300_000, slot(2) + 500_000));
        let late_us = s.tick_lateness.max_us;
        assert!((late_us - 300.0).abs() < 0.5, "tick lateness max {late_us} µs");
    }

    #[test]
    fn skipped_timer_periods_are_missed_and_the_tick_takes_the_last_slot() {
        let r = run("skipped", &["loop.ticks=6"], Box::new(|_, _| Some(100_000)), &[(slot(3), 2_500_000)]);
        let c = &r.summary().counts;
        assert_eq!(c.missed, 2, "slots 3, 4 and 5 began while the plant slept: two skipped");
        assert_eq!(c.ticks, 6);
        // Tick 3 runs in slot 5, woken 500 µs into it: at its deadline.
        let st = r.port.published[3];
        assert_eq!((st.tick, st.t_pub_ns, st.deadline_ns), (3, slot(5) + 500_000, slot(5) + 500_000));
        assert_eq!((c.incomplete, c.late_per_sail.clone()), (1, vec![1, 1]));
        assert_eq!(r.port.published[4].t_pub_ns, slot(6), "the next tick is back on the schedule");
    }

    #[test]
    fn every_on_late_policy_applies_to_a_late_control() {
        let script = || -> Script { Box::new(|k, i| if (k, i) == (2, 1) { None } else { Some(400_000) }) };
        let hold = run("hold-last", &["loop.ticks=4", "loop.on_late=hold_last"], script(), &[]);
        let zero = run("zero", &["loop.ticks=4", "loop.on_late=zero"], script(), &[]);
        let sent = |k: u64, i: usize| {
            let a = MockPort::accel(k, i);
            [a[0], a[1]]
        };
        for r in [&hold, &zero] {
            assert_eq!(r.summary().counts.late_per_sail, vec![0, 1]);
            assert_eq!(r.summary().counts.lost_per_sail, vec![0, 1], "it never came");
            assert_eq!(r.applied(2, 0), sent(2, 0), "sail 0 was on time");
            assert_eq!(r.applied(3, 1), sent(3, 1), "sail 1 is back on tick 3");
        }
        assert_eq!(hold.applied(2, 1), sent(1, 1), "hold_last: tick 1's control again");
        assert_eq!(zero.applied(2, 1), [0.0, 0.0], "zero: no thrust");
        // controller_io.csv: the late control commanded nothing; the others
        // commanded what they sent (here also what was applied).
        for r in [&hold, &zero] {
            let io = r.file(crate::runfolder::CONTROLLER_IO_FILE);
            let rows: Vec<Vec<&str>> = io.lines().skip(1).map(|l| l.split(',').collect()).collect();
            assert_eq!(rows.len(), r.file("trajectory.csv").lines().count() - 1, "a row per trajectory row");
            let row = |k: usize, i: usize| &rows[k * 2 + i];
            assert_eq!(&row(2, 1)[8..], ["", "", "", "late", "0"]);
            for (k, i) in [(2, 0), (3, 1), (1, 1)] {
                let cmd: Vec<f64> = row(k, i)[8..10].iter().map(|x| x.parse().unwrap()).collect();
                assert_eq!((cmd.as_slice(), row(k, i)[11]), (&sent(k as u64, i)[..], "received"));
                assert_eq!(r.applied(k as u64, i), sent(k as u64, i));
            }
        }
    }

    #[test]
    fn a_silent_sail_in_lockstep_gets_the_state_again_then_ends_the_run() {
        let script: Script = Box::new(|k, i| if (k, i) == (1, 0) { None } else { Some(50_000) });
        let r = run("lockstep", &["loop.mode=lockstep", "loop.ticks=5", "loop.peer_timeout_s=1"], script, &[]);
        let Err(LoopError::Timeout(e)) = &r.result else {
            panic!("a lockstep timeout, got {:?}", r.result.as_ref().err())
        };
        assert_eq!(e, "lockstep: sails [0] sent no control for tick 1 within 1 s");
        let tick1: Vec<&PlantState> =
            r.port.published.iter().filter(|s| s.tick == 1 && s.flags & FLAG_STOP == 0).collect();
        // Polls every 10 ms; republished after 100 ms without progress, then
        // after 200, 300, … ms; the run ends once 1 s has passed.
        assert_eq!(tick1.len(), 1 + 10, "published once and republished ten times");
        assert!(tick1.iter().skip(1).all(|s| s.deadline_ns == 0 && s.seq > tick1[0].seq));
        // Then STOP, and the run folder written, saying why it ended.
        assert!(r.port.published.last().is_some_and(|s| s.flags & FLAG_STOP != 0), "STOP goes out last");
        assert!(r.file("faults.csv").starts_with("tick,sail,kind,value"), "what was measured is flushed");
        let sum: serde_json::Value = serde_json::from_str(&r.file("summary.json")).unwrap();
        assert_eq!(sum["ended_by"], "timeout");
        assert_eq!(sum["error"], e.as_str());
        assert_eq!(sum["counts"]["ticks"], 1, "tick 0 ran");
    }
}
