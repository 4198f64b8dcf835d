//! Command lines of the loop processes `sailtow-plant` and `sailtow-sail`.

use super::sim::{BadScenario, ScenarioArgs};
use crate::clock::die_with_parent;
use crate::msg::check_run_id;
use crate::node::plant::{PlantOptions, run_plant};
use crate::node::sail::{SailOptions, run_sail};
use crate::sim::Setup;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

fn run_id(s: &str) -> Result<String, String> {
    check_run_id(s).map(|()| s.to_string())
}

/// The plant process of a real-time run.
#[derive(Debug, Parser)]
#[command(name = "sailtow-plant", version, about)]
pub struct PlantCli {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Run id: service names are under sailtow/<run id>/.
    #[arg(long, value_parser = run_id)]
    pub run_id: String,
    /// Run folder to write.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print a live status line on standard error.
    #[arg(long)]
    pub status: bool,
    /// Exit when the parent process dies (set by `sailtow run`).
    #[arg(long, hide = true)]
    pub die_with_parent: bool,
    /// IPC floor: publish and collect only (sailtow bench).
    #[arg(long, hide = true)]
    pub trivial: bool,
    /// `sailtow replay`: the recorded run's faults.csv; its late controls
    /// are treated as not sent.
    #[arg(long, hide = true, value_name = "FILE")]
    pub replay_late: Option<PathBuf>,
    /// Length of one latency.hlog interval and one intervals.csv row [s] (set by `sailtow soak`).
    #[arg(long, hide = true, default_value_t = 1.0, value_parser = super::args::period_s)]
    pub report_every_s: f64,
    /// Flush the run-folder files at least every S seconds (set by `--live`).
    #[arg(long, hide = true, value_name = "S", value_parser = super::args::period_s)]
    pub flush_every_s: Option<f64>,
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

/// One sail's controller process.
#[derive(Debug, Parser)]
#[command(name = "sailtow-sail", version, about)]
pub struct SailCli {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// Run id: service names are under sailtow/<run id>/.
    #[arg(long, value_parser = run_id)]
    pub run_id: String,
    /// Which sails this process plays (0-based): one, or a list such as
    /// 0,1,2 (`loop.sail_processes = "one"` gives one process all of them).
    #[arg(long, value_delimiter = ',', num_args = 1, required = true)]
    pub sail: Vec<usize>,
    /// Exit when the parent process dies (set by `sailtow run`).
    #[arg(long, hide = true)]
    pub die_with_parent: bool,
    /// IPC floor: answer zero without computing the law (sailtow bench).
    #[arg(long, hide = true)]
    pub trivial: bool,
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

pub use crate::runfolder::INPUT_FILE;

fn write_input(dir: &std::path::Path, input: &ScenarioArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let (scenario_text, scenario_name) = match &input.scenario {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
            p.display().to_string(),
        ),
        None => {
            (crate::scenario::DEFAULT_SCENARIO_TOML.to_string(), crate::scenario::DEFAULT_SCENARIO_NAME.to_string())
        }
    };
    crate::runfolder::write_input(
        dir,
        &crate::runfolder::Input { scenario_name, scenario_text, set: input.set.clone() },
    )?;
    Ok(())
}

fn parse<T: Parser>() -> Result<T, ExitCode> {
    T::try_parse().map_err(|e| {
        let _ = e.print();
        ExitCode::from(if e.use_stderr() { 2 } else { 0 })
    })
}

fn scenario_or_exit(input: &ScenarioArgs, who: &str) -> Result<crate::scenario::Scenario, ExitCode> {
    input.load().map_err(|e| {
        eprintln!("{who}: error: {e:#}");
        ExitCode::from(if e.downcast_ref::<BadScenario>().is_some() { 2 } else { 1 })
    })
}

/// `sailtow-plant`.
#[must_use]
pub fn plant_main() -> ExitCode {
    match parse::<PlantCli>() {
        Ok(a) => plant(a),
        Err(c) => c,
    }
}

/// The plant process (`sailtow-plant`, or `sailtow plant`, which `sailtow run` starts).
#[must_use]
pub fn plant(a: PlantCli) -> ExitCode {
    if a.die_with_parent && !die_with_parent() {
        eprintln!("error: the parent process is gone before this process started: exiting");
        return ExitCode::from(1);
    }
    let s = match scenario_or_exit(&a.input, "sailtow-plant") {
        Ok(s) => s,
        Err(c) => return c,
    };
    if let Err(e) = crate::load::refuse_in_loop(&s, "sailtow-plant") {
        eprintln!("sailtow-plant: error: {e}");
        return ExitCode::from(2);
    }
    // Before any thread starts: threads inherit the settings.
    let _ = a.rt.apply("sailtow-plant");
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        eprintln!("sailtow-plant: error: cannot create run folder {}: {e}", a.out.display());
        return ExitCode::from(1);
    }
    let replay_late = match a.replay_late.as_deref().map(crate::runfolder::read_late_rows).transpose() {
        Ok(r) => r,
        Err(e) => {
            eprintln!("sailtow-plant: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = write_input(&a.out, &a.input) {
        eprintln!("sailtow-plant: error: {e:#}");
        return ExitCode::from(1);
    }
    let o = PlantOptions {
        status_line: a.status,
        report_every_s: a.report_every_s,
        flush_every_s: a.flush_every_s,
        trivial: a.trivial,
        replay_late,
        ..PlantOptions::new(a.run_id, a.out, &s)
    };
    match run_plant(&o) {
        Ok(sum) if sum.interrupted => ExitCode::from(130),
        Ok(sum) if sum.ended_by == crate::runfolder::EndedBy::NotFinite => {
            eprintln!("sailtow-plant: error: {}", sum.error.as_deref().unwrap_or("a state that is not finite"));
            ExitCode::from(1)
        }
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sailtow-plant: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// `sailtow-sail`.
#[must_use]
pub fn sail_main() -> ExitCode {
    match parse::<SailCli>() {
        Ok(a) => sail(a),
        Err(c) => c,
    }
}

/// A sail process (`sailtow-sail`, or `sailtow sail`, which `sailtow run` starts).
#[must_use]
pub fn sail(a: SailCli) -> ExitCode {
    if a.die_with_parent && !die_with_parent() {
        eprintln!("error: the parent process is gone before this process started: exiting");
        return ExitCode::from(1);
    }
    let s = match scenario_or_exit(&a.input, "sailtow-sail") {
        Ok(s) => s,
        Err(c) => return c,
    };
    if let Err(e) = crate::load::refuse_in_loop(&s, "sailtow-sail") {
        eprintln!("sailtow-sail: error: {e}");
        return ExitCode::from(2);
    }
    if let Some(bad) = a.sail.iter().find(|i| **i >= s.sail.count) {
        eprintln!(
            "sailtow-sail: error: invalid value '{bad}' for '--sail': the scenario has {} sails (0 to {})",
            s.sail.count,
            s.sail.count - 1
        );
        return ExitCode::from(2);
    }
    let mut sorted = a.sail.clone();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        eprintln!("sailtow-sail: error: invalid value '{}' for '--sail': sail {} is named twice", w[0], w[0]);
        return ExitCode::from(2);
    }
    let label = crate::node::sail::sails_label(&a.sail);
    let _ = a.rt.apply(&format!("sailtow-sail {label}"));
    let setup = Setup::from_scenario(&s);
    let incarnation = std::env::var(crate::orchestrate::INCARNATION_ENV).ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let o = SailOptions {
        trivial: a.trivial,
        incarnation,
        ..SailOptions::new(a.run_id, a.sail, &s, setup.injector.clone())
    };
    match run_sail(&o, &setup.controller) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sailtow-sail {label}: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
