//! Each injector against its distribution for a fixed seed (mean and
//! variance within a few standard errors), and the same seed giving the
//! same sequence.

use super::*;
use crate::scenario::parse_with_overrides;

fn scen(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    parse_with_overrides(crate::scenario::DEFAULT_SCENARIO_TOML, "t", &sets).expect("valid scenario")
}

fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (m, x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0))
}

/// |mean − μ| within 5 standard errors, and the variance within 5% of σ².
fn assert_normal(x: &[f64], mu: f64, sigma: f64, what: &str) {
    let (m, v) = mean_var(x);
    let se = sigma / (x.len() as f64).sqrt();
    assert!((m - mu).abs() < 5.0 * se, "{what}: mean {m}, expected {mu} ± {}", 5.0 * se);
    assert!((v / (sigma * sigma) - 1.0).abs() < 0.05, "{what}: variance {v}, expected {}", sigma * sigma);
}

fn truth(n: usize) -> Vec<SailState> {
    (0..n).map(|i| SailState::new([100.0 + i as f64, -50.0, 146.0], [0.01, 0.02, -0.03])).collect()
}

#[test]
fn sensor_noise_has_its_bias_and_sigma_per_sail() {
    let s = scen(&[
        "noise.position_sigma_m=0.5",
        "noise.velocity_sigma_m_s=0.002",
        "noise.position_bias_m=[1.0, 0.0, -2.0]",
        "noise.position_sigma_per_sail_m=[0.5, 0.5, 0.5, 0.5, 0.5, 3.0]",
    ]);
    let inj = Injector::new(&s);
    assert!(inj.has_noise());
    let tr = truth(6);
    let mut out = tr.clone();
    let (mut x0, mut z5, mut vy2) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..20_000 {
        inj.sense(k, &tr, &mut out);
        x0.push(out[0].r_m.x - tr[0].r_m.x);
        z5.push(out[5].r_m.z - tr[5].r_m.z);
        vy2.push(out[2].v_m_s.y - tr[2].v_m_s.y);
    }
    assert_normal(&x0, 1.0, 0.5, "sail 0 x");
    assert_normal(&z5, -2.0, 3.0, "sail 5 z (per-sail σ)");
    assert_normal(&vy2, 0.0, 0.002, "sail 2 vy");
    // Independent components: the correlation of x0 with vy2 is ~0.
    let (mx, vx) = mean_var(&x0);
    let (my, vy) = mean_var(&vy2);
    let cov = x0.iter().zip(&vy2).map(|(a, b)| (a - mx) * (b - my)).sum::<f64>() / (x0.len() as f64 - 1.0);
    assert!((cov / (vx * vy).sqrt()).abs() < 0.03);
}

#[test]
fn quantization_rounds_to_the_step() {
    let s = scen(&["noise.position_quantum_m=0.25", "noise.velocity_quantum_m_s=0.01"]);
    let inj = Injector::new(&s);
    let tr = vec![SailState::new([1.13, -0.37, 146.124], [0.014, 0.0, -0.026]); 6];
    let mut out = tr.clone();
    inj.sense(7, &tr, &mut out);
    assert_eq!(out[0].r_m, Vector3::new(1.25, -0.25, 146.0));
    assert!((out[0].v_m_s - Vector3::new(0.01, 0.0, -0.03)).norm() < 1e-15);
}

#[test]
fn no_noise_is_the_truth_bit_for_bit() {
    let inj = Injector::new(&scen(&[]));
    assert!(!inj.has_noise());
    let tr = truth(6);
    let mut out = truth(6);
    inj.sense(3, &tr, &mut out);
    assert_eq!(out, tr);
}

#[test]
fn dropout_and_dropped_replies_occur_at_their_rates() {
    let s = scen(&["noise.dropout=0.1", "faults.drop_probability=0.05", "faults.drop_sails=[2]"]);
    let inj = Injector::new(&s);
    let n = 50_000u64;
    let mut dropouts = [0u64; 6];
    let mut drops = [0u64; 6];
    for k in 0..n {
        for (i, (d, r)) in dropouts.iter_mut().zip(drops.iter_mut()).enumerate() {
            match inj.sail_fault(k, i) {
                SailFault::Dropout => *d += 1,
                SailFault::DropReply => *r += 1,
                _ => {}
            }
        }
    }
    // Binomial: σ = √(n p (1 − p)); dropout takes precedence over a drop.
    let check = |count: u64, p: f64, what: &str| {
        let sd = (n as f64 * p * (1.0 - p)).sqrt();
        assert!((count as f64 - n as f64 * p).abs() < 5.0 * sd, "{what}: {count} of {n}, p = {p}");
    };
    for (i, d) in dropouts.iter().enumerate() {
        check(*d, 0.1, &format!("dropout sail {i}"));
    }
    check(drops[2], 0.9 * 0.05, "drop sail 2");
    assert_eq!(drops.iter().sum::<u64>(), drops[2], "only sail 2 drops replies");
}

