use super::*;
use crate::model::constants::{AU_M, YEAR_S};
use crate::model::{Elements, Sail};

fn params(e: f64, magnitude: TowMagnitude, direction: TowDirection, n: u32) -> DeflectParams {
    let mut asteroid = Asteroid::apophis();
    asteroid.elements.e = e;
    DeflectParams {
        asteroid,
        tow: Tow { n_sails: n, sail: Sail::paper(), rho0_m: 230.0, z0_m: 167.0, magnitude, direction },
        m0_rad: 0.7,
        tow_s: 1.0 * YEAR_S,
        coast_s: 0.5 * YEAR_S,
        isp_s: Some(3000.0),
        output_step_s: 86_400.0,
    }
}

#[test]
fn val_encke_matches_direct_integration_for_a_large_tow() {
    let p = params(0.19104, TowMagnitude::Fixed(1e-7), TowDirection::Vector, 6);
    let r = deflect(&p).unwrap();
    let times: Vec<f64> = [60.0, 200.0, 365.25, 400.25, 547.25].iter().map(|d| d * 86_400.0).collect();
    let direct = direct_difference(&p, &times).unwrap();
    for (t, d) in times.iter().zip(&direct) {
        let s = r.samples.iter().min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs())).unwrap();
        assert!((s.t_s - t).abs() < 1.0);
        let rel = (s.dr_m - d.norm()).abs() / d.norm();
        assert!(rel < 1e-6, "t={t}: encke {} direct {} rel {rel:e}", s.dr_m, d.norm());
    }
}

#[test]
fn val_circular_limit_constant_along_track_accel() {
    // e = 0, constant a_t along v̂: the linearised (Clohessy–Wiltshire)
    // solution is along = −1.5 a_t t² + 4 a_t/n² (1 − cos nt),
    // radial = 2 a_t t/n − 2 a_t/n² sin nt.
    let a_t = 1e-11;
    let mut p = params(0.0, TowMagnitude::Fixed(a_t), TowDirection::AlongFull, 6);
    p.tow_s = 3.0 * YEAR_S;
    p.coast_s = 0.0;
    let r = deflect(&p).unwrap();
    let n = (MU_SUN_M3_S2 / p.asteroid.elements.a_m.powi(3)).sqrt();
    for s in r.samples.iter().skip(30).step_by(97) {
        let t = s.t_s;
        let along = -1.5 * a_t * t * t + 4.0 * a_t / (n * n) * (1.0 - (n * t).cos());
        let radial = 2.0 * a_t * t / n - 2.0 * a_t / (n * n) * (n * t).sin();
        assert!((s.along_m - along).abs() < 1e-5 * along.abs(), "t={t} along {} cw {along}", s.along_m);
        assert!((s.radial_m - radial).abs() < 1e-5 * along.abs(), "t={t} radial {} cw {radial}", s.radial_m);
        assert!(s.normal_m.abs() < 1e-9 * along.abs());
        assert!((s.int_at_m_s - a_t * t).abs() < 1e-9 * a_t * t);
    }
    let end = r.samples.last().unwrap();
    let t = p.tow_s;
    // The secular part dominates: along-track → −1.5 a_t T².
    assert!((end.along_m / (-1.5 * a_t * t * t) - 1.0).abs() < 0.02);
}

