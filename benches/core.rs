//! Criterion benchmarks of the pure core: one RK4 step of N sails (full
//! and simplified dynamics) and one 8-year deflection. Measured, never
//! asserted.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sailtow::analysis::deflection::{TowDirection, TowMagnitude, deflect};
use sailtow::analysis::paper::paper_deflect_params;
use sailtow::analysis::tow::ring_points;
use sailtow::design::DisplacedOrbit;
use sailtow::model::constants::MU_SUN_M3_S2;
use sailtow::model::{Asteroid, Dynamics, Geometry, KeplerOrbit, ModelKind, Rk4, Sail, SailState};
use std::hint::black_box;

fn dynamics(kind: ModelKind) -> Dynamics {
    let ast = Asteroid::apophis();
    let sail = Sail::paper();
    let o = DisplacedOrbit { rho0_m: 206.0, z0_m: 146.0, mu_a_m3_s2: ast.mu_m3_s2() };
    Dynamics {
        kind,
        geometry: Geometry {
            orbit: KeplerOrbit::new(ast.elements, MU_SUN_M3_S2, 0.0),
            gamma_rad: sail.gamma_rad,
            omega3_rad_s: o.omega3_rad_s(),
        },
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

fn deflection(c: &mut Criterion) {
    let p = paper_deflect_params(TowMagnitude::Zgrav, TowDirection::Vector, 0.0);
    let daily = sailtow::analysis::deflection::DeflectParams { output_step_s: 86_400.0, ..p };
    c.bench_function("deflection_8y_daily_output", |b| b.iter(|| black_box(deflect(black_box(&daily)).unwrap())));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = rk4_step, deflection
}
criterion_main!(benches);
