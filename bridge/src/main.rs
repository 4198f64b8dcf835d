//! `sailtow-bridge`: sailtow's cross-host link (docs/ICD.md "Across hosts").
//!
//! Two of these relay the ICD's iceoryx2 services between two hosts over
//! Zenoh (plain TCP, peer to peer, no scouting):
//!
//! - `sailtow-bridge plant` runs on the plant's host, started by
//!   `sailtow run --remote-sails LIST --listen tcp/ADDR:PORT`. There it is
//!   an ordinary ICD client playing the remote sails: it subscribes to the
//!   state and, once the sail host has said hello, takes their control
//!   publishers. It stamps each state it sends (T1), each control it
//!   receives (T4), estimates the clock offset from those and the sail
//!   host's stamps (T2, T3), and writes link.json into the run folder.
//!   The `[network]` faults are injected here, in both directions.
//! - `sailtow-bridge sails` runs on the sail host, started by `sailtow sails
//!   --connect tcp/HOST:PORT`. There it stands in for the plant: it creates
//!   the state services and the remote sails' control services with the
//!   plant's own settings, so the sail processes there (or a Python sail)
//!   speak docs/ICD.md unchanged. Each state is published to them from
//!   Zenoh's callback (a thread-safe `StateRelay`), not from the bridge's
//!   thread: one wake-up fewer per tick.
//!
//! Each waits on one epoll set (its iceoryx2 listener, an eventfd that
//! Zenoh's callbacks write, the fault delay line's timerfd) with a 10 ms
//! poll behind it.

mod faults;
mod floor;
mod inbridge;
mod report;
mod zsession;

use clap::{Parser, Subcommand};
use crossbeam_channel::{Receiver, Sender};
use sailtow::cli::sim::ScenarioArgs;
use sailtow::clock::{Clock, Epoll, Monotonic};
use sailtow::link::clock_sync::ClockSync;
use sailtow::link::frame::{self, ControlFrame, Frame, StateFrame};
use sailtow::msg::{FLAG_STOP, PlantState, SailControl, WIRE_VERSION};
use sailtow::node::LoopError;
use sailtow::node::ipc::{IpcPlantPort, IpcSailPort, StateRelay};
use sailtow::node::transport::{PlantPort, SailSend};
use std::path::PathBuf;
use std::process::ExitCode;
use zenoh::Wait;

/// Exit status when the peer host left and `[supervision] on_sail_exit`
/// says stop.
const PEER_LOST_EXIT_CODE: u8 = 8;
/// How long a bridge keeps relaying after it relayed STOP [ns].
const LINGER_NS: u64 = 500_000_000;
/// The sail host's hello, repeated until the first state comes [ns].
const HELLO_EVERY_NS: u64 = 100_000_000;
/// Ticks whose state stamps the sail host keeps (a control answers one).
const STAMP_RING: usize = 4096;

#[derive(Debug, Parser)]
#[command(
    name = "sailtow-bridge",
    version,
    about = "sailtow's cross-host link over Zenoh (docs/ICD.md, \"Across hosts\")"
)]
struct Cli {
    #[command(subcommand)]
    role: Role,
}

#[derive(Debug, Clone, clap::Args)]
struct Common {
    #[command(flatten)]
    input: ScenarioArgs,
    /// Run id: the ICD's services are under sailtow/<run id>/ on both hosts.
    #[arg(long, value_parser = run_id)]
    run_id: String,
    /// The sails played on the sail host (0-based, e.g. 0,2,4).
    #[arg(long, value_delimiter = ',', num_args = 1, required = true)]
    sails: Vec<usize>,
    /// Exit when the parent process dies (set by `sailtow run` / `sailtow sails`).
    #[arg(long, hide = true)]
    die_with_parent: bool,
}

