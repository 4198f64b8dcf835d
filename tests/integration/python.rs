//! A foreign-language sail: `examples/python/sail_controller.py` (the
//! iceoryx2 Python package from PyPI), written from docs/CONTROLLERS.md,
//! plays sail 3 in a lockstep run with the Rust plant and five Rust sails,
//! and the run equals `sailtow sim` bit for bit (trajectory hash and
//! trajectory.csv): the loose example with and without injected timing
//! faults (which it draws for itself, bit for bit as the Rust injector
//! does) and with its notifications lost, and the tight example. Its
//! Kepler solver and both laws equal the Rust code's bit for bit over many
//! instants, states and scenarios, and it refuses the controllers' full
//! model.
//!
//! The test installs what it needs: a venv under `target/pyvenv` with
//! `iceoryx2==0.10.0` from PyPI (and `mcap`, for `recording`). Without python3 or without PyPI it fails
//! with a message saying so; it never skips.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, scratch};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const IOX2_PY: &str = "iceoryx2==0.10.0";
/// The Python MCAP reader the recording test reads run.mcap with.
pub const MCAP_PY: &str = "mcap==1.6.0";
/// The WebSocket client package the live-view test's client
/// (examples/python/live_client.py) uses.
pub const WEBSOCKETS_PY: &str = "websockets==15.0.1";
/// The loose runs: the embedded example, 600 ticks.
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

/// `python -c check` in the venv: does it pass (the package importable, at its version)?
fn importable(python: &Path, check: &str) -> bool {
    Command::new(python)
        .args(["-c", check])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The venv's python, with `spec` installed from PyPI unless `check`
/// passes already (made on first use, once: the tests run in parallel
/// threads, and one must not see a half-made venv while another makes
/// it, nor pip run twice at once).
fn venv_python_with(spec: &str, check: &str) -> PathBuf {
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
    if !importable(&python, check) {
        let o = Command::new(&python)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "--timeout", "30", spec])
            .output()
            .expect("the venv's pip runs");
        assert!(
            o.status.success(),
            "could not pip install {spec} into {} (is PyPI reachable from here?)\n{}",
            venv.display(),
            output_text(&o)
        );
        assert!(importable(&python, check), "{spec} was installed into {} but does not import", venv.display());
    }
    python
}

/// The venv's python, with iceoryx2 0.10.0 installed.
fn python_with_iceoryx2() -> PathBuf {
    venv_python_with(
        IOX2_PY,
        "import importlib.metadata as m, iceoryx2; v = m.version('iceoryx2'); assert v == '0.10.0', v",
    )
}

/// The venv's python, with the MCAP reader [`MCAP_PY`] installed.
pub fn python_with_mcap() -> PathBuf {
    venv_python_with(
        MCAP_PY,
        "import importlib.metadata as m, mcap.reader; v = m.version('mcap'); assert v == '1.6.0', v",
    )
}

/// The venv's python, with [`WEBSOCKETS_PY`] installed.
pub fn python_with_websockets() -> PathBuf {
    venv_python_with(
        WEBSOCKETS_PY,
        "import importlib.metadata as m, websockets.sync.client; v = m.version('websockets'); assert v == '15.0.1', v",
    )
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

/// The first line in which two trajectory.csv files differ, for the
/// failure message (None: the files are equal byte for byte).
fn first_difference(a: &str, b: &str) -> Option<String> {
    if a == b {
        return None;
    }
    let (mut la, mut lb) = (a.lines(), b.lines());
    for row in 1.. {
        match (la.next(), lb.next()) {
            (Some(x), Some(y)) if x == y => {}
            (x, y) => return Some(format!("line {row}: run {x:?}, sim {y:?}")),
        }
    }
    unreachable!()
}

/// One lockstep run with the Python sail: which scenario and for how long.
struct Lockstep<'a> {
    /// Scratch folder name and run id stem.
    name: &'a str,
    /// Scenario file, relative to the crate (None: the embedded loose example).
    scenario: Option<&'a str>,
    /// `--set`s of every process and of `sailtow sim`.
    sets: Vec<&'a str>,
    /// Ticks the run has (checked against summary.json).
    ticks: u64,
}

