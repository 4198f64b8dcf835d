//! Faults of the cross-host link (pure): what the relaying process does to
//! each message it carries between the plant's host and the sails' host
//! (`[network]`, config/README.md). The kernel there has no netem, so the
//! relay injects the faults itself, in user space, from these values.
//!
//! Every decision about a message is a function of (`network.seed`, its
//! [`Direction`], its sequence number) alone ([`LinkFaults::verdict`]):
//! never of the order in which messages reach the relay, of the clock or
//! of the other messages. The one input that is time is the message's
//! send time, which only decides whether it falls in the outage window.
//! Time comes in as arguments, in ns since the link started (the caller's
//! clock); nothing here reads a clock.
//!
//! # How the faults compose, for one message
//!
//! 1. **Outage.** A message *sent* in the outage window (from the publish
//!    of the state of tick `outage_at_tick`, or of the first later one the
//!    relay sends when it never got that one, inclusive, for `outage_s`,
//!    exclusive: [`OutageWindow`]) is lost, whatever its direction
//!    (`network.direction` does not apply). A copy already in flight when
//!    the outage starts is still delivered.
//! 2. **Direction.** A message of a direction that `network.direction`
//!    leaves alone is delivered at once: no delay, loss, duplicate or hold.
//! 3. **Loss.** With `loss_probability` the message is lost: nothing of it
//!    is delivered, so it has no duplicate and is not held.
//! 4. **Delivered.** Otherwise its copy arrives `delay_ns` after it leaves
//!    the link's input (a draw of `network.delay`); with
//!    `duplicate_probability` a second copy arrives too, after a delay of
//!    its own (an independent draw); with `reorder_probability` the
//!    message is held before it enters the link, and released right after
//!    the next message of its direction has been sent, so that one
//!    overtakes it ([`ReorderHold`]). Both copies of a held message leave
//!    when it is released. At most one message per direction is held: a
//!    message drawn for a hold while another is held is the one that
//!    releases it, and is not held itself.
//! 5. **Lockstep re-send.** In lockstep a lost message is re-sent
//!    `resend_after_us` after it was lost ([`LinkFaults::resend`]; again
//!    every `resend_after_us` while the outage lasts) and that copy is
//!    delivered with the verdict's `delay_ns`, with no further loss,
//!    duplicate or hold; a held message is released after
//!    `resend_after_us` at the latest (no next message comes in lockstep
//!    until this one is answered). So a lockstep run completes, and
//!    computes what `sim` computes. In realtime a lost message is lost.
//!
//! The draws of one message come from one stream, always in the same
//! order (loss, duplicate, hold, delay, duplicate's delay), so that a
//! probability of one fault changes no other fault's decisions.
//!
//! # faults.csv
//!
//! The relay logs each event as a faults.csv row (tick, sail, kind,
//! value): sail `plant` (none) for a state, the sail for a control; the
//! kinds are [`NetEvent::kind`]: `net_delay` (value: the delay, µs; only
//! when it is > 0), `net_loss`, `net_outage` (value 0), `net_duplicate`
//! (value: the duplicate's delay, µs), `net_reorder` (a message actually
//! held; value 0), `net_resend` (lockstep: value: µs from the loss to the
//! re-send that went through). [`NetCounts`] counts them for summary.json.
//!
//! ```
//! use sailtow::inject::network::{Direction, LinkFaults, state_seq};
//! let s = sailtow::scenario::parse("[network]\nloss_probability = 0.5\n", "net").unwrap();
//! let link = LinkFaults::new(&s);
//! let a: Vec<_> = (0..100).map(|k| link.verdict(Direction::State, state_seq(k), 0, None)).collect();
//! let b: Vec<_> = (0..100).rev().map(|k| link.verdict(Direction::State, state_seq(k), 0, None)).collect();
//! assert!(a.iter().eq(b.iter().rev()), "the same faults, whatever the order of asking");
//! assert!(a.iter().any(|v| v.lost.is_some()) && a.iter().any(|v| v.lost.is_none()));
//! ```

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::scenario::{DelayKind, LoopMode, MAX_DELAY_US, MAX_SAILS, NetworkDirection, Scenario};

