//! The library's floor: a minimal plant-and-sails loop written directly on
//! iceoryx2 (`ipc::Service`, the library's own service variant), with
//! sailtow's message types and sizes and the same processes (a plant and
//! one process per sail, or one for all the sails), and nothing else: no dynamics, no control law,
//! no injection, no files but its result, none of `node`'s code. Waits are
//! the cheapest the library allows: poll(2) on the listener's socket, then
//! `Listener::try_wait` (measured: `blocking_wait` makes about twice the
//! syscalls per tick, switching the socket's blocking mode each time), and
//! `clock_nanosleep` on an absolute time for a realtime slot. `sailtow bench` measures it interleaved with the full
//! loop (`library_floor`).
//!
//! Judged the way the plant judges a tick: the round trip is state
//! published → last control seen, for every tick (the floor waits for all
//! of them: nothing is censored); a tick is complete when every control
//! was sent by its deadline.
//!
//! `sailtow-floor run --run-id ID --sails N --ticks K [--rate-hz R]
//! [--one-process] --out DIR` starts the plant and the sails as processes
//! of its own executable (one per sail, or with `--one-process` one for
//! all, as `loop.sail_processes = "one"`) and writes `DIR/floor.json` and
//! `DIR/latency.hlog`.

use crate::clock::{Clock, Monotonic, Periodic};
use crate::measure::{HlogWriter, Percentiles, new_histogram};
use crate::msg::{FLAG_STOP, MAX_SAILS, PlantState, SailControl, WIRE_VERSION};
use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The floor's command line.
#[derive(Debug, Parser)]
#[command(name = "sailtow-floor", about = "The library's floor: a minimal loop directly on iceoryx2")]
pub struct FloorCli {
    #[command(subcommand)]
    role: Role,
}

#[derive(Debug, Clone, clap::Args)]
struct Common {
    /// Run id (service names are under sailtow-floor/<run id>/).
    #[arg(long)]
    run_id: String,
    /// Number of sails, 1 to 32.
    #[arg(long, value_parser = sail_count)]
    sails: usize,
}

#[derive(Debug, Subcommand)]
enum Role {
    /// Start the plant and the sail processes; wait for them.
    Run {
        #[command(flatten)]
        c: Common,
        #[command(flatten)]
        p: PlantArgs,
    },
    /// The plant.
    Plant {
        #[command(flatten)]
        c: Common,
        #[command(flatten)]
        p: PlantArgs,
    },
    /// One sail process, playing the sails named (`--sail` repeated).
    Sail {
        #[command(flatten)]
        c: Common,
        /// Which sail, 0 to 31 (repeat it for one process playing several).
        #[arg(long, required = true, value_parser = sail_index)]
        sail: Vec<usize>,
    },
}

#[derive(Debug, Clone, clap::Args)]
struct PlantArgs {
    /// Ticks to run, 1 to 10^9.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::scenario::MAX_TICKS))]
    ticks: u64,
    /// Realtime rate [Hz], in [1, 100000]; without it, lockstep.
    #[arg(long, value_parser = floor_rate_hz)]
    rate_hz: Option<f64>,
    /// Controls are due this fraction of a period after the slot, in (0, 1].
    #[arg(long, default_value_t = 0.9, value_parser = floor_deadline_fraction)]
    deadline_fraction: f64,
    /// Folder for floor.json and latency.hlog.
    #[arg(long)]
    out: PathBuf,
    /// One sail process for every sail (sailtow's `loop.sail_processes =
    /// "one"`), instead of one process per sail.
    #[arg(long)]
    one_process: bool,
}

/// `--sails`: 1 ..= [`crate::scenario::MAX_SAILS`].
fn sail_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=crate::scenario::MAX_SAILS).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of sails from 1 to {}, got {s}", crate::scenario::MAX_SAILS)),
    }
}

/// `--sail`: 0 ..= [`crate::scenario::MAX_SAILS`] − 1.
fn sail_index(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n < crate::scenario::MAX_SAILS => Ok(n),
        _ => Err(format!("must be a sail index from 0 to {}, got {s}", crate::scenario::MAX_SAILS - 1)),
    }
}

/// `--rate-hz`: [1, 100000] (`loop.rate_hz`'s range).
fn floor_rate_hz(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(r) if r.is_finite() && (1.0..=100_000.0).contains(&r) => Ok(r),
        _ => Err(format!("must be a finite number in [1, 100000], got {s}")),
    }
}

/// `--deadline-fraction`: (0, 1].
fn floor_deadline_fraction(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 && f <= 1.0 => Ok(f),
        _ => Err(format!("must be a finite number in (0, 1], got {s}")),
    }
}

