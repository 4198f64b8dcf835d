//! The live view (`--live`, src/live.rs) read by a real WebSocket client:
//! examples/python/live_client.py (Python `websockets`, [`WEBSOCKETS_PY`],
//! in the test venv) speaks the Foxglove WebSocket protocol to a realtime
//! `sailtow run` with noise, faults, a crashed and restarted sail and
//! close approaches, and must receive messages on every channel of
//! run.mcap (the whole-run histograms once the run is over); each message it
//! got is one of run.mcap's, at the same log time; no channel went above
//! the rate. Bad addresses exit 2. Without PyPI it fails; it never skips.

use super::leaks::Owned;
use super::python::{WEBSOCKETS_PY, python_with_websockets};
use super::{assert_no_leftovers, ipc_lock, scratch};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

fn client() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/live_client.py")
}

/// run.mcap's messages: topic → (log time, JSON).
fn recorded(dir: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let mut out: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        out.entry(m.channel.topic.clone()).or_default().push((m.log_time, serde_json::from_slice(&m.data).unwrap()));
    }
    out
}

#[test]
fn a_websocket_client_receives_every_channel_of_a_realtime_run_and_each_message_is_recorded() {
    let python = python_with_websockets();
    let _g = ipc_lock();
    let d = scratch("live");
    let run = d.join("run");
    let sets = [
        "sail.count=3",
        "loop.ticks=3000",
        "faults.drop_probability=0.02",
        "noise.position_sigma_m=0.5",
        "faults.crash_sails=[2]",
        "faults.crash_at_tick=1000",
        "run.close_approach_m=1000",
    ];
    let mut args: Vec<&str> = vec!["run", "--quiet", "--out", run.to_str().unwrap()];
    args.extend(["--live", "127.0.0.1:0", "--live-wait-s", "60"]);
    for s in &sets {
        args.extend(["--set", *s]);
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailtow"))
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sailtow runs");
    let owned = Owned::new().process(child.id());
    let started = Instant::now();
    // The orchestrator names the URL first, then waits for the client.
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut said = String::new();
    let url = loop {
        let mut l = String::new();
        if err.read_line(&mut l).unwrap() == 0 {
            let _ = child.kill();
            panic!("sailtow ended before serving: {said}");
        }
        said.push_str(&l);
        if let Some(u) = l.split_whitespace().find(|w| w.starts_with("ws://")) {
            break u.to_string();
        }
    };
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    let c = Command::new(&python).arg(client()).arg(&url).args(["--timeout-s", "120"]).output().expect("python runs");
    let st = child.wait().unwrap();
    let wall_s = started.elapsed().as_secs_f64();
    let owned = owned.folder(&run);
    let stderr = said + &rest.join().unwrap();
    assert!(st.success(), "sailtow run --live: {st}\n{stderr}");
    assert!(
        c.status.success(),
        "{WEBSOCKETS_PY} client failed\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&c.stdout),
        String::from_utf8_lossy(&c.stderr)
    );
    let got: Value = serde_json::from_slice(&c.stdout).expect("the client prints JSON");
    assert_eq!(got["server"], "sailtow", "{got}");
    assert_eq!(got["closed_by"], "server", "the server closes the connections at the end: {got}");

    // Every channel of the run is advertised and delivers.
    let mut topics: Vec<String> = vec!["/formation/poses".into()];
    for i in 0..3 {
        for t in ["state", "control", "sensed_state", "commanded_control"] {
            topics.push(format!("/sail/{i}/{t}"));
        }
    }
    topics.extend(["/events", "/faults", "/supervision", "/latency/intervals", "/latency/histogram"].map(String::from));
    let channels: Vec<&str> =
        got["channels"].as_array().unwrap().iter().map(|c| c["topic"].as_str().unwrap()).collect();
    for t in &topics {
        assert!(channels.contains(&t.as_str()), "{t} was not advertised: {channels:?}");
        assert!(got["counts"][t].as_u64().unwrap_or(0) > 0, "no message on {t}: {}", got["counts"]);
    }
    let poses = got["channels"].as_array().unwrap().iter().find(|c| c["topic"] == "/formation/poses").unwrap();
    assert_eq!(poses["schema_name"], "foxglove.PosesInFrame");
    assert_eq!((poses["schema_encoding"].as_str(), poses["encoding"].as_str()), (Some("jsonschema"), Some("json")));

    // What the client got is what was recorded: the first and the last
    // message of every topic is one of run.mcap's on that topic, at the
    // same log time (a control is "applied" live; run.mcap knows which is
    // the final row).
    let rec = recorded(&run);
    for t in &topics {
        for which in ["first", "last"] {
            let m = &got[which][t];
            let ns = m["log_time_ns"].as_u64().unwrap();
            let mut msg = m["message"].clone();
            let found = rec[t].iter().any(|(r_ns, r)| {
                let mut r = r.clone();
                if t.ends_with("/control") {
                    r["row"] = Value::from("applied");
                }
                *r_ns == ns && r == msg
            });
            if !found {
                msg["note"] = Value::from("not in run.mcap");
            }
            assert!(found, "{which} {t} message is not in run.mcap: {msg}");
        }
    }

    // The rate: at most one message per channel per 1/60 s period.
    let live: Value = serde_json::from_str(&std::fs::read_to_string(run.join("live.json")).unwrap()).unwrap();
    assert!(live["clients_max"].as_u64().unwrap() >= 1, "{live}");
    let periods = (wall_s * 60.0).ceil() as u64 + 1;
    for (t, n) in live["published"].as_object().unwrap() {
        let n = n.as_u64().unwrap();
        assert!(n <= periods, "{t}: {n} messages in {wall_s:.2} s is above 60 Hz");
        let seen = got["counts"][t].as_u64().unwrap_or(0);
        assert!(seen <= n, "{t}: the client saw {seen} of {n} published");
    }
    assert_eq!(live["errors"], Value::Array(vec![]), "{live}");
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn a_live_address_that_cannot_be_served_exits_2_naming_it() {
    let d = scratch("live-bad");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let in_use = format!("127.0.0.1:{port}");
    for (addr, says) in [
        (in_use.as_str(), "cannot listen there"),
        ("192.0.2.1:8765", "cannot listen there"),
        ("localhost:8765", "must be an IP address and a port"),
        ("127.0.0.1", "must be an IP address and a port"),
        ("127.0.0.1:65536", "must be an IP address and a port"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sailtow"))
            .args(["sim", "--quiet", "--out"])
            .arg(d.join("sim"))
            .args(["--live", addr])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--live {addr}: {e}");
        assert!(e.contains("--live") && e.contains(says), "--live {addr}: {e}");
    }
    let o = Command::new(env!("CARGO_BIN_EXE_sailtow")).args(["sim", "--live-wait-s", "5"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "--live-wait-s needs --live");
    drop(taken);
    std::fs::remove_dir_all(d).unwrap();
}
