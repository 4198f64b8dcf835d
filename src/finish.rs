//! Finishing a run folder after the run: supervision.csv, the
//! orchestrator's keys in summary.json (what the plant cannot see:
//! restarts, supervision events, dead nodes cleaned, failures, the
//! real-time settings read from /proc), the comparison with the
//! injection-free lockstep baseline, and the SVG plots ([`plots`]).
//!
//! Shell, not pure core: it runs the baseline simulation and does file IO.
//! The formats are [`crate::runfolder`]'s.

pub mod plots;

use crate::metrics::FormationSummary;
use crate::orchestrate::{RunOptions, RunOutcome};
use crate::runfolder::{LoopSummary, SUMMARY_FILE, SUPERVISION_HEADER, read_summary};
use crate::scenario::{ControlMode, LoopMode, Scenario};
use crate::sim::Setup;
use anyhow::Context;
use serde_json::Value;
use std::path::Path;

/// A figure as summary.json gives it back: a non-finite f64 is written
/// `null` and read as NaN. Comparisons and aggregates use this so that
/// they read the same whether the figure came from memory or from a file.
#[must_use]
pub fn as_read_back(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::NAN }
}

/// supervision.csv: every process exit and restart.
///
/// # Errors
/// When it cannot be written.
pub fn write_supervision(dir: &Path, out: &RunOutcome) -> anyhow::Result<()> {
    let mut t = format!("{SUPERVISION_HEADER}\n");
    for e in &out.events {
        t.push_str(&format!("{:.3},{},{},\"{}\"\n", e.t_wall_s, e.process, e.event, e.detail.replace('"', "'")));
    }
    let p = dir.join("supervision.csv");
    std::fs::write(&p, t).with_context(|| format!("cannot write {}", p.display()))
}

/// Add what the orchestrator saw to the plant's summary.json (the plant
/// cannot see process deaths, nor read back its own settings from
/// outside): restarts, supervision events, dead nodes cleaned, failures,
/// and `realtime_settings` (what was asked for and, per process, what
/// /proc said while it ran); with `baseline_of`, the comparison with the
/// injection-free lockstep baseline. Returns the summary, typed; None if
/// the plant wrote none.
///
/// The file is written back as a JSON object, whose keys serde_json sorts
/// at every level: the same bytes as before it was read typed.
///
/// # Errors
/// When summary.json cannot be written back.
pub fn augment_summary(
    dir: &Path,
    baseline_of: Option<&Scenario>,
    o: &RunOptions,
    out: &RunOutcome,
) -> anyhow::Result<Option<LoopSummary>> {
    let Ok(mut summary) = read_summary(dir) else { return Ok(None) };
    let m = &mut summary.extra;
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
    // What timing and injection cost, against the lockstep, injection-free
    // run of the same scenario (a clean lockstep run is its own baseline).
    if let Some(s) = baseline_of
        && (s.run_loop.mode != LoopMode::Lockstep || s.has_injection())
        && let Some(b) = baseline_comparison(s, summary.counts.ticks, ControlMode::Sampled, &summary.formation)
    {
        summary.extra.insert("baseline".into(), b);
    }
    let path = dir.join(SUMMARY_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&serde_json::to_value(&summary)?)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(Some(summary))
}

/// Everything a loop run writes after its processes ended:
/// supervision.csv, the orchestrator's part of summary.json, the plots.
/// Returns the summary; None if the plant wrote none.
///
/// # Errors
/// File errors.
pub fn finish_run(dir: &Path, s: &Scenario, o: &RunOptions, out: &RunOutcome) -> anyhow::Result<Option<LoopSummary>> {
    write_supervision(dir, out)?;
    let summary = augment_summary(dir, Some(s), o, out)?;
    if summary.is_some() {
        if let Ok(rows) = plots::read_rows(&dir.join("trajectory.csv"), s.sail.count) {
            let targets = crate::design::ring_points(s.sail.count, s.orbit.rho0_m, s.orbit.z0_m);
            plots::write_plots(dir, s, &rows, &targets)?;
        }
        plots::latency_plot(dir, &plots::LATENCY_TAGS)?;
    }
    Ok(summary)
}

/// What timing and injection cost the formation: a run's figures against
/// the injection-free run of the same scenario and seeds over the same
/// ticks (in-process; with `mode` sampled it equals a lockstep run bit for
/// bit). None when no tick ran.
#[must_use]
pub fn baseline_comparison(s: &Scenario, ticks: u64, mode: ControlMode, run: &FormationSummary) -> Option<Value> {
    if ticks == 0 {
        return None;
    }
    let mut base = s.without_injection();
    base.controller.control = mode;
    let mut setup = Setup::from_scenario(&base);
    setup.n_steps = ticks;
    let b = crate::sim::run(&setup, &mut crate::sim::Quiet);
    let figure = |x: f64, y: f64| -> Value {
        let (x, y) = (as_read_back(x), as_read_back(y));
        serde_json::json!({ "run": x, "baseline": y, "delta": x - y })
    };
    let dv = |f: &FormationSummary| f.dv_ctrl_m_s.iter().copied().filter(|v| v.is_finite()).sum::<f64>();
    let (dv_run, dv_base) = (dv(run), dv(&b));
    Some(serde_json::json!({
        "what": "this run against the run of the same scenario and seeds with every injector off, in lockstep (sampled control), over the same ticks",
        "baseline_trajectory_hash": b.trajectory_hash,
        "min_pair_distance_m": figure(run.min_pair_distance_m, b.min_pair_distance_m),
        "max_target_error_m": figure(run.max_target_error_m, b.max_target_error_m),
        "final_altitude_error_m": figure(run.final_altitude_error_m, b.final_altitude_error_m),
        "avoidance_triggers": { "run": run.avoidance_triggers, "baseline": b.avoidance_triggers },
        "dv_total_m_s": { "run": dv_run, "baseline": dv_base, "delta": dv_run - dv_base },
    }))
}
