//! `sailtow sim`: the in-process simulation and its run folder.

use super::progress::Progress;
use crate::metrics::{Event, FormationSummary};
use crate::model::SailState;
use crate::plot::{LinePlot, Series};
use crate::runfolder::RunFiles;
use crate::scenario::{DEFAULT_SCENARIO_NAME, DEFAULT_SCENARIO_TOML, Scenario, parse_with_overrides};
use crate::sim::{Setup, SimObserver, run};
use crate::tick::TickSink;
use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The scenario a command runs: a file (or the embedded default) and
/// `--set` overrides.
#[derive(Debug, Clone, Args, Default)]
pub struct ScenarioArgs {
    /// Scenario file (default: the paper's loose example, embedded).
    pub scenario: Option<PathBuf>,
    /// Override a scenario key, e.g. --set dynamics.model=simplified (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ScenarioArgs {
    /// Read and validate it.
    ///
    /// # Errors
    /// [`BadScenario`] for unreadable or invalid files.
    pub fn load(&self) -> anyhow::Result<Scenario> {
        load_scenario(self.scenario.as_deref(), &self.set)
    }
}

/// Flags of `sailtow sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Run folder (default: runs/sim-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print only the run folder.
    #[arg(long)]
    pub quiet: bool,
}

/// A scenario problem: exits with status 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadScenario(pub String);

/// Load the scenario file (or the embedded default) with overrides.
///
/// # Errors
/// [`BadScenario`] for unreadable or invalid files.
pub fn load_scenario(path: Option<&Path>, set: &[String]) -> anyhow::Result<Scenario> {
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| BadScenario(format!("cannot read scenario file {}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (DEFAULT_SCENARIO_TOML.to_string(), DEFAULT_SCENARIO_NAME.to_string()),
    };
    parse_with_overrides(&text, &name, set).map_err(|e| BadScenario(e.to_string()).into())
}

/// The run folder: `out` or `runs/<prefix>-<unix seconds>`, created.
///
/// # Errors
/// When it cannot be created.
pub fn run_dir(out: Option<&Path>, prefix: &str) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => {
            let secs = crate::clock::unix_s();
            PathBuf::from("runs").join(format!("{prefix}-{secs}"))
        }
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create run folder {}", dir.display()))?;
    Ok(dir)
}

/// One output row kept for the plots.
#[derive(Debug, Clone)]
pub struct Row {
    /// Time [s].
    pub t_s: f64,
    /// States.
    pub states: Vec<SailState>,
    /// Controls.
    pub ctrl: Vec<Vector3<f64>>,
}

/// Streams trajectory.csv and events.csv (the run folder's writers),
/// keeps rows for plots.
pub struct Recorder {
    files: RunFiles,
    /// Rows for the plots.
    pub rows: Vec<Row>,
    /// Events so far.
    pub event_log: Vec<Event>,
    progress: Progress,
}

pub use crate::runfolder::TRAJECTORY_HEADER;

impl Recorder {
    /// Create the files in `dir`.
    ///
    /// # Errors
    /// When a file cannot be created.
    pub fn new(dir: &Path, label: &str) -> anyhow::Result<Self> {
        let files = RunFiles::create(dir, false)?;
        Ok(Self { files, rows: Vec::new(), event_log: Vec::new(), progress: Progress::new(label) })
    }

    /// Flush the files; the first write error, if any.
    ///
    /// # Errors
    /// The first write error.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        self.progress.finish();
        self.files.finish().context("writing the run files failed")
    }

    /// Seconds since the recorder was made.
    #[must_use]
    pub fn elapsed_s(&self) -> f64 {
        self.progress.elapsed_s()
    }
}

impl TickSink for Recorder {
    fn output(&mut self, t_s: f64, states: &[SailState], ctrl: &[Vector3<f64>]) {
        self.files.output(t_s, states, ctrl);
        self.rows.push(Row { t_s, states: states.to_vec(), ctrl: ctrl.to_vec() });
    }

    fn event(&mut self, e: &Event) {
        self.files.event(e);
        self.event_log.push(*e);
    }
}

impl SimObserver for Recorder {
    fn progress(&mut self, done: u64, total: u64) {
        self.progress.update(done, total, "");
    }
}

