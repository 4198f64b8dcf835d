//! When a tick starts and how long the plant waits for its controls: the
//! one place where lockstep and realtime differ.
//!
//! - [`Lockstep`]: a tick starts as soon as the last one ended and waits
//!   until every control is in; a wait without progress for a poll period
//!   is a stall, a sail silent for 100 ms gets the state again (it may have
//!   restarted and missed it), and one silent for `peer_timeout_s` ends the
//!   run.
//! - [`Realtime`]: tick k starts at its slot of a [`Periodic`] schedule
//!   (slots skipped after an overrun are `missed`), and its controls are
//!   due `deadline_fraction` of a period after the slot began.

use super::LoopError;
use super::transport::{POLL_NS, PlantPort};
use crate::clock::{Clock, Periodic};
use crate::tick::Counts;

/// A lockstep wait longer than this without progress is a stall [ns].
pub const STALL_NS: u64 = POLL_NS;
/// In lockstep, publish the state again after this long without progress [ns].
pub const REPUBLISH_NS: u64 = 100_000_000;

/// How a tick began.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickStart {
    /// When it was scheduled to begin (realtime; 0 in lockstep) [ns].
    pub scheduled_ns: u64,
    /// When the plant woke for it [ns].
    pub woke_ns: u64,
    /// The controls are due by then (0: no deadline, lockstep) [ns].
    pub deadline_ns: u64,
}

/// What the collection of a tick's controls should do next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Drain and wait again.
    Wait,
    /// The deadline passed: settle with what came.
    Deadline,
    /// Publish the state again (lockstep: a sail may have missed it).
    Republish,
    /// A sail stayed silent for `peer_timeout_s` (lockstep).
    PeerTimeout,
}

/// When ticks start and how long their controls are awaited.
pub trait Pacing {
    /// Realtime pacing: its period [ns] (the coordinated-omission
    /// correction of the histograms); None in lockstep.
    fn period_ns(&self) -> Option<u64>;

    /// Wait for the next tick to begin. `stale` drains what comes
    /// meanwhile (all of it is for an earlier tick); `stop` says whether
    /// to give up (SIGINT/SIGTERM). None: stopped.
    ///
    /// # Errors
    /// The transport's failure, or `stale`'s.
    fn start<P: PlantPort>(
        &mut self,
        port: &mut P,
        counts: &mut Counts,
        stale: &mut dyn FnMut(&mut P, &mut Counts) -> Result<(), LoopError>,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<TickStart>, LoopError>;

    /// The state went out at `t_pub_ns`: the collection begins.
    fn published(&mut self, t_pub_ns: u64);

    /// One wait for the tick's controls (not all are in yet).
    ///
    /// # Errors
    /// The transport's failure.
    fn wait<P: PlantPort>(&mut self, port: &mut P) -> Result<Next, LoopError>;

    /// After a wait and a drain: `progressed` when a control came.
    fn after_wait(&mut self, now_ns: u64, progressed: bool, counts: &mut Counts) -> Next;
}

/// Lockstep: as fast as the sails answer, never a deadline.
#[derive(Debug, Clone)]
pub struct Lockstep {
    peer_timeout_ns: u64,
    t_pub_ns: u64,
    last_progress_ns: u64,
    republished: u64,
}

impl Lockstep {
    /// A sail silent for `peer_timeout_s` ends the run.
    #[must_use]
    pub fn new(peer_timeout_s: f64) -> Self {
        Self { peer_timeout_ns: (peer_timeout_s * 1e9) as u64, t_pub_ns: 0, last_progress_ns: 0, republished: 0 }
    }
}

impl Pacing for Lockstep {
    fn period_ns(&self) -> Option<u64> {
        None
    }

