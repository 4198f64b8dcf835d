//! Regression gates: `sailtow bench --baseline OLD.json --max-regression PCT`
//! and `sailtow soak --baseline OLD/soak.json --max-regression PCT`.
//!
//! Machines differ and a shared one is noisy, so a gate never compares
//! absolute times. It compares figures each run measured against itself:
//! bench's ratios of the loop to its floors (the timer, the IPC floor, the
//! minimal loop written on iceoryx2), measured interleaved in the same run,
//! and soak's miss rate and the shape of its own latency distribution. A
//! figure regresses when it moved the wrong way by more than PCT % of the
//! baseline's value.

use serde_json::Value;

/// Exit status of a gate that found a regression (and nothing worse).
pub const REGRESSION_EXIT_CODE: u8 = 7;

/// Which way is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Better {
    /// A larger value is better (throughput ratios).
    Higher,
    /// A smaller value is better (cost ratios, miss rate).
    Lower,
}

/// One compared figure.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Figure {
    /// The figure, as a JSON path of the report (`full_over_library_floor.cpu`).
    pub name: String,
    /// Which way is better.
    pub better: Better,
    /// The baseline's value.
    pub old: f64,
    /// This run's value.
    pub new: f64,
    /// The worst value allowed: old × (1 ∓ PCT/100), plus `slack`.
    pub allowed: f64,
    /// Whether `new` is past `allowed`.
    pub regressed: bool,
}

/// What a gate found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// The baseline file.
    pub baseline: String,
    /// The allowed change [%].
    pub max_regression_pct: f64,
    /// Every figure both reports hold.
    pub figures: Vec<Figure>,
    /// Figures left out, and why (null in one report: not measured).
    pub not_compared: Vec<String>,
}

impl Comparison {
    /// The figures that regressed.
    pub fn regressed(&self) -> impl Iterator<Item = &Figure> {
        self.figures.iter().filter(|f| f.regressed)
    }

    /// One line per figure: name, old, new, allowed, verdict.
    #[must_use]
    pub fn table(&self) -> String {
        let mut t = format!(
            "against baseline {} (at most {} % worse per figure):\n  {:<42} {:>12} {:>12} {:>12}  verdict",
            self.baseline, self.max_regression_pct, "figure", "baseline", "this run", "allowed"
        );
        for f in &self.figures {
            let dir = if f.better == Better::Higher { "≥" } else { "≤" };
            t.push_str(&format!(
                "\n  {:<42} {:>12.6} {:>12.6} {dir}{:>11.6}  {}",
                f.name,
                f.old,
                f.new,
                f.allowed,
                if f.regressed { "REGRESSED" } else { "ok" }
            ));
        }
        for n in &self.not_compared {
            t.push_str(&format!("\n  {n}"));
        }
        t
    }
}

/// The number at dotted `path` of `v` (None: absent or null).
fn at(v: &Value, path: &str) -> Option<f64> {
    path.split('.').try_fold(v, |v, k| v.get(k))?.as_f64()
}

/// One figure to compare: name, better, old, new, slack.
type Row = (String, Better, Option<f64>, Option<f64>, f64);

/// Compare rows; a row with a missing value on either side is listed as
/// not compared.
fn compare_rows(baseline: &str, pct: f64, rows: Vec<Row>) -> Comparison {
    let p = pct / 100.0;
    let mut figures = Vec::new();
    let mut not_compared = Vec::new();
    for (name, better, old, new, slack) in rows {
        match (old, new) {
            (Some(old), Some(new)) if old.is_finite() && new.is_finite() => {
                let (allowed, regressed) = match better {
                    Better::Higher => {
                        let a = old * (1.0 - p) - slack;
                        (a, new < a)
                    }
                    Better::Lower => {
                        let a = old * (1.0 + p) + slack;
                        (a, new > a)
                    }
                };
                figures.push(Figure { name, better, old, new, allowed, regressed });
            }
            (old, new) => not_compared.push(format!(
                "{name}: not compared (baseline {}, this run {}: not measured)",
                old.map_or("null".into(), |v| v.to_string()),
                new.map_or("null".into(), |v| v.to_string())
            )),
        }
    }
    Comparison { baseline: baseline.to_owned(), max_regression_pct: pct, figures, not_compared }
}

