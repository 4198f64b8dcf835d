use super::*;
use crate::model::constants::{AU_M, P0_N_M2};

fn orbit(rho0: f64, z0: f64) -> DisplacedOrbit {
    DisplacedOrbit { rho0_m: rho0, z0_m: z0, mu_a_m3_s2: Asteroid::apophis().mu_m3_s2() }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn val_eq11_eq12_equilibrium() {
    // ω3 and f_c0 make (ρ0, 0, z0) at rest an equilibrium of eqs 17/18.
    for (rho, z) in [(206.0, 146.0), (230.0, 167.0), (197.0, 200.0), (500.0, 20.0)] {
        let o = orbit(rho, z);
        let w = o.omega3_rad_s();
        let r0 = (rho * rho + z * z).sqrt();
        assert!(rel(w * w * r0.powi(3), o.mu_a_m3_s2) < 1e-12);
        assert!(rel(o.fc0_m_s2(), w * w * z) < 1e-12);
        assert!(rel(o.period_s() * w, std::f64::consts::TAU) < 1e-12);
        let a = simplified_accel(w, o.mu_a_m3_s2, o.fc0_m_s2(), &Vector3::new(rho, 0.0, z), &Vector3::zeros());
        assert!(a.norm() < 1e-9 * o.fc0_m_s2(), "{a:?}");
    }
}

#[test]
fn val_beta_and_srp_force() {
    let s = Sail { gamma_rad: 0.0, ..Sail::paper() };
    // At γ = 0 and 1 AU, β μs / AU² = 2 P0 A / m.
    assert!(rel(s.srp_accel_m_s2(AU_M), 2.0 * P0_N_M2 * 1e4 / 2500.0) < 1e-12);
    assert!(rel(s.srp_force_n(AU_M), 2.0 * P0_N_M2 * 1e4) < 1e-12);
    let s35 = Sail::paper();
    let c = 35f64.to_radians().cos();
    assert!(rel(s35.srp_force_n(2.0 * AU_M), 2.0 * P0_N_M2 * 1e4 * c * c / 4.0) < 1e-12);
    assert!(rel(s35.srp_accel_m_s2(AU_M) * s35.mass_kg, s35.srp_force_n(AU_M)) < 1e-12);
}

#[test]
fn val_gamma_opt_maximises_along_track_thrust() {
    let g = gamma_opt_rad();
    assert!(rel(g.to_degrees(), 35.264_389_682_754_654) < 1e-12);
    let fd = |x: f64| x.cos().powi(2) * x.sin();
    let h = 1e-5;
    // First derivative vanishes, second is negative.
    assert!(((fd(g + h) - fd(g - h)) / (2.0 * h)).abs() < 1e-9);
    assert!(fd(g + 1e-3) < fd(g) && fd(g - 1e-3) < fd(g));
}

#[test]
fn val_eq19_roots() {
    for (rho, z) in [(206.0, 146.0), (600.0, 100.0), (197.0, 200.0)] {
        let o = orbit(rho, z);
        let w = o.omega3_rad_s();
        for l in eig_uncontrolled(w, o.cos_theta()) {
            let p = eq19_poly(l, w, o.cos_theta());
            assert!(p.norm() < 1e-12 * w.powi(6), "λ={l} p={p}");
        }
    }
}

#[test]
fn val_eq20_is_the_stability_boundary() {
    let z = 146.0;
    let rmin = rho0_min_natural_m(z);
    let o = orbit(rmin, z);
    assert!(rel(o.cos_theta(), 1.0 / 3.0) < 1e-12);
    // Just outside: all roots imaginary; just inside: one real pair.
    let stable = |rho: f64| {
        let o = orbit(rho, z);
        eig_uncontrolled(o.omega3_rad_s(), o.cos_theta()).iter().all(|l| l.re.abs() < 1e-15)
    };
    assert!(stable(rmin * 1.001) && orbit(rmin * 1.001, z).stable_natural());
    assert!(!stable(rmin * 0.999) && !orbit(rmin * 0.999, z).stable_natural());
}

/// Repeated eigenvalues (the double zero of the drift along the orbit, the
/// double −λz of the critically damped altitude) are Jordan blocks: a
/// Jacobian known to δ gives them only to √δ, so they get a looser bound.
fn assert_eigs_match(closed: &[Complex<f64>; 6], numeric: &[Complex<f64>; 6], w: f64) {
    let mut used = [false; 6];
    for c in closed {
        let repeated = closed.iter().filter(|d| (*d - c).norm() < 1e-12 * w).count() > 1;
        let tol = if repeated { 1e-5 * w } else { 1e-8 * c.norm().max(w) };
        let (k, d) = numeric
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, n)| (k, (c - n).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        used[k] = true;
        assert!(d < tol, "closed {c} numeric {} distance {d:e} tol {tol:e}", numeric[k]);
    }
}

#[test]
fn val_numeric_jacobian_uncontrolled_equals_eq19() {
    for (rho, z) in [(206.0, 146.0), (600.0, 100.0), (230.0, 167.0)] {
        let o = orbit(rho, z);
        let w = o.omega3_rad_s();
        let num = eigenvalues(&jacobian_simplified(&o, None), &o);
        assert_eigs_match(&eig_uncontrolled(w, o.cos_theta()), &num, w);
    }
}

#[test]
fn val_numeric_jacobian_controlled_equals_closed_form() {
    for (rho, z, lz) in [(206.0, 146.0, 2e-4), (206.0, 146.0, f64::NAN), (600.0, 100.0, 1e-3)] {
        let o = orbit(rho, z);
        let w = o.omega3_rad_s();
        let lz = if lz.is_nan() { w } else { lz };
        let num = eigenvalues(&jacobian_simplified(&o, Some(lz)), &o);
        assert_eigs_match(&eig_controlled(w, o.sin_theta(), lz), &num, w);
    }
}

#[test]
fn design_report_keys_are_consistent() {
    let r = design_report(&Asteroid::apophis(), &Sail::paper(), 6, 206.0, 146.0, Some(2e-4));
    assert_eq!(r.eig_numeric_controlled.len(), 6);
    assert!(r.eig_max_mismatch_over_omega3 < 1e-5);
    assert!(!r.stable_natural);
    assert!(rel(r.tow_accel_m_s2, 6.0 * 6.674e-11 * 2500.0 * 146.0 / r.r0_m.powi(3)) < 1e-12);
}
