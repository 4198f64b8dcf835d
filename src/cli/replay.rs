//! `sailtow replay RUN_DIR`: re-run a recorded loop run in lockstep with
//! the same injected sequence, and check that the trajectory is the same
//! bit for bit.
//!
//! A run folder holds what that needs: input.json (the scenario text as
//! read and the `--set` overrides), summary.json (how many ticks ran) and
//! faults.csv. Noise, actuator errors, f_p and the sails' faults are drawn
//! again from their seeds (they are functions of seed, sail and tick); the
//! one thing a realtime run adds that no seed knows — which controls were
//! late — is in faults.csv as `late` rows, and the replaying plant treats
//! those controls as not sent.

use super::run::{execute, loop_options, run_id_or_new};
use super::sim::run_dir;
use crate::load::BadScenario;
use anyhow::{Context, bail};
use clap::Args;
use std::path::PathBuf;

/// Flags of `sailtow replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The run folder of a `sailtow run` (or soak) to replay.
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// Where the replay writes its own run folder (default: runs/replay-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print only the run folder and the verdict.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `sailtow replay`.
///
/// # Errors
/// A folder that is not a run folder (status 2); a replay whose trajectory
/// differs (status 1); failed processes.
pub fn run(a: &ReplayArgs) -> anyhow::Result<()> {
    let src = &a.run_dir;
    let input = crate::runfolder::read_input(src).map_err(|e| BadScenario(e.to_string()))?;
    let summary = crate::runfolder::read_summary(src)
        .map_err(|e| BadScenario(format!("{e} (is it a run folder of sailtow run?)")))?;
    let faults = src.join("faults.csv");
    if !faults.is_file() {
        return Err(
            BadScenario(format!("{}: no faults.csv (is it a run folder of sailtow run?)", src.display())).into()
        );
    }
    let (text, name, mut set) = (input.scenario_text.as_str(), input.scenario_name.as_str(), input.set.clone());
    let ticks = summary.counts.ticks;
    if ticks == 0 {
        return Err(BadScenario(format!("{}: the recorded run ran no tick: nothing to replay", src.display())).into());
    }
    set.push("loop.mode=lockstep".into());
    set.push(format!("loop.ticks={ticks}"));
    let s = crate::scenario::parse_with_overrides(text, name, &set).map_err(|e| BadScenario(e.to_string()))?;
    crate::load::refuse_in_loop(&s, "sailtow replay")?;
    let dir = run_dir(a.out.as_deref(), "replay")?;
    if dir.canonicalize().ok() == src.canonicalize().ok() {
        return Err(BadScenario("--out must not be the recorded run folder itself".into()).into());
    }
    // The processes read the scenario from a file: the recorded text.
    let scen = dir.join("replayed-scenario.toml");
    std::fs::write(&scen, text).with_context(|| format!("cannot write {}", scen.display()))?;
    let input = super::sim::ScenarioArgs { scenario: Some(scen), set };
    let mut o = loop_options(&input, &s, &dir, run_id_or_new(None)?, &crate::rt::RtSettings::default())?;
    o.status_line = !a.quiet;
    o.plant_extra_args = vec!["--replay-late".into(), faults.display().to_string()];
    let replayed = execute(&o, &s, a.quiet)?;
    let (h0, h1) = (&summary.trajectory_hash, &replayed.trajectory_hash);
    let t0 = std::fs::read(src.join("trajectory.csv")).with_context(|| format!("cannot read {}", src.display()))?;
    let t1 = std::fs::read(dir.join("trajectory.csv")).context("cannot read the replay's trajectory.csv")?;
    let recorded_late = summary.injected.late;
    let applied = replayed.counts.replay_late_applied;
    if applied != recorded_late {
        bail!(
            "the replay re-applied {applied} late controls, the recording logged {recorded_late} (faults.csv and summary.json disagree)"
        );
    }
    let same = t0 == t1 && h0 == h1;
    println!(
        "replay of {} ({} ticks, {} late controls re-applied): trajectory {} (hash {h0} → {h1})",
        src.display(),
        ticks,
        applied,
        if same { "bit-identical" } else { "DIFFERS" }
    );
    if !same {
        bail!("the replay's trajectory.csv differs from the recording's ({} vs {})", dir.display(), src.display());
    }
    Ok(())
}
