//! One tick of the sampled loop, written once (pure): every per-tick rule
//! that `sim::run`, the plant process and the in-process threads loop share.
//!
//! A tick is a value in, records out, in this order (which is also the
//! order of the rows it emits, so that faults.csv, events.csv and
//! trajectory.csv are the same whoever runs it):
//!
//! 1. [`Tick::clock_jitter_ns`] (realtime only): the injected plant clock
//!    jitter of this tick, logged.
//! 2. [`Tick::begin`]: who is silent this tick (the injected faults of
//!    `[faults]`/`[noise]`, and in a replay the controls that were late in
//!    the recording), logged; the state every controller is sent (sensed
//!    through `[noise]`).
//! 3. The caller delivers the state and collects what came back, by
//!    direct call (`sim`), a channel or shared memory.
//! 4. [`Tick::settle`]: from what arrived to the applied accelerations —
//!    late controls logged, the on-late policy for silent and late sails,
//!    the actuator (eq 5's f_c with errors and saturation).
//! 5. [`Tick::advance`]: the metrics (events), the trajectory row and the
//!    controller-IO row (every `output_every_steps`), the perturbation f_p
//!    of eq 5, the step (zero-order hold over dt).
//!
//! The controller-IO row ([`TickSink::io`], controller_io.csv) says, per
//! sail, what its controller was sent (the sensed state of
//! [`Tick::begin`]) and what it commanded (the control accepted for the
//! tick, before the on-late policy and the actuator), with an
//! [`IoStatus`]; the trajectory row says what the plant integrated.
//!
//! Nothing here reads a clock, does IO or knows a transport; time is k·dt.

use crate::inject::{Injector, SailFault};
use crate::metrics::{Event, FormationMetrics, FormationSummary};
use crate::model::SailState;
use crate::scenario::OnLate;
use crate::sim::{Apply, Plant, Setup};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Where a tick's records go: the trajectory row, formation events and
/// fault rows. Every method defaults to ignoring its record.
pub trait TickSink {
    /// A trajectory row: time, true states and the control applied from
    /// then on (the last row: the commands at the final state).
    fn output(&mut self, _t_s: f64, _states: &[SailState], _ctrl: &[Vector3<f64>]) {}
    /// A controller-IO row, at the same instants as [`Self::output`] and
    /// right after it: per sail, the state its controller was sent and the
    /// control it commanded ([`SailIo`]).
    fn io(&mut self, _t_s: f64, _io: &[SailIo]) {}
    /// A formation event.
    fn event(&mut self, _e: &Event) {}
    /// A row of faults.csv: tick, sail (None: the plant), kind, value.
    fn fault(&mut self, _k: u64, _sail: Option<usize>, _kind: &'static str, _value: f64) {}
}

/// How a sail's applied control of a tick came about (controller_io.csv's
/// `status`): whether its command came, and if not, why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IoStatus {
    /// The command came in time: applied = the actuator of it (errors,
    /// saturation).
    Received,
    /// Due but not in time (or never): nothing commanded; `loop.on_late`
    /// applied (the last accepted command held, or zero), through the
    /// actuator.
    Late,
    /// `[noise] dropout`: the state was not delivered (the sensed columns
    /// are what would have been sent); nothing commanded; on-late.
    Dropout,
    /// `[faults]` dropped reply: the sail computed and sent nothing;
    /// on-late.
    DropReply,
    /// `[faults]` freeze: the sail answers nothing; on-late.
    Freeze,
    /// `[faults]` crash (this tick); on-late.
    Crash,
    /// A replay treated the control as not sent (late in the recording);
    /// on-late.
    ReplayLate,
    /// `sim` with the continuous law: the law on the true state, the
    /// commanded control is the applied one (no noise, actuator or faults).
    Continuous,
    /// The final row (the commands at the final state; nothing applied).
    Final,
    /// The final row of a sail that did not answer the final state (or of
    /// an interrupted run): nothing commanded.
    FinalMissing,
}