/// The direction of a message on the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// A state, plant → sails.
    State,
    /// A control, sails → plant.
    Control,
}

impl Direction {
    /// Both directions.
    pub const ALL: [Self; 2] = [Self::State, Self::Control];

    /// The low bit of a message's stream id.
    const fn bit(self) -> u64 {
        match self {
            Self::State => 0,
            Self::Control => 1,
        }
    }
}

/// The sequence number of the state of tick `tick` on the link: the tick
/// (a republished state is the same message, with the same faults).
#[must_use]
pub const fn state_seq(tick: u64) -> u64 {
    tick
}

/// The sequence number of sail `sail`'s control for tick `tick` on the
/// link: one number per (tick, sail), `tick · MAX_SAILS + sail`.
#[must_use]
pub const fn control_seq(tick: u64, sail: usize) -> u64 {
    tick.wrapping_mul(MAX_SAILS as u64).wrapping_add(sail as u64)
}

/// The id of the stream of draws of message `seq` of direction `dir`:
/// distinct for every (direction, seq < 2^63).
const fn stream_id(dir: Direction, seq: u64) -> u64 {
    (seq << 1) | dir.bit()
}

/// The outage: messages sent at `start_ns <= t < end_ns` are lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutageWindow {
    /// The first instant of the outage: the publish of the state of tick
    /// `network.outage_at_tick` [ns since the link started].
    pub start_ns: u64,
    /// The first instant after it [ns since the link started].
    pub end_ns: u64,
}

impl OutageWindow {
    /// Whether a message sent at `t_ns` is lost to it (start inclusive,
    /// end exclusive).
    #[must_use]
    pub fn contains(&self, t_ns: u64) -> bool {
        self.start_ns <= t_ns && t_ns < self.end_ns
    }
}

/// Why a message was lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossCause {
    /// The `loss_probability` draw.
    Loss,
    /// It was sent during the outage.
    Outage,
}

/// What the link does with one message (the composition rules are in the
/// module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    /// Lost, and why; `None`: delivered.
    pub lost: Option<LossCause>,
    /// The delay of the delivered copy [ns]; of a lost message, the delay
    /// of its lockstep re-send.
    pub delay_ns: u64,
    /// A duplicate copy is also delivered, after this delay [ns] (`None`
    /// for a lost message).
    pub duplicate_delay_ns: Option<u64>,
    /// Held before it enters the link until the next message of its
    /// direction has been sent (`false` for a lost message; see
    /// [`ReorderHold`] for when a hold is refused).
    pub reorder: bool,
}

impl Verdict {
    /// A message the link leaves alone.
    const CLEAN: Self = Self { lost: None, delay_ns: 0, duplicate_delay_ns: None, reorder: false };

    /// Whether a copy is delivered.
    #[must_use]
    pub fn delivered(&self) -> bool {
        self.lost.is_none()
    }

    /// The faults.csv events of this verdict when the message is sent, with
    /// their values: loss or outage (0), or the delay (µs, when > 0) and
    /// the duplicate (its delay, µs). A hold ([`NetEvent::Reorder`]) is
    /// logged by [`ReorderHold::offer`]'s caller, a re-send by [`Resend`].
    pub fn events(&self) -> impl Iterator<Item = (NetEvent, f64)> {
        let us = |ns: u64| ns as f64 / 1e3;
        let rows = match self.lost {
            Some(LossCause::Loss) => [Some((NetEvent::Loss, 0.0)), None],
            Some(LossCause::Outage) => [Some((NetEvent::Outage, 0.0)), None],
            None => [
                (self.delay_ns > 0).then(|| (NetEvent::Delay, us(self.delay_ns))),
                self.duplicate_delay_ns.map(|d| (NetEvent::Duplicate, us(d))),
            ],
        };
        rows.into_iter().flatten()
    }
}

