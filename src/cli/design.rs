//! `sailtow design`.

use super::{AsteroidArgs, SailArgs, args};
use crate::design::design_report;
use clap::Args;

/// Flags of `sailtow design`.
#[derive(Debug, Clone, Args)]
pub struct DesignArgs {
    /// Displaced-orbit radius ρ0 [m] (≥ 0).
    #[arg(long, value_name = "M", value_parser = args::non_negative, allow_negative_numbers = true)]
    pub rho0_m: f64,
    /// Displacement z0 [m] (> 0).
    #[arg(long, value_name = "M", value_parser = args::positive, allow_negative_numbers = true)]
    pub z0_m: f64,
    /// Gain λz of the eq 29 altitude controller [1/s] (default: ω3).
    #[arg(long, value_name = "PER_S", value_parser = args::positive, allow_negative_numbers = true)]
    pub lambda_z: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub sail: SailArgs,
    #[command(flatten)]
    pub asteroid: AsteroidArgs,
}

fn eigs(e: &[[f64; 2]]) -> String {
    e.iter().map(|[re, im]| format!("{re:+.4e}{im:+.4e}i")).collect::<Vec<_>>().join("  ")
}

/// Run `sailtow design`.
///
/// # Errors
/// When the output cannot be written.
pub fn run(a: &DesignArgs) -> anyhow::Result<()> {
    let r = design_report(&a.asteroid.asteroid(), &a.sail.sail(), a.sail.sails, a.rho0_m, a.z0_m, a.lambda_z);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "displaced orbit  ρ0 = {} m, z0 = {} m (r0 = {:.3} m), γ = {}°, {} sails of {} kg, {} m side",
        r.rho0_m, r.z0_m, r.r0_m, r.gamma_deg, r.sails, r.mass_kg, r.side_m
    );
    println!("  ω3 (eq 11)               {:.6e} rad/s   (ω3/ωE = {:.0})", r.omega3_rad_s, r.omega3_over_omega_e);
    println!("  period                   {:.1} s = {:.3} h", r.period_s, r.period_s / 3600.0);
    println!("  f_c0 (eq 12)             {:.6e} m/s²", r.fc0_m_s2);
    println!("  lightness β              {:.6e}", r.beta);
    println!("  SRP force at 1 AU        {:.5} N   (2 P0 A cos²γ)", r.srp_force_1au_n);
    println!(
        "  SRP force at R = a       {:.5} N   (a_s = {:.4e} m/s², a_s/f_c0 = {:.3})",
        r.srp_force_at_a_n, r.srp_accel_at_a_m_s2, r.srp_over_fc0_at_a
    );
    println!("  optimal γ                {:.4}°", r.gamma_opt_deg);
    println!(
        "  natural stability (eq 20) {}   (needs ρ0 ≥ 2√2 z0 = {:.2} m)",
        if r.stable_natural { "yes" } else { "no" },
        r.rho0_min_natural_m
    );
    println!("  tow on the asteroid      {:.6e} m/s²   (N G m z0/r0³)", r.tow_accel_m_s2);
    println!("  eigenvalues [1/s], uncontrolled (eq 19):");
    println!("    closed form  {}", eigs(&r.eig_uncontrolled));
    println!("    numerical    {}", eigs(&r.eig_numeric_uncontrolled));
    println!("  eigenvalues [1/s], eq 29 with λz = {:.4e}:", r.lambda_z);
    println!("    closed form  {}", eigs(&r.eig_controlled));
    println!("    numerical    {}", eigs(&r.eig_numeric_controlled));
    println!("  largest closed-form/numerical mismatch: {:.2e} ω3", r.eig_max_mismatch_over_omega3);
    Ok(())
}
