//! Injection end to end: the loop applies and counts exactly what it logs,
//! lockstep with every injector equals `sim` bit for bit, a realtime run
//! replays bit for bit, and bad injection input is refused by name.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, sailtow, sailtow_owned, scratch};
use std::collections::BTreeMap;
use std::path::Path;

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).expect("summary.json parses")
}

fn with_sets<'a>(mut args: Vec<&'a str>, sets: &[&'a str]) -> Vec<&'a str> {
    for s in sets {
        args.extend(["--set", *s]);
    }
    args
}

/// `sailtow run` and `sailtow sim` with `sets` into `d/run` and `d/sim`;
/// both must succeed. Returns the two folders and what the run owns in
/// iceoryx2.
fn run_and_sim(d: &Path, sets: &[&str]) -> (std::path::PathBuf, std::path::PathBuf, Owned) {
    let (run, sim) = (d.join("run"), d.join("sim"));
    let mut owned = Owned::new();
    for (cmd, out) in [("run", &run), ("sim", &sim)] {
        let o = sailtow_owned(&mut owned, &with_sets(vec![cmd, "--quiet", "--out", out.to_str().unwrap()], sets));
        assert!(o.status.success(), "{cmd}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let owned = owned.folder(&run);
    (run, sim, owned)
}

/// faults.csv rows as (tick, sail, kind).
fn fault_rows(dir: &Path) -> Vec<(u64, String, String)> {
    let t = std::fs::read_to_string(dir.join("faults.csv")).expect("faults.csv written");
    let mut lines = t.lines();
    assert_eq!(lines.next(), Some("tick,sail,kind,value"));
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), 4, "{l}");
            (c[0].parse().unwrap(), c[1].to_string(), c[2].to_string())
        })
        .collect()
}

fn by_kind(rows: &[(u64, String, String)]) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for (_, _, k) in rows {
        *m.entry(k.clone()).or_insert(0) += 1;
    }
    m
}

const ALL: [&str; 18] = [
    "sail.count=3",
    "loop.mode=lockstep",
    "loop.ticks=2500",
    "run.duration_s=2500",
    "noise.position_sigma_m=0.5",
    "noise.velocity_sigma_m_s=1e-4",
    "noise.dropout_per_sail=[0.05, 0.0, 0.1]",
    "faults.drop_probability=0.05",
    "faults.freeze_sails=[1]",
    "faults.freeze_at_tick=100",
    "faults.freeze_ticks=40",
    "faults.crash_sails=[2]",
    "faults.crash_at_tick=700",
    "actuator.scale_sigma=0.05",
    "actuator.max_accel_m_s2=2e-5",
    "perturbation.kind=\"random_walk\"",
    "perturbation.f_pm_m_s2=1e-6",
    "perturbation.walk_sigma_m_s2=1e-8",
];