#[derive(Debug, Subcommand)]
enum Role {
    /// The plant host's end: listen for the sail host, relay its sails.
    Plant {
        #[command(flatten)]
        common: Common,
        /// Listen here only, e.g. tcp/192.168.1.10:7447.
        #[arg(long, value_name = "tcp/ADDR:PORT", value_parser = zsession::endpoint)]
        listen: String,
        /// Run folder: link.json and link_faults.csv go here.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// The sail host's end: connect to the plant host, stand in for the plant.
    Sails {
        #[command(flatten)]
        common: Common,
        /// The plant host's bridge, e.g. tcp/192.168.1.10:7447.
        #[arg(long, value_name = "tcp/HOST:PORT", value_parser = zsession::endpoint)]
        connect: String,
        /// Answer the sails here, from Zenoh's callback, with sailtow's own law
        /// (`sailtow sails --in-bridge`): no sail processes, no iceoryx2.
        #[arg(long)]
        in_bridge: bool,
    },
    /// The link's floor, answering side: a bare Zenoh pong server (for `floor-ping`).
    #[command(hide = true)]
    FloorPong {
        #[arg(long, value_parser = zsession::endpoint)]
        listen: String,
        #[arg(long, default_value_t = 6)]
        replies: usize,
    },
    /// The link's floor, asking side: bare Zenoh round trips with the link's payloads.
    #[command(hide = true)]
    FloorPing {
        #[arg(long, value_parser = zsession::endpoint)]
        connect: String,
        #[arg(long, default_value_t = 10_000)]
        count: u64,
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        #[arg(long, default_value_t = 6)]
        replies: usize,
    },
}

fn run_id(s: &str) -> Result<String, String> {
    sailtow::msg::check_run_id(s).map(|()| s.to_string())
}

/// What Zenoh's callbacks hand the bridge's thread.
enum Inbound {
    /// A frame and when it was handed to us (this host's clock) [ns].
    Frame(Vec<u8>, u64),
    /// The peer host's liveliness token appeared.
    PeerUp,
    /// It went away: the peer's Zenoh session closed (or its lease ran out).
    PeerDown,
    /// The sail host: Zenoh's callback published a state to the sails,
    /// or answered it (`--in-bridge`); STOP when `stop`; `error`: it
    /// could not (with `--in-bridge`, what ended the sails).
    Relayed { stop: bool, error: Option<LoopError> },
}

/// The bridge's failures, each with its exit status.
#[derive(Debug)]
struct Failure {
    code: u8,
    msg: String,
}

impl From<LoopError> for Failure {
    fn from(e: LoopError) -> Self {
        Self { code: e.exit_code(), msg: e.to_string() }
    }
}

fn fail(code: u8, msg: impl Into<String>) -> Failure {
    Failure { code, msg: msg.into() }
}

/// An eventfd the Zenoh callbacks write and the bridge's epoll set reads.
struct EventFd(i32);

impl EventFd {
    fn new() -> std::io::Result<Self> {
        // SAFETY: a plain syscall.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 { Err(std::io::Error::last_os_error()) } else { Ok(Self(fd)) }
    }
    fn signal(&self) {
        let one: u64 = 1;
        // SAFETY: writing 8 bytes to our eventfd.
        unsafe { libc::write(self.0, (&raw const one).cast(), 8) };
    }
    fn drain(&self) {
        let mut n: u64 = 0;
        // SAFETY: reading 8 bytes from our eventfd (non-blocking).
        unsafe { libc::read(self.0, (&raw mut n).cast(), 8) };
    }
}

impl Drop for EventFd {
    fn drop(&mut self) {
        // SAFETY: our descriptor, closed once.
        unsafe { libc::close(self.0) };
    }
}

/// The channel and eventfd the callbacks feed.
fn inbox() -> std::io::Result<(Sender<Inbound>, Receiver<Inbound>, std::sync::Arc<EventFd>)> {
    let (tx, rx) = crossbeam_channel::unbounded();
    Ok((tx, rx, std::sync::Arc::new(EventFd::new()?)))
}

fn main() -> ExitCode {
    sailtow::node::catch_termination();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let (who, r) = match cli.role {
        Role::Plant { common, listen, out } => {
            ("sailtow-bridge plant", setup(&common).and_then(|s| plant(&common, &s, &listen, &out)))
        }
        Role::Sails { common, connect, in_bridge } => {
            ("sailtow-bridge sails", setup(&common).and_then(|s| sails(&common, &s, &connect, in_bridge)))
        }
        Role::FloorPong { listen, replies } => (
            "sailtow-bridge floor-pong",
            floor::pong(&listen, replies, frame::CONTROL_FRAME_BYTES).map_err(zerr("floor")),
        ),
        Role::FloorPing { connect, count, rate_hz, replies } => (
            "sailtow-bridge floor-ping",
            floor::ping(&connect, count, rate_hz, replies, frame::STATE_FRAME_BYTES).map_err(zerr("floor")),
        ),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{who}: error: {}", f.msg);
            ExitCode::from(f.code)
        }
    }
}

