//! Criterion benchmarks of the pure core: one RK4 step of N sails (full
//! and simplified dynamics) and one 8-year deflection. Measured, never
//! asserted.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sailtow::analysis::deflection::{TowDirection, TowMagnitude, deflect};
use sailtow::analysis::paper::paper_deflect_params;
use sailtow::design::DisplacedOrbit;
use sailtow::design::ring_points;
use sailtow::model::constants::MU_SUN_M3_S2;
use sailtow::model::{Asteroid, Dynamics, Geometry, KeplerOrbit, ModelKind, Rk4, Sail, SailState};
use std::hint::black_box;

fn dynamics(kind: ModelKind) -> Dynamics {
    let ast = Asteroid::apophis();
    let sail = Sail::paper();
    let o = DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: ast.mu_m3_s2() };
    Dynamics {
        kind,
        geometry: Geometry::new(KeplerOrbit::new(ast.elements, MU_SUN_M3_S2, 0.0), sail.gamma_rad, o.omega3_rad_s()),
        mu_a_m3_s2: ast.mu_m3_s2(),
        beta: sail.beta(),
    }
}

fn rk4_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("rk4_step");
    for kind in [ModelKind::Full, ModelKind::Simplified] {
        let d = dynamics(kind);
        for n in [1usize, 6, 24] {
            let mut x: Vec<SailState> =
                ring_points(n, 206.0, 146.0).iter().map(|p| SailState { r_m: *p, v_m_s: Vector3::zeros() }).collect();
            let ctrl = vec![Vector3::zeros(); n];
            let mut rk = Rk4::new(n);
            let mut t = 0.0;
            g.bench_function(BenchmarkId::new(format!("{kind:?}"), n), |b| {
                b.iter(|| {
                    rk.step(t, 1.0, &mut x, |tt, s, o| d.derivs(tt, s, &ctrl, o));
                    t += 1.0;
                    black_box(&x);
                });
            });
        }
    }
    g.finish();
}

fn controllers(c: &mut Criterion) {
    use sailtow::control::Controller;
    use sailtow::scenario::{DEFAULT_SCENARIO_TOML, parse, parse_with_overrides};
    use sailtow::sim::Setup;
    let loose = Setup::from_scenario(&parse(DEFAULT_SCENARIO_TOML, "loose").unwrap());
    let tight_text = include_str!("../config/tight.toml");
    let tight = Setup::from_scenario(&parse(tight_text, "tight").unwrap());
    let mut g = c.benchmark_group("control_all_6_sails");
    for (name, s) in [("loose", &loose), ("tight", &tight)] {
        let mut out = vec![Vector3::zeros(); s.initial.len()];
        g.bench_function(name, |b| {
            b.iter(|| {
                s.controller.control_all(black_box(1234.0), black_box(&s.initial), &mut out);
                black_box(&out);
            });
        });
    }
    g.finish();
    if let sailtow::control::FormationController::Tight(t) = &tight.controller {
        let r: Vec<_> = tight.initial.iter().map(|s| s.r_m).collect();
        let v: Vec<_> = tight.initial.iter().map(|s| s.v_m_s + Vector3::new(0.01, 0.0, 0.0)).collect();
        c.bench_function("tight_field_jacobian_vector_product", |b| {
            b.iter(|| black_box(t.gains.field_rate(&t.targets, black_box(2), &r, &v)));
        });
    }
    // The 2-day loose example in one process (what `sailtow sim` runs).
    let two_days = Setup::from_scenario(&parse_with_overrides(DEFAULT_SCENARIO_TOML, "loose", &[]).unwrap());
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    g.bench_function("loose_2_days_6_sails_full", |b| {
        b.iter(|| black_box(sailtow::sim::run(&two_days, &mut sailtow::sim::Quiet)));
    });
    g.finish();
}

fn deflection(c: &mut Criterion) {
    let p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 0.0);
    let daily = sailtow::analysis::deflection::DeflectParams { output_step_s: 86_400.0, ..p };
    c.bench_function("deflection_8y_daily_output", |b| b.iter(|| black_box(deflect(black_box(&daily)).unwrap())));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = rk4_step, controllers, deflection
}
criterion_main!(benches);
