//! Spawn, supervise and collect the processes of a real-time run: one
//! `sailtow-plant` and one `sailtow-sail` per sail, found beside the
//! running executable.

use crate::node::{catch_termination, cleanup_dead_nodes, create_node, termination_requested};
use crate::procfs::ProcRt;
use crate::rt::RtSettings;
use crate::scenario::{OnSailExit, SupervisionSection};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

/// How a run is started.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Scenario file (None: the embedded default).
    pub scenario: Option<PathBuf>,
    /// `--set` overrides passed to every process.
    pub set: Vec<String>,
    /// Number of sails.
    pub sails: usize,
    /// One process per sail, or one for all.
    pub sail_processes: crate::scenario::SailProcesses,
    /// Run folder.
    pub out_dir: PathBuf,
    /// Run id.
    pub run_id: String,
    /// Plant prints a live status line.
    pub status_line: bool,
    /// The `sailtow` executable: it plays the plant (`sailtow plant`) and the
    /// sails (`sailtow sail`), so one `cargo run` builds everything a run needs.
    pub exe: PathBuf,
    /// Extra arguments for every process (bench: `--trivial`).
    pub extra_args: Vec<String>,
    /// Extra arguments for the plant (soak: `--report-every-s`; replay:
    /// `--replay-late FILE`).
    pub plant_extra_args: Vec<String>,
    /// Real-time settings every process applies to itself.
    pub rt: RtSettings,
    /// What to do when a sail dies: restart (how often, how soon) or stop.
    pub supervision: SupervisionSection,
    /// How long sails may take to notice a dead plant [s].
    pub peer_timeout_s: f64,
    /// Sails played by foreign processes (`sailtow run --external-sails`):
    /// not started, not supervised; the plant waits for them as for any
    /// sail (`loop.connect_timeout_s`).
    pub external_sails: Vec<usize>,
    /// Sails played on another host (`sailtow run --remote-sails LIST
    /// --listen tcp/ADDR:PORT`): not started here; a `sailtow-bridge plant`
    /// (beside the running executable) plays them, relaying over Zenoh.
    pub remote: Option<RemoteSails>,
    /// How long the plant waits for every sail to connect [s].
    pub connect_timeout_s: f64,
    /// Wall time after which the orchestrator stops the plant (SIGTERM, so
    /// it writes what it measured) and reports [`RunOutcome::timed_out`]
    /// (Monte Carlo's `--case-timeout-s`) [s]; None: no limit.
    pub wall_limit_s: Option<f64>,
    /// Every supervision event also goes here as it happens (the live
    /// view's `/supervision`).
    pub supervision_tap: Option<crossbeam_channel::Sender<SupervisionEvent>>,
}

impl RunOptions {
    /// The options of a run of scenario `s` (read from `scenario` with
    /// `set`) into `dir`, supervised as the scenario says.
    ///
    /// # Errors
    /// When the running executable cannot be found.
    pub fn for_scenario(
        scenario: Option<PathBuf>,
        set: Vec<String>,
        s: &crate::scenario::Scenario,
        dir: &Path,
        run_id: String,
        rt: &RtSettings,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            scenario,
            set,
            sails: s.sail.count,
            sail_processes: s.run_loop.sail_processes,
            out_dir: dir.to_path_buf(),
            run_id,
            status_line: false,
            exe: this_exe()?,
            extra_args: Vec::new(),
            plant_extra_args: Vec::new(),
            rt: rt.clone(),
            supervision: s.supervision.clone(),
            peer_timeout_s: s.run_loop.peer_timeout_s,
            external_sails: Vec::new(),
            remote: None,
            connect_timeout_s: s.run_loop.connect_timeout_s,
            wall_limit_s: None,
            supervision_tap: None,
        })
    }
}

/// Sails on another host and where the link listens for it.
#[derive(Debug, Clone)]
pub struct RemoteSails {
    /// The sails, sorted.
    pub sails: Vec<usize>,
    /// `tcp/ADDR:PORT`, checked ([`crate::cli::args::link_endpoint`]).
    pub listen: String,
}

