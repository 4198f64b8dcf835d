//! The plant's timing accounting, judged by when the controls were sent
//! and seen, never by when the plant looked:
//!
//! - a control is **on time** when the plant saw it before it decided the
//!   tick and, with a deadline, the sail sent it by then (`t_send_ns ≤
//!   deadline_ns`, the same CLOCK_MONOTONIC on one host): a plant that
//!   wakes late is charged to the plant and never makes a late sail look
//!   on time;
//! - every tick stays **in flight** ([`Flights`], the last [`WINDOW`]
//!   ticks) until every control it expected has arrived, on time or not.
//!   Its round trip is then recorded at its true value (last control seen
//!   − state published): the histograms are uncensored. A tick with a
//!   control that never came (within the window) is counted `censored`,
//!   and each such control `lost`; every late control is either `stale`
//!   (it came after its tick was decided) or `lost`, exactly;
//! - with the tick log on, each tick's row goes to `ticks.csv` on a
//!   writer thread once its controls are all in or it leaves the window;
//!   the writer takes the rows in batches, so a row wakes nobody.
//!
//! Nothing here allocates per tick: the window and the row channel are
//! made once.

use super::report::Meas;
use crate::msg::SailControl;
use crate::runfolder::{FileError, TickRow, write_tick_row};
use crate::tick::Counts;
use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use std::path::Path;

/// Ticks kept in flight: a control later than this many ticks is
/// `stale_untracked` (its tick already counted it lost).
pub const WINDOW: usize = 4096;

/// Rows buffered for the tick-log writer; beyond, rows are dropped and
/// counted (`tick_log_dropped`), never waited for.
const TICK_LOG_BUFFER: usize = 1 << 16;

/// How often the tick-log writer takes the rows buffered: at 100 000
/// ticks/s, 1000 rows of [`TICK_LOG_BUFFER`].
const TICK_LOG_EVERY: std::time::Duration = std::time::Duration::from_millis(10);

/// One tick's timing while its controls are awaited.
#[derive(Debug, Clone, Copy)]
struct Flight {
    /// u64::MAX: an empty slot.
    tick: u64,
    scheduled_ns: u64,
    published_ns: u64,
    /// 0: no deadline (lockstep).
    deadline_ns: u64,
    /// Sails due to send (not silent), a bit each.
    expected: u64,
    /// Sails a replay forced silent.
    forced: u64,
    /// Of the expected, those whose control arrived.
    seen: u64,
    last_sent_ns: u64,
    last_seen_ns: u64,
    decided: bool,
    complete: bool,
    /// Its round trip is recorded (every expected control is in).
    recorded: bool,
    late: u64,
}

impl Flight {
    const EMPTY: Self = Self {
        tick: u64::MAX,
        scheduled_ns: 0,
        published_ns: 0,
        deadline_ns: 0,
        expected: 0,
        forced: 0,
        seen: 0,
        last_sent_ns: 0,
        last_seen_ns: 0,
        decided: false,
        complete: false,
        recorded: false,
        late: 0,
    };

    fn all_seen(&self) -> bool {
        self.seen == self.expected
    }
}

/// What a control for an earlier or the current tick is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// In time for the current, undecided tick: apply it.
    OnTime,
    /// Its tick was decided without it, or it was sent after the deadline.
    Stale,
    /// A second control for the same (tick, sail).
    Duplicate,
    /// From a sail that was scheduled to be silent (injected).
    InjectedSilent,
    /// From a sail a replay forced silent.
    ReplayForced,
    /// For a tick older than the window.
    Untracked,
}

/// The ticks in flight, and the tick log.
pub struct Flights {
    ring: Vec<Flight>,
    period_ns: Option<u64>,
    log: Option<TickLog>,
}

struct TickLog {
    tx: Option<Sender<TickRow>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    dropped: u64,
}