/// When a lost message goes out again (lockstep).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resend {
    /// The re-send that goes through [ns since the link started]: the
    /// first `lost_at + i · resend_after` (i ≥ 1) outside the outage.
    pub send_at_ns: u64,
    /// i: the re-sends it took (those before lost to the outage).
    pub attempts: u64,
    /// The delay of the delivered copy [ns] (the verdict's).
    pub delay_ns: u64,
}

impl Resend {
    /// Its faults.csv event: `net_resend`, valued the wait from the loss to
    /// the re-send that went through [µs].
    #[must_use]
    pub fn event(&self, lost_at_ns: u64) -> (NetEvent, f64) {
        (NetEvent::Resend, self.send_at_ns.saturating_sub(lost_at_ns) as f64 / 1e3)
    }
}

/// The kinds of network event, as faults.csv names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetEvent {
    /// A delivered copy was delayed.
    Delay,
    /// A message was lost (`loss_probability`).
    Loss,
    /// A message was delivered twice.
    Duplicate,
    /// A message was held and overtaken by the next of its direction.
    Reorder,
    /// A message was lost to the outage.
    Outage,
    /// Lockstep: a lost message was re-sent.
    Resend,
}

impl NetEvent {
    /// Every kind, in faults.csv's order of mention.
    pub const ALL: [Self; 6] = [Self::Delay, Self::Loss, Self::Duplicate, Self::Reorder, Self::Outage, Self::Resend];

    /// The word of faults.csv's `kind` column.
    #[must_use]
    pub const fn kind(self) -> &'static str {
        match self {
            Self::Delay => "net_delay",
            Self::Loss => "net_loss",
            Self::Duplicate => "net_duplicate",
            Self::Reorder => "net_reorder",
            Self::Outage => "net_outage",
            Self::Resend => "net_resend",
        }
    }
}

/// What the link did, by kind (the `net_*` rows of faults.csv; for
/// summary.json).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetCounts {
    /// Delivered copies delayed (`net_delay`).
    pub delay: u64,
    /// Messages lost (`net_loss`).
    pub loss: u64,
    /// Messages delivered twice (`net_duplicate`).
    pub duplicate: u64,
    /// Messages held and overtaken (`net_reorder`).
    pub reorder: u64,
    /// Messages lost to the outage (`net_outage`).
    pub outage: u64,
    /// Lost messages re-sent, lockstep (`net_resend`).
    pub resend: u64,
}

impl NetCounts {
    /// Count one event.
    pub fn add(&mut self, e: NetEvent) {
        *self.get_mut(e) += 1;
    }

    /// The count of one kind.
    #[must_use]
    pub fn get(&self, e: NetEvent) -> u64 {
        match e {
            NetEvent::Delay => self.delay,
            NetEvent::Loss => self.loss,
            NetEvent::Duplicate => self.duplicate,
            NetEvent::Reorder => self.reorder,
            NetEvent::Outage => self.outage,
            NetEvent::Resend => self.resend,
        }
    }

    fn get_mut(&mut self, e: NetEvent) -> &mut u64 {
        match e {
            NetEvent::Delay => &mut self.delay,
            NetEvent::Loss => &mut self.loss,
            NetEvent::Duplicate => &mut self.duplicate,
            NetEvent::Reorder => &mut self.reorder,
            NetEvent::Outage => &mut self.outage,
            NetEvent::Resend => &mut self.resend,
        }
    }
}

/// The link's faults of one scenario (`[network]`, and `loop.mode` for the
/// lockstep re-send).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkFaults {
    seed: u64,
    delay: DelayKind,
    delay_us: f64,
    delay_max_us: f64,
    delay_log_sigma: f64,
    loss_probability: f64,
    duplicate_probability: f64,
    reorder_probability: f64,
    direction: NetworkDirection,
    outage_at_tick: u64,
    outage_ns: u64,
    /// Lockstep only: the re-send interval and the longest hold [ns, ≥ 1].
    resend_after_ns: Option<u64>,
}