/// The bridge executable: `sailtow-bridge` beside `exe`.
///
/// # Errors
/// When it is not there (it is built on its own: `cargo build --release
/// -p sailtow-bridge`).
pub fn bridge_exe(exe: &Path) -> anyhow::Result<PathBuf> {
    let p = exe.with_file_name("sailtow-bridge");
    if p.is_file() {
        Ok(p)
    } else {
        anyhow::bail!(
            "{} is not there: the cross-host link is built on its own (it links Zenoh): cargo build --release -p sailtow-bridge",
            p.display()
        )
    }
}

/// A run that passed its [`RunOptions::wall_limit_s`]: the orchestrator
/// stopped it (what it measured is in its run folder).
#[derive(Debug, thiserror::Error)]
#[error("run {run_id} passed its wall limit of {limit_s} s and was stopped")]
pub struct WallLimit {
    /// The run.
    pub run_id: String,
    /// The limit [s].
    pub limit_s: f64,
}

/// One supervision event (also a row of supervision.csv).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SupervisionEvent {
    /// Seconds since the run started.
    pub t_wall_s: f64,
    /// Which process: "plant" or "sail <i>".
    pub process: String,
    /// "exit", "backoff" (the wait before a restart), "restart", "killed".
    pub event: &'static str,
    /// Exit status or reason.
    pub detail: String,
}

/// The real-time settings in force for one process, read from /proc while
/// it ran: the last of the samples taken 0, 0.05, 0.1, 0.2 and 0.5 s after the
/// orchestrator first saw it (a restarted process is sampled anew).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProcessRt {
    /// "plant" or "sail <i>".
    pub process: String,
    /// Its pid (of the last incarnation sampled, for a restarted sail).
    pub pid: u32,
    /// When it was read, seconds since the run started.
    pub sampled_at_s: f64,
    /// What /proc said.
    #[serde(flatten)]
    pub rt: ProcRt,
}

/// When the orchestrator reads back a process's settings [s after it was
/// first seen]: at first sight, so that a process that lives less than a
/// supervision poll or two (a restarted sail near the end of a short run)
/// has one, then a few early samples, the last taken after the process
/// applied its settings (first thing it does), then no more. A sample
/// replaces the one before, and `sampled_at_s` says when it was taken. A
/// restarted process (a new pid) is sampled anew. Reading /proc once a
/// second for every process made a late tick about once a second at 1 kHz
/// on two cores.
const RT_SAMPLES_S: [f64; 5] = [0.0, 0.05, 0.1, 0.2, 0.5];

/// How the processes ended.
#[derive(Debug)]
pub struct RunOutcome {
    /// The plant's exit status.
    pub plant: ExitStatus,
    /// Each sail's exit status (None: killed after the plant ended).
    pub sails: Vec<Option<ExitStatus>>,
    /// What went wrong, in words.
    pub failures: Vec<String>,
    /// Dead nodes cleaned up.
    pub cleanups: u64,
    /// SIGINT/SIGTERM reached the orchestrator.
    pub interrupted: bool,
    /// The run passed [`RunOptions::wall_limit_s`] and the orchestrator
    /// stopped the plant.
    pub timed_out: bool,
    /// The orchestrator stopped the plant because a sail process failed
    /// and was not restarted (summary.json `ended_by = "sail_failed"`).
    pub sail_failed: bool,
    /// Restarts per sail.
    pub restarts: Vec<u64>,
    /// What happened to the processes.
    pub events: Vec<SupervisionEvent>,
    /// The real-time settings in force, per process that was sampled
    /// (plant first, then the sails in order).
    pub realtime: Vec<ProcessRt>,
}

/// A fresh run id: `<pid>-<ns since boot, base 36>`.
#[must_use]
pub fn new_run_id() -> String {
    let mut t = crate::clock::monotonic_ns();
    let mut s = String::new();
    while t > 0 {
        let d = (t % 36) as u32;
        s.insert(0, char::from_digit(d, 36).unwrap_or('0'));
        t /= 36;
    }
    format!("r{}-{s}", std::process::id())
}

