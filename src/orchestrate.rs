//! Spawn, supervise and collect the processes of a real-time run: one
//! `sailtow-plant` and one `sailtow-sail` per sail, found beside the
//! running executable.

use crate::node::{catch_termination, cleanup_dead_nodes, create_node, termination_requested};
use crate::procfs::ProcRt;
use crate::rt::RtSettings;
use crate::scenario::OnSailExit;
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
    /// Extra arguments for one sail's process (tests: `--wire-version 2`).
    pub sail_extra_args: Vec<(usize, Vec<String>)>,
    /// Extra arguments for every process (bench: `--trivial`).
    pub extra_args: Vec<String>,
    /// Extra arguments for the plant (soak: `--report-every-s`; replay:
    /// `--replay-late FILE`).
    pub plant_extra_args: Vec<String>,
    /// Real-time settings every process applies to itself.
    pub rt: RtSettings,
    /// What to do when a sail dies.
    pub on_sail_exit: OnSailExit,
    /// Restarts allowed per sail.
    pub max_restarts: u64,
    /// How long sails may take to notice a dead plant [s].
    pub peer_timeout_s: f64,
}

/// One supervision event (also a row of supervision.csv).
#[derive(Debug, Clone, serde::Serialize)]
pub struct SupervisionEvent {
    /// Seconds since the run started.
    pub t_wall_s: f64,
    /// Which process: "plant" or "sail <i>".
    pub process: String,
    /// "exit", "restart", "killed".
    pub event: &'static str,
    /// Exit status or reason.
    pub detail: String,
}

/// The real-time settings in force for one process, read from /proc while
/// it ran: the last of the samples taken 0.1, 0.2 and 0.5 s after the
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
/// first seen]: a few early samples, so that short runs have one and the
/// last is taken after the process applied its settings (first thing it
/// does), then no more. A restarted process (a new pid) is sampled anew.
/// Reading /proc once a second for every process made a late tick about
/// once a second at 1 kHz on two cores.
const RT_SAMPLES_S: [f64; 3] = [0.1, 0.2, 0.5];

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