/// floor.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FloorResult {
    /// Ticks run.
    pub ticks: u64,
    /// Sails.
    pub sails: usize,
    /// Realtime rate [Hz] (None: lockstep).
    pub rate_hz: Option<f64>,
    /// Wall time of the tick loop [s].
    pub wall_s: f64,
    /// Ticks per wall second.
    pub ticks_per_s: f64,
    /// Ticks with every control sent by the deadline (lockstep: all).
    pub complete: u64,
    /// Slots skipped after an overrun (realtime).
    pub missed: u64,
    /// State published → last control seen, every tick [µs].
    pub round_trip: Percentiles,
}

fn name(run: &str, what: &str) -> anyhow::Result<ServiceName> {
    ServiceName::new(&format!("sailtow-floor/{run}/{what}")).map_err(|e| anyhow::anyhow!("service name: {e:?}"))
}

/// Block until `l`'s socket is readable, then drain its wake-ups.
fn wait(l: &iceoryx2::port::listener::Listener<ipc::Service>) -> anyhow::Result<()> {
    // SAFETY: reading the number of a descriptor the listener keeps open.
    let fd = unsafe { l.file_descriptor().native_handle() };
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd. 10 ms at most: a lost wake-up costs one
    // poll period (the callers read their subscribers again), never a hang.
    unsafe { libc::poll(&mut p, 1, 10) };
    l.try_wait(|_| {}).map_err(|e| anyhow::anyhow!("try_wait: {e:?}"))?;
    Ok(())
}

fn node(label: &str) -> anyhow::Result<Node<ipc::Service>> {
    // The global configuration too (iceoryx2 falls back to it when it
    // cleans up, and would otherwise search the working directory): the
    // built-in defaults, from an empty file.
    if let Ok(empty) = FilePath::new(b"/dev/null") {
        let _ = Config::setup_global_config_from_file(&empty);
    }
    let n = NodeName::new(label).map_err(|e| anyhow::anyhow!("node name: {e:?}"))?;
    NodeBuilder::new()
        .name(&n)
        .config(&Config::default())
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("node: {e:?}"))
}

macro_rules! ok {
    ($e:expr, $what:expr) => {
        $e.map_err(|e| anyhow::anyhow!("{}: {e:?}", $what))?
    };
}

/// Run the floor's command line.
///
/// # Errors
/// iceoryx2 failures, a sail that does not connect, file errors.
pub fn main(cli: FloorCli) -> anyhow::Result<()> {
    match cli.role {
        Role::Run { c, p } => run(&c, &p),
        Role::Plant { c, p } => plant(&c, &p),
        Role::Sail { c, sail } => sail_loop(&c, &sail),
    }
}

fn run(c: &Common, p: &PlantArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("the floor's executable")?;
    // `--flag=value`: a value that starts with '-' (a folder "-1") stays a value.
    let common = [format!("--run-id={}", c.run_id), format!("--sails={}", c.sails)];
    let mut args: Vec<String> = vec!["plant".into()];
    args.extend(common.iter().cloned());
    args.extend([format!("--ticks={}", p.ticks), format!("--out={}", p.out.display())]);
    args.extend(["--deadline-fraction".into(), p.deadline_fraction.to_string()]);
    if let Some(r) = p.rate_hz {
        args.extend(["--rate-hz".into(), r.to_string()]);
    }
    if p.one_process {
        args.push("--one-process".into());
    }
    let mut plant = std::process::Command::new(&exe).args(&args).spawn().context("start the floor's plant")?;
    let groups: Vec<Vec<usize>> =
        if p.one_process { vec![(0..c.sails).collect()] } else { (0..c.sails).map(|i| vec![i]).collect() };
    let mut sails = Vec::new();
    for g in groups {
        let mut a: Vec<String> = vec!["sail".into()];
        a.extend(common.iter().cloned());
        for i in g {
            a.extend(["--sail".into(), i.to_string()]);
        }
        sails.push(std::process::Command::new(&exe).args(&a).spawn().context("start a floor sail")?);
    }
    let st = plant.wait()?;
    for mut s in sails {
        // A plant that failed never sends STOP: its sails would wait 20 s.
        if !st.success() {
            let _ = s.kill();
        }
        let _ = s.wait();
    }
    if !st.success() {
        bail!("the floor's plant failed: {st}");
    }
    Ok(())
}

/// The floor plant's ports.
struct FloorPlant {
    _node: Node<ipc::Service>,
    state: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, PlantState, ()>,
    ctl: Vec<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, SailControl, ()>>,
    _events: [iceoryx2::service::port_factory::event::PortFactory<ipc::Service>; 2],
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, PlantState, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    subs: Vec<iceoryx2::port::subscriber::Subscriber<ipc::Service, SailControl, ()>>,
}

