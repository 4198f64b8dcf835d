//! One sail's controller process: subscribes to the plant's state,
//! computes its control with the formation law, publishes it back.

use super::ipc::IpcSailPort;
use super::plant::{LoopHooks, NoHooks};
use super::transport::{SailPort, SailSend};
use super::{LoopError, catch_termination, termination_requested};
use crate::clock::Clock;
use crate::control::{Controller, CtrlContext};
use crate::inject::{Injector, SailFault};
use crate::model::SailState;
use crate::msg::{FLAG_FINAL, FLAG_STOP, PlantState, SailControl, WIRE_VERSION};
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
    /// The IPC floor of `sailtow bench`: answer with zero control, no law.
    pub trivial: bool,
    /// The scenario's `[faults]` and dropouts, which this process applies
    /// to itself (None: none).
    pub injector: Option<Injector>,
    /// 0 for the first process of this sail, n after n restarts (an
    /// injected crash happens in the first only).
    pub incarnation: u64,
}

impl SailOptions {
    /// Sails `sails` of run `run_id` of scenario `s`, in their first
    /// process: the scenario's timeouts, `injector`'s faults.
    #[must_use]
    pub fn new(
        run_id: impl Into<String>,
        sails: Vec<usize>,
        s: &crate::scenario::Scenario,
        injector: Injector,
    ) -> Self {
        Self {
            run_id: run_id.into(),
            sails,
            connect_timeout_s: s.run_loop.connect_timeout_s,
            peer_timeout_s: s.run_loop.peer_timeout_s,
            trivial: false,
            injector: Some(injector),
            incarnation: 0,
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
/// (`loop.sail_processes = "one"`): it reads each state once and answers
/// it ([`Answerer::on_state`]).
///
/// # Errors
/// A protocol mismatch, a missing or dead plant, a transport failure.
pub fn sail_loop<P: SailPort, C: Controller>(
    port: &mut P,
    o: &SailOptions,
    controller: &C,
    hooks: &mut impl LoopHooks,
) -> Result<SailReport, LoopError> {
    let mut answerer = Answerer::new(o);
    let mut last_rx_ns = port.clock().now_ns();
    // Until the first state the plant may still be waiting for the other
    // sails to connect (`loop.connect_timeout_s`); then `peer_timeout_s`.
    let mut patience_s = o.connect_timeout_s + o.peer_timeout_s;
    // The newest state (what it carries: the header and its sails).
    let mut st = PlantState::empty();
    loop {
        let came = port.next_state(&mut st)?;
        if termination_requested() {
            return Ok(answerer.report());
        }
        let now = port.clock().now_ns();
        let step = if came { answerer.on_state(port, o, controller, &st)? } else { Step::Old };
        match step {
            Step::Stop => return Ok(answerer.report()),
            Step::Old => {
                if (now - last_rx_ns) as f64 > patience_s * 1e9 {
                    return Err(LoopError::PlantGone(patience_s));
                }
            }
            Step::Repeated | Step::Answered => {
                last_rx_ns = now;
                patience_s = o.peer_timeout_s;
                if step == Step::Answered {
                    hooks.tick(st.tick);
                }
            }
        }
    }
}

/// What a state was to an [`Answerer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Not new: the state last answered or skipped (the same `seq`).
    Old,
    /// New, but its (tick, flags) was answered already: the plant
    /// republished it (lockstep, after a restart).
    Repeated,
    /// Answered: every hosted sail's control sent (or its fault applied).
    Answered,
    /// The plant said stop.
    Stop,
}

/// Answers each state for the sails one process plays: the checks (message
/// version, sails that exist), each (tick, flags) once, the injected
/// faults, the law, the stamps. Fed by [`sail_loop`] from a [`SailPort`],
/// or by the link's bridge straight from Zenoh's callback (`sailtow sails
/// --in-bridge`). Allocates only in [`Answerer::new`].
#[derive(Debug)]
pub struct Answerer {
    states: Vec<SailState>,
    seqs: Vec<u64>,
    last_seq: u64,
    // The plant may republish a state (lockstep, after a restart): answer
    // each (tick, flags) once.
    answered: Option<(u64, u32)>,
    // The law's context for the time the next state should carry, computed
    // once this tick's controls are out (`Controller::context` is a pure
    // function of t): used if the next state has exactly that time, so
    // that the next answer does not wait for it. The last state's time.
    ahead: Option<CtrlContext>,
    last_t_s: Option<f64>,
    // Whether the scenario's faults can touch a hosted sail: if not, each
    // state is answered without asking them.
    faults: bool,
    report: SailReport,
}

impl Answerer {
    /// For the sails of `o`.
    #[must_use]
    pub fn new(o: &SailOptions) -> Self {
        Self {
            states: Vec::with_capacity(crate::msg::MAX_SAILS),
            seqs: vec![0; o.sails.len()],
            last_seq: u64::MAX,
            answered: None,
            ahead: None,
            last_t_s: None,
            faults: o.injector.as_ref().is_some_and(|inj| o.sails.iter().any(|&i| inj.acts_on_sail(i))),
            report: SailReport { controls: 0 },
        }
    }

    /// What was sent so far.
    #[must_use]
    pub fn report(&self) -> SailReport {
        self.report
    }

    /// Answer state `st` for the sails of `o` (the options this answerer
    /// was made for) with `controller`, sending on `port`.
    ///
    /// # Errors
    /// A state of another message version; a sail that does not exist; an
    /// injected crash ([`LoopError::InjectedCrash`]: the process ends, and
    /// so every sail it plays); the transport's failure.
    pub fn on_state<P: SailSend, C: Controller>(
        &mut self,
        port: &mut P,
        o: &SailOptions,
        controller: &C,
        st: &PlantState,
    ) -> Result<Step, LoopError> {
        if st.seq == self.last_seq {
            return Ok(Step::Old);
        }
        self.last_seq = st.seq;
        if st.version != WIRE_VERSION {
            return Err(LoopError::Version(format!(
                "{}: the plant speaks message version {}, this sail speaks version {WIRE_VERSION}: refusing",
                sails_label(&o.sails),
                st.version
            )));
        }
        if st.flags & FLAG_STOP != 0 {
            return Ok(Step::Stop);
        }
        if self.answered == Some((st.tick, st.flags)) {
            return Ok(Step::Repeated);
        }
        self.answered = Some((st.tick, st.flags));
        let injector = o.injector.as_ref().filter(|_| self.faults);
        let applied = st.flags & FLAG_FINAL == 0;
        // An injected crash of any hosted sail ends the process (in its
        // first incarnation only), and so every sail it plays.
        if o.incarnation == 0
            && applied
            && let Some(inj) = injector
            && o.sails.iter().any(|i| inj.crash_due(st.tick, *i))
        {
            return Err(LoopError::InjectedCrash(st.tick));
        }
        let n = (st.n_sails as usize).min(crate::msg::MAX_SAILS);
        if let Some(bad) = o.sails.iter().find(|i| **i >= n) {
            return Err(LoopError::Protocol(format!("sail {bad} does not exist: the plant has {n} sails")));
        }
        self.states.clear();
        for k in 0..n {
            self.states.push(SailState { r_m: Vector3::from(st.pos_m[k]), v_m_s: Vector3::from(st.vel_m_s[k]) });
        }
        let ctx = (!o.trivial).then(|| match self.ahead {
            Some(c) if c.t_s.to_bits() == st.t_sim_s.to_bits() => c,
            _ => controller.context(st.t_sim_s),
        });
        self.report.controls +=
            answer(port, (&o.sails, injector), controller, ctx.as_ref(), st, &self.states, &mut self.seqs)?;
        if ctx.is_some() {
            self.ahead = self.last_t_s.map(|t| controller.context(st.t_sim_s + (st.t_sim_s - t)));
        }
        self.last_t_s = Some(st.t_sim_s);
        Ok(Step::Answered)
    }
}

/// Compute and send the control of every sail this process plays
/// (`sails`) for state `st` (whose `states` are decoded) with the law's
/// context `ctx` at its time (None: the IPC floor, zero controls), with
/// the injected faults (`injector`; None: none can touch these sails);
/// notify the plant. Returns how many controls were sent.
fn answer<P: SailSend, C: Controller>(
    port: &mut P,
    (sails, injector): (&[usize], Option<&Injector>),
    controller: &C,
    ctx: Option<&CtrlContext>,
    st: &crate::msg::PlantState,
    states: &[SailState],
    seqs: &mut [u64],
) -> Result<u64, LoopError> {
    let applied = st.flags & FLAG_FINAL == 0;
    let mut sent = 0;
    let mut unsent = false;
    for (slot, &sail) in sails.iter().enumerate() {
        // Injected faults (never on the final state, which is not applied).
        let fault = match injector {
            Some(inj) if applied => inj.sail_fault(st.tick, sail),
            _ => SailFault::Answer { delay_ns: 0 },
        };
        if matches!(fault, SailFault::Crash | SailFault::Freeze | SailFault::Dropout) {
            continue;
        }
        let t_recv_ns = port.clock().now_ns();
        let u = match ctx {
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
            version: WIRE_VERSION,
            sail: sail as u32,
            tick: st.tick,
            seq: seqs[slot],
            t_recv_ns,
            t_send_ns,
            compute_ns: t_send_ns - t_recv_ns,
            accel_m_s2: [u.x, u.y, u.z],
        };
        seqs[slot] += 1;
        port.send(slot, &msg)?;
        // A lost notification (`faults.lost_notify_sails`): the plant's
        // poll has to find this control.
        let silent = applied && injector.is_some_and(|inj| inj.loses_notify(sail));
        unsent |= !silent;
        sent += 1;
    }
    if unsent {
        port.notify()?;
    }
    Ok(sent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::PlantState;
    use crate::node::mock::MockSailPort;
    use crate::node::testing::{Misbehave, Misbehaving};

    fn options(sails: Vec<usize>) -> (SailOptions, crate::sim::Setup) {
        let s = crate::scenario::parse_with_overrides(crate::scenario::DEFAULT_SCENARIO_TOML, "t", &[]).unwrap();
        let setup = crate::sim::Setup::from_scenario(&s);
        let o = SailOptions {
            run_id: "t".into(),
            sails,
            connect_timeout_s: 1.0,
            peer_timeout_s: 1.0,
            trivial: false,
            injector: None,
            incarnation: 0,
        };
        (o, setup)
    }

    fn state(tick: u64, seq: u64, flags: u32) -> PlantState {
        let mut m = PlantState::empty();
        (m.tick, m.seq, m.flags, m.n_sails) = (tick, seq, flags, 6);
        m
    }

    #[test]
    fn a_state_of_another_message_version_is_refused_naming_both() {
        let mut bad = state(0, 0, 0);
        bad.version = 2;
        let (o, setup) = options(vec![3]);
        let mut port = MockSailPort::new(vec![bad]);
        let e = sail_loop(&mut port, &o, &setup.controller, &mut NoHooks).unwrap_err();
        assert_eq!(e.to_string(), "sail 3: the plant speaks message version 2, this sail speaks version 1: refusing");
        assert_eq!(e.exit_code(), 2);
        assert!(port.sent.is_empty());
    }

    #[test]
    fn each_state_is_answered_once_per_hosted_sail_and_a_republished_one_not_again() {
        let (o, setup) = options(vec![1, 4]);
        // Tick 0, tick 0 republished (new seq), tick 1, the final state, stop.
        let states =
            vec![state(0, 0, 0), state(0, 1, 0), state(1, 2, 0), state(2, 3, FLAG_FINAL), state(2, 4, FLAG_STOP)];
        let mut port = MockSailPort::new(states);
        let r = sail_loop(&mut port, &o, &setup.controller, &mut NoHooks).unwrap();
        assert_eq!(r.controls, 6, "3 states answered × 2 sails");
        let who: Vec<(usize, u32, u64)> = port.sent.iter().map(|(s, c)| (*s, c.sail, c.tick)).collect();
        assert_eq!(who, vec![(0, 1, 0), (1, 4, 0), (0, 1, 1), (1, 4, 1), (0, 1, 2), (1, 4, 2)]);
        assert_eq!(port.notified, 3, "one notification per state");
    }

    #[test]
    fn an_answerer_fed_by_hand_sends_what_the_sail_loop_sends_and_says_what_each_state_was() {
        let (o, setup) = options(vec![0, 3]);
        let mut states = vec![state(0, 0, 0), state(0, 1, 0), state(1, 2, 0), state(1, 2, 0), state(2, 3, FLAG_FINAL)];
        for (k, s) in states.iter_mut().enumerate() {
            s.t_sim_s = 60.0 * s.tick as f64;
            s.pos_m[0] = [100.0 + k as f64, -20.0, 5.0];
            s.pos_m[3] = [-80.0, 40.0 + s.tick as f64, 1.0];
        }
        states.push(state(2, 4, FLAG_STOP));
        let mut looped = MockSailPort::new(states.clone());
        let r = sail_loop(&mut looped, &o, &setup.controller, &mut NoHooks).unwrap();
        let mut fed = MockSailPort::new(Vec::new());
        let mut a = Answerer::new(&o);
        let steps: Vec<Step> = states.iter().map(|s| a.on_state(&mut fed, &o, &setup.controller, s).unwrap()).collect();
        use Step::{Answered, Old, Repeated, Stop};
        assert_eq!(steps, vec![Answered, Repeated, Answered, Old, Answered, Stop]);
        assert_eq!(a.report(), r);
        // The same controls, bit for bit, but for the clock's stamps.
        let what = |p: &MockSailPort| -> Vec<(usize, u32, u64, u64, [u64; 3])> {
            p.sent.iter().map(|(s, c)| (*s, c.sail, c.tick, c.seq, c.accel_m_s2.map(f64::to_bits))).collect()
        };
        assert_eq!(what(&fed), what(&looped));
        assert_eq!(what(&fed).len(), 6);
        assert!(fed.sent.iter().any(|(_, c)| c.accel_m_s2 != [0.0; 3]), "the law ran");
        assert_eq!(fed.notified, looped.notified);
    }

    #[test]
    fn a_misbehaving_port_sends_its_bad_control_first_or_instead() {
        let (o, setup) = options(vec![0]);
        for (mode, sent) in [(Misbehave::Duplicate, 2), (Misbehave::Version(7), 1)] {
            let mut port = Misbehaving::new(MockSailPort::new(vec![state(0, 0, 0), state(0, 1, FLAG_STOP)]), mode);
            let _ = sail_loop(&mut port, &o, &setup.controller, &mut NoHooks).unwrap();
            let inner = port.into_inner();
            assert_eq!(inner.sent.len(), sent, "{mode:?}");
            if let Misbehave::Version(v) = mode {
                assert_eq!(inner.sent[0].1.version, v);
            }
        }
    }
}