#[test]
fn val_along_track_is_along_the_velocity_and_differs_from_transverse_by_the_flight_path_angle() {
    // v̂ = cos φ t̂ + sin φ r̂, with the flight-path angle of the reference
    // Kepler orbit tan φ = e sin ν / (1 + e cos ν) (ν from M = M0 + n t,
    // solved here by Newton's method): along = cos φ · transverse + sin φ ·
    // radial. At perihelion and aphelion φ = 0 and the two agree.
    let e = 0.19104;
    let mut p = params(e, TowMagnitude::Fixed(1e-9), TowDirection::Vector, 6);
    p.m0_rad = 0.0;
    let n = (MU_SUN_M3_S2 / p.asteroid.elements.a_m.powi(3)).sqrt();
    let period_s = std::f64::consts::TAU / n;
    p.output_step_s = period_s / 100.0;
    p.tow_s = 1.5 * period_s;
    p.coast_s = 0.0;
    let r = deflect(&p).unwrap();
    let mut differs = 0.0_f64;
    for s in r.samples.iter().skip(5) {
        let m = n * s.t_s;
        let mut big_e = m;
        for _ in 0..50 {
            big_e -= (big_e - e * big_e.sin() - m) / (1.0 - e * big_e.cos());
        }
        let nu = 2.0 * ((1.0 + e).sqrt() * (big_e / 2.0).sin()).atan2((1.0 - e).sqrt() * (big_e / 2.0).cos());
        let phi = (e * nu.sin()).atan2(1.0 + e * nu.cos());
        let along = phi.cos() * s.transverse_m + phi.sin() * s.radial_m;
        assert!((s.along_m - along).abs() <= 1e-9 * s.dr_m, "t={} along {} expected {along}", s.t_s, s.along_m);
        differs = differs.max((s.along_m - s.transverse_m).abs() / s.dr_m);
    }
    // Aphelion (t = P/2) and perihelion (t = P): the same within round-off.
    for k in [50, 100] {
        let s = &r.samples[k];
        assert!((s.t_s / period_s - k as f64 / 100.0).abs() < 1e-12);
        assert!((s.along_m - s.transverse_m).abs() <= 1e-9 * s.dr_m, "k={k}: {} vs {}", s.along_m, s.transverse_m);
    }
    // Elsewhere on this e = 0.19 orbit they differ measurably.
    assert!(differs > 1e-3, "largest relative difference {differs}");
}

#[test]
fn val_station_keeping_impulse_on_a_circular_orbit() {
    let p = params(0.0, TowMagnitude::Zgrav, TowDirection::Vector, 6);
    let r = deflect(&p).unwrap();
    let s = Sail::paper();
    let r0 = 230f64.hypot(167.0);
    let fc0 = p.asteroid.mu_m3_s2() * 167.0 / r0.powi(3);
    let exp = s.mass_kg * (fc0 - s.srp_accel_m_s2(p.asteroid.elements.a_m)).abs() * p.tow_s;
    let got = r.summary.impulse_per_sail_n_s;
    assert!((got - exp).abs() < 1e-9 * exp, "{got} vs {exp}");
    let prop = r.summary.propellant_per_sail_kg.unwrap();
    assert!((prop - exp / (3000.0 * 9.80665)).abs() < 1e-9 * prop);
}

#[test]
fn val_deflection_linear_in_number_of_sails() {
    let d = |n| deflect(&params(0.19104, TowMagnitude::Zgrav, TowDirection::Vector, n)).unwrap().summary;
    let (d6, d12, d1) = (d(6), d(12), d(1));
    assert!((d12.deflection_end_m / d6.deflection_end_m - 2.0).abs() < 1e-5);
    assert!((d6.deflection_end_m / d1.deflection_end_m - 6.0).abs() < 1e-4);
    assert!((d12.int_at_tow_end_m_s / d6.int_at_tow_end_m_s - 2.0).abs() < 1e-6);
}

#[test]
fn no_tow_no_deflection() {
    let mut p = params(0.19104, TowMagnitude::Zgrav, TowDirection::Vector, 6);
    p.tow_s = 0.0;
    let r = deflect(&p).unwrap();
    assert!(r.summary.deflection_end_m < 1e-6, "{}", r.summary.deflection_end_m);
}