#[test]
fn delays_follow_their_distributions() {
    let n = 20_000u64;
    let fixed = Injector::new(&scen(&["faults.delay=\"fixed\"", "faults.delay_us=250", "faults.delay_sails=[1]"]));
    assert_eq!(fixed.sail_fault(5, 1), SailFault::Answer { delay_ns: 250_000 });
    assert_eq!(fixed.sail_fault(5, 0), SailFault::Answer { delay_ns: 0 });
    let uni = Injector::new(&scen(&["faults.delay=\"uniform\"", "faults.delay_us=100", "faults.delay_max_us=300"]));
    let lgn =
        Injector::new(&scen(&["faults.delay=\"lognormal\"", "faults.delay_us=200", "faults.delay_log_sigma=0.5"]));
    let us = |inj: &Injector, k: u64| match inj.sail_fault(k, 3) {
        SailFault::Answer { delay_ns } => delay_ns as f64 / 1e3,
        f => panic!("{f:?}"),
    };
    let u: Vec<f64> = (0..n).map(|k| us(&uni, k)).collect();
    assert!(u.iter().all(|x| (100.0..=300.0).contains(x)));
    let (m, v) = mean_var(&u);
    assert!((m - 200.0).abs() < 5.0 * (200.0 * 200.0 / 12.0 / n as f64).sqrt(), "uniform mean {m}");
    assert!((v / (200.0 * 200.0 / 12.0) - 1.0).abs() < 0.05, "uniform variance {v}");
    let l: Vec<f64> = (0..n).map(|k| (us(&lgn, k) / 200.0).ln()).collect();
    assert_normal(&l, 0.0, 0.5, "ln(lognormal delay / median)");
}

#[test]
fn freeze_and_crash_hit_exactly_their_ticks() {
    let inj = Injector::new(&scen(&[
        "faults.freeze_sails=[1, 4]",
        "faults.freeze_at_tick=10",
        "faults.freeze_ticks=5",
        "faults.crash_sails=[0]",
        "faults.crash_at_tick=12",
    ]));
    let frozen: Vec<(u64, usize)> = (0..30)
        .flat_map(|k| (0..6).map(move |i| (k, i)))
        .filter(|&(k, i)| inj.sail_fault(k, i) == SailFault::Freeze)
        .collect();
    let expect: Vec<(u64, usize)> = (10..15).flat_map(|k| [(k, 1), (k, 4)]).collect();
    assert_eq!(frozen, expect);
    let crashed: Vec<(u64, usize)> = (0..30)
        .flat_map(|k| (0..6).map(move |i| (k, i)))
        .filter(|&(k, i)| inj.sail_fault(k, i) == SailFault::Crash)
        .collect();
    assert_eq!(crashed, [(12, 0)]);
}

#[test]
fn actuator_errors_and_saturation() {
    let inj = Injector::new(&scen(&["actuator.scale_sigma=0.1", "actuator.additive_sigma_m_s2=1e-6"]));
    let u = Vector3::new(2e-5, 0.0, -1e-5);
    let (mut ex, mut ay) = (Vec::new(), Vec::new());
    for k in 0..20_000 {
        let (a, sat) = inj.actuate(k, 2, u);
        assert!(!sat);
        ex.push(a.x);
        ay.push(a.y);
    }
    // x: u·(1+ε) + a → σ² = (0.1·2e-5)² + (1e-6)²; y: only the additive part.
    assert_normal(&ex, 2e-5, (4e-12_f64 + 1e-12).sqrt(), "thrust x");
    assert_normal(&ay, 0.0, 1e-6, "thrust y");
    let sat = Injector::new(&scen(&["actuator.max_accel_m_s2=1e-5"]));
    let (a, s) = sat.actuate(0, 0, Vector3::new(3e-5, 0.0, 4e-5));
    assert!(s && (a.norm() - 1e-5).abs() < 1e-20 && (a.x / a.z - 0.75).abs() < 1e-12);
    assert_eq!(sat.actuate(0, 0, u * 0.1), (u * 0.1, false));
}