impl IoStatus {
    /// The word of controller_io.csv.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Received => "received",
            Self::Late => "late",
            Self::Dropout => "dropout",
            Self::DropReply => "drop_reply",
            Self::Freeze => "freeze",
            Self::Crash => "crash",
            Self::ReplayLate => "replay_late",
            Self::Continuous => "continuous",
            Self::Final => "final",
            Self::FinalMissing => "final_missing",
        }
    }

    /// Every status, in the order of the enum.
    pub const ALL: [Self; 10] = [
        Self::Received,
        Self::Late,
        Self::Dropout,
        Self::DropReply,
        Self::Freeze,
        Self::Crash,
        Self::ReplayLate,
        Self::Continuous,
        Self::Final,
        Self::FinalMissing,
    ];
}

/// One sail's controller IO at an output instant (a controller_io.csv row).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SailIo {
    /// The state its controller was sent: the true state through `[noise]`
    /// (equal to the true state without noise, and always in continuous
    /// control).
    pub sensed: SailState,
    /// The control it commanded and the plant accepted for the tick (None:
    /// none came in time, see `status`). Continuous: the law at the step's
    /// start, the applied control.
    pub commanded: Option<Vector3<f64>>,
    /// How the applied control came about.
    pub status: IoStatus,
    /// The actuator saturated what it was given this tick.
    pub saturated: bool,
}

impl SailIo {
    fn at(sensed: SailState) -> Self {
        Self { sensed, commanded: None, status: IoStatus::Received, saturated: false }
    }
}

/// Counts of the loop. They add up: `complete + incomplete = ticks`;
/// every late control either arrived later (`stale`) or never (`lost`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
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
    /// Late controls that came after their tick was decided, or were sent
    /// after its deadline, discarded, per sail.
    pub stale_per_sail: Vec<u64>,
    /// All stale controls.
    pub stale: u64,
    /// Late controls that never arrived, per sail (exact: every late control
    /// is stale or lost).
    pub lost_per_sail: Vec<u64>,
    /// Ticks with a control that never came: not in the round-trip
    /// histograms.
    #[serde(default)]
    pub censored: u64,
    /// Controls for a tick older than the plant's window of ticks in
    /// flight (its tick already counted them lost), discarded.
    #[serde(default)]
    pub stale_untracked: u64,
    /// Second controls for the same (tick, sail), whenever they came, discarded.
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
    /// Lockstep waits that ended by their poll period, not by the event,
    /// and then found a control: a wake-up that did not come (the stall it
    /// made is a row of stalls.csv).
    #[serde(default)]
    pub lost_wakeups: u64,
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

impl Counts {
    /// All zero, with the per-sail lists sized for n sails.
    #[must_use]
    pub fn new(n: usize) -> Self {
        Self {
            late_per_sail: vec![0; n],
            stale_per_sail: vec![0; n],
            lost_per_sail: vec![0; n],
            injected_silent_per_sail: vec![0; n],
            saturated_per_sail: vec![0; n],
            ..Self::default()
        }
    }
}

/// What the injectors did (the rows of faults.csv, by kind).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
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

/// The per-tick rules and the state they keep: the plant (the sails'
/// motion), the metrics, the injectors, the on-late memory and the replay
/// schedule. The loop's [`Counts`] are the caller's: the tick adds its
/// part (complete, late, silent, saturated, ticks), the transport the rest
/// (stale, duplicate, rejected, …).
#[derive(Debug, Clone)]
pub struct Tick {
    /// The sails' motion.
    pub plant: Plant,
    metrics: FormationMetrics,
    inj: Injector,
    apply: Apply,
    on_late: OnLate,
    dt_s: f64,
    output_every_steps: u64,
    k: u64,
    sensed: Vec<SailState>,
    fp: Vec<Vector3<f64>>,
    silent: Vec<bool>,
    forced: Vec<bool>,
    /// Whether a fault of `[faults]` or a dropout can touch any sail
    /// ([`Injector::acts_on_sail`]); when not, [`Tick::begin`] asks none.
    sail_faults: bool,
    ctrl: Vec<Vector3<f64>>,
    io: Vec<SailIo>,
    replay_late: Vec<(u64, usize)>,
    replay_at: usize,
    /// [`Self::step`]: the tick stepped but not yet scored, its time, its
    /// states and (at an output tick) its controller-IO rows.
    pending: Option<(u64, f64)>,
    scored: Vec<SailState>,
    io_scored: Vec<SailIo>,
    /// What the injectors did.
    pub injected: InjectedCounts,
}

