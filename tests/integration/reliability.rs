//! Reliability with real processes: dead peers, restarts, bad messages,
//! stalls, interruption. Each test holds the IPC lock.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, misbehaving_sail, sailtow_owned, scratch};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn exe(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_sailtow")).with_file_name(name)
}

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).expect("summary.json parses")
}

fn u(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// Pids of live processes whose command line contains every needle.
fn pids_with(needles: &[&str]) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else { continue };
        let cmd = String::from_utf8_lossy(&raw).replace('\0', " ");
        let zombie = std::fs::read_to_string(e.path().join("stat")).is_ok_and(|s| s.contains(") Z "));
        if !zombie && needles.iter().all(|n| cmd.contains(n)) {
            out.push(pid);
        }
    }
    out
}

fn kill(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a pid this test found; a vanished pid is harmless.
    unsafe {
        libc::kill(pid, sig);
    }
}

fn start_run(dir: &Path, run_id: &str, sets: &[&str]) -> Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sailtow"));
    c.args(["run", "--quiet", "--out", dir.to_str().unwrap(), "--run-id", run_id]);
    for s in sets {
        c.args(["--set", s]);
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("sailtow run starts")
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn killed_sails_are_restarted_and_the_plant_keeps_every_tick() {
    let _g = ipc_lock();
    let d = scratch("kills");
    let id = format!("kill-{}", std::process::id());
    // 12 s at 1 kHz: the 20 kills wait for each restart, whose backoff
    // doubles (to 2 s) for a sail killed again soon; under CI's parallel
    // load 6 s ended the run after 19 of them.
    let ticks = 12000;
    let tick_set = format!("loop.ticks={ticks}");
    let mut owned = Owned::new().run(&id);
    let mut run = start_run(&d, &id, &[&tick_set, "supervision.max_restarts=20"]);
    owned = owned.pid(run.id());
    wait_for("the six sails", Duration::from_secs(20), || pids_with(&["sailtow sail ", &id]).len() == 6);
    // Kill a seeded-random sail every 150 ms, 20 times.
    let mut rng = sailtow::rng::Rng::new(2024);
    let mut kills = 0;
    while kills < 20 {
        std::thread::sleep(Duration::from_millis(150));
        let i = (rng.next_u64() % 6) as usize;
        let pids = pids_with(&["sailtow sail ", &id, &format!("--sail {i} ")]);
        if let Some(p) = pids.first() {
            kill(*p, libc::SIGKILL);
            owned = owned.pid(*p as u32);
            kills += 1;
            // Let it be restarted before the next one.
            wait_for("the restart", Duration::from_secs(10), || {
                pids_with(&["sailtow sail ", &id, &format!("--sail {i} ")]).iter().any(|q| q != p)
            });
        }
        assert!(run.try_wait().unwrap().is_none(), "the run ended early after {kills} kills");
    }
    let out = run.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&d);
    assert_eq!(u(&s["counts"]["ticks"]), ticks, "the schedule kept every tick");
    let restarts: u64 = s["restarts"].as_array().unwrap().iter().map(u).sum();
    assert_eq!(restarts, 20);
    let late: u64 = s["counts"]["late_per_sail"].as_array().unwrap().iter().map(u).sum();
    assert!(late > 0, "killed sails were late");
    // Every output row of every sail is there: one per 60 ticks, plus the last.
    let rows = std::fs::read_to_string(d.join("trajectory.csv")).unwrap().lines().count() - 1;
    assert_eq!(rows as u64, (ticks / 60 + 1) * 6);
    let sup = std::fs::read_to_string(d.join("supervision.csv")).unwrap();
    assert_eq!(sup.lines().filter(|l| l.contains(",restart,")).count(), 20);
    assert_backoff(&sup, 0.05, 2.0);
    assert_eq!(s["ended_by"], "completed");
    // What the killed sails left, sailtow cleaned up.
    assert_no_leftovers(&owned.folder(&d));
    std::fs::remove_dir_all(d).unwrap();
}

