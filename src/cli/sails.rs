//! `sailtow sails`: the sail host's half of a run across two hosts. It
//! starts the link's bridge (`sailtow-bridge sails`, which stands in for
//! the plant on this host) and the sail processes, and supervises them
//! until the plant host ends the run.

use super::sim::ScenarioArgs;
use crate::orchestrate::{bridge_exe, sail_groups, sh_quote, terminate, this_exe};
use anyhow::{Context, bail};
use clap::Args;
use std::process::{Child, Command, ExitStatus, Stdio};

/// Flags of `sailtow sails`.
#[derive(Debug, Clone, Args)]
pub struct SailsArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// The plant host's link, as its `sailtow run --listen` says: tcp/ADDR:PORT.
    #[arg(long, value_name = "tcp/HOST:PORT", value_parser = super::args::link_endpoint)]
    pub connect: String,
    /// The run id the plant host printed.
    #[arg(long, value_parser = run_id)]
    pub run_id: String,
    /// The sails played on this host (default: every sail of the scenario); the
    /// plant host's --remote-sails.
    #[arg(long, value_name = "LIST", value_delimiter = ',', num_args = 1)]
    pub sails: Vec<usize>,
    /// Of those, the sails left to foreign controllers on this host (e.g. the Python
    /// sail): not started; standard error says the command line for each.
    #[arg(long, value_name = "LIST", value_delimiter = ',', num_args = 1)]
    pub external_sails: Vec<usize>,
    /// Answer this host's sails inside the link's bridge, straight from Zenoh's
    /// callback, with sailtow's own law: no sail process and no iceoryx2 on this host,
    /// the fewest wake-ups a remote sail can cost.
    #[arg(long, conflicts_with = "external_sails")]
    pub in_bridge: bool,
    #[command(flatten)]
    pub rt: crate::rt::RtSettings,
}

fn run_id(s: &str) -> Result<String, String> {
    crate::msg::check_run_id(s).map(|()| s.to_string())
}

/// What `--in-bridge` cannot do with scenario `s` for `sails`: a lost
/// notification (`faults.lost_notify_sails`), since the bridge sends each
/// control onto the link itself, with no notification on this host to
/// lose.
///
/// # Errors
/// [`crate::load::BadScenario`] naming the key, its value and what to do.
pub fn refuse_in_bridge(s: &crate::scenario::Scenario, sails: &[usize]) -> Result<(), crate::load::BadScenario> {
    let lost: Vec<usize> = sails.iter().copied().filter(|&i| s.faults.loses_notify(i)).collect();
    if lost.is_empty() {
        return Ok(());
    }
    Err(crate::load::BadScenario(format!(
        "faults.lost_notify_sails = {lost:?}: with --in-bridge the bridge sends each control onto the link itself and no notification on this host can be lost; leave those sails out of faults.lost_notify_sails or run without --in-bridge"
    )))
}