/// The scenario, checked against the sails named.
fn setup(c: &Common) -> Result<sailtow::scenario::Scenario, Failure> {
    if c.die_with_parent && !sailtow::clock::die_with_parent() {
        return Err(fail(1, "the parent process is gone before this process started"));
    }
    let s = c.input.load().map_err(|e| fail(2, format!("{e:#}")))?;
    let n = s.sail.count;
    let mut seen = vec![false; n];
    for &i in &c.sails {
        if i >= n {
            return Err(fail(
                2,
                format!("--sails {i}: sail {i} does not exist; sail.count = {n}, so sails are 0 to {}", n - 1),
            ));
        }
        if std::mem::replace(&mut seen[i], true) {
            return Err(fail(2, format!("--sails: sail {i} is listed twice")));
        }
    }
    Ok(s)
}

fn scenario_hash(s: &sailtow::scenario::Scenario) -> u64 {
    u64::from_str_radix(&sailtow::montecarlo::scenario_hash(s), 16).unwrap_or(0)
}

fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> Failure + '_ {
    move |e| fail(1, format!("zenoh: {what}: {e}"))
}

fn io_err(what: &str) -> impl FnOnce(std::io::Error) -> Failure + '_ {
    move |e| fail(1, format!("{what}: {e}"))
}