impl FloorPlant {
    /// The services and ports of run `run` for n sails (one event id).
    fn create(run: &str, n: usize) -> anyhow::Result<Self> {
        let node = node(&format!("floor-plant-{run}"))?;
        let st_name = name(run, "state")?;
        let ev_name = name(run, "control")?;
        let state = ok!(
            node.service_builder(&st_name)
                .publish_subscribe::<PlantState>()
                .max_publishers(1)
                .max_subscribers(n)
                .subscriber_max_buffer_size(1)
                .history_size(0)
                .enable_safe_overflow(true)
                .create(),
            "state service"
        );
        let event = |nm: &ServiceName, notifiers: usize, listeners: usize| {
            node.service_builder(nm)
                .event()
                .max_notifiers(notifiers)
                .max_listeners(listeners)
                .event_id_max_value(0)
                .create()
                .map_err(|e| anyhow::anyhow!("event service {nm}: {e:?}"))
        };
        let state_ev = event(&st_name, 1, n)?;
        let ctl_ev = event(&ev_name, n, 1)?;
        let mut ctl = Vec::with_capacity(n);
        for i in 0..n {
            let svc = ok!(
                node.service_builder(&name(run, &format!("control/{i}"))?)
                    .publish_subscribe::<SailControl>()
                    .max_publishers(1)
                    .max_subscribers(1)
                    .subscriber_max_buffer_size(8)
                    .history_size(0)
                    .enable_safe_overflow(true)
                    .create(),
                "control service"
            );
            ctl.push(svc);
        }
        let publisher = ok!(state.publisher_builder().create(), "publisher");
        let notifier = ok!(state_ev.notifier_builder().create(), "notifier");
        let listener = ok!(ctl_ev.listener_builder().create(), "listener");
        let subs = ctl
            .iter()
            .map(|s| s.subscriber_builder().create())
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))?;
        Ok(Self { _node: node, state, ctl, _events: [state_ev, ctl_ev], publisher, notifier, listener, subs })
    }

    /// Wait (20 s at most) for a publisher on every control service and a
    /// subscriber per sail process (`n`) on the state.
    fn wait_connected(&self, n: usize) -> anyhow::Result<()> {
        let t0 = Monotonic.now_ns();
        while self.ctl.iter().any(|s| s.dynamic_config().number_of_publishers() == 0)
            || self.state.dynamic_config().number_of_subscribers() < n
        {
            if Monotonic.now_ns() - t0 > 20_000_000_000 {
                bail!("floor: the sails did not connect within 20 s");
            }
            Monotonic.sleep_ns(1_000_000);
        }
        Ok(())
    }

    fn publish(&self, m: &PlantState) -> anyhow::Result<()> {
        let sample = ok!(self.publisher.loan_uninit(), "loan");
        ok!(sample.write_payload(*m).send(), "send");
        ok!(self.notifier.notify(), "notify");
        Ok(())
    }

    /// Wait for every sail's control for tick k; (last sent, last seen) [ns].
    fn collect(&self, k: u64, got: &mut [bool]) -> anyhow::Result<(u64, u64)> {
        got.iter_mut().for_each(|g| *g = false);
        let (mut left, mut last_sent, mut last_seen) = (got.len(), 0_u64, 0_u64);
        while left > 0 {
            wait(&self.listener)?;
            for (i, sub) in self.subs.iter().enumerate() {
                while let Some(c) = ok!(sub.receive(), "receive") {
                    if c.tick == k && !got[i] {
                        got[i] = true;
                        left -= 1;
                        last_sent = last_sent.max(c.t_send_ns);
                        last_seen = Monotonic.now_ns();
                    }
                }
            }
        }
        Ok((last_sent, last_seen))
    }
}