#[test]
fn lockstep_with_every_injector_equals_sim_and_counts_what_it_logs() {
    let _g = ipc_lock();
    let d = scratch("inject-lockstep");
    let (run, sim, owned) = run_and_sim(&d, &ALL);
    let (r, s) = (summary(&run), summary(&sim));
    assert_eq!(r["trajectory_hash"], s["trajectory_hash"]);
    assert!(std::fs::read(run.join("trajectory.csv")).unwrap() == std::fs::read(sim.join("trajectory.csv")).unwrap());
    // What was logged is what the loop counted.
    let rows = fault_rows(&run);
    let k = by_kind(&rows);
    let inj = &r["injected"];
    for kind in ["dropout", "drop_reply", "freeze", "crash", "saturated"] {
        assert_eq!(inj[kind].as_u64().unwrap(), k.get(kind).copied().unwrap_or(0), "{kind}: {inj}");
    }
    assert_eq!(k["freeze"], 40);
    let frozen: Vec<(u64, &str)> = rows.iter().filter(|r| r.2 == "freeze").map(|r| (r.0, r.1.as_str())).collect();
    assert_eq!(frozen, (100..140).map(|t| (t, "1")).collect::<Vec<_>>());
    assert_eq!(k["crash"], 1);
    assert!(k["dropout"] > 100 && k["drop_reply"] > 200 && k["saturated"] > 0, "{k:?}");
    let c = &r["counts"];
    let silent: u64 = c["injected_silent_per_sail"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(silent, k["dropout"] + k["drop_reply"] + k["freeze"] + k["crash"]);
    // The sail processes really sent nothing when scheduled not to, and
    // in lockstep nothing else was late.
    assert_eq!(c["injected_but_answered"], 0, "{c}");
    assert_eq!(c["stale"], 0, "{c}");
    assert_eq!(c["complete"], 2500, "{c}");
    assert!(!k.contains_key("late"));
    // The crash was a real process exit (status 5) and a restart.
    assert_eq!(r["restarts"], serde_json::json!([0, 0, 1]));
    let sup = std::fs::read_to_string(run.join("supervision.csv")).unwrap();
    assert!(sup.contains("sail 2,exit,\"exit status: 5\""), "{sup}");
    // Both summaries carry what injection cost against the clean baseline.
    for v in [&r, &s] {
        let b = &v["baseline"];
        assert!(b["min_pair_distance_m"]["delta"].is_number(), "{b}");
        assert_ne!(b["baseline_trajectory_hash"], v["trajectory_hash"]);
    }
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn one_process_for_every_sail_equals_sim_and_a_crash_restarts_them_all() {
    // loop.sail_processes = "one": the same lockstep trajectory as sim with
    // every injector, two processes, and sail 2's injected crash ends the
    // process that plays all three, which is restarted once.
    let _g = ipc_lock();
    let d = scratch("inject-one-process");
    let mut sets = ALL.to_vec();
    sets.push("loop.sail_processes=\"one\"");
    let (run, sim, owned) = run_and_sim(&d, &sets);
    let (r, s) = (summary(&run), summary(&sim));
    assert_eq!(r["trajectory_hash"], s["trajectory_hash"]);
    let c = &r["counts"];
    assert_eq!(c["complete"], 2500, "{c}");
    assert_eq!(c["injected_but_answered"], 0, "{c}");
    assert_eq!(r["restarts"], serde_json::json!([1, 1, 1]));
    let sup = std::fs::read_to_string(run.join("supervision.csv")).unwrap();
    assert!(sup.contains("sails 0–2,exit,\"exit status: 5\""), "{sup}");
    assert!(sup.contains("sails 0–2,restart,"), "{sup}");
    assert!(!sup.contains("sail 0,"), "{sup}");
    let procs: Vec<&str> = r["realtime_settings"]["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["process"].as_str().unwrap())
        .collect();
    assert_eq!(procs, ["plant", "sails 0–2"]);
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_realtime_run_with_timing_faults_replays_bit_for_bit() {
    let _g = ipc_lock();
    let d = scratch("inject-replay");
    let (run, rep) = (d.join("run"), d.join("replay"));
    let mut owned = Owned::new();
    let sets = [
        "sail.count=3",
        "loop.ticks=1500",
        "noise.position_sigma_m=0.5",
        "faults.delay=\"lognormal\"",
        "faults.delay_us=300",
        "faults.delay_log_sigma=1",
        "faults.delay_sails=[1]",
        "faults.clock_jitter_us=50",
        "actuator.scale_sigma=0.05",
    ];
    let o = sailtow_owned(&mut owned, &with_sets(vec!["run", "--quiet", "--out", run.to_str().unwrap()], &sets));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = summary(&run);
    let k = by_kind(&fault_rows(&run));
    assert_eq!(k["delay"], 1500);
    assert_eq!(k["clock_jitter"], 1500);
    // About 30% of sail 1's delays pass the 500 µs deadline.
    let late = r["injected"]["late"].as_u64().unwrap();
    assert!(late > 100, "late {late}");
    assert_eq!(late, k["late"]);
    let o = sailtow_owned(&mut owned, &["replay", run.to_str().unwrap(), "--quiet", "--out", rep.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("bit-identical"), "{out}");
    let p = summary(&rep);
    assert_eq!(p["mode"], "lockstep");
    assert_eq!(p["trajectory_hash"], r["trajectory_hash"]);
    assert_eq!(p["counts"]["ticks"], 1500);
    assert_eq!(p["counts"]["replay_late_applied"].as_u64().unwrap(), late);
    assert!(std::fs::read(run.join("trajectory.csv")).unwrap() == std::fs::read(rep.join("trajectory.csv")).unwrap());
    // The replay logs the late controls it re-applied: a replay of the
    // replay gives the same bits again.
    // (Clock jitter needs a clock: lockstep does not apply or log it.)
    let rows = |d: &Path| -> Vec<(u64, String, String)> {
        fault_rows(d).into_iter().filter(|r| r.2 != "clock_jitter").collect()
    };
    assert_eq!(rows(&run), rows(&rep));
    // A realtime run is compared with its lockstep baseline.
    assert!(r["baseline"]["dv_total_m_s"]["delta"].is_number());
    assert_no_leftovers(&owned.folder(&run).folder(&rep));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn replay_of_a_folder_that_is_not_a_run_is_refused() {
    let d = scratch("replay-bad");
    let o = sailtow(&["replay", d.to_str().unwrap(), "--out", d.join("x").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("input.json") && e.contains("run folder"), "{e}");
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bad_injection_input_is_refused_with_the_key_and_what_is_allowed() {
    for (sets, key, says) in [
        (&["noise.dropout_per_sail=[0.1, 0.2]"][..], "noise.dropout_per_sail", "sail.count = 6"),
        (&["noise.dropout=1.5"][..], "noise.dropout", "in [0, 1]"),
        (&["faults.crash_sails=[7]"][..], "faults.crash_sails[0]", "sails are 0 to 5"),
        (&["faults.delay=\"uniform\"", "faults.delay_us=50", "faults.delay_max_us=10"][..], "faults.delay_max_us", "≥"),
        (&["perturbation.kind=\"constant\"", "perturbation.direction=[0, 0, 0]"][..], "perturbation.direction", "zero"),
        (&["noise.position_bias_m=[1, 2]"][..], "noise.position_bias_m", "3 finite numbers"),
        (&["controller.control=\"continuous\"", "noise.position_sigma_m=1"][..], "noise", "sampled"),
        (&["faults.delay=\"sometimes\""][..], "faults.delay", "none | fixed | uniform | lognormal"),
    ] {
        let o = sailtow(&with_sets(vec!["sim", "--quiet", "--out", "/nonexistent/never-written"], sets));
        assert_eq!(o.status.code(), Some(2), "{sets:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(key) && e.contains(says), "{sets:?}: {e}");
    }
}

#[test]
fn montecarlo_over_the_full_loop_equals_the_in_process_one_in_lockstep() {
    let _g = ipc_lock();
    let d = scratch("mc-loop");
    let sets = ["loop.mode=lockstep", "sail.count=3", "run.duration_s=800", "noise.position_sigma_m=1"];
    let mut csv = Vec::new();
    let mut owned = Owned::new();
    for (name, extra) in [("loop", Some("--loop")), ("sim", None)] {
        let out = d.join(name);
        let mut args = vec!["montecarlo", "--seeds", "2", "--out", out.to_str().unwrap()];
        args.extend(extra);
        let o = sailtow_owned(&mut owned, &with_sets(args, &sets));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(out.join("montecarlo.csv")).unwrap();
        assert_eq!(text.lines().count(), 3, "{text}");
        csv.push(text);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("--set noise.seed="), "the re-run line names every seed: {stdout}");
    }
    assert_eq!(csv[0], csv[1], "each seed's loop run equals its in-process run bit for bit");
    assert!(d.join("loop/seed-1/summary.json").is_file() && d.join("loop/seed-2/faults.csv").is_file());
    let hashes: std::collections::BTreeSet<&str> =
        csv[0].lines().skip(1).map(|l| l.split(',').nth(7).unwrap()).collect();
    assert_eq!(hashes.len(), 2, "the noise seed changes the run");
    assert_no_leftovers(&owned.folder(&d.join("loop/seed-1")).folder(&d.join("loop/seed-2")));
    std::fs::remove_dir_all(d).unwrap();
}