/// Every restart in supervision.csv came after its backoff, and each
/// backoff is the one `[supervision]` asks for (first, doubled while the
/// process kept dying within `max_s`, at most `max_s`).
fn assert_backoff(sup: &str, first_s: f64, max_s: f64) {
    let rows: Vec<(f64, String, String, String)> = sup
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.splitn(4, ',').collect();
            (f[0].parse().unwrap(), f[1].to_string(), f[2].to_string(), f[3].trim_matches('"').to_string())
        })
        .collect();
    let mut checked = 0;
    for (k, (t, who, what, detail)) in rows.iter().enumerate() {
        if what != "backoff" {
            continue;
        }
        let wait_s: f64 = detail.split(' ').next().unwrap().parse().unwrap();
        // The incarnation that died: its start (the previous restart of this
        // process, or the run's start) to its exit (the row before this).
        let born = rows[..k].iter().rev().find(|r| &r.1 == who && r.2 == "restart").map_or(0.0, |r| r.0);
        let prev_wait = rows[..k]
            .iter()
            .rev()
            .find(|r| &r.1 == who && r.2 == "backoff")
            .map(|r| r.3.split(' ').next().unwrap().parse::<f64>().unwrap());
        let died = rows[..k].iter().rev().find(|r| &r.1 == who && r.2 == "exit").unwrap().0;
        let expected = match prev_wait {
            Some(w) if died - born < max_s - 0.002 => (2.0 * w).min(max_s),
            _ => first_s,
        };
        if (died - born - max_s).abs() > 0.01 {
            assert!((wait_s - expected).abs() < 1.5e-3, "{who}: backoff {wait_s} s, expected {expected} s\n{sup}");
        }
        let restart = rows[k + 1..].iter().find(|r| &r.1 == who && r.2 == "restart").expect("restarted");
        assert!(
            restart.0 >= t + wait_s - 0.002,
            "{who} restarted at {} before its backoff {t} + {wait_s}\n{sup}",
            restart.0
        );
        checked += 1;
    }
    assert!(checked > 0, "no backoff in\n{sup}");
}