fn terminate(c: &mut Child) {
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
#[allow(clippy::too_many_lines)]
pub fn orchestrate_with(o: &RunOptions, on_poll: &mut dyn FnMut(&LiveProcesses)) -> anyhow::Result<RunOutcome> {
    catch_termination();
    let node = create_node(&format!("sailtow-orchestrator-{}", o.run_id))?;
    let mut cleanups = cleanup_dead_nodes(&node);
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
    plant_args.extend(["--out".into(), o.out_dir.display().to_string()]);
    plant_args.extend(o.plant_extra_args.iter().cloned());
    if o.status_line {
        plant_args.push("--status".into());
    }
    let start = crate::clock::Stopwatch::start();
    let mut plant = spawn(&o.exe, "plant", &plant_args, 0)?;
    // The sail processes: one per sail, or one playing them all.
    let groups: Vec<Vec<usize>> = match o.sail_processes {
        crate::scenario::SailProcesses::PerSail => (0..o.sails).map(|i| vec![i]).collect(),
        crate::scenario::SailProcesses::One => vec![(0..o.sails).collect()],
    };
    let names: Vec<String> = groups.iter().map(|g| crate::node::sail::sails_label(g)).collect();
    let sail_args = |g: &[usize]| {
        let mut a = common.clone();
        a.extend(["--sail".into(), g.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")]);
        for (k, extra) in &o.sail_extra_args {
            if g.contains(k) {
                a.extend(extra.iter().cloned());
            }
        }
        a
    };
    let mut procs: Vec<Option<Child>> = Vec::with_capacity(groups.len());
    for g in &groups {
        procs.push(Some(spawn(&o.exe, "sail", &sail_args(g), 0)?));
    }
    let mut sail_status: Vec<Option<ExitStatus>> = vec![None; o.sails];
    let mut failures = Vec::new();
    let mut interrupted = false;
    let mut plant_status = None;
    // Restarts per sail process (each of its sails counts them).
    let mut group_restarts = vec![0u64; groups.len()];
    let mut events: Vec<SupervisionEvent> = Vec::new();
    let ev = |process: String, event: &'static str, detail: String| SupervisionEvent {
        t_wall_s: start.elapsed_s(),
        process,
        event,
        detail,
    };
    let mut realtime: Vec<Option<ProcessRt>> = vec![None; groups.len() + 1];
    // Per slot: the pid being sampled, when it was first seen, samples taken.
    let mut rt_sampling: Vec<(u32, f64, usize)> = vec![(0, 0.0, 0); groups.len() + 1];
    let mut live: Vec<(String, u32)> = Vec::with_capacity(groups.len() + 1);
    // Supervise: poll every 20 ms (a wait with a deadline, never a spin).
    while plant_status.is_none() {
        if termination_requested() && !interrupted {
            interrupted = true;
            terminate(&mut plant);
        }
        if let Some(st) = plant.try_wait().context("waiting for the plant")? {
            plant_status = Some(st);
            break;
        }
        for (gi, slot) in procs.iter_mut().enumerate() {
            if let Some(c) = slot
                && let Some(st) = c.try_wait().context("waiting for a sail")?
            {
                for i in &groups[gi] {
                    sail_status[*i] = Some(st);
                }
                *slot = None;
                // Its publisher slots are free again only once its node is cleaned.
                cleanups += cleanup_dead_nodes(&node);
                events.push(ev(names[gi].clone(), "exit", st.to_string()));
                // Exit 0 is a sail that got STOP (the plant is finishing).
                if interrupted || st.success() {
                    continue;
                }
                if o.on_sail_exit == OnSailExit::Restart && group_restarts[gi] < o.max_restarts {
                    group_restarts[gi] += 1;
                    for i in &groups[gi] {
                        sail_status[*i] = None;
                    }
                    *slot = Some(spawn(&o.exe, "sail", &sail_args(&groups[gi]), group_restarts[gi])?);
                    events.push(ev(
                        names[gi].clone(),
                        "restart",
                        format!("restart {} of {}", group_restarts[gi], o.max_restarts),
                    ));
                } else {
                    failures.push(format!(
                        "{} exited with {st} before the plant finished ({} restarts of {} allowed)",
                        names[gi], group_restarts[gi], o.max_restarts
                    ));
                    // Stop the plant so it writes what it measured.
                    terminate(&mut plant);
                }
            }
        }
        // The live processes; slot k of `realtime` is the plant (0) or sail process k − 1.
        live.clear();
        live.push(("plant".into(), plant.id()));
        let mut slots = vec![0];
        for (gi, c) in procs.iter().enumerate() {
            if let Some(c) = c {
                live.push((names[gi].clone(), c.id()));
                slots.push(gi + 1);
            }
        }
        let now_s = start.elapsed_s();
        for ((name, pid), k) in live.iter().zip(&slots) {
            let (seen_pid, seen_s, taken) = &mut rt_sampling[*k];
            if *seen_pid != *pid {
                (*seen_pid, *seen_s, *taken) = (*pid, now_s, 0);
            }
            if RT_SAMPLES_S.get(*taken).is_some_and(|due| now_s - *seen_s >= *due) {
                *taken += 1;
                if let Some(rt) = crate::procfs::realtime(*pid) {
                    realtime[*k] = Some(ProcessRt { process: name.clone(), pid: *pid, sampled_at_s: now_s, rt });
                }
            }
        }
        on_poll(&live);
        crate::clock::sleep_ms(20);
    }
    let plant_st = plant_status.unwrap_or_else(|| plant.wait().expect("plant exit status"));
    cleanups += cleanup_dead_nodes(&node);
    events.push(ev("plant".into(), "exit", plant_st.to_string()));
    // The sails got STOP, or notice a dead plant within peer_timeout_s;
    // give them that long, then end stragglers.
    let grace_s = if plant_st.success() { 3.0 } else { o.peer_timeout_s + 2.0 };
    let t = crate::clock::Stopwatch::start();
    for (gi, slot) in procs.iter_mut().enumerate() {
        if let Some(c) = slot {
            loop {
                if let Some(st) = c.try_wait().context("waiting for a sail")? {
                    for i in &groups[gi] {
                        sail_status[*i] = Some(st);
                    }
                    events.push(ev(names[gi].clone(), "exit", st.to_string()));
                    if !st.success() && !interrupted && plant_st.success() {
                        failures.push(format!("{} exited with {st}", names[gi]));
                    }
                    break;
                }
                if t.elapsed_s() > grace_s {
                    let _ = c.kill();
                    let _ = c.wait();
                    events.push(ev(names[gi].clone(), "killed", "did not stop after the plant ended".into()));
                    failures.push(format!("{} did not stop after the plant ended: killed", names[gi]));
                    break;
                }
                crate::clock::sleep_ms(10);
            }
        }
    }
    cleanups += cleanup_dead_nodes(&node);
    if !plant_st.success() && !interrupted {
        failures.push(format!("the plant exited with {plant_st}"));
    }
    let mut restarts = vec![0u64; o.sails];
    for (g, r) in groups.iter().zip(&group_restarts) {
        for i in g {
            restarts[*i] = *r;
        }
    }
    Ok(RunOutcome {
        plant: plant_st,
        sails: sail_status,
        failures,
        cleanups,
        interrupted,
        restarts,
        events,
        realtime: realtime.into_iter().flatten().collect(),
    })
}
