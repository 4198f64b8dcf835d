//! `sailtow bench --link`: the loop across two hosts against its floor, a
//! bare Zenoh ping-pong of the same payloads between the same two hosts,
//! interleaved round by round (issue 14 item 6).
//!
//! The hosts are [`crate::netns::TwoHosts`] (network and mount namespaces
//! joined by a veth pair, each with a private /dev/shm and /tmp), made once
//! for the whole measurement and removed after it: root only. Each round
//! runs, in an order turned every round,
//! - **the link**: `sailtow run --remote-sails 0..N --listen` on the plant
//!   host and `sailtow sails --connect` on the sail host, realtime at
//!   [`LINK_RATE_HZ`], the bench's scenario and `--set`s on both halves;
//!   its figures are the plant host's bridge's (summary.json `link`):
//!   `round_trip` T4 − T1 and `link_delay` δ = (T4 − T1) − (T3 − T2);
//! - **the link with one sail process** (unless the scenario's
//!   `loop.sail_processes` is already "one"): the same with one process
//!   playing every sail on the sail host, as the floor has one process
//!   answering every ping;
//! - **the link with the sails in the bridge** (`sailtow sails
//!   --in-bridge`): every sail answered inside the sail host's bridge,
//!   from Zenoh's callback, as the floor's pongs are: no sail process and
//!   no wake-up on the sail host; these two run between the others, so
//!   that a round's order is the last one's mirrored;
//! - **the floor**: `sailtow-bridge floor-pong` on the plant host and
//!   `floor-ping` on the sail host, as many exchanges at the same rate: one
//!   state-sized ping (1616 B), N control-sized pongs (104 B), the N-th
//!   ending the round trip, over the same Zenoh settings (TCP, express,
//!   no scouting).
//!
//! The goal is the link's round-trip p99 within [`LINK_GOAL_P99_RATIO`] of
//! the floor's: judged on the median of the rounds' ratios, for each
//! layout.

use crate::bench::{BenchConfig, median};
use crate::load::BadScenario;
use crate::measure::Percentiles;
use crate::netns::{Host, PLANT_ADDR, TwoHosts};
use crate::orchestrate::{bridge_exe, new_run_id, terminate, this_exe};
use crate::scenario::Scenario;
use anyhow::{Context, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The rate of both the link's run and the floor's ping-pong [Hz].
pub const LINK_RATE_HZ: f64 = 1000.0;

/// The goal: link round-trip p99 ÷ floor p99 at most this.
pub const LINK_GOAL_P99_RATIO: f64 = 1.2;

/// The loop's Zenoh port on the plant host, and the floor's.
const LOOP_PORT: u16 = 7447;
const FLOOR_PORT: u16 = 7448;

/// One run of the loop across the link, against its round's floor.
#[derive(Debug, Clone, Serialize)]
pub struct LinkRun {
    /// The run's folder.
    pub run_dir: PathBuf,
    /// The round trip on the link, T4 − T1 (plant host's clock, exact) [µs].
    pub round_trip: Percentiles,
    /// The link delay δ: the round trip less the sail host's hold [µs].
    pub link_delay: Percentiles,
    /// The plant's own round trip (publish → every control seen) [µs].
    pub plant_round_trip: Percentiles,
    /// Ticks complete in time / ticks run.
    pub complete_fraction: f64,
    /// round_trip p99 ÷ the round's floor_round_trip p99.
    pub round_trip_over_floor_p99: f64,
    /// link_delay p99 ÷ the round's floor_round_trip p99.
    pub delay_over_floor_p99: f64,
}

/// One round: the link's run (the scenario's `loop.sail_processes` on the
/// sail host), the same run with one sail process for every sail, with the
/// sails in the bridge, and the floor, back to back.
#[derive(Debug, Clone, Serialize)]
pub struct LinkRound {
    /// Whether the link ran first this round (then the one-process run,
    /// the in-bridge one, the floor; the other rounds the reverse order).
    pub link_first: bool,
    /// The link's run, with the scenario's process layout.
    #[serde(flatten)]
    pub link: LinkRun,
    /// The same with one sail process playing every sail on the sail host,
    /// as the floor has one process answering every pong (None: the
    /// scenario's layout is already that).
    pub one_process: Option<LinkRun>,
    /// The same with every sail answered inside the sail host's bridge
    /// (`sailtow sails --in-bridge`), as the floor's pongs are answered.
    pub in_bridge: LinkRun,
    /// The bare Zenoh ping-pong's round trip [µs].
    pub floor_round_trip: Percentiles,
    /// Ping-pongs whose N-th pong did not come within 100 ms.
    pub floor_lost: u64,
}

/// The medians over the rounds of one layout's ratios, and the verdict.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct LinkVerdict {
    /// Median over the rounds of round_trip p99 ÷ floor p99.
    pub round_trip_over_floor_p99: f64,
    /// Median over the rounds of link_delay p99 ÷ floor p99.
    pub delay_over_floor_p99: f64,
    /// Whether the round-trip median meets the goal.
    pub goal_met: bool,
}

