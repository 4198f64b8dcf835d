//! What a loop sees of its peers, whatever carries the messages: the
//! plant's side ([`PlantPort`]) and a sail process's side ([`SailPort`]).
//!
//! Implementations: iceoryx2 shared memory between processes
//! ([`super::ipc`]), crossbeam channels between threads of one process
//! ([`super::channel`]), and a scripted port on a mock clock for the unit
//! tests of the loop's accounting. A network transport is one more
//! implementation of the same two traits.
//!
//! Every wait ends after at most one poll period ([`POLL_NS`]) even
//! without a wake-up, and the caller then polls: a transport may lose a
//! wake-up (iceoryx2 can, IPC-NOTES.md pitfall 1).

use super::LoopError;
use crate::clock::Clock;
use crate::msg::{PlantState, SailControl};

/// The poll period behind every wait [ns].
pub const POLL_NS: u64 = 10_000_000;

/// The plant's side: publish a state to every sail, take the controls.
pub trait PlantPort {
    /// The clock the port's waits and time stamps use.
    type Clock: Clock;

    /// The clock.
    fn clock(&self) -> &Self::Clock;

    /// Publish `state` to every sail and wake them.
    ///
    /// # Errors
    /// The transport's failure.
    fn publish(&mut self, state: &PlantState) -> Result<(), LoopError>;

    /// Hand every control that came since the last call to `f`, with the
    /// slot (sail index) of the channel it came on.
    ///
    /// # Errors
    /// The transport's failure, or the first error `f` returns.
    fn drain<F: FnMut(usize, &SailControl) -> Result<(), LoopError>>(&mut self, f: F) -> Result<(), LoopError>;

    /// Block until a control may have come, until `wake_at_ns` on the
    /// port's clock (None: no time of its own), or one poll period,
    /// whichever is first; the wake-ups are consumed.
    ///
    /// # Errors
    /// The transport's failure.
    fn wait(&mut self, wake_at_ns: Option<u64>) -> Result<(), LoopError>;

    /// Whether the last `wait(None)` ended by its poll period, with no
    /// wake-up from a sail (false where the transport cannot tell).
    fn last_wait_timed_out(&self) -> bool {
        false
    }

    /// Into `out` (one slot per sail, then the plant's own, then the
    /// machine's): how long each process has waited on a run queue so far
    /// ([`crate::procfs::run_delay_ns`]), and how long the hypervisor took
    /// this machine's CPUs ([`crate::procfs::steal_ns`]) [ns]; None where
    /// it cannot be read. Called when a lockstep stall begins and ends, to
    /// tell scheduling from a lost wake-up (stalls.csv).
    fn run_delays_ns(&mut self, out: &mut [Option<u64>]) {
        out.iter_mut().for_each(|d| *d = None);
    }
}

/// A sail's sending half: send controls, wake the plant. What answering
/// a state needs ([`super::sail::Answerer`]), whether the state came from
/// a [`SailPort`] or was handed in (the link's bridge answers from
/// Zenoh's callback, `sailtow sails --in-bridge`).
pub trait SailSend {
    /// The clock the port's waits and time stamps use.
    type Clock: Clock;

    /// The clock.
    fn clock(&self) -> &Self::Clock;

    /// Send the control of the `slot`-th sail this process plays.
    ///
    /// # Errors
    /// The transport's failure.
    fn send(&mut self, slot: usize, control: &SailControl) -> Result<(), LoopError>;

    /// Wake the plant: controls were sent.
    ///
    /// # Errors
    /// The transport's failure.
    fn notify(&mut self) -> Result<(), LoopError>;
}

/// A sail process's side: take the newest state, send controls.
pub trait SailPort: SailSend {
    /// Wait up to one poll period for a state; the newest that came since
    /// the last call into `into` ([`PlantState::copy_used_from`]: its
    /// header and the sails it carries). False: none came, `into` is as
    /// it was.
    ///
    /// # Errors
    /// The transport's failure.
    fn next_state(&mut self, into: &mut PlantState) -> Result<bool, LoopError>;
}
