//! `sailtow sim`: the in-process simulation and its run folder.

use super::progress::Progress;
use crate::finish::baseline_comparison;
use crate::finish::plots::{Row, write_plots};
pub use crate::load::{BadScenario, load_scenario};
use crate::metrics::{Event, FormationSummary};
use crate::model::SailState;
use crate::runfolder::{RunFiles, SimReport};
use crate::scenario::Scenario;
use crate::sim::{Setup, SimObserver, run};
use crate::tick::{SailIo, TickSink};
use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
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

/// `--live ADDR [--live-wait-s S]`: the run's channels live over the
/// Foxglove WebSocket protocol ([`crate::live`]).
#[derive(Debug, Clone, Args, Default)]
pub struct LiveArgs {
    /// Serve the run's channels (those of run.mcap) live over the Foxglove WebSocket protocol on
    /// ADDR, an IP address and port (e.g. 127.0.0.1:8765; port 0: any free one, printed); it
    /// listens only there. At most 60 messages per second per channel.
    #[arg(long, value_name = "ADDR", value_parser = super::args::live_addr)]
    pub live: Option<std::net::SocketAddr>,
    /// With --live: wait up to S seconds (0 to 600) for a client to connect before the run starts.
    #[arg(long, value_name = "S", default_value_t = 0.0, value_parser = super::args::live_wait_s, requires = "live", allow_negative_numbers = true)]
    pub live_wait_s: f64,
}

impl LiveArgs {
    /// Start serving run folder `dir` of scenario `s`, if asked to.
    ///
    /// # Errors
    /// [`BadScenario`] when the address cannot be listened on.
    pub fn start(&self, dir: &Path, s: &Scenario) -> anyhow::Result<Option<crate::live::Live>> {
        self.live
            .map(|addr| crate::live::Live::start(addr, dir, s.sail.count, s.dynamics.dt_s, self.live_wait_s))
            .transpose()
    }
}

/// Stop a live view (after the run's files are flushed), saying what it
/// sent on standard error unless `quiet`.
///
/// # Errors
/// When live.json cannot be written.
pub fn finish_live(live: Option<crate::live::Live>, quiet: bool) -> anyhow::Result<()> {
    let Some(l) = live else { return Ok(()) };
    let r = l.finish()?;
    if !quiet {
        let sent: u64 = r.published.values().sum();
        eprintln!(
            "live: {sent} messages on {} channels to at most {} client(s) (live.json)",
            r.published.len(),
            r.clients_max
        );
    }
    for e in &r.errors {
        eprintln!("live: {e}");
    }
    Ok(())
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
    #[command(flatten)]
    pub live: LiveArgs,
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

    fn io(&mut self, t_s: f64, io: &[SailIo]) {
        self.files.io(t_s, io);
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
    let live = a.live.start(&dir, &s)?;
    let mut rec = Recorder::new(&dir, "sim")?;
    let summary = run(&setup, &mut rec);
    let wall_s = rec.elapsed_s();
    rec.finish()?;
    finish_live(live, a.quiet)?;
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
            baseline_comparison(&s, setup.n_steps, s.controller.control, &summary)
        } else {
            None
        },
    };
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    let plots = write_plots(&dir, &s, &rec.rows, &setup.targets)?;
    crate::finish::write_recording(&dir, &s, "sim")?;
    if let Some(e) = summary.not_finite_error() {
        anyhow::bail!("scenario {}: {e}; run folder {}", s.name, dir.display());
    }
    if a.quiet {
        println!("{}", dir.display());
        return Ok(());
    }
    println!(
        "sim: {} — {:?} law, {} sails, {:?} dynamics, {:?} control, dt = {} s, {} s simulated ({} ticks)",
        s.name,
        s.controller.kind,
        sails,
        s.dynamics.model,
        s.controller.control,
        s.dynamics.dt_s,
        setup.n_steps as f64 * s.dynamics.dt_s,
        setup.n_steps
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
        "  summary.json trajectory.csv controller_io.csv events.csv run.mcap {}",
        plots.iter().filter_map(|p| p.file_name()).map(|f| f.to_string_lossy()).collect::<Vec<_>>().join(" ")
    );
    Ok(())
}