/// The SVG plots of a run: formation along z, side view, pair distances,
/// control over time.
///
/// # Errors
/// When a file cannot be written.
pub fn write_plots(dir: &Path, s: &Scenario, rows: &[Row], targets: &[Vector3<f64>]) -> anyhow::Result<Vec<PathBuf>> {
    let n = s.sail.count;
    let hours = |t: f64| t / 3600.0;
    let mut files = Vec::new();
    let mut save = |name: &str, p: &LinePlot| -> anyhow::Result<()> {
        let path = dir.join(name);
        std::fs::write(&path, p.render()).with_context(|| format!("cannot write {}", path.display()))?;
        files.push(path);
        Ok(())
    };
    let mut xy = LinePlot::new("Formation seen along z (oxyz)", "x [m]", "y [m]");
    xy.equal_aspect = true;
    xy.size_px = (700.0, 620.0);
    for i in 0..n {
        xy.add(Series::new(format!("sail {i}"), rows.iter().map(|r| (r.states[i].r_m.x, r.states[i].r_m.y)).collect()));
    }
    xy.add(Series::new("targets", targets.iter().map(|x| (x.x, x.y)).collect()).markers());
    save("formation_xy.svg", &xy)?;

    let mut side = LinePlot::new("Side view with the asteroid (x–z)", "x [m]", "z [m]");
    side.equal_aspect = true;
    for i in 0..n {
        side.add(Series::new(
            format!("sail {i}"),
            rows.iter().map(|r| (r.states[i].r_m.x, r.states[i].r_m.z)).collect(),
        ));
    }
    let rad = s.mission.radius_m;
    side.add(Series::new(
        "asteroid",
        (0..=72).map(|k| f64::from(k) * std::f64::consts::TAU / 72.0).map(|a| (rad * a.cos(), rad * a.sin())).collect(),
    ));
    save("formation_side.svg", &side)?;

    let mut pd = LinePlot::new("Pair distances", "t [h]", "distance [m]");
    for i in 0..n {
        for j in i + 1..n {
            pd.add(Series::new(
                format!("{i}–{j}"),
                rows.iter().map(|r| (hours(r.t_s), (r.states[i].r_m - r.states[j].r_m).norm())).collect(),
            ));
        }
    }
    if let Some(last) = rows.last() {
        pd.add(
            Series::new("L", vec![(0.0, s.controller.loose.l_m), (hours(last.t_s), s.controller.loose.l_m)]).dashed(),
        );
    }
    save("pair_distances.svg", &pd)?;

    let mut ctrl = LinePlot::new("Control acceleration f_z", "t [h]", "f_z [m/s²]");
    for i in 0..n {
        ctrl.add(Series::new(format!("sail {i}"), rows.iter().map(|r| (hours(r.t_s), r.ctrl[i].z)).collect()));
    }
    save("control.svg", &ctrl)?;
    Ok(files)
}

/// summary.json of `sim`.
#[derive(Debug, Serialize)]
pub struct SimReport<'a> {
    /// Scenario name.
    pub scenario_name: &'a str,
    /// Sails.
    pub sails: usize,
    /// Steps.
    pub steps: u64,
    /// Steps × sails.
    pub sail_steps: u64,
    /// Wall-clock time of the integration [s].
    pub wall_s: f64,
    /// Sail-steps per wall-clock second.
    pub sail_steps_per_s: f64,
    /// The avoidance gain b used (tight).
    pub tight_b: Option<f64>,
    /// Formation figures.
    #[serde(flatten)]
    pub formation: &'a FormationSummary,
    /// The validated scenario.
    pub scenario: &'a Scenario,
    /// With injection: the same run without it (what injection cost).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<Value>,
}

/// Print the formation figures as a table.
pub fn print_summary(f: &FormationSummary) {
    println!(
        "  min pair distance      {:>12.3} m  (sails {}–{} at t = {:.0} s)",
        f.min_pair_distance_m, f.min_pair[0], f.min_pair[1], f.min_pair_distance_t_s
    );
    println!("  avoidance triggers     {:>12}", f.avoidance_triggers);
    println!("  close approaches       {:>12}", f.close_approaches);
    let dv: Vec<String> = f.dv_ctrl_m_s.iter().map(|v| format!("{v:.4}")).collect();
    println!("  Δv per sail            {} m/s", dv.join(" "));
    let kg: Vec<String> = f.propellant_kg.iter().map(|v| format!("{v:.3}")).collect();
    println!("  propellant per sail    {} kg", kg.join(" "));
    println!("  final altitude error   {:>12.4e} m", f.final_altitude_error_m);
    println!("  final radius (mean)    {:>12.3} m", f.final_radius_m);
    println!("  max target error       {:>12.3} m", f.max_target_error_m);
    match f.converged_after_s {
        Some(t) => println!("  converged after        {t:>12.0} s"),
        None => println!("  converged after        {:>12}", "not converged"),
    }
    println!("  trajectory hash        {:>12}", f.trajectory_hash);
}

