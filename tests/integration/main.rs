//! The one integration-test binary. Modules:
//! - `cli`: the `sailtow` command line as a user runs it (exit codes,
//!   JSON keys, files written, error texts).
//! - `run_loop`: the real-time loop with real processes and iceoryx2 shared
//!   memory (serialized by [`ipc_lock`]).
//! - `leaks`: the leak check every such test ends with ([`leaks::Owned`]:
//!   only the test's own services, nodes and segments, found through
//!   iceoryx2's listing, so it passes while other iceoryx2 programs run).
//! - `scenario`: scenario files, good and bad, through `sailtow scenario check`.
//! - `inject`: noise, actuator, perturbation and fault injection end to end, and replay.
//! - `soak`: `sailtow soak` (intervals.csv, procs.csv, soak.json, the
//!   verdict's exit statuses, SIGTERM, bad durations).
//! - `realtime`: `--rt-priority`, `--cpu-affinity`, `--mlockall`,
//!   `--timer-slack-ns` on run, bench and soak, read back from /proc.
//! - `garbage`: every subcommand, flag (from clap) and scenario key (from
//!   the schema) with extreme and garbage values: each case ends in time,
//!   with no panic, abort or signal, and a documented exit status.
//! - `montecarlo`: Monte Carlo across machines: `--shard K/N` processes
//!   merged (`montecarlo merge`) equal one run, file for file; what the
//!   merge refuses; case timeouts and retries; `--dry-run`.
//! - `recording`: run.mcap of sim and of a lockstep run with faults, read
//!   by the Python `mcap` package (PyPI, the venv of `python`), message
//!   counts against the CSV files.
//! - `netns`: `sailtow::netns`, two hosts on one machine (network and
//!   mount namespaces joined by a veth pair; root only): TCP across, the
//!   addresses only inside, private /dev/shm and /tmp with the kept paths
//!   shared, an iceoryx2 run inside one host, nothing left after removal.
//! - `link`: the loop across two such hosts (`sailtow run --remote-sails
//!   --listen`, `sailtow sails --connect`, `sailtow-bridge` over Zenoh):
//!   lockstep equal to sim with and without network faults, a realtime
//!   1 kHz run's link figures and clock offset, a 5 s outage, a killed
//!   sail host under each supervision policy.
//! - `regress`: golden files (tests/data/regress): the trajectory hash and
//!   key figures of the loose, tight and rehearsal examples, sim and
//!   lockstep; `SAILTOW_REGEN=1` rewrites them (README).

mod cli;
mod garbage;
mod inject;
mod leaks;
mod link;
mod live;
mod montecarlo;
mod netns;
mod python;
mod realtime;
mod recording;
mod regress;
mod reliability;
mod run_loop;
mod scenario;
mod security;
mod soak;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Run the `sailtow` binary with `args`.
pub fn sailtow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sailtow")).args(args).output().expect("sailtow runs")
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sailtow-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// A JSON file, with its path in the panic message if it cannot be read.
pub fn read_json(p: &std::path::Path) -> serde_json::Value {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&t).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Parse stdout as JSON, with the output in the panic message otherwise.
pub fn json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

/// A sail played by a thread of this test process, over real iceoryx2,
/// through a port that breaks the protocol as `mode` says
/// (`sailtow::node::testing`): the real sail loop, wrong messages on the
/// wire. `sets` are the scenario overrides (KEY=VALUE).
pub fn misbehaving_sail(
    run_id: &str,
    sail: usize,
    sets: &[&str],
    mode: sailtow::node::testing::Misbehave,
) -> std::thread::JoinHandle<Result<sailtow::node::sail::SailReport, sailtow::node::LoopError>> {
    use sailtow::node::{ipc::IpcSailPort, plant::NoHooks, sail, testing::Misbehaving};
    let sets: Vec<String> = sets.iter().map(ToString::to_string).collect();
    let s = sailtow::scenario::parse_with_overrides(sailtow::scenario::DEFAULT_SCENARIO_TOML, "test", &sets).unwrap();
    let setup = sailtow::sim::Setup::from_scenario(&s);
    let o = sail::SailOptions::new(run_id, vec![sail], &s, setup.injector.clone());
    std::thread::spawn(move || {
        let label = sail::sails_label(&o.sails);
        let Some(port) = IpcSailPort::connect(&o.run_id, &o.sails, &label, o.connect_timeout_s)? else {
            return Ok(sail::SailReport { controls: 0 });
        };
        sail::sail_loop(&mut Misbehaving::new(port, mode), &o, &setup.controller, &mut NoHooks)
    })
}

static IPC: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Serialize the tests that run iceoryx2 processes: each still runs its
/// own processes concurrently. The leak check needs no lock (it looks at
/// the test's own objects only); the lock keeps realtime runs from sharing
/// the two cores with each other, and keeps any node creation away from
/// the tests that look at a dead node before anything cleans it up
/// (iceoryx2 cleans every dead node when a node is created).
pub fn ipc_lock() -> std::sync::MutexGuard<'static, ()> {
    IPC.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Run the `sailtow` binary with `args`, and add its process to `owned`:
/// every run id it picks (`r<pid>-…`) and everything it creates.
pub fn sailtow_owned(owned: &mut leaks::Owned, args: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sailtow runs");
    *owned = std::mem::take(owned).process(child.id());
    child.wait_with_output().expect("sailtow runs")
}

/// Fail, naming each, if anything of `owned` is left in iceoryx2.
pub fn assert_no_leftovers(owned: &leaks::Owned) {
    let left = owned.leftovers();
    assert!(left.is_empty(), "left in iceoryx2: {left:#?}");
}