impl Flights {
    /// An empty window; `tick_log`: the run folder to write ticks.csv into,
    /// by a thread scheduled as `writer`.
    ///
    /// # Errors
    /// When ticks.csv cannot be created.
    pub fn new(tick_log: Option<&Path>, writer: crate::rt::WriterClass) -> Result<Self, FileError> {
        let log = match tick_log {
            None => None,
            Some(dir) => {
                let mut w = crate::runfolder::create(dir, "ticks.csv")?;
                crate::runfolder::write_tick_header(&mut w)?;
                let (tx, rx): (Sender<TickRow>, Receiver<TickRow>) = bounded(TICK_LOG_BUFFER);
                let thread = std::thread::spawn(move || -> std::io::Result<()> {
                    writer.apply();
                    // The rows are taken in batches, every TICK_LOG_EVERY:
                    // a writer blocked in the channel would be woken by
                    // every row, a futex syscall in the tick thread's
                    // `try_send` and a third runnable thread per tick.
                    loop {
                        std::thread::sleep(TICK_LOG_EVERY);
                        loop {
                            match rx.try_recv() {
                                Ok(row) => write_tick_row(&mut w, &row)?,
                                Err(TryRecvError::Empty) => break,
                                Err(TryRecvError::Disconnected) => return std::io::Write::flush(&mut w),
                            }
                        }
                    }
                });
                Some(TickLog { tx: Some(tx), thread: Some(thread), dropped: 0 })
            }
        };
        Ok(Self { ring: vec![Flight::EMPTY; WINDOW], period_ns: None, log })
    }

    /// The realtime period (the coordinated-omission correction's expected
    /// interval); None in lockstep.
    pub fn set_period(&mut self, period_ns: Option<u64>) {
        self.period_ns = period_ns;
    }

    fn slot(k: u64) -> usize {
        (k % WINDOW as u64) as usize
    }

    /// Tick k's state went out at `published_ns`: it is in flight. The
    /// tick that held its slot leaves the window.
    pub fn open(
        &mut self,
        k: u64,
        (scheduled_ns, published_ns, deadline_ns): (u64, u64, u64),
        (silent, forced): (&[bool], &[bool]),
        counts: &mut Counts,
    ) {
        let i = Self::slot(k);
        if self.ring[i].tick != u64::MAX {
            self.close(i, counts);
        }
        let n = silent.len();
        let all = if n >= 64 { u64::MAX } else { (1_u64 << n) - 1 };
        self.ring[i] = Flight {
            tick: k,
            scheduled_ns,
            published_ns,
            deadline_ns,
            expected: all & !mask(silent),
            forced: mask(forced),
            last_seen_ns: published_ns,
            last_sent_ns: published_ns,
            ..Flight::EMPTY
        };
    }

    /// Control `c` of `sail` (for a tick ≤ the current one), seen now at
    /// `seen_ns`: what it is. At its first arrival, on time or not, its
    /// round trip, one-way time and compute time are recorded.
    pub fn arrival(&mut self, c: &SailControl, sail: usize, seen_ns: u64, meas: &mut Meas) -> Arrival {
        let (t, t_send_ns) = (c.tick, c.t_send_ns);
        let f = &mut self.ring[Self::slot(t)];
        if f.tick != t {
            return Arrival::Untracked;
        }
        let bit = 1_u64 << sail;
        if f.expected & bit == 0 {
            return if f.forced & bit != 0 { Arrival::ReplayForced } else { Arrival::InjectedSilent };
        }
        if f.seen & bit != 0 {
            return Arrival::Duplicate;
        }
        f.seen |= bit;
        f.last_sent_ns = if f.seen == bit { t_send_ns } else { f.last_sent_ns.max(t_send_ns) };
        f.last_seen_ns = f.last_seen_ns.max(seen_ns);
        meas.per_sail[sail].record(seen_ns.saturating_sub(f.published_ns));
        meas.one_way.record(c.t_recv_ns.saturating_sub(f.published_ns));
        meas.compute.record(c.compute_ns);
        if f.decided {
            if f.all_seen() {
                self.record(Self::slot(t), meas);
            }
            return Arrival::Stale;
        }
        if f.deadline_ns != 0 && t_send_ns > f.deadline_ns { Arrival::Stale } else { Arrival::OnTime }
    }

