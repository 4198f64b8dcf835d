//! Each row's computed value against a closed form or an integration
//! written here, independently of the code under test (own constants,
//! own Kepler solver, own fixed-step RK4), and each row's verdict pinned.

use super::*;
use std::f64::consts::{PI, SQRT_2};
use std::sync::OnceLock;

// The paper's and MODEL.md §1's numbers, written out again.
const G: f64 = 6.674e-11;
const MU_S: f64 = 1.327_124_400_18e20;
const AU: f64 = 1.495_978_707e11;
const P0: f64 = 4.56e-6;
const GRAV0: f64 = 9.80665;
const YEAR: f64 = 365.25 * 86_400.0;
const M_AST: f64 = 4.7e10;
const A_AST: f64 = 0.92239 * AU;
const E_AST: f64 = 0.19104;
const M_SAIL: f64 = 2500.0;
const GAMMA: f64 = 35.0 * PI / 180.0;

fn mu_a() -> f64 {
    G * M_AST
}

/// β μs cos²γ of the 100 m, 2500 kg sail [m³/s²].
fn srp_k() -> f64 {
    2.0 * P0 * 1e4 * AU * AU / M_SAIL * GAMMA.cos().powi(2)
}

/// True anomaly and distance on Apophis' orbit at mean anomaly `m`
/// (Newton on Kepler's equation from E = M + e sin M).
fn kepler(m: f64) -> (f64, f64) {
    let mut ea = m + E_AST * m.sin();
    for _ in 0..50 {
        let d = (ea - E_AST * ea.sin() - m) / (1.0 - E_AST * ea.cos());
        ea -= d;
        if d.abs() < 1e-15 {
            break;
        }
    }
    let f = 2.0 * (((1.0 + E_AST) / (1.0 - E_AST)).sqrt() * (ea / 2.0).tan()).atan();
    (f, A_AST * (1.0 - E_AST * ea.cos()))
}

fn n_ast() -> f64 {
    (MU_S / A_AST.powi(3)).sqrt()
}

fn close(a: f64, b: f64, rtol: f64) -> bool {
    ((a - b) / b).abs() <= rtol
}

/// The whole report, built once for every test (sweep step 90°, 2 threads).
fn report() -> &'static [PaperRow] {
    static REPORT: OnceLock<Vec<PaperRow>> = OnceLock::new();
    REPORT.get_or_init(|| replication_report(90.0, 2).expect("the report builds"))
}

fn row(id: &str) -> &'static PaperRow {
    report().iter().find(|r| r.id == id).unwrap_or_else(|| panic!("no row {id}"))
}

fn computed(id: &str) -> f64 {
    row(id).computed_value.unwrap_or_else(|| panic!("{id}: nothing computed"))
}

#[track_caller]
fn assert_close(id: &str, got: f64, want: f64, rtol: f64) {
    assert!(
        close(got, want, rtol),
        "{id}: {got:e} against {want:e} (rel. err {:e} > {rtol:e})",
        ((got - want) / want).abs()
    );
}

#[test]
fn printed_rtol_is_half_the_last_significant_digit() {
    for (s, want) in [
        ("0.056", 0.0005 / 0.056),
        ("95.6", 0.05 / 95.6),
        ("328.14", 0.005 / 328.14),
        ("2.453", 0.0005 / 2.453),
        ("2,300", 50.0 / 2300.0),
        ("30", 5.0 / 30.0),
        ("206", 0.5 / 206.0),
        ("7", 0.5 / 7.0),
        ("0.0171", 0.00005 / 0.0171),
    ] {
        assert_close(s, printed_rtol(s), want, 1e-12);
    }
}