/// µs → ns, rounded, at least 0.
fn us_to_ns(us: f64) -> u64 {
    (us * 1e3).round().max(0.0) as u64
}

impl LinkFaults {
    /// The link faults of `s`.
    #[must_use]
    pub fn new(s: &Scenario) -> Self {
        let n = &s.network;
        Self {
            seed: n.seed,
            delay: n.delay,
            delay_us: n.delay_us,
            delay_max_us: n.delay_max_us,
            delay_log_sigma: n.delay_log_sigma,
            loss_probability: n.loss_probability,
            duplicate_probability: n.duplicate_probability,
            reorder_probability: n.reorder_probability,
            direction: n.direction,
            outage_at_tick: n.outage_at_tick,
            outage_ns: (n.outage_s * 1e9).round().max(0.0) as u64,
            resend_after_ns: (s.run_loop.mode == LoopMode::Lockstep).then(|| us_to_ns(n.resend_after_us).max(1)),
        }
    }

    /// Whether the link does anything to any message.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.outage_ns > 0
            || self.delay != DelayKind::None
            || self.loss_probability > 0.0
            || self.duplicate_probability > 0.0
            || self.reorder_probability > 0.0
    }

    /// Whether the per-message faults hit direction `dir`.
    #[must_use]
    pub fn hits(&self, dir: Direction) -> bool {
        match (self.direction, dir) {
            (NetworkDirection::Both, _)
            | (NetworkDirection::State, Direction::State)
            | (NetworkDirection::Control, Direction::Control) => true,
            (NetworkDirection::State, Direction::Control) | (NetworkDirection::Control, Direction::State) => false,
        }
    }

    /// The tick whose state's publish starts the outage (`None`: no outage).
    #[must_use]
    pub fn outage_tick(&self) -> Option<u64> {
        (self.outage_ns > 0).then_some(self.outage_at_tick)
    }

    /// The outage window, once the publish time of the state of tick
    /// [`Self::outage_tick`] is known [ns since the link started]; `None`
    /// without an outage.
    #[must_use]
    pub fn outage_window(&self, outage_tick_pub_ns: u64) -> Option<OutageWindow> {
        (self.outage_ns > 0).then(|| OutageWindow {
            start_ns: outage_tick_pub_ns,
            end_ns: outage_tick_pub_ns.saturating_add(self.outage_ns),
        })
    }

    /// Lockstep: the re-send interval and the longest hold [ns]; `None` in
    /// realtime (a lost message is lost, a held one waits for the next).
    #[must_use]
    pub fn resend_after_ns(&self) -> Option<u64> {
        self.resend_after_ns
    }

    /// One delay draw [ns] (lognormal draws clipped to [`MAX_DELAY_US`]).
    fn draw_delay_ns(&self, g: &mut Rng) -> u64 {
        let us = match self.delay {
            DelayKind::None => 0.0,
            DelayKind::Fixed => self.delay_us,
            DelayKind::Uniform => g.uniform_in(self.delay_us, self.delay_max_us),
            DelayKind::Lognormal => (self.delay_us * (self.delay_log_sigma * g.normal()).exp()).min(MAX_DELAY_US),
        };
        us_to_ns(us)
    }

    /// What the link does with message `seq` of direction `dir`, sent at
    /// `t_since_start_ns`, given the outage window if it is known yet (the
    /// composition rules are in the module docs). `seq` must be unique
    /// within its direction and itself deterministic: [`state_seq`],
    /// [`control_seq`].
    #[must_use]
    pub fn verdict(&self, dir: Direction, seq: u64, t_since_start_ns: u64, outage: Option<OutageWindow>) -> Verdict {
        let mut g = Rng::stream(self.seed, stream_id(dir, seq));
        // Always every draw, in this order: one fault's probability moves
        // no other fault's decision.
        let (u_loss, u_dup, u_hold) = (g.uniform(), g.uniform(), g.uniform());
        let delay_ns = self.draw_delay_ns(&mut g);
        let duplicate_delay_ns = self.draw_delay_ns(&mut g);
        let hits = self.hits(dir);
        if outage.is_some_and(|w| w.contains(t_since_start_ns)) {
            let delay_ns = if hits { delay_ns } else { 0 };
            return Verdict { lost: Some(LossCause::Outage), delay_ns, ..Verdict::CLEAN };
        }
        if !hits {
            return Verdict::CLEAN;
        }
        if u_loss < self.loss_probability {
            return Verdict { lost: Some(LossCause::Loss), delay_ns, ..Verdict::CLEAN };
        }
        Verdict {
            lost: None,
            delay_ns,
            duplicate_delay_ns: (u_dup < self.duplicate_probability).then_some(duplicate_delay_ns),
            reorder: u_hold < self.reorder_probability,
        }
    }

    /// Lockstep: when the message of `verdict`, lost at `lost_at_ns`, goes
    /// out again, and the delay of its copy; `None` in realtime or for a
    /// delivered message. Each re-send in the outage is lost too, so the
    /// one that goes through is the first after the outage.
    #[must_use]
    pub fn resend(&self, verdict: &Verdict, lost_at_ns: u64, outage: Option<OutageWindow>) -> Option<Resend> {
        let r = self.resend_after_ns?;
        verdict.lost?;
        let first = lost_at_ns.saturating_add(r);
        let attempts = match outage {
            Some(w) if w.contains(first) => (w.end_ns - lost_at_ns).div_ceil(r),
            _ => 1,
        };
        Some(Resend {
            send_at_ns: lost_at_ns.saturating_add(attempts.saturating_mul(r)),
            attempts,
            delay_ns: verdict.delay_ns,
        })
    }

    /// An empty hold for one direction, with this link's longest hold.
    #[must_use]
    pub fn reorder_hold<T: Copy>(&self) -> ReorderHold<T> {
        ReorderHold::new(self.resend_after_ns)
    }
}

