//! The soak's measurements, apart from its command line: how a duration
//! becomes a run, the /proc sampler on the orchestrator's poll (procs.csv,
//! intervals.csv followed as the plant appends it), and at the end what was
//! measured, the verdict against the thresholds and soak.json.

use crate::finish::finish_run;
use crate::load::BadScenario;
use crate::orchestrate::{LiveProcesses, RunOptions, RunOutcome};
use crate::procfs::ProcSample;
use crate::runfolder::{INTERVALS_HEADER, LoopSummary, PROCS_HEADER, SOAK_FILE};
use crate::scenario::{MAX_TICKS, Scenario};
use anyhow::{Context, bail};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// The keys a soak sets itself (from `--duration`, in realtime mode).
pub const FORCED_KEYS: [&str; 3] = ["loop.mode", "loop.ticks", "run.duration_s"];

/// How many ticks `duration_s` of scenario `base` is, and the `--set`
/// overrides that make the run a soak of that length.
///
/// # Errors
/// [`BadScenario`] (status 2) beyond [`MAX_TICKS`] ticks.
pub fn plan(base: &Scenario, duration_s: f64) -> anyhow::Result<(u64, Vec<String>)> {
    let ticks = (duration_s * base.run_loop.rate_hz).round().max(1.0);
    if ticks > MAX_TICKS as f64 {
        bail!(BadScenario(format!(
            "invalid value for '--duration': {} s at loop.rate_hz = {} Hz is {ticks:.0} ticks; a run has at most {MAX_TICKS}",
            duration_s, base.run_loop.rate_hz
        )));
    }
    let ticks = ticks as u64;
    let sets = vec![
        "loop.mode=realtime".to_string(),
        format!("loop.ticks={ticks}"),
        format!("run.duration_s={}", ticks as f64 * base.dynamics.dt_s),
    ];
    Ok((ticks, sets))
}

/// The key of `--set` override `s` when a soak replaces it ([`FORCED_KEYS`]).
#[must_use]
pub fn replaced_key(s: &str) -> Option<&'static str> {
    FORCED_KEYS.iter().find(|k| s.split('=').next().map(str::trim) == Some(**k)).copied()
}

