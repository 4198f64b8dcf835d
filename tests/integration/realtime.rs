//! Real-time settings (`--rt-priority`, `--cpu-affinity`, `--mlockall`,
//! `--timer-slack-ns`, `--cpu-dma-latency-us`): passed to every process, applied where the kernel
//! allows, and recorded as /proc shows them. Harmless values: priority 1,
//! short runs.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, read_json, scratch};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// (policy number, rt_priority, Cpus_allowed_list) of a live process, read
/// here independently of sailtow's own /proc reader.
fn live_settings(pid: i32) -> Option<(u64, u64, String)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let f: Vec<&str> = stat[stat.rfind(')')? + 2..].split(' ').collect();
    // Fields 40 and 41 of proc(5); f[0] is field 3.
    let (prio, policy) = (f.get(37)?.parse().ok()?, f.get(38)?.parse().ok()?);
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let cpus = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?.trim().to_string();
    Some((policy, prio, cpus))
}

/// Whether process `pid` holds /dev/cpu_dma_latency open, read here from
/// its descriptors.
fn held_latency(pid: i32) -> bool {
    std::fs::read_dir(format!("/proc/{pid}/fd")).is_ok_and(|d| {
        d.flatten().any(|e| std::fs::read_link(e.path()).is_ok_and(|t| t.to_str() == Some("/dev/cpu_dma_latency")))
    })
}

/// The machine's CPU latency target [µs], read from the device here (root only).
fn latency_target_us() -> Option<i32> {
    let b = std::fs::read("/dev/cpu_dma_latency").ok()?;
    Some(i32::from_ne_bytes(b.get(..4)?.try_into().ok()?))
}

fn plant_pid(id: &str) -> Option<i32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else { continue };
        let cmd = String::from_utf8_lossy(&raw).replace('\0', " ");
        if cmd.contains("sailtow plant ") && cmd.contains(id) {
            return Some(pid);
        }
    }
    None
}

