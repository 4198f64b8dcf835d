//! `sailtow soak`: the real-time loop for a long time, through the same
//! orchestrator and into the same run folder as `sailtow run`, with one
//! report per period: the plant writes a row of intervals.csv (and an
//! interval of latency.hlog), this process samples every child from /proc
//! into procs.csv and draws a progress line; at the end, a verdict against
//! the thresholds in soak.json and the exit status.

use super::args::{duration_s, fraction, positive, report_every_s};
use super::run::{loop_options, print_realtime, print_table, run_id_or_new};
use super::sim::{ScenarioArgs, run_dir};
use crate::gate::{Baseline, Report};
use crate::orchestrate::{RunOutcome, orchestrate_with};
use crate::rt::RtSettings;
use crate::soak::{Conclusion, Sampler, SoakPlan};
use anyhow::bail;
use clap::Args;
use std::io::Write;
use std::path::Path;
use std::path::PathBuf;
use std::process::ExitCode;

/// The exit statuses and the miss rate, for `sailtow soak --help`.
pub const AFTER_HELP: &str = "\
Exit status:
  0    pass: every threshold given was met
  1    a process failed, or a file could not be written
  2    bad input: a flag or scenario value (the message names it)
  3    miss rate above --max-miss-rate
  4    round-trip p99 above --max-p99-us
  5    both 3 and 4
  7    every threshold met, but a figure regressed against --baseline by more than --max-regression
  130  interrupted by SIGINT or SIGTERM (everything measured so far is written; verdict \"interrupted\")

Miss rate = (incomplete ticks + missed timer periods) / (ticks + missed timer periods): a tick is
incomplete when a control was not seen before the plant decided or was sent after its deadline; a
missed period is one the plant's timer skipped after an overrun (no state was published for it). p99
is the round trip (state out, last control seen) of every tick whose controls all came, late ones
included (uncensored), over the whole run, from summary.json.

The run folder holds what `sailtow run` writes, plus intervals.csv (one row per report period, by
the plant), procs.csv (each process sampled from /proc at each report) and soak.json (thresholds,
measured values, per-process peak RSS, RSS growth, faults, context switches, verdict).";

/// Flags of `sailtow soak`.
#[derive(Debug, Clone, Args)]
pub struct SoakArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// How long the loop runs: 90s, 10m, 1h, 1h30m or plain seconds; ticks = duration × loop.rate_hz.
    #[arg(long, value_name = "DURATION", value_parser = duration_s, required_unless_present = "compare")]
    pub duration: Option<f64>,
    /// One report per period (an intervals.csv row, a /proc sample of every process, the progress line).
    #[arg(long, value_name = "DURATION", default_value = "10s", value_parser = report_every_s)]
    pub report_every: f64,
    /// Run folder (default: runs/soak-<unix time>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Fail (exit 3) when the miss rate is above R, a fraction from 0 to 1 (see below).
    #[arg(long, value_name = "R", value_parser = fraction, allow_negative_numbers = true)]
    pub max_miss_rate: Option<f64>,
    /// Fail (exit 4) when the round-trip p99 over the whole run is above U µs.
    #[arg(long, value_name = "U", value_parser = positive, allow_negative_numbers = true)]
    pub max_p99_us: Option<f64>,
    /// A soak.json to compare with (needs --max-regression): the miss rate, the round trip's
    /// p99/p50 and the worst interval's p99 over the run's; exit 7 when one is worse by more.
    #[arg(long, value_name = "FILE", requires = "max_regression")]
    pub baseline: Option<PathBuf>,
    /// The change against --baseline allowed per figure, in % of its value, in [0, 1000].
    #[arg(long, value_name = "PCT", value_parser = super::args::regression_pct, allow_negative_numbers = true, requires = "baseline")]
    pub max_regression: Option<f64>,
    /// With --baseline: run nothing, gate this stored soak.json instead (a CI job that keeps
    /// its soak folders compares them so).
    #[arg(long, value_name = "FILE", requires = "baseline")]
    pub compare: Option<PathBuf>,
    /// Run id (default: a fresh one); service names are sailtow/<run id>/…
    #[arg(long)]
    pub run_id: Option<String>,
    /// No progress line and no table: print the verdict line only.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub rt: RtSettings,
    #[command(flatten)]
    pub live: super::sim::LiveArgs,
}

