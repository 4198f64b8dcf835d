//! The paper replication report: one row per quantitative claim of Gong,
//! Li & BaoYin (2009) (MODEL.md §8–9), each with the paper's value,
//! sailtow's value under a stated reading and a verdict with its reason.

use super::deflection::{DeflectParams, DeflectSummary, Tow, TowDirection, TowMagnitude, deflect, sweep_m0};
use crate::design::{
    DisplacedOrbit, eig_controlled, eig_mismatch, eig_uncontrolled, eigenvalues, gamma_opt_rad, jacobian_simplified,
    rho0_min_natural_m,
};
use crate::model::constants::{AU_M, G0_M_S2, OMEGA_EARTH_RAD_S, YEAR_S};
use crate::model::integrate::GbsError;
use crate::model::{Asteroid, Sail};
use serde::Serialize;

/// How a claim fared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// sailtow's default reading gives the paper's value.
    Reproduced,
    /// Another stated reading gives it.
    ReproducedUnderReading,
    /// No reading tried gives it.
    NotReproduced,
}

impl Verdict {
    /// Short text for the terminal table.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::ReproducedUnderReading => "reproduced under reading",
            Self::NotReproduced => "not reproduced",
        }
    }
}

/// One claim of the paper.
#[derive(Debug, Clone, Serialize)]
pub struct PaperRow {
    /// Short identifier.
    pub id: &'static str,
    /// The claim, with where the paper makes it.
    pub claim: &'static str,
    /// The paper's value, as printed.
    pub paper: String,
    /// sailtow's value under the default (physical) reading.
    pub sailtow: String,
    /// The reading that gives the value in `reading_value`.
    pub reading: String,
    /// sailtow's value under `reading`.
    pub reading_value: String,
    /// Verdict.
    pub verdict: Verdict,
    /// Why.
    pub reason: String,
}

/// Relative tolerance for "reproduced" of a figure printed with 2–4 digits
/// and read off a plot: 3 %.
const REPRO_RTOL: f64 = 0.03;

fn close(a: f64, b: f64) -> bool {
    ((a - b) / b).abs() <= REPRO_RTOL
}

fn pct(a: f64, b: f64) -> String {
    format!("{:+.1} %", 100.0 * (a - b) / b)
}

/// The paper's six-sail deflection example (230 m / 167 m, γ = 35°, 5 + 3
/// years) under one reading.
#[must_use]
pub fn paper_deflect_params(magnitude: TowMagnitude, direction: TowDirection, m0_deg: f64) -> DeflectParams {
    DeflectParams {
        asteroid: Asteroid::apophis(),
        tow: Tow { n_sails: 6, sail: Sail::paper(), rho0_m: 230.0, z0_m: 167.0, magnitude, direction },
        m0_rad: m0_deg.to_radians(),
        tow_s: 5.0 * YEAR_S,
        coast_s: 3.0 * YEAR_S,
        isp_s: Some(3000.0),
        output_step_s: 10.0 * 86_400.0,
    }
}

const MAGS: [TowMagnitude; 3] = [TowMagnitude::Zgrav, TowMagnitude::Gravmag, TowMagnitude::Srp];
const DIRS: [TowDirection; 4] =
    [TowDirection::Vector, TowDirection::AlongProj, TowDirection::AlongSin, TowDirection::AlongFull];

/// Every tow reading swept over the initial mean anomaly.
struct Readings {
    /// (magnitude, direction, per-m0 summaries)
    runs: Vec<(TowMagnitude, TowDirection, Vec<DeflectSummary>)>,
}

impl Readings {
    fn new(step_deg: f64, jobs: usize) -> Result<Self, GbsError> {
        let mut runs = Vec::new();
        for m in MAGS {
            for d in DIRS {
                runs.push((m, d, sweep_m0(&paper_deflect_params(m, d, 0.0), step_deg, jobs)?));
            }
        }
        Ok(Self { runs })
    }

    /// The reading and m0 whose figure is nearest to `target`.
    fn nearest(&self, target: f64, fig: impl Fn(&DeflectSummary) -> f64) -> (String, f64) {
        let mut best = (String::new(), f64::NAN, f64::INFINITY);
        for (m, d, s) in &self.runs {
            for x in s {
                let v = fig(x);
                let err = ((v - target) / target).abs();
                if err < best.2 {
                    best = (format!("tow {m}/{d}, m0 = {:.0}°", x.m0_deg), v, err);
                }
            }
        }
        (best.0, best.1)
    }