/// The plant host's end.
fn plant(c: &Common, s: &sailtow::scenario::Scenario, listen: &str, out: &std::path::Path) -> Result<(), Failure> {
    let clock = Monotonic;
    let run = &c.run_id;
    let n = s.sail.count;
    let keys = zsession::Keys::new(run);
    let (tx, rx, efd) = inbox().map_err(io_err("eventfd"))?;
    let session = zsession::open(Some(listen), None).map_err(zerr("open the session"))?;
    let _token = session.liveliness().declare_token(&keys.plant_alive).wait().map_err(zerr("liveliness token"))?;
    let _peer =
        zsession::watch_liveliness(&session, &keys.sails_alive, &tx, &efd).map_err(zerr("liveliness subscriber"))?;
    let _controls = zsession::subscribe(&session, &keys.control, &tx, &efd).map_err(zerr("control subscriber"))?;
    let _hellos = zsession::subscribe(&session, &keys.hello, &tx, &efd).map_err(zerr("hello subscriber"))?;
    let state_pub = zsession::publisher(&session, &keys.state).map_err(zerr("state publisher"))?;
    eprintln!(
        "sailtow-bridge plant: run {run}: listening on {listen} for the sail host of {} (connect within {} s)",
        sailtow::node::sail::sails_label(&c.sails),
        s.run_loop.connect_timeout_s
    );

    let epoll = Epoll::new().map_err(io_err("epoll"))?;
    epoll.add_fd(efd.0).map_err(io_err("epoll: add the eventfd"))?;
    let mut faults = faults::Link::new(s, clock.now_ns()).map_err(io_err("the fault delay line"))?;
    epoll.add_fd(faults.timer_fd()).map_err(io_err("epoll: add the delay timer"))?;
    let mut rep = report::Report::new("plant", listen, &c.sails);
    let mut sync = ClockSync::new(1.0, 4096);
    let mut port: Option<IpcSailPort> = None;
    let mut buf = Vec::with_capacity(frame::STATE_FRAME_BYTES);
    let mut link_seq = 0u64;
    let mut stop_at: Option<u64> = None;
    let t0 = clock.now_ns();
    let connect_ns = (s.run_loop.connect_timeout_s * 1e9) as u64;
    let slot_of = |sail: u32| c.sails.iter().position(|i| *i as u32 == sail);
    let hash = scenario_hash(s);
    let stop_on_loss = s.supervision.on_sail_exit == sailtow::scenario::OnSailExit::Abort;
    let result = loop {
        if let Err(e) = epoll.wait(10) {
            break Err(io_err("epoll wait")(e));
        }
        if sailtow::node::termination_requested() {
            break Ok(());
        }
        efd.drain();
        let now = clock.now_ns();
        let mut notify = false;
        let mut outcome: Option<Result<(), Failure>> = None;
        while let Ok(m) = rx.try_recv() {
            match m {
                // Only the sail host relays states.
                Inbound::Relayed { .. } => {}
                Inbound::PeerUp => {
                    rep.event(now - t0, "peer_up", "the sail host's Zenoh session is up".into());
                }
                Inbound::PeerDown => {
                    let what = format!(
                        "the sail host ({}) left at t = {:.3} s: its Zenoh session closed (killed, or the link broke){}",
                        sailtow::node::sail::sails_label(&c.sails),
                        (now - t0) as f64 / 1e9,
                        if stop_on_loss {
                            "; [supervision] on_sail_exit = \"abort\": ending the run"
                        } else {
                            "; [supervision] on_sail_exit = \"restart\": the run goes on, its controls late, until the sail host comes back"
                        }
                    );
                    eprintln!("sailtow-bridge plant: {what}");
                    rep.peer_lost += 1;
                    rep.event(now - t0, "peer_lost", what.clone());
                    if stop_on_loss && stop_at.is_none() {
                        outcome = Some(Err(fail(PEER_LOST_EXIT_CODE, what)));
                    }
                }
                Inbound::Frame(bytes, t4) => match frame::decode(&bytes) {
                    Err(e) => rep.bad_frame(&e.0),
                    Ok(Frame::Hello(h)) => {
                        if port.is_some() {
                            continue;
                        }
                        if let Err(why) = check_hello(&h, run, n, &c.sails, hash) {
                            outcome = Some(Err(fail(2, why)));
                            break;
                        }
                        rep.event(
                            now - t0,
                            "hello",
                            format!("the sail host has {} connected", sailtow::node::sail::sails_label(&c.sails)),
                        );
                        match IpcSailPort::connect(run, &c.sails, "sailtow-bridge plant", s.run_loop.connect_timeout_s)
                        {
                            Ok(Some(p)) => {
                                if let Err(e) = epoll.add_fd(p.wake_fd()) {
                                    outcome = Some(Err(io_err("epoll: add the state listener")(e)));
                                    break;
                                }
                                port = Some(p);
                            }
                            Ok(None) => outcome = Some(Ok(())),
                            Err(e) => outcome = Some(Err(e.into())),
                        }
                    }
                    Ok(Frame::State(_)) => rep.bad_frame("a state frame came to the plant host"),
                    Ok(Frame::Control(cf)) => faults.incoming(cf, t4),
                },
            }
        }
        if let Some(o) = outcome {
            break o;
        }
        // Controls whose (injected) delay is over reach the plant.
        let now = clock.now_ns();
        if let Some(p) = port.as_mut() {
            let mut send_err = None;
            faults.due_controls(now, |cf, t4| {
                let Some(slot) = slot_of(cf.control.sail) else {
                    rep.bad_frame(&format!("a control of sail {}, which the sail host does not play", cf.control.sail));
                    return;
                };
                let sample = sync.add(cf.t1_ns, cf.t2_ns, cf.t3_ns, t4);
                rep.exchange(cf.t1_ns, cf.t2_ns, cf.t3_ns, t4, sample, sync.current());
                let mut ctl: SailControl = cf.control;
                // The sail's stamps come back on the plant's clock: t_recv
                // corrected by the offset estimate (link.json says how well
                // it is known), t_send the moment the control was published
                // on this host, by which its deadline is judged.
                let theta = sync.current().map_or(0.0, |(o, _)| o);
                ctl.t_recv_ns = (ctl.t_recv_ns as f64 - theta).max(0.0) as u64;
                ctl.t_send_ns = clock.now_ns();
                if let Err(e) = p.send(slot, &ctl) {
                    send_err = Some(e);
                }
                rep.controls_relayed += 1;
                notify = true;
            });
            if let Some(e) = send_err {
                break Err(e.into());
            }
            if notify && let Err(e) = p.notify() {
                break Err(e.into());
            }
            let r = p.take_states(|st: &PlantState| {
                link_seq += 1;
                if st.flags & FLAG_STOP != 0 && stop_at.is_none() {
                    stop_at = Some(clock.now_ns());
                }
                let now = clock.now_ns();
                faults.outgoing(StateFrame { t1_ns: now, link_seq, state: *st }, now);
                Ok(())
            });
            if let Err(e) = r {
                break Err(e.into());
            }
        } else if clock.now_ns() - t0 > connect_ns {
            break Err(fail(
                4,
                format!(
                    "no sail host said hello on {listen} within {} s (loop.connect_timeout_s): start `sailtow sails --connect {listen} --run-id {run}` there",
                    s.run_loop.connect_timeout_s
                ),
            ));
        }
        let mut put_err = None;
        faults.due_states(clock.now_ns(), |sf: &StateFrame| {
            frame::encode_state(sf, &mut buf);
            if let Err(e) = state_pub.put(buf.clone()).wait() {
                put_err = Some(e);
            }
            rep.states_sent += 1;
        });
        if let Some(e) = put_err {
            break Err(zerr("put a state")(e));
        }
        if stop_at.is_some_and(|t| clock.now_ns() - t > LINGER_NS) {
            break Ok(());
        }
    };
    rep.clock = sync.report();
    rep.faults = Some(faults.counts());
    if let Err(e) = rep.write(out, &faults) {
        eprintln!("sailtow-bridge plant: error: cannot write link.json into {}: {e}", out.display());
    }
    drop(port);
    let _ = session.close().wait();
    result
}