/// The bench figures a gate compares: each a ratio of two loops measured
/// interleaved in one run.
pub const BENCH_FIGURES: [(&str, Better); 14] = [
    ("full_over_library_floor.lockstep", Better::Higher),
    ("full_over_library_floor.cpu", Better::Lower),
    ("full_over_library_floor.p99_1khz", Better::Lower),
    ("one_process_over_library_floor.lockstep", Better::Higher),
    ("one_process_over_library_floor.cpu", Better::Lower),
    ("one_process_over_library_floor.p99_1khz", Better::Lower),
    ("ipc_floor_over_library_floor.lockstep", Better::Higher),
    ("ipc_floor_over_library_floor.cpu", Better::Lower),
    ("ipc_floor_over_library_floor.p99_1khz", Better::Lower),
    ("ipc_floor_one_process_over_library_floor.lockstep", Better::Higher),
    ("ipc_floor_one_process_over_library_floor.cpu", Better::Lower),
    ("ipc_floor_one_process_over_library_floor.p99_1khz", Better::Lower),
    ("full_over_ipc_floor_p99", Better::Lower),
    ("ipc_floor_over_timer_floor_p99", Better::Lower),
];

/// Whether `v` is a bench report whose setup matches `new`'s: the same
/// sails and first rate (ratios of other setups are not comparable).
///
/// # Errors
/// What is missing or different, in words.
fn check_bench_baseline(old: &Value, sails: usize, rate_hz: f64) -> Result<(), String> {
    let (Some(s), Some(r)) = (old.get("sails").and_then(Value::as_u64), at(old, "rate_hz")) else {
        return Err("is not a sailtow bench report (--json): it has no \"sails\" and \"rate_hz\"".into());
    };
    if !BENCH_FIGURES.iter().any(|(k, _)| at(old, k).is_some()) {
        return Err("holds none of the ratios a gate compares (is it from an older sailtow?)".into());
    }
    if usize::try_from(s).ok() != Some(sails) || r.to_bits() != rate_hz.to_bits() {
        return Err(format!(
            "was measured with {s} sails at a first rate of {r} Hz, this bench with {sails} sails at {rate_hz} Hz: \
             its ratios are not comparable"
        ));
    }
    Ok(())
}

/// Whether a bench report's p99 ratios are the median of the rounds'
/// ratios (a report from before them holds the ratio of the rounds
/// pooled, another figure).
fn p99_of_rounds(v: &Value) -> bool {
    v.get("full_over_library_floor").and_then(|r| r.get("per_round_p99_1khz")).is_some()
}

/// Compare a bench report with its baseline. A baseline whose p99 ratios
/// are of the rounds pooled has its p99 figures listed, not compared.
#[must_use]
fn compare_bench(baseline: &str, old: &Value, new: &Value, pct: f64) -> Comparison {
    let same_p99 = p99_of_rounds(old) == p99_of_rounds(new);
    let (rows, other): (Vec<_>, Vec<_>) = BENCH_FIGURES
        .iter()
        .map(|(k, b)| ((*k).to_owned(), *b, at(old, k), at(new, k), 0.0))
        .partition(|(k, ..)| same_p99 || !k.contains("p99"));
    let mut c = compare_rows(baseline, pct, rows);
    c.not_compared.extend(other.into_iter().map(|(k, ..)| {
        format!(
            "{k}: not compared (one report's p99 ratios are of its rounds pooled, the other's the median of its rounds' \
             ratios: measure the baseline again with this sailtow)"
        )
    }));
    c
}

/// The soak figures a gate compares, from `soak.json`'s `measured`:
/// the miss rate (a fraction, with one tick of slack for its
/// quantization), the round trip's p99 over its p50 (the tail's shape)
/// and the worst report interval's p99 over the whole run's (how steady
/// it stayed).
fn soak_figures(v: &Value) -> [(String, Better, Option<f64>, f64); 3] {
    let m = |k: &str| at(v, &format!("measured.{k}"));
    let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).filter(|(_, b)| *b > 0.0).map(|(a, b)| a / b);
    let ticks = m("ticks").filter(|t| *t > 0.0).unwrap_or(1.0);
    [
        ("measured.miss_rate".into(), Better::Lower, m("miss_rate"), 1.0 / ticks),
        ("round_trip_p99_over_p50".into(), Better::Lower, ratio(m("round_trip_p99_us"), m("round_trip_p50_us")), 0.0),
        (
            "worst_interval_p99_over_p99".into(),
            Better::Lower,
            ratio(m("worst_interval_p99_us"), m("round_trip_p99_us")),
            0.0,
        ),
    ]
}

/// Whether `v` is a soak.json a soak of `sails` sails at `rate_hz` can be
/// compared with.
///
/// # Errors
/// What is missing or different, in words.
fn check_soak_baseline(old: &Value, sails: usize, rate_hz: f64) -> Result<(), String> {
    if at(old, "measured.miss_rate").is_none() {
        return Err("is not a sailtow soak.json with measured figures (no \"measured.miss_rate\")".into());
    }
    let (s, r) = (old.get("sails").and_then(Value::as_u64), at(old, "rate_hz"));
    match (s, r) {
        (Some(s), Some(r)) if usize::try_from(s).ok() == Some(sails) && r.to_bits() == rate_hz.to_bits() => Ok(()),
        (Some(s), Some(r)) => {
            Err(format!("was a soak of {s} sails at {r} Hz, this one of {sails} sails at {rate_hz} Hz: not comparable"))
        }
        _ => Err("has no \"sails\" and \"rate_hz\" (is it from an older sailtow?)".into()),
    }
}

