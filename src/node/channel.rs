//! The transport over crossbeam channels between threads of one process,
//! and the whole loop on it ([`run_threads`]): the plant's [`run_paced`]
//! on the calling thread, one [`sail_loop`] thread per sail, with metrics,
//! injection and the run folder as over iceoryx2. `sailtow bench`
//! compares it with the processes.
//!
//! The channels keep iceoryx2's semantics: the state channel holds one
//! message and a new one replaces an unread one (safe overflow), a
//! control channel holds 8 per sail and drops the oldest, and a one-slot
//! event channel wakes the plant.

use super::LoopError;
use super::plant::{LoopHooks, NoHooks, PlantOptions, run_paced};
use super::report::Meas;
use super::sail::{SailOptions, sail_loop};
use super::transport::{POLL_NS, PlantPort, SailPort, SailSend};
use crate::clock::{Clock, Monotonic};
use crate::msg::{PlantState, SailControl};
use crate::runfolder::LoopSummary;
use crate::sim::Setup;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError, bounded};
use std::time::Duration;

/// Send with iceoryx2's safe overflow: when the channel is full, the
/// oldest message (taken through `oldest`, a receiver of the same
/// channel) makes room.
fn send_overflowing<T>(tx: &Sender<T>, oldest: &Receiver<T>, mut m: T) {
    for _ in 0..4 {
        match tx.try_send(m) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => return,
            Err(TrySendError::Full(back)) => {
                let _ = oldest.try_recv();
                m = back;
            }
        }
    }
}

/// The plant's side.
pub struct ChannelPlantPort {
    clock: Monotonic,
    /// Per sail process: its state channel (both ends).
    states: Vec<(Sender<PlantState>, Receiver<PlantState>)>,
    /// Per sail: its control channel.
    controls: Vec<Receiver<SailControl>>,
    wake_rx: Receiver<()>,
}

/// One sail process's (thread's) side.
pub struct ChannelSailPort {
    clock: Monotonic,
    state: Receiver<PlantState>,
    /// Per hosted sail: its control channel (both ends).
    controls: Vec<(Sender<SailControl>, Receiver<SailControl>)>,
    wake_tx: Sender<()>,
}

/// The ports of a plant and of one sail process per group of sails
/// (`groups[g]`: the sails process g plays; `n`: all sails).
#[must_use]
pub fn channel_ports(n: usize, groups: &[Vec<usize>]) -> (ChannelPlantPort, Vec<ChannelSailPort>) {
    let (wake_tx, wake_rx) = bounded::<()>(1);
    let ctl: Vec<(Sender<SailControl>, Receiver<SailControl>)> = (0..n).map(|_| bounded(8)).collect();
    let mut states = Vec::with_capacity(groups.len());
    let mut sails = Vec::with_capacity(groups.len());
    for g in groups {
        let (tx, rx) = bounded::<PlantState>(1);
        states.push((tx, rx.clone()));
        sails.push(ChannelSailPort {
            clock: Monotonic,
            state: rx,
            controls: g.iter().map(|i| ctl[*i].clone()).collect(),
            wake_tx: wake_tx.clone(),
        });
    }
    let plant =
        ChannelPlantPort { clock: Monotonic, states, controls: ctl.into_iter().map(|(_, rx)| rx).collect(), wake_rx };
    (plant, sails)
}

impl PlantPort for ChannelPlantPort {
    type Clock = Monotonic;

    fn clock(&self) -> &Monotonic {
        &self.clock
    }

    fn publish(&mut self, state: &PlantState) -> Result<(), LoopError> {
        for (tx, oldest) in &self.states {
            send_overflowing(tx, oldest, *state);
        }
        Ok(())
    }

    fn drain<F: FnMut(usize, &SailControl) -> Result<(), LoopError>>(&mut self, mut f: F) -> Result<(), LoopError> {
        for (i, rx) in self.controls.iter().enumerate() {
            while let Ok(c) = rx.try_recv() {
                f(i, &c)?;
            }
        }
        Ok(())
    }

    fn wait(&mut self, wake_at_ns: Option<u64>) -> Result<(), LoopError> {
        let now = self.clock.now_ns();
        let d = wake_at_ns.map_or(POLL_NS, |at| at.saturating_sub(now).min(POLL_NS));
        let _ = self.wake_rx.recv_timeout(Duration::from_nanos(d));
        while self.wake_rx.try_recv().is_ok() {}
        Ok(())
    }
}

impl SailSend for ChannelSailPort {
    type Clock = Monotonic;

    fn clock(&self) -> &Monotonic {
        &self.clock
    }

    fn send(&mut self, slot: usize, control: &SailControl) -> Result<(), LoopError> {
        let (tx, oldest) = &self.controls[slot];
        send_overflowing(tx, oldest, *control);
        Ok(())
    }

    fn notify(&mut self) -> Result<(), LoopError> {
        let _ = self.wake_tx.try_send(());
        Ok(())
    }
}

impl SailPort for ChannelSailPort {
    fn next_state(&mut self, into: &mut PlantState) -> Result<bool, LoopError> {
        let mut newest = match self.state.recv_timeout(Duration::from_nanos(POLL_NS)) {
            Ok(s) => Some(s),
            Err(RecvTimeoutError::Timeout) => None,
            // The plant's port is gone (it ended without a stop).
            Err(RecvTimeoutError::Disconnected) => return Err(LoopError::PlantGone(0.0)),
        };
        while let Ok(s) = self.state.try_recv() {
            newest = Some(s);
        }
        Ok(newest.map(|s| into.copy_used_from(&s)).is_some())
    }
}

/// The whole loop on threads in this process: `o` as for the plant (its
/// run folder is written), one thread per sail (its faults applied as a
/// sail process applies them), `sail` giving each sail's options.
///
/// # Errors
/// As the plant's loop; a sail thread's error; a thread that panicked.
pub fn run_threads(
    setup: &Setup,
    o: &PlantOptions,
    sail: impl Fn(usize) -> SailOptions,
) -> Result<(LoopSummary, Meas), LoopError> {
    run_threads_with(setup, o, sail, &mut NoHooks)
}

/// [`run_threads`] with hooks for the plant.
///
/// # Errors
/// As [`run_threads`].
pub fn run_threads_with(
    setup: &Setup,
    o: &PlantOptions,
    sail: impl Fn(usize) -> SailOptions,
    hooks: &mut impl LoopHooks,
) -> Result<(LoopSummary, Meas), LoopError> {
    let n = setup.initial.len();
    let groups: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    let (mut plant, sails) = channel_ports(n, &groups);
    std::thread::scope(|scope| {
        let handles: Vec<_> = sails
            .into_iter()
            .enumerate()
            .map(|(i, mut port)| {
                let so = sail(i);
                let controller = &setup.controller;
                scope.spawn(move || sail_loop(&mut port, &so, controller, &mut NoHooks))
            })
            .collect();
        let r = run_paced(&mut plant, setup, o, hooks);
        // The plant sent stop; dropping its port ends any sail still waiting.
        drop(plant);
        let mut sail_error = None;
        for h in handles {
            let e = match h.join() {
                Ok(Ok(_)) => continue,
                Ok(Err(e)) => e,
                Err(_) => LoopError::Ipc { what: "sail thread".into(), detail: "panicked".into() },
            };
            sail_error.get_or_insert(e);
        }
        // The plant's error first: a sail's follows from it.
        let r = r?;
        sail_error.map_or(Ok(r), Err)
    })
}