/// The run id of `--run-id`, checked, or a fresh one.
///
/// # Errors
/// A bad run id ([`crate::load::BadScenario`], status 2).
pub fn run_id_or_new(id: Option<&str>) -> anyhow::Result<String> {
    match id {
        Some(id) => {
            crate::msg::check_run_id(id).map_err(|e| crate::load::BadScenario(format!("--run-id: {e}")))?;
            Ok(id.to_string())
        }
        None => Ok(new_run_id()),
    }
}

/// The running `sailtow` executable.
///
/// # Errors
/// When the executable's path cannot be found.
pub fn this_exe() -> anyhow::Result<PathBuf> {
    std::env::current_exe().context("cannot find the running executable")
}

/// Environment variable that tells a sail process how many times it was
/// restarted (an injected crash happens in the first process only).
pub const INCARNATION_ENV: &str = "SAILTOW_SAIL_INCARNATION";

fn spawn(exe: &Path, role: &str, args: &[String], incarnation: u64) -> anyhow::Result<Child> {
    Command::new(exe)
        .arg(role)
        .args(args)
        .env(crate::clock::PARENT_PID_ENV, std::process::id().to_string())
        .env(INCARNATION_ENV, incarnation.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {} {role}", exe.display()))
}

/// The sails of each sail process: one process per sail, or one for all.
#[must_use]
pub fn sail_groups(sails: Vec<usize>, layout: crate::scenario::SailProcesses) -> Vec<Vec<usize>> {
    match layout {
        crate::scenario::SailProcesses::PerSail => sails.iter().map(|i| vec![*i]).collect(),
        crate::scenario::SailProcesses::One if sails.is_empty() => Vec::new(),
        crate::scenario::SailProcesses::One => vec![sails],
    }
}

/// Ask a child to end (SIGTERM: it writes what it measured).
pub fn terminate(c: &Child) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
    }
}

/// Run the processes to completion.
///
/// # Errors
/// When a process cannot be started.
pub fn orchestrate(o: &RunOptions) -> anyhow::Result<RunOutcome> {
    orchestrate_with(o, &mut |_| {})
}

/// The live processes of a run: ("plant" | "sail <i>", pid).
pub type LiveProcesses = [(String, u32)];

/// Run the processes to completion, calling `on_poll` on every supervision
/// poll (every 20 ms while the plant runs) with the live processes.
///
/// # Errors
/// When a process cannot be started.
pub fn orchestrate_with(o: &RunOptions, on_poll: &mut dyn FnMut(&LiveProcesses)) -> anyhow::Result<RunOutcome> {
    catch_termination();
    let mut run = Supervision::start(o)?;
    // Supervise: poll every 20 ms (a wait with a deadline, never a spin).
    let plant_st = loop {
        if let Some(st) = run.poll()? {
            break st;
        }
        run.sample_live();
        on_poll(&run.live);
        crate::clock::sleep_ms(20);
    };
    run.cleanups += cleanup_dead_nodes(&run.node);
    run.event("plant".into(), "exit", plant_st.to_string());
    run.wait_for_sails(plant_st)?;
    run.wait_for_bridge()?;
    run.cleanups += cleanup_dead_nodes(&run.node);
    if !plant_st.success() && !run.interrupted && !run.timed_out {
        run.failures.push(format!("the plant exited with {plant_st}"));
    }
    Ok(run.outcome(plant_st))
}

/// The arguments every process of a run gets, and the plant's.
fn process_args(o: &RunOptions) -> (Vec<String>, Vec<String>) {
    let mut common: Vec<String> = Vec::new();
    if let Some(p) = &o.scenario {
        common.push(p.display().to_string());
    }
    for s in &o.set {
        common.push("--set".into());
        common.push(s.clone());
    }
    common.extend(["--run-id".into(), o.run_id.clone(), "--die-with-parent".into()]);
    common.extend(o.extra_args.iter().cloned());
    common.extend(o.rt.to_args());
    let mut plant_args = common.clone();
    // One argument, so that a folder whose name starts with '-' is not
    // taken for a flag.
    plant_args.push(format!("--out={}", o.out_dir.display()));
    plant_args.extend(o.plant_extra_args.iter().cloned());
    if o.status_line {
        plant_args.push("--status".into());
    }
    (common, plant_args)
}