/// Run `sailtow sails`.
///
/// # Errors
/// Bad flags (status 2), processes that cannot start or fail.
pub fn run(a: &SailsArgs) -> anyhow::Result<()> {
    let s = a.input.load()?;
    crate::load::refuse_in_loop(&s, "sailtow sails")?;
    let n = s.sail.count;
    let sails = if a.sails.is_empty() {
        (0..n).collect()
    } else {
        super::run::check_external_sails(&a.sails, n)
            .map_err(|e| crate::load::BadScenario(e.0.replace("--external-sails", "--sails")))?
    };
    let external = super::run::check_external_sails(&a.external_sails, n)?;
    if let Some(i) = external.iter().find(|i| !sails.contains(i)) {
        bail!(crate::load::BadScenario(format!(
            "--external-sails {i}: sail {i} is not among the sails of this host (--sails {sails:?})"
        )));
    }
    if a.in_bridge {
        refuse_in_bridge(&s, &sails)?;
        if a.rt != crate::rt::RtSettings::default() {
            bail!(crate::load::BadScenario(
                "--in-bridge: --rt-priority, --cpu-affinity, --mlockall, --timer-slack-ns and --cpu-dma-latency-us set the sail processes, and with --in-bridge there are none: drop them or run without --in-bridge".into()
            ));
        }
    }
    crate::node::catch_termination();
    let exe = this_exe()?;
    let bridge = bridge_exe(&exe)?;
    let mut common: Vec<String> = a.input.scenario.iter().map(|p| p.display().to_string()).collect();
    for o in &a.input.set {
        common.extend(["--set".into(), o.clone()]);
    }
    common.extend(["--run-id".into(), a.run_id.clone(), "--die-with-parent".into()]);
    let list = |v: &[usize]| v.iter().map(ToString::to_string).collect::<Vec<_>>().join(",");
    let spawn = |exe: &std::path::Path, args: &[String]| -> anyhow::Result<Child> {
        Command::new(exe)
            .args(args)
            .env(crate::clock::PARENT_PID_ENV, std::process::id().to_string())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("cannot start {}", exe.display()))
    };
    let mut b_args = vec!["sails".to_string()];
    b_args.extend(common.iter().cloned());
    b_args.extend(["--sails".into(), list(&sails), "--connect".into(), a.connect.clone()]);
    if a.in_bridge {
        b_args.push("--in-bridge".into());
    }
    let mut link = spawn(&bridge, &b_args)?;
    let ours: Vec<usize> = sails.iter().copied().filter(|i| !external.contains(i)).collect();
    let groups = if a.in_bridge {
        eprintln!(
            "sailtow sails: run {}: {} answered inside the link's bridge (--in-bridge): no sail process on this host",
            a.run_id,
            crate::node::sail::sails_label(&sails)
        );
        Vec::new()
    } else {
        sail_groups(ours, s.run_loop.sail_processes)
    };
    let mut sail_args = common.clone();
    sail_args.extend(a.rt.to_args());
    let mut procs: Vec<(String, Option<Child>)> = Vec::new();
    for g in &groups {
        let mut args = vec!["sail".to_string()];
        args.extend(sail_args.iter().cloned());
        args.extend(["--sail".into(), list(g)]);
        procs.push((crate::node::sail::sails_label(g), Some(spawn(&exe, &args)?)));
    }
    if !procs.is_empty() {
        let names: Vec<&str> = procs.iter().map(|(n, _)| n.as_str()).collect();
        let plural = if procs.len() == 1 { "" } else { "es" };
        eprintln!(
            "sailtow sails: run {}: {} sail process{plural} on this host ({})",
            a.run_id,
            procs.len(),
            names.join(", ")
        );
    }
    if !external.is_empty() {
        let mut tail: Vec<String> = a.input.set.iter().flat_map(|o| ["--set".to_owned(), sh_quote(o)]).collect();
        tail.extend(["--run-id".to_owned(), sh_quote(&a.run_id)]);
        let scen = a.input.scenario.as_ref().map(|p| sh_quote(&p.display().to_string()));
        let py = [scen.clone().map(|p| vec!["--scenario".to_owned(), p]).unwrap_or_default(), tail.clone()]
            .concat()
            .join(" ");
        let rs = [scen.into_iter().collect(), tail].concat().join(" ");
        eprintln!(
            "run {}: {} external on this host: start a controller for each within {} s (loop.connect_timeout_s), e.g.",
            a.run_id,
            crate::node::sail::sails_label(&external),
            s.run_loop.connect_timeout_s
        );
        for i in &external {
            eprintln!("  sailtow sail {rs} --sail {i}\n  python3 examples/python/sail_controller.py {py} --sail {i}");
        }
    }
    // Supervise every 20 ms until the bridge ends (the plant host ended
    // the run, or the link failed).
    let mut failures = Vec::new();
    let mut interrupted = false;
    let link_st: ExitStatus = loop {
        if crate::node::termination_requested() && !interrupted {
            interrupted = true;
            terminate(&link);
            for (_, c) in &procs {
                c.iter().for_each(terminate);
            }
        }
        if let Some(st) = link.try_wait().context("waiting for the bridge")? {
            break st;
        }
        for (name, c) in &mut procs {
            if let Some(ch) = c
                && let Some(st) = ch.try_wait().context("waiting for a sail")?
            {
                *c = None;
                if !st.success() && !interrupted {
                    eprintln!("sailtow sails: {name} exited with {st} while the run goes on");
                    failures.push(format!("{name} exited with {st}"));
                }
            }
        }
        crate::clock::sleep_ms(20);
    };
    // The sails got STOP (or see no state for loop.peer_timeout_s).
    let grace_s = if link_st.success() { 3.0 } else { s.run_loop.peer_timeout_s + 2.0 };
    let t = crate::clock::Stopwatch::start();
    for (name, c) in &mut procs {
        let Some(ch) = c else { continue };
        loop {
            if let Some(st) = ch.try_wait()? {
                if !st.success() && link_st.success() && !interrupted {
                    failures.push(format!("{name} exited with {st}"));
                }
                break;
            }
            if t.elapsed_s() > grace_s {
                let _ = ch.kill();
                let _ = ch.wait();
                failures.push(format!("{name} did not stop after the link ended: killed"));
                break;
            }
            crate::clock::sleep_ms(10);
        }
    }
    if interrupted {
        bail!("interrupted");
    }
    if !link_st.success() {
        failures
            .insert(0, format!("the link (sailtow-bridge sails) exited with {link_st} (its message above says why)"));
    }
    if !failures.is_empty() {
        bail!("run {}: {}", a.run_id, failures.join("; "));
    }
    println!("run {}: sails {} done; the run folder is on the plant host", a.run_id, list(&sails));
    Ok(())
}
