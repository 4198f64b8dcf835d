//! One sail's controller process: subscribes to the plant's state,
//! computes its control with the formation law, publishes it back.

use super::ipc::IpcSailPort;
use super::plant::{LoopHooks, NoHooks};
use super::transport::SailPort;
use super::{LoopError, catch_termination, termination_requested};
use crate::clock::Clock;
use crate::control::Controller;
use crate::inject::{Injector, SailFault};
use crate::model::SailState;
use crate::msg::{FLAG_FINAL, FLAG_STOP, SailControl};
use nalgebra::Vector3;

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

/// A readable name for the sails a process plays: "sail 3", "sails 0–5".
#[must_use]
pub fn sails_label(sails: &[usize]) -> String {
    match sails {
        [one] => format!("sail {one}"),
        [first, .., last] if sails.windows(2).all(|w| w[1] == w[0] + 1) => format!("sails {first}–{last}"),
        _ => format!("sails {}", sails.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")),
    }
}

/// Run the sail process over iceoryx2 until the plant says stop.
///
/// # Errors
/// A protocol mismatch, a missing or dead plant, an iceoryx2 failure.
pub fn run_sail<C: Controller>(o: &SailOptions, controller: &C) -> Result<SailReport, LoopError> {
    run_sail_with(o, controller, &mut NoHooks)
}

/// [`run_sail`] with hooks (called after every state answered).
///
/// # Errors
/// As [`run_sail`].
pub fn run_sail_with<C: Controller>(
    o: &SailOptions,
    controller: &C,
    hooks: &mut impl LoopHooks,
) -> Result<SailReport, LoopError> {
    catch_termination();
    let label = sails_label(&o.sails);
    match IpcSailPort::connect(&o.run_id, &o.sails, &label, o.connect_timeout_s)? {
        Some(mut port) => sail_loop(&mut port, o, controller, hooks),
        None => Ok(SailReport { controls: 0 }),
    }
}

/// The sail loop, over any transport. One process may play several sails
/// (`loop.sail_processes = "one"`): it reads each state once, computes
/// every hosted sail's control from it (one context per tick), sends each
/// on its own channel and notifies the plant once per tick, and before an
/// injected delay so that the controls already sent are seen on time.
///
/// # Errors
/// A protocol mismatch, a missing or dead plant, a transport failure.
pub fn sail_loop<P: SailPort, C: Controller>(
    port: &mut P,
    o: &SailOptions,
    controller: &C,
    hooks: &mut impl LoopHooks,
) -> Result<SailReport, LoopError> {
    let label = sails_label(&o.sails);
    let mut states: Vec<SailState> = Vec::with_capacity(crate::msg::MAX_SAILS);
    let mut seqs = vec![0_u64; o.sails.len()];
    let mut last_seq = u64::MAX;
    // The plant may republish a state (lockstep, after a restart): answer
    // each (tick, flags) once.
    let mut answered: Option<(u64, u32)> = None;
    let mut last_rx_ns = port.clock().now_ns();
    let mut report = SailReport { controls: 0 };
    loop {
        let newest = port.next_state()?;
        if termination_requested() {
            return Ok(report);
        }
        let now = port.clock().now_ns();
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
        report.controls += answer(port, o, controller, &st, &states, &mut seqs)?;
        hooks.tick(st.tick);
    }
}

/// Compute and send the control of every sail this process plays for
/// state `st` (whose `states` are decoded), with the injected faults;
/// notify the plant. Returns how many controls were sent.
fn answer<P: SailPort, C: Controller>(
    port: &mut P,
    o: &SailOptions,
    controller: &C,
    st: &crate::msg::PlantState,
    states: &[SailState],
    seqs: &mut [u64],
) -> Result<u64, LoopError> {
    let applied = st.flags & FLAG_FINAL == 0;
    let mut sent = 0;
    let ctx = (!o.trivial).then(|| controller.context(st.t_sim_s));
    let mut unsent = false;
    for (slot, &sail) in o.sails.iter().enumerate() {
        // Injected faults (never on the final state, which is not applied).
        let fault = match &o.injector {
            Some(inj) if applied => inj.sail_fault(st.tick, sail),
            _ => SailFault::Answer { delay_ns: 0 },
        };
        if matches!(fault, SailFault::Crash | SailFault::Freeze | SailFault::Dropout) {
            continue;
        }
        let t_recv_ns = port.clock().now_ns();
        let u = match &ctx {
            None => Vector3::zeros(),
            Some(ctx) => controller.control(ctx, sail, states),
        };
        if let SailFault::Answer { delay_ns } = fault
            && delay_ns > 0
        {
            // The injected extra compute time; what was sent before it
            // is announced first.
            if unsent {
                port.notify()?;
                unsent = false;
            }
            port.clock().sleep_ns(delay_ns);
        }
        if fault == SailFault::DropReply {
            continue;
        }
        let t_send_ns = port.clock().now_ns();
        let msg = SailControl {
            version: o.wire_version,
            sail: sail as u32,
            tick: st.tick,
            seq: seqs[slot],
            t_recv_ns,
            t_send_ns,
            compute_ns: t_send_ns - t_recv_ns,
            accel_m_s2: [u.x, u.y, u.z],
        };
        seqs[slot] += 1;
        if let Some(m) = o.misbehave {
            let mut bad = msg;
            match m {
                Misbehave::Nan => bad.accel_m_s2[1] = f64::NAN,
                Misbehave::Huge => bad.accel_m_s2 = [1e3, 0.0, 0.0],
                Misbehave::WrongTick => bad.tick += 1000,
                Misbehave::WrongSail => bad.sail += 1,
                Misbehave::Duplicate => {}
            }
            port.send(slot, &bad)?;
        }
        port.send(slot, &msg)?;
        unsent = true;
        sent += 1;
    }
    if unsent {
        port.notify()?;
    }
    Ok(sent)
}
