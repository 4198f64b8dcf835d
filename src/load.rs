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