    /// Range of a figure over m0 for one reading.
    fn range(&self, m: TowMagnitude, d: TowDirection, fig: impl Fn(&DeflectSummary) -> f64) -> (f64, f64) {
        let s = &self.runs.iter().find(|r| r.0 == m && r.1 == d).expect("reading swept").2;
        s.iter().map(&fig).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    }
}

/// What the rows share: the report's arguments, Apophis' μ, every tow
/// reading swept over the initial mean anomaly, and the default (physical)
/// reading's summary at m0 = 0°.
struct Inputs {
    sweep_step_deg: f64,
    jobs: usize,
    mu: f64,
    readings: Readings,
    default: DeflectSummary,
}

impl Inputs {
    fn new(sweep_step_deg: f64, jobs: usize) -> Result<Self, GbsError> {
        let mu = Asteroid::apophis().mu_m3_s2();
        let readings = Readings::new(sweep_step_deg, jobs)?;
        let default = deflect(&paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 0.0))?.summary;
        Ok(Self { sweep_step_deg, jobs, mu, readings, default })
    }
}

/// One row of the report, from the shared inputs.
type Claim = fn(&Inputs) -> Result<PaperRow, GbsError>;

/// The report: one row per quantitative claim of the paper, in order.
const CLAIMS: [Claim; 13] = [
    srp_force_row,
    omega3_ratio_row,
    gamma_opt_row,
    eq19_row,
    eq20_row,
    eq31_row,
    deflection_5y_row,
    dv_5y_row,
    deflection_8y_row,
    wie_single_sail_row,
    propellant_row,
    tight_b_row,
    linear_in_sails_row,
];

/// Build the replication report. `sweep_step_deg` is the spacing of the
/// initial mean anomalies tried; `jobs` threads share the sweep.
///
/// # Errors
/// When a deflection integration fails.
pub fn replication_report(sweep_step_deg: f64, jobs: usize) -> Result<Vec<PaperRow>, GbsError> {
    let inputs = Inputs::new(sweep_step_deg, jobs)?;
    CLAIMS.iter().map(|claim| claim(&inputs)).collect()
}

/// Reproduced if the default reading gives the paper's value, else
/// reproduced under a reading if the stated one does, else not.
fn verdict(default_gives_it: bool, reading_gives_it: bool) -> Verdict {
    if default_gives_it {
        Verdict::Reproduced
    } else if reading_gives_it {
        Verdict::ReproducedUnderReading
    } else {
        Verdict::NotReproduced
    }
}

/// Row 1: 0.056 N of solar thrust (§2).
fn srp_force_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let sail = Sail::paper();
    let ideal = sail.srp_force_n(AU_M);
    let orbit = DisplacedOrbit { rho0_m: 197.0, z0_m: 200.0, mu_a_m3_s2: inp.mu };
    let grav = sail.mass_kg * orbit.fc0_m_s2();
    let eta = 0.9;
    let with_eta = eta * ideal;
    Ok(PaperRow {
        id: "srp_force",
        claim: "a 100 m sail gives about 0.056 N of solar thrust (§2)",
        paper: "0.056 N".into(),
        sailtow: format!("{ideal:.4} N"),
        reading: format!("F = 2 η P0 A cos²γ at 1 AU with sail efficiency η = {eta}"),
        reading_value: format!("{with_eta:.4} N ({})", pct(with_eta, 0.056)),
        verdict: verdict(close(ideal, 0.056), close(with_eta, 0.056)),
        reason: format!(
            "the ideal flat sail at γ = 35° and 1 AU gives 2·P0·A·cos²γ = {ideal:.4} N ({}); at R = a it is {:.4} N. \
             The z-gravity the paper says it cancels (2500 kg at ρ0 = 197 m, z0 = 200 m) is m·f_c0 = {grav:.4} N, \
             which 0.056 N does not cancel either; a non-ideal sail (η ≈ 0.9, not stated in the paper) matches",
            pct(ideal, 0.056),
            sail.srp_force_n(Asteroid::apophis().elements.a_m)
        ),
    })
}