impl Tick {
    /// Tick 0 of a run. `replay_late`: the (tick, sail) pairs whose control
    /// was late in a recorded run, treated as not sent (empty: no replay).
    #[must_use]
    pub fn new(setup: &Setup, mut replay_late: Vec<(u64, usize)>) -> Self {
        let n = setup.initial.len();
        replay_late.sort_unstable();
        Self {
            plant: Plant::new(setup.dynamics, &setup.initial, setup.dt_s),
            metrics: FormationMetrics::new(n, setup.metrics.clone()),
            inj: setup.injector.clone(),
            apply: Apply::new(n),
            on_late: setup.on_late,
            dt_s: setup.dt_s,
            output_every_steps: setup.output_every_steps,
            k: 0,
            sensed: setup.initial.clone(),
            fp: vec![Vector3::zeros(); n],
            silent: vec![false; n],
            forced: vec![false; n],
            sail_faults: (0..n).any(|i| setup.injector.acts_on_sail(i)),
            ctrl: vec![Vector3::zeros(); n],
            io: setup.initial.iter().map(|s| SailIo::at(*s)).collect(),
            replay_late,
            replay_at: 0,
            pending: None,
            scored: setup.initial.clone(),
            io_scored: setup.initial.iter().map(|s| SailIo::at(*s)).collect(),
            injected: InjectedCounts::default(),
        }
    }

    /// The tick about to run (or running).
    #[must_use]
    pub fn k(&self) -> u64 {
        self.k
    }

    /// Simulated time of the current state, k·dt [s].
    #[must_use]
    pub fn t_s(&self) -> f64 {
        self.plant.t_s()
    }

    /// Whether [`Self::clock_jitter_ns`] has anything to draw.
    #[must_use]
    pub fn has_clock_jitter(&self) -> bool {
        self.inj.has_clock_jitter()
    }

    /// The injected plant clock jitter of this tick [ns]: the state is
    /// published this much later. A row per tick, also for a draw of 0 ns.
    pub fn clock_jitter_ns(&mut self, sink: &mut impl TickSink) -> u64 {
        if !self.inj.has_clock_jitter() {
            return 0;
        }
        let jitter_ns = self.inj.clock_jitter_ns(self.k);
        self.injected.clock_jitter += 1;
        sink.fault(self.k, None, "clock_jitter", jitter_ns as f64 / 1e3);
        jitter_ns
    }

    /// Start the tick: decide who sends nothing (injected faults; in a
    /// replay the controls that were late in the recording), log it, and
    /// return the states every controller is sent (sensed).
    pub fn begin(&mut self, counts: &mut Counts, sink: &mut impl TickSink) -> &[SailState] {
        let k = self.k;
        let late = &self.replay_late;
        while self.replay_at < late.len() && late[self.replay_at].0 < k {
            self.replay_at += 1;
        }
        self.forced.iter_mut().for_each(|f| *f = false);
        while self.replay_at < late.len() && late[self.replay_at].0 == k {
            if let Some(f) = self.forced.get_mut(late[self.replay_at].1)
                && !*f
            {
                *f = true;
                counts.replay_late_applied += 1;
            }
            self.replay_at += 1;
        }
        for i in 0..self.silent.len() {
            // Where no fault can touch a sail, each answers at once.
            let fault = if self.sail_faults { self.inj.sail_fault(k, i) } else { SailFault::Answer { delay_ns: 0 } };
            self.silent[i] = fault.silent() || self.forced[i];
            self.io[i].status = match fault {
                _ if self.forced[i] => IoStatus::ReplayLate,
                SailFault::Answer { .. } => IoStatus::Received,
                SailFault::Dropout => IoStatus::Dropout,
                SailFault::DropReply => IoStatus::DropReply,
                SailFault::Freeze => IoStatus::Freeze,
                SailFault::Crash => IoStatus::Crash,
            };
            match fault {
                SailFault::Answer { delay_ns: 0 } => {}
                SailFault::Answer { delay_ns } => {
                    self.injected.delay += 1;
                    sink.fault(k, Some(i), "delay", delay_ns as f64 / 1e3);
                }
                f => {
                    match f {
                        SailFault::Dropout => self.injected.dropout += 1,
                        SailFault::DropReply => self.injected.drop_reply += 1,
                        SailFault::Freeze => self.injected.freeze += 1,
                        _ => self.injected.crash += 1,
                    }
                    counts.injected_silent_per_sail[i] += 1;
                    sink.fault(k, Some(i), f.kind(), 0.0);
                }
            }
        }
        self.sensed_states()
    }

