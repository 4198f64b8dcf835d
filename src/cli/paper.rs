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
    /// Spacing of the initial mean anomalies tried for the deflection rows [deg], in [1, 360].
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

fn print_table(rows: &[PaperRow]) {
    println!("sailtow paper replication: Gong, Li & BaoYin, Celest Mech Dyn Astr 105:159–177 (2009)");
    println!();
    println!("{:<3} {:<16} {:<22} {:<40} verdict", "#", "claim", "paper", "sailtow (default reading)");
    for (k, r) in rows.iter().enumerate() {
        println!(
            "{:<3} {:<16} {:<22} {:<40} {}",
            k + 1,
            r.id,
            clip(&r.paper, 22),
            clip(&r.sailtow, 40),
            r.verdict.label()
        );
    }
    println!();
    for (k, r) in rows.iter().enumerate() {
        println!("[{}] {} — {}", k + 1, r.id, r.verdict.label());
        print!("{}", wrap(r.claim, 100, "    claim:   "));
        println!("    paper:   {}", r.paper);
        println!("    sailtow: {}", r.sailtow);
        print!("{}", wrap(&format!("{} → {}", r.reading, r.reading_value), 100, "    reading: "));
        print!("{}", wrap(&r.reason, 100, "    why:     "));
    }
    let count = |v| rows.iter().filter(|r| r.verdict == v).count();
    use crate::analysis::paper::Verdict::*;
    println!();
    println!(
        "{} claims: {} reproduced, {} reproduced under a stated reading, {} not reproduced",
        rows.len(),
        count(Reproduced),
        count(ReproducedUnderReading),
        count(NotReproduced)
    );
}

/// Run `sailtow paper`.
///
/// # Errors
/// When a deflection integration fails.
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