#[test]
fn verdict_follows_the_numbers_and_the_reading_kind() {
    use ReadingKind::*;
    assert_eq!(verdict(10.0, Some(10.4), 0.05, Literal), Verdict::Reproduced);
    assert_eq!(verdict(10.0, Some(10.4), 0.05, APriori), Verdict::ReproducedUnderReading);
    assert_eq!(verdict(10.0, Some(10.4), 0.05, SolvedFromPaper), Verdict::ExplainedBy);
    assert_eq!(verdict(10.0, Some(10.6), 0.05, Literal), Verdict::NotReproduced);
    assert_eq!(verdict(10.0, Some(9.4), 0.05, APriori), Verdict::NotReproduced);
    assert_eq!(verdict(10.0, Some(10.6), 0.05, SolvedFromPaper), Verdict::NotReproduced);
    assert_eq!(verdict(10.0, None, 0.05, NotComputable), Verdict::NotReproduced);
    assert_eq!(verdict(-2.0, Some(-2.0), 0.0, Literal), Verdict::Reproduced);
    assert_eq!(verdict(1.0, Some(f64::NAN), 0.5, Literal), Verdict::NotReproduced);
    assert_eq!(median(&[3, 1, 2]), 2.0);
    assert_eq!(median(&[4, 1, 2, 9]), 3.0);
}

#[test]
fn every_row_is_consistent() {
    let rows = report();
    let mut ids: Vec<&str> = rows.iter().map(|r| r.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), rows.len(), "duplicate ids");
    for r in rows {
        assert_eq!(r.verdict, verdict(r.paper_value, r.computed_value, r.tolerance, r.reading_kind), "{}", r.id);
        assert_eq!(r.rel_error, r.computed_value.map(|c| rel_err(c, r.paper_value)), "{}", r.id);
        assert!(!r.reading.is_empty() && !r.reading_basis.is_empty() && !r.tolerance_basis.is_empty(), "{}", r.id);
        if r.computed_value.is_none() {
            assert_eq!(r.reading_kind, ReadingKind::NotComputable, "{}", r.id);
            assert!(r.note.starts_with("not computed: "), "{}", r.id);
        }
    }
}

#[test]
fn claims_outside_the_model_are_not_reproduced_with_a_reason() {
    for id in
        ["standoff_energy", "sail_impact_velocity", "solar_collector", "mcinnes_tractor", "wie_attitude_propellant"]
    {
        let r = row(id);
        assert_eq!(r.computed_value, None, "{id}");
        assert_eq!(r.verdict, Verdict::NotReproduced, "{id}");
    }
}

#[test]
fn mcinnes_propellant_closed_form() {
    assert_close("450", computed("mcinnes_propellant_450"), 1.0 * YEAR / (450.0 * GRAV0) / 1000.0, 1e-9);
    assert_close("3000", computed("mcinnes_propellant_3000"), 1.0 * YEAR / (3000.0 * GRAV0) / 1000.0, 1e-9);
    assert_eq!(row("mcinnes_propellant_450").verdict, Verdict::Reproduced);
    assert_eq!(row("mcinnes_propellant_3000").verdict, Verdict::Reproduced);
}

#[test]
fn srp_force_and_the_gravity_it_cancels_closed_form() {
    assert_close("srp_force", computed("srp_force"), 2.0 * P0 * 1e4 * GAMMA.cos().powi(2), 1e-9);
    assert_eq!(row("srp_force").verdict, Verdict::NotReproduced);
    let r0 = (197f64.powi(2) + 200f64.powi(2)).sqrt();
    assert_close("srp_cancels_gravity", computed("srp_cancels_gravity"), M_SAIL * mu_a() * 200.0 / r0.powi(3), 1e-9);
    assert_eq!(row("srp_cancels_gravity").verdict, Verdict::NotReproduced);
}

#[test]
fn gamma_opt_and_omega3_ratio_closed_form() {
    assert_close("gamma_opt", computed("gamma_opt"), (1.0 / SQRT_2).atan().to_degrees(), 1e-9);
    assert_eq!(row("gamma_opt").verdict, Verdict::Reproduced);
    let r0 = (197f64.powi(2) + 200f64.powi(2)).sqrt();
    let ratio = (mu_a() / r0.powi(3)).sqrt() / (2.0 * PI / YEAR);
    assert_close("omega3_ratio", computed("omega3_ratio"), ratio, 1e-9);
    assert_eq!(row("omega3_ratio").verdict, Verdict::NotReproduced);
}