/// A delay line is full: the message could not be queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("network delay line full: {capacity} messages pending, one more due at {due_ns} ns refused")]
pub struct DelayLineFull {
    /// The line's capacity.
    pub capacity: usize,
    /// The due time of the refused message [ns].
    pub due_ns: u64,
}

/// One pending message: due time, then push order (ties leave first in,
/// first out).
#[derive(Debug, Clone, Copy)]
struct Pending<T> {
    due_ns: u64,
    order: u64,
    msg: T,
}

impl<T> Pending<T> {
    fn key(&self) -> (u64, u64) {
        (self.due_ns, self.order)
    }
}

impl<T> PartialEq for Pending<T> {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl<T> Eq for Pending<T> {}

impl<T> PartialOrd for Pending<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Pending<T> {
    /// Reversed, so that the max-heap's top is the earliest due.
    fn cmp(&self, other: &Self) -> Ordering {
        other.key().cmp(&self.key())
    }
}

/// The messages in flight on the link, ordered by due time: a fixed
/// capacity chosen at construction, allocated once (a push, a pop and a
/// peek allocate nothing).
///
/// ```
/// use sailtow::inject::network::DelayLine;
/// let mut line = DelayLine::new(2);
/// line.push(300, 'b').unwrap();
/// line.push(100, 'a').unwrap();
/// assert!(line.push(200, 'c').is_err(), "full");
/// assert_eq!((line.next_due_ns(), line.pop_due(99)), (Some(100), None));
/// assert_eq!((line.pop_due(1000), line.pop_due(1000), line.pop_due(1000)), (Some('a'), Some('b'), None));
/// ```
#[derive(Debug, Clone)]
pub struct DelayLine<T: Copy> {
    heap: BinaryHeap<Pending<T>>,
    capacity: usize,
    pushed: u64,
}

impl<T: Copy> DelayLine<T> {
    /// An empty line for at most `capacity` pending messages.
    #[must_use]
    pub fn new(capacity: usize) -> Self {
        Self { heap: BinaryHeap::with_capacity(capacity), capacity, pushed: 0 }
    }