    fn start<P: PlantPort>(
        &mut self,
        port: &mut P,
        _counts: &mut Counts,
        _stale: &mut dyn FnMut(&mut P, &mut Counts) -> Result<(), LoopError>,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<TickStart>, LoopError> {
        if stop() {
            return Ok(None);
        }
        Ok(Some(TickStart { scheduled_ns: 0, woke_ns: port.clock().now_ns(), deadline_ns: 0 }))
    }

    fn published(&mut self, t_pub_ns: u64) {
        self.t_pub_ns = t_pub_ns;
        self.last_progress_ns = t_pub_ns;
        self.republished = 0;
    }

    fn wait<P: PlantPort>(&mut self, port: &mut P) -> Result<Next, LoopError> {
        port.wait(None)?;
        Ok(Next::Wait)
    }

    fn after_wait(&mut self, now_ns: u64, progressed: bool, counts: &mut Counts) -> Next {
        let quiet_ns = now_ns - self.last_progress_ns;
        if progressed {
            if quiet_ns > STALL_NS {
                counts.stalls += 1;
            }
            counts.max_stall_us = counts.max_stall_us.max(quiet_ns / 1000);
            self.last_progress_ns = now_ns;
        } else if quiet_ns > REPUBLISH_NS * (1 + self.republished) {
            // A restarted sail subscribed after the state went out: publish
            // it again (sails answer each tick once).
            self.republished += 1;
            counts.republished += 1;
            return Next::Republish;
        }
        if now_ns - self.t_pub_ns > self.peer_timeout_ns { Next::PeerTimeout } else { Next::Wait }
    }
}

/// Realtime: a tick per slot of a periodic schedule, controls due by a
/// fraction of the period.
#[derive(Debug, Clone)]
pub struct Realtime {
    schedule: Periodic,
    deadline_ns: u64,
    deadline_offset_ns: u64,
    last_progress_ns: u64,
}

impl Realtime {
    /// Slots every `period_ns` from `t0_ns`; controls due
    /// `deadline_fraction` of a period after a slot begins.
    #[must_use]
    pub fn new(t0_ns: u64, period_ns: u64, deadline_fraction: f64) -> Self {
        Self {
            schedule: Periodic::new(t0_ns, period_ns),
            deadline_ns: 0,
            deadline_offset_ns: (deadline_fraction * period_ns as f64) as u64,
            last_progress_ns: 0,
        }
    }
}

impl Pacing for Realtime {
    fn period_ns(&self) -> Option<u64> {
        Some(self.schedule.period_ns())
    }

    fn start<P: PlantPort>(
        &mut self,
        port: &mut P,
        counts: &mut Counts,
        stale: &mut dyn FnMut(&mut P, &mut Counts) -> Result<(), LoopError>,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<TickStart>, LoopError> {
        loop {
            stale(port, counts)?;
            if stop() {
                return Ok(None);
            }
            let now = port.clock().now_ns();
            let e = self.schedule.expirations(now);
            if e > 0 {
                counts.missed += e - 1;
                let scheduled_ns = self.schedule.last_ns();
                self.deadline_ns = scheduled_ns + self.deadline_offset_ns;
                return Ok(Some(TickStart { scheduled_ns, woke_ns: now, deadline_ns: self.deadline_ns }));
            }
            port.wait(Some(self.schedule.next_ns()))?;
        }
    }

    fn published(&mut self, t_pub_ns: u64) {
        self.last_progress_ns = t_pub_ns;
    }

    fn wait<P: PlantPort>(&mut self, port: &mut P) -> Result<Next, LoopError> {
        if port.clock().now_ns() >= self.deadline_ns {
            return Ok(Next::Deadline);
        }
        port.wait(Some(self.deadline_ns))?;
        Ok(Next::Wait)
    }

    fn after_wait(&mut self, now_ns: u64, progressed: bool, counts: &mut Counts) -> Next {
        if progressed {
            counts.max_stall_us = counts.max_stall_us.max((now_ns - self.last_progress_ns) / 1000);
            self.last_progress_ns = now_ns;
        }
        Next::Wait
    }
}
