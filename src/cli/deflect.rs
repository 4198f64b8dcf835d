//! `sailtow deflect`.

use super::{AsteroidArgs, SailArgs, args, default_jobs};
use crate::analysis::deflection::{
    DeflectParams, DeflectResult, DeflectSummary, Tow, TowDirection, TowMagnitude, deflect, sweep_m0,
};
use crate::model::constants::{DAY_S, YEAR_S};
use crate::plot::{LinePlot, Series};
use anyhow::Context;
use clap::Args;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;

fn magnitude(s: &str) -> Result<TowMagnitude, String> {
    s.parse().map_err(|e: crate::analysis::deflection::UnknownName| e.to_string())
}

fn direction(s: &str) -> Result<TowDirection, String> {
    s.parse().map_err(|e: crate::analysis::deflection::UnknownName| e.to_string())
}

/// Flags of `sailtow deflect`.
#[derive(Debug, Clone, Args)]
pub struct DeflectArgs {
    /// Displaced-orbit radius ρ0 [m] (≥ 0).
    #[arg(long, value_name = "M", default_value_t = 230.0, value_parser = args::non_negative, allow_negative_numbers = true)]
    pub rho0_m: f64,
    /// Displacement z0 [m] (> 0).
    #[arg(long, value_name = "M", default_value_t = 167.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub z0_m: f64,
    #[command(flatten)]
    pub sail: SailArgs,
    /// Tow magnitude: zgrav (N G m z0/r0³) | gravmag (N G m/r0²) | srp (N 2P(R)A cos²γ/M).
    #[arg(long, value_name = "KIND", default_value = "zgrav", value_parser = magnitude)]
    pub tow_magnitude: TowMagnitude,
    /// Tow direction: vector (e3) | along_proj ((e3·v̂)v̂) | along_sin (sin γ v̂) | along_full (v̂).
    #[arg(long, value_name = "KIND", default_value = "vector", value_parser = direction)]
    pub tow_direction: TowDirection,
    /// Initial mean anomaly of the asteroid [deg], in [−360, 360].
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = args::anomaly_deg, allow_negative_numbers = true)]
    pub m0_deg: f64,
    /// Towing time [Julian years], in [0, 100].
    #[arg(long, value_name = "YEARS", default_value_t = 5.0, value_parser = args::years, allow_negative_numbers = true)]
    pub tow_years: f64,
    /// Coasting time after the tow [Julian years], in [0, 100].
    #[arg(long, value_name = "YEARS", default_value_t = 3.0, value_parser = args::years, allow_negative_numbers = true)]
    pub coast_years: f64,
    /// Specific impulse of the station-keeping thrusters [s] (> 0).
    #[arg(long, value_name = "S", value_parser = args::positive, allow_negative_numbers = true)]
    pub isp_s: Option<f64>,
    /// Spacing of the time series [days], in (0, 36525]; at most 200000 samples over tow + coast.
    #[arg(long, value_name = "DAYS", default_value_t = 1.0, value_parser = args::step_days, allow_negative_numbers = true)]
    pub output_step_days: f64,
    /// Also sweep the initial mean anomaly from 0 to 360° in steps of K degrees, K in [0.1, 360].
    #[arg(long, value_name = "K", value_parser = args::sweep_step_deg, allow_negative_numbers = true)]
    pub sweep_m0_step_deg: Option<f64>,
    /// Threads for the sweep, 1 to 256 (default: the CPUs available); only with --sweep-m0-step-deg.
    #[arg(long, value_name = "N", value_parser = args::jobs)]
    pub jobs: Option<usize>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the time series as CSV to FILE.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write an SVG plot of |Δr| over time to FILE.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub asteroid: AsteroidArgs,
}

#[derive(Serialize)]
struct Output<'a> {
    tow_magnitude: String,
    tow_direction: String,
    sails: u32,
    tow_years: f64,
    coast_years: f64,
    isp_s: Option<f64>,
    #[serde(flatten)]
    summary: &'a DeflectSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    sweep: Option<Sweep>,
}

#[derive(Serialize)]
struct Sweep {
    step_deg: f64,
    runs: Vec<DeflectSummary>,
    min: DeflectSummary,
    max: DeflectSummary,
}

