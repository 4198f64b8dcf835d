//! The real-time loop with real processes and real shared memory.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, json, read_json, sailtow, sailtow_owned, scratch};
use std::process::{Command, Stdio};

fn summary(dir: &std::path::Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).expect("summary.json parses")
}

fn sim_hash(dir: &std::path::Path, sets: &[&str]) -> String {
    let mut args = vec!["sim", "--quiet", "--out", dir.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = sailtow(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    summary(dir)["trajectory_hash"].as_str().unwrap().to_string()
}

fn run_args<'a>(dir: &'a str, sets: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", "--quiet", "--out", dir];
    for s in sets {
        args.extend(["--set", *s]);
    }
    args
}

const LOCKSTEP: [&str; 2] = ["loop.mode=lockstep", "run.duration_s=1500"];

#[test]
fn lockstep_with_six_sail_processes_reproduces_sim_bit_for_bit() {
    let _g = ipc_lock();
    let d = scratch("lockstep");
    let (sim_dir, run_dir) = (d.join("sim"), d.join("run"));
    let h = sim_hash(&sim_dir, &LOCKSTEP);
    let mut owned = Owned::new();
    let o = sailtow_owned(&mut owned, &run_args(run_dir.to_str().unwrap(), &LOCKSTEP));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_no_leftovers(&owned.folder(&run_dir));
    let s = summary(&run_dir);
    assert_eq!(s["trajectory_hash"].as_str().unwrap(), h);
    assert_eq!(s["counts"]["ticks"], 1500);
    assert_eq!(s["counts"]["complete"], 1500);
    assert_eq!(s["scenario"]["sail"]["count"], 6);
    let a = std::fs::read(sim_dir.join("trajectory.csv")).unwrap();
    let b = std::fs::read(run_dir.join("trajectory.csv")).unwrap();
    assert!(a == b, "trajectory.csv of run and sim differ");
    // A changed seed changes the hash.
    let h2 = sim_hash(&d.join("sim2"), &["loop.mode=lockstep", "run.duration_s=1500", "initial.seed=2"]);
    assert_ne!(h, h2);
    std::fs::remove_dir_all(d).unwrap();
}

/// One run length for every command: the default scenario as typed (only
/// the loop's mode changed) runs the same ticks in `sim` and in a lockstep
/// `sailtow run`, and so the same trajectory, bit for bit.
#[test]
fn default_scenario_as_typed_lockstep_run_equals_sim() {
    let _g = ipc_lock();
    let d = scratch("as-typed");
    let (sim_dir, run_dir) = (d.join("sim"), d.join("run"));
    let h = sim_hash(&sim_dir, &[]);
    let o = sailtow(&run_args(run_dir.to_str().unwrap(), &["loop.mode=lockstep"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (sim, run) = (summary(&sim_dir), summary(&run_dir));
    assert_eq!(sim["steps"], run["counts"]["ticks"], "sim and run ran different lengths");
    assert_eq!(run["counts"]["ticks"], 20_000);
    assert_eq!(run["trajectory_hash"].as_str().unwrap(), h);
    let a = std::fs::read(sim_dir.join("trajectory.csv")).unwrap();
    let b = std::fs::read(run_dir.join("trajectory.csv")).unwrap();
    assert!(a == b, "trajectory.csv of run and sim differ");
    // loop.ticks shortens sim as it shortens the loop.
    let short = sim_hash(&d.join("sim-short"), &["loop.ticks=500"]);
    assert_eq!(summary(&d.join("sim-short"))["steps"], 500);
    assert_ne!(short, h);
    std::fs::remove_dir_all(d).unwrap();
}

/// A state that is not finite (here an f_p of 1e300 m/s²) ends the run at
/// that tick in `sim` and in the loop alike, with status 1, the moment and
/// the sail named, and `not_finite` in summary.json (no NaN trajectory
/// that reads as a result).
#[test]
fn a_trajectory_that_is_not_finite_ends_sim_and_loop_alike_with_status_1() {
    let _g = ipc_lock();
    let d = scratch("not-finite");
    let sets = ["sail.count=2", "run.duration_s=200", "perturbation.kind=constant", "perturbation.f_pm_m_s2=1e300"];
    let mut sim = vec!["sim", "--quiet", "--out", d.to_str().unwrap()];
    let sim_dir = d.join("sim");
    sim[3] = sim_dir.to_str().unwrap();
    let run_dir = d.join("run");
    let mut run = run_args(run_dir.to_str().unwrap(), &sets);
    run.extend(["--set", "loop.mode=lockstep"]);
    for s in &sets {
        sim.extend(["--set", s]);
    }
    for (args, dir) in [(&sim, &sim_dir), (&run, &run_dir)] {
        let o = sailtow(args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
        assert!(e.contains("not finite from t = 1 s on (sail 0's state"), "{args:?}: {e}");
        let s = summary(dir);
        let f = if s["formation"].is_object() { &s["formation"] } else { &s };
        assert_eq!(f["not_finite"], serde_json::json!({"t_s": 1.0, "sail": 0, "what": "state"}), "{args:?}");
    }
    assert_eq!(summary(&sim_dir)["trajectory_hash"], summary(&run_dir)["trajectory_hash"]);
    assert_eq!(summary(&run_dir)["counts"]["ticks"], 1);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn realtime_run_completes_and_its_counts_add_up() {
    let _g = ipc_lock();
    let d = scratch("realtime");
    let mut owned = Owned::new();
    let o = sailtow_owned(&mut owned, &run_args(d.to_str().unwrap(), &["loop.ticks=1500", "loop.rate_hz=1000"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_no_leftovers(&owned.folder(&d));
    let s = summary(&d);
    let c = &s["counts"];
    let u = |v: &serde_json::Value| v.as_u64().unwrap();
    let ticks = u(&c["ticks"]);
    assert_eq!(ticks, 1500);
    assert_eq!(u(&c["complete"]) + u(&c["incomplete"]), ticks);
    let late: Vec<u64> = c["late_per_sail"].as_array().unwrap().iter().map(u).collect();
    let stale: Vec<u64> = c["stale_per_sail"].as_array().unwrap().iter().map(u).collect();
    let lost: Vec<u64> = c["lost_per_sail"].as_array().unwrap().iter().map(u).collect();
    assert_eq!(late.len(), 6);
    for i in 0..6 {
        assert_eq!(lost[i], late[i].saturating_sub(stale[i]), "sail {i}");
    }
    assert!(u(&c["incomplete"]) <= late.iter().sum::<u64>());
    assert!(u(&c["incomplete"]) >= *late.iter().max().unwrap());
    assert_eq!(u(&c["stale"]), stale.iter().sum::<u64>());
    for h in ["round_trip", "state_one_way", "sail_compute", "tick_lateness"] {
        for k in ["p50_us", "p90_us", "p99_us", "p999_us", "p9999_us", "max_us", "count"] {
            assert!(s[h][k].is_number(), "{h}.{k}");
        }
        assert!(d.join(format!("{h}.hgrm")).exists());
    }
    assert!(u(&s["round_trip"]["count"]) >= u(&c["complete"]));
    assert!(u(&s["tick_lateness"]["count"]) >= ticks);
    assert_eq!(s["round_trip_per_sail"].as_array().unwrap().len(), 6);
    let hlog = std::fs::read_to_string(d.join("latency.hlog")).unwrap();
    assert!(hlog.contains("#[Histogram log format version 1.3]"));
    assert!(hlog.contains("Tag=round_trip,") && hlog.contains("Tag=tick_lateness,"));
    for f in ["trajectory.csv", "events.csv", "latency.svg", "formation_xy.svg", "pair_distances.svg"] {
        assert!(d.join(f).exists(), "{f}");
    }
    assert!(s["host"]["kernel"].as_str().is_some_and(|k| !k.is_empty()));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn two_runs_at_once_do_not_interfere_and_leave_no_shared_memory() {
    let _g = ipc_lock();
    let d = scratch("twoatonce");
    let h = sim_hash(&d.join("sim"), &LOCKSTEP);
    let exe = env!("CARGO_BIN_EXE_sailtow");
    let owned = Owned::new();
    let spawn = |name: &str| {
        let dir = d.join(name);
        Command::new(exe)
            .args(run_args(dir.to_str().unwrap(), &LOCKSTEP))
            .stdout(Stdio::null())
            .spawn()
            .expect("sailtow run starts")
    };
    let (mut a, mut b) = (spawn("a"), spawn("b"));
    assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
    assert_eq!(summary(&d.join("a"))["trajectory_hash"].as_str().unwrap(), h);
    assert_eq!(summary(&d.join("b"))["trajectory_hash"].as_str().unwrap(), h);
    assert_ne!(summary(&d.join("a"))["run_id"], summary(&d.join("b"))["run_id"]);
    assert_no_leftovers(&owned.process(a.id()).process(b.id()).folder(&d.join("a")).folder(&d.join("b")));
    std::fs::remove_dir_all(d).unwrap();
}

fn bin(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_BIN_EXE_sailtow")).with_file_name(name)
}

#[test]
fn a_sail_with_another_message_version_is_refused_naming_both() {
    let _g = ipc_lock();
    let d = scratch("version");
    let id = format!("ver-{}", std::process::id());
    let mut owned = Owned::new().run(&id);
    let sets = ["--set", "loop.mode=lockstep", "--set", "loop.peer_timeout_s=1", "--set", "run.duration_s=100"];
    let plant = Command::new(bin("sailtow-plant"))
        .args(sets)
        .args(["--run-id", &id, "--out", d.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    owned = owned.pid(plant.id());
    // Sail 2 is a thread of this test whose port sends every control in
    // message version 2; the others are sail processes. (A sail refusing
    // a state of another version: node::sail's unit tests.)
    let sails: Vec<_> = [0, 1, 3, 4, 5]
        .iter()
        .map(|i| {
            let mut c = Command::new(bin("sailtow-sail"));
            c.args(sets).args(["--run-id", &id, "--sail", &i.to_string()]).stderr(Stdio::piped());
            c.spawn().unwrap()
        })
        .collect();
    for s in &sails {
        owned = owned.pid(s.id());
    }
    let scenario_sets = ["loop.mode=lockstep", "loop.peer_timeout_s=1", "run.duration_s=100"];
    let bad = super::misbehaving_sail(&id, 2, &scenario_sets, sailtow::node::testing::Misbehave::Version(2));
    // The plant refuses the first control of version 2, naming both, with
    // status 2; it sends STOP and writes the run folder, so every sail,
    // the bad one too, ends within 2 s of it.
    let p = plant.wait_with_output().unwrap();
    let plant_end = std::time::Instant::now();
    let pe = String::from_utf8_lossy(&p.stderr);
    assert_eq!(p.status.code(), Some(2), "{pe}");
    assert!(pe.contains("sail 2 speaks message version 2, the plant speaks version 1"), "{pe}");
    let mut sails: Vec<_> = sails.into_iter().map(Some).collect();
    while sails.iter().any(Option::is_some) && plant_end.elapsed().as_secs_f64() < 2.0 {
        for s in &mut sails {
            if let Some(c) = s
                && let Some(st) = c.try_wait().unwrap()
            {
                let mut err = String::new();
                let _ = std::io::Read::read_to_string(c.stderr.as_mut().unwrap(), &mut err);
                assert_eq!(st.code(), Some(0), "a sail ends on STOP: {err}");
                *s = None;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let left = sails.iter().filter(|s| s.is_some()).count();
    for c in sails.iter_mut().flatten() {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert_eq!(left, 0, "sail processes still running 2 s after the plant ended");
    bad.join().unwrap().expect("the bad sail ends on STOP too");
    assert!(plant_end.elapsed().as_secs_f64() < 2.0, "the bad sail took {:?}", plant_end.elapsed());
    let sum = read_json(&d.join("summary.json"));
    assert_eq!(sum["ended_by"], "version_mismatch", "{sum}");
    assert_eq!(sum["interrupted"], false);
    assert!(sum["error"].as_str().is_some_and(|e| e.contains("sail 2 speaks message version 2")), "{sum}");
    assert!(sum["counts"]["ticks"].as_u64().is_some(), "{sum}");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_second_plant_on_the_same_run_id_fails_clearly() {
    let _g = ipc_lock();
    let d = scratch("twoplants");
    let id = format!("dup-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let args = ["--set", "loop.connect_timeout_s=3", "--run-id", &id, "--out"];
    let mut first =
        Command::new(bin("sailtow-plant")).args(args).arg(d.join("a")).stderr(Stdio::null()).spawn().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(500));
    let second = Command::new(bin("sailtow-plant")).args(args).arg(d.join("b")).output().unwrap();
    let e = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(e.contains("another plant") && e.contains(&id), "{e}");
    let st = first.wait().unwrap();
    assert_eq!(st.code(), Some(4), "the first plant times out waiting for sails");
    assert_no_leftovers(&owned.pid(first.id()));
    // It still writes its run folder: no tick, ended by the connection.
    let sum = read_json(&d.join("a/summary.json"));
    assert_eq!(sum["ended_by"], "connect_failed", "{sum}");
    assert!(sum["error"].as_str().is_some_and(|e| e.contains("did not connect")), "{sum}");
    assert_eq!(sum["counts"]["ticks"], 0, "{sum}");
    assert!(!d.join("b/summary.json").exists(), "the refused plant writes nothing");
    let _ = json; // shared helpers
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_held_control_slot_is_named_with_its_holder_and_a_monitor_is_not_taken_for_a_sail() {
    use sailtow::msg::{PlantState, SailControl, control_service, state_service};
    use sailtow::node::{create_node, service_name};
    let _g = ipc_lock();
    let d = scratch("slot");
    let id = format!("slot-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let sets = ["--set", "sail.count=3", "--set", "loop.mode=lockstep"];
    let timeouts = ["--set", "loop.connect_timeout_s=3", "--set", "loop.peer_timeout_s=1"];
    let plant = Command::new(bin("sailtow-plant"))
        .args(sets)
        .args(timeouts)
        .args(["--run-id", &id, "--out", d.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // This test process takes sail 2's control publisher on one node and
    // subscribes to the state on another, as a monitor would.
    let holder = create_node(&format!("test-holder-{id}")).unwrap();
    let ctl_name = service_name(&control_service(&id, 2)).unwrap();
    let t = std::time::Instant::now();
    let ctl = loop {
        match holder.service_builder(&ctl_name).publish_subscribe::<SailControl>().open() {
            Ok(s) => break s,
            Err(e) => assert!(t.elapsed().as_secs() < 10, "the plant's services did not appear: {e:?}"),
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let held = ctl.publisher_builder().create().unwrap();
    let watcher = create_node(&format!("test-monitor-{id}")).unwrap();
    let st = watcher
        .service_builder(&service_name(&state_service(&id)).unwrap())
        .publish_subscribe::<PlantState>()
        .open()
        .unwrap();
    let monitor = st.subscriber_builder().create().unwrap();
    let sail = |i: usize| {
        let mut c = Command::new(bin("sailtow-sail"));
        c.args(sets).args(timeouts).args(["--run-id", &id, "--sail", &i.to_string()]).stderr(Stdio::piped());
        c
    };
    let good: Vec<_> = [0, 1].map(|i| sail(i).spawn().unwrap()).into();
    let owned = good.iter().fold(owned.pid(plant.id()), |o, c| o.pid(c.id()));
    // The sail process for sail 2 finds its slot held: its own status and
    // a message naming the service and this process.
    let third = sail(2).output().unwrap();
    let e = String::from_utf8_lossy(&third.stderr);
    assert_eq!(third.status.code(), Some(i32::from(sailtow::node::SLOT_HELD_EXIT_CODE)), "{e}");
    assert!(e.contains(ctl_name.as_str()) && e.contains(&format!("pid {}", std::process::id())), "{e}");
    assert!(e.contains("another process is playing sail 2"), "{e}");
    // The plant does not start: sail 2's publisher is not on a node that
    // subscribes to the state, and the monitor is no sail. It stops the
    // two sails and writes why.
    let p = plant.wait_with_output().unwrap();
    let pe = String::from_utf8_lossy(&p.stderr);
    assert_eq!(p.status.code(), Some(4), "{pe}");
    assert!(pe.contains("sails [2] did not connect") && pe.contains("do not subscribe to the state"), "{pe}");
    for c in good {
        let o = c.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "a connected sail ends on STOP: {}", String::from_utf8_lossy(&o.stderr));
    }
    let sum = read_json(&d.join("summary.json"));
    assert_eq!(sum["ended_by"], "connect_failed", "{sum}");
    assert_eq!(sum["counts"]["ticks"], 0);
    assert!(monitor.receive().unwrap().is_some_and(|s| s.flags & sailtow::msg::FLAG_STOP != 0), "the monitor saw STOP");
    drop((monitor, st, watcher, held, ctl, holder));
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn every_state_slot_taken_by_monitors_is_named_by_the_sail_that_cannot_subscribe() {
    use sailtow::msg::{PlantState, state_service};
    use sailtow::node::{create_node, service_name};
    let _g = ipc_lock();
    let d = scratch("slots-full");
    let id = format!("full-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let sets = ["--set", "sail.count=1", "--set", "loop.connect_timeout_s=2"];
    let plant = Command::new(bin("sailtow-plant"))
        .args(sets)
        .args(["--run-id", &id, "--out", d.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let watcher = create_node(&format!("test-monitors-{id}")).unwrap();
    let name = service_name(&state_service(&id)).unwrap();
    let t = std::time::Instant::now();
    let st = loop {
        match watcher.service_builder(&name).publish_subscribe::<PlantState>().open() {
            Ok(s) => break s,
            Err(e) => assert!(t.elapsed().as_secs() < 10, "the plant's services did not appear: {e:?}"),
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    // One sail: 1 + 4 slots, all taken here.
    let monitors: Vec<_> = (0..5).map(|_| st.subscriber_builder().create().unwrap()).collect();
    assert!(st.subscriber_builder().create().is_err(), "the service has 5 subscriber slots");
    let o = Command::new(bin("sailtow-sail")).args(sets).args(["--run-id", &id, "--sail", "0"]).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(i32::from(sailtow::node::SLOT_HELD_EXIT_CODE)), "{e}");
    assert!(e.contains("every one of the 5 subscriber slots") && e.contains(name.as_str()), "{e}");
    assert_eq!(e.matches(&format!("pid {}", std::process::id())).count(), 5, "each holder named: {e}");
    let owned = owned.pid(plant.id());
    let p = plant.wait_with_output().unwrap();
    assert_eq!(p.status.code(), Some(4), "{}", String::from_utf8_lossy(&p.stderr));
    assert_eq!(read_json(&d.join("summary.json"))["ended_by"], "connect_failed");
    drop((monitors, st, watcher));
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}