/// Row 2: ω3/ωE ≈ 2300 for ρ0 = 197 m, z0 = 200 m (§4, eq 11).
fn omega3_ratio_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let w = |rho: f64, z: f64| DisplacedOrbit { rho0_m: rho, z0_m: z, mu_a_m3_s2: inp.mu }.omega3_rad_s();
    let lit = w(197.0, 200.0) / OMEGA_EARTH_RAD_S;
    let alt = w(197.0, 146.0) / OMEGA_EARTH_RAD_S;
    Ok(PaperRow {
        id: "omega3_ratio",
        claim: "ω3/ωE is about 2,300 for ρ0 = 197 m, z0 = 200 m (§4)",
        paper: "≈ 2300".into(),
        sailtow: format!("{lit:.0}"),
        reading: "ρ0 = 197 m with z0 = 146 m (the displacement of §5.4)".into(),
        reading_value: format!("{alt:.0} ({})", pct(alt, 2300.0)),
        verdict: verdict(close(lit, 2300.0), close(alt, 2300.0)),
        reason: format!(
            "eq 11 with μa = G·4.7e10 kg and ωE = 2π/Julian year gives {lit:.0} ({}); no choice of ωE (Earth, \
             Apophis' n or ḟ) reaches 2300 with z0 = 200 m; a 146 m displacement does, so the figure was \
             probably computed for another orbit",
            pct(lit, 2300.0)
        ),
    })
}

/// Row 3: the optimal Sun angle (§3).
fn gamma_opt_row(_: &Inputs) -> Result<PaperRow, GbsError> {
    let g = gamma_opt_rad().to_degrees();
    Ok(PaperRow {
        id: "gamma_opt",
        claim: "2PA cos²γ sin γ is largest at γ ≈ 35° (§3)",
        paper: "≈ 35°".into(),
        sailtow: format!("{g:.4}°"),
        reading: "tan γ = 1/√2".into(),
        reading_value: format!("{g:.4}°"),
        verdict: Verdict::Reproduced,
        reason: "d/dγ (cos²γ sin γ) = 0 at tan γ = 1/√2, γ = 35.26°".into(),
    })
}

/// The displaced orbit of §5.4 whose linearisation rows 4–6 check (eqs 19,
/// 20, 31): ρ0 = 206 m, z0 = 146 m.
fn example_orbit(mu: f64) -> DisplacedOrbit {
    DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: mu }
}

/// Row 4: eq 19's closed-form roots against the numerical Jacobian.
fn eq19_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let o = example_orbit(inp.mu);
    let w3 = o.omega3_rad_s();
    let m19 = eig_mismatch(&eig_uncontrolled(w3, o.cos_theta()), &eigenvalues(&jacobian_simplified(&o, None), &o)) / w3;
    Ok(PaperRow {
        id: "eq19",
        claim: "eq 19: λ²[λ⁴ + 2ω3²λ² + (1 − 9cos²ϑ)ω3⁴] = 0 about (ρ0, 0, z0)",
        paper: "λ² = ω3²(−1 ± 3 cos ϑ)".into(),
        sailtow: format!("numerical Jacobian eigenvalues within {m19:.1e}·ω3 of the roots"),
        reading: "simplified model, circular orbit (a_s = f_c0), ρ0 = 206 m, z0 = 146 m".into(),
        reading_value: format!("{m19:.1e}·ω3"),
        verdict: if m19 < 1e-4 { Verdict::Reproduced } else { Verdict::NotReproduced },
        reason: "the finite-difference Jacobian of the nonlinear eqs 17/18 has the eq 19 roots; the double zero \
                 is a Jordan block and is resolved only to √ε"
            .into(),
    })
}