/// Remove the soak's files of an earlier run in `dir`: the folder is the
/// soak's, and they must not be read as this one's.
pub fn clear_folder(dir: &Path) {
    for f in ["intervals.csv", "procs.csv", SOAK_FILE, "summary.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
}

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

/// The miss rate (`sailtow soak --help` defines it); 0 when nothing was scheduled.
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
pub struct ProcReport {
    /// "plant" or "sail <i>".
    pub process: String,
    /// Every pid it had (a restarted sail has a new one).
    pub pids: Vec<u32>,
    /// /proc samples taken.
    pub samples: u64,
    /// RSS at the first sample [kB].
    pub first_rss_kb: u64,
    /// RSS at the last sample [kB].
    pub last_rss_kb: u64,
    /// Largest RSS sampled [kB].
    pub peak_rss_kb: u64,
    /// Last − first RSS [kB].
    pub rss_growth_kb: i64,
    /// Minor page faults, summed over its incarnations.
    pub minflt: u64,
    /// Major page faults, summed over its incarnations.
    pub majflt: u64,
    /// Voluntary context switches, summed.
    pub voluntary_ctxt: u64,
    /// Involuntary context switches, summed.
    pub nonvoluntary_ctxt: u64,
    /// CPU time, summed [s].
    pub cpu_s: f64,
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

/// The soak's side of a report: /proc samples of every live process into
/// procs.csv, on the orchestrator's poll.
pub struct Sampler {
    start: crate::clock::Stopwatch,
    report_every_s: f64,
    last_report_s: f64,
    procs_path: PathBuf,
    procs_csv: BufWriter<File>,
    write_error: Option<std::io::Error>,
    procs: BTreeMap<String, ProcAgg>,
    order: Vec<String>,
    intervals: IntervalsTail,
}

impl Sampler {
    /// Create procs.csv in `dir` (with its header); follow intervals.csv
    /// there.
    ///
    /// # Errors
    /// When procs.csv cannot be created.
    pub fn create(dir: &Path, report_every_s: f64) -> anyhow::Result<Self> {
        let procs_path = dir.join("procs.csv");
        let mut procs_csv = BufWriter::new(
            File::create(&procs_path).with_context(|| format!("cannot create {}", procs_path.display()))?,
        );
        writeln!(procs_csv, "{PROCS_HEADER}").with_context(|| format!("cannot write {}", procs_path.display()))?;
        Ok(Self {
            start: crate::clock::Stopwatch::start(),
            report_every_s,
            last_report_s: 0.0,
            procs_path,
            procs_csv,
            write_error: None,
            procs: BTreeMap::new(),
            order: Vec::new(),
            intervals: IntervalsTail::new(dir.join("intervals.csv")),
        })
    }

    /// A supervision poll: a report when the plant wrote a new intervals.csv
    /// row, or when none came for two periods (before the loop starts, or a
    /// stuck plant). True when it reported (sampled).
    pub fn poll(&mut self, live: &LiveProcesses) -> bool {
        let now_s = self.start.elapsed_s();
        let new_rows = self.intervals.poll();
        if new_rows > 0 || now_s - self.last_report_s >= 2.0 * self.report_every_s {
            self.last_report_s = now_s;
            self.sample(now_s, live);
            return true;
        }
        false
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
    #[must_use]
    pub fn peak_rss(&self) -> Option<(&str, u64)> {
        self.order.iter().filter_map(|n| Some((n.as_str(), self.procs.get(n)?.peak_rss_kb))).max_by_key(|(_, r)| *r)
    }

    /// The last intervals.csv row: (t_s, ticks per second, round-trip p99 [µs]).
    #[must_use]
    pub fn last_interval(&self) -> Option<(f64, f64, Option<f64>)> {
        self.intervals.last().map(|r| {
            (r.t_s, if r.interval_s > 0.0 { r.interval_ticks as f64 / r.interval_s } else { 0.0 }, r.rtt_p99_us)
        })
    }

    /// The miss rate over the intervals so far.
    #[must_use]
    pub fn miss_rate_so_far(&self) -> f64 {
        self.intervals.miss_rate()
    }

    /// Each process's figures, in the order first seen.
    fn processes(&self) -> Vec<ProcReport> {
        self.order.iter().filter_map(|n| Some(self.procs.get(n)?.report(n))).collect()
    }
}

/// What the soak measured, in soak.json.
#[derive(Debug, Serialize)]
pub struct Measured {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks with a control after the deadline.
    pub incomplete: u64,
    /// Timer periods skipped.
    pub missed: u64,
    /// Late controls, all sails.
    pub late: u64,
    /// See `sailtow soak --help`.
    pub miss_rate: f64,
    /// Whole-run round trip p50 [µs].
    pub round_trip_p50_us: f64,
    /// Whole-run round trip p99 [µs].
    pub round_trip_p99_us: f64,
    /// Whole-run round trip p99.9 [µs].
    pub round_trip_p999_us: f64,
    /// Whole-run round trip max [µs].
    pub round_trip_max_us: f64,
    /// Ticks per wall second.
    pub achieved_rate_hz: f64,
    /// Wall time of the tick loop [s].
    pub loop_wall_s: f64,
    /// intervals.csv rows.
    pub intervals: usize,
    /// The largest interval p99 [µs].
    pub worst_interval_p99_us: Option<f64>,
    /// When it ended [s].
    pub worst_interval_t_s: Option<f64>,
    /// Intervals with an incomplete tick or a missed period.
    pub intervals_with_misses: usize,
}

fn measured(sum: &LoopSummary, tail: &IntervalsTail) -> Measured {
    let c = &sum.counts;
    let rt = &sum.round_trip;
    // A figure summary.json has as null (not a number) counts as 0 here.
    let or_zero = |x: f64| if x.is_nan() { 0.0 } else { x };
    let worst =
        tail.rows.iter().filter_map(|r| Some((r, r.rtt_p99_us?))).max_by(|a, b| a.1.total_cmp(&b.1)).map(|(r, _)| r);
    Measured {
        ticks: c.ticks,
        incomplete: c.incomplete,
        missed: c.missed,
        late: c.late_per_sail.iter().sum(),
        miss_rate: miss_rate(c.ticks, c.incomplete, c.missed),
        round_trip_p50_us: rt.p50_us,
        round_trip_p99_us: rt.p99_us,
        round_trip_p999_us: rt.p999_us,
        round_trip_max_us: rt.max_us,
        achieved_rate_hz: or_zero(sum.achieved_rate_hz),
        loop_wall_s: or_zero(sum.wall_s),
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

/// What a soak ended with: the run's summary, what was measured, the
/// verdict and its exit status, each process's figures.
#[derive(Debug)]
pub struct Conclusion {
    /// The plant's summary.json, augmented (None: it wrote none).
    pub summary: Option<LoopSummary>,
    /// What was measured (None without a summary).
    pub measured: Option<Measured>,
    /// "pass", "miss_rate_exceeded", … (see `sailtow soak --help`).
    pub verdict: &'static str,
    /// The exit status that goes with it.
    pub code: u8,
    /// Against `--baseline` (None: none given, or nothing measured).
    pub comparison: Option<crate::gate::Comparison>,
    /// Per process, in the order first sampled.
    pub processes: Vec<ProcReport>,
}

/// What a soak was asked for.
#[derive(Debug, Clone)]
pub struct SoakPlan {
    /// The run id.
    pub run_id: String,
    /// How long [s].
    pub duration_s: f64,
    /// A report per period [s].
    pub report_every_s: f64,
    /// Ticks planned.
    pub ticks: u64,
    /// Fail above this miss rate.
    pub max_miss_rate: Option<f64>,
    /// Fail above this round-trip p99 [µs].
    pub max_p99_us: Option<f64>,
    /// `--baseline FILE --max-regression PCT`.
    pub baseline: Option<crate::gate::Baseline>,
}

/// After the processes ended: finish the run folder, measure, judge and
/// write soak.json.
///
/// # Errors
/// File errors (soak.json, procs.csv, the run folder's).
pub fn conclude(
    plan: &SoakPlan,
    s: &Scenario,
    o: &RunOptions,
    out: &RunOutcome,
    mut sampler: Sampler,
) -> anyhow::Result<Conclusion> {
    let dir = &o.out_dir;
    let elapsed_s = sampler.start.elapsed_s();
    sampler.intervals.poll();
    let summary = finish_run(dir, s, o, out)?;
    let m = summary.as_ref().map(|sum| measured(sum, &sampler.intervals));
    let failed = !out.failures.is_empty() || summary.is_none();
    let (mut verdict, mut code) = verdict(out.interrupted, failed, m.as_ref(), plan.max_miss_rate, plan.max_p99_us);
    let processes = sampler.processes();
    let mut report = serde_json::json!({
        "verdict": verdict,
        "exit_code": code,
        "run_id": plan.run_id,
        "run_folder": dir.display().to_string(),
        "duration_s": plan.duration_s,
        "report_every_s": plan.report_every_s,
        "rate_hz": s.run_loop.rate_hz,
        "sails": s.sail.count,
        "ticks_planned": plan.ticks,
        "elapsed_s": elapsed_s,
        "interrupted": out.interrupted,
        "thresholds": { "max_miss_rate": plan.max_miss_rate, "max_p99_us": plan.max_p99_us },
        "miss_rate_definition": "(incomplete ticks + missed timer periods) / (ticks + missed timer periods)",
        "p99_definition": "round trip (state published to the last control seen) of every tick whose controls all came, late ones included (uncensored), whole run, summary.json round_trip.p99_us",
        "measured": m,
        "processes": processes,
        "process_failures": out.failures,
        "realtime_settings": summary.as_ref().map(|v| v.extra.get("realtime_settings").cloned().unwrap_or_default()),
    });
    // The regression gate: only a soak that passed its thresholds can be
    // "regressed" (status 7); a worse verdict keeps its own status.
    let comparison =
        plan.baseline.as_ref().filter(|_| m.is_some()).map(|b| b.compare(crate::gate::Report::Soak, &report));
    if let Some(c) = &comparison {
        if code == 0 && c.regressed().next().is_some() {
            (verdict, code) = ("regressed", crate::gate::REGRESSION_EXIT_CODE);
            report["verdict"] = verdict.into();
            report["exit_code"] = code.into();
        }
        report["baseline_comparison"] = serde_json::to_value(c)?;
    }
    let soak_path = dir.join(SOAK_FILE);
    std::fs::write(&soak_path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", soak_path.display()))?;
    if let Some(e) = sampler.write_error {
        bail!("cannot write {}: {e}", sampler.procs_path.display());
    }
    Ok(Conclusion { summary, measured: m, verdict, code, comparison, processes })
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
}