/// What timing and injection cost the formation: a run's figures against
/// the injection-free run of the same scenario and seeds over the same
/// ticks (in-process; with `mode` sampled it equals a lockstep run bit for
/// bit). None when no tick ran or `run` has no formation figures.
#[must_use]
pub fn baseline_comparison(
    s: &Scenario,
    ticks: u64,
    mode: crate::scenario::ControlMode,
    run: Option<&Value>,
) -> Option<Value> {
    let run = run?;
    if ticks == 0 {
        return None;
    }
    let mut base = s.without_injection();
    base.controller.control = mode;
    let mut setup = Setup::from_scenario(&base);
    setup.n_steps = ticks;
    let b = serde_json::to_value(crate::sim::run(&setup, &mut crate::sim::Quiet)).ok()?;
    let num = |v: &Value, k: &str| v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    let figure = |k: &str| -> Value {
        let (x, y) = (num(run, k), num(&b, k));
        serde_json::json!({ "run": x, "baseline": y, "delta": x - y })
    };
    let dv = |v: &Value| v["dv_ctrl_m_s"].as_array().map_or(f64::NAN, |a| a.iter().filter_map(Value::as_f64).sum());
    let (dv_run, dv_base) = (dv(run), dv(&b));
    Some(serde_json::json!({
        "what": "this run against the run of the same scenario and seeds with every injector off, in lockstep (sampled control), over the same ticks",
        "baseline_trajectory_hash": b["trajectory_hash"],
        "min_pair_distance_m": figure("min_pair_distance_m"),
        "max_target_error_m": figure("max_target_error_m"),
        "final_altitude_error_m": figure("final_altitude_error_m"),
        "avoidance_triggers": { "run": run["avoidance_triggers"], "baseline": b["avoidance_triggers"] },
        "dv_total_m_s": { "run": dv_run, "baseline": dv_base, "delta": dv_run - dv_base },
    }))
}

/// Print a baseline comparison (what timing and injection cost).
pub fn print_baseline(b: &Value) {
    let g = |k: &str, f: &str| b[k][f].as_f64().unwrap_or(f64::NAN);
    println!("  cost against the injection-free lockstep baseline (same scenario, seeds, ticks):");
    println!("  {:<24} {:>14} {:>14} {:>14}", "", "this run", "baseline", "delta");
    for (k, label) in [
        ("min_pair_distance_m", "min pair distance [m]"),
        ("max_target_error_m", "max target error [m]"),
        ("final_altitude_error_m", "final alt. error [m]"),
        ("dv_total_m_s", "Δv, all sails [m/s]"),
    ] {
        println!("  {label:<24} {:>14.6e} {:>14.6e} {:>+14.6e}", g(k, "run"), g(k, "baseline"), g(k, "delta"));
    }
}

/// Run `sailtow sim`.
///
/// # Errors
/// Scenario problems ([`BadScenario`]) and file errors.
pub fn run_sim(a: &SimArgs) -> anyhow::Result<()> {
    let s = a.input.load()?;
    let dir = run_dir(a.out.as_deref(), "sim")?;
    let setup = Setup::from_scenario(&s);
    let mut rec = Recorder::new(&dir, "sim")?;
    let summary = run(&setup, &mut rec);
    let wall_s = rec.elapsed_s();
    rec.finish()?;
    let sails = s.sail.count;
    let report = SimReport {
        scenario_name: &s.name,
        sails,
        steps: setup.n_steps,
        sail_steps: setup.n_steps * sails as u64,
        wall_s,
        sail_steps_per_s: (setup.n_steps * sails as u64) as f64 / wall_s.max(1e-9),
        tight_b: setup.tight_b,
        formation: &summary,
        scenario: &s,
        baseline: if s.has_injection() {
            baseline_comparison(&s, setup.n_steps, s.controller.control, serde_json::to_value(&summary).ok().as_ref())
        } else {
            None
        },
    };
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    let plots = write_plots(&dir, &s, &rec.rows, &setup.targets)?;
    if a.quiet {
        println!("{}", dir.display());
        return Ok(());
    }
    println!(
        "sim: {} — {:?} law, {} sails, {:?} dynamics, {:?} control, dt = {} s, {} s simulated",
        s.name, s.controller.kind, sails, s.dynamics.model, s.controller.control, s.dynamics.dt_s, s.run.duration_s
    );
    if let Some(b) = setup.tight_b {
        println!("  avoid gain b           {b:>12.6}");
    }
    print_summary(&summary);
    if let Some(b) = &report.baseline {
        print_baseline(b);
    }
    println!("  speed                  {:>12.3e} sail-steps/s ({:.2} s wall)", report.sail_steps_per_s, wall_s);
    println!("run folder: {}", dir.display());
    println!(
        "  summary.json trajectory.csv events.csv {}",
        plots.iter().filter_map(|p| p.file_name()).map(|f| f.to_string_lossy()).collect::<Vec<_>>().join(" ")
    );
    Ok(())
}