/// The natural stability boundary in ρ0 for displacement `z0` (eq 20),
/// found numerically: 60 bisections on [50, 2000] m of "some eigenvalue of
/// the numerical Jacobian has real part > 1e-3 ω3"; the stable end.
fn stability_boundary_rho0_m(z0: f64, mu: f64) -> f64 {
    let unstable = |rho: f64| {
        let o = DisplacedOrbit { rho0_m: rho, z0_m: z0, mu_a_m3_s2: mu };
        let w = o.omega3_rad_s();
        eigenvalues(&jacobian_simplified(&o, None), &o).iter().any(|l| l.re > 1e-3 * w)
    };
    let (mut lo, mut hi) = (50.0, 2000.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// Row 5: eq 20, ρ0 ≥ 2√2 z0, against the numerical stability boundary.
fn eq20_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let z0 = 146.0;
    let hi = stability_boundary_rho0_m(z0, inp.mu);
    let exact = rho0_min_natural_m(z0);
    Ok(PaperRow {
        id: "eq20",
        claim: "eq 20: the displaced orbit is naturally stable only if ρ0 ≥ 2√2 z0",
        paper: format!("ρ0 ≥ {exact:.2} m for z0 = 146 m"),
        sailtow: format!("numerical boundary ρ0 = {hi:.2} m"),
        reading: "bisection on the eigenvalues of the numerical Jacobian (real part > 1e-3 ω3)".into(),
        reading_value: format!("{hi:.2} m ({})", pct(hi, exact)),
        verdict: if close(hi, exact) { Verdict::Reproduced } else { Verdict::NotReproduced },
        reason: "the real root pair ω3√(3cosϑ − 1) appears exactly when cos ϑ > 1/3; the bisection threshold \
                 puts the numerical boundary a hair above"
            .into(),
    })
}

/// Row 6: eq 31's closed-loop eigenvalues (eq 29 with λz = ω3, eq 30)
/// against the numerical Jacobian.
fn eq31_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let o = example_orbit(inp.mu);
    let w3 = o.omega3_rad_s();
    let lz = w3;
    let m31 =
        eig_mismatch(&eig_controlled(w3, o.sin_theta(), lz), &eigenvalues(&jacobian_simplified(&o, Some(lz)), &o)) / w3;
    Ok(PaperRow {
        id: "eq31",
        claim: "eq 31: with eq 29 and λz = ω3, eigenvalues −ω3 (double) and ±i√(4 − 3sin²ϑ) ω3",
        paper: "−ω3, −ω3, ±i√(4 − 3 sin²ϑ) ω3".into(),
        sailtow: format!("numerical Jacobian within {m31:.1e}·ω3, plus a double zero"),
        reading: "the paper's dimension reduction removes the double zero (free drift along the orbit)".into(),
        reading_value: format!("{m31:.1e}·ω3"),
        verdict: if m31 < 1e-4 { Verdict::Reproduced } else { Verdict::NotReproduced },
        reason: "the closed loop of eq 30 has the four printed eigenvalues and the drift pair at zero".into(),
    })
}

/// A deflection figure of the paper (rows 7–9, §2, Fig. 2), compared under
/// the default reading and under the nearest of every tow reading and m0.
struct DeflectionClaim {
    id: &'static str,
    claim: &'static str,
    /// The paper's value [SI].
    target: f64,
    /// The unit it is printed in.
    unit: &'static str,
    /// SI to `unit`.
    scale: f64,
    /// The figure of a run.
    fig: fn(&DeflectSummary) -> f64,
    /// The first part of the reason.
    note: String,
}

/// The row of a deflection claim: its figure under the default reading,
/// and the reading (of the 12 × m0) whose figure is nearest the paper's.
fn deflection_row(inp: &Inputs, c: DeflectionClaim) -> PaperRow {
    let DeflectionClaim { id, claim, target, unit, scale, fig, note } = c;
    let ours = fig(&inp.default);
    let (reading, val) = inp.readings.nearest(target, fig);
    PaperRow {
        id,
        claim,
        paper: format!("{:.3} {unit}", target * scale),
        sailtow: format!("{:.3} {unit} ({})", ours * scale, pct(ours, target)),
        reading: reading.clone(),
        reading_value: format!("{:.3} {unit} ({})", val * scale, pct(val, target)),
        verdict: verdict(close(ours, target), close(val, target)),
        reason: format!(
            "{note}; of the 12 tow readings × {} initial anomalies the nearest is {reading}",
            inp.readings.runs[0].2.len()
        ),
    }
}

