//! `sailtow run`: the real-time loop — plant and per-sail controller
//! processes over iceoryx2 — and its run folder.

use super::sim::{Row, ScenarioArgs, run_dir, write_plots};
use crate::model::SailState;
use crate::orchestrate::{RunOptions, RunOutcome, new_run_id, orchestrate, this_exe};
use crate::plot::{LinePlot, Series};
use anyhow::{Context, bail};
use clap::Args;
use nalgebra::Vector3;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Flags of `sailtow run`.
#[derive(Debug, Clone, Args, Default)]
pub struct RunArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Run folder (default: runs/run-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run id (default: a fresh one); service names are sailtow/<run id>/…
    #[arg(long)]
    pub run_id: Option<String>,
    /// No live status line; print only the run folder.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

/// Read trajectory.csv back into rows for the plots.
fn read_rows(path: &Path, n: usize) -> anyhow::Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows: Vec<Row> = Vec::new();
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').filter_map(|x| x.parse().ok()).collect();
        if v.len() != 11 {
            continue;
        }
        let (t, i) = (v[0], v[1] as usize);
        if i == 0 {
            rows.push(Row { t_s: t, states: Vec::with_capacity(n), ctrl: Vec::with_capacity(n) });
        }
        if let Some(r) = rows.last_mut() {
            r.states.push(SailState::new([v[2], v[3], v[4]], [v[5], v[6], v[7]]));
            r.ctrl.push(Vector3::new(v[8], v[9], v[10]));
        }
    }
    rows.retain(|r| r.states.len() == n);
    Ok(rows)
}

/// Percentile plot (x: 1/(1−p), log) from the .hgrm files of a run.
fn latency_plot(dir: &Path, tags: &[&str]) -> anyhow::Result<PathBuf> {
    let mut p = LinePlot::new("Loop latency percentiles", "percentile", "latency [µs]");
    p.log_x = true;
    p.x_ticks = [
        (1.0, "0%"),
        (2.0, "50%"),
        (10.0, "90%"),
        (100.0, "99%"),
        (1000.0, "99.9%"),
        (10000.0, "99.99%"),
        (100000.0, "99.999%"),
    ]
    .iter()
    .map(|(x, l)| (*x, (*l).to_string()))
    .collect();
    for tag in tags {
        let path = dir.join(format!("{tag}.hgrm"));
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        let pts: Vec<(f64, f64)> = text
            .lines()
            .filter_map(|l| {
                let c: Vec<&str> = l.split_whitespace().collect();
                let v: f64 = c.first()?.parse().ok()?;
                let q: f64 = c.get(1)?.parse().ok()?;
                (q < 1.0).then(|| (1.0 / (1.0 - q), v))
            })
            .collect();
        if !pts.is_empty() {
            p.add(Series::new(*tag, pts));
        }
    }
    let out = dir.join("latency.svg");
    std::fs::write(&out, p.render()).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(out)
}

fn f(v: &Value, k: &str) -> f64 {
    v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN)
}