/// `h:mm:ss`, with tenths of a second when `tenths`.
fn hms(s: f64, tenths: bool) -> String {
    let ds = (s.max(0.0) * 10.0).floor() as u64;
    let whole = ds / 10;
    let t = format!("{}:{:02}:{:02}", whole / 3600, whole / 60 % 60, whole % 60);
    if tenths { format!("{t}.{}", ds % 10) } else { t }
}

/// The progress line on standard error: redrawn in place on a terminal,
/// a line per report otherwise.
struct ProgressLine {
    on: bool,
    tty: bool,
    drawn: bool,
    duration_s: f64,
    report_every_s: f64,
}

impl ProgressLine {
    fn draw(&mut self, sampler: &Sampler) {
        if !self.on {
            return;
        }
        let (t, rate, p99) = match sampler.last_interval() {
            Some((t, rate, p99)) => (t, rate, p99.map_or("–".into(), |p| format!("{p:.1} µs"))),
            None => (0.0, 0.0, "–".to_string()),
        };
        let rss = sampler.peak_rss().map_or("–".into(), |(n, kb)| format!("{:.1} MiB ({n})", kb as f64 / 1024.0));
        let line = format!(
            "soak {}/{}  {rate:.0} ticks/s  interval p99 {p99}  miss rate {:.4} %  max RSS {rss}",
            hms(t, self.report_every_s < 1.0),
            hms(self.duration_s, self.report_every_s < 1.0),
            100.0 * sampler.miss_rate_so_far()
        );
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r{line}   ");
            self.drawn = true;
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
    }

    fn finish(&mut self) {
        if self.drawn {
            eprintln!();
            self.drawn = false;
        }
    }
}

/// Run `sailtow soak`; returns the exit status (0, 3, 4, 5, 130; errors
/// are 1, bad input 2).
///
/// # Errors
/// Bad input ([`crate::load::BadScenario`], status 2), processes that fail, file errors.
pub fn run_soak(a: &SoakArgs) -> anyhow::Result<ExitCode> {
    if let (Some(new), Some(old), Some(pct)) = (&a.compare, &a.baseline, a.max_regression) {
        return Ok(crate::gate::compare_stored(Report::Soak, new, old, pct).map_err(crate::load::BadScenario)?);
    }
    let duration = a.duration.unwrap_or_default();
    let base = a.input.load()?;
    crate::load::refuse_in_loop(&base, "sailtow soak")?;
    if a.report_every > duration {
        return Err(crate::load::BadScenario(format!(
            "invalid value for '--report-every': {} s is longer than --duration {} s: there would be no report",
            a.report_every, duration
        ))
        .into());
    }
    let (ticks, sets) = crate::soak::plan(&base, duration)?;
    // A bad baseline fails now, not after the soak.
    let baseline = match (&a.baseline, a.max_regression) {
        (Some(p), Some(pct)) => Some(
            Baseline::load(Report::Soak, p, pct, base.sail.count, base.run_loop.rate_hz)
                .map_err(crate::load::BadScenario)?,
        ),
        _ => None,
    };
    let mut input = a.input.clone();
    for s in &a.input.set {
        if let Some(k) = crate::soak::replaced_key(s)
            && !a.quiet
        {
            eprintln!("soak: note: --set {s} is replaced: soak sets {k} from --duration (realtime mode)");
        }
    }
    input.set.extend(sets);
    let s = input.load()?;
    let run_id = run_id_or_new(a.run_id.as_deref())?;
    let dir = run_dir(a.out.as_deref(), "soak")?;
    crate::soak::clear_folder(&dir);
    let mut o = loop_options(&input, &s, &dir, run_id.clone(), &a.rt)?;
    o.plant_extra_args = vec!["--report-every-s".into(), a.report_every.to_string()];
    let mut sampler = Sampler::create(&dir, a.report_every)?;
    // SAFETY: isatty only inspects the descriptor.
    let tty = unsafe { libc::isatty(2) } == 1;
    let mut line =
        ProgressLine { on: !a.quiet, tty, drawn: false, duration_s: duration, report_every_s: a.report_every };
    if !a.quiet {
        eprintln!(
            "soak {run_id}: {} ({ticks} ticks at {} Hz), {} sails, a report every {} s, into {}",
            hms(duration, duration.fract() != 0.0),
            s.run_loop.rate_hz,
            s.sail.count,
            a.report_every,
            dir.display()
        );
    }
    let live = a.live.start(&dir, &s)?;
    if let Some(l) = &live {
        o.supervision_tap = Some(l.supervision_tap());
        o.plant_extra_args.extend(["--flush-every-s".into(), crate::live::FLUSH_EVERY_S.to_string()]);
    }
    let out = orchestrate_with(&o, &mut |procs| {
        if sampler.poll(procs) {
            line.draw(&sampler);
        }
    });
    line.finish();
    super::sim::finish_live(live, a.quiet)?;
    let out = out?;
    let plan = SoakPlan {
        run_id,
        duration_s: duration,
        report_every_s: a.report_every,
        ticks,
        max_miss_rate: a.max_miss_rate,
        max_p99_us: a.max_p99_us,
        baseline,
    };
    let c = crate::soak::conclude(&plan, &s, &o, &out, sampler)?;
    if !a.quiet {
        if let Some(sum) = &c.summary {
            print_table(sum);
        }
        print_realtime(&o.rt, &out);
        print_processes(&c);
    }
    if let Some(cmp) = &c.comparison {
        println!("{}", cmp.table());
    }
    println!("{}", verdict_line(a, &c, &dir));
    exit_status(&plan, &c, &out, &dir)
}