    /// The states the controllers are sent now (through `[noise]`).
    fn sensed_states(&mut self) -> &[SailState] {
        if self.inj.has_noise() {
            self.inj.sense(self.k, self.plant.states(), &mut self.sensed);
            &self.sensed
        } else {
            self.plant.states()
        }
    }

    /// Sails that send nothing this tick (set by [`Self::begin`]).
    #[must_use]
    pub fn silent(&self) -> &[bool] {
        &self.silent
    }

    /// Of those, the ones a replay forced (late in the recording).
    #[must_use]
    pub fn forced(&self) -> &[bool] {
        &self.forced
    }

    /// End the collection: `arrived[i]` is sail i's control if it came in
    /// time (ignored for a silent sail). Late controls are counted and
    /// logged; silent and late sails get the on-late policy; the actuator
    /// turns each command into the applied acceleration. Returns whether
    /// every control that was due came in time.
    pub fn settle(&mut self, arrived: &[Option<Vector3<f64>>], counts: &mut Counts, sink: &mut impl TickSink) -> bool {
        let k = self.k;
        let mut complete = true;
        for (i, got) in arrived.iter().enumerate() {
            let late = got.is_none() && !self.silent[i];
            if late {
                complete = false;
                counts.late_per_sail[i] += 1;
            }
            // A late control, or in a replay one that was late in the
            // recording: the row a (further) replay re-applies.
            if late || self.forced[i] {
                self.injected.late += 1;
                sink.fault(k, Some(i), "late", 0.0);
            }
            let sent = if self.silent[i] { None } else { *got };
            let u = self.apply.command(i, sent, self.on_late);
            let (a, sat) = self.apply.actuate(&self.inj, k, i, u);
            let io = &mut self.io[i];
            io.commanded = sent;
            io.saturated = sat;
            if late {
                io.status = IoStatus::Late;
            }
            if sat {
                self.injected.saturated += 1;
                counts.saturated_per_sail[i] += 1;
                sink.fault(k, Some(i), "saturated", u.norm());
            }
            self.ctrl[i] = a;
        }
        if complete {
            counts.complete += 1;
        } else {
            counts.incomplete += 1;
        }
        complete
    }

    /// The accelerations applied over this tick (after [`Self::settle`]).
    #[must_use]
    pub fn applied(&self) -> &[Vector3<f64>] {
        &self.ctrl
    }

    /// Score, record and step: the metrics and their events, the
    /// trajectory row, f_p of eq 5, one step with the controls held.
    pub fn advance(&mut self, counts: &mut Counts, sink: &mut impl TickSink) {
        let (k, t) = (self.k, self.plant.t_s());
        let output = self.sent_io(k);
        score(&mut self.metrics, (t, self.dt_s), (self.plant.states(), &self.ctrl), output.then_some(&self.io), sink);
        self.step_held(counts);
    }

    /// [`Self::advance`] with the scoring left for [`Self::score_pending`]:
    /// the plant steps, publishes the next state, and scores this tick
    /// while the controllers compute. The tick's states and rows are kept
    /// for it, so the rows, the events and the metrics are the same, bit
    /// for bit, in the same order.
    pub fn step(&mut self, counts: &mut Counts) {
        let (k, t) = (self.k, self.plant.t_s());
        debug_assert!(self.pending.is_none(), "tick {k} stepped before the last one was scored");
        self.scored.copy_from_slice(self.plant.states());
        if self.sent_io(k) {
            self.io_scored.copy_from_slice(&self.io);
        }
        self.pending = Some((k, t));
        self.step_held(counts);
    }

    /// Score the tick [`Self::step`] left (none: nothing to do). Call it
    /// before the next [`Self::settle`], which replaces its controls, and
    /// before the run ends.
    pub fn score_pending(&mut self, sink: &mut impl TickSink) {
        if let Some((k, t)) = self.pending.take() {
            let output = k.is_multiple_of(self.output_every_steps).then_some(&self.io_scored[..]);
            score(&mut self.metrics, (t, self.dt_s), (&self.scored, &self.ctrl), output, sink);
        }
    }