fn params(a: &DeflectArgs) -> DeflectParams {
    DeflectParams {
        asteroid: a.asteroid.asteroid(),
        tow: Tow {
            n_sails: a.sail.sails,
            sail: a.sail.sail(),
            rho0_m: a.rho0_m,
            z0_m: a.z0_m,
            magnitude: a.tow_magnitude,
            direction: a.tow_direction,
        },
        m0_rad: a.m0_deg.to_radians(),
        tow_s: a.tow_years * YEAR_S,
        coast_s: a.coast_years * YEAR_S,
        isp_s: a.isp_s,
        output_step_s: a.output_step_days * DAY_S,
    }
}

/// Element-wise extreme of the sweep by the end deflection.
fn extreme(runs: &[DeflectSummary], max: bool) -> DeflectSummary {
    let cmp = |a: &&DeflectSummary, b: &&DeflectSummary| a.deflection_end_m.total_cmp(&b.deflection_end_m);
    let pick = if max { runs.iter().max_by(cmp) } else { runs.iter().min_by(cmp) };
    *pick.expect("sweep has at least one run")
}

fn write_csv(path: &PathBuf, r: &DeflectResult) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("cannot create CSV file {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "t_day,dr_m,radial_m,along_m,transverse_m,normal_m,dv_m_s,int_at_m_s,at_m_s2,a_tow_m_s2")?;
    for s in &r.samples {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{}",
            s.t_s / DAY_S,
            s.dr_m,
            s.radial_m,
            s.along_m,
            s.transverse_m,
            s.normal_m,
            s.dv_m_s,
            s.int_at_m_s,
            s.at_m_s2,
            s.a_tow_m_s2
        )?;
    }
    w.flush().with_context(|| format!("cannot write CSV file {}", path.display()))
}

fn write_plot(path: &PathBuf, a: &DeflectArgs, r: &DeflectResult) -> anyhow::Result<()> {
    let mut p = LinePlot::new(
        format!(
            "Deflection: {} sails, tow {}/{}, m0 = {}°, {} y tow + {} y coast",
            a.sail.sails, a.tow_magnitude, a.tow_direction, a.m0_deg, a.tow_years, a.coast_years
        ),
        "time since the start of the tow [day]",
        "deflection [km]",
    );
    p.add(Series::new("|Δr|", r.samples.iter().map(|s| (s.t_s / DAY_S, s.dr_m * 1e-3)).collect()));
    p.add(
        Series::new("along-track Δr (along v̂)", r.samples.iter().map(|s| (s.t_s / DAY_S, s.along_m * 1e-3)).collect())
            .dashed(),
    );
    p.add(Series::new("radial Δr", r.samples.iter().map(|s| (s.t_s / DAY_S, s.radial_m * 1e-3)).collect()).dashed());
    std::fs::write(path, p.render()).with_context(|| format!("cannot write plot {}", path.display()))
}

/// The most samples of one deflection's time series (80 bytes each, in
/// memory; each sweep thread holds one series).
pub const MAX_SAMPLES: f64 = 200_000.0;

/// Flags that are each in range but not together.
fn check_sizes(a: &DeflectArgs) -> Result<(), crate::load::BadScenario> {
    let samples = ((a.tow_years + a.coast_years) * YEAR_S / (a.output_step_days * DAY_S)).ceil() + 1.0;
    if samples > MAX_SAMPLES {
        return Err(crate::load::BadScenario(format!(
            "--output-step-days {} over --tow-years {} + --coast-years {} is {samples:.0} samples; at most {MAX_SAMPLES} \
             are allowed (raise --output-step-days)",
            a.output_step_days, a.tow_years, a.coast_years
        )));
    }
    if let (Some(j), None) = (a.jobs, a.sweep_m0_step_deg) {
        return Err(crate::load::BadScenario(format!(
            "--jobs {j} is only used by the sweep: give --sweep-m0-step-deg too, or leave --jobs out"
        )));
    }
    Ok(())
}