#[test]
fn eq4_as_printed_is_not_the_derivative_of_eq3() {
    let (f, _) = kepler(60f64.to_radians());
    let n = n_ast();
    let e = E_AST;
    let fddot = |p: i32| -2.0 * n * n * e * f.sin() * (1.0 + e * f.cos()).powi(p) / (1.0 - e * e).powi(3);
    let r = row("eq4");
    assert_close("eq4 paper", r.paper_value, fddot(4), 1e-9);
    // d/dt of eq 3 is the power 3.
    assert_close("eq4 computed", computed("eq4"), fddot(3), 1e-7);
    assert_eq!(r.verdict, Verdict::NotReproduced);
}

#[test]
fn eq19_eq20_eq31_against_the_closed_forms() {
    let r0 = (206f64.powi(2) + 146f64.powi(2)).sqrt();
    let (cos_t, sin_t) = (146.0 / r0, 206.0 / r0);
    assert_close("eq19 paper", row("eq19").paper_value, (3.0 * cos_t - 1.0).sqrt(), 1e-9);
    assert_close("eq19", computed("eq19"), (3.0 * cos_t - 1.0).sqrt(), 1e-6);
    assert_close("eq20", computed("eq20"), 2.0 * SQRT_2 * 146.0, 1e-5);
    assert_close("eq31 paper", row("eq31").paper_value, (4.0 - 3.0 * sin_t * sin_t).sqrt(), 1e-9);
    assert_close("eq31", computed("eq31"), (4.0 - 3.0 * sin_t * sin_t).sqrt(), 1e-6);
    for id in ["eq19", "eq20", "eq31"] {
        assert_eq!(row(id).verdict, Verdict::Reproduced, "{id}");
    }
}

/// The radial component of the field (eqs 35, 37, 39, p = 2) on sail 0 of a
/// regular hexagon of radius `rho` whose targets are the hexagon of ρ0 = 206 m.
fn hexagon_radial_field(rho: f64, b: f64) -> f64 {
    let (rho0, c, d, k_a, k_d) = (206.0, 0.01, 0.03, 4e5, 3e4);
    let mut g = 0.0;
    for j in 0..6 {
        let th = 2.0 * PI * j as f64 / 6.0;
        // Gather and dock towards target j, (ξj − r0)·r̂.
        let to_target = rho0 * th.cos() - rho;
        let dist2 = rho0 * rho0 + rho * rho - 2.0 * rho * rho0 * th.cos();
        g += c * to_target + d * (-dist2 / k_d).exp() * to_target;
        if j > 0 {
            // Avoid sail j, (r0 − rj)·r̂.
            let pair2 = 2.0 * rho * rho * (1.0 - th.cos());
            g += b * (-pair2 / k_a).exp() * rho * (1.0 - th.cos());
        }
    }
    g
}

