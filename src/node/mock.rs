//! A scripted transport on a mock clock: the unit tests of the loop's
//! accounting (deadline, late, missed, on_late) run the real plant loop,
//! deterministically, with no processes and no real time.
//!
//! Each sail answers a state after a scripted delay (or never); time moves
//! only when the plant waits: to the next arrival, its wake time or one
//! poll period, whichever is first, plus a scripted oversleep (a plant
//! that wakes late).

use super::LoopError;
use super::transport::{POLL_NS, PlantPort};
use super::transport::{SailPort, SailSend};
use crate::clock::{Clock, MockClock};
use crate::msg::{FLAG_STOP, PlantState, SailControl, WIRE_VERSION};

/// When sail i answers the state of tick k: after this delay [ns], or never.
pub type Script = Box<dyn FnMut(u64, usize) -> Option<u64>>;

/// The scripted port.
pub struct MockPort {
    clock: MockClock,
    n: usize,
    script: Script,
    /// Oversleep of every wait with a wake time that ends at or after
    /// `.0` [ns]: `.1` [ns], once.
    pub oversleep: Vec<(u64, u64)>,
    /// From a control's send to when the plant can see it [ns].
    pub transit_ns: u64,
    pending: Vec<(u64, usize, SailControl)>,
    /// Every state published, in order.
    pub published: Vec<PlantState>,
}

impl MockPort {
    /// n sails answering as `script` says, on `clock`.
    #[must_use]
    pub fn new(clock: MockClock, n: usize, script: Script) -> Self {
        Self { clock, n, script, oversleep: Vec::new(), transit_ns: 0, pending: Vec::new(), published: Vec::new() }
    }

    /// The control sail i sends for tick k: (1e-7·(k+1), i·1e-8, 0) m/s²,
    /// so that which tick's control was applied shows in the trajectory.
    #[must_use]
    pub fn accel(k: u64, i: usize) -> [f64; 3] {
        [1e-7 * (k + 1) as f64, 1e-8 * i as f64, 0.0]
    }
}

impl PlantPort for MockPort {
    type Clock = MockClock;

    fn clock(&self) -> &MockClock {
        &self.clock
    }

    fn publish(&mut self, state: &PlantState) -> Result<(), LoopError> {
        self.published.push(*state);
        if state.flags & FLAG_STOP != 0 {
            return Ok(());
        }
        let now = self.clock.now_ns();
        for i in 0..self.n {
            if let Some(d) = (self.script)(state.tick, i) {
                let c = SailControl {
                    version: WIRE_VERSION,
                    sail: i as u32,
                    tick: state.tick,
                    seq: state.seq,
                    t_recv_ns: now,
                    t_send_ns: now + d,
                    compute_ns: d,
                    accel_m_s2: Self::accel(state.tick, i),
                };
                self.pending.push((now + d + self.transit_ns, i, c));
            }
        }
        self.pending.sort_by_key(|p| p.0);
        Ok(())
    }

    fn drain<F: FnMut(usize, &SailControl) -> Result<(), LoopError>>(&mut self, mut f: F) -> Result<(), LoopError> {
        let now = self.clock.now_ns();
        while let Some(&(t, i, c)) = self.pending.first() {
            if t > now {
                break;
            }
            self.pending.remove(0);
            f(i, &c)?;
        }
        Ok(())
    }

    fn wait(&mut self, wake_at_ns: Option<u64>) -> Result<(), LoopError> {
        let now = self.clock.now_ns();
        let mut until = now + POLL_NS;
        if let Some(at) = wake_at_ns {
            until = until.min(at);
        }
        if let Some(&(t, _, _)) = self.pending.first() {
            until = until.min(t.max(now));
        }
        if wake_at_ns.is_some()
            && let Some(pos) = self.oversleep.iter().position(|(from, _)| until >= *from)
        {
            until += self.oversleep.remove(pos).1;
        }
        self.clock.set(until);
        Ok(())
    }
}

/// A sail's scripted port: hands out the given states one per wait (a
/// poll period of mock time each), records what is sent.
pub struct MockSailPort {
    clock: MockClock,
    /// States still to hand out, in order.
    pub states: std::collections::VecDeque<PlantState>,
    /// Controls sent.
    pub sent: Vec<(usize, SailControl)>,
    /// Notifications.
    pub notified: usize,
}

impl MockSailPort {
    /// A port that will hand out `states`.
    #[must_use]
    pub fn new(states: Vec<PlantState>) -> Self {
        Self { clock: MockClock::at(1), states: states.into(), sent: Vec::new(), notified: 0 }
    }
}

impl SailSend for MockSailPort {
    type Clock = MockClock;

    fn clock(&self) -> &MockClock {
        &self.clock
    }

    fn send(&mut self, slot: usize, control: &SailControl) -> Result<(), LoopError> {
        self.sent.push((slot, *control));
        Ok(())
    }

    fn notify(&mut self) -> Result<(), LoopError> {
        self.notified += 1;
        Ok(())
    }
}

impl SailPort for MockSailPort {
    fn next_state(&mut self, into: &mut PlantState) -> Result<bool, LoopError> {
        self.clock.advance(POLL_NS);
        Ok(self.states.pop_front().map(|s| into.copy_used_from(&s)).is_some())
    }
}