#[test]
fn a_sail_that_dies_for_good_ends_the_run_as_sail_failed_with_everything_written() {
    let _g = ipc_lock();
    let d = scratch("sailfail");
    let id = format!("sf-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let run = start_run(&d, &id, &["loop.ticks=1000000", "run.duration_s=1000000", "supervision.max_restarts=0"]);
    wait_for("the six sails", Duration::from_secs(20), || pids_with(&["sailtow sail ", &id]).len() == 6);
    std::thread::sleep(Duration::from_millis(1000));
    let victim = pids_with(&["sailtow sail ", &id, "--sail 4 "]);
    let owned = owned.pid(run.id()).pid(victim[0] as u32);
    kill(victim[0], libc::SIGKILL);
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("sail 4 exited with signal: 9") && err.contains("0 restarts of 0 allowed"), "{err}");
    let s = summary(&d);
    assert_eq!(s["ended_by"], "sail_failed", "{s}");
    assert_eq!(s["interrupted"], false);
    assert!(s["error"].as_str().is_some_and(|e| e.contains("sail 4 exited")), "{s}");
    let ticks = u(&s["counts"]["ticks"]);
    assert!(ticks > 500, "{ticks} ticks before the sail died");
    let rows = std::fs::read_to_string(d.join("trajectory.csv")).unwrap().lines().count() as u64 - 1;
    assert!(rows >= (ticks / 60) * 6, "{rows} rows for {ticks} ticks");
    assert!(pids_with(&[&id]).is_empty());
    // What the killed sail left, sailtow cleaned up.
    assert_no_leftovers(&owned.folder(&d));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_killed_plant_is_noticed_by_every_sail_and_reported() {
    let _g = ipc_lock();
    let d = scratch("plantkill");
    let id = format!("pk-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let run = start_run(&d, &id, &["loop.ticks=1000000", "run.duration_s=1000000", "loop.peer_timeout_s=1"]);
    wait_for("the six sails", Duration::from_secs(20), || pids_with(&["sailtow sail ", &id]).len() == 6);
    std::thread::sleep(Duration::from_millis(500));
    let plant = pids_with(&["sailtow plant ", &id]);
    assert_eq!(plant.len(), 1);
    let owned = owned.pid(run.id()).pid(plant[0] as u32);
    kill(plant[0], libc::SIGKILL);
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("the plant exited with signal: 9"), "{err}");
    assert!(err.contains("the plant is gone"), "sails report the dead plant: {err}");
    let sup = std::fs::read_to_string(d.join("supervision.csv")).unwrap();
    assert_eq!(
        sup.lines()
            .filter(|l| l.starts_with(|c: char| c.is_ascii_digit())
                && l.contains("sail")
                && l.contains("exit status: 3"))
            .count(),
        6,
        "{sup}"
    );
    assert!(pids_with(&[&id]).is_empty());
    // What the killed plant left, the orchestrator cleaned up.
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_killed_orchestrator_takes_its_children_with_it() {
    let _g = ipc_lock();
    let d = scratch("orchkill");
    let id = format!("ok-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let mut run = start_run(&d, &id, &["loop.ticks=1000000", "run.duration_s=1000000"]);
    let orchestrator = run.id();
    wait_for("the six sails", Duration::from_secs(20), || pids_with(&["sailtow sail ", &id]).len() == 6);
    kill(run.id() as i32, libc::SIGKILL);
    let _ = run.wait();
    wait_for("the children to exit", Duration::from_secs(10), || pids_with(&[&id]).is_empty());
    // The plant saw SIGTERM (parent-death signal) and wrote what it had.
    wait_for("summary.json", Duration::from_secs(5), || d.join("summary.json").exists());
    assert_eq!(summary(&d)["interrupted"], true);
    // Only the killed orchestrator's own node can be left (dead: nothing
    // of sailtow outlives it to clean it up; iceoryx2 removes it when any
    // node is created or dropped, as the children's were). The test
    // removes it, and nothing else.
    let owned = owned.pid(orchestrator).folder(&d);
    let node = format!("sailtow-orchestrator-{id}");
    let left = owned.leftovers();
    let its = |l: &String| l.contains(&node) || l.ends_with(&format!("(made by pid {orchestrator})"));
    assert!(left.iter().all(its), "only the orchestrator's node may be left: {left:#?}");
    let removed = owned.remove_dead_nodes();
    assert!(removed.iter().all(|n| n == &node), "{removed:?}");
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn sigint_flushes_everything_and_marks_the_summary_interrupted() {
    let _g = ipc_lock();
    let d = scratch("sigint");
    let id = format!("int-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let run = start_run(&d, &id, &["loop.ticks=1000000", "run.duration_s=1000000"]);
    let owned = owned.pid(run.id());
    wait_for("the six sails", Duration::from_secs(20), || pids_with(&["sailtow sail ", &id]).len() == 6);
    std::thread::sleep(Duration::from_millis(2500));
    kill(run.id() as i32, libc::SIGINT);
    let out = run.wait_with_output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"));
    let s = summary(&d);
    assert_eq!(s["interrupted"], true);
    assert_eq!(s["ended_by"], "interrupted");
    let ticks = u(&s["counts"]["ticks"]);
    assert!(ticks > 1000, "{ticks} ticks before the interrupt");
    let rows = std::fs::read_to_string(d.join("trajectory.csv")).unwrap().lines().count() as u64 - 1;
    assert!(rows >= (ticks / 60) * 6, "{rows} rows for {ticks} ticks");
    let hlog = std::fs::read_to_string(d.join("latency.hlog")).unwrap();
    assert!(hlog.matches("Tag=round_trip,").count() >= 2, "one interval per second");
    assert!(pids_with(&[&id]).is_empty());
    assert_no_leftovers(&owned.folder(&d));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bad_controls_are_discarded_counted_and_never_integrated() {
    let _g = ipc_lock();
    let d = scratch("badmsg");
    let id = format!("bad-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let ticks = 1200u64;
    let dur = format!("run.duration_s={ticks}");
    let sets = ["--set", "loop.mode=lockstep", "--set", &dur];
    let sim = d.join("sim");
    let o = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(["sim", "--quiet", "--out", sim.to_str().unwrap()])
        .args(sets)
        .output()
        .unwrap();
    assert!(o.status.success());
    let plant = Command::new(exe("sailtow-plant"))
        .args(sets)
        .args(["--run-id", &id, "--out", d.join("run").to_str().unwrap()])
        .spawn()
        .unwrap();
    // Sail 0 is a sail process; sails 1–5 are threads of this test over
    // real iceoryx2 whose port sends a bad control before each good one.
    use sailtow::node::testing::Misbehave;
    let mut good = Command::new(exe("sailtow-sail")).args(sets).args(["--run-id", &id, "--sail", "0"]).spawn().unwrap();
    let modes = [Misbehave::Nan, Misbehave::Huge, Misbehave::WrongTick, Misbehave::WrongSail, Misbehave::Duplicate];
    let scenario_sets = ["loop.mode=lockstep", dur.as_str()];
    let bad: Vec<_> = modes.iter().enumerate().map(|(i, m)| misbehaving_sail(&id, i + 1, &scenario_sets, *m)).collect();
    let mut plant = plant;
    assert!(plant.wait().unwrap().success());
    assert!(good.wait().unwrap().success());
    for s in bad {
        let r = s.join().unwrap().unwrap();
        assert_eq!(r.controls, ticks + 1, "every tick and the final state answered");
    }
    let s = summary(&d.join("run"));
    let c = &s["counts"];
    assert_eq!(u(&c["ticks"]), ticks);
    assert_eq!(u(&c["complete"]), ticks);
    // Each bad control comes before its good one, in the same tick; the
    // final state's answers are counted too (one more each).
    assert!((2 * ticks..=2 * ticks + 2).contains(&u(&c["rejected"])), "rejected {}", c["rejected"]);
    assert!((ticks..=ticks + 1).contains(&u(&c["wrong_tick"])), "wrong_tick {}", c["wrong_tick"]);
    assert!((ticks..=ticks + 1).contains(&u(&c["wrong_sail"])), "wrong_sail {}", c["wrong_sail"]);
    // A second copy is a duplicate if it is in before the tick ends, stale after.
    let dup_or_stale = u(&c["duplicate"]) + u(&c["stale_per_sail"][5]);
    assert!((ticks - 1..=ticks + 1).contains(&dup_or_stale), "duplicate + stale {dup_or_stale}");
    // None of them reached the dynamics.
    assert_eq!(s["trajectory_hash"], summary(&sim)["trajectory_hash"]);
    assert_no_leftovers(&owned.pid(plant.id()).pid(good.id()));
    std::fs::remove_dir_all(d).unwrap();
}

/// The poll period behind every wait (docs/ICD.md): a lost wake-up costs
/// at most this.
const POLL_PERIOD_NS: u64 = 10_000_000;

/// A lockstep run of `ticks` ticks with the `--set` overrides `sets` (2
/// sails), checked to complete every tick and to equal `sailtow sim` with
/// the same overrides, leaving nothing behind; its summary.json.
fn lockstep_run_equal_to_sim(name: &str, ticks: u64, sets: &[&str]) -> serde_json::Value {
    let d = scratch(name);
    let mut owned = Owned::new();
    let n = format!("loop.ticks={ticks}");
    let sets: Vec<&str> =
        ["loop.mode=lockstep", "sail.count=2", &n].iter().chain(sets).flat_map(|s| ["--set", s]).collect();
    let run = d.join("run");
    let o = sailtow_owned(&mut owned, &[["run", "--quiet", "--out", run.to_str().unwrap()].as_slice(), &sets].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&run);
    assert_eq!(u(&s["counts"]["ticks"]), ticks);
    assert_eq!(u(&s["counts"]["complete"]), ticks);
    assert_eq!(s["ended_by"], "completed");
    // A lost notification changes the timing only, never the trajectory.
    let sim = d.join("sim");
    let o = sailtow_owned(&mut owned, &[["sim", "--quiet", "--out", sim.to_str().unwrap()].as_slice(), &sets].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(s["trajectory_hash"], summary(&sim)["trajectory_hash"]);
    assert_no_leftovers(&owned.folder(&run));
    std::fs::remove_dir_all(d).unwrap();
    s
}

/// Every wait of the plant polls: with both sails' notifications lost
/// (`faults.lost_notify_sails`), each tick's controls are found only by
/// the plant's poll, and a lockstep run still completes every tick, each
/// such wait counted as a lost wake-up. A wait without a poll would end
/// only at the 100 ms republish, which the sails do not answer again, and
/// the run would fail at the peer timeout with no lost wake-up counted.
#[test]
fn a_lost_notification_is_found_by_the_poll_on_every_tick() {
    let _g = ipc_lock();
    assert_eq!(sailtow::node::transport::POLL_NS, POLL_PERIOD_NS, "the poll period the doc assumes");
    let ticks = 200_u64;
    // Each control goes out 2 ms after its state, so it is never in by the
    // plant's first look and the plant always waits.
    let faults = ["faults.lost_notify_sails=[0, 1]", "faults.delay=fixed", "faults.delay_us=2000"];
    let s = lockstep_run_equal_to_sim("lostnotify", ticks, &faults);
    // Every wait the plant made ended by its poll and found a control. A
    // control in before the plant's first look needs no wait: only a plant
    // kept off the CPU for the 2 ms gives one, so most ticks count. A tick
    // whose two controls the plant found at two polls counts twice.
    let lost = u(&s["counts"]["lost_wakeups"]);
    assert!(lost >= ticks / 2 && lost <= 2 * ticks, "lost wake-ups {lost} of {ticks} ticks, 2 sails");
}

/// Every wait of a sail polls: with `faults.lost_state_notify` the plant
/// never signals the sails' event, so each sail finds every state (and the
/// final STOP) by its own poll, and the lockstep run completes every tick
/// and equals sim. A sail wait without a poll would never see a state and
/// the run would end at the peer timeout.
#[test]
fn unannounced_states_are_found_by_every_sails_poll() {
    let _g = ipc_lock();
    lockstep_run_equal_to_sim("loststate", 100, &["faults.lost_state_notify=true"]);
}

#[test]
fn a_million_lockstep_ticks_without_a_long_stall() {
    let _g = ipc_lock();
    let d = scratch("million");
    let mut owned = Owned::new();
    let o = sailtow_owned(
        &mut owned,
        &[
            ["run", "--quiet", "--out", d.to_str().unwrap()].as_slice(),
            &["--set", "loop.mode=lockstep", "--set", "sail.count=2", "--set", "loop.ticks=1000000"],
            &["--set", "run.duration_s=1000000", "--set", "run.output_every_s=100000"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_no_leftovers(&owned.folder(&d));
    let s = summary(&d);
    let c = &s["counts"];
    assert_eq!(u(&c["ticks"]), 1_000_000);
    assert_eq!(u(&c["complete"]), 1_000_000);
    // Every stall (a wait > 10 ms without progress) is counted and the
    // longest is reported; the deadline poll bounds each one far below the
    // peer timeout (no stall ever needed rescue by a timeout).
    let stalls = u(&c["stalls"]);
    let max_stall_us = u(&c["max_stall_us"]);
    eprintln!("1e6 lockstep ticks: {stalls} stalls, longest {max_stall_us} µs, {} republished", c["republished"]);
    assert!(max_stall_us < 1_000_000, "a stall of {max_stall_us} µs");
    // A republish (after 100 ms without progress) is itself a stall, so it
    // is always among the counted ones. On a loaded machine a few happen.
    assert!(u(&c["republished"]) <= stalls, "republished {} > stalls {stalls}", c["republished"]);
    // A lost wake-up is a stall the plant's poll period ended.
    assert!(u(&c["lost_wakeups"]) <= stalls, "lost wake-ups {} > stalls {stalls}", c["lost_wakeups"]);
    // stalls.csv traces every stall: each has a row per sail that ended
    // it, and the stamps of one clock are in order.
    let log = std::fs::read_to_string(d.join("stalls.csv")).unwrap();
    let mut lines = log.lines();
    assert_eq!(lines.next(), Some(sailtow::runfolder::STALLS_HEADER));
    let mut seen = std::collections::BTreeSet::new();
    let mut unexplained_ns = 0_u64;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let n = |k: usize| f[k].parse::<u64>().unwrap_or_else(|e| panic!("field {k} of {l}: {e}"));
        seen.insert(n(0));
        let (published, received, sent, observed) = (n(3), n(5), n(6), n(7));
        assert!(published <= received && received <= sent && sent <= observed, "stamps out of order: {l}");
        assert!(n(2) < 2, "a sail of the run: {l}");
        if !f[8].is_empty() {
            assert!(n(8) >= published && n(8) <= observed, "noticed within the stall: {l}");
        }
        // How far past its notice a stall lasted beyond what the run-queue
        // and steal time in it explain (docs/ICD.md "Stalls"). Reported,
        // not bounded: a page-in or reclaim (the process blocked, not
        // queued) on a shared runner shows here too, and a wall-clock
        // bound on a noisy machine is not a test. That every wait polls is
        // tested by counts instead (a_lost_notification_is_found_by_the_poll_on_every_tick).
        if !f[8].is_empty() && !f[9].is_empty() && !f[10].is_empty() && !f[11].is_empty() {
            let window = observed - n(8);
            let explained = n(9) + n(10) + n(11) + 10_000_000 + POLL_PERIOD_NS;
            unexplained_ns = unexplained_ns.max(window.saturating_sub(explained));
        }
    }
    eprintln!(
        "1e6 lockstep ticks: at most {unexplained_ns} ns of a stall past its notice unexplained by queueing or steal"
    );
    assert_eq!(seen, (1..=stalls).collect(), "one or more rows per stall, numbered 1..={stalls}");
    std::fs::remove_dir_all(d).unwrap();
}