    /// Tick k is decided: `complete` when every expected control was on
    /// time; `late`: the sails whose control was not.
    pub fn decide(&mut self, k: u64, complete: bool, late: &[bool], meas: &mut Meas) {
        let i = Self::slot(k);
        let f = &mut self.ring[i];
        f.decided = true;
        f.complete = complete;
        f.late = mask(late);
        if f.all_seen() {
            self.record(i, meas);
        }
    }

    /// Every expected control of the tick in slot i is in: its round trip,
    /// its row (the slot keeps the tick, so that a later copy is a
    /// duplicate).
    fn record(&mut self, i: usize, meas: &mut Meas) {
        self.ring[i].recorded = true;
        let f = self.ring[i];
        let rtt_ns = f.last_seen_ns - f.published_ns;
        meas.round_trip.record(rtt_ns);
        if let Some(p) = self.period_ns {
            meas.round_trip_co.record_correct(rtt_ns, p);
        } else {
            meas.round_trip_co.record(rtt_ns);
        }
        if f.complete {
            meas.round_trip_complete.record(rtt_ns);
            match self.period_ns {
                Some(p) => meas.round_trip_complete_co.record_correct(rtt_ns, p),
                None => meas.round_trip_complete_co.record(rtt_ns),
            }
        }
        self.log(&f, true);
    }

    /// The tick in slot i leaves the window: if a control never came, the
    /// tick is censored and each missing control lost.
    fn close(&mut self, i: usize, counts: &mut Counts) {
        let f = self.ring[i];
        self.ring[i] = Flight::EMPTY;
        if f.recorded {
            return;
        }
        counts.censored += 1;
        for (j, l) in counts.lost_per_sail.iter_mut().enumerate() {
            if (f.expected & !f.seen) & (1 << j) != 0 {
                *l += 1;
            }
        }
        self.log(&f, false);
    }

    fn log(&mut self, f: &Flight, all_seen: bool) {
        let Some(log) = &mut self.log else { return };
        let row = TickRow {
            tick: f.tick,
            scheduled_ns: (f.deadline_ns != 0).then_some(f.scheduled_ns),
            published_ns: f.published_ns,
            deadline_ns: (f.deadline_ns != 0).then_some(f.deadline_ns),
            last_sent_ns: all_seen.then_some(f.last_sent_ns),
            all_seen_ns: all_seen.then_some(f.last_seen_ns),
            complete: f.complete,
            late_sails: f.late,
        };
        if let Some(tx) = &log.tx
            && tx.try_send(row).is_err()
        {
            log.dropped += 1;
        }
    }

    /// The run is over: every tick still in flight leaves the window, the
    /// tick log is flushed. Returns the rows the log had to drop.
    ///
    /// # Errors
    /// The tick-log writer's error.
    pub fn finish(&mut self, counts: &mut Counts) -> Result<u64, FileError> {
        let mut open: Vec<usize> = (0..WINDOW).filter(|i| self.ring[*i].tick != u64::MAX).collect();
        open.sort_by_key(|i| self.ring[*i].tick);
        for i in open {
            self.close(i, counts);
        }
        let Some(mut log) = self.log.take() else { return Ok(0) };
        log.tx = None;
        let fe = |source| FileError { what: "ticks.csv".into(), source };
        match log.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r.map_err(fe)?,
            Some(Err(_)) => return Err(fe(std::io::Error::other("writer thread panicked"))),
            None => {}
        }
        Ok(log.dropped)
    }
}

/// The bits of the true entries (sail j: bit j).
fn mask(v: &[bool]) -> u64 {
    v.iter().enumerate().filter(|(_, b)| **b).fold(0, |m, (j, _)| m | 1 << j)
}
