//! run.mcap (src/recording.rs) read by another implementation: the Python
//! `mcap` package from PyPI (in the venv of `python`, [`MCAP_PY`]) reads
//! every channel of a `sailtow sim` folder and of a lockstep `sailtow run`
//! with faults and sensor noise injected and a sail crashed and restarted;
//! every schema is a JSON Schema, every message JSON, and each topic has
//! one message per row of its CSV file (the state, the control, the
//! sensed state and the commanded control of sail i per trajectory.csv
//! row of sail i, the poses per output instant, faults, events,
//! supervision, intervals, a histogram per .hgrm file). With noise every
//! sensed position differs from the true one; a received, unsaturated
//! command is the applied control, and a sail that sent nothing commanded
//! null. Without PyPI it fails; it never skips.

use super::leaks::Owned;
use super::python::{MCAP_PY, python_with_mcap};
use super::{assert_no_leftovers, ipc_lock, sailtow_owned, scratch};
use std::path::Path;
use std::process::Command;

/// Reads `argv[1]`/run.mcap with the mcap package, checks it against the
/// folder's CSV files, prints the counts per topic as JSON.
const CHECK_PY: &str = r#"
import csv, json, os, sys
from collections import Counter
from mcap.reader import make_reader

d = sys.argv[1]
noisy = sys.argv[2] == "noisy"
def rows(name):
    p = os.path.join(d, name)
    if not os.path.exists(p):
        return None
    with open(p, newline="") as f:
        r = list(csv.reader(f))
    return r[1:]

