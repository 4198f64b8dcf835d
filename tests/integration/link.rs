//! The loop across two hosts (`sailtow run --remote-sails … --listen` on
//! the plant host, `sailtow sails --connect` on the sail host, the two
//! `sailtow-bridge` ends over Zenoh TCP between them), on two real hosts
//! made of network and mount namespaces (`sailtow::netns`: a veth pair,
//! private /dev/shm and /tmp), so nothing passes through shared memory.
//! Root only, as `netns`. The bridge is built here (`cargo build -p
//! sailtow-bridge`, the profile of this test), since it links Zenoh and
//! `cargo test` of sailtow alone does not build it.

use super::netns::root;
use super::{read_json, scratch};
use sailtow::netns::{Host, PLANT_ADDR, TwoHosts};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// sailtow-bridge, built once per test binary beside the sailtow under test.
fn bridge_exe() -> &'static Path {
    static BRIDGE: OnceLock<PathBuf> = OnceLock::new();
    BRIDGE.get_or_init(|| {
        let sailtow = Path::new(env!("CARGO_BIN_EXE_sailtow"));
        let mut c = Command::new(env!("CARGO"));
        c.args(["build", "--locked", "-p", "sailtow-bridge"]).current_dir(env!("CARGO_MANIFEST_DIR"));
        if sailtow.parent().is_some_and(|p| p.ends_with("release")) {
            c.arg("--release");
        }
        let o = c.output().expect("cargo runs");
        assert!(o.status.success(), "cargo build -p sailtow-bridge:\n{}", String::from_utf8_lossy(&o.stderr));
        let b = sailtow.with_file_name("sailtow-bridge");
        assert!(b.is_file(), "{} after the build", b.display());
        b
    })
}

/// Both halves get the same connect timeout (the scenarios must agree).
const CONNECT: &str = "loop.connect_timeout_s=60";

/// Two hosts with sailtow and sailtow-bridge in a scratch folder under
/// /tmp (as a CI clone has them), which both hosts keep.
struct Pair {
    hosts: TwoHosts,
    dir: PathBuf,
    exe: PathBuf,
    id: String,
}

impl Pair {
    fn new(tag: &str) -> Self {
        let dir = scratch(&format!("link-{tag}"));
        let bin = dir.join("bin");
        std::fs::create_dir(&bin).unwrap();
        for from in [Path::new(env!("CARGO_BIN_EXE_sailtow")), bridge_exe()] {
            let to = bin.join(from.file_name().unwrap());
            if std::fs::hard_link(from, &to).is_err() {
                std::fs::copy(from, &to).unwrap();
            }
        }
        let hosts = TwoHosts::create(tag, std::slice::from_ref(&dir)).expect("two hosts");
        Self { hosts, exe: bin.join("sailtow"), id: format!("link-{tag}-{}", std::process::id()), dir }
    }

    fn endpoint() -> String {
        format!("tcp/{PLANT_ADDR}:7447")
    }

    fn out(&self) -> PathBuf {
        self.dir.join("run")
    }