#[test]
fn realtime_settings_reach_every_process_and_summary_json_records_what_proc_says() {
    let _g = ipc_lock();
    let d = scratch("rt");
    let id = format!("rt-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(["run", "--quiet", "--out", d.to_str().unwrap(), "--run-id", &id])
        .args(["--set", "sail.count=2", "--set", "loop.ticks=3000"])
        .args(["--rt-priority", "1", "--cpu-affinity", "0", "--mlockall", "--timer-slack-ns", "50000"])
        .args(["--cpu-dma-latency-us", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let owned = owned.pid(child.id());
    // What /proc says about the plant while it runs, read by this test.
    let t = Instant::now();
    let mut live = None;
    let (mut latency_live, mut target_live) = (None, None);
    while live.is_none() && t.elapsed() < Duration::from_secs(20) {
        if let Some(pid) = plant_pid(&id) {
            std::thread::sleep(Duration::from_millis(800));
            live = live_settings(pid);
            latency_live = Some(held_latency(pid));
            target_live = latency_target_us();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let (policy, prio, cpus) = live.expect("the plant was seen running");
    let s = read_json(&d.join("summary.json"));
    let rs = &s["realtime_settings"];
    assert_eq!(rs["requested"]["rt_priority"], 1);
    assert_eq!(rs["requested"]["cpu_affinity"], "0");
    assert_eq!(rs["requested"]["mlockall"], true);
    assert_eq!(rs["requested"]["timer_slack_ns"], 50000);
    assert_eq!(rs["requested"]["cpu_dma_latency_us"], 0);
    let procs = rs["processes"].as_array().unwrap();
    assert_eq!(procs.iter().map(|p| p["process"].as_str().unwrap()).collect::<Vec<_>>(), ["plant", "sail 0", "sail 1"]);
    // The recorded settings are what /proc showed this test.
    let plant = &procs[0];
    let policy_name = match policy {
        0 => "SCHED_OTHER",
        1 => "SCHED_FIFO",
        _ => "other",
    };
    assert_eq!(plant["policy"], policy_name, "{plant}");
    assert_eq!(plant["rt_priority"], prio);
    assert_eq!(plant["cpus_allowed_list"], cpus.as_str());
    // Applied where the kernel allows it; otherwise one warning per process and setting.
    for p in procs {
        if err.contains("--rt-priority 1 not applied") {
            assert_eq!(p["policy"], "SCHED_OTHER", "{p}");
        } else {
            assert_eq!((&p["policy"], &p["rt_priority"]), (&Value::from("SCHED_FIFO"), &Value::from(1)), "{p}");
        }
        if err.contains("--cpu-affinity 0 not applied") {
            assert_ne!(p["cpus_allowed_list"], "0");
        } else {
            assert_eq!(p["cpus_allowed_list"], "0", "{p}");
        }
        if !err.contains("--mlockall not applied") {
            assert!(p["vm_lck_kb"].as_u64().unwrap() > 0, "{p}");
        }
        // The latency request is held by each process for its life, and
        // while one holds 0 µs the machine's target is 0.
        let applied = !err.contains("--cpu-dma-latency-us 0 not applied");
        assert_eq!(p["holds_cpu_latency_request"], applied, "{p}");
        if applied {
            assert_eq!(p["cpu_latency_target_us"], 0, "{p}");
        }
    }
    // What this test saw while the plant ran: it held the request (as its
    // descriptors show) and the machine's target was 0.
    if !err.contains("--cpu-dma-latency-us 0 not applied") {
        assert_eq!(latency_live, Some(true), "the plant held /dev/cpu_dma_latency");
        assert_eq!(target_live, Some(0));
    }
    for w in err.lines().filter(|l| l.contains("warning:")) {
        assert!(w.contains("not applied") && w.contains("failed with E"), "warning names the setting and errno: {w}");
    }
    assert_no_leftovers(&owned.folder(&d));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bench_passes_realtime_settings_to_its_runs() {
    let _g = ipc_lock();
    let d = scratch("rt-bench");
    let json = d.join("bench.json");
    let owned = Owned::new();
    let child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(["bench", "--rate-hz", "1000", "--duration-s", "0.3", "--rounds", "1", "--lockstep-ticks", "5000"])
        .args(["--set", "sail.count=2", "--timer-slack-ns", "20000", "--cpu-affinity", "0-1"])
        .args(["--cpu-dma-latency-us", "0"])
        .args(["--out", d.join("runs").to_str().unwrap(), "--json", json.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Every run id of the bench's loops (full loop and library floor) is
    // the bench process's: `r<pid>-…`.
    let owned = owned.process(child.id());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j = read_json(&json);
    let rs = &j["realtime_settings"];
    assert_eq!(rs["requested"]["timer_slack_ns"], 20000);
    let procs = rs["full_loop_processes"].as_array().unwrap();
    assert_eq!(procs.len(), 3);
    // The CPU latency request: held by the bench process for the whole
    // bench (the machine's target still 0 at its end) and by each loop
    // process; where the device refused it (not root), a warning says so.
    assert_eq!(rs["requested"]["cpu_dma_latency_us"], 0);
    let refused = rs["refused_to_bench_process"].as_array().unwrap();
    let applied = !refused.iter().any(|w| w.as_str().unwrap().contains("--cpu-dma-latency-us 0 not applied"));
    if applied {
        assert_eq!(rs["cpu_latency_target_us"], 0, "{rs}");
    }
    for p in procs {
        // SCHED_OTHER: the slack asked for is in force.
        assert_eq!(p["timer_slack_ns"], 20000, "{p}");
        assert_eq!(p["holds_cpu_latency_request"], applied, "{p}");
    }
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.contains("idle CPUs poll (a CPU latency request of 0 µs held)"), applied, "{out}");
    // The library floor and the ratios to it (issue 13), each lockstep
    // figure with one entry per round.
    let lf = &j["library_floor"];
    // A per-tick CPU or context-switch figure is the N-tick run's minus
    // the N/10-tick run's: on a loaded machine a round may not resolve it,
    // and then it is null and bench says so, naming the loop.
    let err = String::from_utf8_lossy(&o.stderr);
    let resolved = |v: &serde_json::Value, loops: &[&str], what: &str| {
        v.as_f64().is_some_and(|x| x > 0.0)
            || (v.is_null()
                && loops
                    .iter()
                    .any(|l| err.contains(&format!("bench: warning: {l} round 0: the 5000-tick run's {what}"))))
    };
    assert!(lf["lockstep_ticks_per_s"].as_f64().is_some_and(|x| x > 0.0), "{lf}");
    assert!(lf["one_process"]["lockstep_ticks_per_s"].as_f64().is_some_and(|x| x > 0.0), "{lf}");
    for (key, what) in [("cpu_us_per_tick", "CPU"), ("ctx_switches_per_tick", "context switches")] {
        assert!(resolved(&lf[key], &["floor"], what), "library_floor.{key}: {lf}\n{err}");
        assert!(resolved(&lf["one_process"][key], &["floor-one-process"], what), "one_process.{key}: {lf}\n{err}");
    }
    // Involuntary switches are some of all: never more per tick (both are
    // the N-tick run's count less the N/10-tick run's).
    for p in [lf, &lf["one_process"], &j["lockstep"]["full_loop"], &j["lockstep"]["full_loop_one_process"]] {
        let inv = p["involuntary_switches_per_tick"].as_f64();
        assert!(inv.is_some_and(f64::is_finite), "involuntary_switches_per_tick: {p}");
        if let Some(all) = p["ctx_switches_per_tick"].as_f64() {
            assert!(inv.unwrap() <= all, "involuntary {inv:?} > all {all}: {p}");
        }
    }
    assert!(lf["round_trip_1khz"]["p99_us"].as_f64().is_some_and(|x| x > 0.0), "{lf}");
    assert_eq!(lf["per_round_ticks_per_s"].as_array().map(Vec::len), Some(1), "{lf}");
    for key in ["full_over_library_floor_lockstep", "full_over_library_floor_p99_1khz"] {
        assert!(j[key].as_f64().is_some_and(|x| x > 0.0), "{key}: {}", j[key]);
    }
    // The targets the ratios are judged by (BENCHMARKS.md reads them here).
    let t = &j["targets"];
    assert_eq!(t["lockstep_at_least"].as_f64(), Some(sailtow::bench::TARGET_LOCKSTEP_AT_LEAST), "{t}");
    assert_eq!(t["cpu_at_most"].as_f64(), Some(sailtow::bench::TARGET_CPU_AT_MOST), "{t}");
    assert_eq!(t["p99_at_most"].as_f64(), Some(sailtow::bench::TARGET_P99_AT_MOST), "{t}");
    assert!(resolved(&j["full_over_library_floor_cpu"], &["full", "floor"], "CPU"), "{err}");
    let one_cpu = &j["one_process_over_library_floor"]["cpu"];
    assert!(resolved(one_cpu, &["one-process", "floor-one-process"], "CPU"), "{one_cpu}\n{err}");
    assert_eq!(j["lockstep"]["full_loop"]["per_round_cpu_us_per_tick"].as_array().map(Vec::len), Some(1));
    // sailtow's own node code (the IPC floor, trivial compute) in lockstep
    // against the library floor, in both layouts: each ratio is its runs'.
    for (ipc, floor, ratios) in [
        ("ipc_floor", &lf["per_round_ticks_per_s"], "ipc_floor_over_library_floor"),
        (
            "ipc_floor_one_process",
            &lf["one_process"]["per_round_ticks_per_s"],
            "ipc_floor_one_process_over_library_floor",
        ),
    ] {
        let p = &j["lockstep"][ipc];
        let rate = p["per_round_ticks_per_s"][0].as_f64().unwrap();
        assert!(rate > 0.0, "{ipc}: {p}");
        let r = &j[ratios];
        assert_eq!(r["per_round_lockstep"][0].as_f64(), Some(rate / floor[0].as_f64().unwrap()), "{ratios}: {r}");
        assert_eq!(r["lockstep"], r["per_round_lockstep"][0], "{ratios}: {r}");
    }
    // Each layout's floor against itself: its second run over its first.
    let rate = |run: &str| read_json(&d.join(format!("runs/{run}/floor.json")))["ticks_per_s"].as_f64().unwrap();
    for (key, run) in [("against_itself", "floor"), ("one_process_against_itself", "floor-one-process")] {
        let aa = &lf[key];
        let (again, first) = (rate(&format!("lockstep-{run}-again-0-5000")), rate(&format!("lockstep-{run}-0-5000")));
        assert_eq!(aa["per_round_lockstep"][0].as_f64(), Some(again / first), "{key}: {aa}");
        assert_eq!(aa["lockstep"], aa["per_round_lockstep"][0], "{key}: {aa}");
    }
    // ... and at 1 kHz: the p99 of its second run over its first's.
    let p99 =
        |run: &str| read_json(&d.join(format!("runs/{run}/floor.json")))["round_trip"]["p99_us"].as_f64().unwrap();
    for (key, run) in [("against_itself", "floor"), ("one_process_against_itself", "floor-one")] {
        let aa = &lf[key];
        let (again, first) = (p99(&format!("{run}-again-1000-0")), p99(&format!("{run}-1000-0")));
        assert_eq!(aa["per_round_p99_1khz"][0].as_f64(), Some(again / first), "{key}: {aa}");
        assert_eq!(aa["p99_1khz"], aa["per_round_p99_1khz"][0], "{key}: {aa}");
    }
    // The IPC floor at 1 kHz in both layouts: each p99 ratio is its runs'.
    let r1k = &j["rates"][0];
    assert_eq!(r1k["rate_hz"], 1000.0);
    for (ipc, floor, ratios) in [
        ("ipc_floor", "library_floor", "ipc_floor_over_library_floor"),
        ("ipc_floor_one_process", "library_floor_one_process", "ipc_floor_one_process_over_library_floor"),
    ] {
        let (a, b) = (r1k[ipc]["p99_us"].as_f64().unwrap(), r1k[floor]["p99_us"].as_f64().unwrap());
        assert!(a > 0.0 && b > 0.0, "{ipc}: {}", r1k[ipc]);
        // One round: its own ratio, the median of one and the pooled one.
        let r = &j[ratios];
        assert_eq!(r["p99_1khz_pooled"].as_f64(), Some(a / b), "{ratios}: {r}");
        assert_eq!(r["per_round_p99_1khz"].as_array().map(Vec::len), Some(1), "{ratios}: {r}");
        assert_eq!(r["p99_1khz"], r["per_round_p99_1khz"][0], "{ratios}: {r}");
        assert_eq!(r1k[ipc]["per_round_p99_us"][0].as_f64(), Some(a), "{ipc}: {}", r1k[ipc]);
    }
    assert!(d.join("runs/ipc-one-1000-0/summary.json").is_file(), "the one-process IPC floor ran in realtime");
    // The pure core's compute per lockstep tick (the plant's step, its
    // scoring, the law), and the best ratios it leaves any node code: the library
    // floor plus that compute, in each layout (2 sails here).
    let c = &j["compute"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
    for k in ["step_us", "score_us", "law_one_process_us", "law_per_sail_us"] {
        assert!(num(&c[k]) > 0.0, "{k}: {c}");
        assert_eq!(c[format!("per_round_{k}")].as_array().map(Vec::len), Some(1), "{k}: {c}");
        assert_eq!(c[format!("per_round_{k}")][0], c[k], "{k}: the median of one round is that round");
    }
    // The same parts timed cold (the caches evicted before each call).
    let k = &c["cold"];
    for key in ["step_us", "score_us", "law_one_process_us", "law_per_sail_us"] {
        assert!(num(&k[key]) > 0.0, "cold {key}: {c}");
    }
    assert_eq!(c["cold_evict_bytes"], 2 << 20);
    // The bounds: warm and cold, each layout. The scoring costs CPU, but
    // runs while the sails compute: off the path.
    for (parts, suffix) in [(c, ""), (k, "_cold")] {
        let (step, score) = (num(&parts["step_us"]), num(&parts["score_us"]));
        let (one, per_sail) = (num(&parts["law_one_process_us"]), num(&parts["law_per_sail_us"]));
        for (bound, floor, on_path, total) in [
            (&c[format!("bound{suffix}")], lf, step + per_sail / 2.0, step + score + per_sail),
            (&c[format!("bound{suffix}_one_process")], &lf["one_process"], step + one, step + score + one),
        ] {
            let period_us = 1e6 / num(&floor["lockstep_ticks_per_s"]);
            assert_eq!(num(&bound["lockstep_at_most"]), period_us / (period_us + on_path), "{bound}");
            match floor["cpu_us_per_tick"].as_f64() {
                Some(cpu) => assert_eq!(num(&bound["cpu_at_least"]), (cpu + total) / cpu, "{bound}"),
                None => assert!(bound["cpu_at_least"].is_null(), "an unresolved floor CPU leaves no bound: {bound}"),
            }
        }
    }
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("compute per tick") && out.contains("best any node code could reach"), "{out}");
    assert!(out.contains("compute per tick cold") && out.contains("plus the compute, cold"), "{out}");
    let run = read_json(&d.join("runs/full-1000-0/summary.json"));
    assert_eq!(run["realtime_settings"]["requested"]["timer_slack_ns"], 20000);
    assert_no_leftovers(&owned.folder(&d.join("runs/full-1000-0")));
    bench_gate(&d, &json);
    std::fs::remove_dir_all(d).unwrap();
}

/// `bench --baseline … --max-regression PCT` on the report `json` of a
/// real bench in `d`: stored, it passes against itself at 0 % and fails
/// (exit 7, naming the ratio, its old and new value and the allowance)
/// against a doctored copy; live, a bench gated against a baseline whose
/// loop ran a million times faster than its floor exits 7 too, after
/// measuring. Another setup or a file that is not a report: exit 2.
fn bench_gate(d: &std::path::Path, json: &std::path::Path) {
    let bin = env!("CARGO_BIN_EXE_sailtow");
    let stored = |baseline: &std::path::Path, pct: &str| {
        Command::new(bin)
            .args(["bench", "--compare"])
            .arg(json)
            .arg("--baseline")
            .arg(baseline)
            .args(["--max-regression", pct])
            .output()
            .unwrap()
    };
    let text = |o: &std::process::Output| {
        format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
    };
    let o = stored(json, "0");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(!text(&o).contains("REGRESSED"), "{}", text(&o));
    let mut fake = read_json(json);
    fake["full_over_library_floor"]["lockstep"] = 1e6.into();
    let doctored = d.join("doctored.json");
    std::fs::write(&doctored, fake.to_string()).unwrap();
    let o = stored(&doctored, "10");
    assert_eq!(o.status.code(), Some(7), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("full_over_library_floor.lockstep 1000000.000000 → "), "{err}");
    assert!(err.contains("(allowed 900000.000000)"), "{err}");
    fake["sails"] = 6.into();
    let other = d.join("other.json");
    std::fs::write(&other, fake.to_string()).unwrap();
    let o = stored(&other, "10");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("6 sails"), "{}", text(&o));
    // Live: the gate after a (short) measurement; the doctored sails are 2.
    let live = Command::new(bin)
        .args(["bench", "--rate-hz", "1000", "--duration-s", "0.05", "--rounds", "1", "--lockstep-ticks", "200"])
        .args(["--set", "sail.count=2", "--baseline"])
        .arg(&doctored)
        .args(["--max-regression", "10", "--out"])
        .arg(d.join("gate-runs"))
        .arg("--json")
        .arg(d.join("gated.json"))
        .output()
        .unwrap();
    assert_eq!(live.status.code(), Some(7), "{}", text(&live));
    let gated = read_json(&d.join("gated.json"));
    let figs = gated["baseline_comparison"]["figures"].as_array().unwrap();
    assert!(figs.iter().any(|f| f["name"] == "full_over_library_floor.lockstep" && f["regressed"] == true), "{gated}");
}

#[test]
fn bad_realtime_values_exit_2_naming_the_flag() {
    for cmd in [&["run"][..], &["bench"], &["soak", "--duration", "1s"]] {
        for (flag, value) in [
            ("--rt-priority", "0"),
            ("--rt-priority", "100"),
            ("--rt-priority", "-1"),
            ("--cpu-affinity", "99"),
            ("--cpu-affinity", "1-0"),
            ("--cpu-affinity", "x"),
            ("--timer-slack-ns", "0"),
            ("--cpu-dma-latency-us", "-1"),
            ("--cpu-dma-latency-us", "1000001"),
        ] {
            let o = Command::new(env!("CARGO_BIN_EXE_sailtow")).args(cmd).args([flag, value]).output().unwrap();
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd:?} {flag} {value}: {e}");
            assert!(e.contains(flag) && e.contains(&format!("'{value}'")), "{cmd:?} {flag} {value}: {e}");
        }
    }
}
