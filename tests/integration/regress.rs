//! Golden regression tests (`regress_*`, STYLE rule 11): the trajectory
//! hash and the key figures of summary.json for the shipped examples,
//! pinned in `tests/data/regress/<case>.json`, one file per case.
//!
//! The other tests check that the modes agree (lockstep = sim, replay =
//! recording). Those checks still pass when a change moves sim and plant
//! together. These tests catch that case: any change of a pinned figure
//! fails, and the message names each key with its pinned and its new
//! value. The runs are bit-deterministic and summary.json is read back
//! exactly (serde_json's `float_roundtrip`), so hashes, counts and floats
//! are all compared exactly.
//!
//! Only deterministic figures are pinned: the formation metrics, the hash
//! and, in lockstep, the loop's counts of ticks, controls and injected
//! events. Timing is never pinned: latencies, rates, wall time,
//! `counts.stalls`, `counts.max_stall_us`, `counts.republished` (how long
//! a restarted sail took to subscribe), `dead_nodes_cleaned`, run ids.
//!
//! `SAILTOW_REGEN=1 cargo test --test integration regress_` writes the files
//! instead of comparing. That is right only when a change deliberately
//! alters the physics, the integrator or the injection draws; the README,
//! "Golden regression tests", says when.

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, sailtow, scratch};
use serde_json::{Map, Value};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The one command that rewrites every golden file.
const REGEN_COMMAND: &str = "SAILTOW_REGEN=1 cargo test --test integration regress_";

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn regenerating() -> bool {
    std::env::var("SAILTOW_REGEN").is_ok_and(|v| v == "1")
}

/// Figures of `sailtow sim`'s summary.json (top level).
const SIM_PINS: &[&str] = &[
    "trajectory_hash",
    "steps",
    "sails",
    "tight_b",
    "min_pair_distance_m",
    "min_pair_distance_t_s",
    "min_pair",
    "avoidance_triggers",
    "close_approaches",
    "dv_ctrl_m_s",
    "propellant_kg",
    "final_altitude_error_m",
    "final_radius_m",
    "final_radius_per_sail_m",
    "max_target_error_m",
    "converged_after_s",
    "min_asteroid_distance_m",
];

/// Figures of a lockstep `sailtow run`'s summary.json: the formation (a
/// whole object) and the counts that do not depend on timing.
const LOCKSTEP_PINS: &[&str] = &[
    "trajectory_hash",
    "mode",
    "interrupted",
    "ticks_planned",
    "formation",
    "counts.ticks",
    "counts.complete",
    "counts.incomplete",
    "counts.missed",
    "counts.late_per_sail",
    "counts.lost_per_sail",
    "counts.stale",
    "counts.stale_per_sail",
    "counts.duplicate",
    "counts.wrong_tick",
    "counts.wrong_sail",
    "counts.rejected",
    "counts.injected_silent_per_sail",
    "counts.injected_but_answered",
    "counts.saturated_per_sail",
    "counts.replay_late_applied",
    "counts.replay_discarded",
    "injected",
    "restarts",
    "process_failures",
];

/// The comparison with the injection-free lockstep baseline (runs with
/// injection only); its free text `what` is left out.
const BASELINE_PINS: &[&str] = &[
    "baseline.baseline_trajectory_hash",
    "baseline.min_pair_distance_m",
    "baseline.max_target_error_m",
    "baseline.final_altitude_error_m",
    "baseline.avoidance_triggers",
    "baseline.dv_total_m_s",
];

/// The loose example over 50,000 s: its drift brings five avoidance
/// triggers and a close approach in that time.
const LOOSE_SIM: &[&str] = &["run.duration_s=50000"];
/// 15,000 ticks: long enough for the first avoidance trigger (t = 14108 s).
const LOOSE_LOCKSTEP: &[&str] = &["loop.mode=lockstep", "run.duration_s=15000"];
/// Two hours of the tight example: sails 0 and 5 trigger avoidance (602 s),
/// come within 50 m (741 s) and 12.6 m (825 s), then the paper's b settles
/// the ring at 226.57 m.
const TIGHT_SIM: &[&str] = &["run.duration_s=7200"];
/// 12,500 ticks of the rehearsal, every injector as config/rehearsal.toml
/// sets it: noise and dropout, actuator noise and saturation, the f_p
/// random walk and model errors, dropped replies, sail 3's freeze at tick
/// 5000 and sail 5's crash at tick 12000 (delay and clock jitter are
/// timing: they count in lockstep but move no bit).
const REHEARSAL_SIM: &[&str] = &["run.duration_s=12500"];
const REHEARSAL_LOCKSTEP: &[&str] = &["loop.mode=lockstep", "run.duration_s=12500"];

/// One golden case: a command, a scenario file, overrides, what to pin.
struct Case {
    /// File stem under tests/data/regress.
    name: &'static str,
    /// `sim` or `run`.
    command: &'static str,
    /// Scenario file, relative to the package root.
    scenario: &'static str,
    sets: &'static [&'static str],
    pins: Vec<&'static str>,
}

