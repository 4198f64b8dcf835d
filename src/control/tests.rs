use super::tight::{FieldGains, consistent_b, ring_radius_for_b, ring_stability};
use super::*;
use crate::design::DisplacedOrbit;
use crate::design::ring_points as ring;
use crate::model::{Asteroid, Dynamics, Geometry, ModelKind, Sail};
use crate::scenario::AvoidRule;
use crate::sim::Plant;

fn model_and_dynamics(rho0: f64, z0: f64) -> (ControlModel, Dynamics) {
    let ast = Asteroid::apophis();
    let sail = Sail::paper();
    let mu = ast.mu_m3_s2();
    let w3 = DisplacedOrbit { rho0_m: rho0, z0_m: z0, mu_a_m3_s2: mu }.omega3_rad_s();
    let orbit = KeplerOrbit::new(ast.elements, MU_SUN_M3_S2, 0.4);
    let m = ControlModel::new(mu, w3, sail.beta(), sail.gamma_rad, orbit);
    let d = Dynamics {
        kind: ModelKind::Simplified,
        geometry: Geometry::new(orbit, sail.gamma_rad, w3),
        mu_a_m3_s2: mu,
        beta: sail.beta(),
    };
    (m, d)
}

fn loose(m: ControlModel, z0: f64, lambda_z: f64) -> Loose {
    Loose { model: m, z0_m: z0, lambda_z, w: 1e-5, l_m: 100.0, rule: AvoidRule::Index }
}

#[test]
fn val_loose_altitude_response_is_critically_damped() {
    // z − z0 = δz (1 + λz t) e^{−λz t} for ż(0) = 0 (eq 29 in closed loop).
    let (m, d) = model_and_dynamics(206.0, 146.0);
    let lz = 2e-4;
    let c = loose(m, 146.0, lz);
    let dz = 5.0;
    let mut p = Plant::new(d, &[SailState::new([206.0, 0.0, 146.0 + dz], [0.0; 3])], 1.0);
    let mut worst = 0.0_f64;
    for _ in 0..20_000 {
        p.step_continuous(&c);
        let t = p.t_s();
        let exact = dz * (1.0 + lz * t) * (-lz * t).exp();
        worst = worst.max((p.states()[0].r_m.z - 146.0 - exact).abs());
    }
    assert!(worst < 1e-9 * dz, "altitude off the closed form by {worst:e} m");
}

/// `controller.model = "full"`: the loose law cancels eq 10's natural z
/// acceleration, so under the full plant the altitude keeps eq 29's
/// closed-loop response, z − z0 = δz (1 + λz t) e^{−λz t}, while the
/// simplified law leaves the full plant's extra z terms (tidal, SRP
/// direction, frame) uncancelled.
#[test]
fn val_loose_full_model_keeps_the_closed_form_under_the_full_plant() {
    let (m, d) = model_and_dynamics(206.0, 146.0);
    let full_plant = Dynamics { kind: ModelKind::Full, ..d };
    let lz = 2e-4;
    let dz = 5.0;
    let worst = |c: &Loose| {
        let mut p = Plant::new(full_plant, &[SailState::new([206.0, 0.0, 146.0 + dz], [0.0; 3])], 1.0);
        let mut worst = 0.0_f64;
        for _ in 0..20_000 {
            p.step_continuous(c);
            let t = p.t_s();
            let exact = dz * (1.0 + lz * t) * (-lz * t).exp();
            worst = worst.max((p.states()[0].r_m.z - 146.0 - exact).abs());
        }
        worst
    };
    let full = worst(&loose(m.with_kind(ModelKind::Full), 146.0, lz));
    assert_eq!(m.with_kind(ModelKind::Full).kind(), ModelKind::Full);
    assert!(full < 1e-9 * dz, "full law under the full plant: altitude off the closed form by {full:e} m");
    let simplified = worst(&loose(m, 146.0, lz));
    assert!(
        simplified > 1e3 * full,
        "the simplified law under the full plant should leave a mismatch: {simplified:e} m"
    );
}

/// The full model's f_g is the plant's eq 10 natural acceleration, bit for
/// bit, when the controller's beliefs equal the plant's.
#[test]
fn full_control_model_cancels_the_plants_natural_acceleration_exactly() {
    let (m, d) = model_and_dynamics(206.0, 146.0);
    let plant = Dynamics { kind: ModelKind::Full, ..d };
    let m = m.with_kind(ModelKind::Full);
    for (t, r, v) in [
        (0.0, [206.0, 0.0, 146.0], [0.0; 3]),
        (1234.5, [-150.0, 80.0, 160.0], [0.01, -0.02, 0.003]),
        (8.64e4, [10.0, -200.0, 120.0], [-0.1, 0.05, 0.0]),
    ] {
        let (r, v) = (Vector3::from(r), Vector3::from(v));
        let ctx = m.context(t);
        let env = plant.env(t);
        assert_eq!(ctx.a_s_m_s2.to_bits(), env.a_s_m_s2.to_bits());
        let a = m.natural_accel(&ctx, &r, &v);
        let b = plant.natural_accel(&env, &r, &v);
        assert_eq!([a.x, a.y, a.z].map(f64::to_bits), [b.x, b.y, b.z].map(f64::to_bits), "t = {t}");
    }
}

