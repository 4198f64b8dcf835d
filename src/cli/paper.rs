//! `sailtow paper`: the replication report.

use super::{args, default_jobs};
use crate::analysis::paper::{PaperRow, replication_report};
use anyhow::Context;
use clap::Args;

/// Flags of `sailtow paper`.
#[derive(Debug, Clone, Args)]
pub struct PaperArgs {
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Spacing of the initial mean anomalies of the deflection rows' informational m0 ranges [deg], in [1, 360].
    #[arg(long, value_name = "K", default_value_t = 30.0, value_parser = args::paper_sweep_step_deg, allow_negative_numbers = true)]
    pub sweep_m0_step_deg: f64,
    /// Threads (default: the CPUs available).
    #[arg(long, value_name = "N", value_parser = args::jobs)]
    pub jobs: Option<usize>,
}

impl Default for PaperArgs {
    fn default() -> Self {
        Self { json: false, sweep_m0_step_deg: 30.0, jobs: None }
    }
}

fn wrap(text: &str, width: usize, indent: &str) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for w in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + w.chars().count() > width {
            out.push_str(indent);
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(w);
    }
    if !line.is_empty() {
        out.push_str(indent);
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// At most `n` characters, with an ellipsis where cut.
fn clip(s: &str, n: usize) -> String {
    if s.chars().count() <= n { s.to_string() } else { s.chars().take(n - 1).chain(std::iter::once('…')).collect() }
}

/// `x` with 5 significant digits, plain or in e-notation outside [1e-3, 1e6).
fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let mag = x.abs().log10().floor() as i32;
    if (-3..6).contains(&mag) { format!("{x:.*}", (4 - mag).max(0) as usize) } else { format!("{x:.4e}") }
}

fn opt_num(x: Option<f64>) -> String {
    x.map_or_else(|| "—".to_string(), num)
}

fn print_table(rows: &[PaperRow]) {
    println!("sailtow paper replication: Gong, Li & BaoYin, Celest Mech Dyn Astr 105:159–177 (2009)");
    println!();
    println!(
        "{:<3} {:<23} {:>11} {:>11} {:<7} {:>9} {:>9}  {:<24} reading",
        "#", "id", "paper", "computed", "unit", "rel err", "tol", "verdict"
    );
    for (k, r) in rows.iter().enumerate() {
        println!(
            "{:<3} {:<23} {:>11} {:>11} {:<7} {:>9} {:>9}  {:<24} {}",
            k + 1,
            r.id,
            num(r.paper_value),
            opt_num(r.computed_value),
            r.unit,
            r.rel_error.map_or_else(|| "—".to_string(), |e| format!("{:.2e}", e)),
            format!("{:.2e}", r.tolerance),
            r.verdict.label(),
            clip(&r.reading, 40)
        );
    }
    println!();
    for (k, r) in rows.iter().enumerate() {
        println!("[{}] {} — {}", k + 1, r.id, r.verdict.label());
        print!("{}", wrap(r.claim, 100, "    claim:       "));
        println!("    paper:       {} {} (printed: {})", num(r.paper_value), r.unit, r.paper_text);
        println!("    computed:    {} {}", opt_num(r.computed_value), r.unit);
        print!("{}", wrap(&format!("{:.3e} ({})", r.tolerance, r.tolerance_basis), 100, "    tolerance:   "));
        print!("{}", wrap(&format!("{} [{}]", r.reading, r.reading_kind.label()), 100, "    reading:     "));
        print!("{}", wrap(&r.reading_basis, 100, "    because:     "));
        print!("{}", wrap(&r.note, 100, "    note:        "));
        for a in &r.alternatives {
            let v = a.computed_value.map_or_else(String::new, |v| format!(" → {} {}", num(v), r.unit));
            let n = if a.note.is_empty() { String::new() } else { format!(" ({})", a.note) };
            print!("{}", wrap(&format!("{}{v}{n}", a.reading), 100, "    alternative: "));
        }
    }
    let count = |v| rows.iter().filter(|r| r.verdict == v).count();
    use crate::analysis::paper::Verdict::*;
    println!();
    println!(
        "{} claims: {} reproduced, {} reproduced under reading, {} explained by, {} not reproduced \
         (alternatives are information and set no verdict)",
        rows.len(),
        count(Reproduced),
        count(ReproducedUnderReading),
        count(ExplainedBy),
        count(NotReproduced)
    );
}

/// Run `sailtow paper`.
///
/// # Errors
/// When a deflection integration fails or a compiled-in scenario does not validate.
pub fn run(a: &PaperArgs) -> anyhow::Result<()> {
    let rows = replication_report(a.sweep_m0_step_deg, a.jobs.unwrap_or_else(default_jobs))
        .context("replication report failed")?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print_table(&rows);
    }
    Ok(())
}
