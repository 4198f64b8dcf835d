//! Spawn, supervise and collect the processes of a real-time run: one
//! `sailtow-plant` and one `sailtow-sail` per sail, found beside the
//! running executable.

use crate::node::{cleanup_dead_nodes, create_node};
use anyhow::{Context, bail};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How a run is started.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Scenario file (None: the embedded default).
    pub scenario: Option<PathBuf>,
    /// `--set` overrides passed to every process.
    pub set: Vec<String>,
    /// Number of sails (one process each).
    pub sails: usize,
    /// Run folder.
    pub out_dir: PathBuf,
    /// Run id.
    pub run_id: String,
    /// Plant prints a live status line.
    pub status_line: bool,
    /// Folder holding `sailtow-plant` and `sailtow-sail`.
    pub exe_dir: PathBuf,
    /// Extra arguments for one sail's process (tests: `--wire-version 2`).
    pub sail_extra_args: Vec<(usize, Vec<String>)>,
}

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
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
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

/// The folder of the running executable (where cargo puts the siblings).
///
/// # Errors
/// When the executable's path cannot be found.
pub fn exe_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the running executable")?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

fn spawn(exe: &Path, args: &[String]) -> anyhow::Result<Child> {
    Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {} (build it with `cargo build --release --bins`)", exe.display()))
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
    // SAFETY: installing a handler that only stores an atomic flag.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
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
    let mut plant_args = common.clone();
    plant_args.extend(["--out".into(), o.out_dir.display().to_string()]);
    if o.status_line {
        plant_args.push("--status".into());
    }
    let plant_exe = o.exe_dir.join("sailtow-plant");
    let sail_exe = o.exe_dir.join("sailtow-sail");
    if !sail_exe.exists() {
        bail!("cannot find {} (build it with `cargo build --release --bins`)", sail_exe.display());
    }
    let mut plant = spawn(&plant_exe, &plant_args)?;
    let mut sails: Vec<Option<Child>> = Vec::with_capacity(o.sails);
    for i in 0..o.sails {
        let mut a = common.clone();
        a.extend(["--sail".into(), i.to_string()]);
        for (k, extra) in &o.sail_extra_args {
            if *k == i {
                a.extend(extra.iter().cloned());
            }
        }
        sails.push(Some(spawn(&sail_exe, &a)?));
    }
    let mut sail_status: Vec<Option<ExitStatus>> = vec![None; o.sails];
    let mut failures = Vec::new();
    let mut interrupted = false;
    let mut plant_status = None;
    // Supervise: poll every 20 ms (a wait with a deadline, never a spin).
    while plant_status.is_none() {
        if STOP.load(Ordering::SeqCst) && !interrupted {
            interrupted = true;
            terminate(&mut plant);
        }
        if let Some(st) = plant.try_wait().context("waiting for the plant")? {
            plant_status = Some(st);
            break;
        }
        for (i, slot) in sails.iter_mut().enumerate() {
            if let Some(c) = slot
                && let Some(st) = c.try_wait().context("waiting for a sail")?
            {
                sail_status[i] = Some(st);
                *slot = None;
                cleanups += cleanup_dead_nodes(&node);
                if !st.success() {
                    failures.push(format!("sail {i} exited with {st} before the plant finished"));
                    // The plant cannot complete a lockstep run without it:
                    // stop it so it writes what it measured.
                    terminate(&mut plant);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let plant_st = plant_status.unwrap_or_else(|| plant.wait().expect("plant exit status"));
    cleanups += cleanup_dead_nodes(&node);
    // The sails got STOP; give them a moment, then end stragglers.
    let t = Instant::now();
    for (i, slot) in sails.iter_mut().enumerate() {
        if let Some(c) = slot {
            loop {
                if let Some(st) = c.try_wait().context("waiting for a sail")? {
                    sail_status[i] = Some(st);
                    if !st.success() && !interrupted {
                        failures.push(format!("sail {i} exited with {st}"));
                    }
                    break;
                }
                if t.elapsed() > Duration::from_secs(3) {
                    let _ = c.kill();
                    let _ = c.wait();
                    failures.push(format!("sail {i} did not stop after the plant ended: killed"));
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
    cleanups += cleanup_dead_nodes(&node);
    if !plant_st.success() && !interrupted {
        failures.push(format!("the plant exited with {plant_st}"));
    }
    Ok(RunOutcome { plant: plant_st, sails: sail_status, failures, cleanups, interrupted })
}
