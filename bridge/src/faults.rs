//! The link's injected faults (`[network]`, `sailtow::inject::network`),
//! applied on the plant host to both directions: each state on its way
//! out, each control on its way in, gets its verdict (lost, delayed,
//! duplicated, held for reordering, lost to the outage; in lockstep a lost
//! message is re-sent) and waits in a delay line until it is due. Every
//! event is a faults.csv row (`net_*`) and a count in summary.json
//! (`link.faults`).

use sailtow::clock::TimerFd;
use sailtow::inject::network::{
    DelayLine, Direction, LinkFaults, NetCounts, NetEvent, OutageWindow, ReorderHold, control_seq, state_seq,
};
use sailtow::link::frame::{ControlFrame, StateFrame};
use sailtow::msg::FLAG_STOP;

/// Messages a delay line holds at most (per direction).
const LINE_CAPACITY: usize = 16_384;

/// A message on its way, with the delays its verdict drew.
#[derive(Clone, Copy)]
struct Pending<T: Copy> {
    msg: T,
    delay_ns: u64,
    duplicate_ns: Option<u64>,
}

/// The delay lines and the fault model.
pub struct Link {
    model: LinkFaults,
    t0_ns: u64,
    outage: Option<OutageWindow>,
    states: DelayLine<StateFrame>,
    controls: DelayLine<ControlFrame>,
    hold_states: ReorderHold<Pending<StateFrame>>,
    hold_controls: ReorderHold<Pending<ControlFrame>>,
    timer: TimerFd,
    armed_ns: u64,
    counts: NetCounts,
    rows: Vec<String>,
    overflow: u64,
}

impl Link {
    /// The link of scenario `s`, started at `t0_ns`.
    pub fn new(s: &sailtow::scenario::Scenario, t0_ns: u64) -> std::io::Result<Self> {
        let model = LinkFaults::new(s);
        Ok(Self {
            hold_states: model.reorder_hold(),
            hold_controls: model.reorder_hold(),
            model,
            t0_ns,
            outage: None,
            states: DelayLine::new(LINE_CAPACITY),
            controls: DelayLine::new(LINE_CAPACITY),
            timer: TimerFd::periodic(u64::MAX / 2, 0)?,
            armed_ns: u64::MAX / 2,
            counts: NetCounts::default(),
            rows: Vec::new(),
            overflow: 0,
        })
    }

    pub fn timer_fd(&self) -> i32 {
        self.timer.raw_fd()
    }

    fn log(&mut self, tick: u64, who: &str, e: NetEvent, value: f64) {
        self.counts.add(e);
        self.rows.push(format!("{tick},{who},{},{value}\n", e.kind()));
    }

    /// A state leaves for the sail host at `now_ns`.
    pub fn outgoing(&mut self, sf: StateFrame, now_ns: u64) {
        let t = now_ns.saturating_sub(self.t0_ns);
        let tick = sf.state.tick;
        // The first state of tick outage_at_tick or later: a late relay
        // takes only the newest state (the subscriber keeps one), so that
        // very tick's may never leave this host.
        if self.outage.is_none() && self.model.outage_tick().is_some_and(|t0| tick >= t0) {
            self.outage = self.model.outage_window(t);
        }
        let stop = sf.state.flags & FLAG_STOP != 0;
        if stop {
            // The STOP state ends the run on the sail host: never faulted
            // (a realtime loss would leave the sails to their peer timeout).
            if let Some(q) = self.hold_states.take() {
                self.send_state(now_ns, q);
            }
            self.push_state(now_ns, sf);
            self.rearm();
            return;
        }
        let v = self.model.verdict(Direction::State, state_seq(tick), t, self.outage);
        for (e, value) in v.events() {
            self.log(tick, "plant", e, value);
        }
        if !v.delivered() {
            if let Some(r) = self.model.resend(&v, t, self.outage) {
                let (e, value) = r.event(t);
                self.log(tick, "plant", e, value);
                self.push_state(self.t0_ns + r.send_at_ns + r.delay_ns, sf);
            }
            return;
        }
        let p = Pending { msg: sf, delay_ns: v.delay_ns, duplicate_ns: v.duplicate_delay_ns };
        let offer = self.hold_states.offer(now_ns, p, v.reorder);
        if offer.held {
            self.log(tick, "plant", NetEvent::Reorder, 0.0);
        }
        for q in offer.iter() {
            self.send_state(now_ns, q);
        }
        self.rearm();
    }