#[test]
fn perturbations_respect_their_bound() {
    let mut c = Injector::new(&scen(&[
        "perturbation.kind=\"constant\"",
        "perturbation.f_pm_m_s2=1e-7",
        "perturbation.direction=[3, 0, 4]",
    ]));
    let mut out = vec![Vector3::zeros(); 6];
    c.f_p(0, &mut out);
    assert!((out[3] - Vector3::new(6e-8, 0.0, 8e-8)).norm() < 1e-22);
    let mut s = Injector::new(&scen(&[
        "perturbation.kind=\"sinusoid\"",
        "perturbation.f_pm_m_s2=1e-7",
        "perturbation.period_s=400",
    ]));
    s.f_p(100, &mut out); // t = 100 s with dt = 1 s: a quarter period
    assert!((out[0].z - 1e-7).abs() < 1e-21 && out[0].x == 0.0);
    let mut w = Injector::new(&scen(&[
        "perturbation.kind=\"random_walk\"",
        "perturbation.f_pm_m_s2=1e-7",
        "perturbation.walk_sigma_m_s2=1e-9",
    ]));
    let mut w2 = w.clone();
    let (mut max, mut first) = (0.0_f64, Vec::new());
    for k in 0..50_000 {
        w.f_p(k, &mut out);
        max = max.max(out.iter().map(Vector3::norm).fold(0.0, f64::max));
        if k == 99 {
            first.clone_from(&out);
        }
    }
    assert!(max <= 1e-7 * (1.0 + 1e-12) && max > 0.9e-7, "random walk reached {max}, bound 1e-7");
    // Unclipped over 100 steps: each component ~ N(0, σ²·100·dt).
    w2.f_p(99, &mut out);
    assert_eq!(out, first, "the walk is the same whether stepped one by one or caught up");
}

#[test]
fn the_same_seed_gives_the_same_sequence_and_another_seed_another() {
    let sets = ["noise.position_sigma_m=1", "noise.dropout=0.2", "faults.delay=\"lognormal\"", "faults.delay_us=50"];
    let a = Injector::new(&scen(&sets));
    let b = Injector::new(&scen(&sets));
    let mut other: Vec<&str> = sets.to_vec();
    other.extend(["noise.seed=99", "faults.seed=98"]);
    let c = Injector::new(&scen(&other));
    let tr = truth(6);
    let (mut oa, mut ob, mut oc) = (tr.clone(), tr.clone(), tr.clone());
    let mut differs = false;
    for k in 0..200 {
        a.sense(k, &tr, &mut oa);
        b.sense(k, &tr, &mut ob);
        c.sense(k, &tr, &mut oc);
        assert_eq!(oa, ob);
        differs |= oa != oc;
        for i in 0..6 {
            assert_eq!(a.sail_fault(k, i), b.sail_fault(k, i));
            differs |= a.sail_fault(k, i) != c.sail_fault(k, i);
        }
    }
    assert!(differs);
}

#[test]
fn a_sail_no_fault_acts_on_answers_every_tick_at_once() {
    // Each kind of fault a sail applies to itself, on sail 2 only (a
    // dropout per sail, the others the faults' own sail lists).
    let kinds: [&[&str]; 6] = [
        &["faults.crash_sails=[2]", "faults.crash_at_tick=3"],
        &["faults.freeze_sails=[2]", "faults.freeze_at_tick=3", "faults.freeze_ticks=2"],
        &["noise.dropout_per_sail=[0, 0, 0.5, 0, 0, 0]"],
        &["faults.drop_probability=0.5", "faults.drop_sails=[2]"],
        &["faults.delay=\"fixed\"", "faults.delay_us=10", "faults.delay_sails=[2]"],
        &["faults.lost_notify_sails=[2]"],
    ];
    let none = Injector::new(&scen(&[]));
    assert!((0..6).all(|i| !none.acts_on_sail(i)), "the default scenario injects nothing into a sail");
    for sets in kinds {
        let inj = Injector::new(&scen(sets));
        let acted: Vec<usize> = (0..6).filter(|&i| inj.acts_on_sail(i)).collect();
        assert_eq!(acted, [2], "{sets:?}");
        // Where it says none acts, none does, on any tick.
        for i in (0..6).filter(|&i| i != 2) {
            for k in 0..200 {
                assert_eq!(inj.sail_fault(k, i), SailFault::Answer { delay_ns: 0 }, "{sets:?} sail {i} tick {k}");
                assert!(!inj.crash_due(k, i) && !inj.loses_notify(i), "{sets:?} sail {i} tick {k}");
            }
        }
        // And sail 2's fault does show within those ticks.
        let shows = (0..200).any(|k| inj.sail_fault(k, 2) != SailFault::Answer { delay_ns: 0 } || inj.crash_due(k, 2))
            || inj.loses_notify(2);
        assert!(shows, "{sets:?}");
    }
}