/// The sail host's hello against this run.
fn check_hello(h: &frame::Hello, run: &str, n: usize, sails: &[usize], hash: u64) -> Result<(), String> {
    if h.run_id != run {
        return Err(format!("a sail host said hello for run '{}', this is run '{run}'", h.run_id));
    }
    if h.wire_version != WIRE_VERSION {
        return Err(format!("the sail host speaks ICD version {}, this host {WIRE_VERSION}", h.wire_version));
    }
    if h.n_sails as usize != n || h.sails_mask != frame::sails_mask(sails) {
        let theirs: Vec<usize> = (0..64).filter(|i| h.sails_mask & (1 << i) != 0).collect();
        return Err(format!(
            "the sail host plays sails {theirs:?} of {}, this run expects sails {sails:?} of {n} there (give both hosts the same scenario and sail list)",
            h.n_sails
        ));
    }
    if h.scenario_hash != hash {
        return Err(format!(
            "the sail host's scenario (hash {:016x}) is not this run's ({hash:016x}): give both hosts the same scenario file and --set overrides",
            h.scenario_hash
        ));
    }
    Ok(())
}

/// Where the sail host's bridge sends each state.
enum Onward {
    /// To the sail processes on this host, over iceoryx2.
    Relay(Box<StateRelay>),
    /// Answered here (`--in-bridge`).
    InBridge(Box<inbridge::InBridge>),
}