with open(os.path.join(d, "run.mcap"), "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for ch in summary.channels.values():
        s = summary.schemas[ch.schema_id]
        assert s.encoding == "jsonschema", (ch.topic, s.encoding)
        assert ch.message_encoding == "json", (ch.topic, ch.message_encoding)
        json.loads(s.data)
    topics = {ch.topic for ch in summary.channels.values()}
    poses_schema = [summary.schemas[c.schema_id].name for c in summary.channels.values() if c.topic == "/formation/poses"]
    assert poses_schema == ["foxglove.PosesInFrame"], poses_schema
    counts = Counter()
    by = {}
    hists = []
    for schema, channel, message in reader.iter_messages():
        v = json.loads(message.data)
        assert message.log_time == message.publish_time
        if channel.topic == "/formation/poses":
            assert v["frame_id"] == "oxyz" and len(v["poses"]) > 0, v
            assert v["timestamp"]["sec"] * 10**9 + v["timestamp"]["nsec"] == message.log_time
        if channel.topic.startswith("/sail/"):
            by[(channel.topic.split("/")[3], v["sail"], message.log_time)] = v
        if channel.topic == "/latency/histogram":
            assert schema.name == "sailtow.LatencyHistogram", schema.name
            hists.append(v["histogram"])
        counts[channel.topic] += 1

statuses = Counter()
for (kind, i, t), v in by.items():
    if kind != "state":
        continue
    sensed, cmd, applied = by[("sensed_state", i, t)], by[("commanded_control", i, t)], by[("control", i, t)]
    assert sensed["velocity_m_s"] == v["velocity_m_s"], (v, sensed)
    if noisy:
        assert all(a != b for a, b in zip(sensed["position_m"], v["position_m"])), (v, sensed)
    else:
        assert sensed["position_m"] == v["position_m"], (v, sensed)
    statuses[cmd["status"]] += 1
    if cmd["status"] in ("received", "final", "continuous") and not cmd["saturated"]:
        assert cmd["accel_m_s2"] == applied["accel_m_s2"], (cmd, applied)
    elif cmd["status"] not in ("received", "final", "continuous"):
        assert cmd["accel_m_s2"] is None, cmd

traj = rows("trajectory.csv")
sails = sorted({int(r[1]) for r in traj})
for i in sails:
    n = sum(1 for r in traj if int(r[1]) == i)
    assert counts[f"/sail/{i}/state"] == n, (i, counts[f"/sail/{i}/state"], n)
    assert counts[f"/sail/{i}/control"] == n, (i, counts[f"/sail/{i}/control"], n)
    assert counts[f"/sail/{i}/sensed_state"] == n, (i, counts[f"/sail/{i}/sensed_state"], n)
    assert counts[f"/sail/{i}/commanded_control"] == n, (i, counts[f"/sail/{i}/commanded_control"], n)
assert len(rows("controller_io.csv")) == len(traj)
hgrm = sorted(f[:-5] for f in os.listdir(d) if f.endswith(".hgrm"))
assert hists == hgrm, (hists, hgrm)
assert ("/latency/histogram" in topics) == bool(hgrm)
assert counts["/formation/poses"] == len({r[0] for r in traj})
for name, topic in [("events.csv", "/events"), ("faults.csv", "/faults"),
                    ("supervision.csv", "/supervision"), ("intervals.csv", "/latency/intervals")]:
    r = rows(name)
    if r is None:
        assert topic not in topics, topic
    else:
        assert topic in topics, topic
        assert counts[topic] == len(r), (topic, counts[topic], len(r))
print(json.dumps({"topics": sorted(topics), "counts": counts, "statuses": statuses}))
"#;

/// Run [`CHECK_PY`] on `dir`; the counts per topic it printed.
fn check_with_python(python: &Path, dir: &Path, noisy: bool) -> serde_json::Value {
    let o = Command::new(python)
        .args(["-c", CHECK_PY])
        .arg(dir)
        .arg(if noisy { "noisy" } else { "exact" })
        .output()
        .expect("the venv's python runs");
    assert!(
        o.status.success(),
        "{MCAP_PY} did not read {}/run.mcap as its CSV files say\nstdout:\n{}\nstderr:\n{}",
        dir.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

fn csv_rows(p: &Path) -> u64 {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).lines().count() as u64 - 1
}

#[test]
fn python_mcap_reads_every_channel_of_sim_and_of_a_lockstep_run_with_faults() {
    let python = python_with_mcap();
    let _g = ipc_lock();
    let d = scratch("recording");
    let (run, sim) = (d.join("run"), d.join("sim"));
    let sets = [
        "sail.count=3",
        "loop.mode=lockstep",
        "loop.ticks=800",
        "faults.drop_probability=0.05",
        "faults.crash_sails=[2]",
        "faults.crash_at_tick=300",
        "noise.position_sigma_m=0.5",
    ];
    let mut owned = Owned::new();
    for (cmd, out) in [("run", &run), ("sim", &sim)] {
        let mut args = vec![cmd, "--quiet", "--out", out.to_str().unwrap()];
        for s in &sets {
            args.extend(["--set", *s]);
        }
        let o = sailtow_owned(&mut owned, &args);
        assert!(o.status.success(), "{cmd}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let owned = owned.folder(&run);
    let r = check_with_python(&python, &run, true);
    let faults = csv_rows(&run.join("faults.csv"));
    assert!(faults > 0, "the run logged no fault");
    assert_eq!(r["counts"]["/faults"], faults, "{r}");
    assert!(csv_rows(&run.join("supervision.csv")) > 0, "the crash left no supervision row");
    for t in [
        "/supervision",
        "/latency/intervals",
        "/latency/histogram",
        "/sail/2/state",
        "/sail/2/sensed_state",
        "/formation/poses",
    ] {
        assert!(r["topics"].as_array().unwrap().iter().any(|x| x == t), "{t} missing: {r}");
    }
    let s = check_with_python(&python, &sim, true);
    assert!(s["topics"].as_array().unwrap().iter().all(|x| x != "/faults"), "sim writes no faults.csv: {s}");
    // Sim and lockstep wrote the same trajectory: the same state messages.
    assert_eq!(r["counts"]["/sail/0/state"], s["counts"]["/sail/0/state"]);
    // The dropped replies and the crash commanded nothing; the rest came.
    for st in ["received", "drop_reply", "crash", "final"] {
        assert!(r["statuses"][st].as_u64().unwrap_or(0) > 0, "no {st} row: {r}");
    }
    assert!(s["topics"].as_array().unwrap().iter().all(|x| x != "/latency/histogram"), "sim has no .hgrm: {s}");
    // Without noise, the sensed state is the true one (sim, continuous law).
    let exact = d.join("exact");
    let o = sailtow_owned(
        &mut Owned::new(),
        &[
            "sim",
            "--quiet",
            "--out",
            exact.to_str().unwrap(),
            "--set",
            "controller.control=continuous",
            "--set",
            "run.duration_s=600",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = check_with_python(&python, &exact, false);
    assert!(e["statuses"]["continuous"].as_u64().unwrap_or(0) > 0, "{e}");
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}
