//! One sail's controller process: subscribes to the plant's state,
//! computes its control with the formation law, publishes it back.

use super::{LoopError, catch_termination, create_node, ipc, service_name, termination_requested};
use crate::clock::monotonic_ns;
use crate::control::Controller;
use crate::inject::{Injector, SailFault};
use crate::model::SailState;
use crate::msg::{FLAG_FINAL, FLAG_STOP, PlantState, SailControl, control_event, control_service, state_service};

use iceoryx2::prelude::ServiceName;
use nalgebra::Vector3;
use std::time::Duration;

/// How a sail process is set up.
#[derive(Debug, Clone)]
pub struct SailOptions {
    /// Run id (service names are under `sailtow/<run id>/`).
    pub run_id: String,
    /// Which sails this process plays (one, or all with
    /// `loop.sail_processes = "one"`).
    pub sails: Vec<usize>,
    /// How long to wait for the plant's services [s].
    pub connect_timeout_s: f64,
    /// No state for this long means the plant is gone [s].
    pub peer_timeout_s: f64,
    /// The wire version this process speaks (tests set another to check
    /// that a mismatch is refused).
    pub wire_version: u32,
    /// Send a bad message before every good one (tests of the plant's
    /// message checks).
    pub misbehave: Option<Misbehave>,
    /// The IPC floor of `sailtow bench`: answer with zero control, no law.
    pub trivial: bool,
    /// Called with the tick after every state answered (the allocation test).
    pub on_tick: Option<fn(u64)>,
    /// The scenario's `[faults]` and dropouts, which this process applies
    /// to itself (None: none).
    pub injector: Option<Injector>,
    /// 0 for the first process of this sail, n after n restarts (an
    /// injected crash happens in the first only).
    pub incarnation: u64,
}

/// Bad messages a test sail can send before each good one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Misbehave {
    /// A control with NaN.
    Nan,
    /// A control with a magnitude of 1e3 m/s².
    Huge,
    /// A control for tick + 1000.
    WrongTick,
    /// A control naming another sail.
    WrongSail,
    /// The good control twice.
    Duplicate,
}

impl std::str::FromStr for Misbehave {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "nan" => Ok(Self::Nan),
            "huge" => Ok(Self::Huge),
            "wrong-tick" => Ok(Self::WrongTick),
            "wrong-sail" => Ok(Self::WrongSail),
            "duplicate" => Ok(Self::Duplicate),
            _ => {
                Err(format!("'{s}' is not allowed; expected one of: nan | huge | wrong-tick | wrong-sail | duplicate"))
            }
        }
    }
}

/// What a sail did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SailReport {
    /// Controls published.
    pub controls: u64,
}

/// Poll step of every wait: after it the subscriber is polled even without
/// a wakeup.
const POLL: Duration = Duration::from_millis(10);