    fn send_state(&mut self, now_ns: u64, q: Pending<StateFrame>) {
        self.push_state(now_ns + q.delay_ns, q.msg);
        if let Some(d) = q.duplicate_ns {
            self.push_state(now_ns + d, q.msg);
        }
    }

    fn push_state(&mut self, due_ns: u64, sf: StateFrame) {
        if self.states.push(due_ns, sf).is_err() {
            self.overflow += 1;
        }
    }

    fn push_control(&mut self, due_ns: u64, cf: ControlFrame) {
        if self.controls.push(due_ns, cf).is_err() {
            self.overflow += 1;
        }
    }

    /// A control came from the sail host at `t_rx_ns` (when Zenoh handed it over).
    pub fn incoming(&mut self, cf: ControlFrame, t_rx_ns: u64) {
        let t = t_rx_ns.saturating_sub(self.t0_ns);
        let (tick, sail) = (cf.control.tick, cf.control.sail as usize);
        let who = sail.to_string();
        let v = self.model.verdict(Direction::Control, control_seq(tick, sail), t, self.outage);
        for (e, value) in v.events() {
            self.log(tick, &who, e, value);
        }
        if !v.delivered() {
            if let Some(r) = self.model.resend(&v, t, self.outage) {
                let (e, value) = r.event(t);
                self.log(tick, &who, e, value);
                self.push_control(self.t0_ns + r.send_at_ns + r.delay_ns, cf);
            }
            return;
        }
        let p = Pending { msg: cf, delay_ns: v.delay_ns, duplicate_ns: v.duplicate_delay_ns };
        let offer = self.hold_controls.offer(t_rx_ns, p, v.reorder);
        if offer.held {
            self.log(tick, &who, NetEvent::Reorder, 0.0);
        }
        for q in offer.iter() {
            self.push_control(t_rx_ns + q.delay_ns, q.msg);
            if let Some(d) = q.duplicate_ns {
                self.push_control(t_rx_ns + d, q.msg);
            }
        }
        self.rearm();
    }

    /// Every state due by `now_ns`.
    pub fn due_states(&mut self, now_ns: u64, mut f: impl FnMut(&StateFrame)) {
        let _ = self.timer.expirations();
        if let Some(q) = self.hold_states.release_due(now_ns) {
            self.send_state(now_ns, q);
        }
        while let Some(sf) = self.states.pop_due(now_ns) {
            f(&sf);
        }
        self.rearm();
    }

    /// Every control due by `now_ns`, with the time it arrives (T4: when
    /// Zenoh handed it over plus its injected delay; the due time).
    pub fn due_controls(&mut self, now_ns: u64, mut f: impl FnMut(ControlFrame, u64)) {
        if let Some(q) = self.hold_controls.release_due(now_ns) {
            self.push_control(now_ns + q.delay_ns, q.msg);
        }
        while let Some(due) = self.controls.next_due_ns().filter(|d| *d <= now_ns) {
            if let Some(cf) = self.controls.pop_due(now_ns) {
                f(cf, due);
            }
        }
        self.rearm();
    }

    /// Arm the timer at the earliest due time (a delay line's head or a hold's release).
    fn rearm(&mut self) {
        let next = [
            self.states.next_due_ns(),
            self.controls.next_due_ns(),
            self.hold_states.next_release_ns(),
            self.hold_controls.next_release_ns(),
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(u64::MAX / 2);
        if next != self.armed_ns && self.timer.arm_once(next).is_ok() {
            self.armed_ns = next;
        }
    }

    /// summary.json's `link.faults`.
    pub fn counts(&self) -> serde_json::Value {
        serde_json::json!({
            "active": self.model.is_active(),
            "counts": self.counts,
            "outage": self.outage.map(|w| serde_json::json!({
                "start_s": w.start_ns as f64 / 1e9,
                "end_s": w.end_ns as f64 / 1e9,
            })),
            "delay_line_overflow": self.overflow,
        })
    }

    /// faults.csv rows (`tick,sail,kind,value`), in the order they happened.
    pub fn csv_rows(&self) -> &[String] {
        &self.rows
    }
}