/// A run being supervised: its processes and what happened to them.
struct Supervision<'a> {
    o: &'a RunOptions,
    node: iceoryx2::prelude::Node<crate::node::IpcService>,
    start: crate::clock::Stopwatch,
    /// The arguments of every process.
    common: Vec<String>,
    /// The sails of each sail process: one per sail, or one playing them all.
    groups: Vec<Vec<usize>>,
    /// "sail <i>" (or "sails 0-5") per sail process.
    names: Vec<String>,
    plant: Child,
    procs: Vec<Option<Child>>,
    /// The cross-host link's bridge (`--remote-sails`).
    bridge: Option<Child>,
    sail_status: Vec<Option<ExitStatus>>,
    failures: Vec<String>,
    interrupted: bool,
    timed_out: bool,
    sail_failed: bool,
    /// Restarts per sail process (each of its sails counts them).
    group_restarts: Vec<u64>,
    /// Per sail process: restarts in a row, each after an incarnation
    /// that ran less than `restart_backoff_max_s` (sets the next wait).
    streak: Vec<u64>,
    /// Per sail process: when its current incarnation started [s].
    born_s: Vec<f64>,
    /// Per sail process: when a restart that is waiting out its backoff
    /// is due [s since the run started].
    restart_due_s: Vec<Option<f64>>,
    events: Vec<SupervisionEvent>,
    cleanups: u64,
    /// Slot k: the plant (0) or sail process k − 1.
    realtime: Vec<Option<ProcessRt>>,
    /// Per slot: the pid being sampled, when it was first seen, samples taken.
    rt_sampling: Vec<(u32, f64, usize)>,
    live: Vec<(String, u32)>,
}

impl<'a> Supervision<'a> {
    /// Clean dead nodes, start the plant and the sail processes.
    fn start(o: &'a RunOptions) -> anyhow::Result<Self> {
        let node = create_node(&format!("sailtow-orchestrator-{}", o.run_id))?;
        let cleanups = cleanup_dead_nodes(&node);
        let (common, plant_args) = process_args(o);
        let start = crate::clock::Stopwatch::start();
        let plant = spawn(&o.exe, "plant", &plant_args, 0)?;
        let remote: &[usize] = o.remote.as_ref().map_or(&[], |r| &r.sails);
        let ours: Vec<usize> = (0..o.sails).filter(|i| !o.external_sails.contains(i) && !remote.contains(i)).collect();
        let bridge = match &o.remote {
            Some(r) => {
                let exe = bridge_exe(&o.exe)?;
                eprintln!("{}", remote_instructions(o, r));
                let mut a = vec!["plant".to_string()];
                a.extend(bridge_args(o));
                a.extend(["--sails".into(), list(&r.sails), "--listen".into(), r.listen.clone()]);
                a.push(format!("--out={}", o.out_dir.display()));
                Some(spawn_exe(&exe, &a)?)
            }
            None => None,
        };
        let groups = sail_groups(ours, o.sail_processes);
        if !o.external_sails.is_empty() {
            eprintln!("{}", external_instructions(o));
        }
        let names: Vec<String> = groups.iter().map(|g| crate::node::sail::sails_label(g)).collect();
        let mut procs: Vec<Option<Child>> = Vec::with_capacity(groups.len());
        for g in &groups {
            procs.push(Some(spawn(&o.exe, "sail", &sail_args(&common, g), 0)?));
        }
        let n = groups.len();
        Ok(Self {
            o,
            node,
            start,
            common,
            names,
            plant,
            procs,
            bridge,
            sail_status: vec![None; o.sails],
            failures: Vec::new(),
            interrupted: false,
            timed_out: false,
            sail_failed: false,
            group_restarts: vec![0; n],
            streak: vec![0; n],
            born_s: vec![0.0; n],
            restart_due_s: vec![None; n],
            events: Vec::new(),
            cleanups,
            realtime: vec![None; n + 1],
            rt_sampling: vec![(0, 0.0, 0); n + 1],
            live: Vec::with_capacity(n + 1),
            groups,
        })
    }

    fn event(&mut self, process: String, event: &'static str, detail: String) {
        let e = SupervisionEvent { t_wall_s: self.start.elapsed_s(), process, event, detail };
        if let Some(tap) = &self.o.supervision_tap {
            let _ = tap.send(e.clone());
        }
        self.events.push(e);
    }