/// Compare a soak.json with its baseline.
#[must_use]
fn compare_soak(baseline: &str, old: &Value, new: &Value, pct: f64) -> Comparison {
    let rows = soak_figures(old)
        .into_iter()
        .zip(soak_figures(new))
        .map(|((name, better, o, _), (_, _, n, slack))| (name, better, o, n, slack))
        .collect();
    compare_rows(baseline, pct, rows)
}

/// Read and parse a baseline file.
///
/// # Errors
/// A message naming the flag and the file.
fn read_baseline(path: &std::path::Path) -> Result<Value, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("--baseline {}: cannot read it: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("--baseline {}: not JSON: {e}", path.display()))
}

/// Which report a gate reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Report {
    /// `sailtow bench --json`.
    Bench,
    /// `sailtow soak`'s soak.json.
    Soak,
}

impl Report {
    /// Whether `old` is a baseline of this kind for `sails` sails at `rate_hz`.
    ///
    /// # Errors
    /// What is missing or different, in words.
    pub fn check(self, old: &Value, sails: usize, rate_hz: f64) -> Result<(), String> {
        match self {
            Self::Bench => check_bench_baseline(old, sails, rate_hz),
            Self::Soak => check_soak_baseline(old, sails, rate_hz),
        }
    }

    /// Compare `new` with `old`.
    #[must_use]
    pub fn compare(self, baseline: &str, old: &Value, new: &Value, pct: f64) -> Comparison {
        match self {
            Self::Bench => compare_bench(baseline, old, new, pct),
            Self::Soak => compare_soak(baseline, old, new, pct),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Bench => "bench",
            Self::Soak => "soak",
        }
    }
}

/// A baseline read and checked before anything is measured.
#[derive(Debug, Clone)]
pub struct Baseline {
    /// The file, as given.
    pub file: String,
    /// Its report.
    pub report: Value,
    /// The allowed change [%].
    pub pct: f64,
}

impl Baseline {
    /// Read `path` as the baseline of a `kind` report measured with
    /// `sails` sails at `rate_hz`.
    ///
    /// # Errors
    /// A message naming `--baseline`, the file and what is wrong.
    pub fn load(kind: Report, path: &std::path::Path, pct: f64, sails: usize, rate_hz: f64) -> Result<Self, String> {
        let report = read_baseline(path)?;
        kind.check(&report, sails, rate_hz).map_err(|e| format!("--baseline {}: {e}", path.display()))?;
        Ok(Self { file: path.display().to_string(), report, pct })
    }

    /// Compare a `kind` report with this baseline.
    #[must_use]
    pub fn compare(&self, kind: Report, new: &Value) -> Comparison {
        kind.compare(&self.file, &self.report, new, self.pct)
    }
}

/// `--compare NEW --baseline OLD`: gate two stored `kind` reports, print
/// the table and return the exit status.
///
/// # Errors
/// A message naming the flag, the file and what is wrong.
pub fn compare_stored(
    kind: Report,
    new: &std::path::Path,
    old: &std::path::Path,
    pct: f64,
) -> Result<std::process::ExitCode, String> {
    let new_v = read_baseline(new).map_err(|e| e.replacen("--baseline", "--compare", 1))?;
    let sails = new_v.get("sails").and_then(Value::as_u64).and_then(|n| usize::try_from(n).ok());
    let (Some(sails), Some(rate)) = (sails, at(&new_v, "rate_hz")) else {
        return Err(format!(
            "--compare {}: not a sailtow {} report (no \"sails\" and \"rate_hz\")",
            new.display(),
            kind.name()
        ));
    };
    let c = Baseline::load(kind, old, pct, sails, rate)?.compare(kind, &new_v);
    println!("{} compared {}", new.display(), c.table());
    Ok(exit_status(kind, Some(&c)))
}