/// The tight example (§6.3) under the full plant with
/// `controller.model = "full"` follows the simplified plant's closed loop
/// to round-off: with continuous control both reduce to r̈ = r̈d +
/// f_ε sat(σ/φ) (eq 51). The simplified law under the full plant is the
/// model mismatch: millimetres while the formation gathers.
#[test]
fn tight_full_model_under_the_full_plant_equals_the_simplified_closed_loop() {
    let run = |dynamics: &str, controller: &str| {
        let sets = [
            format!("dynamics.model={dynamics}"),
            format!("controller.model={controller}"),
            "controller.control=continuous".to_string(),
            "run.duration_s=1000".to_string(),
        ];
        let toml = include_str!("../../config/tight.toml");
        crate::analysis::paper::run_scenario(toml, "tight", &sets).unwrap().states
    };
    let reference = run("simplified", "simplified");
    let dist = |o: &[SailState]| reference.iter().zip(o).map(|(a, b)| (a.r_m - b.r_m).norm()).fold(0.0, f64::max);
    let matched = dist(&run("full", "full"));
    let mismatched = dist(&run("full", "simplified"));
    // Measured 2026-12-16 over 5000 s: at most 6.6e-13 m (matched) and
    // 6.8e-3 m (mismatched, largest near t = 960 s); compared here at
    // t = 1000 s.
    assert!(matched < 1e-9, "full plant, full law: {matched:e} m from the simplified closed loop");
    assert!(mismatched > 1e-3, "full plant, simplified law: only {mismatched:e} m from the simplified closed loop");
}

#[test]
fn val_loose_in_plane_frequency() {
    // With z held, the in-plane oscillation has frequency √(4 − 3 sin²ϑ) ω3.
    let (rho0, z0) = (206.0, 146.0);
    let (m, d) = model_and_dynamics(rho0, z0);
    let w3 = m.omega3_rad_s;
    let c = loose(m, z0, 2e-4);
    let dx = 0.01;
    // Drift-free start: ẏ = −2ω3 δx.
    let mut p = Plant::new(d, &[SailState::new([rho0 + dx, 0.0, z0], [0.0, -2.0 * w3 * dx, 0.0])], 1.0);
    let mut crossings = Vec::new();
    let mut prev = dx;
    for _ in 0..60_000 {
        p.step_continuous(&c);
        let x = p.states()[0].r_m.xy().norm() - rho0;
        if prev > 0.0 && x <= 0.0 {
            let t = p.t_s();
            crossings.push(t - x / (x - prev)); // linear interpolation
        }
        prev = x;
    }
    assert!(crossings.len() >= 5);
    let period = (crossings.last().unwrap() - crossings[0]) / (crossings.len() - 1) as f64;
    let s = rho0 / rho0.hypot(z0);
    let omega = (4.0 - 3.0 * s * s).sqrt() * w3;
    let rel = (std::f64::consts::TAU / period - omega).abs() / omega;
    assert!(rel < 1e-5, "frequency off by {rel:e}");
}

#[test]
fn val_avoidance_pair_gets_exactly_w_times_l_minus_d() {
    let (m, _) = model_and_dynamics(206.0, 146.0);
    let mut c = loose(m, 146.0, 2e-4);
    let s = [SailState::new([200.0, 0.0, 150.0], [0.0; 3]), SailState::new([200.0, 63.0, 140.0], [0.0; 3])];
    let d = 63.0_f64.hypot(10.0);
    assert_eq!(c.avoidance_m_s2(1, &s), 1e-5 * (100.0 - d));
    assert_eq!(c.avoidance_m_s2(0, &s), 0.0);
    c.rule = AvoidRule::Upper;
    assert_eq!(c.avoidance_m_s2(0, &s), 1e-5 * (100.0 - d));
    assert_eq!(c.avoidance_m_s2(1, &s), 0.0);
    // The full law adds it on top of eq 29, along z only.
    let ctx = c.context(0.0);
    let with = c.control(&ctx, 0, &s);
    let alone = c.control(&ctx, 0, &s[..1]);
    assert_eq!(with.x, 0.0);
    assert!((with.z - alone.z - 1e-5 * (100.0 - d)).abs() < 1e-18);
    // Outside L nothing is added.
    let far = [s[0], SailState::new([200.0, 150.0, 150.0], [0.0; 3])];
    assert_eq!(c.avoidance_m_s2(0, &far) + c.avoidance_m_s2(1, &far), 0.0);
}