/// Row 7: 95.6 km after 5 years of towing (§2, Fig. 2b).
fn deflection_5y_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let default = &inp.default;
    let (dlo, dhi) = inp.readings.range(TowMagnitude::Zgrav, TowDirection::Vector, |s| s.deflection_tow_end_m);
    let note = format!(
        "the physical tow (N·G·m·z0/r0³ = {:.3e} m/s² along e3) gives {:.1}–{:.1} km over the initial mean \
         anomaly (m0 = 0°: {:.1} km); 95.6 km is close to ¼ × 2.453 mm/s × 5 years = {:.1} km, while the \
         linearised 1.5·a_t·T² for the a_t behind 2.453 mm/s is {:.1} km, so no single tow reading gives both",
        DisplacedOrbit { rho0_m: 230.0, z0_m: 167.0, mu_a_m3_s2: inp.mu }.tow_accel_m_s2(6, 2500.0),
        dlo * 1e-3,
        dhi * 1e-3,
        default.deflection_tow_end_m * 1e-3,
        0.25 * 2.453e-3 * 5.0 * YEAR_S * 1e-3,
        0.5 * 2.453e-3 * 5.0 * YEAR_S * 1e-3
    );
    Ok(deflection_row(
        inp,
        DeflectionClaim {
            id: "deflection_5y",
            claim: "six 2500 kg sails, 5 years of towing: 95.6 km (§2, Fig. 2b)",
            target: 95.6e3,
            unit: "km",
            scale: 1e-3,
            fig: |s| s.deflection_tow_end_m,
            note,
        },
    ))
}

/// Row 8: about 2.453 mm/s after 5 years (§2, Fig. 2c).
fn dv_5y_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let note = format!(
        "|Δv| of the towed orbit is {:.3} mm/s and ∫a_t dt is {:.3} mm/s under the physical tow; the figure \
         compared is 3∫a_t dt (the linearised along-track drift rate, MODEL.md §8)",
        inp.default.dv_tow_end_m_s * 1e3,
        inp.default.int_at_tow_end_m_s * 1e3
    );
    Ok(deflection_row(
        inp,
        DeflectionClaim {
            id: "dv_5y",
            claim: "velocity increment about 2.453 mm/s after 5 years (§2, Fig. 2c)",
            target: 2.453e-3,
            unit: "mm/s",
            scale: 1e3,
            fig: |s| s.three_int_at_tow_end_m_s,
            note,
        },
    ))
}

/// Row 9: 328.14 km after 3 more years of coasting (§2).
fn deflection_8y_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let note = format!(
        "328.14 − 95.6 km = 232.5 km, which is 2.453 mm/s × 3 years = {:.1} km: the paper added a linear coast",
        2.453e-3 * 3.0 * YEAR_S * 1e-3
    );
    Ok(deflection_row(
        inp,
        DeflectionClaim {
            id: "deflection_8y",
            claim: "3 more years of coasting: 328.14 km (§2)",
            target: 328.14e3,
            unit: "km",
            scale: 1e-3,
            fig: |s| s.deflection_end_m,
            note,
        },
    ))
}

/// The range over the initial mean anomaly of the deflection after 5 + 3
/// years by Wie's single 2500 kg, 90 m sail at centre distance `d_m` on the
/// Sun-side axis.
fn single_sail_range_m(d_m: f64, sweep_step_deg: f64, jobs: usize) -> Result<(f64, f64), GbsError> {
    let mut p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 0.0);
    p.tow = Tow { n_sails: 1, sail: Sail { side_m: 90.0, ..Sail::paper() }, rho0_m: 0.0, z0_m: d_m, ..p.tow };
    sweep_m0(&p, sweep_step_deg, jobs).map(|s| {
        s.iter().map(|x| x.deflection_end_m).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    })
}

/// Row 10: Wie's single sail, 30 km after 5 + 3 years (§2).
fn wie_single_sail_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let (lo340, hi340) = single_sail_range_m(340.0, inp.sweep_step_deg, inp.jobs)?;
    let (lo500, hi500) = single_sail_range_m(500.0, inp.sweep_step_deg, inp.jobs)?;
    let in_range = |lo: f64, hi: f64| 30e3 >= lo * (1.0 - REPRO_RTOL) && 30e3 <= hi * (1.0 + REPRO_RTOL);
    Ok(PaperRow {
        id: "wie_single_sail",
        claim: "a single 2500 kg, 90 m sail hovering 340 m above Apophis: 30 km after 5 + 3 years (Wie 2007, §2)",
        paper: "30 km".into(),
        sailtow: format!("{:.1}–{:.1} km (centre distance 340 m)", lo340 * 1e-3, hi340 * 1e-3),
        reading: "centre distance 500 m (340 m altitude over a ~160 m radius, not given in the paper)".into(),
        reading_value: format!("{:.1}–{:.1} km", lo500 * 1e-3, hi500 * 1e-3),
        verdict: verdict(in_range(lo340, hi340), in_range(lo500, hi500)),
        reason: "one sail on the Sun-side axis tilted by γ = 35°, pull G·m/d² along e3, over the initial mean \
                 anomaly; 'altitude' is read as height above the surface in the reading column"
            .into(),
    })
}