    /// Compute the environment of the next step ahead of it
    /// ([`Plant::prefetch_env`]): the plant calls it while the sails
    /// compute, off the path from the last control to the next state.
    pub fn prefetch(&mut self) {
        self.plant.prefetch_env();
    }

    /// At an output tick, the controller-IO rows get the states sent at
    /// this tick (begin's, unchanged since). Whether it is one.
    fn sent_io(&mut self, k: u64) -> bool {
        if !k.is_multiple_of(self.output_every_steps) {
            return false;
        }
        let sent = if self.inj.has_noise() { &self.sensed } else { self.plant.states() };
        for (io, s) in self.io.iter_mut().zip(sent) {
            io.sensed = *s;
        }
        true
    }

    fn step_held(&mut self, counts: &mut Counts) {
        self.perturb();
        self.plant.step_held(&self.ctrl);
        counts.ticks += 1;
        self.k += 1;
    }

    /// The IPC floor of `sailtow bench`: the tick counts, nothing moves.
    pub fn skip(&mut self, counts: &mut Counts) {
        counts.ticks += 1;
        self.k += 1;
    }

    /// Continuous control (`sim` only): the law at every RK4 stage on the
    /// true states, then as [`Self::advance`].
    pub fn advance_continuous<C: crate::control::Controller + ?Sized>(
        &mut self,
        controller: &C,
        counts: &mut Counts,
        sink: &mut impl TickSink,
    ) {
        let (k, t) = (self.k, self.plant.t_s());
        controller.control_all(t, self.plant.states(), &mut self.ctrl);
        let output = k.is_multiple_of(self.output_every_steps);
        if output {
            for ((io, s), u) in self.io.iter_mut().zip(self.plant.states()).zip(&self.ctrl) {
                *io = SailIo { sensed: *s, commanded: Some(*u), status: IoStatus::Continuous, saturated: false };
            }
        }
        score(&mut self.metrics, (t, self.dt_s), (self.plant.states(), &self.ctrl), output.then_some(&self.io), sink);
        self.perturb();
        self.plant.step_continuous(controller);
        counts.ticks += 1;
        self.k += 1;
    }

    fn perturb(&mut self) {
        if self.inj.has_f_p() {
            self.inj.f_p(self.k, &mut self.fp);
            self.plant.set_perturbation(&self.fp);
        }
    }

    /// The states the controllers are sent at the end (the final row asks
    /// for the commands there; nothing is applied). `sensed`: through
    /// `[noise]` (sampled control) or the truth.
    pub fn final_states(&mut self, sensed: bool) -> &[SailState] {
        if sensed { self.sensed_states() } else { self.plant.states() }
    }

    /// The last accepted command of sail i (the final row of a sail that
    /// did not answer).
    #[must_use]
    pub fn last_command(&self, i: usize) -> Vector3<f64> {
        self.apply.last[i]
    }

    /// The final trajectory row: the commands at the final state; and its
    /// controller-IO row: the states the controllers were sent there
    /// (`sensed`: through `[noise]`, as [`Self::final_states`]), and per
    /// sail the command it answered (`answered[i]`; otherwise nothing
    /// commanded, status `final_missing`, and `commands[i]` is the
    /// trajectory's stand-in).
    pub fn final_row(&mut self, commands: &[Vector3<f64>], answered: &[bool], sensed: bool, sink: &mut impl TickSink) {
        self.score_pending(sink);
        let t = self.plant.t_s();
        sink.output(t, self.plant.states(), commands);
        let _ = self.final_states(sensed);
        let sent = if sensed && self.inj.has_noise() { &self.sensed } else { self.plant.states() };
        for (((io, s), u), a) in self.io.iter_mut().zip(sent).zip(commands).zip(answered) {
            *io = SailIo {
                sensed: *s,
                commanded: a.then_some(*u),
                status: if *a { IoStatus::Final } else { IoStatus::FinalMissing },
                saturated: false,
            };
        }
        sink.io(t, &self.io);
    }