fn paper_gains() -> FieldGains {
    FieldGains { c: 0.01, d: 0.03, b: 0.0171, k_a: 4e5, k_d: 3e4, p: 2.0 }
}

fn scattered(n: usize) -> (Vec<nalgebra::Vector3<f64>>, Vec<nalgebra::Vector3<f64>>) {
    let mut rng = crate::rng::Rng::new(9);
    let r = ring(n, 206.0, 146.0).iter().map(|x| x + nalgebra::Vector3::from(rng.in_ball(40.0))).collect();
    let v = (0..n).map(|_| nalgebra::Vector3::from(rng.in_ball(0.2))).collect();
    (r, v)
}

#[test]
fn val_field_rate_matches_finite_differences() {
    for p in [2.0, 1.0, 3.0] {
        let g = FieldGains { p, ..paper_gains() };
        let xi = ring(6, 206.0, 146.0);
        let (r, v) = scattered(6);
        for i in 0..6 {
            let h = 1e-3;
            let rp: Vec<_> = r.iter().zip(&v).map(|(a, b)| a + h * b).collect();
            let rm: Vec<_> = r.iter().zip(&v).map(|(a, b)| a - h * b).collect();
            let num = (g.field(&xi, i, &rp) - g.field(&xi, i, &rm)) / (2.0 * h);
            let ana = g.field_rate(&xi, i, &r, &v);
            assert!((num - ana).norm() < 1e-7 * ana.norm().max(1e-9), "p={p} i={i}: {num:?} vs {ana:?}");
        }
    }
}

#[test]
fn val_consistent_b_makes_the_targets_an_equilibrium() {
    let g = paper_gains();
    let b = consistent_b(6, 206.0, 146.0, &g);
    let gb = FieldGains { b, ..g };
    let xi = ring(6, 206.0, 146.0);
    for i in 0..6 {
        assert!(gb.field(&xi, i, &xi).norm() < 1e-12, "{:?}", gb.field(&xi, i, &xi));
    }
    // Stable, and the ring for this b is the target ring itself.
    assert!(ring_stability(6, 206.0, 146.0, 206.0, &gb).unwrap() < 0.0);
    let rho = ring_radius_for_b(6, 206.0, 146.0, &gb).unwrap();
    assert!((rho - 206.0).abs() < 1e-6, "{rho}");
}

#[test]
fn val_tight_steady_control_is_along_z_and_equals_fc0_minus_as() {
    let (m, _) = model_and_dynamics(206.0, 146.0);
    let g0 = paper_gains();
    let gains = FieldGains { b: consistent_b(6, 206.0, 146.0, &g0), ..g0 };
    let xi = ring(6, 206.0, 146.0);
    let c = Tight { model: m, targets: xi.clone(), gains, f_eps: 1e-3, phi: 1e-3 };
    let states: Vec<SailState> = xi.iter().map(|x| SailState { r_m: *x, v_m_s: nalgebra::Vector3::zeros() }).collect();
    let fc0 = DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: m.mu_a_m3_s2 }.fc0_m_s2();
    for t in [0.0, 1e6, 1e7] {
        let ctx = c.context(t);
        for i in 0..6 {
            let f = c.control(&ctx, i, &states);
            let exp = fc0 - ctx.a_s_m_s2;
            assert!(f.xy().norm() < 1e-9 * exp.abs(), "in-plane {:?}", f);
            assert!((f.z - exp).abs() < 1e-9 * exp.abs(), "{} vs {exp}", f.z);
        }
    }
}

#[test]
fn val_sliding_variable_decays_at_rate_f_eps_outside_the_layer() {
    // Plant = controller's model (simplified), continuous control: outside
    // the boundary layer σ̇ = −f_ε sign(σ) for each component.
    let (m, d) = model_and_dynamics(206.0, 146.0);
    let g = paper_gains();
    let xi = ring(6, 206.0, 146.0);
    let c = Tight { model: m, targets: xi, gains: g, f_eps: 1e-3, phi: 1e-3 };
    let (r, v) = scattered(6);
    let init: Vec<SailState> = r.iter().zip(&v).map(|(a, b)| SailState { r_m: *a, v_m_s: *b }).collect();
    let mut p = Plant::new(d, &init, 0.05);
    let s0: Vec<_> = (0..6).map(|i| c.sigma(i, p.states())).collect();
    p.step_continuous(&c);
    let dt = p.t_s();
    let mut checked = 0;
    for i in 0..6 {
        let s1 = c.sigma(i, p.states());
        for k in 0..3 {
            if s0[i][k].abs() > 0.01 {
                let rate = (s1[k] - s0[i][k]) / dt;
                let exp = -1e-3 * s0[i][k].signum();
                assert!((rate - exp).abs() < 1e-6, "sail {i} axis {k}: rate {rate:e} expected {exp:e}");
                checked += 1;
            }
        }
    }
    assert!(checked >= 6, "only {checked} components outside the layer");
}
