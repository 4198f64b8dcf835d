//! `sailtow soak` with real processes and shared memory: the report files,
//! the verdict's exit statuses, interruption, bad durations.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, read_json, sailtow_owned, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// `sailtow soak` of run `id` into `dir`, and what it owns in iceoryx2.
fn soak(dir: &Path, id: &str, extra: &[&str]) -> (Output, Owned) {
    let mut owned = Owned::new().run(id);
    let args = ["soak", "--quiet", "--out", dir.to_str().unwrap(), "--run-id", id, "--set", "sail.count=2"];
    let o = sailtow_owned(&mut owned, &[args.as_slice(), extra].concat());
    (o, owned.folder(dir))
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Rows of a CSV file as columns by header name.
fn csv(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut lines = t.lines();
    let header = lines.next().expect("a header").split(',').map(String::from).collect();
    (header, lines.map(|l| l.split(',').map(String::from).collect()).collect())
}

fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<String> {
    let k = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[k].clone()).collect()
}

fn sum(header: &[String], rows: &[Vec<String>], name: &str) -> u64 {
    column(header, rows, name).iter().map(|v| v.parse::<u64>().unwrap()).sum()
}

/// Pids of live processes whose command line contains `needle`.
fn pids_with(needle: &str) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else { continue };
        let zombie = std::fs::read_to_string(e.path().join("stat")).is_ok_and(|s| s.contains(") Z "));
        if !zombie && String::from_utf8_lossy(&raw).replace('\0', " ").contains(needle) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn a_short_soak_writes_intervals_procs_and_a_passing_verdict() {
    let _g = ipc_lock();
    let d = scratch("soak-short");
    let id = format!("soak-{}", std::process::id());
    let (o, owned) =
        soak(&d, &id, &["--duration", "2s", "--report-every", "0.5s", "--max-miss-rate", "1", "--max-p99-us", "1e9"]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("soak pass: "), "{out}");
    let s = read_json(&d.join("summary.json"));
    let c = &s["counts"];
    assert_eq!(u(&c["ticks"]), 2000, "2 s at 1 kHz");
    assert_eq!(s["mode"], "realtime");
    // intervals.csv: one row per 0.5 s and the last partial one; the
    // intervals add up to the run's counts.
    let (h, rows) = csv(&d.join("intervals.csv"));
    assert!((3..=6).contains(&rows.len()), "{} interval rows", rows.len());
    assert_eq!(sum(&h, &rows, "interval_ticks"), 2000);
    assert_eq!(column(&h, &rows, "ticks").last().unwrap(), "2000");
    assert_eq!(sum(&h, &rows, "interval_incomplete"), u(&c["incomplete"]));
    assert_eq!(sum(&h, &rows, "interval_missed"), u(&c["missed"]));
    let late: u64 = c["late_per_sail"].as_array().unwrap().iter().map(u).sum();
    assert_eq!(sum(&h, &rows, "interval_late"), late);
    for col in ["t_s", "interval_s", "rtt_p50_us", "rtt_p99_us", "rtt_max_us"] {
        assert!(column(&h, &rows, col).iter().all(|v| v.is_empty() || v.parse::<f64>().is_ok()), "{col}");
    }
    // latency.hlog has the same intervals, each 0.5 s long.
    let hlog = std::fs::read_to_string(d.join("latency.hlog")).unwrap();
    assert_eq!(hlog.matches("Tag=round_trip,").count(), rows.len());
    assert!(hlog.contains("every 0.5 s"));
    // procs.csv: the plant and each sail, sampled at the reports.
    let (ph, prow) = csv(&d.join("procs.csv"));
    assert_eq!(ph.join(","), "t_s,process,pid,rss_kb,minflt,majflt,voluntary_ctxt,nonvoluntary_ctxt,cpu_s");
    let names = column(&ph, &prow, "process");
    for p in ["plant", "sail 0", "sail 1"] {
        assert!(names.iter().filter(|n| *n == p).count() >= 2, "{p} sampled at least twice: {names:?}");
    }
    assert!(column(&ph, &prow, "rss_kb").iter().all(|v| v.parse::<u64>().unwrap() > 0));
    // soak.json: thresholds, measured values, one entry per process, verdict.
    let j = read_json(&d.join("soak.json"));
    assert_eq!(j["verdict"], "pass");
    assert_eq!(j["exit_code"], 0);
    assert_eq!(j["thresholds"]["max_miss_rate"], 1.0);
    assert_eq!(j["thresholds"]["max_p99_us"], 1e9);
    let m = &j["measured"];
    assert_eq!(u(&m["ticks"]), 2000);
    let want = (u(&c["incomplete"]) + u(&c["missed"])) as f64 / (2000 + u(&c["missed"])) as f64;
    assert!((m["miss_rate"].as_f64().unwrap() - want).abs() < 1e-12);
    assert_eq!(m["round_trip_p99_us"], s["round_trip"]["p99_us"]);
    assert_eq!(u(&m["intervals"]), rows.len() as u64);
    let procs = j["processes"].as_array().unwrap();
    assert_eq!(procs.iter().map(|p| p["process"].as_str().unwrap()).collect::<Vec<_>>(), ["plant", "sail 0", "sail 1"]);
    for p in procs {
        assert!(u(&p["peak_rss_kb"]) >= u(&p["first_rss_kb"]) && u(&p["minflt"]) > 0, "{p}");
        assert!(p["rss_growth_kb"].is_i64() && p["cpu_s"].is_number() && p["voluntary_ctxt"].is_u64(), "{p}");
    }
    // The orchestrator's readback names the same processes as procs.csv.
    let rt = s["realtime_settings"]["processes"].as_array().unwrap();
    let pids = column(&ph, &prow, "pid");
    assert_eq!(rt.len(), 3);
    for r in rt {
        assert!(pids.contains(&r["pid"].to_string()), "{r}");
    }
    for f in ["trajectory.csv", "events.csv", "supervision.csv", "latency.svg", "round_trip.hgrm"] {
        assert!(d.join(f).exists(), "{f}");
    }
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_p99_above_the_threshold_exits_4() {
    let _g = ipc_lock();
    let d = scratch("soak-p99");
    let id = format!("soakp99-{}", std::process::id());
    let (o, owned) =
        soak(&d, &id, &["--duration", "1s", "--report-every", "0.5s", "--max-p99-us", "0.001", "--max-miss-rate", "1"]);
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    let j = read_json(&d.join("soak.json"));
    assert_eq!(j["verdict"], "p99_exceeded");
    assert_eq!(j["exit_code"], 4);
    assert!(j["measured"]["round_trip_p99_us"].as_f64().unwrap() > 0.001);
    assert!(String::from_utf8_lossy(&o.stdout).contains("soak p99_exceeded"));
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn injected_delays_give_the_miss_rate_exit_statuses_3_and_5() {
    // A 2 ms reply delay on sail 0 at 1 kHz (deadline 0.5 ms) makes every
    // tick incomplete: miss rate above 0.5, exit 3. A delay uniform in
    // [0, 2] ms makes about three ticks in four incomplete, and the rest
    // have a p99 far above 0.001 µs: both thresholds missed, exit 5.
    let _g = ipc_lock();
    for (name, delay, p99, code, verdict) in [
        ("fixed", ["faults.delay=\"fixed\"", "faults.delay_us=2000"], "1e9", 3, "miss_rate_exceeded"),
        ("uniform", ["faults.delay=\"uniform\"", "faults.delay_max_us=2000"], "0.001", 5, "miss_rate_and_p99_exceeded"),
    ] {
        let d = scratch(&format!("soak-miss-{name}"));
        let id = format!("soakmiss{name}-{}", std::process::id());
        let mut extra =
            vec!["--duration", "1s", "--report-every", "0.5s", "--max-miss-rate", "0.5", "--max-p99-us", p99];
        for s in delay.iter().chain(&["faults.delay_sails=[0]"]) {
            extra.extend(["--set", s]);
        }
        let (o, owned) = soak(&d, &id, &extra);
        assert_eq!(o.status.code(), Some(code), "{name}: {}", text(&o));
        let j = read_json(&d.join("soak.json"));
        assert_eq!(j["verdict"], verdict, "{j}");
        assert_eq!(j["exit_code"], code);
        assert!(j["measured"]["miss_rate"].as_f64().unwrap() > 0.5, "{j}");
        assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("soak {verdict}")));
        assert_no_leftovers(&owned);
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn sigterm_mid_soak_exits_130_with_everything_written() {
    let _g = ipc_lock();
    let d = scratch("soak-term");
    let id = format!("soakterm-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(["soak", "--quiet", "--out", d.to_str().unwrap(), "--run-id", &id, "--set", "sail.count=2"])
        .args(["--duration", "1h", "--report-every", "0.2s"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for a few report rows (with a deadline).
    let t = Instant::now();
    while std::fs::read_to_string(d.join("intervals.csv")).map_or(0, |t| t.lines().count()) < 4 {
        assert!(t.elapsed() < Duration::from_secs(30), "no intervals.csv rows within 30 s");
        assert!(child.try_wait().unwrap().is_none(), "the soak ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let child_pid = child.id();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted"));
    let j = read_json(&d.join("soak.json"));
    assert_eq!(j["verdict"], "interrupted");
    assert_eq!(j["exit_code"], 130);
    assert_eq!(j["interrupted"], true);
    let s = read_json(&d.join("summary.json"));
    assert_eq!(s["interrupted"], true);
    let ticks = u(&s["counts"]["ticks"]);
    assert!(ticks > 0 && ticks < 3_600_000);
    assert_eq!(u(&j["measured"]["ticks"]), ticks);
    let (h, rows) = csv(&d.join("intervals.csv"));
    assert_eq!(sum(&h, &rows, "interval_ticks"), ticks, "the last partial interval is written too");
    let (_, prow) = csv(&d.join("procs.csv"));
    assert!(prow.len() >= 3, "{} procs.csv rows", prow.len());
    assert!(d.join("latency.hlog").exists() && d.join("trajectory.csv").exists());
    assert!(pids_with(&id).is_empty(), "processes of {id} left");
    assert_no_leftovers(&owned.pid(child_pid).folder(&d));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn bad_soak_flags_exit_2_naming_the_flag_and_value() {
    let d = scratch("soak-bad");
    let out = d.to_str().unwrap();
    for (args, flag, value) in [
        (vec!["--duration", "xyz"], "--duration", "xyz"),
        (vec!["--duration", "0s"], "--duration", "0s"),
        (vec!["--duration", "1h", "--report-every", "0.01s"], "--report-every", "0.01s"),
        (vec!["--duration", "1h", "--max-miss-rate", "2"], "--max-miss-rate", "2"),
        (vec!["--duration", "1h", "--max-p99-us", "-1"], "--max-p99-us", "-1"),
        (vec!["--duration", "1h", "--rt-priority", "0"], "--rt-priority", "0"),
        (vec!["--duration", "1h", "--cpu-affinity", "99"], "--cpu-affinity", "99"),
        (vec!["--duration", "1h", "--run-id", "a/b"], "--run-id", "a/b"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sailtow")).args(["soak", "--out", out]).args(&args).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(flag) && e.contains(value), "{args:?}: {e}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_sailtow")).args(["soak"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--duration"));
    // The exit statuses are in the help.
    let o = Command::new(env!("CARGO_BIN_EXE_sailtow")).args(["soak", "--help"]).output().unwrap();
    let h = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for code in ["130", "miss rate above --max-miss-rate", "Miss rate = (incomplete ticks + missed timer periods)"] {
        assert!(h.contains(code), "{code} in soak --help");
    }
    std::fs::remove_dir_all(d).unwrap();
}

/// `--baseline … --max-regression PCT`: a soak gated against a doctored
/// baseline (a tail and an interval spread no real run has) exits 7 and
/// names each figure with its old and new value and the allowance; its
/// own soak.json, as a baseline, passes the stored comparison at 0 %; a
/// baseline of another setup, or one that is not a soak.json, is refused
/// at once (exit 2).
#[test]
fn a_doctored_baseline_fails_the_soak_gate_and_the_real_one_passes() {
    let _g = ipc_lock();
    let d = scratch("soak-gate");
    let run = d.join("run");
    std::fs::create_dir_all(&d).unwrap();
    let id = format!("soakgate-{}", std::process::id());
    // A baseline whose p99 equals its p50 and whose worst interval is a
    // hundredth of its p99: any real soak is worse on both.
    let doctored = d.join("doctored.json");
    let fake = serde_json::json!({"sails": 2, "rate_hz": 1000.0, "measured": {
        "miss_rate": 1.0, "ticks": 1000, "round_trip_p50_us": 100.0, "round_trip_p99_us": 100.0,
        "worst_interval_p99_us": 1.0}});
    std::fs::write(&doctored, fake.to_string()).unwrap();
    let base = ["--duration", "1s", "--report-every", "0.5s", "--baseline"];
    let (o, owned) =
        soak(&run, &id, &[base.as_slice(), &[doctored.to_str().unwrap(), "--max-regression", "0"]].concat());
    let out = text(&o);
    assert_eq!(o.status.code(), Some(7), "{out}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("soak regressed: "), "{out}");
    let j = read_json(&run.join("soak.json"));
    assert_eq!((j["verdict"].as_str(), j["exit_code"].as_u64()), (Some("regressed"), Some(7)), "{j}");
    let figs = j["baseline_comparison"]["figures"].as_array().unwrap();
    let regressed: Vec<&str> =
        figs.iter().filter(|f| f["regressed"] == true).map(|f| f["name"].as_str().unwrap()).collect();
    // The miss rate of 1 cannot be beaten; the two shapes are.
    assert_eq!(regressed, ["round_trip_p99_over_p50", "worst_interval_p99_over_p99"], "{out}");
    assert!(out.contains("round_trip_p99_over_p50") && out.contains("REGRESSED"), "{out}");
    assert_no_leftovers(&owned);
    // The real soak.json against itself, stored: every figure equal, exit 0.
    let soak_json = run.join("soak.json");
    let (sj, dj) = (soak_json.to_str().unwrap(), doctored.to_str().unwrap());
    let gate = |baseline: &str, pct: &str| {
        super::sailtow(&["soak", "--compare", sj, "--baseline", baseline, "--max-regression", pct])
    };
    let o = gate(sj, "0");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).matches(" ok").count() >= 3, "{}", text(&o));
    let o = gate(dj, "0");
    assert_eq!(o.status.code(), Some(7), "{}", text(&o));
    // Refused before anything runs: another setup, not a soak.json, a bad
    // percentage, --max-regression without --baseline.
    let other = d.join("other.json");
    std::fs::write(
        &other,
        serde_json::json!({"sails": 6, "rate_hz": 1000.0, "measured": {"miss_rate": 0.0}}).to_string(),
    )
    .unwrap();
    let o = gate(other.to_str().unwrap(), "10");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("6 sails"), "{}", text(&o));
    let o = gate(d.join("absent.json").to_str().unwrap(), "10");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("absent.json"), "{}", text(&o));
    let o = gate(sj, "-5");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("from 0 to 1000"), "{}", text(&o));
    let o = super::sailtow(&["soak", "--duration", "1s", "--max-regression", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    std::fs::remove_dir_all(d).unwrap();
}