#[test]
fn tow_readings_differ_as_documented() {
    let el = Elements { e: 0.0, ..Elements::apophis() };
    let (r, v) = KeplerOrbit::new(el, MU_SUN_M3_S2, 0.0).state_at(0.0);
    let tow = |m, d| Tow { n_sails: 6, sail: Sail::paper(), rho0_m: 230.0, z0_m: 167.0, magnitude: m, direction: d };
    let g = tow(TowMagnitude::Zgrav, TowDirection::Vector).accel(4.7e10, &r, &v);
    let s = tow(TowMagnitude::Zgrav, TowDirection::AlongSin).accel(4.7e10, &r, &v);
    // On a circular orbit the along-track part of e3 is sin γ.
    assert!((g.dot(&v.normalize()) - s.norm()).abs() < 1e-12 * s.norm());
    let srp = tow(TowMagnitude::Srp, TowDirection::AlongFull).accel(4.7e10, &r, &v).norm();
    let exp = 6.0 * Sail::paper().srp_force_n(0.92239 * AU_M) / 4.7e10;
    assert!((srp - exp).abs() < 1e-12 * exp);
    let gm = tow(TowMagnitude::Gravmag, TowDirection::AlongFull).accel(4.7e10, &r, &v).norm();
    assert!((gm * 167.0 / 230f64.hypot(167.0) - g.norm()).abs() < 1e-12 * g.norm());
}

#[test]
fn sweep_covers_the_orbit_in_order() {
    let mut p = params(0.19104, TowMagnitude::Zgrav, TowDirection::Vector, 6);
    p.tow_s = 0.3 * YEAR_S;
    p.coast_s = 0.1 * YEAR_S;
    let s = sweep_m0(&p, 90.0, 2).unwrap();
    let m: Vec<f64> = s.iter().map(|x| x.m0_deg.round()).collect();
    assert_eq!(m, vec![0.0, 90.0, 180.0, 270.0]);
    let single = deflect(&DeflectParams { m0_rad: 90f64.to_radians(), output_step_s: 864_000.0, ..p }).unwrap();
    assert_eq!(single.summary.deflection_end_m.to_bits(), s[1].deflection_end_m.to_bits());
}

#[test]
fn reference_memo_gives_the_bits_of_a_fresh_solve() {
    let p = params(0.19104, TowMagnitude::Zgrav, TowDirection::Vector, 6);
    let orbit = KeplerOrbit::new(p.asteroid.elements, MU_SUN_M3_S2, p.m0_rad);
    let mut memo = RefOrbit::new(orbit);
    let h = 86_400.0;
    // The instants of GBS substeps, many repeated, more than the slots.
    for n in [2usize, 4, 6, 8, 10, 12, 14, 16, 2, 4] {
        for m in 0..=n {
            let t = 3.0e6 + m as f64 * (h / n as f64);
            let got = memo.at(t);
            let (r, v) = orbit.state_at(t);
            assert_eq!((got.t_s, got.r_m, got.v_m_s), (t, r, v));
        }
    }
    assert!(memo.at(f64::NAN).r_m.x.is_nan());
}

#[test]
fn val_station_keeping_integral_closed_form_matches_quadrature() {
    // Apophis, 5 years: a_s(R) crosses f_c0 twice an orbit (kinks in the
    // integrand). Composite Simpson on a fine grid, accurate to ~1e-11.
    let p = crate::analysis::paper::paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 40.0);
    let orbit = KeplerOrbit::new(p.asteroid.elements, MU_SUN_M3_S2, p.m0_rad);
    let sail = p.tow.sail;
    let r0 = p.tow.rho0_m.hypot(p.tow.z0_m);
    let fc0 = p.asteroid.mu_m3_s2() * p.tow.z0_m / r0.powi(3);
    let c = sail.gamma_rad.cos();
    let got = station_keeping_integral(&orbit, fc0, sail.beta() * MU_SUN_M3_S2 * c * c, p.tow_s);
    let f = |t: f64| (fc0 - sail.srp_accel_m_s2(orbit.state_at(t).0.norm())).abs();
    let n = 400_000usize;
    let h = p.tow_s / n as f64;
    let mut sum = f(0.0) + f(p.tow_s);
    let mut sign_changes = 0;
    for i in 1..n {
        let t = i as f64 * h;
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(t);
        let s = |t: f64| (fc0 - sail.srp_accel_m_s2(orbit.state_at(t).0.norm())).signum();
        if i % 1000 == 0 && s(t) != s(t - 1000.0 * h) {
            sign_changes += 1;
        }
    }
    let quad = sum * h / 3.0;
    assert!(sign_changes >= 8, "{sign_changes} kinks");
    assert!((got - quad).abs() < 1e-10 * quad, "closed form {got:e} quadrature {quad:e}");
}