impl LinkVerdict {
    fn of<'a>(runs: impl Iterator<Item = &'a LinkRun> + Clone) -> Self {
        let rt = median(runs.clone().map(|r| r.round_trip_over_floor_p99));
        Self {
            round_trip_over_floor_p99: rt,
            delay_over_floor_p99: median(runs.map(|r| r.delay_over_floor_p99)),
            goal_met: rt <= LINK_GOAL_P99_RATIO,
        }
    }
}

/// `bench --link`'s figures (bench JSON `link`).
#[derive(Debug, Clone, Serialize)]
pub struct LinkBench {
    /// Both loops' rate [Hz].
    pub rate_hz: f64,
    /// Ticks of each run, and ping-pongs of each floor.
    pub ticks: u64,
    /// Sails, all on the sail host (the floor's pongs per ping).
    pub sails: usize,
    /// The scenario's `loop.sail_processes` on the sail host.
    pub sail_processes: crate::scenario::SailProcesses,
    /// Each round.
    pub rounds: Vec<LinkRound>,
    /// The medians with the scenario's layout, and the verdict.
    #[serde(flatten)]
    pub verdict: LinkVerdict,
    /// The same with one sail process on the sail host (None: the
    /// scenario's layout is already that).
    pub one_process: Option<LinkVerdict>,
    /// The same with the sails in the sail host's bridge.
    pub in_bridge: LinkVerdict,
    /// The goal on round_trip_over_floor_p99.
    pub goal_p99_ratio: f64,
    /// The hosts, in words.
    pub hosts: String,
}

/// Refuse `--link` before anything is measured: not root, or no bridge.
///
/// # Errors
/// [`BadScenario`] naming what is missing.
pub fn check() -> Result<PathBuf, BadScenario> {
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    if euid != 0 {
        return Err(BadScenario(format!(
            "--link: two hosts on this machine are network and mount namespaces, which need root; this process runs as uid {euid}"
        )));
    }
    let exe = this_exe().map_err(|e| BadScenario(format!("--link: {e:#}")))?;
    bridge_exe(&exe).map_err(|e| BadScenario(format!("--link: {e:#}")))
}

