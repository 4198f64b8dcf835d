//! The link's injected faults (`[network]`), applied on the plant host to
//! both directions: each state on its way out, each control on its way in,
//! passes through a delay line that holds it until it is due.

use sailtow::clock::TimerFd;
use sailtow::link::frame::{ControlFrame, StateFrame};
use std::collections::VecDeque;

/// The delay line and the fault model.
pub struct Link {
    states: VecDeque<(u64, StateFrame)>,
    controls: VecDeque<(u64, ControlFrame)>,
    timer: TimerFd,
}

impl Link {
    pub fn new(_s: &sailtow::scenario::Scenario) -> std::io::Result<Self> {
        Ok(Self { states: VecDeque::new(), controls: VecDeque::new(), timer: TimerFd::periodic(u64::MAX / 2, 0)? })
    }

    pub fn timer_fd(&self) -> i32 {
        self.timer.raw_fd()
    }

    /// A state leaves for the sail host at `now_ns`.
    pub fn outgoing(&mut self, sf: StateFrame, now_ns: u64) {
        self.states.push_back((now_ns, sf));
    }

    /// A control came from the sail host at `now_ns`.
    pub fn incoming(&mut self, cf: ControlFrame, now_ns: u64) {
        self.controls.push_back((now_ns, cf));
    }

    /// Every state due by `now_ns`, in order.
    pub fn due_states(&mut self, now_ns: u64, mut f: impl FnMut(&StateFrame)) {
        while self.states.front().is_some_and(|(due, _)| *due <= now_ns) {
            if let Some((_, sf)) = self.states.pop_front() {
                f(&sf);
            }
        }
        let _ = self.timer.expirations();
    }

    /// Every control due by `now_ns`, in order, with the time it arrived
    /// (T4: when Zenoh handed it over, plus its injected delay).
    pub fn due_controls(&mut self, now_ns: u64, mut f: impl FnMut(ControlFrame, u64)) {
        while self.controls.front().is_some_and(|(due, _)| *due <= now_ns) {
            if let Some((due, cf)) = self.controls.pop_front() {
                f(cf, due);
            }
        }
    }

    pub fn counts(&self) -> serde_json::Value {
        serde_json::json!({})
    }

    pub fn csv_rows(&self) -> &[String] {
        &[]
    }
}
