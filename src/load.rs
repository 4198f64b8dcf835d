//! A command's scenario: a file (or the embedded default) with `--set`
//! overrides, validated; and [`BadScenario`], the error that makes bad
//! input exit with status 2 wherever it is raised (the CLI, the bench, the
//! soak, Monte Carlo).

use crate::scenario::{DEFAULT_SCENARIO_NAME, DEFAULT_SCENARIO_TOML, Scenario, parse_with_overrides};
use std::path::Path;

/// A scenario problem (or another bad input): exits with status 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadScenario(pub String);

/// Load the scenario file (or the embedded default) with overrides.
///
/// # Errors
/// [`BadScenario`] for unreadable or invalid files.
pub fn load_scenario(path: Option<&Path>, set: &[String]) -> anyhow::Result<Scenario> {
    let (text, name) = scenario_text(path)?;
    parse_with_overrides(&text, &name, set).map_err(|e| BadScenario(e.to_string()).into())
}

/// The scenario file's text and name (or the embedded default's).
///
/// # Errors
/// [`BadScenario`] for an unreadable file.
pub fn scenario_text(path: Option<&Path>) -> Result<(String, String), BadScenario> {
    Ok(match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| BadScenario(format!("cannot read scenario file {}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (DEFAULT_SCENARIO_TOML.to_string(), DEFAULT_SCENARIO_NAME.to_string()),
    })
}

/// Refuse a scenario that the process loop (`sailtow run`, `soak`,
/// `bench`, `replay`, `montecarlo --loop`, `sailtow-plant`, `sailtow-sail`)
/// cannot honour, with the reason, rather than run it differently.
///
/// `controller.control = "continuous"` evaluates the law at every RK4
/// stage; the loop sends one state per tick and applies the control that
/// comes back over the whole step: it samples by construction.
///
/// # Errors
/// [`BadScenario`] (status 2) naming the key, its value and why `command`
/// cannot run it.
pub fn refuse_in_loop(s: &Scenario, command: &str) -> Result<(), BadScenario> {
    if s.controller.control == crate::scenario::ControlMode::Continuous {
        return Err(BadScenario(format!(
            "scenario {}: controller.control = \"continuous\" cannot run in {command}: the process loop sends one \
             state per tick and holds the control that comes back over the step, so it samples by construction; \
             set controller.control = \"sampled\", or run the continuous law in `sailtow sim` (or `sailtow montecarlo` \
             without --loop)",
            s.name
        )));
    }
    Ok(())
}