impl Case {
    fn new(
        name: &'static str,
        command: &'static str,
        scenario: &'static str,
        sets: &'static [&'static str],
        pins: &[&[&'static str]],
    ) -> Self {
        Self { name, command, scenario, sets, pins: pins.concat() }
    }

    /// The command line as recorded in the golden file (no --out, --quiet).
    fn args(&self) -> Vec<String> {
        let mut a = vec![self.command.to_string(), self.scenario.to_string()];
        for s in self.sets {
            a.extend(["--set".to_string(), (*s).to_string()]);
        }
        a
    }

    fn file(&self) -> PathBuf {
        root().join("tests/data/regress").join(format!("{}.json", self.name))
    }

    /// Run `sailtow <command>` into `dir` and read its summary.json.
    fn run(&self, dir: &Path) -> Value {
        run_summary(self.command, self.scenario, self.sets, dir)
    }
}

fn run_summary(command: &str, scenario: &str, sets: &[&str], dir: &Path) -> Value {
    let file = root().join(scenario);
    let mut args = vec![command, file.to_str().expect("utf-8 path"), "--quiet", "--out", dir.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", *s]);
    }
    let o = sailtow(&args);
    assert!(
        o.status.success(),
        "sailtow {command} {scenario} {sets:?}: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let t = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).expect("summary.json parses")
}

/// The value at a dotted path (`counts.ticks`).
fn at<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(v, |v, k| v.get(k))
}

/// Objects become one entry per leaf (`formation.min_pair_distance_m`);
/// scalars and arrays are leaves.
fn flatten_into(out: &mut Map<String, Value>, path: String, v: &Value) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                flatten_into(out, format!("{path}.{k}"), x);
            }
        }
        _ => {
            out.insert(path, v.clone());
        }
    }
}

/// The pinned figures of `summary`, flattened, and the pins it lacks.
fn figures(pins: &[&str], summary: &Value) -> (Map<String, Value>, Vec<String>) {
    let (mut out, mut missing) = (Map::new(), Vec::new());
    for p in pins {
        match at(summary, p) {
            Some(v) => flatten_into(&mut out, (*p).to_string(), v),
            None => missing.push((*p).to_string()),
        }
    }
    (out, missing)
}

/// Exact equality; numbers by value (integers as integers, floats bit for bit).
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_i64(), y.as_i64(), x.as_u64(), y.as_u64()) {
            (Some(i), Some(j), _, _) => i == j,
            (_, _, Some(i), Some(j)) => i == j,
            _ => x.as_f64().map(f64::to_bits) == y.as_f64().map(f64::to_bits),
        },
        _ => a == b,
    }
}

fn diff_value(key: &str, pinned: &Value, now: &Value, out: &mut Vec<String>) {
    match (pinned, now) {
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                diff_value(&format!("{key}[{i}]"), x, y, out);
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            out.push(format!("{key}: pinned {} values {pinned}, now {} values {now}", a.len(), b.len()));
        }
        _ if same(pinned, now) => {}
        _ => {
            let delta = match (pinned.as_f64(), now.as_f64()) {
                (Some(x), Some(y)) if pinned.is_f64() || now.is_f64() => format!(" (now − pinned = {:+e})", y - x),
                _ => String::new(),
            };
            out.push(format!("{key}: pinned {pinned}, now {now}{delta}"));
        }
    }
}

/// One line per key that differs: its pinned value and its new one.
fn diff(pinned: &Map<String, Value>, now: &Map<String, Value>) -> Vec<String> {
    let mut out = Vec::new();
    for (k, p) in pinned {
        match now.get(k) {
            Some(n) => diff_value(k, p, n, &mut out),
            None => out.push(format!("{k}: pinned {p}, now absent from summary.json")),
        }
    }
    for (k, n) in now {
        if !pinned.contains_key(k) {
            out.push(format!("{k}: not in the golden file, now {n} (the test pins more than the file holds)"));
        }
    }
    out
}

/// Compare `summary` with the case's golden file, or write the file
/// when SAILTOW_REGEN=1.
fn check_golden(case: &Case, summary: &Value, run_dir: &Path) {
    let file = case.file();
    let shown = file.strip_prefix(root()).unwrap_or(&file).display().to_string();
    let (now, missing) = figures(&case.pins, summary);
    if regenerating() {
        assert!(missing.is_empty(), "{}: summary.json has no {missing:?}; fix the pin list", case.name);
        let golden = serde_json::json!({
            "case": case.name,
            "command": case.args(),
            "regenerate": REGEN_COMMAND,
            "pinned": now,
        });
        std::fs::create_dir_all(file.parent().unwrap()).expect("tests/data/regress");
        let text = serde_json::to_string_pretty(&golden).unwrap() + "\n";
        std::fs::write(&file, text).unwrap_or_else(|e| panic!("cannot write {shown}: {e}"));
        // Straight to the terminal: the harness captures only print! and eprint!.
        let _ = writeln!(
            std::io::stderr(),
            "regress {}: SAILTOW_REGEN=1, wrote {shown} ({} figures, hash {})",
            case.name,
            now.len(),
            summary["trajectory_hash"]
        );
        return;
    }
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| {
        panic!("regress {}: cannot read {shown} ({e}); create it with `{REGEN_COMMAND}`", case.name)
    });
    let golden: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{shown} is not JSON: {e}"));
    let mut lines = Vec::new();
    let args = serde_json::json!(case.args());
    if golden["command"] != args {
        lines.push(format!(
            "command: pinned {}, now {args} (the case changed: the pinned figures are another run's)",
            golden["command"]
        ));
    }
    let pinned = golden["pinned"].as_object().cloned().unwrap_or_default();
    lines.extend(diff(&pinned, &now));
    assert!(
        lines.is_empty(),
        "regress {}: {} difference(s) from {shown}\n  {}\nrun folder (kept): {}\n\
         A refactor must not move these. Regenerate only if the physics, the integrator or the injection \
         draws changed on purpose, and say so in the commit message: `{REGEN_COMMAND}` (README, \
         \"Golden regression tests\").",
        case.name,
        lines.len(),
        lines.join("\n  "),
        run_dir.display()
    );
}

