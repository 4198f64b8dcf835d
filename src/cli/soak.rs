//! `sailtow soak`: the real-time loop for a long time, through the same
//! orchestrator and into the same run folder as `sailtow run`, with one
//! report per period: the plant writes a row of intervals.csv (and an
//! interval of latency.hlog), this process samples every child from /proc
//! into procs.csv and draws a progress line; at the end, a verdict against
//! the thresholds in soak.json and the exit status.

use super::args::{duration_s, fraction, positive, report_every_s};
use super::run::{finish_run, loop_options, print_realtime, print_table, run_id_or_new};
use super::sim::{BadScenario, ScenarioArgs, run_dir};
use crate::orchestrate::{LiveProcesses, orchestrate_with};
use crate::procfs::ProcSample;
use crate::rt::RtSettings;
use crate::runfolder::INTERVALS_HEADER;
use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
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
  130  interrupted by SIGINT or SIGTERM (everything measured so far is written; verdict \"interrupted\")

Miss rate = (incomplete ticks + missed timer periods) / (ticks + missed timer periods): a tick is
incomplete when a control came after its deadline; a missed period is one the plant's timer skipped
after an overrun (no state was published for it). p99 is the round trip (state out, all controls in)
of the complete ticks over the whole run, from summary.json.

The run folder holds what `sailtow run` writes, plus intervals.csv (one row per report period, by
the plant), procs.csv (each process sampled from /proc at each report) and soak.json (thresholds,
measured values, per-process peak RSS, RSS growth, faults, context switches, verdict).";

/// Flags of `sailtow soak`.
#[derive(Debug, Clone, Args)]
pub struct SoakArgs {
    #[command(flatten)]
    pub input: ScenarioArgs,
    /// How long the loop runs: 90s, 10m, 1h, 1h30m or plain seconds; ticks = duration × loop.rate_hz.
    #[arg(long, value_name = "DURATION", value_parser = duration_s)]
    pub duration: f64,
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
    /// Run id (default: a fresh one); service names are sailtow/<run id>/…
    #[arg(long)]
    pub run_id: Option<String>,
    /// No progress line and no table: print the verdict line only.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub rt: RtSettings,
}

/// Header of procs.csv.
pub const PROCS_HEADER: &str = "t_s,process,pid,rss_kb,minflt,majflt,voluntary_ctxt,nonvoluntary_ctxt,cpu_s";

/// Column `name` of intervals.csv.
fn col(name: &str) -> usize {
    INTERVALS_HEADER.split(',').position(|c| c == name).unwrap_or(usize::MAX)
}

/// One row of intervals.csv, the columns the soak uses.
#[derive(Debug, Clone, Copy, PartialEq)]
struct IntervalRow {
    t_s: f64,
    interval_s: f64,
    ticks: u64,
    interval_ticks: u64,
    incomplete: u64,
    missed: u64,
    late: u64,
    rtt_p99_us: Option<f64>,
}

impl IntervalRow {
    fn parse(line: &str) -> Option<Self> {
        let c: Vec<&str> = line.split(',').collect();
        let f = |n: &str| c.get(col(n))?.parse::<f64>().ok();
        let u = |n: &str| c.get(col(n))?.parse::<u64>().ok();
        Some(Self {
            t_s: f("t_s")?,
            interval_s: f("interval_s")?,
            ticks: u("ticks")?,
            interval_ticks: u("interval_ticks")?,
            incomplete: u("interval_incomplete")?,
            missed: u("interval_missed")?,
            late: u("interval_late")?,
            rtt_p99_us: f("rtt_p99_us"),
        })
    }
}

/// Reads the rows the plant appends to intervals.csv, as they come.
#[derive(Debug)]
struct IntervalsTail {
    path: PathBuf,
    file: Option<File>,
    pending: String,
    rows: Vec<IntervalRow>,
}

impl IntervalsTail {
    fn new(path: PathBuf) -> Self {
        Self { path, file: None, pending: String::new(), rows: Vec::new() }
    }

    /// Read what was appended; returns how many new rows.
    fn poll(&mut self) -> usize {
        if self.file.is_none() {
            self.file = File::open(&self.path).ok();
        }
        let Some(f) = &mut self.file else { return 0 };
        let before = self.rows.len();
        if f.read_to_string(&mut self.pending).is_err() {
            return 0;
        }
        while let Some(nl) = self.pending.find('\n') {
            let line: String = self.pending.drain(..=nl).collect();
            if let Some(r) = IntervalRow::parse(line.trim_end()) {
                self.rows.push(r);
            }
        }
        self.rows.len() - before
    }

    fn last(&self) -> Option<&IntervalRow> {
        self.rows.last()
    }

    /// (incomplete + missed) / (ticks + missed) over the rows so far.
    fn miss_rate(&self) -> f64 {
        let (mut t, mut inc, mut mis) = (0u64, 0u64, 0u64);
        for r in &self.rows {
            t += r.interval_ticks;
            inc += r.incomplete;
            mis += r.missed;
        }
        miss_rate(t, inc, mis)
    }
}

/// The miss rate (see [`AFTER_HELP`]); 0 when nothing was scheduled.
#[must_use]
pub fn miss_rate(ticks: u64, incomplete: u64, missed: u64) -> f64 {
    if ticks + missed == 0 { 0.0 } else { (incomplete + missed) as f64 / (ticks + missed) as f64 }
}

/// What the samples of one process (name) add up to.
#[derive(Debug, Default)]
struct ProcAgg {
    first: Option<ProcSample>,
    last: Option<ProcSample>,
    peak_rss_kb: u64,
    samples: u64,
    /// The last sample of each incarnation (a restarted sail has a new pid).
    per_pid: BTreeMap<u32, ProcSample>,
}

/// Per process in soak.json.
#[derive(Debug, Serialize)]
struct ProcReport {
    process: String,
    pids: Vec<u32>,
    samples: u64,
    first_rss_kb: u64,
    last_rss_kb: u64,
    peak_rss_kb: u64,
    rss_growth_kb: i64,
    minflt: u64,
    majflt: u64,
    voluntary_ctxt: u64,
    nonvoluntary_ctxt: u64,
    cpu_s: f64,
}

impl ProcAgg {
    fn report(&self, process: &str) -> ProcReport {
        let sum = |f: fn(&ProcSample) -> u64| self.per_pid.values().map(f).sum::<u64>();
        let first = self.first.map_or(0, |s| s.rss_kb);
        let last = self.last.map_or(0, |s| s.rss_kb);
        ProcReport {
            process: process.to_string(),
            pids: self.per_pid.keys().copied().collect(),
            samples: self.samples,
            first_rss_kb: first,
            last_rss_kb: last,
            peak_rss_kb: self.peak_rss_kb,
            rss_growth_kb: last as i64 - first as i64,
            minflt: sum(|s| s.minflt),
            majflt: sum(|s| s.majflt),
            voluntary_ctxt: sum(|s| s.voluntary_ctxt),
            nonvoluntary_ctxt: sum(|s| s.nonvoluntary_ctxt),
            cpu_s: sum(|s| s.cpu_ns) as f64 / 1e9,
        }
    }
}

/// The soak's side of a report: /proc samples into procs.csv, the
/// progress line.
struct Sampler {
    start: crate::clock::Stopwatch,
    report_every_s: f64,
    duration_s: f64,
    last_report_s: f64,
    procs_csv: BufWriter<File>,
    write_error: Option<std::io::Error>,
    procs: BTreeMap<String, ProcAgg>,
    order: Vec<String>,
    intervals: IntervalsTail,
    progress: bool,
    tty: bool,
    drawn: bool,
}

/// `h:mm:ss`, with tenths of a second when `tenths`.
fn hms(s: f64, tenths: bool) -> String {
    let ds = (s.max(0.0) * 10.0).floor() as u64;
    let whole = ds / 10;
    let t = format!("{}:{:02}:{:02}", whole / 3600, whole / 60 % 60, whole % 60);
    if tenths { format!("{t}.{}", ds % 10) } else { t }
}

impl Sampler {
    /// A supervision poll: a report when the plant wrote a new intervals.csv
    /// row, or when none came for two periods (before the loop starts, or a
    /// stuck plant).
    fn poll(&mut self, live: &LiveProcesses) {
        let now_s = self.start.elapsed_s();
        let new_rows = self.intervals.poll();
        if new_rows > 0 || now_s - self.last_report_s >= 2.0 * self.report_every_s {
            self.last_report_s = now_s;
            self.sample(now_s, live);
            self.draw();
        }
    }

    fn sample(&mut self, now_s: f64, live: &LiveProcesses) {
        for (name, pid) in live {
            let Some(s) = crate::procfs::sample(*pid) else { continue };
            if let Err(e) = writeln!(
                self.procs_csv,
                "{now_s:.3},{name},{pid},{},{},{},{},{},{:.3}",
                s.rss_kb,
                s.minflt,
                s.majflt,
                s.voluntary_ctxt,
                s.nonvoluntary_ctxt,
                s.cpu_s()
            ) {
                self.write_error.get_or_insert(e);
            }
            if !self.procs.contains_key(name) {
                self.order.push(name.clone());
            }
            let a = self.procs.entry(name.clone()).or_default();
            a.first.get_or_insert(s);
            a.last = Some(s);
            a.peak_rss_kb = a.peak_rss_kb.max(s.rss_kb);
            a.samples += 1;
            a.per_pid.insert(*pid, s);
        }
        if let Err(e) = self.procs_csv.flush() {
            self.write_error.get_or_insert(e);
        }
    }

    /// The largest RSS seen so far, and whose.
    fn peak_rss(&self) -> Option<(&str, u64)> {
        self.order.iter().filter_map(|n| Some((n.as_str(), self.procs.get(n)?.peak_rss_kb))).max_by_key(|(_, r)| *r)
    }

    fn draw(&mut self) {
        if !self.progress {
            return;
        }
        let (t, rate, p99) = match self.intervals.last() {
            Some(r) => (
                r.t_s,
                if r.interval_s > 0.0 { r.interval_ticks as f64 / r.interval_s } else { 0.0 },
                r.rtt_p99_us.map_or("–".into(), |p| format!("{p:.1} µs")),
            ),
            None => (0.0, 0.0, "–".to_string()),
        };
        let rss = self.peak_rss().map_or("–".into(), |(n, kb)| format!("{:.1} MiB ({n})", kb as f64 / 1024.0));
        let line = format!(
            "soak {}/{}  {rate:.0} ticks/s  interval p99 {p99}  miss rate {:.4} %  max RSS {rss}",
            hms(t, self.report_every_s < 1.0),
            hms(self.duration_s, self.report_every_s < 1.0),
            100.0 * self.intervals.miss_rate()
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

    fn finish_line(&mut self) {
        if self.drawn {
            eprintln!();
            self.drawn = false;
        }
    }
}

/// What the soak measured, in soak.json.
#[derive(Debug, Serialize)]
struct Measured {
    ticks: u64,
    incomplete: u64,
    missed: u64,
    late: u64,
    miss_rate: f64,
    round_trip_p50_us: f64,
    round_trip_p99_us: f64,
    round_trip_p999_us: f64,
    round_trip_max_us: f64,
    achieved_rate_hz: f64,
    loop_wall_s: f64,
    intervals: usize,
    worst_interval_p99_us: Option<f64>,
    worst_interval_t_s: Option<f64>,
    intervals_with_misses: usize,
}

fn measured(sum: &Value, tail: &IntervalsTail) -> Measured {
    let c = &sum["counts"];
    let g = |k: &str| c[k].as_u64().unwrap_or(0);
    let rt = &sum["round_trip"];
    let h = |k: &str| rt[k].as_f64().unwrap_or(f64::NAN);
    let worst =
        tail.rows.iter().filter_map(|r| Some((r, r.rtt_p99_us?))).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(r, _)| r);
    Measured {
        ticks: g("ticks"),
        incomplete: g("incomplete"),
        missed: g("missed"),
        late: c["late_per_sail"].as_array().map_or(0, |a| a.iter().filter_map(Value::as_u64).sum()),
        miss_rate: miss_rate(g("ticks"), g("incomplete"), g("missed")),
        round_trip_p50_us: h("p50_us"),
        round_trip_p99_us: h("p99_us"),
        round_trip_p999_us: h("p999_us"),
        round_trip_max_us: h("max_us"),
        achieved_rate_hz: sum["achieved_rate_hz"].as_f64().unwrap_or(0.0),
        loop_wall_s: sum["wall_s"].as_f64().unwrap_or(0.0),
        intervals: tail.rows.len(),
        worst_interval_p99_us: worst.and_then(|r| r.rtt_p99_us),
        worst_interval_t_s: worst.map(|r| r.t_s),
        intervals_with_misses: tail.rows.iter().filter(|r| r.incomplete + r.missed > 0).count(),
    }
}

/// The verdict and the exit status.
fn verdict(
    interrupted: bool,
    failed: bool,
    m: Option<&Measured>,
    max_miss_rate: Option<f64>,
    max_p99_us: Option<f64>,
) -> (&'static str, u8) {
    if interrupted {
        return ("interrupted", 130);
    }
    let Some(m) = m.filter(|_| !failed) else { return ("process_failed", 1) };
    let miss = max_miss_rate.is_some_and(|r| m.miss_rate > r);
    let p99 = max_p99_us.is_some_and(|u| m.round_trip_p99_us > u);
    match (miss, p99) {
        (false, false) => ("pass", 0),
        (true, false) => ("miss_rate_exceeded", 3),
        (false, true) => ("p99_exceeded", 4),
        (true, true) => ("miss_rate_and_p99_exceeded", 5),
    }
}

/// Run `sailtow soak`; returns the exit status (0, 3, 4, 5, 130; errors
/// are 1, bad input 2).
///
/// # Errors
/// Bad input ([`BadScenario`], status 2), processes that fail, file errors.
#[allow(clippy::too_many_lines)]
pub fn run_soak(a: &SoakArgs) -> anyhow::Result<ExitCode> {
    let base = a.input.load()?;
    let ticks = (a.duration * base.run_loop.rate_hz).round().max(1.0);
    if ticks > 1e12 {
        bail!(BadScenario(format!(
            "invalid value for '--duration': {} s at loop.rate_hz = {} Hz is {ticks:.0} ticks; at most 1e12 are allowed",
            a.duration, base.run_loop.rate_hz
        )));
    }
    let ticks = ticks as u64;
    let forced = ["loop.mode", "loop.ticks", "run.duration_s"];
    let mut input = a.input.clone();
    for s in &a.input.set {
        if let Some(k) = forced.iter().find(|k| s.split('=').next().map(str::trim) == Some(**k))
            && !a.quiet
        {
            eprintln!("soak: note: --set {s} is replaced: soak sets {k} from --duration (realtime mode)");
        }
    }
    input.set.extend([
        "loop.mode=realtime".to_string(),
        format!("loop.ticks={ticks}"),
        format!("run.duration_s={}", ticks as f64 * base.dynamics.dt_s),
    ]);
    let s = input.load()?;
    let run_id = run_id_or_new(a.run_id.as_deref())?;
    let dir = run_dir(a.out.as_deref(), "soak")?;
    // The folder is the soak's: files of an earlier run there must not be
    // read as this one's.
    for f in ["intervals.csv", "procs.csv", "soak.json", "summary.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let mut o = loop_options(&input, &s, &dir, run_id.clone(), &a.rt)?;
    o.plant_extra_args = vec!["--report-every-s".into(), a.report_every.to_string()];
    let procs_path = dir.join("procs.csv");
    let mut procs_csv =
        BufWriter::new(File::create(&procs_path).with_context(|| format!("cannot create {}", procs_path.display()))?);
    writeln!(procs_csv, "{PROCS_HEADER}").with_context(|| format!("cannot write {}", procs_path.display()))?;
    // SAFETY: isatty only inspects the descriptor.
    let tty = unsafe { libc::isatty(2) } == 1;
    let mut sampler = Sampler {
        start: crate::clock::Stopwatch::start(),
        report_every_s: a.report_every,
        duration_s: a.duration,
        last_report_s: 0.0,
        procs_csv,
        write_error: None,
        procs: BTreeMap::new(),
        order: Vec::new(),
        intervals: IntervalsTail::new(dir.join("intervals.csv")),
        progress: !a.quiet,
        tty,
        drawn: false,
    };
    if !a.quiet {
        eprintln!(
            "soak {run_id}: {} ({ticks} ticks at {} Hz), {} sails, a report every {} s, into {}",
            hms(a.duration, a.duration.fract() != 0.0),
            s.run_loop.rate_hz,
            s.sail.count,
            a.report_every,
            dir.display()
        );
    }
    let out = orchestrate_with(&o, &mut |live| sampler.poll(live))?;
    sampler.finish_line();
    let elapsed_s = sampler.start.elapsed_s();
    sampler.intervals.poll();
    let summary = finish_run(&dir, &s, &o, &out)?;
    let m = summary.as_ref().map(|sum| measured(sum, &sampler.intervals));
    let failed = !out.failures.is_empty() || summary.is_none();
    let (verdict, code) = verdict(out.interrupted, failed, m.as_ref(), a.max_miss_rate, a.max_p99_us);
    let processes: Vec<ProcReport> =
        sampler.order.iter().filter_map(|n| Some(sampler.procs.get(n)?.report(n))).collect();
    let report = serde_json::json!({
        "verdict": verdict,
        "exit_code": code,
        "run_id": run_id,
        "run_folder": dir.display().to_string(),
        "duration_s": a.duration,
        "report_every_s": a.report_every,
        "rate_hz": s.run_loop.rate_hz,
        "ticks_planned": ticks,
        "elapsed_s": elapsed_s,
        "interrupted": out.interrupted,
        "thresholds": { "max_miss_rate": a.max_miss_rate, "max_p99_us": a.max_p99_us },
        "miss_rate_definition": "(incomplete ticks + missed timer periods) / (ticks + missed timer periods)",
        "p99_definition": "round trip (state published to all controls in) of the complete ticks, whole run, summary.json round_trip.p99_us",
        "measured": m,
        "processes": processes,
        "process_failures": out.failures,
        "realtime_settings": summary.as_ref().map(|v| v["realtime_settings"].clone()),
    });
    let soak_path = dir.join("soak.json");
    std::fs::write(&soak_path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", soak_path.display()))?;
    if let Some(e) = sampler.write_error {
        bail!("cannot write {}: {e}", procs_path.display());
    }
    let verdict_line = match &m {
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
    };
    if !a.quiet {
        if let Some(sum) = &summary {
            print_table(sum);
        }
        print_realtime(&o.rt, &out);
        println!(
            "  {:<8} {:>8} {:>12} {:>12} {:>12} {:>10} {:>10} {:>12} {:>8}",
            "process",
            "samples",
            "first RSS kB",
            "peak RSS kB",
            "growth kB",
            "minflt",
            "majflt",
            "ctxt vol/inv",
            "cpu s"
        );
        for p in &processes {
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
    println!("{verdict_line}");
    if code == 1 {
        bail!(
            "soak {run_id} failed: {}; what was measured so far is in {}",
            if out.failures.is_empty() { "the plant wrote no summary".into() } else { out.failures.join("; ") },
            dir.display()
        );
    }
    if code == 130 {
        eprintln!("interrupted: what was measured so far is in {}", dir.display());
    }
    Ok(ExitCode::from(code))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_rows_parse_by_the_plants_header() {
        let r = IntervalRow::parse("1.000000,0.500000,1000,500,3,1,4,120.000,180.000,900.000").unwrap();
        assert_eq!(
            r,
            IntervalRow {
                t_s: 1.0,
                interval_s: 0.5,
                ticks: 1000,
                interval_ticks: 500,
                incomplete: 3,
                missed: 1,
                late: 4,
                rtt_p99_us: Some(180.0)
            }
        );
        assert_eq!(IntervalRow::parse("2.0,1.0,10,10,0,0,0,,,").unwrap().rtt_p99_us, None);
        assert_eq!(IntervalRow::parse(INTERVALS_HEADER), None);
    }

    #[test]
    fn the_verdict_and_its_exit_status() {
        let m = |miss_rate: f64, p99: f64| Measured {
            ticks: 1000,
            incomplete: 0,
            missed: 0,
            late: 0,
            miss_rate,
            round_trip_p50_us: 1.0,
            round_trip_p99_us: p99,
            round_trip_p999_us: p99,
            round_trip_max_us: p99,
            achieved_rate_hz: 1000.0,
            loop_wall_s: 1.0,
            intervals: 1,
            worst_interval_p99_us: None,
            worst_interval_t_s: None,
            intervals_with_misses: 0,
        };
        assert_eq!(verdict(false, false, Some(&m(0.1, 100.0)), None, None), ("pass", 0));
        assert_eq!(verdict(false, false, Some(&m(0.1, 100.0)), Some(0.1), Some(100.0)), ("pass", 0));
        assert_eq!(verdict(false, false, Some(&m(0.2, 100.0)), Some(0.1), Some(100.0)).1, 3);
        assert_eq!(verdict(false, false, Some(&m(0.1, 101.0)), Some(0.1), Some(100.0)).1, 4);
        assert_eq!(verdict(false, false, Some(&m(0.2, 101.0)), Some(0.1), Some(100.0)).1, 5);
        assert_eq!(verdict(true, true, Some(&m(0.2, 101.0)), Some(0.1), Some(100.0)), ("interrupted", 130));
        assert_eq!(verdict(false, true, Some(&m(0.0, 1.0)), None, None), ("process_failed", 1));
        assert_eq!(verdict(false, false, None, None, None), ("process_failed", 1));
        assert_eq!(miss_rate(98, 2, 2), 0.04);
        assert_eq!(miss_rate(0, 0, 0), 0.0);
    }

    #[test]
    fn hours_minutes_seconds() {
        assert_eq!(hms(0.4, false), "0:00:00");
        assert_eq!(hms(0.5, true), "0:00:00.5");
        assert_eq!(hms(5430.0, false), "1:30:30");
    }
}
