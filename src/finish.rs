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
use crate::runfolder::{EndedBy, LoopSummary, SUMMARY_FILE, SUPERVISION_HEADER, read_summary};
use crate::scenario::{ControlMode, LoopMode, Scenario};
use crate::sim::Setup;
use anyhow::Context;
use serde_json::Value;
use std::path::Path;

/// What the cross-host link's bridge measured (`sailtow-bridge plant`
/// writes it into the run folder; summary.json carries it as `link`).
pub const LINK_FILE: &str = "link.json";
/// The link's injected events, until [`append_link_faults`] moves them into faults.csv.
pub const LINK_FAULTS_FILE: &str = "link_faults.csv";

/// A figure as summary.json gives it back: a non-finite f64 is written
/// `null` and read as NaN. Comparisons and aggregates use this so that
/// they read the same whether the figure came from memory or from a file.
#[must_use]
pub fn as_read_back(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::NAN }
}

/// A row of supervision.csv, with its newline (the live view serves the
/// same row as it happens).
#[must_use]
pub fn supervision_row(e: &crate::orchestrate::SupervisionEvent) -> String {
    format!("{:.3},{},{},\"{}\"\n", e.t_wall_s, e.process, e.event, e.detail.replace('"', "'"))
}

/// supervision.csv: every process exit and restart.
///
/// # Errors
/// When it cannot be written.
pub fn write_supervision(dir: &Path, out: &RunOutcome) -> anyhow::Result<()> {
    let mut t = format!("{SUPERVISION_HEADER}\n");
    for e in &out.events {
        t.push_str(&supervision_row(e));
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
    // The plant saw a SIGTERM; the orchestrator knows it sent it because a
    // sail process failed for good.
    if out.sail_failed && summary.ended_by == EndedBy::Interrupted && !out.interrupted {
        summary.ended_by = EndedBy::SailFailed;
        summary.interrupted = false;
        summary.error = out.failures.first().cloned();
    }
    let m = &mut summary.extra;
    m.insert("restarts".into(), serde_json::json!(out.restarts));
    m.insert("supervision_events".into(), serde_json::to_value(&out.events)?);
    m.insert("dead_nodes_cleaned".into(), serde_json::json!(out.cleanups));
    m.insert("process_failures".into(), serde_json::json!(out.failures));
    // The cross-host link's own measurements (sailtow-bridge plant).
    if let Ok(text) = std::fs::read_to_string(dir.join(LINK_FILE))
        && let Ok(link) = serde_json::from_str::<Value>(&text)
    {
        m.insert("link".into(), link);
    }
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
/// supervision.csv, the orchestrator's part of summary.json, the plots,
/// run.mcap ([`write_recording`]). Returns the summary; None if the plant
/// wrote none.
///
/// # Errors
/// File errors.
pub fn finish_run(dir: &Path, s: &Scenario, o: &RunOptions, out: &RunOutcome) -> anyhow::Result<Option<LoopSummary>> {
    write_supervision(dir, out)?;
    append_link_faults(dir)?;
    let summary = augment_summary(dir, Some(s), o, out)?;
    if summary.is_some() {
        if let Ok(rows) = plots::read_rows(&dir.join("trajectory.csv"), s.sail.count) {
            let targets = crate::design::ring_points(s.sail.count, s.orbit.rho0_m, s.orbit.z0_m);
            plots::write_plots(dir, s, &rows, &targets)?;
        }
        plots::latency_plot(dir, &plots::LATENCY_TAGS)?;
    }
    write_recording(dir, s, &o.run_id)?;
    Ok(summary)
}

/// The cross-host link's injected events (`net_*` rows the bridge wrote
/// to link_faults.csv, `tick,sail,kind,value` without a header) appended
/// to the plant's faults.csv, once: the file is removed after.
///
/// # Errors
/// File errors.
pub fn append_link_faults(dir: &Path) -> anyhow::Result<()> {
    let link = dir.join(LINK_FAULTS_FILE);
    let Ok(rows) = std::fs::read_to_string(&link) else { return Ok(()) };
    let faults = dir.join("faults.csv");
    let mut text =
        std::fs::read_to_string(&faults).unwrap_or_else(|_| format!("{}\n", crate::runfolder::FAULTS_HEADER));
    text.push_str(&rows);
    std::fs::write(&faults, text).with_context(|| format!("cannot write {}", faults.display()))?;
    std::fs::remove_file(&link).with_context(|| format!("cannot remove {}", link.display()))
}

/// run.mcap of a run folder whose files are complete (`crate::recording`):
/// after the run, never on the tick thread. Nothing when the folder has no
/// trajectory.csv (the plant never started).
///
/// # Errors
/// A malformed run-folder file or a write error.
pub fn write_recording(dir: &Path, s: &Scenario, run_id: &str) -> anyhow::Result<()> {
    if !dir.join("trajectory.csv").is_file() {
        return Ok(());
    }
    let meta = [
        ("run_id", run_id.to_string()),
        ("scenario", s.name.clone()),
        ("sails", s.sail.count.to_string()),
        ("dt_s", s.dynamics.dt_s.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    crate::recording::write_run_mcap(dir, s.sail.count, s.dynamics.dt_s, &meta)
        .with_context(|| format!("cannot record {}", dir.join(crate::recording::RECORDING_FILE).display()))?;
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Percentiles;
    use crate::runfolder::{Echo, HostFacts, write_summary};
    use std::os::unix::process::ExitStatusExt;

    fn percentiles(p50_us: f64) -> Percentiles {
        Percentiles {
            p50_us,
            p90_us: 2.0 * p50_us,
            p99_us: 3.0 * p50_us,
            p999_us: 4.0,
            p9999_us: 5.0,
            max_us: 6.25,
            mean_us: 1.5,
            count: 300,
        }
    }

    /// A plant's summary as the plant writes it (struct order), with a
    /// figure that is not finite (no pair: the smallest distance is ∞) and
    /// a rate that is not a number.
    fn plant_summary() -> LoopSummary {
        let formation = FormationSummary {
            min_pair_distance_m: f64::INFINITY,
            min_pair_distance_t_s: 0.0,
            min_pair: [0, 0],
            min_pair_distance_null_reason: None,
            avoidance_triggers: 2,
            close_approaches: 0,
            dv_ctrl_m_s: vec![0.1, 0.2],
            propellant_kg: vec![0.01, 0.02],
            final_altitude_error_m: 188.5,
            final_radius_m: 206.0,
            final_radius_per_sail_m: vec![205.9, 206.1],
            max_target_error_m: 249.2,
            converged_after_s: None,
            min_asteroid_distance_m: 250.0,
            steps: 300,
            trajectory_hash: "e3b3e47de4645a0c".into(),
            not_finite: None,
        };
        LoopSummary {
            run_id: "r1-x".into(),
            mode: LoopMode::Lockstep,
            rate_hz: 1000.0,
            ticks_planned: 300,
            wall_s: 0.0,
            achieved_rate_hz: f64::NAN,
            interrupted: false,
            ended_by: crate::runfolder::EndedBy::Completed,
            error: None,
            counts: crate::tick::Counts { ticks: 300, late_per_sail: vec![1, 2], ..Default::default() },
            injected: crate::tick::InjectedCounts::default(),
            round_trip: percentiles(60.5),
            round_trip_co_corrected: percentiles(61.5),
            round_trip_complete: percentiles(59.5),
            round_trip_complete_co_corrected: percentiles(60.0),
            tick_log_dropped: 0,
            round_trip_per_sail: vec![percentiles(50.0), percentiles(55.0)],
            state_one_way: percentiles(30.0),
            sail_compute: percentiles(0.1),
            tick_lateness: percentiles(0.0),
            formation,
            trajectory_hash: "e3b3e47de4645a0c".into(),
            host: HostFacts { kernel: "6.1".into(), cpus: 2, sched_policy: "SCHED_OTHER".into(), timer_slack_ns: 1 },
            scenario: Echo::Read(serde_json::json!({ "name": "loose", "sail": { "count": 2 } })),
            extra: serde_json::Map::new(),
        }
    }

    #[test]
    fn the_augmented_summary_is_the_bytes_the_untyped_rewrite_gave_and_reads_back_null_as_nan() {
        let d = std::env::temp_dir().join(format!("sailtow-finish-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        write_summary(&d, &plant_summary()).unwrap();
        let written = std::fs::read_to_string(d.join(SUMMARY_FILE)).unwrap();
        let s = crate::scenario::parse_with_overrides(
            crate::scenario::DEFAULT_SCENARIO_TOML,
            "loose",
            &["loop.mode=lockstep".into()],
        )
        .unwrap();
        let o = RunOptions::for_scenario(None, Vec::new(), &s, &d, "r1-x".into(), &crate::rt::RtSettings::default())
            .unwrap();
        let out = RunOutcome {
            plant: std::process::ExitStatus::from_raw(0),
            sails: vec![None; 2],
            failures: vec!["sail 1 exited".into()],
            cleanups: 1,
            interrupted: false,
            timed_out: false,
            sail_failed: false,
            restarts: vec![0, 1],
            events: vec![crate::orchestrate::SupervisionEvent {
                t_wall_s: 0.5,
                process: "sail 1".into(),
                event: "restart",
                detail: "restart 1 of 1".into(),
            }],
            realtime: Vec::new(),
        };
        let sum = augment_summary(&d, Some(&s), &o, &out).unwrap().expect("a summary");
        assert!(sum.formation.min_pair_distance_m.is_nan() && sum.achieved_rate_hz.is_nan());
        assert_eq!(sum.counts.late_per_sail, vec![1, 2]);
        // What the untyped rewrite gave: the file as a JSON object (keys
        // sorted at every level) with the orchestrator's keys inserted.
        let mut v: serde_json::Value = serde_json::from_str(&written).unwrap();
        let m = v.as_object_mut().unwrap();
        m.insert("restarts".into(), serde_json::json!([0, 1]));
        m.insert("supervision_events".into(), serde_json::to_value(&out.events).unwrap());
        m.insert("dead_nodes_cleaned".into(), serde_json::json!(1));
        m.insert("process_failures".into(), serde_json::json!(["sail 1 exited"]));
        m.insert(
            "realtime_settings".into(),
            serde_json::json!({
                "requested": o.rt,
                "default_timer_slack_ns": crate::rt::DEFAULT_TIMER_SLACK_NS,
                "processes": [],
            }),
        );
        let expected = serde_json::to_string_pretty(&v).unwrap() + "\n";
        assert_eq!(std::fs::read_to_string(d.join(SUMMARY_FILE)).unwrap(), expected);
        assert!(expected.contains("\"min_pair_distance_m\": null"));
        std::fs::remove_dir_all(d).unwrap();
    }
}