#[test]
fn python_sail_plays_sail_3_in_lockstep_and_matches_sim() {
    let s = lockstep_run_with_a_python_sail(&Lockstep {
        name: "python",
        scenario: None,
        sets: SETS.to_vec(),
        ticks: TICKS,
    });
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
    let sets = [SETS.as_slice(), &faults].concat();
    let s = lockstep_run_with_a_python_sail(&Lockstep { name: "python-faults", scenario: None, sets, ticks: TICKS });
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

/// The tight example (config/tight.toml: full dynamics, the sliding-mode
/// law with the paper's gains) for 400 ticks, the Python sail playing
/// sail 3: the run equals `sailtow sim` bit for bit, so the tight half of
/// docs/CONTROLLERS.md (field, field rate, f_g, sat) is followed too.
#[test]
fn python_sail_plays_a_tight_sail_in_lockstep_and_matches_sim() {
    let ticks = 400;
    let sets = vec!["loop.mode=lockstep", "loop.ticks=400", "run.output_every_s=10"];
    let s = lockstep_run_with_a_python_sail(&Lockstep {
        name: "python-tight",
        scenario: Some("config/tight.toml"),
        sets,
        ticks,
    });
    assert_eq!(s["counts"]["complete"], ticks, "{s}");
    assert_eq!(s["round_trip_per_sail"][PY_SAIL]["count"], ticks, "{s}");
}

/// `faults.lost_notify_sails = [3]`: the Python sail sends its controls
/// without notifying the plant, as `sailtow-sail` does. Its replies come
/// 2 ms after the others (an injected delay), so the plant is always
/// waiting for it and only the plant's 10 ms poll finds them: most waits
/// count as lost wake-ups. A Python sail that notified anyway counted 0
/// when this test was written (a real lost wake-up is rare: about one per
/// 100,000 ticks, docs/ICD.md). The trajectory is unchanged.
#[test]
fn python_sail_in_lost_notify_sails_sends_without_notifying_the_plant() {
    let ticks = 200;
    let sets = vec![
        "loop.mode=lockstep",
        "loop.ticks=200",
        "faults.lost_notify_sails=[3]",
        "faults.delay=\"fixed\"",
        "faults.delay_us=2000.0",
        "faults.delay_sails=[3]",
    ];
    let s = lockstep_run_with_a_python_sail(&Lockstep { name: "python-lostnotify", scenario: None, sets, ticks });
    assert_eq!(s["counts"]["complete"], ticks, "{s}");
    let lost = s["counts"]["lost_wakeups"].as_u64().unwrap();
    assert!(lost >= ticks / 2 && lost <= ticks, "lost wake-ups {lost} of {ticks} ticks: {s}");
}

/// A lockstep run of the plant, the Rust sails and the Python sail 3, every
/// process with the run's scenario and sets; checks that every process
/// exits 0, every tick ran, the run equals `sailtow sim` with the same
/// scenario and sets bit for bit (trajectory hash: every step's t, r, ṙ
/// and control bits; trajectory.csv byte for byte) and nothing is left in
/// /dev/shm. Returns the run's summary.json.
fn lockstep_run_with_a_python_sail(run: &Lockstep) -> serde_json::Value {
    let python = python_with_iceoryx2();
    let script = manifest_dir().join("examples/python/sail_controller.py");
    assert!(script.exists(), "{} is missing", script.display());
    let scenario = run.scenario.map(|p| manifest_dir().join(p));
    let n_sails = match &scenario {
        Some(p) => {
            let text = std::fs::read_to_string(p).unwrap();
            let sets: Vec<String> = run.sets.iter().map(ToString::to_string).collect();
            sailtow::scenario::parse_with_overrides(&text, "t", &sets).unwrap().sail.count
        }
        None => N_SAILS,
    };
    let _g = ipc_lock();
    let d = scratch(run.name);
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
        if let Some(p) = &scenario {
            c.arg(p);
        }
        for s in &run.sets {
            c.args(["--set", s]);
        }
    };
    let mut procs = Procs { dir: d.clone(), procs: Vec::new() };
    let mut plant = Command::new(bin.with_file_name("sailtow-plant"));
    with_sets(&mut plant);
    procs.spawn("plant", plant.args(["--run-id", &run_id]).arg("--out").arg(&run_dir));
    for i in (0..n_sails).filter(|&i| i != PY_SAIL) {
        let mut sail = Command::new(bin.with_file_name("sailtow-sail"));
        with_sets(&mut sail);
        procs.spawn(&format!("sail{i}"), sail.args(["--run-id", &run_id, "--sail", &i.to_string()]));
    }
    let mut py = Command::new(&python);
    py.current_dir(&py_cwd).arg(&script).args(["--run-id", &run_id, "--sail", &PY_SAIL.to_string()]);
    if let Some(p) = &scenario {
        py.arg("--scenario").arg(p);
    }
    for s in &run.sets {
        py.args(["--set", s]);
    }
    procs.spawn("python", &mut py);
    let took = procs.wait_all(RUN_TIMEOUT);
    eprintln!("{}: lockstep run with a Python sail: {} ticks in {took:?}", run.name, run.ticks);

    assert!(procs.status("plant").success(), "the plant failed\n{}", procs.logs());
    assert!(procs.status("python").success(), "the Python sail failed\n{}", procs.logs());
    for i in (0..n_sails).filter(|&i| i != PY_SAIL) {
        assert!(procs.status(&format!("sail{i}")).success(), "sail {i} failed\n{}", procs.logs());
    }
    let s = summary(&run_dir);
    assert_eq!(s["counts"]["ticks"], run.ticks, "{s}");

    let mut sim = Command::new(bin);
    sim.arg("sim");
    with_sets(&mut sim);
    let o = sim.arg("--out").arg(&sim_dir).arg("--quiet").output().expect("sailtow sim runs");
    assert!(o.status.success(), "sailtow sim failed\n{}", output_text(&o));
    // Bit for bit: docs/CONTROLLERS.md is followed step by step and both
    // languages use this host's glibc libm.
    let (h_run, h_sim) = (&s["trajectory_hash"], &summary(&sim_dir)["trajectory_hash"]);
    let read = |dir: &Path| std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv written");
    let (a, b) = (read(&run_dir), read(&sim_dir));
    assert!(a.lines().count() > 2 * n_sails, "too few rows in {}", run_dir.display());
    assert_eq!(first_difference(&a, &b), None, "trajectory.csv: the run with a Python sail differs from sim");
    assert_eq!(h_run, h_sim, "trajectory hash: the run with a Python sail differs from sim");
    eprintln!("{}: trajectory hash {h_run} equals sim's; trajectory.csv equal byte for byte", run.name);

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

/// The Python sail's port of docs/CONTROLLERS.md §3 (the Kepler solver)
/// and §4–§6 (a_s(t) and both laws) against the Rust code, bit for bit and
/// without iceoryx2 between them: E, sin E and cos E over a grid of mean
/// anomalies (both starting values, wound and negative M), and every
/// sail's control at many instants (up to 30 years: M wraps often) and
/// sensed states, for the loose law (both avoidance rules, near pairs
/// included) and the tight law (the paper's b and eq 41's, p = 2 and not,
/// sat and sign, inside and outside the boundary layer), on orbits from
/// e = 0 to e = 0.9.
#[test]
fn python_kepler_solver_and_laws_equal_the_rust_code_bit_for_bit() {
    use sailtow::control::{Controller, FormationController};
    use sailtow::model::SailState;
    use sailtow::model::kepler::eccentric_sin_cos_from_mean;
    use serde_json::json;

    let python = python_with_iceoryx2();
    let mut rng = sailtow::rng::Rng::new(17);

    // §3 alone: (M, e) → (E, sin E, cos E).
    let mut kepler: Vec<(f64, f64)> = Vec::new();
    for e in [0.0, 0.01, 0.19104, 0.5, 0.79, 0.8, 0.95, 0.99] {
        for k in 0..400 {
            let m = -60.0 + 0.3 * f64::from(k) + 0.1 * rng.uniform();
            kepler.push((m, e));
        }
        for _ in 0..100 {
            kepler.push((rng.uniform_in(-1e4, 1e4), e));
        }
    }

    // §4–§6: scenarios (scenario file, sets) and sensed states.
    let cases: [(Option<&str>, &[&str]); 6] = [
        (None, &[]),
        (None, &["controller.loose.rule=upper", "mission.e=0.9", "mission.f0_deg=200.0", "sail.count=9"]),
        (Some("config/tight.toml"), &[]),
        (
            Some("config/tight.toml"),
            &["controller.tight.b=consistent", "mission.f0_deg=123.4", "sail.count=8", "orbit.rho0_m=206.4"],
        ),
        (
            Some("config/tight.toml"),
            &["controller.tight.p=1.5", "controller.tight.phi=0.0", "mission.e=0.0", "sail.gamma_deg=30.0"],
        ),
        (Some("config/tight.toml"), &["controller.tight.p=1.0", "mission.e=0.6", "orbit.rho0_m=300.0", "sail.count=4"]),
    ];
    let bits3 = |v: &nalgebra::Vector3<f64>| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
    let mut inputs = Vec::new();
    let mut setups = Vec::new();
    for (file, sets) in cases {
        let text = match file {
            Some(p) => std::fs::read_to_string(manifest_dir().join(p)).unwrap(),
            None => sailtow::scenario::DEFAULT_SCENARIO_TOML.to_string(),
        };
        let owned: Vec<String> = sets.iter().map(ToString::to_string).collect();
        let scenario = sailtow::scenario::parse_with_overrides(&text, "t", &owned).unwrap();
        let setup = sailtow::sim::Setup::from_scenario(&scenario);
        let mut samples = Vec::new();
        for k in 0..150 {
            // Instants k·dt-like and anywhere in 30 years.
            let t = if k < 20 { f64::from(k) } else { (rng.uniform() * 9.5e8).round() + 0.25 * f64::from(k % 4) };
            // Sensed states: targets plus up to 80 m (neighbours 206 m
            // apart come within L = 100 m), slow or fast; for the tight law
            // every third sample moves each sail at its desired velocity
            // to within 5e-4 m/s, inside the boundary layer φ = 1e-3 m/s.
            let v_scale = if k % 2 == 0 { 1e-4 } else { 5e-2 };
            let mut states: Vec<SailState> = setup
                .targets
                .iter()
                .map(|xi| {
                    let o = rng.in_ball(80.0);
                    let v = rng.in_ball(v_scale);
                    SailState { r_m: xi + nalgebra::Vector3::from(o), v_m_s: nalgebra::Vector3::from(v) }
                })
                .collect();
            if let FormationController::Tight(l) = &setup.controller
                && k % 3 == 2
            {
                let r: Vec<_> = states.iter().map(|s| s.r_m).collect();
                for (i, s) in states.iter_mut().enumerate() {
                    s.v_m_s = l.gains.field(&l.targets, i, &r) + nalgebra::Vector3::from(rng.in_ball(5e-4));
                }
            }
            samples.push((t, states));
        }
        inputs.push(json!({
            "scenario": file.map(|p| manifest_dir().join(p).display().to_string()),
            "sets": sets,
            "samples": samples.iter().map(|(t, st)| json!({
                "t": t.to_bits(),
                "pos": st.iter().map(|s| bits3(&s.r_m)).collect::<Vec<_>>(),
                "vel": st.iter().map(|s| bits3(&s.v_m_s)).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        }));
        setups.push((setup, samples));
    }
    let request = json!({
        "kepler": kepler.iter().map(|(m, e)| [m.to_bits(), e.to_bits()]).collect::<Vec<_>>(),
        "cases": inputs,
    });
    let code = format!(
        "import json, struct, sys\n\
         sys.path.insert(0, {dir:?})\n\
         import sail_controller as sc\n\
         f = lambda b: struct.unpack('<d', struct.pack('<Q', b))[0]\n\
         b = lambda x: struct.unpack('<Q', struct.pack('<d', x))[0]\n\
         req = json.load(sys.stdin)\n\
         kep = [[b(x) for x in sc.eccentric_sin_cos_from_mean(f(m), f(e))] for m, e in req['kepler']]\n\
         out = []\n\
         for c in req['cases']:\n\
         \x20   law = sc.make_law(sc.load_scenario(c['scenario'], c['sets']))\n\
         \x20   rows = []\n\
         \x20   for s in c['samples']:\n\
         \x20       pos = [[f(x) for x in p] for p in s['pos']]\n\
         \x20       vel = [[f(x) for x in v] for v in s['vel']]\n\
         \x20       n = len(pos)\n\
         \x20       u = sc.controls(law, f(s['t']), list(range(n)), n, pos, vel)\n\
         \x20       rows.append([[b(x) for x in ui] for ui in u])\n\
         \x20   out.append(rows)\n\
         print(json.dumps({{'kepler': kep, 'cases': out}}))\n",
        dir = manifest_dir().join("examples/python").display().to_string()
    );
    let mut child = Command::new(&python)
        .args(["-c", &code])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python runs");
    let body = serde_json::to_vec(&request).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || std::io::Write::write_all(&mut stdin, &body));
    let o = child.wait_with_output().expect("python runs");
    writer.join().unwrap().expect("the request was written");
    assert!(o.status.success(), "the Python laws failed\n{}", output_text(&o));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON answer");

    let u64s =
        |v: &serde_json::Value| -> Vec<u64> { v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect() };
    let py_kepler = py["kepler"].as_array().unwrap();
    assert_eq!(py_kepler.len(), kepler.len());
    let mut bad = Vec::new();
    for ((m, e), p) in kepler.iter().zip(py_kepler) {
        let (ea, s, c) = eccentric_sin_cos_from_mean(*m, *e);
        if u64s(p) != [ea.to_bits(), s.to_bits(), c.to_bits()] {
            bad.push(format!("kepler M = {m:e}, e = {e}: Rust ({ea:e}, {s:e}, {c:e}), Python {p}"));
        }
    }
    let (mut avoided, mut linear, mut compared) = (0, 0, 0);
    for (case, ((setup, samples), rows)) in setups.iter().zip(py["cases"].as_array().unwrap()).enumerate() {
        let rows = rows.as_array().unwrap();
        assert_eq!(rows.len(), samples.len(), "case {case}: one row per sample");
        for ((t, states), row) in samples.iter().zip(rows) {
            let ctx = setup.controller.context(*t);
            for (i, p) in row.as_array().unwrap().iter().enumerate() {
                let u = setup.controller.control(&ctx, i, states);
                compared += 1;
                if u64s(p) != bits3(&u) {
                    bad.push(format!("case {case} t = {t} sail {i}: Rust {u:?}, Python {p}"));
                }
                match &setup.controller {
                    FormationController::Loose(l) => avoided += usize::from(l.avoidance_m_s2(i, states) > 0.0),
                    FormationController::Tight(l) => {
                        let sigma = l.sigma(i, states);
                        linear += usize::from(l.phi > 0.0 && sigma.iter().any(|x| x.abs() < l.phi));
                    }
                }
            }
        }
    }
    eprintln!(
        "compared {} Kepler solves and {compared} controls ({avoided} loose with avoidance, {linear} tight inside \
         the boundary layer): {} differ",
        kepler.len(),
        bad.len()
    );
    assert!(bad.is_empty(), "{} of the Python results differ from the Rust code's:\n{}", bad.len(), bad.join("\n"));
    assert!(
        avoided > 0 && linear > 0,
        "the samples never reached avoidance ({avoided}) or sat's linear part ({linear})"
    );
}

/// The Python sail implements the controllers' simplified model only
/// (docs/CONTROLLERS.md §8): `controller.model` set to anything else is a
/// bad scenario, refused with exit status 2 and a message naming the key,
/// the value and what it supports, before it looks for a plant (which
/// would end in status 4 after `loop.connect_timeout_s`). "simplified"
/// is accepted: with no plant that run ends in status 4.
#[test]
fn python_sail_refuses_controller_model_full_with_status_2() {
    let python = python_with_iceoryx2();
    let script = manifest_dir().join("examples/python/sail_controller.py");
    let _g = ipc_lock();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    let run_id = format!("pymodel-{}-{nanos}", std::process::id());
    let mut owned = Owned::new().run(&run_id);
    let mut run = |sets: &[&str]| {
        let mut c = Command::new(&python);
        c.arg(&script).args(["--run-id", &run_id, "--sail", "0", "--set", "loop.connect_timeout_s=0.5"]);
        for s in sets {
            c.args(["--set", s]);
        }
        let child = c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("python runs");
        owned = std::mem::take(&mut owned).pid(child.id());
        child.wait_with_output().expect("python runs")
    };
    for sets in [["controller.model=full"].as_slice(), &["controller.model=\"full\"", "controller.kind=tight"]] {
        let o = run(sets);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}\n{}", output_text(&o));
        for needle in ["controller.model", "'full'", "\"simplified\""] {
            assert!(err.contains(needle), "{sets:?}: the message does not name {needle}: {err}");
        }
    }
    let o = run(&["controller.model=simplified"]);
    assert_eq!(o.status.code(), Some(4), "controller.model = simplified is accepted\n{}", output_text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("did not appear"), "{}", output_text(&o));
    assert_no_leftovers(&owned);
}

/// `sailtow run --external-sails 3`: the orchestrator starts the plant and
/// sails 0–2, 4, 5, and says on standard error how to start sail 3; the
/// Python sail, started with exactly the arguments it printed, plays it,
/// and the lockstep run equals `sailtow sim` bit for bit.
#[test]
fn run_with_an_external_sail_prints_its_command_and_the_python_sail_in_the_slot_matches_sim() {
    use std::io::{BufRead, BufReader};
    let python = python_with_iceoryx2();
    let _g = ipc_lock();
    let d = scratch("external");
    let (run_dir, sim_dir) = (d.join("run"), d.join("sim"));
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    let run_id = format!("ext-{}-{nanos}", std::process::id());
    let owned = Owned::new().run(&run_id);
    let bin = Path::new(env!("CARGO_BIN_EXE_sailtow"));
    let sets: Vec<&str> = SETS.iter().flat_map(|s| ["--set", s]).collect();
    let mut run = Command::new(bin)
        .arg("run")
        .args(&sets)
        .args(["--run-id", &run_id, "--quiet", "--external-sails", "3", "--out"])
        .arg(&run_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sailtow run starts");
    let mut err = BufReader::new(run.stderr.take().unwrap());
    let mut printed = String::new();
    let py_line = loop {
        let mut line = String::new();
        let n = err.read_line(&mut line).unwrap();
        assert!(n > 0, "sailtow run ended without saying how to start sail 3:\n{printed}");
        printed.push_str(&line);
        if let Some(rest) = line.trim().strip_prefix("python3 ") {
            break rest.to_owned();
        }
    };
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    assert!(printed.contains(&format!("run id {run_id}")), "{printed}");
    assert!(printed.contains("within 20 s (loop.connect_timeout_s)"), "{printed}");
    let args: Vec<&str> = py_line.split_whitespace().collect();
    assert_eq!(args[0], "examples/python/sail_controller.py", "{printed}");
    assert!(py_line.ends_with(&format!("--run-id {run_id} --sail 3")), "{printed}");
    let py = Command::new(&python).current_dir(manifest_dir()).args(&args).output().expect("the Python sail runs");
    assert!(py.status.success(), "the Python sail failed\n{}", output_text(&py));
    let st = run.wait().unwrap();
    let printed = printed + &rest.join().unwrap();
    assert!(st.success(), "sailtow run failed: {st}\n{printed}");
    let s = summary(&run_dir);
    assert_eq!(s["counts"]["ticks"], TICKS, "{s}");
    assert_eq!(s["counts"]["complete"], TICKS, "{s}");
    assert_eq!(s["round_trip_per_sail"][PY_SAIL]["count"], TICKS, "{s}");
    let o = Command::new(bin).arg("sim").args(&sets).arg("--out").arg(&sim_dir).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "sailtow sim failed\n{}", output_text(&o));
    assert_eq!(
        s["trajectory_hash"],
        summary(&sim_dir)["trajectory_hash"],
        "the run with an external sail differs from sim"
    );
    assert_no_leftovers(&owned.folder(&run_dir));
    std::fs::remove_dir_all(d).unwrap();
}