/// The settled ring radius with the paper's b, by bisection of the field.
fn settled_rho_m() -> f64 {
    let (mut lo, mut hi) = (207.0, 300.0);
    assert!(hexagon_radial_field(lo, 0.0171) > 0.0 && hexagon_radial_field(hi, 0.0171) < 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if hexagon_radial_field(mid, 0.0171) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn tight_b_and_ring_radius_against_the_hexagon_field() {
    // g is linear in b: b = −(gather + dock)/(avoid per unit b) at ρ = ρ0.
    let b = -hexagon_radial_field(206.0, 0.0) / (hexagon_radial_field(206.0, 1.0) - hexagon_radial_field(206.0, 0.0));
    assert_close("tight_b", computed("tight_b"), b, 1e-9);
    assert_eq!(row("tight_b").verdict, Verdict::NotReproduced);
    assert_close("tight_ring_radius", computed("tight_ring_radius"), settled_rho_m(), 1e-6);
    assert_eq!(row("tight_ring_radius").verdict, Verdict::NotReproduced);
}

#[test]
fn steady_control_against_the_equilibrium_of_the_settled_ring() {
    // The paper value: f_c0 − a_s at the run's end (1 day from perihelion).
    let t_end = 86_400.0;
    let (_, r_sun) = kepler(n_ast() * t_end);
    let a_s = srp_k() / (r_sun * r_sun);
    let r0 = (206f64.powi(2) + 146f64.powi(2)).sqrt();
    let r = row("steady_control_z");
    assert_close("steady paper", r.paper_value, (mu_a() * 146.0 / r0.powi(3) - a_s) * 1e6, 1e-9);
    // Where the paper's b settles (ρ*, z0), the equivalent control of the
    // sails at rest is −f_g of eq 17: z, μa z0/r*³ − a_s; in plane,
    // −(ω3² − μa/r*³) ρ*, with ω3 of the design orbit.
    let rho = settled_rho_m();
    let rs = (rho * rho + 146.0 * 146.0).sqrt();
    let fz = mu_a() * 146.0 / rs.powi(3) - a_s;
    let fxy = (mu_a() / r0.powi(3) - mu_a() / rs.powi(3)) * rho;
    assert_close("steady_control_z", computed("steady_control_z"), fz * 1e6, 1e-3);
    assert_eq!(r.verdict, Verdict::NotReproduced);
    assert_close("steady_control_along_z", computed("steady_control_along_z"), fz.abs() / fz.hypot(fxy), 1e-3);
    assert_eq!(row("steady_control_along_z").verdict, Verdict::NotReproduced);
    // With the b of eq 41 the sails sit on the design ring: f_c0 − a_s, along z.
    let consistent = |id: &str| row(id).alternatives[0].computed_value.expect("a value");
    assert_close("steady consistent", consistent("steady_control_z"), r.paper_value, 1e-3);
    assert_close("along z consistent", consistent("steady_control_along_z"), 1.0, 1e-3);
}

/// An independent deflection: the towed and the untowed heliocentric
/// orbits by fixed-step RK4 (h = 0.25 day, a whole number of steps a
/// year; smaller steps gain round-off, not accuracy) from the same state, the tow
/// N·G·m·z0/r0³ along cos γ r̂ + sin γ (ĥ × r̂) of the towed state for
/// 5 years, then 3 of coasting. |Δr| [m] and |Δv| [m/s] at 5 and 8 years.
fn rk4_deflection(n_sails: f64, rho0: f64, z0: f64) -> [f64; 4] {
    let a_tow = n_sails * G * M_SAIL * z0 / (rho0 * rho0 + z0 * z0).powf(1.5);
    let orbit = KeplerOrbit::new(Asteroid::apophis().elements, MU_SUN_M3_S2, 0.0);
    let (r, v) = orbit.state_at(0.0);
    let rhs = |x: &[Vector3<f64>; 2], tow: bool| -> [Vector3<f64>; 2] {
        let (r, v) = (x[0], x[1]);
        let mut a = -MU_S / r.norm().powi(3) * r;
        if tow {
            let rh = r.normalize();
            let th = r.cross(&v).normalize().cross(&rh);
            a += a_tow * (GAMMA.cos() * rh + GAMMA.sin() * th);
        }
        [v, a]
    };
    let step = |x: &mut [Vector3<f64>; 2], h: f64, tow: bool| {
        let add = |x: &[Vector3<f64>; 2], k: &[Vector3<f64>; 2], s: f64| [x[0] + s * k[0], x[1] + s * k[1]];
        let k1 = rhs(x, tow);
        let k2 = rhs(&add(x, &k1, h / 2.0), tow);
        let k3 = rhs(&add(x, &k2, h / 2.0), tow);
        let k4 = rhs(&add(x, &k3, h), tow);
        for i in 0..2 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    };
    let h = 0.25 * 86_400.0;
    let per_year = (YEAR / h).round() as usize;
    assert_eq!(per_year as f64 * h, YEAR);
    let (mut towed, mut free) = ([r, v], [r, v]);
    let mut out = [0.0; 4];
    for k in 0..8 * per_year {
        let tow = k < 5 * per_year;
        step(&mut towed, h, tow);
        step(&mut free, h, false);
        if k + 1 == 5 * per_year {
            out[0] = (towed[0] - free[0]).norm();
            out[1] = (towed[1] - free[1]).norm();
        }
    }
    out[2] = (towed[0] - free[0]).norm();
    out[3] = (towed[1] - free[1]).norm();
    out
}

#[test]
fn deflection_rows_against_an_independent_rk4_integration() {
    let six = rk4_deflection(6.0, 230.0, 167.0);
    assert_close("deflection_5y", computed("deflection_5y"), six[0] * 1e-3, 1e-5);
    assert_close("dv_5y", computed("dv_5y"), six[1] * 1e3, 1e-5);
    assert_close("deflection_8y", computed("deflection_8y"), six[2] * 1e-3, 1e-5);
    let wie = rk4_deflection(1.0, 0.0, 340.0 + 170.0);
    assert_close("wie_single_sail", computed("wie_single_sail"), wie[2] * 1e-3, 1e-5);
    assert_close("ratio_to_wie", computed("ratio_to_wie"), six[2] / wie[2], 1e-5);
    for id in ["deflection_5y", "dv_5y", "deflection_8y"] {
        assert_eq!(row(id).verdict, Verdict::NotReproduced, "{id}");
    }
    assert_eq!(row("wie_single_sail").verdict, Verdict::NotReproduced);
    assert_eq!(row("ratio_to_wie").verdict, Verdict::ReproducedUnderReading);
}

#[test]
fn linear_in_sails_against_an_independent_rk4_integration() {
    let one = rk4_deflection(1.0, 230.0, 167.0);
    let many = rk4_deflection(24.0, 230.0, 167.0);
    assert_close("linear_in_sails", computed("linear_in_sails"), many[2] / one[2], 1e-5);
    assert_eq!(row("linear_in_sails").verdict, Verdict::ReproducedUnderReading);
}

#[test]
fn propellant_against_an_independent_quadrature() {
    // m ∫₀^5y |f_c0 − a_s(t)| dt by composite Simpson on 400,000 intervals.
    let fc0 = mu_a() * 167.0 / (230f64.powi(2) + 167f64.powi(2)).powf(1.5);
    let integrand = |t: f64| {
        let (_, r) = kepler(n_ast() * t);
        (fc0 - srp_k() / (r * r)).abs()
    };
    let (t_end, n) = (5.0 * YEAR, 400_000);
    let h = t_end / n as f64;
    let mut s = integrand(0.0) + integrand(t_end);
    for k in 1..n {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * integrand(k as f64 * h);
    }
    let impulse = M_SAIL * s * h / 3.0;
    let kg = impulse / (3000.0 * GRAV0);
    assert_close("propellant", computed("propellant"), kg, 1e-7);
    assert_close("propellant_per_year", computed("propellant_per_year"), kg / 5.0, 1e-7);
    assert_eq!(row("propellant").verdict, Verdict::NotReproduced);
    assert_eq!(row("propellant_per_year").verdict, Verdict::NotReproduced);
}

#[test]
fn loose_jumps_is_the_median_of_the_literal_seeds() {
    let r = row("loose_jumps");
    let per_seed = loose_avoidance_events("zero", &LOOSE_SEEDS, 2).expect("runs");
    assert_eq!(r.computed_value, Some(median(&per_seed)));
    let drift_free = loose_avoidance_events("drift_free", &LOOSE_SEEDS, 2).expect("runs");
    assert_eq!(r.alternatives[0].computed_value, Some(median(&drift_free)));
    // Drift-free starts remove the radial drift that brings neighbours within L.
    assert!(drift_free.iter().sum::<u64>() < per_seed.iter().sum::<u64>());
    assert_eq!(r.verdict, Verdict::NotReproduced);
}

/// The loose law (eq 29 with eqs 32/33, rule: the higher index of a pair
/// is lifted) on the simplified plant (eq 18), by an RK4 written here with
/// the law at every stage, dt = 1 s; eq 29 cancels a_s(t) and the z
/// gravity, leaving z̈ = −2λz ż − λz²(z − z0) + f_a. The avoidance events:
/// pairs entering d < L, looked at the start of each step.
fn rk4_loose_events(initial: &[SailState], t_end_s: f64) -> u64 {
    let (rho0, z0, lz, w, l): (f64, f64, f64, f64, f64) = (206.0, 146.0, 2e-4, 1e-5, 100.0);
    let w3 = (mu_a() / (rho0 * rho0 + z0 * z0).powf(1.5)).sqrt();
    let n = initial.len();
    let accel = |r: &[Vector3<f64>], v: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
        let mut a: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                let (p, q) = (r[i], v[i]);
                let g = mu_a() / p.norm().powi(3);
                Vector3::new(
                    2.0 * w3 * q.y + w3 * w3 * p.x - g * p.x,
                    -2.0 * w3 * q.x + w3 * w3 * p.y - g * p.y,
                    -2.0 * lz * q.z - lz * lz * (p.z - z0),
                )
            })
            .collect();
        for i in 0..n {
            for j in i + 1..n {
                let d = (r[i] - r[j]).norm();
                if d < l {
                    a[j].z += w * (l - d);
                }
            }
        }
        a
    };
    let mut r: Vec<Vector3<f64>> = initial.iter().map(|s| s.r_m).collect();
    let mut v: Vec<Vector3<f64>> = initial.iter().map(|s| s.v_m_s).collect();
    let mut inside = vec![false; n * n];
    let mut events = 0;
    let h = 1.0;
    for _ in 0..(t_end_s / h).round() as u64 {
        for i in 0..n {
            for j in i + 1..n {
                let now = (r[i] - r[j]).norm() < l;
                if now && !inside[i * n + j] {
                    events += 1;
                }
                inside[i * n + j] = now;
            }
        }
        let shift = |x: &[Vector3<f64>], k: &[Vector3<f64>], s: f64| -> Vec<Vector3<f64>> {
            x.iter().zip(k).map(|(a, b)| a + s * b).collect()
        };
        let (k1r, k1v) = (v.clone(), accel(&r, &v));
        let (r2, v2) = (shift(&r, &k1r, h / 2.0), shift(&v, &k1v, h / 2.0));
        let (k2r, k2v) = (v2.clone(), accel(&r2, &v2));
        let (r3, v3) = (shift(&r, &k2r, h / 2.0), shift(&v, &k2v, h / 2.0));
        let (k3r, k3v) = (v3.clone(), accel(&r3, &v3));
        let (r4, v4) = (shift(&r, &k3r, h), shift(&v, &k3v, h));
        let (k4r, k4v) = (v4.clone(), accel(&r4, &v4));
        for i in 0..n {
            r[i] += h / 6.0 * (k1r[i] + 2.0 * k2r[i] + 2.0 * k3r[i] + k4r[i]);
            v[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
        }
    }
    events
}

/// The machinery behind `loose_jumps` (the scenario, the loose law, the
/// event count of [`RunCapture`]) against the integration above, on the
/// simplified plant with the law at every stage, where the two must agree
/// event for event: the literal start of each seed and one drift-free start.
#[test]
fn loose_event_counts_against_an_independent_rk4_integration() {
    let cases: Vec<(&str, u64)> = LOOSE_SEEDS.iter().map(|s| ("zero", *s)).chain([("drift_free", 1)]).collect();
    for (velocity, seed) in cases {
        let o = [
            format!("initial.seed={seed}"),
            format!("initial.velocity={velocity}"),
            "dynamics.model=simplified".to_string(),
            "controller.control=continuous".to_string(),
        ];
        let s = parse_with_overrides(DEFAULT_SCENARIO_TOML, DEFAULT_SCENARIO_NAME, &o).expect("valid");
        let setup = Setup::from_scenario(&s);
        let code = run_scenario(DEFAULT_SCENARIO_TOML, DEFAULT_SCENARIO_NAME, &o).expect("runs").avoidance_events;
        let here = rk4_loose_events(&setup.initial, s.run.duration_s);
        assert_eq!(code, here, "{velocity}, seed {seed}");
    }
}