    /// One supervision poll: pass on a termination request, the plant's
    /// exit status if it ended, else restart or give up on dead sails.
    fn poll(&mut self) -> anyhow::Result<Option<ExitStatus>> {
        if termination_requested() && !self.interrupted {
            self.interrupted = true;
            terminate(&self.plant);
        }
        if let Some(limit_s) = self.o.wall_limit_s
            && !self.timed_out
            && self.start.elapsed_s() > limit_s
        {
            // Stopped as an interrupted run is (no restart, what was
            // measured written), and told apart from one. The sails are
            // told too, so that none waits out its peer timeout.
            self.timed_out = true;
            self.event("plant".into(), "killed", format!("SIGTERM: the run passed its wall limit of {limit_s} s"));
            terminate(&self.plant);
            for c in self.procs.iter_mut().flatten() {
                terminate(c);
            }
        }
        if let Some(st) = self.plant.try_wait().context("waiting for the plant")? {
            return Ok(Some(st));
        }
        if let Some(b) = &mut self.bridge
            && let Some(st) = b.try_wait().context("waiting for the link's bridge")?
        {
            self.bridge = None;
            self.event("link".into(), "exit", st.to_string());
            if !self.interrupted && !self.timed_out {
                self.failures.push(format!(
                    "the cross-host link (sailtow-bridge plant) exited with {st} before the plant finished (its message above says why)"
                ));
                if !self.sail_failed {
                    self.sail_failed = true;
                    terminate(&self.plant);
                }
            }
        }
        for gi in 0..self.procs.len() {
            if let Some(c) = &mut self.procs[gi]
                && let Some(st) = c.try_wait().context("waiting for a sail")?
            {
                self.sail_exited(gi, st)?;
            }
            if self.restart_due_s[gi].is_some_and(|due| self.start.elapsed_s() >= due)
                && !self.interrupted
                && !self.timed_out
            {
                self.restart_due_s[gi] = None;
                self.restart(gi)?;
            }
        }
        Ok(None)
    }

    /// Start sail process `gi` again (its backoff waited out).
    fn restart(&mut self, gi: usize) -> anyhow::Result<()> {
        let o = self.o;
        for i in &self.groups[gi] {
            self.sail_status[*i] = None;
        }
        let args = sail_args(&self.common, &self.groups[gi]);
        self.procs[gi] = Some(spawn(&o.exe, "sail", &args, self.group_restarts[gi])?);
        self.born_s[gi] = self.start.elapsed_s();
        let detail = format!("restart {} of {}", self.group_restarts[gi], o.supervision.max_restarts);
        self.event(self.names[gi].clone(), "restart", detail);
        Ok(())
    }

    /// Sail process `gi` exited with `st` while the plant runs.
    fn sail_exited(&mut self, gi: usize, st: ExitStatus) -> anyhow::Result<()> {
        for i in &self.groups[gi] {
            self.sail_status[*i] = Some(st);
        }
        self.procs[gi] = None;
        // Its publisher slots are free again only once its node is cleaned.
        self.cleanups += cleanup_dead_nodes(&self.node);
        self.event(self.names[gi].clone(), "exit", st.to_string());
        // Exit 0 is a sail that got STOP (the plant is finishing).
        if self.interrupted || self.timed_out || st.success() {
            return Ok(());
        }
        let sv = &self.o.supervision;
        if sv.on_sail_exit == OnSailExit::Restart && self.group_restarts[gi] < sv.max_restarts {
            self.group_restarts[gi] += 1;
            // Exponential backoff: a process that keeps dying soon after it
            // started waits twice as long each time.
            let now_s = self.start.elapsed_s();
            let ran_s = now_s - self.born_s[gi];
            self.streak[gi] = if ran_s >= sv.restart_backoff_max_s { 1 } else { self.streak[gi] + 1 };
            let wait_s = sv.backoff_s(self.streak[gi]);
            self.event(
                self.names[gi].clone(),
                "backoff",
                format!("{wait_s:.3} s before restart {}", self.group_restarts[gi]),
            );
            self.restart_due_s[gi] = Some(now_s + wait_s);
        } else {
            let why = if st.code() == Some(i32::from(crate::node::SLOT_HELD_EXIT_CODE)) {
                ": another process holds one of its iceoryx2 ports (its message above names the service and the holder)"
            } else {
                ""
            };
            self.failures.push(format!(
                "{} exited with {st} before the plant finished ({} restarts of {} allowed){why}",
                self.names[gi], self.group_restarts[gi], sv.max_restarts
            ));
            // Stop the plant so it writes what it measured.
            if !self.sail_failed {
                self.sail_failed = true;
                terminate(&self.plant);
            }
        }
        Ok(())
    }