/// A readable name for the sails a process plays: "sail 3", "sails 0–5".
#[must_use]
pub fn sails_label(sails: &[usize]) -> String {
    match sails {
        [one] => format!("sail {one}"),
        [first, .., last] if sails.windows(2).all(|w| w[1] == w[0] + 1) => format!("sails {first}–{last}"),
        _ => format!("sails {}", sails.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")),
    }
}

/// One hosted sail's port and counters.
struct Hosted<P> {
    sail: usize,
    ctl_name: ServiceName,
    publisher: P,
    seq: u64,
}

/// Run the sail loop until the plant says stop. One process may play
/// several sails (`loop.sail_processes = "one"`): it reads each state once,
/// computes every hosted sail's control from it (one context per tick),
/// publishes each on its own `control/<i>` service and notifies the plant
/// once per tick, and before an injected delay so that the controls
/// already sent are seen on time.
///
/// # Errors
/// A protocol mismatch, a missing or dead plant, an iceoryx2 failure.
#[allow(clippy::too_many_lines)]
pub fn run_sail<C: Controller>(o: &SailOptions, controller: &C) -> Result<SailReport, LoopError> {
    catch_termination();
    let label = sails_label(&o.sails);
    let ids: Vec<String> = o.sails.iter().map(ToString::to_string).collect();
    let node = create_node(&format!("sailtow-sail-{}-{}", ids.join("-"), o.run_id))?;
    let st_name = service_name(&state_service(&o.run_id))?;
    let ev_name = service_name(&control_event(&o.run_id))?;
    let ctl_names: Vec<ServiceName> =
        o.sails.iter().map(|i| service_name(&control_service(&o.run_id, *i))).collect::<Result<_, _>>()?;
    // The plant creates the services; wait for them (with a deadline).
    let t0 = monotonic_ns();
    let timeout_ns = (o.connect_timeout_s * 1e9) as u64;
    let (state, state_ev, ctls, ctl_ev) = loop {
        let r = (
            node.service_builder(&st_name).publish_subscribe::<PlantState>().open(),
            node.service_builder(&st_name).event().open(),
            ctl_names
                .iter()
                .map(|n| {
                    node.service_builder(n).publish_subscribe::<SailControl>().open().map_err(|e| format!("{n}: {e:?}"))
                })
                .collect::<Result<Vec<_>, String>>(),
            node.service_builder(&ev_name).event().open(),
        );
        match r {
            (Ok(a), Ok(b), Ok(c), Ok(d)) => break (a, b, c, d),
            (a, b, c, d) => {
                if termination_requested() {
                    return Ok(SailReport { controls: 0 });
                }
                if monotonic_ns() - t0 > timeout_ns {
                    let why = [
                        a.err().map(|e| format!("{st_name}: {e:?}")),
                        b.err().map(|e| format!("{st_name} (event): {e:?}")),
                        c.err(),
                        d.err().map(|e| format!("{ev_name} (event): {e:?}")),
                    ];
                    let why: Vec<String> = why.into_iter().flatten().collect();
                    return Err(LoopError::Timeout(format!(
                        "{label}: the plant's services did not appear within {} s ({})",
                        o.connect_timeout_s,
                        why.join("; ")
                    )));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    let sub = ipc(state.subscriber_builder().create(), || format!("subscriber on {st_name}"))?;
    let listener = ipc(state_ev.listener_builder().create(), || format!("listener on {st_name}"))?;
    let mut hosted = Vec::with_capacity(o.sails.len());
    for ((sail, ctl), ctl_name) in o.sails.iter().zip(&ctls).zip(ctl_names) {
        let publisher = ipc(ctl.publisher_builder().create(), || {
            format!("publisher on {ctl_name} (is another process already playing sail {sail}?)")
        })?;
        hosted.push(Hosted { sail: *sail, ctl_name, publisher, seq: 0 });
    }
    let notifier = ipc(ctl_ev.notifier_builder().create(), || format!("notifier on {ev_name}"))?;

    let mut states: Vec<SailState> = Vec::with_capacity(crate::msg::MAX_SAILS);
    let mut last_seq = u64::MAX;
    // The plant may republish a state (lockstep, after a restart): answer
    // each (tick, flags) once.
    let mut answered: Option<(u64, u32)> = None;
    let mut last_rx_ns = monotonic_ns();
    let mut report = SailReport { controls: 0 };
    loop {
        // The listener's own timed wait (µs timeout, no allocation, unlike
        // a WaitSet's), which also drains the wakeups, then poll the
        // subscriber whatever woke us.
        let _ = listener.timed_wait(|_| {}, POLL);
        if termination_requested() {
            return Ok(report);
        }
        let mut newest: Option<PlantState> = None;
        while let Some(s) = ipc(sub.receive(), || format!("receive on {st_name}"))? {
            newest = Some(*s);
        }
        let now = monotonic_ns();
        let Some(st) = newest.filter(|s| s.seq != last_seq) else {
            if (now - last_rx_ns) as f64 > o.peer_timeout_s * 1e9 {
                return Err(LoopError::PlantGone(o.peer_timeout_s));
            }
            continue;
        };
        last_seq = st.seq;
        last_rx_ns = now;
        if st.version != o.wire_version {
            return Err(LoopError::Protocol(format!(
                "{label}: the plant speaks message version {}, this sail speaks version {}: refusing",
                st.version, o.wire_version
            )));
        }
        if st.flags & FLAG_STOP != 0 {
            return Ok(report);
        }
        if answered == Some((st.tick, st.flags)) {
            continue;
        }
        answered = Some((st.tick, st.flags));
        let applied = st.flags & FLAG_FINAL == 0;
        // An injected crash of any hosted sail ends the process (in its
        // first incarnation only), and so every sail it plays.
        if o.incarnation == 0
            && applied
            && let Some(inj) = &o.injector
            && o.sails.iter().any(|i| inj.crash_due(st.tick, *i))
        {
            return Err(LoopError::InjectedCrash(st.tick));
        }
        let n = (st.n_sails as usize).min(crate::msg::MAX_SAILS);
        if let Some(bad) = o.sails.iter().find(|i| **i >= n) {
            return Err(LoopError::Protocol(format!("sail {bad} does not exist: the plant has {n} sails")));
        }
        states.clear();
        for k in 0..n {
            states.push(SailState { r_m: Vector3::from(st.pos_m[k]), v_m_s: Vector3::from(st.vel_m_s[k]) });
        }
        let ctx = (!o.trivial).then(|| controller.context(st.t_sim_s));
        let mut unsent = false;
        for h in &mut hosted {
            // Injected faults (never on the final state, which is not applied).
            let fault = match &o.injector {
                Some(inj) if applied => inj.sail_fault(st.tick, h.sail),
                _ => SailFault::Answer { delay_ns: 0 },
            };
            if matches!(fault, SailFault::Crash | SailFault::Freeze | SailFault::Dropout) {
                continue;
            }
            let t_recv_ns = monotonic_ns();
            let u = match &ctx {
                None => Vector3::zeros(),
                Some(ctx) => controller.control(ctx, h.sail, &states),
            };
            if let SailFault::Answer { delay_ns } = fault
                && delay_ns > 0
            {
                // The injected extra compute time; what was sent before it
                // is announced first.
                if unsent {
                    ipc(notifier.notify(), || format!("notify {ev_name}"))?;
                    unsent = false;
                }
                std::thread::sleep(Duration::from_nanos(delay_ns));
            }
            if fault == SailFault::DropReply {
                continue;
            }
            let t_send_ns = monotonic_ns();
            let msg = SailControl {
                version: o.wire_version,
                sail: h.sail as u32,
                tick: st.tick,
                seq: h.seq,
                t_recv_ns,
                t_send_ns,
                compute_ns: t_send_ns - t_recv_ns,
                accel_m_s2: [u.x, u.y, u.z],
            };
            h.seq += 1;
            if let Some(m) = o.misbehave {
                let mut bad = msg;
                match m {
                    Misbehave::Nan => bad.accel_m_s2[1] = f64::NAN,
                    Misbehave::Huge => bad.accel_m_s2 = [1e3, 0.0, 0.0],
                    Misbehave::WrongTick => bad.tick += 1000,
                    Misbehave::WrongSail => bad.sail += 1,
                    Misbehave::Duplicate => {}
                }
                let sample = ipc(h.publisher.loan_uninit(), || format!("loan on {}", h.ctl_name))?;
                ipc(sample.write_payload(bad).send(), || format!("send on {}", h.ctl_name))?;
            }
            let sample = ipc(h.publisher.loan_uninit(), || format!("loan on {}", h.ctl_name))?;
            ipc(sample.write_payload(msg).send(), || format!("send on {}", h.ctl_name))?;
            unsent = true;
            report.controls += 1;
        }
        if unsent {
            ipc(notifier.notify(), || format!("notify {ev_name}"))?;
        }
        if let Some(f) = o.on_tick {
            f(st.tick);
        }
    }
}