/// The last line: the verdict and the figures it was made from.
fn verdict_line(a: &SoakArgs, c: &Conclusion, dir: &Path) -> String {
    let verdict = c.verdict;
    match &c.measured {
        Some(m) => format!(
            "soak {verdict}: miss rate {:.4} % (max {}), round-trip p99 {:.1} µs (max {}), {} ticks in {:.1} s; {}",
            100.0 * m.miss_rate,
            a.max_miss_rate.map_or("none".into(), |r| format!("{:.4} %", 100.0 * r)),
            m.round_trip_p99_us,
            a.max_p99_us.map_or("none".into(), |u| format!("{u} µs")),
            m.ticks,
            m.loop_wall_s,
            dir.display()
        ),
        None => format!("soak {verdict}: the plant wrote no summary; {}", dir.display()),
    }
}

/// Each process's /proc figures as a table.
fn print_processes(c: &Conclusion) {
    println!(
        "  {:<8} {:>8} {:>12} {:>12} {:>12} {:>10} {:>10} {:>12} {:>8}",
        "process", "samples", "first RSS kB", "peak RSS kB", "growth kB", "minflt", "majflt", "ctxt vol/inv", "cpu s"
    );
    for p in &c.processes {
        println!(
            "  {:<8} {:>8} {:>12} {:>12} {:>+12} {:>10} {:>10} {:>12} {:>8.2}",
            p.process,
            p.samples,
            p.first_rss_kb,
            p.peak_rss_kb,
            p.rss_growth_kb,
            p.minflt,
            p.majflt,
            format!("{}/{}", p.voluntary_ctxt, p.nonvoluntary_ctxt),
            p.cpu_s
        );
    }
}

/// The exit status of the verdict; a failed run is an error (status 1).
fn exit_status(plan: &SoakPlan, c: &Conclusion, out: &RunOutcome, dir: &Path) -> anyhow::Result<ExitCode> {
    if c.code == 1 {
        bail!(
            "soak {} failed: {}; what was measured so far is in {}",
            plan.run_id,
            if out.failures.is_empty() { "the plant wrote no summary".into() } else { out.failures.join("; ") },
            dir.display()
        );
    }
    if c.code == 130 {
        eprintln!("interrupted: what was measured so far is in {}", dir.display());
    }
    Ok(ExitCode::from(c.code))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hours_minutes_seconds() {
        assert_eq!(hms(0.4, false), "0:00:00");
        assert_eq!(hms(0.5, true), "0:00:00.5");
        assert_eq!(hms(5430.0, false), "1:30:30");
    }
}