/// Exit 7 naming each regressed figure (its old and new value and the
/// allowance) on standard error, else 0.
#[must_use]
pub fn exit_status(kind: Report, comparison: Option<&Comparison>) -> std::process::ExitCode {
    match comparison {
        Some(c) if c.regressed().next().is_some() => {
            let names: Vec<String> = c
                .regressed()
                .map(|f| format!("{} {:.6} → {:.6} (allowed {:.6})", f.name, f.old, f.new, f.allowed))
                .collect();
            eprintln!("{}: regressed against {}: {}", kind.name(), c.baseline, names.join("; "));
            std::process::ExitCode::from(REGRESSION_EXIT_CODE)
        }
        _ => std::process::ExitCode::SUCCESS,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn bench(lockstep: f64, cpu: f64) -> Value {
        json!({"sails": 6, "rate_hz": 1000.0,
               "full_over_library_floor": {"lockstep": lockstep, "cpu": cpu, "p99_1khz": null},
               "full_over_ipc_floor_p99": 1.2})
    }

    #[test]
    fn a_figure_regresses_only_past_its_allowance_in_its_bad_direction() {
        let c = compare_bench("b", &bench(0.8, 1.3), &bench(0.8 * 0.91, 1.3 * 1.09), 10.0);
        assert_eq!(c.regressed().count(), 0, "{}", c.table());
        let c = compare_bench("b", &bench(0.8, 1.3), &bench(0.8 * 0.89, 1.3 * 1.11), 10.0);
        let names: Vec<&str> = c.regressed().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["full_over_library_floor.lockstep", "full_over_library_floor.cpu"], "{}", c.table());
        // Better is never a regression.
        let c = compare_bench("b", &bench(0.8, 1.3), &bench(2.0, 0.1), 0.0);
        assert_eq!(c.regressed().count(), 0);
        // A null is listed, not compared.
        assert!(
            c.not_compared.iter().any(|n| n.starts_with("full_over_library_floor.p99_1khz")),
            "{:?}",
            c.not_compared
        );
        assert!(c.figures.iter().all(|f| f.name != "full_over_library_floor.p99_1khz"));
    }

    #[test]
    fn p99_ratios_of_pooled_rounds_are_not_compared_with_medians_of_the_rounds() {
        let of_rounds = |p99: f64| {
            json!({"sails": 6, "rate_hz": 1000.0,
                   "full_over_library_floor": {"lockstep": 0.9, "cpu": 1.1, "p99_1khz": p99,
                                               "per_round_p99_1khz": [p99]},
                   "full_over_ipc_floor_p99": p99})
        };
        let pooled = json!({"sails": 6, "rate_hz": 1000.0,
                            "full_over_library_floor": {"lockstep": 0.9, "cpu": 1.1, "p99_1khz": 1.0},
                            "full_over_ipc_floor_p99": 1.0});
        // Like with like: compared, and a worse p99 regresses.
        let c = compare_bench("b", &of_rounds(1.0), &of_rounds(2.0), 10.0);
        let names: Vec<&str> = c.regressed().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["full_over_library_floor.p99_1khz", "full_over_ipc_floor_p99"], "{}", c.table());
        // An older baseline: the lockstep figures compared, the p99 ones listed with why.
        let c = compare_bench("b", &pooled, &of_rounds(2.0), 10.0);
        assert_eq!(c.regressed().count(), 0, "{}", c.table());
        let names: Vec<&str> = c.figures.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["full_over_library_floor.lockstep", "full_over_library_floor.cpu"], "{}", c.table());
        for k in ["full_over_library_floor.p99_1khz", "full_over_ipc_floor_p99"] {
            assert!(
                c.not_compared.iter().any(|n| n.starts_with(k) && n.contains("pooled")),
                "{k}: {:?}",
                c.not_compared
            );
        }
    }

    #[test]
    fn a_baseline_of_another_setup_is_refused() {
        assert!(check_bench_baseline(&bench(0.8, 1.3), 6, 1000.0).is_ok());
        assert!(check_bench_baseline(&bench(0.8, 1.3), 2, 1000.0).unwrap_err().contains("6 sails"));
        assert!(check_bench_baseline(&json!({"x": 1}), 6, 1000.0).unwrap_err().contains("not a sailtow bench"));
    }

    #[test]
    fn soak_miss_rate_has_one_tick_of_slack() {
        let soak = |miss: f64| {
            json!({"sails": 6, "rate_hz": 1000.0, "measured": {"miss_rate": miss, "ticks": 1000.0,
                   "round_trip_p99_us": 400.0, "round_trip_p50_us": 100.0, "worst_interval_p99_us": 800.0}})
        };
        let c = compare_soak("s", &soak(0.0), &soak(0.001), 0.0);
        assert_eq!(c.regressed().count(), 0, "{}", c.table());
        let c = compare_soak("s", &soak(0.0), &soak(0.002), 0.0);
        assert_eq!(c.regressed().map(|f| f.name.as_str()).collect::<Vec<_>>(), ["measured.miss_rate"]);
        let f = &c.figures[1];
        assert_eq!((f.name.as_str(), f.old, f.new), ("round_trip_p99_over_p50", 4.0, 4.0));
    }
}