    /// Queue `msg`, due at `due_ns`.
    ///
    /// # Errors
    /// [`DelayLineFull`] when `capacity` messages are pending; the line is
    /// unchanged (the caller still has `msg`: count it lost).
    pub fn push(&mut self, due_ns: u64, msg: T) -> Result<(), DelayLineFull> {
        if self.heap.len() >= self.capacity {
            return Err(DelayLineFull { capacity: self.capacity, due_ns });
        }
        self.heap.push(Pending { due_ns, order: self.pushed, msg });
        self.pushed += 1;
        Ok(())
    }

    /// The earliest message due at or before `now_ns` (of equal due times,
    /// the first pushed), taken off the line.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<T> {
        if self.heap.peek()?.due_ns <= now_ns { self.heap.pop().map(|p| p.msg) } else { None }
    }

    /// When the earliest pending message is due [ns], if any.
    #[must_use]
    pub fn next_due_ns(&self) -> Option<u64> {
        self.heap.peek().map(|p| p.due_ns)
    }

    /// Pending messages.
    #[must_use]
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether nothing is pending.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// The most messages it holds.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The room its storage has (≥ [`Self::capacity`]; it never grows).
    #[must_use]
    pub fn allocated(&self) -> usize {
        self.heap.capacity()
    }
}

/// What [`ReorderHold::offer`] says to send now, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Offer<T> {
    /// Send these, first to last (none: the offered message is held).
    pub send: [Option<T>; 2],
    /// The offered message is held (a `net_reorder` event).
    pub held: bool,
}

impl<T: Copy> Offer<T> {
    /// The messages to send now, in order.
    pub fn iter(&self) -> impl Iterator<Item = T> {
        self.send.into_iter().flatten()
    }
}

/// The reorder hold of one direction: at most one message, held before it
/// enters the link until the next message of its direction has been sent
/// (and in lockstep `max_hold_ns` at the latest).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReorderHold<T: Copy> {
    held: Option<(u64, T)>,
    max_hold_ns: Option<u64>,
}

impl<T: Copy> ReorderHold<T> {
    /// An empty hold; `max_hold_ns`: release a held message after this long
    /// even if no next message came (`None`: only a next message releases).
    #[must_use]
    pub fn new(max_hold_ns: Option<u64>) -> Self {
        Self { held: None, max_hold_ns }
    }

    /// A delivered message of this direction at `now_ns`, with its
    /// verdict's `reorder`: held (nothing to send), or sent, followed by
    /// the one it releases. A message drawn for a hold while another is
    /// held is sent and releases that one: it is not held itself.
    pub fn offer(&mut self, now_ns: u64, msg: T, reorder: bool) -> Offer<T> {
        match self.held.take() {
            Some((_, h)) => Offer { send: [Some(msg), Some(h)], held: false },
            None if reorder => {
                self.held = Some((now_ns, msg));
                Offer { send: [None, None], held: true }
            }
            None => Offer { send: [Some(msg), None], held: false },
        }
    }

    /// The held message, if its longest hold has passed at `now_ns`.
    pub fn release_due(&mut self, now_ns: u64) -> Option<T> {
        if self.next_release_ns()? <= now_ns { self.take() } else { None }
    }

    /// When the held message is released without a next message [ns].
    #[must_use]
    pub fn next_release_ns(&self) -> Option<u64> {
        let (since, _) = self.held?;
        Some(since.saturating_add(self.max_hold_ns?))
    }

    /// The held message, now (the end of a run, a stop).
    pub fn take(&mut self) -> Option<T> {
        self.held.take().map(|(_, m)| m)
    }

    /// Whether a message is held.
    #[must_use]
    pub fn is_holding(&self) -> bool {
        self.held.is_some()
    }
}

#[cfg(test)]
mod tests;