/// Run `sailtow deflect`.
///
/// # Errors
/// When the integration fails or an output cannot be written.
pub fn run(a: &DeflectArgs) -> anyhow::Result<()> {
    check_sizes(a)?;
    let p = params(a);
    let r = deflect(&p).context("deflection integration failed")?;
    if let Some(path) = &a.csv {
        write_csv(path, &r)?;
    }
    if let Some(path) = &a.plot {
        write_plot(path, a, &r)?;
    }
    let sweep = match a.sweep_m0_step_deg {
        Some(k) => {
            let runs = sweep_m0(&p, k, a.jobs.unwrap_or_else(default_jobs)).context("sweep failed")?;
            Some(Sweep { step_deg: k, min: extreme(&runs, false), max: extreme(&runs, true), runs })
        }
        None => None,
    };
    let s = &r.summary;
    if a.json {
        let out = Output {
            tow_magnitude: a.tow_magnitude.to_string(),
            tow_direction: a.tow_direction.to_string(),
            sails: a.sail.sails,
            tow_years: a.tow_years,
            coast_years: a.coast_years,
            isp_s: a.isp_s,
            summary: s,
            sweep,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "deflection of the asteroid: {} sails × {} kg on ρ0 = {} m, z0 = {} m, γ = {}°; tow {}/{}; m0 = {}°",
        a.sail.sails, a.sail.mass_kg, a.rho0_m, a.z0_m, a.sail.gamma_deg, a.tow_magnitude, a.tow_direction, a.m0_deg
    );
    println!(
        "                         after {} y of towing    after {} more y of coasting",
        a.tow_years, a.coast_years
    );
    println!(
        "  |Δr|                   {:>12.3} km        {:>12.3} km",
        s.deflection_tow_end_m * 1e-3,
        s.deflection_end_m * 1e-3
    );
    println!("  along-track Δr (v̂)     {:>12.3} km        {:>12.3} km", s.along_tow_end_m * 1e-3, s.along_end_m * 1e-3);
    println!(
        "  transverse Δr (ĥ×r̂)    {:>12.3} km        {:>12.3} km",
        s.transverse_tow_end_m * 1e-3,
        s.transverse_end_m * 1e-3
    );
    println!("  |Δv|                   {:>12.4} mm/s      {:>12.4} mm/s", s.dv_tow_end_m_s * 1e3, s.dv_end_m_s * 1e3);
    println!(
        "  ∫ a·v̂ dt               {:>12.4} mm/s      (3∫ a·v̂ dt = {:.4} mm/s)",
        s.int_at_tow_end_m_s * 1e3,
        s.three_int_at_tow_end_m_s * 1e3
    );
    println!("  station-keeping impulse {:>11.4e} N s per sail", s.impulse_per_sail_n_s);
    match s.propellant_per_sail_kg {
        Some(kg) => println!("  propellant per sail    {kg:>12.2} kg at Isp = {} s", a.isp_s.unwrap_or_default()),
        None => println!("  propellant per sail    (give --isp-s)"),
    }
    println!(
        "  integrator             {} steps, {} rejected, {} evaluations",
        r.stats.accepted, r.stats.rejected, r.stats.evals
    );
    if let Some(sw) = &sweep {
        println!("sweep over the initial mean anomaly (step {}°):", sw.step_deg);
        println!("  {:>7}  {:>14}  {:>14}  {:>12}", "m0 [°]", "|Δr| tow [km]", "|Δr| end [km]", "|Δv| [mm/s]");
        for x in &sw.runs {
            println!(
                "  {:>7.1}  {:>14.3}  {:>14.3}  {:>12.4}",
                x.m0_deg,
                x.deflection_tow_end_m * 1e-3,
                x.deflection_end_m * 1e-3,
                x.dv_tow_end_m_s * 1e3
            );
        }
        println!(
            "  min {:.3} km at m0 = {:.1}°, max {:.3} km at m0 = {:.1}° (end of coast)",
            sw.min.deflection_end_m * 1e-3,
            sw.min.m0_deg,
            sw.max.deflection_end_m * 1e-3,
            sw.max.m0_deg
        );
    }
    for (what, path) in [("CSV", &a.csv), ("plot", &a.plot)] {
        if let Some(p) = path {
            println!("{what} written to {}", p.display());
        }
    }
    Ok(())
}