    /// `sailtow run` on the plant host with every sail remote.
    fn plant(&self, sets: &[&str]) -> Child {
        let mut c = self.hosts.command(Host::Plant, &self.exe);
        c.args(["run", "--quiet", "--run-id", &self.id, "--out", self.out().to_str().unwrap()]);
        c.args(["--remote-sails", "0,1,2,3,4,5", "--listen", &Self::endpoint()]);
        // Room for a loaded machine (the whole suite runs in parallel).
        c.args(["--set", CONNECT]);
        for s in sets {
            c.args(["--set", s]);
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("sailtow run starts on the plant host")
    }

    /// `sailtow sails` on the sail host, with `flags`.
    fn sails(&self, sets: &[&str], flags: &[&str]) -> Child {
        let mut c = self.hosts.command(Host::Sail, &self.exe);
        c.args(["sails", "--connect", &Self::endpoint(), "--run-id", &self.id, "--set", CONNECT]);
        c.args(flags);
        for s in sets {
            c.args(["--set", s]);
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("sailtow sails starts on the sail host")
    }

    fn remove(self) {
        self.hosts.remove().unwrap();
        std::fs::remove_dir_all(&self.dir).unwrap();
    }
}

/// Wait for `c`, at most `limit_s` (then kill it and fail).
fn finish(c: Child, what: &str, limit_s: f64) -> Output {
    let t = Instant::now();
    let mut c = c;
    while c.try_wait().unwrap().is_none() {
        if t.elapsed().as_secs_f64() > limit_s {
            let _ = c.kill();
            let o = c.wait_with_output().unwrap();
            panic!("{what} did not end within {limit_s} s:\n{}", String::from_utf8_lossy(&o.stderr));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    c.wait_with_output().unwrap()
}

fn both(p: &Pair, sets: &[&str], limit_s: f64) -> (Output, Output) {
    both_with(p, sets, &[], limit_s)
}

/// [`both`] with `sailtow sails` flags.
fn both_with(p: &Pair, sets: &[&str], flags: &[&str], limit_s: f64) -> (Output, Output) {
    let plant = p.plant(sets);
    let sails = p.sails(sets, flags);
    let (a, b) = (finish(plant, "sailtow run", limit_s), finish(sails, "sailtow sails", limit_s));
    let err = |o: &Output| String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(a.status.success(), "plant host: {}\n{}", a.status, err(&a));
    assert!(b.status.success(), "sail host: {}\n{}", b.status, err(&b));
    (a, b)
}

fn sim_hash(sets: &[&str]) -> String {
    let d = scratch(&format!("link-sim-{}", sets.len()));
    let mut args = vec!["sim", "--quiet", "--out", d.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = super::sailtow(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let h = read_json(&d.join("summary.json"))["trajectory_hash"].as_str().unwrap().to_string();
    std::fs::remove_dir_all(d).unwrap();
    h
}

fn faults_csv_kinds(dir: &Path, kind: &str) -> u64 {
    std::fs::read_to_string(dir.join("faults.csv"))
        .unwrap()
        .lines()
        .filter(|l| l.split(',').nth(2) == Some(kind))
        .count() as u64
}

#[test]
fn lockstep_across_the_link_equals_sim_bit_for_bit_without_and_with_network_faults() {
    if !root("lockstep_across_the_link_equals_sim_bit_for_bit_without_and_with_network_faults") {
        return;
    }
    let ticks = "loop.ticks=200";
    let want = sim_hash(&[ticks]);
    let clean = ["loop.mode=lockstep", ticks];
    let p = Pair::new("lock");
    let (_, sails_out) = both(&p, &clean, 120.0);
    let s = read_json(&p.out().join("summary.json"));
    assert_eq!(s["trajectory_hash"], want.as_str(), "lockstep across the link = sim");
    assert_eq!(s["counts"]["complete"], 200);
    let link = &s["link"];
    assert_eq!(link["remote_sails"], serde_json::json!([0, 1, 2, 3, 4, 5]));
    // One control per sail per tick, the final state's included.
    assert_eq!(link["controls_relayed"], 6 * 201);
    assert_eq!(link["bad_frames"], 0);
    assert!(String::from_utf8_lossy(&sails_out.stdout).contains("done"));
    // Loss, duplicates, reordering and delays in the link: a lost message
    // is re-sent, so lockstep still completes, bit for bit.
    std::fs::remove_dir_all(p.out()).unwrap();
    let faulty = [
        "loop.mode=lockstep",
        ticks,
        "network.loss_probability=0.05",
        "network.duplicate_probability=0.03",
        "network.reorder_probability=0.03",
        "network.delay=uniform",
        "network.delay_us=50",
        "network.delay_max_us=800",
    ];
    both(&p, &faulty, 120.0);
    let s = read_json(&p.out().join("summary.json"));
    assert_eq!(s["trajectory_hash"], want.as_str(), "lockstep with network faults = sim");
    let c = &s["link"]["faults"]["counts"];
    for kind in ["loss", "resend", "duplicate", "reorder", "delay"] {
        let n = c[kind].as_u64().unwrap();
        assert!(n > 0, "some {kind} in 2 × 1407 messages: {c}");
        assert_eq!(faults_csv_kinds(&p.out(), &format!("net_{kind}")), n, "faults.csv net_{kind} rows = summary.json");
    }
    assert_eq!(c["loss"], c["resend"], "every lost message re-sent");
    assert!(s["counts"]["duplicate"].as_u64().unwrap() > 0, "the plant discards the duplicated controls");
    // The sails answered inside the sail host's bridge (--in-bridge), with
    // their injected faults: still sim, bit for bit, and no sail process.
    std::fs::remove_dir_all(p.out()).unwrap();
    let sail_faults = [
        "faults.drop_probability=0.05",
        "faults.freeze_sails=[1]",
        "faults.freeze_at_tick=50",
        "faults.freeze_ticks=20",
    ];
    let in_bridge: Vec<&str> = clean.iter().chain(&sail_faults).copied().collect();
    let (_, sails_out) = both_with(&p, &in_bridge, &["--in-bridge"], 120.0);
    let s = read_json(&p.out().join("summary.json"));
    let want: Vec<&str> = [ticks].iter().chain(&sail_faults).copied().collect();
    assert_eq!(s["trajectory_hash"], sim_hash(&want).as_str(), "lockstep with the sails in the bridge = sim");
    let inj = &s["injected"];
    assert_eq!(inj["freeze"], 20, "{inj}");
    assert!(inj["drop_reply"].as_u64().unwrap() > 10, "{inj}");
    let c = &s["counts"];
    assert_eq!((&c["complete"], &c["injected_but_answered"], &c["stale"]), (&200.into(), &0.into(), &0.into()), "{c}");
    let err = String::from_utf8_lossy(&sails_out.stderr);
    assert!(err.contains("sails 0–5 answered inside the link's bridge (--in-bridge): no sail process"), "{err}");
    p.remove();
}

#[test]
fn a_realtime_1khz_run_with_six_remote_sails_reports_the_round_trip_the_one_way_figures_and_the_offset() {
    if !root("a_realtime_1khz_run_with_six_remote_sails_reports_the_round_trip_the_one_way_figures_and_the_offset") {
        return;
    }
    let p = Pair::new("rt");
    both(&p, &["loop.ticks=3000"], 120.0);
    let s = read_json(&p.out().join("summary.json"));
    assert_eq!(s["counts"]["ticks"], 3000);
    let l = &s["link"];
    let rt = l["round_trip"]["count"].as_u64().unwrap();
    assert!(rt > 6 * 2500, "exchanges measured: {rt}");
    for k in ["round_trip", "link_delay", "one_way_out", "one_way_back"] {
        assert!(l[k]["p50_us"].as_f64().unwrap() > 0.0, "{k}: {}", l[k]);
    }
    // δ ≤ the round trip; each one-way below the round trip.
    assert!(l["link_delay"]["p50_us"].as_f64() <= l["round_trip"]["p50_us"].as_f64());
    let o = &l["offset"];
    let (offset, u) = (o["offset_ns"].as_f64().unwrap(), o["offset_uncertainty_ns"].as_f64().unwrap());
    // The two hosts share this machine's CLOCK_MONOTONIC: the true
    // offset is 0, and the estimate must hold it within its bound.
    assert!(offset.abs() <= u, "offset {offset} ns ± {u} ns does not hold the true offset 0");
    assert!(u > 0.0 && u < 5e6, "uncertainty {u} ns");
    assert!(o["windows"].as_u64().unwrap() >= 2, "{o}");
    assert_eq!(l["one_way_uncertainty_us"].as_f64().unwrap(), u / 1e3);
    assert!(l["one_way_why"].as_str().unwrap().contains("µs"));
    p.remove();
}

#[test]
fn a_5_s_link_outage_in_a_realtime_run_keeps_the_rate_and_every_row_and_the_link_comes_back() {
    if !root("a_5_s_link_outage_in_a_realtime_run_keeps_the_rate_and_every_row_and_the_link_comes_back") {
        return;
    }
    let p = Pair::new("outage");
    let sets = [
        "loop.ticks=8000",
        "network.outage_at_tick=1000",
        "network.outage_s=5",
        "loop.peer_timeout_s=15",
        "run.tick_log=true",
    ];
    both(&p, &sets, 120.0);
    let s = read_json(&p.out().join("summary.json"));
    let c = &s["counts"];
    assert_eq!(c["ticks"], 8000, "the plant kept its rate through the outage");
    let outage = s["link"]["faults"]["counts"]["outage"].as_u64().unwrap();
    assert!(outage > 4000, "states and controls lost to the outage: {outage}");
    assert_eq!(faults_csv_kinds(&p.out(), "net_outage"), outage);
    // Every trajectory row is there (every output step, every sail).
    let traj = std::fs::read_to_string(p.out().join("trajectory.csv")).unwrap();
    let steps: std::collections::BTreeSet<&str> = traj.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(traj.lines().count() - 1, steps.len() * 6, "every sail at every output instant");
    // The counts add up: each tick is complete or not, and a tick of the
    // outage had no control at all.
    assert_eq!(c["complete"].as_u64().unwrap() + c["incomplete"].as_u64().unwrap(), 8000);
    // The link came back: ticks after the outage saw their controls.
    let ticks = std::fs::read_to_string(p.out().join("ticks.csv")).unwrap();
    let header: Vec<&str> = ticks.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (k, seen) = (col("tick"), col("all_seen_ns"));
    let rows: Vec<Vec<&str>> = ticks.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let seen_in = |lo: u64, hi: u64| {
        rows.iter().filter(|r| (lo..hi).contains(&r[k].parse::<u64>().unwrap()) && !r[seen].is_empty()).count()
    };
    // Before the outage the link carried controls. (Not most of them: on
    // a machine loaded by a parallel build, the first seconds of the link
    // ran at 6 ms round trips, the sails answered only the newest state,
    // and 577 of the first 1000 ticks were censored.)
    assert!(seen_in(0, 1000) > 100, "before the outage the controls came: {}", seen_in(0, 1000));
    // (5 s of wall time from tick 1000's publish: ticks 1000 to about
    // 6000, fewer where the plant skipped a slot.)
    assert_eq!(seen_in(1100, 5700), 0, "inside the outage nothing came");
    assert!(seen_in(6500, 8000) > 750, "after it the link came back: {}", seen_in(6500, 8000));
    p.remove();
}

#[test]
fn killing_the_sail_host_is_said_plainly_and_ends_the_run_as_supervision_says() {
    if !root("killing_the_sail_host_is_said_plainly_and_ends_the_run_as_supervision_says") {
        return;
    }
    for (policy, ends) in [("abort", false), ("restart", true)] {
        // Fresh hosts for each: the killed processes' iceoryx2 files stay
        // in the sail host's private /dev/shm.
        let p = Pair::new(&format!("kill-{policy}"));
        let sets = ["loop.ticks=6000", &format!("supervision.on_sail_exit={policy}")];
        let plant = p.plant(&sets);
        let sails = p.sails(&sets, &[]);
        // Once the run is under way, kill everything on the sail host.
        let t = Instant::now();
        while !p.out().join("intervals.csv").is_file()
            || std::fs::read_to_string(p.out().join("intervals.csv")).unwrap().lines().count() < 2
        {
            assert!(t.elapsed() < Duration::from_secs(60), "the run did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        for pid in p.hosts.pids(Host::Sail) {
            // SAFETY: kill(2) on a pid of the test's own sail host.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
        let _ = finish(sails, "sailtow sails", 30.0);
        let o = finish(plant, "sailtow run", 60.0);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("the sail host (sails 0–5) left"), "{policy}: {err}");
        let s = read_json(&p.out().join("summary.json"));
        if ends {
            assert!(o.status.success(), "{policy}: the run goes on to its end: {err}");
            assert_eq!(s["counts"]["ticks"], 6000);
            assert!(err.contains("the run goes on"), "{err}");
        } else {
            assert!(!o.status.success(), "{policy}: the run ends with an error");
            assert_eq!(s["ended_by"], "sail_failed", "{policy}");
            assert!(s["counts"]["ticks"].as_u64().unwrap() < 6000);
            assert!(err.contains("ending the run"), "{err}");
        }
        assert_eq!(s["link"]["peer_lost"], 1, "{policy}");
        p.remove();
    }
}

/// `sailtow bench --link`: two rounds, the loop across two hosts and bare
/// Zenoh between the same hosts, the order turned; each round's ratio is
/// its own p99s', the verdict follows the median, and the hosts are gone.
#[test]
fn bench_link_measures_the_loop_across_two_hosts_against_bare_zenoh_interleaved() {
    if !root("bench_link") {
        return;
    }
    let d = scratch("link-bench");
    let json = d.join("bench.json");
    // The bench finds the bridge beside sailtow, as a release build has it.
    let _ = bridge_exe();
    let child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(["bench", "--rate-hz", "1000", "--duration-s", "0.6", "--rounds", "2", "--lockstep-ticks", "200"])
        .args(["--set", "sail.count=2", "--set", CONNECT, "--link"])
        .args(["--out", d.join("runs").to_str().unwrap(), "--json", json.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{}\n{err}", o.status);
    let l = &read_json(&json)["link"];
    assert_eq!(l["ticks"], 300, "{l}");
    assert_eq!((l["rate_hz"].as_f64(), l["sails"].as_u64()), (Some(1000.0), Some(2)));
    assert_eq!(l["sail_processes"], "per_sail", "{l}");
    let rounds = l["rounds"].as_array().unwrap();
    assert_eq!(rounds.iter().map(|r| r["link_first"].as_bool().unwrap()).collect::<Vec<_>>(), [true, false]);
    // Each round judges the scenario's layout (a process per sail), one
    // sail process for both and the sails in the bridge, each against the
    // round's floor.
    let mut ratios = [Vec::new(), Vec::new(), Vec::new()];
    for r in rounds {
        let floor_p99 = r["floor_round_trip"]["p99_us"].as_f64().unwrap();
        // Every ping-pong is in the floor's histogram or counted lost.
        assert_eq!(r["floor_round_trip"]["count"].as_u64().unwrap() + r["floor_lost"].as_u64().unwrap(), 300, "{r}");
        for (k, (run, processes)) in [(r, 2), (&r["one_process"], 1), (&r["in_bridge"], 0)].into_iter().enumerate() {
            let p99 = |k: &str| run[k]["p99_us"].as_f64().unwrap();
            assert!(run["round_trip"]["count"].as_u64().unwrap() > 0, "{r}");
            assert!(p99("link_delay") <= p99("round_trip"), "δ is the round trip less the sail host's hold: {r}");
            let rt = p99("round_trip") / floor_p99;
            assert_eq!(run["round_trip_over_floor_p99"].as_f64(), Some(rt), "{r}");
            assert_eq!(run["delay_over_floor_p99"].as_f64(), Some(p99("link_delay") / floor_p99), "{r}");
            // The run's own summary says the same.
            let dir = Path::new(run["run_dir"].as_str().unwrap());
            let s = read_json(&dir.join("summary.json"));
            assert_eq!(s["link"]["round_trip"]["p99_us"].as_f64(), Some(p99("round_trip")));
            assert_eq!(s["counts"]["ticks"], 300);
            // The sail host ran the layout asked for.
            let name = dir.file_name().unwrap().to_str().unwrap();
            let log = std::fs::read_to_string(dir.with_file_name(format!("{name}-sails.err"))).unwrap();
            let said = match processes {
                0 => "sails 0–1 answered inside the link's bridge (--in-bridge): no sail process on this host",
                1 => "1 sail process on this host (sails 0–1)",
                _ => "2 sail processes on this host (sail 0, sail 1)",
            };
            assert!(log.contains(said), "{log}");
            ratios[k].push(rt);
        }
    }
    for (v, r) in [(l, &ratios[0]), (&l["one_process"], &ratios[1]), (&l["in_bridge"], &ratios[2])] {
        let median = f64::midpoint(r[0], r[1]);
        assert_eq!(v["round_trip_over_floor_p99"].as_f64(), Some(median), "{l}");
        assert_eq!(v["goal_met"].as_bool(), Some(median <= 1.2), "{l}");
    }
    assert!(out.contains("across two hosts") && out.contains("bare Zenoh p99"), "{out}");
    assert!(out.contains("median, one sail process on the sail host: link round trip p99"), "{out}");
    assert!(out.contains("median, the sails in the sail host's bridge: link round trip p99"), "{out}");
    assert!(
        err.contains("bench: link, round 2/2: bare Zenoh, the loop across two hosts with the sails in the bridge, with one sail process, then with the scenario's"),
        "{err}"
    );
    // The hosts are gone.
    let ns = Command::new("ip").args(["netns", "list"]).output().unwrap();
    let ns = String::from_utf8_lossy(&ns.stdout);
    assert!(!ns.lines().any(|n| n.contains(&format!("{pid}-")) && n.contains("bench")), "left behind:\n{ns}");
    std::fs::remove_dir_all(d).unwrap();
}

/// `sailtow sails --in-bridge` refuses, before it starts anything, what it
/// cannot do: a foreign controller on the sail host, a lost notification,
/// and real-time settings for sail processes it does not start.
#[test]
fn in_bridge_refuses_external_sails_a_lost_notification_and_rt_flags_naming_each() {
    let base = ["sails", "--connect", "tcp/127.0.0.1:7999", "--run-id", "in-bridge-refusals", "--in-bridge"];
    for (extra, says) in [
        (&["--external-sails", "1"][..], "'--in-bridge' cannot be used with '--external-sails <LIST>'"),
        (&["--set", "faults.lost_notify_sails=[2]"][..], "faults.lost_notify_sails = [2]: with --in-bridge"),
        (&["--rt-priority", "10"][..], "--in-bridge: --rt-priority, --cpu-affinity, --mlockall, --timer-slack-ns and"),
        (&["--cpu-dma-latency-us", "0"][..], "--timer-slack-ns and --cpu-dma-latency-us set the sail processes"),
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let o = super::sailtow(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(says), "{extra:?}: {err}");
    }
}