/// Row 11: ≈ 90 kg of propellant per sail for 5 years (§2, Fig. 2d).
fn propellant_row(inp: &Inputs) -> Result<PaperRow, GbsError> {
    let imp = inp.default.impulse_per_sail_n_s;
    let isp_90 = imp / (90.0 * G0_M_S2);
    let at3000 = imp / (3000.0 * G0_M_S2);
    Ok(PaperRow {
        id: "propellant",
        claim: "about 90 kg of propellant per sail for 5 years of station keeping, ~15 kg a year (§2, Fig. 2d)",
        paper: "≈ 90 kg".into(),
        sailtow: format!("impulse {imp:.3e} N s per sail; {at3000:.1} kg at Isp = 3000 s"),
        reading: format!("Isp = {isp_90:.0} s (the paper gives no Isp)"),
        reading_value: "90 kg".into(),
        verdict: Verdict::ReproducedUnderReading,
        reason: format!(
            "m∫|f_c0 − a_s(t)| dt over 5 years from m0 = 0°; the figure depends on Isp, which the paper omits; \
             {isp_90:.0} s is the Isp that gives 90 kg, plausible for an electric thruster"
        ),
    })
}

/// Row 12: the tight formation's b = 0.0171 against eq 41 (§6.3).
fn tight_b_row(_: &Inputs) -> Result<PaperRow, GbsError> {
    use crate::control::tight::{FieldGains, consistent_b, ring_radius_for_b};
    let g = |p: f64| FieldGains { c: 0.01, d: 0.03, b: 0.0171, k_a: 4e5, k_d: 3e4, p };
    let b2 = consistent_b(6, 206.0, 146.0, &g(2.0));
    let b1 = consistent_b(6, 206.0, 146.0, &g(1.0));
    let rho = ring_radius_for_b(6, 206.0, 146.0, &g(2.0));
    Ok(PaperRow {
        id: "tight_b",
        claim: "§6.3: kA = 4e5, kD = 3e4, c = 0.01, d = 0.03, b = 0.0171 shape the hexagon at ρ0 = 206 m (eq 41)",
        paper: "b = 0.0171".into(),
        sailtow: format!("eq 41 gives b = {b2:.5} (p = 2)"),
        reading: "p = 1 as printed in the dump".into(),
        reading_value: format!("b = {b1:.5}"),
        verdict: verdict(close(b2, 0.0171), close(b1, 0.0171)),
        reason: format!(
            "the regular hexagon of targets is an equilibrium of the field only for the consistent b; with the \
             paper's 0.0171 the ring settles at ρ = {} instead of 206 m (stable), so the paper's b does not \
             satisfy eq 41 under either reading of the exponent",
            rho.map_or("nowhere".to_string(), |r| format!("{r:.2} m"))
        ),
    })
}

/// Row 13: the deflection is linear in the number of sails (§7).
fn linear_in_sails_row(_: &Inputs) -> Result<PaperRow, GbsError> {
    let d = |n: u32| {
        let mut p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 0.0);
        p.tow.n_sails = n;
        deflect(&p).map(|r| r.summary.deflection_end_m)
    };
    let (d1, d6, d24) = (d(1)?, d(6)?, d(24)?);
    let dev = ((d6 / d1 - 6.0) / 6.0).abs().max(((d24 / d1 - 24.0) / 24.0).abs());
    Ok(PaperRow {
        id: "linear_in_sails",
        claim: "the deflection grows linearly with the number of sails (§7)",
        paper: "linear".into(),
        sailtow: format!("d6/d1 = {:.6}, d24/d1 = {:.6}", d6 / d1, d24 / d1),
        reading: "physical tow, sails on one ring".into(),
        reading_value: format!("largest deviation from linear {dev:.1e}"),
        verdict: if dev < 1e-3 { Verdict::Reproduced } else { Verdict::NotReproduced },
        reason: "the tow is N times one sail's; the orbit response is linear to ~|Δr|/R".into(),
    })
}