/// The sail host's end.
fn sails(c: &Common, s: &sailtow::scenario::Scenario, connect: &str, in_bridge: bool) -> Result<(), Failure> {
    let clock = Monotonic;
    let run = &c.run_id;
    let n = s.sail.count;
    let keys = zsession::Keys::new(run);
    let label = sailtow::node::sail::sails_label(&c.sails);
    if in_bridge {
        sailtow::cli::sails::refuse_in_bridge(s, &c.sails).map_err(|e| fail(2, e.0))?;
    }
    let (tx, rx, efd) = inbox().map_err(io_err("eventfd"))?;
    let session = zsession::open(None, Some(connect)).map_err(zerr("open the session"))?;
    let control_pub =
        std::sync::Arc::new(zsession::publisher(&session, &keys.control).map_err(zerr("control publisher"))?);
    // The states go to the sails straight from Zenoh's callback (a
    // thread-safe publisher on the services this port makes), so a state
    // wakes the sails, not first this bridge's thread; the controls come
    // back through this thread's epoll set as before. With --in-bridge the
    // callback answers each state itself and puts the controls.
    let (mut port, onward) = if in_bridge {
        (None, Onward::InBridge(Box::new(inbridge::InBridge::new(run, &c.sails, s, control_pub.clone()))))
    } else {
        let port = IpcPlantPort::create_relayed(run, n, &c.sails, &format!("sailtow-bridge-sails-{run}"))?;
        (Some(port), Onward::Relay(Box::new(StateRelay::open(run, &format!("sailtow-bridge-relay-{run}"))?)))
    };
    let onward = std::sync::Mutex::new(onward);
    let _token = session.liveliness().declare_token(&keys.sails_alive).wait().map_err(zerr("liveliness token"))?;
    let _peer =
        zsession::watch_liveliness(&session, &keys.plant_alive, &tx, &efd).map_err(zerr("liveliness subscriber"))?;
    // Per tick (mod STAMP_RING): the tick, T1 and T2 of its newest state.
    let stamps = std::sync::Arc::new(std::sync::Mutex::new(vec![(u64::MAX, 0u64, 0u64); STAMP_RING]));
    let _states = {
        let (tx, efd, stamps) = (tx.clone(), efd.clone(), stamps.clone());
        zsession::subscribe_with(&session, &keys.state, move |bytes, t2| match frame::decode(bytes) {
            Ok(Frame::State(sf)) => {
                let (stop, error) = match onward.lock().as_deref_mut() {
                    Ok(Onward::Relay(relay)) => {
                        if let Ok(mut st) = stamps.lock() {
                            st[(sf.state.tick as usize) % STAMP_RING] = (sf.state.tick, sf.t1_ns, t2);
                        }
                        (sf.state.flags & FLAG_STOP != 0, relay.publish(&sf.state).err())
                    }
                    Ok(Onward::InBridge(b)) => b.answer(&sf, t2),
                    Err(_) => (false, Some(LoopError::Protocol("the state's onward lock is poisoned".into()))),
                };
                let wake = stop || error.is_some();
                let _ = tx.send(Inbound::Relayed { stop, error });
                // This thread learns of the others at its next wake-up
                // (a control, or its poll): no extra wake-up per state.
                if wake {
                    efd.signal();
                }
            }
            Ok(_) => {}
            Err(e) => eprintln!("sailtow-bridge sails: a bad frame from the plant host: {e}"),
        })
        .map_err(zerr("state subscriber"))?
    };
    let hello_pub = zsession::publisher(&session, &keys.hello).map_err(zerr("hello publisher"))?;
    eprintln!(
        "sailtow-bridge sails: run {run}: {label} on this host{}, connecting to the plant host at {connect}",
        if in_bridge { ", answered in this bridge" } else { "" }
    );
    if let Some(port) = port.as_mut() {
        port.wait_connected(run, s.run_loop.connect_timeout_s)?;
    }
    if sailtow::node::termination_requested() {
        return Ok(());
    }
    let epoll = Epoll::new().map_err(io_err("epoll"))?;
    epoll.add_fd(efd.0).map_err(io_err("epoll: add the eventfd"))?;
    if let Some(port) = port.as_ref() {
        epoll.add_fd(port.wake_fd()).map_err(io_err("epoll: add the control listener"))?;
    }
    let mut hello = Vec::new();
    frame::encode_hello(&frame::hello(run, n, &c.sails, scenario_hash(s)), &mut hello);
    let mut buf = Vec::with_capacity(frame::CONTROL_FRAME_BYTES);
    let mut first_state = false;
    let mut last_hello = 0u64;
    let mut stop_at: Option<u64> = None;
    let t0 = clock.now_ns();
    let connect_ns = (s.run_loop.connect_timeout_s * 1e9) as u64;
    // --in-bridge: when the last state came (the sails' own patience,
    // loop.peer_timeout_s), and the injected crash that ended them.
    let mut last_state_ns = t0;
    let mut crashed: Option<Failure> = None;
    let result: Result<(), Failure> = loop {
        let now = clock.now_ns();
        if !first_state {
            if now - last_hello >= HELLO_EVERY_NS {
                if let Err(e) = hello_pub.put(hello.clone()).wait() {
                    break Err(zerr("put the hello")(e));
                }
                last_hello = now;
            }
            if now - t0 > connect_ns {
                break Err(fail(
                    4,
                    format!(
                        "no state came from the plant host at {connect} within {} s (loop.connect_timeout_s): is `sailtow run --remote-sails … --listen {connect} --run-id {run}` running there?",
                        s.run_loop.connect_timeout_s
                    ),
                ));
            }
        }
        if let Err(e) = epoll.wait(10) {
            break Err(io_err("epoll wait")(e));
        }
        if sailtow::node::termination_requested() {
            break Ok(());
        }
        efd.drain();
        let mut outcome = None;
        while let Ok(m) = rx.try_recv() {
            match m {
                Inbound::PeerUp => {}
                Inbound::PeerDown if first_state && stop_at.is_none() => {
                    outcome = Some(Err(fail(
                        3,
                        format!(
                            "the plant host's bridge at {connect} left at t = {:.3} s: its Zenoh session closed (the sails here stop after loop.peer_timeout_s = {} s without a state)",
                            (clock.now_ns() - t0) as f64 / 1e9,
                            s.run_loop.peer_timeout_s
                        ),
                    )));
                }
                Inbound::PeerDown => {}
                Inbound::Relayed { stop, error } => {
                    first_state = true;
                    last_state_ns = clock.now_ns();
                    if stop && stop_at.is_none() {
                        stop_at = Some(clock.now_ns());
                    }
                    match error {
                        None => {}
                        // As a crashed sail process on this host: the run
                        // goes on without its sails' controls.
                        Some(e @ LoopError::InjectedCrash(_)) => {
                            let what = format!("{label}, answered in this bridge: {e}: they answer no more states");
                            eprintln!("sailtow-bridge sails: {what}; the run goes on");
                            crashed = Some(fail(e.exit_code(), what));
                        }
                        Some(e) if in_bridge => {
                            outcome = Some(Err(fail(e.exit_code(), format!("answering a state here ({label}): {e}"))));
                        }
                        Some(e) => outcome = Some(Err(fail(1, format!("relaying a state to the sails here: {e}")))),
                    }
                }
                Inbound::Frame(..) => {}
            }
        }
        if let Some(o) = outcome {
            break o;
        }
        if let Some(port) = port.as_mut() {
            port.consume_wakeups();
            let mut put_err = None;
            let r = port.drain(|_slot, ctl| {
                // Held for the copy only: Zenoh's callback writes the next.
                let at = |s: &Vec<(u64, u64, u64)>| s[(ctl.tick as usize) % STAMP_RING];
                let (tick, t1, t2) = stamps.lock().map_or((u64::MAX, 0, 0), |s| at(&s));
                let (t1, t2) = if tick == ctl.tick { (t1, t2) } else { (0, 0) };
                let cf = ControlFrame { t1_ns: t1, t2_ns: t2, t3_ns: clock.now_ns(), control: *ctl };
                frame::encode_control(&cf, &mut buf);
                if let Err(e) = control_pub.put(buf.clone()).wait() {
                    put_err = Some(e);
                }
                Ok(())
            });
            if let Err(e) = r {
                break Err(e.into());
            }
            if let Some(e) = put_err {
                break Err(zerr("put a control")(e));
            }
        } else if first_state
            && stop_at.is_none()
            && (clock.now_ns() - last_state_ns) as f64 > s.run_loop.peer_timeout_s * 1e9
        {
            // --in-bridge: the controls went onto the link from Zenoh's
            // callback; the plant is gone once no state came for as long
            // as a sail process would wait.
            break Err(LoopError::PlantGone(s.run_loop.peer_timeout_s).into());
        }
        if stop_at.is_some_and(|t| clock.now_ns() - t > LINGER_NS) {
            break Ok(());
        }
    };
    drop(port);
    let _ = session.close().wait();
    match (result, crashed) {
        (Ok(()), Some(c)) => Err(c),
        (r, _) => r,
    }
}