/// A sim case: run, compare (or write), clean up.
fn sim_case(case: &Case) {
    let d = scratch(&format!("regress-{}", case.name));
    let s = case.run(&d);
    check_golden(case, &s, &d);
    std::fs::remove_dir_all(d).unwrap();
}

/// A lockstep case over real processes: the run equals `sim` of the same
/// ticks bit for bit, then its figures are compared (or written).
fn lockstep_case(case: &Case) {
    let _g = ipc_lock();
    let d = scratch(&format!("regress-{}", case.name));
    let (run_dir, sim_dir) = (d.join("run"), d.join("sim"));
    let owned = Owned::new();
    let r = case.run(&run_dir);
    let s = run_summary("sim", case.scenario, case.sets, &sim_dir);
    assert_eq!(r["trajectory_hash"], s["trajectory_hash"], "{}: lockstep over processes differs from sim", case.name);
    for (k, v) in r["formation"].as_object().expect("formation") {
        assert!(same(v, &s[k]), "{}: formation.{k} = {v} in lockstep, {} in sim", case.name, s[k]);
    }
    check_golden(case, &r, &run_dir);
    assert_no_leftovers(&owned.folder(&run_dir));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn regress_loose_sim() {
    sim_case(&Case::new("loose_sim", "sim", "config/loose.toml", LOOSE_SIM, &[SIM_PINS]));
}

#[test]
fn regress_loose_lockstep_over_processes() {
    lockstep_case(&Case::new("loose_lockstep", "run", "config/loose.toml", LOOSE_LOCKSTEP, &[LOCKSTEP_PINS]));
}

#[test]
fn regress_tight_sim() {
    sim_case(&Case::new("tight_sim", "sim", "config/tight.toml", TIGHT_SIM, &[SIM_PINS]));
}

#[test]
fn regress_rehearsal_sim_with_every_injector() {
    let pins: &[&[&str]] = &[SIM_PINS, BASELINE_PINS];
    sim_case(&Case::new("rehearsal_sim", "sim", "config/rehearsal.toml", REHEARSAL_SIM, pins));
}

#[test]
fn regress_rehearsal_lockstep_over_processes_with_every_injector() {
    let pins: &[&[&str]] = &[LOCKSTEP_PINS, BASELINE_PINS];
    lockstep_case(&Case::new("rehearsal_lockstep", "run", "config/rehearsal.toml", REHEARSAL_LOCKSTEP, pins));
}

#[test]
fn golden_diff_names_each_mismatching_key_with_both_values() {
    let pinned = serde_json::json!({
        "trajectory_hash": "05542008d39d069a",
        "counts.ticks": 1500,
        "dv_ctrl_m_s": [0.019105443813819754, 0.023888351448595756],
        "final_radius_m": 208.86910947695728,
        "gone": 1,
    });
    let now = serde_json::json!({
        "trajectory_hash": "05542008d39d069b",
        "counts.ticks": 1500,
        "dv_ctrl_m_s": [0.019105443813819754, 0.02388835144859576],
        "final_radius_m": 208.86910947695728,
        "new": 2,
    });
    let lines = diff(pinned.as_object().unwrap(), now.as_object().unwrap());
    assert_eq!(lines.len(), 4, "{lines:#?}");
    assert!(
        lines.iter().any(|l| l.starts_with("trajectory_hash: pinned \"05542008d39d069a\", now \"05542008d39d069b\""))
    );
    assert!(
        lines.iter().any(|l| l.starts_with("dv_ctrl_m_s[1]: pinned 0.023888351448595756, now 0.02388835144859576"))
    );
    assert!(lines.iter().any(|l| l.starts_with("gone: pinned 1, now absent")));
    assert!(lines.iter().any(|l| l.starts_with("new: not in the golden file, now 2")));
    // One ulp is a difference; an integer and the same integer are not.
    let (a, b) = (serde_json::json!(1.0), serde_json::json!(f64::from_bits(1.0f64.to_bits() + 1)));
    assert!(!same(&a, &b) && same(&serde_json::json!(7), &serde_json::json!(7u64)));
}