    /// Whether the state about to be published is not finite (NaN or
    /// ±inf: the scenario's magnitudes overflowed the model). It is then
    /// recorded in the metrics ([`FormationSummary::not_finite`]), and
    /// every mode ends the run before this tick, so they still agree.
    /// A tick [`Self::step`] left is scored first, as [`Self::advance`]
    /// would have.
    pub fn state_not_finite(&mut self, sink: &mut impl TickSink) -> bool {
        let finite = |s: &SailState| s.r_m.iter().chain(s.v_m_s.iter()).all(|x| x.is_finite());
        match self.plant.states().iter().position(|s| !finite(s)) {
            Some(sail) => {
                self.score_pending(sink);
                self.metrics.mark_not_finite(self.plant.t_s(), sail);
                true
            }
            None => false,
        }
    }

    /// The formation figures at the end.
    #[must_use]
    pub fn summary(&self) -> FormationSummary {
        debug_assert!(self.pending.is_none(), "the last tick was not scored");
        self.metrics.summary(self.plant.t_s(), self.dt_s, self.plant.states())
    }
}

/// One tick's score: the metrics and their events at (t, states, the
/// controls applied over the step), and at an output tick its trajectory
/// and controller-IO rows.
fn score(
    metrics: &mut FormationMetrics,
    (t_s, dt_s): (f64, f64),
    (states, ctrl): (&[SailState], &[Vector3<f64>]),
    io: Option<&[SailIo]>,
    sink: &mut impl TickSink,
) {
    metrics.observe(t_s, dt_s, states, ctrl, |e| sink.event(e));
    if let Some(io) = io {
        sink.output(t_s, states, ctrl);
        sink.io(t_s, io);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{DEFAULT_SCENARIO_TOML, parse_with_overrides};

    #[derive(Default)]
    struct Rows {
        outputs: usize,
        faults: Vec<(u64, Option<usize>, &'static str)>,
    }
    impl TickSink for Rows {
        fn output(&mut self, _: f64, _: &[SailState], _: &[Vector3<f64>]) {
            self.outputs += 1;
        }
        fn fault(&mut self, k: u64, sail: Option<usize>, kind: &'static str, _: f64) {
            self.faults.push((k, sail, kind));
        }
    }

    fn setup(sets: &[&str]) -> Setup {
        let sets: Vec<String> = sets.iter().map(ToString::to_string).collect();
        Setup::from_scenario(&parse_with_overrides(DEFAULT_SCENARIO_TOML, "t", &sets).unwrap())
    }

    #[test]
    fn a_late_control_gets_the_on_late_policy_and_a_row() {
        for (policy, expect_zero) in [("hold_last", false), ("zero", true)] {
            let s = setup(&["sail.count=2", &format!("loop.on_late={policy}")]);
            let mut t = Tick::new(&s, vec![]);
            let mut c = Counts::new(2);
            let mut rows = Rows::default();
            let u = Vector3::new(1e-6, 2e-6, 3e-6);
            let _ = t.begin(&mut c, &mut rows);
            assert!(t.settle(&[Some(u), Some(u)], &mut c, &mut rows));
            t.advance(&mut c, &mut rows);
            let _ = t.begin(&mut c, &mut rows);
            assert!(!t.settle(&[Some(u), None], &mut c, &mut rows), "a missing control makes the tick incomplete");
            let want = if expect_zero { Vector3::zeros() } else { u };
            assert_eq!(t.applied()[1], want, "{policy}");
            assert_eq!(t.applied()[0], u);
            assert_eq!(rows.faults, vec![(1, Some(1), "late")]);
            assert_eq!((c.complete, c.incomplete, c.late_per_sail.clone()), (1, 1, vec![0, 1]));
        }
    }

    #[test]
    fn a_replay_forces_the_recorded_late_controls_and_logs_them_again() {
        let s = setup(&["sail.count=3"]);
        let mut t = Tick::new(&s, vec![(1, 2), (0, 1), (1, 2)]);
        let mut rows = Rows::default();
        let mut c = Counts::new(3);
        let u = Some(Vector3::new(1e-6, 0.0, 0.0));
        for _ in 0..3 {
            let _ = t.begin(&mut c, &mut rows);
            let forced: Vec<bool> = t.forced().to_vec();
            assert_eq!(t.silent(), &forced[..], "no injection: only the replay silences");
            assert!(t.settle(&[u, u, u], &mut c, &mut rows), "a forced control is not late");
            t.advance(&mut c, &mut rows);
        }
        assert_eq!(rows.faults, vec![(0, Some(1), "late"), (1, Some(2), "late")]);
        assert_eq!(c.replay_late_applied, 2, "a pair named twice counts once");
        let every = s.output_every_steps;
        assert_eq!(rows.outputs, (0..3).filter(|k| k % every == 0).count(), "a row every output_every_steps");
    }

    /// Every row a tick writes, file by file, in order (Debug text).
    #[derive(Default, PartialEq, Debug)]
    struct Files {
        traj: Vec<String>,
        io: Vec<String>,
        events: Vec<String>,
        faults: Vec<String>,
    }
    impl TickSink for Files {
        fn output(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
            self.traj.push(format!("{t_s:?} {states:?} {ctrl:?}"));
        }
        fn io(&mut self, t_s: f64, io: &[SailIo]) {
            self.io.push(format!("{t_s:?} {io:?}"));
        }
        fn event(&mut self, e: &Event) {
            self.events.push(format!("{e:?}"));
        }
        fn fault(&mut self, k: u64, sail: Option<usize>, kind: &'static str, value: f64) {
            self.faults.push(format!("{k} {sail:?} {kind} {value:?}"));
        }
    }

    #[test]
    fn a_tick_scored_after_the_next_state_went_out_writes_what_advance_writes() {
        // Noise (the IO rows' sensed states are begin's, which the next
        // begin replaces), dropped replies, late controls, saturation, a
        // row every tick.
        let s = setup(&[
            "sail.count=4",
            "run.output_every_s=1.0",
            "noise.position_sigma_m=2.0",
            "faults.drop_probability=0.2",
            "actuator.max_accel_m_s2=1.5e-5",
        ]);
        let ticks = 400;
        let controls = |t: &Tick| -> Vec<Option<Vector3<f64>>> {
            let k = t.k() as f64;
            (0..4)
                .map(|i| (t.k() % 7 != i as u64).then(|| Vector3::new(1e-5 * (k * 0.1 + i as f64).sin(), 2e-5, 0.0)))
                .collect()
        };
        let (mut a, mut b) = (Tick::new(&s, vec![]), Tick::new(&s, vec![]));
        let (mut ca, mut cb) = (Counts::new(4), Counts::new(4));
        let (mut fa, mut fb) = (Files::default(), Files::default());
        for _ in 0..ticks {
            let _ = a.begin(&mut ca, &mut fa);
            let u = controls(&a);
            let _ = a.settle(&u, &mut ca, &mut fa);
            a.advance(&mut ca, &mut fa);
            // The plant's order: the next state out, then the last tick's score.
            let _ = b.begin(&mut cb, &mut fb);
            b.score_pending(&mut fb);
            let _ = b.settle(&controls(&b), &mut cb, &mut fb);
            b.step(&mut cb);
        }
        b.score_pending(&mut fb);
        assert_eq!(fa.traj.len(), ticks, "a row every tick");
        let status = |w: &str| fa.io.iter().any(|r| r.contains(w));
        assert!(status("DropReply") && status("Late") && status("saturated: true"), "the faults acted");
        assert_eq!(fa, fb, "the same rows, file by file, in the same order");
        assert_eq!(format!("{:?}", a.summary()), format!("{:?}", b.summary()), "the same metrics, bit for bit");
        assert_eq!(format!("{ca:?}"), format!("{cb:?}"));
        assert_eq!(a.plant.states(), b.plant.states());
    }
}

#[cfg(test)]
mod io_tests {
    //! controller_io.csv's rows against trajectory.csv's, through `sim::run`:
    //! what the controllers were sent and commanded against what was true
    //! and applied.
    use super::*;
    use crate::scenario::{DEFAULT_SCENARIO_TOML, parse_with_overrides};
    use crate::sim::SimObserver;

    /// Every trajectory row and controller-IO row, per output instant.
    #[derive(Default)]
    struct Capture {
        out: Vec<(f64, Vec<SailState>, Vec<Vector3<f64>>)>,
        io: Vec<(f64, Vec<SailIo>)>,
    }
    impl TickSink for Capture {
        fn output(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
            self.out.push((t_s, states.to_vec(), ctrl.to_vec()));
        }
        fn io(&mut self, t_s: f64, io: &[SailIo]) {
            self.io.push((t_s, io.to_vec()));
        }
    }
    impl SimObserver for Capture {}

    fn sim(sets: &[&str]) -> Capture {
        let mut all = vec!["sail.count=3", "loop.ticks=300", "run.output_every_s=1.0", "loop.on_late=hold_last"];
        all.extend(sets);
        let sets: Vec<String> = all.iter().map(ToString::to_string).collect();
        let s = parse_with_overrides(DEFAULT_SCENARIO_TOML, "t", &sets).unwrap();
        let mut c = Capture::default();
        let _ = crate::sim::run(&Setup::from_scenario(&s), &mut c);
        assert_eq!(c.out.len(), c.io.len(), "an IO row at every trajectory instant");
        for ((t, ..), (t_io, io)) in c.out.iter().zip(&c.io) {
            assert_eq!((t, io.len()), (t_io, 3));
        }
        c
    }

    #[test]
    fn sensed_differs_from_true_only_with_noise_and_commanded_from_applied_only_where_a_fault_acted() {
        const MAX: f64 = 1.5e-5;
        let faults = ["faults.drop_probability=0.1", &format!("actuator.max_accel_m_s2={MAX}")];
        let noisy = sim(&[&["noise.position_sigma_m=1.0"][..], &faults].concat());
        let quiet = sim(&faults);
        let last = noisy.out.len() - 1;
        let mut seen = std::collections::BTreeMap::<&str, usize>::new();
        let mut held = [Vector3::<f64>::zeros(); 3];
        for (k, ((_, truth, applied), (_, io))) in noisy.out.iter().zip(&noisy.io).enumerate() {
            for i in 0..3 {
                let r = &io[i];
                // Noise on the positions only (σ_v = 0): every sensed
                // position is off the true one, every velocity is the true one.
                assert!((0..3).all(|c| r.sensed.r_m[c] != truth[i].r_m[c]), "tick {k} sail {i}: {r:?}");
                assert_eq!(r.sensed.v_m_s, truth[i].v_m_s);
                let key = match (r.status, r.saturated) {
                    (IoStatus::Received, false) => {
                        assert_eq!(r.commanded, Some(applied[i]), "no fault acted: commanded = applied");
                        "received"
                    }
                    (IoStatus::Received, true) => {
                        let u = r.commanded.unwrap();
                        assert!(u.norm() > MAX && u != applied[i], "saturated: {u} → {}", applied[i]);
                        assert!(
                            (applied[i].norm() - MAX).abs() < 1e-18
                                && (u.normalize() - applied[i].normalize()).norm() < 1e-12
                        );
                        "saturated"
                    }
                    (IoStatus::DropReply, sat) => {
                        assert_eq!(r.commanded, None, "a dropped reply commands nothing");
                        // Hold last: the last accepted command, through the actuator.
                        let want = if sat { held[i] * (MAX / held[i].norm()) } else { held[i] };
                        assert!((applied[i] - want).norm() <= 1e-18, "tick {k} sail {i}: {} vs {want}", applied[i]);
                        "drop_reply"
                    }
                    (IoStatus::Final, false) => {
                        assert_eq!(k, last, "only the last row is final");
                        assert_eq!(r.commanded, Some(applied[i]), "the final row's control is the command");
                        "final"
                    }
                    other => panic!("tick {k} sail {i}: unexpected {other:?}"),
                };
                *seen.entry(key).or_default() += 1;
                if let Some(u) = r.commanded {
                    held[i] = u;
                }
            }
        }
        for key in ["received", "saturated", "drop_reply", "final"] {
            assert!(seen.get(key).copied().unwrap_or(0) > 0, "no {key} row: {seen:?}");
        }
        // Without noise the sensed state is the true state, bit for bit.
        for ((_, truth, _), (_, io)) in quiet.out.iter().zip(&quiet.io) {
            for (r, s) in io.iter().zip(truth) {
                assert_eq!(r.sensed, *s);
            }
        }
        // Continuous control: the law on the true state, commanded = applied.
        let c = sim(&["controller.control=continuous"]);
        for ((_, truth, applied), (_, io)) in c.out.iter().zip(&c.io) {
            for i in 0..3 {
                assert_eq!(io[i].sensed, truth[i]);
                assert_eq!(io[i].commanded, Some(applied[i]));
            }
        }
        assert!(c.io[..c.io.len() - 1].iter().all(|(_, io)| io.iter().all(|r| r.status == IoStatus::Continuous)));
    }
}