    /// The live processes, and their real-time settings read from /proc
    /// when a sample is due ([`RT_SAMPLES_S`]).
    fn sample_live(&mut self) {
        self.live.clear();
        self.live.push(("plant".into(), self.plant.id()));
        let mut slots = vec![0];
        for (gi, c) in self.procs.iter().enumerate() {
            if let Some(c) = c {
                self.live.push((self.names[gi].clone(), c.id()));
                slots.push(gi + 1);
            }
        }
        let now_s = self.start.elapsed_s();
        for ((name, pid), k) in self.live.iter().zip(&slots) {
            let (seen_pid, seen_s, taken) = &mut self.rt_sampling[*k];
            if *seen_pid != *pid {
                (*seen_pid, *seen_s, *taken) = (*pid, now_s, 0);
            }
            if RT_SAMPLES_S.get(*taken).is_some_and(|due| now_s - *seen_s >= *due) {
                *taken += 1;
                if let Some(rt) = crate::procfs::realtime(*pid) {
                    self.realtime[*k] = Some(ProcessRt { process: name.clone(), pid: *pid, sampled_at_s: now_s, rt });
                }
            }
        }
    }

    /// After the plant ended: the sails got STOP, or notice a dead plant
    /// within peer_timeout_s; give them that long, then end stragglers.
    fn wait_for_sails(&mut self, plant_st: ExitStatus) -> anyhow::Result<()> {
        let grace_s = if plant_st.success() { 3.0 } else { self.o.peer_timeout_s + 2.0 };
        let t = crate::clock::Stopwatch::start();
        for gi in 0..self.procs.len() {
            let Some(mut c) = self.procs[gi].take() else { continue };
            loop {
                if let Some(st) = c.try_wait().context("waiting for a sail")? {
                    for i in &self.groups[gi] {
                        self.sail_status[*i] = Some(st);
                    }
                    self.event(self.names[gi].clone(), "exit", st.to_string());
                    if !st.success() && !self.interrupted && !self.timed_out && plant_st.success() {
                        self.failures.push(format!("{} exited with {st}", self.names[gi]));
                    }
                    break;
                }
                if t.elapsed_s() > grace_s {
                    let _ = c.kill();
                    let _ = c.wait();
                    self.event(self.names[gi].clone(), "killed", "did not stop after the plant ended".into());
                    self.failures.push(format!("{} did not stop after the plant ended: killed", self.names[gi]));
                    break;
                }
                crate::clock::sleep_ms(10);
            }
        }
        Ok(())
    }

    /// After the plant ended: the bridge relays STOP and ends a moment
    /// later; one that does not is asked to (SIGTERM: it writes link.json),
    /// then killed.
    fn wait_for_bridge(&mut self) -> anyhow::Result<()> {
        let Some(mut b) = self.bridge.take() else { return Ok(()) };
        let t = crate::clock::Stopwatch::start();
        let mut asked = false;
        loop {
            if let Some(st) = b.try_wait().context("waiting for the link's bridge")? {
                self.event("link".into(), "exit", st.to_string());
                return Ok(());
            }
            if !asked && t.elapsed_s() > 3.0 {
                asked = true;
                terminate(&b);
            }
            if t.elapsed_s() > 5.0 {
                let _ = b.kill();
                let _ = b.wait();
                self.event("link".into(), "killed", "did not stop after the plant ended".into());
                return Ok(());
            }
            crate::clock::sleep_ms(10);
        }
    }

