//! `sailtow scenario …`: scenario files.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::scenario::{
    AvoidGain, ControlMode, ControllerKind, InitialOffsets, InitialVelocity, ModelKind, RandomShape, Scenario,
};

/// Scenario subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ScenarioCmd {
    /// Validate a scenario file: every problem at once, or a summary.
    Check {
        /// The scenario file (TOML; keys in config/README.md).
        file: PathBuf,
        /// Override a key before validating, e.g. --set sail.count=4 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

/// Run a scenario subcommand: status 0 when the file validates, 2 when it
/// cannot be read or does not validate (the problems go to stderr).
///
/// # Errors
/// None at present: bad input is reported and mapped to status 2 here.
pub fn run(cmd: &ScenarioCmd) -> anyhow::Result<ExitCode> {
    match cmd {
        ScenarioCmd::Check { file, set } => {
            let name = file.display().to_string();
            let text = match std::fs::read_to_string(file) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("error: cannot read scenario {name}: {e}");
                    return Ok(ExitCode::from(2));
                }
            };
            match crate::scenario::parse_with_overrides(&text, &name, set) {
                Ok(s) => {
                    println!("{}", summary(&s));
                    Ok(ExitCode::SUCCESS)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    Ok(ExitCode::from(2))
                }
            }
        }
    }
}

/// One paragraph: what the scenario runs.
#[must_use]
pub fn summary(s: &Scenario) -> String {
    let kind = match s.controller.kind {
        ControllerKind::Loose => "loose",
        ControllerKind::Tight => "tight",
    };
    let control = match s.controller.control {
        ControlMode::Continuous => "continuous",
        ControlMode::Sampled => "sampled",
    };
    let law = match s.controller.kind {
        ControllerKind::Loose => {
            let l = &s.controller.loose;
            format!("λz {:e} 1/s, w {:e} 1/s², L {} m", l.lambda_z, l.w, l.l_m)
        }
        ControllerKind::Tight => {
            let t = &s.controller.tight;
            let b = match t.b {
                AvoidGain::Value(b) => format!("{b}"),
                AvoidGain::Consistent => "consistent (eq 41)".to_owned(),
            };
            format!("c {}, d {}, b {b}, kA {:e}, kD {:e}, p {}", t.c, t.d, t.k_a, t.k_d, t.p)
        }
    };
    let model = match s.dynamics.model {
        ModelKind::Full => "full (eq 10)",
        ModelKind::Simplified => "simplified (eqs 17/18)",
    };
    let start = match &s.initial.offsets {
        InitialOffsets::Given(v) if v.iter().all(|p| *p == [0.0; 3]) => "at the reference points".to_owned(),
        InitialOffsets::Given(v) => format!("at {} given offsets", v.len()),
        InitialOffsets::Random { radius_m, seed, shape } => {
            let shape = match shape {
                RandomShape::Disc => "disc",
                RandomShape::Ball => "ball",
            };
            format!("random within {radius_m} m ({shape}, seed {seed})")
        }
    };
    let velocity = match s.initial.velocity {
        InitialVelocity::Zero => "zero velocity",
        InitialVelocity::DriftFree => "drift-free velocity",
    };
    let r = &s.run;
    format!(
        "scenario {} is valid: {kind} controller ({control}; {law}); {} sails of {} kg, {} m side, γ {}°; \
         displaced orbit ρ0 {} m, z0 {} m; {model} model, rk4, dt {} s; {} s ({:.2} days), {} ticks in every command, output every {} s; \
         start {start}, {velocity}",
        s.name,
        s.sail.count,
        s.sail.mass_kg,
        s.sail.side_m,
        s.sail.gamma_deg,
        s.orbit.rho0_m,
        s.orbit.z0_m,
        s.dynamics.dt_s,
        r.duration_s,
        r.duration_s / 86400.0,
        s.run_ticks(),
        r.output_every_s,
    ) + &injection_text(s)
}

/// "; injection: noise, faults" (empty without injection).
fn injection_text(s: &crate::scenario::Scenario) -> String {
    let n = s.sail.count;
    let on: Vec<&str> = [
        ("noise", s.noise.is_active(n)),
        ("actuator", s.actuator.is_active()),
        ("perturbation", s.perturbation.is_active()),
        ("faults", s.faults.is_active(n)),
        ("network", s.network.is_active()),
    ]
    .iter()
    .filter(|x| x.1)
    .map(|x| x.0)
    .collect();
    if on.is_empty() { String::new() } else { format!("; injection: {}", on.join(", ")) }
}