fn plant(c: &Common, p: &PlantArgs) -> anyhow::Result<()> {
    let (run, n) = (&c.run_id, c.sails.min(MAX_SAILS));
    let fp = FloorPlant::create(run, n)?;
    fp.wait_connected(if p.one_process { 1 } else { n })?;
    let clock = Monotonic;
    let mut rtt = new_histogram();
    let period_ns = p.rate_hz.map(|r| (1e9 / r).round() as u64);
    let start_wall = clock.wall_now();
    let start = clock.now_ns();
    let mut schedule = period_ns.map(|t| Periodic::new(start + 2_000_000, t));
    let (mut complete, mut missed) = (0_u64, 0_u64);
    let mut got = vec![false; n];
    let mut m = PlantState::empty();
    m.n_sails = n as u32;
    for k in 0..p.ticks {
        let mut deadline_ns = u64::MAX;
        if let (Some(s), Some(t)) = (&mut schedule, period_ns) {
            let mut e = s.expirations(clock.now_ns());
            while e == 0 {
                clock.sleep_until_ns(s.next_ns());
                e = s.expirations(clock.now_ns());
            }
            missed += e - 1;
            deadline_ns = s.last_ns() + (p.deadline_fraction * t as f64) as u64;
        }
        (m.tick, m.seq) = (k, k);
        m.t_pub_ns = clock.now_ns();
        fp.publish(&m)?;
        let (last_sent, last_seen) = fp.collect(k, &mut got)?;
        rtt.saturating_record((last_seen - m.t_pub_ns).max(1));
        if last_sent <= deadline_ns {
            complete += 1;
        }
    }
    let wall_s = (clock.now_ns() - start) as f64 / 1e9;
    m.flags = FLAG_STOP;
    fp.publish(&m)?;
    let r = FloorResult {
        ticks: p.ticks,
        sails: n,
        rate_hz: p.rate_hz,
        wall_s,
        ticks_per_s: p.ticks as f64 / wall_s.max(1e-9),
        complete,
        missed,
        round_trip: Percentiles::of(&rtt),
    };
    write(&p.out, &rtt, start_wall, r)
}

fn write(dir: &Path, rtt: &Histogram<u64>, start: std::time::SystemTime, r: FloorResult) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let f = std::fs::File::create(dir.join("latency.hlog")).context("latency.hlog")?;
    let mut h = HlogWriter::new(std::io::BufWriter::new(f), start, "sailtow-floor", r.wall_s)?;
    let mut one = [rtt.clone()];
    h.interval_hists(&["round_trip".to_string()], &mut one, start, std::time::Duration::from_secs_f64(r.wall_s))?;
    std::fs::write(dir.join("floor.json"), serde_json::to_string_pretty(&r)? + "\n").context("floor.json")?;
    Ok(())
}

fn sail_loop(c: &Common, sails: &[usize]) -> anyhow::Result<()> {
    let run = &c.run_id;
    let label = sails.iter().map(ToString::to_string).collect::<Vec<_>>().join("-");
    let node = node(&format!("floor-sail-{label}-{run}"))?;
    let st_name = name(run, "state")?;
    let ev_name = name(run, "control")?;
    let clock = Monotonic;
    let t0 = clock.now_ns();
    let (state, state_ev, ctl, ctl_ev) = loop {
        let ctl: Result<Vec<_>, _> = sails
            .iter()
            .map(|i| {
                let n = name(run, &format!("control/{i}"))?;
                node.service_builder(&n).publish_subscribe::<SailControl>().open().map_err(|e| anyhow::anyhow!("{e:?}"))
            })
            .collect();
        let r = (
            node.service_builder(&st_name).publish_subscribe::<PlantState>().open(),
            node.service_builder(&st_name).event().open(),
            ctl,
            node.service_builder(&ev_name).event().open(),
        );
        if let (Ok(a), Ok(b), Ok(c), Ok(d)) = r {
            break (a, b, c, d);
        }
        if clock.now_ns() - t0 > 20_000_000_000 {
            bail!("floor sail {label}: the plant's services did not appear within 20 s");
        }
        clock.sleep_ns(1_000_000);
    };
    let sub = ok!(state.subscriber_builder().create(), "subscriber");
    let listener = ok!(state_ev.listener_builder().create(), "listener");
    let publishers = ctl
        .iter()
        .map(|s| s.publisher_builder().create())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!("publisher: {e:?}"))?;
    let notifier = ok!(ctl_ev.notifier_builder().create(), "notifier");
    loop {
        wait(&listener)?;
        let mut newest = None;
        while let Some(s) = ok!(sub.receive(), "receive") {
            newest = Some((s.tick, s.flags));
        }
        let Some((tick, flags)) = newest else { continue };
        if flags & FLAG_STOP != 0 {
            return Ok(());
        }
        for (&sail, publisher) in sails.iter().zip(&publishers) {
            let t_recv_ns = clock.now_ns();
            let t_send_ns = clock.now_ns();
            let msg = SailControl {
                version: WIRE_VERSION,
                sail: sail as u32,
                tick,
                seq: tick,
                t_recv_ns,
                t_send_ns,
                compute_ns: 0,
                accel_m_s2: [0.0; 3],
            };
            let sample = ok!(publisher.loan_uninit(), "loan");
            ok!(sample.write_payload(msg).send(), "send");
        }
        ok!(notifier.notify(), "notify");
    }
}
