//! `sailtow design`.

use super::{AsteroidArgs, SailArgs, args};
use crate::control::tight::{FieldGains, consistent_b, ring_radius_for_b, ring_stability};
use crate::design::design_report;
use clap::{Args, Subcommand};
use serde::Serialize;

/// Subcommands of `sailtow design`.
#[derive(Debug, Clone, Subcommand)]
pub enum DesignSub {
    /// Tight formation (eq 41): the consistent b and the ring radius for a given b.
    Tight(TightArgs),
}

/// Flags of `sailtow design tight` (defaults: the paper's §6.3).
#[derive(Debug, Clone, Args)]
pub struct TightArgs {
    /// Gather gain c (eq 35) [1/s].
    #[arg(long, default_value_t = 0.01, value_parser = args::non_negative, allow_negative_numbers = true)]
    pub c: f64,
    /// Dock gain d (eq 37) [1/s].
    #[arg(long, default_value_t = 0.03, value_parser = args::non_negative, allow_negative_numbers = true)]
    pub d: f64,
    /// kA of eq 39 [m^p].
    #[arg(long, default_value_t = 4e5, value_parser = args::positive, allow_negative_numbers = true)]
    pub k_a: f64,
    /// kD of eq 37 [m²].
    #[arg(long, default_value_t = 3e4, value_parser = args::positive, allow_negative_numbers = true)]
    pub k_d: f64,
    /// Exponent p of eq 39.
    #[arg(long, default_value_t = 2.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub p: f64,
    /// Avoid gain b to analyse (the paper's 0.0171).
    #[arg(long, default_value_t = 0.0171, value_parser = args::non_negative, allow_negative_numbers = true)]
    pub b: f64,
    /// Ring radius ρ0 [m].
    #[arg(long, value_name = "M", default_value_t = 206.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub rho0_m: f64,
    /// Ring height z0 [m].
    #[arg(long, value_name = "M", default_value_t = 146.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub z0_m: f64,
    /// Number of sails.
    #[arg(long, value_name = "N", default_value_t = 6, value_parser = args::sails)]
    pub sails: u32,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct TightReport {
    sails: u32,
    rho0_m: f64,
    z0_m: f64,
    consistent_b: f64,
    consistent_b_max_real_eig_per_s: Option<f64>,
    b: f64,
    ring_radius_for_b_m: Option<f64>,
    ring_for_b_max_real_eig_per_s: Option<f64>,
}

fn run_tight(t: &TightArgs) -> anyhow::Result<()> {
    let n = t.sails as usize;
    let gains = FieldGains { c: t.c, d: t.d, b: t.b, k_a: t.k_a, k_d: t.k_d, p: t.p };
    let bc = consistent_b(n, t.rho0_m, t.z0_m, &gains);
    let at_bc = FieldGains { b: bc, ..gains };
    let rho_b = ring_radius_for_b(n, t.rho0_m, t.z0_m, &gains);
    let r = TightReport {
        sails: t.sails,
        rho0_m: t.rho0_m,
        z0_m: t.z0_m,
        consistent_b: bc,
        consistent_b_max_real_eig_per_s: ring_stability(n, t.rho0_m, t.z0_m, t.rho0_m, &at_bc),
        b: t.b,
        ring_radius_for_b_m: rho_b,
        ring_for_b_max_real_eig_per_s: rho_b.and_then(|rho| ring_stability(n, t.rho0_m, t.z0_m, rho, &gains)),
    };
    if t.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let stab = |e: Option<f64>| match e {
        Some(x) if x < 0.0 => format!("stable (largest real eigenvalue of ∂g/∂r {x:.4e} 1/s)"),
        Some(x) => format!("UNSTABLE (largest real eigenvalue of ∂g/∂r {x:.4e} 1/s)"),
        None => "stability unknown (eigen solver did not converge)".into(),
    };
    println!(
        "tight formation: {} sails on ρ0 = {} m, z0 = {} m; c = {}, d = {}, kA = {}, kD = {}, p = {}",
        t.sails, t.rho0_m, t.z0_m, t.c, t.d, t.k_a, t.k_d, t.p
    );
    println!("  consistent b (eq 41)     {bc:.6}   {}", stab(r.consistent_b_max_real_eig_per_s));
    match rho_b {
        Some(rho) => println!(
            "  ring radius for b = {}  {rho:.3} m ({:+.2} m from ρ0)   {}",
            t.b,
            rho - t.rho0_m,
            stab(r.ring_for_b_max_real_eig_per_s)
        ),
        None => println!("  ring radius for b = {}  none: no stable ring in (0, 10 ρ0]", t.b),
    }
    Ok(())
}

/// Flags of `sailtow design`.
#[derive(Debug, Clone, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct DesignArgs {
    /// Design of another formation.
    #[command(subcommand)]
    pub sub: Option<DesignSub>,
    /// Displaced-orbit radius ρ0 [m] (≥ 0).
    #[arg(long, value_name = "M", required = true, value_parser = args::non_negative, allow_negative_numbers = true)]
    pub rho0_m: Option<f64>,
    /// Displacement z0 [m] (> 0).
    #[arg(long, value_name = "M", required = true, value_parser = args::positive, allow_negative_numbers = true)]
    pub z0_m: Option<f64>,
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
    if let Some(DesignSub::Tight(t)) = &a.sub {
        return run_tight(t);
    }
    let (Some(rho0_m), Some(z0_m)) = (a.rho0_m, a.z0_m) else {
        anyhow::bail!("design needs --rho0-m and --z0-m");
    };
    let r = design_report(&a.asteroid.asteroid(), &a.sail.sail(), a.sail.sails, rho0_m, z0_m, a.lambda_z);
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