/// Measure `rounds` rounds of `ticks` ticks each into `dir`.
///
/// # Errors
/// The hosts cannot be made; a run or the floor failed (its stderr is in
/// `dir`).
pub fn measure(cfg: &BenchConfig, s: &Scenario, rounds: u32, ticks: u64) -> anyhow::Result<LinkBench> {
    let bridge = check()?;
    let exe = this_exe()?;
    let dir = cfg.dir.join("link");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let abs = |p: &Path| std::fs::canonicalize(p).with_context(|| format!("cannot find {}", p.display()));
    let mut keep = vec![abs(exe.parent().unwrap_or(Path::new("/")))?, abs(&dir)?];
    if let Some(p) = &cfg.scenario {
        keep.push(abs(p)?);
    }
    let dir = abs(&dir)?;
    let hosts = TwoHosts::create("bench", &keep)?;
    let m = Measure { cfg, s, hosts: &hosts, exe: &exe, bridge: &bridge, dir: &dir, ticks };
    let each = s.run_loop.sail_processes != crate::scenario::SailProcesses::One;
    let mut out = Vec::new();
    for round in 0..rounds {
        let link_first = round % 2 == 0;
        eprintln!(
            "bench: link, round {}/{rounds}: {}",
            round + 1,
            match (link_first, each) {
                (true, true) =>
                    "the loop across two hosts, the same with one sail process, with the sails in the bridge, then bare Zenoh",
                (false, true) =>
                    "bare Zenoh, the loop across two hosts with the sails in the bridge, with one sail process, then with the scenario's",
                (true, false) => "the loop across two hosts, the same with the sails in the bridge, then bare Zenoh",
                (false, false) =>
                    "bare Zenoh, the loop across two hosts with the sails in the bridge, then with the scenario's",
            }
        );
        let (run, one, in_bridge, floor) = if link_first {
            let r = m.link_run(round, Layout::Scenario)?;
            let o = if each { Some(m.link_run(round, Layout::OneProcess)?) } else { None };
            let b = m.link_run(round, Layout::InBridge)?;
            (r, o, b, m.floor(round)?)
        } else {
            let f = m.floor(round)?;
            let b = m.link_run(round, Layout::InBridge)?;
            let o = if each { Some(m.link_run(round, Layout::OneProcess)?) } else { None };
            (m.link_run(round, Layout::Scenario)?, o, b, f)
        };
        out.push(round_of(link_first, run, one, in_bridge, floor));
    }
    hosts.remove()?;
    Ok(LinkBench {
        rate_hz: LINK_RATE_HZ,
        ticks,
        sails: s.sail.count,
        sail_processes: s.run_loop.sail_processes,
        verdict: LinkVerdict::of(out.iter().map(|r| &r.link)),
        one_process: each.then(|| LinkVerdict::of(out.iter().filter_map(|r| r.one_process.as_ref()))),
        in_bridge: LinkVerdict::of(out.iter().map(|r| &r.in_bridge)),
        goal_p99_ratio: LINK_GOAL_P99_RATIO,
        hosts: format!(
            "two network namespaces on this machine, {PLANT_ADDR} (plant) and {} (sails), joined by a veth pair; private /dev/shm and /tmp",
            crate::netns::SAIL_ADDR
        ),
        rounds: out,
    })
}

/// What one link run and one floor gave.
struct RunFigures {
    run_dir: PathBuf,
    round_trip: Percentiles,
    link_delay: Percentiles,
    plant_round_trip: Percentiles,
    complete_fraction: f64,
}

struct FloorFigures {
    round_trip: Percentiles,
    lost: u64,
}

fn round_of(
    link_first: bool,
    run: RunFigures,
    one: Option<RunFigures>,
    in_bridge: RunFigures,
    floor: FloorFigures,
) -> LinkRound {
    let f = floor.round_trip.p99_us;
    let judged = |r: RunFigures| LinkRun {
        round_trip_over_floor_p99: r.round_trip.p99_us / f,
        delay_over_floor_p99: r.link_delay.p99_us / f,
        run_dir: r.run_dir,
        round_trip: r.round_trip,
        link_delay: r.link_delay,
        plant_round_trip: r.plant_round_trip,
        complete_fraction: r.complete_fraction,
    };
    LinkRound {
        link_first,
        link: judged(run),
        one_process: one.map(judged),
        in_bridge: judged(in_bridge),
        floor_round_trip: floor.round_trip,
        floor_lost: floor.lost,
    }
}