    /// How the processes ended.
    fn outcome(self, plant_st: ExitStatus) -> RunOutcome {
        let mut restarts = vec![0u64; self.o.sails];
        for (g, r) in self.groups.iter().zip(&self.group_restarts) {
            for i in g {
                restarts[*i] = *r;
            }
        }
        RunOutcome {
            plant: plant_st,
            sails: self.sail_status,
            failures: self.failures,
            cleanups: self.cleanups,
            interrupted: self.interrupted,
            timed_out: self.timed_out,
            sail_failed: self.sail_failed,
            restarts,
            events: self.events,
            realtime: self.realtime.into_iter().flatten().collect(),
        }
    }
}

/// The arguments of the sail process playing the sails `g`.
/// What to tell the user about the sails a foreign process must play:
/// the run id, the deadline and, per sail, the exact command line of
/// `sailtow sail` and of the Python example with the same scenario and
/// overrides.
fn external_instructions(o: &RunOptions) -> String {
    let label = crate::node::sail::sails_label(&o.external_sails);
    let mut t = format!(
        "run {}: {label} external: start a controller for each within {} s (loop.connect_timeout_s), with run id {}.\n\
         It subscribes to sailtow/{}/state before it takes its control publisher (docs/ICD.md). For example:",
        o.run_id, o.connect_timeout_s, o.run_id, o.run_id
    );
    // The arguments a sail needs: the scenario, the overrides, the run id
    // (not the orchestrator's --die-with-parent, trivial or RT flags). The
    // Rust sail takes the scenario as its first argument, the Python one
    // after --scenario.
    let q = sh_quote;
    let mut tail: Vec<String> = o.set.iter().flat_map(|s| ["--set".to_owned(), q(s)]).collect();
    tail.extend(["--run-id".to_owned(), q(&o.run_id)]);
    let scenario = o.scenario.as_ref().map(|p| q(&p.display().to_string()));
    let args = [scenario.clone().into_iter().collect(), tail.clone()].concat().join(" ");
    let py = [scenario.map(|p| vec!["--scenario".to_owned(), p]).unwrap_or_default(), tail].concat().join(" ");
    for i in &o.external_sails {
        t.push_str(&format!("\n  sailtow sail {args} --sail {i}"));
        t.push_str(&format!("\n  python3 examples/python/sail_controller.py {py} --sail {i}"));
    }
    t
}

/// `0,2,4`.
fn list(sails: &[usize]) -> String {
    sails.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
}

/// The arguments a bridge shares with the loop's processes: the
/// scenario, the overrides, the run id (not the bench's or RT flags).
fn bridge_args(o: &RunOptions) -> Vec<String> {
    let mut a: Vec<String> = o.scenario.iter().map(|p| p.display().to_string()).collect();
    for s in &o.set {
        a.extend(["--set".into(), s.clone()]);
    }
    a.extend(["--run-id".into(), o.run_id.clone(), "--die-with-parent".into()]);
    a
}

fn spawn_exe(exe: &Path, args: &[String]) -> anyhow::Result<Child> {
    Command::new(exe)
        .args(args)
        .env(crate::clock::PARENT_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {}", exe.display()))
}

/// What to tell the user about the sails on another host: the command to
/// start there, with the same scenario and overrides.
fn remote_instructions(o: &RunOptions, r: &RemoteSails) -> String {
    let q = sh_quote;
    let mut a: Vec<String> = o.scenario.iter().map(|p| q(&p.display().to_string())).collect();
    for s in &o.set {
        a.extend(["--set".into(), q(s)]);
    }
    format!(
        "run {}: sails {} on another host: within {} s (loop.connect_timeout_s) start there, with the same scenario file:\n  sailtow sails {} --connect {} --sails {} --run-id {}",
        o.run_id,
        list(&r.sails),
        o.connect_timeout_s,
        a.join(" "),
        r.listen,
        list(&r.sails),
        q(&o.run_id)
    )
    .replace("sails  --connect", "sails --connect")
}

/// A word for a POSIX shell, quoted when it needs it.
#[must_use]
pub fn sh_quote(w: &str) -> String {
    if !w.is_empty() && w.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b)) {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

fn sail_args(common: &[String], g: &[usize]) -> Vec<String> {
    let mut a = common.to_vec();
    a.extend(["--sail".into(), g.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")]);
    a
}