/// Print the final table of a loop run.
pub fn print_table(s: &Value) {
    let c = &s["counts"];
    println!(
        "run {}: {} mode, {} ticks in {:.2} s ({:.0} ticks/s){}",
        s["run_id"].as_str().unwrap_or("?"),
        s["mode"].as_str().unwrap_or("?"),
        c["ticks"],
        f(s, "wall_s"),
        f(s, "achieved_rate_hz"),
        if s["interrupted"] == true { " — INTERRUPTED" } else { "" }
    );
    println!(
        "  {:<22} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency [µs]", "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    );
    for k in ["round_trip", "state_one_way", "sail_compute", "tick_lateness"] {
        let h = &s[k];
        println!(
            "  {:<22} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            k,
            f(h, "p50_us"),
            f(h, "p90_us"),
            f(h, "p99_us"),
            f(h, "p999_us"),
            f(h, "p9999_us"),
            f(h, "max_us"),
            h["count"]
        );
    }
    let sum = |k: &str| c[k].as_array().map_or(0, |a| a.iter().filter_map(Value::as_u64).sum::<u64>());
    println!(
        "  ticks {}  complete {}  incomplete {}  late {}  missed {}  stale {}  lost {}  duplicate {}  rejected {}  stalls {}",
        c["ticks"],
        c["complete"],
        c["incomplete"],
        sum("late_per_sail"),
        c["missed"],
        c["stale"],
        sum("lost_per_sail"),
        c["duplicate"],
        c["rejected"],
        c["stalls"]
    );
    let fm = &s["formation"];
    println!(
        "  formation: min pair {:.2} m, avoidance triggers {}, final altitude error {:.3e} m, max target error {:.2} m",
        f(fm, "min_pair_distance_m"),
        fm["avoidance_triggers"],
        f(fm, "final_altitude_error_m"),
        f(fm, "max_target_error_m")
    );
    let inj = &s["injected"];
    let kinds = ["dropout", "drop_reply", "freeze", "crash", "delay", "clock_jitter", "saturated"];
    if kinds.iter().any(|k| inj[*k].as_u64().unwrap_or(0) > 0) {
        let parts: Vec<String> = kinds.iter().map(|k| format!("{k} {}", inj[*k])).collect();
        println!("  injected: {} (faults.csv)", parts.join("  "));
    }
    println!("  trajectory hash {}", s["trajectory_hash"].as_str().unwrap_or("?"));
}

/// One line per process of what /proc said about its real-time settings,
/// when any were asked for.
pub fn print_realtime(rt: &crate::rt::RtSettings, out: &RunOutcome) {
    if !rt.any() {
        return;
    }
    let asked = rt.to_args().join(" ");
    println!("  realtime settings asked for: {asked}; in force (/proc):");
    let w = out.realtime.iter().map(|p| p.process.chars().count()).max().unwrap_or(8).max(8);
    for p in &out.realtime {
        let r = &p.rt;
        println!(
            "    {:<w$} pid {:<7} {} priority {}  CPUs {}  VmLck {} kB  timer slack {}",
            p.process,
            p.pid,
            r.policy,
            r.rt_priority,
            r.cpus_allowed_list,
            r.vm_lck_kb,
            r.timer_slack_ns.map_or("?".into(), |n| format!("{n} ns"))
        );
    }
}

/// supervision.csv: every process exit and restart.
fn write_supervision(dir: &Path, out: &crate::orchestrate::RunOutcome) -> anyhow::Result<()> {
    let mut t = String::from("t_wall_s,process,event,detail\n");
    for e in &out.events {
        t.push_str(&format!("{:.3},{},{},\"{}\"\n", e.t_wall_s, e.process, e.event, e.detail.replace('"', "'")));
    }
    let p = dir.join("supervision.csv");
    std::fs::write(&p, t).with_context(|| format!("cannot write {}", p.display()))
}

/// The run id of `--run-id`, checked, or a fresh one.
///
/// # Errors
/// A bad run id (status 2).
pub fn run_id_or_new(id: Option<&str>) -> anyhow::Result<String> {
    match id {
        Some(id) => {
            crate::msg::check_run_id(id).map_err(|e| super::sim::BadScenario(format!("--run-id: {e}")))?;
            Ok(id.to_string())
        }
        None => Ok(new_run_id()),
    }
}

/// The loop options of a run of scenario `s` into `dir`.
///
/// # Errors
/// When the running executable cannot be found.
pub fn loop_options(
    input: &ScenarioArgs,
    s: &crate::scenario::Scenario,
    dir: &Path,
    run_id: String,
    rt: &crate::rt::RtSettings,
) -> anyhow::Result<RunOptions> {
    Ok(RunOptions {
        scenario: input.scenario.clone(),
        set: input.set.clone(),
        sails: s.sail.count,
        sail_processes: s.run_loop.sail_processes,
        out_dir: dir.to_path_buf(),
        run_id,
        status_line: false,
        exe: this_exe()?,
        sail_extra_args: Vec::new(),
        extra_args: Vec::new(),
        plant_extra_args: Vec::new(),
        rt: rt.clone(),
        on_sail_exit: s.supervision.on_sail_exit,
        max_restarts: s.supervision.max_restarts,
        peer_timeout_s: s.run_loop.peer_timeout_s,
    })
}

/// Add what the orchestrator saw to the plant's summary.json (the plant
/// cannot see process deaths, nor read back its own settings from
/// outside): restarts, supervision events, dead nodes cleaned, failures,
/// and `realtime_settings` (what was asked for and, per process, what
/// /proc said while it ran); with `baseline_of`, the comparison with the
/// injection-free lockstep baseline. Returns the summary; None if the
/// plant wrote none.
///
/// # Errors
/// When summary.json cannot be written back.
pub fn augment_summary(
    dir: &Path,
    baseline_of: Option<&crate::scenario::Scenario>,
    o: &RunOptions,
    out: &RunOutcome,
) -> anyhow::Result<Option<Value>> {
    let summary_path = dir.join("summary.json");
    let mut summary: Option<Value> =
        std::fs::read_to_string(&summary_path).ok().and_then(|t| serde_json::from_str(&t).ok());
    if let Some(Value::Object(m)) = &mut summary {
        m.insert("restarts".into(), serde_json::json!(out.restarts));
        m.insert("supervision_events".into(), serde_json::to_value(&out.events)?);
        m.insert("dead_nodes_cleaned".into(), serde_json::json!(out.cleanups));
        m.insert("process_failures".into(), serde_json::json!(out.failures));
        m.insert(
            "realtime_settings".into(),
            serde_json::json!({
                "requested": o.rt,
                "default_timer_slack_ns": crate::rt::DEFAULT_TIMER_SLACK_NS,
                "processes": out.realtime,
            }),
        );
        // What timing and injection cost, against the lockstep,
        // injection-free run of the same scenario (a clean lockstep run is
        // its own baseline).
        let ticks = m.get("counts").and_then(|c| c.get("ticks")).and_then(Value::as_u64).unwrap_or(0);
        if let Some(s) = baseline_of
            && (s.run_loop.mode != crate::scenario::LoopMode::Lockstep || s.has_injection())
            && let Some(b) =
                super::sim::baseline_comparison(s, ticks, crate::scenario::ControlMode::Sampled, m.get("formation"))
        {
            m.insert("baseline".into(), b);
        }
        std::fs::write(&summary_path, serde_json::to_string_pretty(&Value::Object(m.clone()))? + "\n")
            .with_context(|| format!("cannot write {}", summary_path.display()))?;
    }
    Ok(summary)
}

/// Everything a loop run writes after its processes ended:
/// supervision.csv, the orchestrator's part of summary.json, the plots.
/// Returns the summary; None if the plant wrote none.
///
/// # Errors
/// File errors.
pub fn finish_run(
    dir: &Path,
    s: &crate::scenario::Scenario,
    o: &RunOptions,
    out: &RunOutcome,
) -> anyhow::Result<Option<Value>> {
    write_supervision(dir, out)?;
    let summary = augment_summary(dir, Some(s), o, out)?;
    if summary.is_some() {
        if let Ok(rows) = read_rows(&dir.join("trajectory.csv"), s.sail.count) {
            let targets = crate::design::ring_points(s.sail.count, s.orbit.rho0_m, s.orbit.z0_m);
            write_plots(dir, s, &rows, &targets)?;
        }
        latency_plot(dir, &["round_trip", "state_one_way", "sail_compute", "tick_lateness"])?;
    }
    Ok(summary)
}

/// Run `sailtow run`; returns the process exit code.
///
/// # Errors
/// Scenario problems (status 2), failed processes, file errors.
pub fn run_loop(a: &RunArgs) -> anyhow::Result<()> {
    let s = a.input.load()?;
    let dir = run_dir(a.out.as_deref(), "run")?;
    let run_id = run_id_or_new(a.run_id.as_deref())?;
    let mut o = loop_options(&a.input, &s, &dir, run_id, &a.rt)?;
    o.status_line = !a.quiet;
    execute(&o, &s, a.quiet).map(|_| ())
}

/// Run the processes, complete the run folder ([`finish_run`]) and print
/// the table (or, quiet, the folder). Returns summary.json as written.
///
/// # Errors
/// Failed or interrupted processes (after writing everything), file errors.
pub fn execute(o: &RunOptions, s: &crate::scenario::Scenario, quiet: bool) -> anyhow::Result<Value> {
    let dir = &o.out_dir;
    let out = orchestrate(o)?;
    let summary = finish_run(dir, s, o, &out)?;
    if let Some(sum) = &summary {
        if quiet {
            println!("{}", dir.display());
        } else {
            print_table(sum);
            if let Some(b) = sum.get("baseline") {
                super::sim::print_baseline(b);
            }
            print_realtime(&o.rt, &out);
            println!("run folder: {}", dir.display());
        }
    }
    if !out.failures.is_empty() {
        bail!("run {} failed: {}", o.run_id, out.failures.join("; "));
    }
    let Some(summary) = summary else {
        bail!("the plant wrote no summary ({})", dir.join("summary.json").display());
    };
    if out.restarts.iter().any(|r| *r > 0) && !quiet {
        println!("  restarts per sail {:?} (supervision.csv)", out.restarts);
    }
    if out.interrupted {
        bail!("interrupted: what was measured so far is in {}", dir.display());
    }
    Ok(summary)
}
