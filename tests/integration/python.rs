//! A foreign-language sail: `examples/python/sail_controller.py` (the
//! iceoryx2 Python package from PyPI) plays sail 3 in a lockstep run with
//! the Rust plant and five Rust sails, and the run matches `sailtow sim`,
//! with and without injected timing faults (which it draws for itself,
//! bit for bit as the Rust injector does).
//!
//! The test installs what it needs: a venv under `target/pyvenv` with
//! `iceoryx2==0.10.0` from PyPI. Without python3 or without PyPI it fails
//! with a message saying so; it never skips.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, scratch};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const IOX2_PY: &str = "iceoryx2==0.10.0";
const SETS: [&str; 2] = ["loop.mode=lockstep", "run.duration_s=600"];
const TICKS: u64 = 600;
const PY_SAIL: usize = 3;
const N_SAILS: usize = 6;
const RUN_TIMEOUT: Duration = Duration::from_secs(120);

fn manifest_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn output_text(o: &std::process::Output) -> String {
    format!("stdout:\n{}\nstderr:\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `python -c` in the venv: is iceoryx2 0.10.0 importable?
fn iceoryx2_importable(python: &Path) -> bool {
    Command::new(python)
        .args(["-c", "import importlib.metadata as m, iceoryx2; v = m.version('iceoryx2'); assert v == '0.10.0', v"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The venv's python, with iceoryx2 0.10.0 installed (made on first use,
/// once: the tests of this file run in parallel threads, and one must not
/// see a half-made venv while another makes it).
fn python_with_iceoryx2() -> PathBuf {
    static MADE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _made = MADE.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let venv = manifest_dir().join("target").join("pyvenv");
    let python = venv.join("bin").join("python");
    if !python.exists() {
        let _ = std::fs::remove_dir_all(&venv);
        let o = Command::new("python3").arg("-m").arg("venv").arg(&venv).output().unwrap_or_else(|e| {
            panic!("this test needs python3 (>= 3.11) on PATH to make a venv at {}: {e}", venv.display())
        });
        assert!(o.status.success(), "python3 -m venv {} failed\n{}", venv.display(), output_text(&o));
    }
    if !iceoryx2_importable(&python) {
        let o = Command::new(&python)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "--timeout", "30", IOX2_PY])
            .output()
            .expect("the venv's pip runs");
        assert!(
            o.status.success(),
            "could not pip install {IOX2_PY} into {} (is PyPI reachable from here?)\n{}",
            venv.display(),
            output_text(&o)
        );
        assert!(iceoryx2_importable(&python), "{IOX2_PY} was installed into {} but does not import", venv.display());
    }
    python
}

/// Child processes that are killed if the test panics.
struct Procs {
    dir: PathBuf,
    procs: Vec<(String, Child, Option<ExitStatus>)>,
}

impl Procs {
    fn spawn(&mut self, name: &str, cmd: &mut Command) {
        let log = File::create(self.dir.join(format!("{name}.log"))).expect("log file");
        let err = log.try_clone().expect("log file");
        let child = cmd
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name} ({cmd:?}): {e}"));
        self.procs.push((name.to_string(), child, None));
    }

    fn logs(&self) -> String {
        self.procs
            .iter()
            .map(|(name, _, st)| {
                let log = std::fs::read_to_string(self.dir.join(format!("{name}.log"))).unwrap_or_default();
                format!("--- {name} ({st:?}):\n{log}")
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Wait for every process; kill them all and fail after `timeout`.
    fn wait_all(&mut self, timeout: Duration) -> Duration {
        let t0 = Instant::now();
        loop {
            for (name, child, st) in &mut self.procs {
                if st.is_none() {
                    *st = child.try_wait().unwrap_or_else(|e| panic!("wait for {name}: {e}"));
                }
            }
            if self.procs.iter().all(|(_, _, st)| st.is_some()) {
                return t0.elapsed();
            }
            if t0.elapsed() > timeout {
                self.kill_all();
                panic!("the run did not finish within {timeout:?}; every process was killed\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn kill_all(&mut self) {
        for (_, child, st) in &mut self.procs {
            if st.is_none() {
                let _ = child.kill();
                *st = child.wait().ok();
            }
        }
    }

    fn status(&self, name: &str) -> ExitStatus {
        self.procs.iter().find(|(n, _, _)| n == name).and_then(|(_, _, st)| *st).expect("process waited for")
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        self.kill_all();
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).expect("summary.json parses")
}

/// trajectory.csv as (t_s, sail, [x, y, z]) rows.
fn positions(dir: &Path) -> Vec<(String, String, [f64; 3])> {
    let t = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv written");
    let mut lines = t.lines();
    assert!(lines.next().expect("a header").starts_with("t_s,sail,x_m,y_m,z_m,"), "{}", dir.display());
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let num = |k: usize| c[k].parse::<f64>().unwrap_or_else(|e| panic!("{l}: column {k}: {e}"));
            (c[0].to_string(), c[1].to_string(), [num(2), num(3), num(4)])
        })
        .collect()
}

#[test]
fn python_sail_plays_sail_3_in_lockstep_and_matches_sim() {
    let s = lockstep_run_with_a_python_sail("python", &[]);
    assert_eq!(s["counts"]["complete"], TICKS, "{s}");
    assert_eq!(s["round_trip_per_sail"][PY_SAIL]["count"], TICKS, "{s}");
}

/// Timing faults on every sail, the Python one included: it draws its own
/// (as the Rust sails do), so the plant never discards an answer it did not
/// expect, and the run still matches `sailtow sim` with the same faults.
#[test]
fn python_sail_draws_its_own_timing_faults_and_still_matches_sim() {
    let faults = [
        "faults.delay=\"uniform\"",
        "faults.delay_us=20.0",
        "faults.delay_max_us=200.0",
        "faults.drop_probability=0.05",
        "noise.dropout=0.03",
        "faults.freeze_sails=[3]",
        "faults.freeze_at_tick=100",
        "faults.freeze_ticks=25",
    ];
    let s = lockstep_run_with_a_python_sail("python-faults", &faults);
    assert_eq!(s["counts"]["injected_but_answered"], 0, "an injected silence was answered anyway: {s}");
    let silent_py = s["counts"]["injected_silent_per_sail"][PY_SAIL].as_u64().unwrap();
    assert!(silent_py >= 25, "sail {PY_SAIL} was silent on {silent_py} ticks (the freeze alone is 25): {s}");
    assert!(s["injected"]["delay"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(
        s["round_trip_per_sail"][PY_SAIL]["count"].as_u64().unwrap() + silent_py,
        TICKS,
        "every tick sail {PY_SAIL} either answered or was meant to be silent: {s}"
    );
}

/// A lockstep run of the plant, five Rust sails and the Python sail 3,
/// every process with `SETS` and `extra`; checks that every process exits 0,
/// every tick ran, the trajectory matches `sailtow sim` with the same sets
/// and nothing is left in /dev/shm. Returns the run's summary.json.
fn lockstep_run_with_a_python_sail(name: &str, extra: &[&str]) -> serde_json::Value {
    let python = python_with_iceoryx2();
    let script = manifest_dir().join("examples/python/sail_controller.py");
    assert!(script.exists(), "{} is missing", script.display());
    let _g = ipc_lock();
    let d = scratch(name);
    let (run_dir, sim_dir) = (d.join("run"), d.join("sim"));
    // The Python sail runs in a folder with an iceoryx2 config file that
    // would hide every service: it must use the built-in defaults.
    let py_cwd = d.join("pycwd");
    std::fs::create_dir_all(py_cwd.join("config")).unwrap();
    std::fs::write(py_cwd.join("config/iceoryx2.toml"), "[global]\nprefix = \"poison_\"\n").unwrap();

    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    let run_id = format!("py-{}-{nanos}", std::process::id());
    let owned = Owned::new().run(&run_id);
    let bin = Path::new(env!("CARGO_BIN_EXE_sailtow"));
    let with_sets = |c: &mut Command| {
        for s in SETS.iter().chain(extra) {
            c.args(["--set", s]);
        }
        c.args(["--run-id", &run_id]);
    };
    let mut procs = Procs { dir: d.clone(), procs: Vec::new() };
    let mut plant = Command::new(bin.with_file_name("sailtow-plant"));
    with_sets(&mut plant);
    procs.spawn("plant", plant.arg("--out").arg(&run_dir));
    for i in (0..N_SAILS).filter(|&i| i != PY_SAIL) {
        let mut sail = Command::new(bin.with_file_name("sailtow-sail"));
        with_sets(&mut sail);
        procs.spawn(&format!("sail{i}"), sail.args(["--sail", &i.to_string()]));
    }
    let mut py = Command::new(&python);
    py.current_dir(&py_cwd).arg(&script).args(["--run-id", &run_id, "--sail", &PY_SAIL.to_string()]);
    for s in extra {
        py.args(["--set", s]);
    }
    procs.spawn("python", &mut py);
    let took = procs.wait_all(RUN_TIMEOUT);
    eprintln!("lockstep run with a Python sail: {TICKS} ticks in {took:?}");

    assert!(procs.status("plant").success(), "the plant failed\n{}", procs.logs());
    assert!(procs.status("python").success(), "the Python sail failed\n{}", procs.logs());
    for i in (0..N_SAILS).filter(|&i| i != PY_SAIL) {
        assert!(procs.status(&format!("sail{i}")).success(), "sail {i} failed\n{}", procs.logs());
    }
    let s = summary(&run_dir);
    assert_eq!(s["counts"]["ticks"], TICKS, "{s}");

    let mut sim = Command::new(bin);
    sim.arg("sim");
    for set in SETS.iter().chain(extra) {
        sim.args(["--set", set]);
    }
    let o = sim.arg("--out").arg(&sim_dir).arg("--quiet").output().expect("sailtow sim runs");
    assert!(o.status.success(), "sailtow sim failed\n{}", output_text(&o));
    // The Python law is written in the Rust code's order and both use
    // glibc's libm: the trajectory hashes were bit-identical when this test
    // was written (printed below). Closeness is what is asserted.
    let (h_run, h_sim) = (&s["trajectory_hash"], &summary(&sim_dir)["trajectory_hash"]);
    eprintln!("trajectory hash: run {h_run}, sim {h_sim}, bit-identical: {}", h_run == h_sim);
    let (a, b) = (positions(&run_dir), positions(&sim_dir));
    assert_eq!(a.len(), b.len(), "trajectory.csv rows: run {} sim {}", a.len(), b.len());
    assert!(a.len() >= N_SAILS * 2, "too few rows: {}", a.len());
    let mut worst = 0.0f64;
    for (ra, rb) in a.iter().zip(&b) {
        assert_eq!((&ra.0, &ra.1), (&rb.0, &rb.1), "rows out of step");
        for k in 0..3 {
            let e = (ra.2[k] - rb.2[k]).abs();
            worst = worst.max(e);
            assert!(
                e <= 1e-6,
                "t = {} s, sail {}, axis {k}: run {} sim {} (|Δ| = {e} m)",
                ra.0,
                ra.1,
                ra.2[k],
                rb.2[k]
            );
        }
    }
    eprintln!("largest position difference run vs sim: {worst} m over {} rows", a.len());

    let owned = procs.procs.iter().fold(owned, |o, (_, child, _)| o.pid(child.id()));
    assert_no_leftovers(&owned);
    let poisoned: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|r| r.filter_map(Result::ok).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    let poisoned: Vec<&String> = poisoned.iter().filter(|n| n.starts_with("poison_")).collect();
    assert!(poisoned.is_empty(), "the Python sail read the config file in its working directory: {poisoned:?}");
    drop(procs);
    std::fs::remove_dir_all(d).unwrap();
    s
}

/// The Python sail's fault draws (its port of src/rng.rs and
/// `Injector::sail_fault`) equal the Rust injector's, bit for bit, for every
/// sail over 2,000 ticks with every kind of timing fault on.
#[test]
fn python_fault_draws_equal_the_rust_injectors() {
    let python = python_with_iceoryx2();
    let sets = [
        "faults.delay=\"lognormal\"",
        "faults.delay_us=150.0",
        "faults.delay_log_sigma=0.7",
        "faults.delay_sails=[0,3,5]",
        "faults.drop_probability=0.08",
        "faults.seed=99",
        "noise.dropout=0.04",
        "noise.dropout_per_sail=[0.5,0.0,0.04,0.1,0.04,0.2]",
        "noise.seed=1234567890123456789",
        "faults.freeze_sails=[1,3]",
        "faults.freeze_at_tick=700",
        "faults.freeze_ticks=40",
        "faults.crash_sails=[4]",
        "faults.crash_at_tick=1500",
    ];
    let n = 6;
    let ticks = 2000u64;
    let code = format!(
        "import json, sys\n\
         sys.path.insert(0, {dir:?})\n\
         import sail_controller as sc\n\
         f = sc.Faults.from_scenario(sc.load_scenario(None, json.loads(sys.argv[1])))\n\
         print(json.dumps([[list(f.sail_fault(k, i)) + [f.crash_due(k, i)] for i in range({n})] for k in range({ticks})]))\n",
        dir = manifest_dir().join("examples/python").display().to_string()
    );
    let o = Command::new(&python)
        .args(["-c", &code, &serde_json::to_string(&sets).unwrap()])
        .output()
        .expect("python runs");
    assert!(o.status.success(), "the Python draws failed\n{}", output_text(&o));
    let py: Vec<Vec<(String, u64, bool)>> = serde_json::from_slice(&o.stdout).expect("a JSON table of draws");
    let sets: Vec<String> = sets.iter().map(ToString::to_string).collect();
    let scenario =
        sailtow::scenario::parse_with_overrides(sailtow::scenario::DEFAULT_SCENARIO_TOML, "loose", &sets).unwrap();
    let inj = sailtow::inject::Injector::new(&scenario);
    let mut kinds = std::collections::BTreeMap::<&str, u64>::new();
    assert_eq!(py.len() as u64, ticks, "one row of draws per tick");
    for (k, row) in (0..ticks).zip(&py) {
        assert_eq!(row.len(), n, "tick {k}: one draw per sail");
        for (i, (py_kind, py_delay, py_crash_due)) in row.iter().enumerate() {
            let rust = inj.sail_fault(k, i);
            let (kind, delay_ns) = match rust {
                sailtow::inject::SailFault::Answer { delay_ns } => ("answer", delay_ns),
                f => (f.kind(), 0),
            };
            *kinds.entry(rust.kind()).or_default() += 1;
            assert_eq!((py_kind.as_str(), *py_delay), (kind, delay_ns), "tick {k}, sail {i}");
            assert_eq!((*py_crash_due, inj.crash_due(k, i)), (i == 4 && k >= 1500, i == 4 && k >= 1500));
        }
    }
    eprintln!("draws compared, by kind: {kinds:?}");
    for kind in ["none", "delay", "dropout", "drop_reply", "freeze", "crash"] {
        assert!(kinds.get(kind).is_some_and(|c| *c > 0), "no '{kind}' among the draws: {kinds:?}");
    }
}