struct Measure<'a> {
    cfg: &'a BenchConfig,
    s: &'a Scenario,
    hosts: &'a TwoHosts,
    exe: &'a Path,
    bridge: &'a Path,
    dir: &'a Path,
    ticks: u64,
}

/// How the sail host plays its sails in a link run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// As the scenario's `loop.sail_processes` says.
    Scenario,
    /// One sail process for every sail.
    OneProcess,
    /// Inside the bridge (`sailtow sails --in-bridge`).
    InBridge,
}

impl Measure<'_> {
    /// The bench's scenario and `--set`s, and this measurement's (with
    /// [`Layout::OneProcess`], one sail process for every sail).
    fn scenario_args(&self, c: &mut Command, layout: Layout) {
        if let Some(p) = &self.cfg.scenario {
            c.arg(p);
        }
        let layout = (layout == Layout::OneProcess).then(|| "loop.sail_processes=one".to_string());
        let mine = [
            "loop.mode=realtime".to_string(),
            format!("loop.rate_hz={LINK_RATE_HZ}"),
            format!("loop.deadline_fraction={}", self.cfg.deadline_fraction),
            format!("loop.ticks={}", self.ticks),
            format!("run.duration_s={}", self.ticks as f64 * self.s.dynamics.dt_s),
        ];
        for kv in self.cfg.set.iter().chain(&mine).chain(&layout) {
            c.args(["--set", kv]);
        }
    }

    /// Standard output and error into `name`.out/.err in the link folder.
    fn logged(&self, c: &mut Command, name: &str) -> anyhow::Result<()> {
        let f = |ext: &str| {
            let p = self.dir.join(format!("{name}.{ext}"));
            std::fs::File::create(&p).with_context(|| format!("cannot create {}", p.display()))
        };
        c.stdout(Stdio::from(f("out")?)).stderr(Stdio::from(f("err")?));
        Ok(())
    }

    fn link_run(&self, round: u32, layout: Layout) -> anyhow::Result<RunFigures> {
        let id = new_run_id();
        let name = match layout {
            Layout::Scenario => format!("loop-{round}"),
            Layout::OneProcess => format!("loop-one-{round}"),
            Layout::InBridge => format!("loop-in-bridge-{round}"),
        };
        let run_dir = self.dir.join(&name);
        let endpoint = format!("tcp/{PLANT_ADDR}:{LOOP_PORT}");
        let all: Vec<String> = (0..self.s.sail.count).map(|i| i.to_string()).collect();
        let mut p = self.hosts.command(Host::Plant, self.exe);
        p.args(["run", "--quiet", "--run-id", &id, "--out"]).arg(&run_dir);
        p.args(["--remote-sails", &all.join(","), "--listen", &endpoint]);
        self.scenario_args(&mut p, layout);
        self.logged(&mut p, &format!("{name}-plant"))?;
        let mut q = self.hosts.command(Host::Sail, self.exe);
        q.args(["sails", "--connect", &endpoint, "--run-id", &id]);
        if layout == Layout::InBridge {
            q.arg("--in-bridge");
        }
        self.scenario_args(&mut q, layout);
        self.logged(&mut q, &format!("{name}-sails"))?;
        let limit_s = self.ticks as f64 / LINK_RATE_HZ + 2.0 * self.s.run_loop.connect_timeout_s + 60.0;
        let plant = p.spawn().context("start sailtow run on the plant host")?;
        let sails = match q.spawn() {
            Ok(c) => c,
            Err(e) => {
                stop(plant);
                return Err(e).context("start sailtow sails on the sail host");
            }
        };
        let (a, b) = (wait(plant, limit_s), wait(sails, limit_s));
        for (what, st, log) in [("sailtow run (plant host)", a, "plant"), ("sailtow sails (sail host)", b, "sails")] {
            let st = st.with_context(|| what.to_string())?;
            if !st.success() {
                bail!(
                    "bench --link: {what} in round {round} ended with {st}; see {}",
                    self.dir.join(format!("{name}-{log}.err")).display()
                );
            }
        }
        let p = run_dir.join("summary.json");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?)
                .with_context(|| format!("{} is not JSON", p.display()))?;
        let pct = |v: &serde_json::Value, what: &str| -> anyhow::Result<Percentiles> {
            serde_json::from_value(v.clone()).with_context(|| format!("{}: no {what}", p.display()))
        };
        let c = &s["counts"];
        let (complete, ticks) = (c["complete"].as_f64().unwrap_or(0.0), c["ticks"].as_f64().unwrap_or(0.0));
        Ok(RunFigures {
            round_trip: pct(&s["link"]["round_trip"], "link.round_trip")?,
            link_delay: pct(&s["link"]["link_delay"], "link.link_delay")?,
            plant_round_trip: pct(&s["round_trip"], "round_trip")?,
            complete_fraction: if ticks > 0.0 { complete / ticks } else { 0.0 },
            run_dir,
        })
    }

    fn floor(&self, round: u32) -> anyhow::Result<FloorFigures> {
        let n = self.s.sail.count.to_string();
        let mut pong = self.hosts.command(Host::Plant, self.bridge);
        pong.args(["floor-pong", "--listen", &format!("tcp/{PLANT_ADDR}:{FLOOR_PORT}"), "--replies", &n]);
        self.logged(&mut pong, &format!("floor-{round}-pong"))?;
        let mut ping = self.hosts.command(Host::Sail, self.bridge);
        ping.args(["floor-ping", "--connect", &format!("tcp/{PLANT_ADDR}:{FLOOR_PORT}"), "--replies", &n]);
        ping.args(["--count", &self.ticks.to_string(), "--rate-hz", &LINK_RATE_HZ.to_string()]);
        self.logged(&mut ping, &format!("floor-{round}-ping"))?;
        let pong = pong.spawn().context("start sailtow-bridge floor-pong on the plant host")?;
        let st = ping
            .spawn()
            .context("start sailtow-bridge floor-ping on the sail host")
            .and_then(|c| wait(c, self.ticks as f64 / LINK_RATE_HZ * 2.0 + 60.0).context("sailtow-bridge floor-ping"));
        stop(pong);
        let st = st?;
        let out = self.dir.join(format!("floor-{round}-ping.out"));
        if !st.success() {
            bail!(
                "bench --link: the floor's ping in round {round} ended with {st}; see {}",
                out.with_extension("err").display()
            );
        }
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&out).with_context(|| format!("cannot read {}", out.display()))?,
        )
        .with_context(|| format!("{} is not JSON", out.display()))?;
        Ok(FloorFigures {
            round_trip: serde_json::from_value(v["round_trip"].clone())
                .with_context(|| format!("{}: no round_trip", out.display()))?,
            lost: v["lost"].as_u64().unwrap_or(0),
        })
    }
}

/// Wait for `c`, at most `limit_s` (then kill it: an error).
fn wait(mut c: Child, limit_s: f64) -> anyhow::Result<std::process::ExitStatus> {
    if let Some(st) = wait_for(&mut c, limit_s) {
        return Ok(st);
    }
    let _ = c.kill();
    let _ = c.wait();
    bail!("did not end within {limit_s:.0} s and was killed")
}

/// SIGTERM `c` (the floor's pong server serves until then), SIGKILL after 5 s.
fn stop(mut c: Child) {
    terminate(&c);
    if wait_for(&mut c, 5.0).is_none() {
        let _ = c.kill();
        let _ = c.wait();
    }
}

/// `c`'s exit status once it ends within `limit_s`.
fn wait_for(c: &mut Child, limit_s: f64) -> Option<std::process::ExitStatus> {
    let clock = crate::clock::Stopwatch::start();
    while clock.elapsed_s() < limit_s {
        if let Ok(Some(st)) = c.try_wait() {
            return Some(st);
        }
        crate::clock::sleep_ms(20);
    }
    None
}
