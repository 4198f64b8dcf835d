//! The pure core's compute in one lockstep tick of the full loop, timed
//! warm in the bench's own process: the plant's step of every sail, the
//! plant's scoring of the formation and the law of every sail. The
//! library's floor does none of it, so whatever
//! sailtow's node code costs, the full loop costs at least the floor plus
//! this. From it, the best ratios against the floor that any node code
//! could reach ([`Bound`]): if a target lies beyond them, the target asks
//! the compute to be free, and no change to the loop can meet it.
//!
//! Timed warm, the compute finds its code and data in the core's caches.
//! In the loop it does not: the plant and six sail processes share two
//! cores, and each runs after the others have filled the caches with
//! theirs. So each part is also timed cold, with [`EVICT_BYTES`] written
//! before each call, and the bounds are given for both.

use crate::bench::{PerTick, median};
use crate::clock::monotonic_ns;
use crate::control::Controller;
use crate::metrics::FormationMetrics;
use crate::model::SailState;
use crate::sim::{Plant, Setup};
use nalgebra::Vector3;
use serde::Serialize;
use std::hint::black_box;

/// Steps of one plant before a fresh one (the controls are held, so that
/// no plant drifts far from its start).
pub const STEPS_PER_PLANT: usize = 500;

/// Bytes written before each cold call, a byte per cache line: twice a
/// core's L2 on the machines this runs on (1 MiB), so that the call finds
/// its code and data out of the core's own caches.
pub const EVICT_BYTES: usize = 2 << 20;

/// Ticks timed cold per round (each call is timed alone, after an
/// eviction).
pub const COLD_TICKS: usize = 200;

/// One round's timing, each the mean over its ticks [µs per tick]: warm,
/// then cold.
#[derive(Debug, Clone, Copy)]
pub struct Round {
    warm: Parts,
    cold: Parts,
}

/// The four parts of a tick's compute [µs per tick].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Parts {
    /// The plant's step of every sail.
    pub step_us: f64,
    /// The plant's scoring of the formation.
    pub score_us: f64,
    /// The law of every sail, its context once (one sail process).
    pub law_one_process_us: f64,
    /// The law of every sail, its context once per sail (a process each).
    pub law_per_sail_us: f64,
}

impl Parts {
    /// The median of each part over the rounds' `pick`.
    fn median(rounds: &[Round], pick: fn(&Round) -> &Parts) -> Self {
        let m = |f: fn(&Parts) -> f64| median(rounds.iter().map(|r| f(pick(r))));
        Self {
            step_us: m(|p| p.step_us),
            score_us: m(|p| p.score_us),
            law_one_process_us: m(|p| p.law_one_process_us),
            law_per_sail_us: m(|p| p.law_per_sail_us),
        }
    }

    /// The best ratios this compute leaves against the floor with a
    /// process per sail (`floor`, `sails` of them) and with one sail
    /// process (`floor_one`).
    fn bounds(&self, floor: &PerTick, floor_one: &PerTick, sails: usize) -> (Bound, Bound) {
        let one_sail = self.law_per_sail_us / sails.max(1) as f64;
        (
            Bound::of(floor, self.step_us + one_sail, self.step_us + self.score_us + self.law_per_sail_us),
            Bound::of(
                floor_one,
                self.step_us + self.law_one_process_us,
                self.step_us + self.score_us + self.law_one_process_us,
            ),
        )
    }
}

/// Write a byte in every cache line of `buf`: what the other processes of
/// a tick do to the core's caches.
fn evict(buf: &mut [u8]) {
    for b in buf.iter_mut().step_by(64) {
        *b = b.wrapping_add(1);
    }
    black_box(&*buf);
}

/// Time `f` alone, less the clock's own cost `clock_ns` [ns].
fn timed(clock_ns: u64, f: impl FnOnce()) -> u64 {
    let t0 = monotonic_ns();
    f();
    (monotonic_ns() - t0).saturating_sub(clock_ns)
}

/// The parts timed cold: [`COLD_TICKS`] ticks, each call after an eviction
/// of [`EVICT_BYTES`] (each sail's law after its own, as each sail process
/// meets it).
fn measure_cold(setup: &Setup, ctrl: &[Vector3<f64>]) -> Parts {
    let c = &setup.controller;
    let n = setup.initial.len();
    let mut buf = vec![0_u8; EVICT_BYTES];
    // The clock's own cost: the least of a few empty timings.
    let clock_ns = (0..64)
        .map(|_| {
            let t0 = monotonic_ns();
            monotonic_ns() - t0
        })
        .min()
        .unwrap_or(0);
    let mut plant = Plant::new(setup.dynamics, &setup.initial, setup.dt_s);
    let mut metrics = FormationMetrics::new(n, setup.metrics.clone());
    let (mut step, mut score, mut one, mut per_sail) = (0, 0, 0, 0);
    for j in 0..COLD_TICKS {
        evict(&mut buf);
        step += timed(clock_ns, || plant.step_held(black_box(ctrl)));
        evict(&mut buf);
        let t = j as f64 * setup.dt_s;
        score += timed(clock_ns, || {
            metrics.observe(t, setup.dt_s, black_box(plant.states()), black_box(ctrl), |e| {
                black_box(e);
            });
        });
        let t_s = plant.t_s();
        evict(&mut buf);
        one += timed(clock_ns, || {
            let ctx = c.context(black_box(t_s));
            for i in 0..n {
                black_box(c.control(&ctx, i, black_box(plant.states())));
            }
        });
        for i in 0..n {
            evict(&mut buf);
            per_sail += timed(clock_ns, || {
                let ctx = c.context(black_box(t_s));
                black_box(c.control(&ctx, i, black_box(plant.states())));
            });
        }
    }
    let us = |ns: u64| ns as f64 / 1e3 / COLD_TICKS as f64;
    Parts { step_us: us(step), score_us: us(score), law_one_process_us: us(one), law_per_sail_us: us(per_sail) }
}

/// Time the compute of `ticks` lockstep ticks of `setup` (at least
/// [`STEPS_PER_PLANT`]): the plant's step (its dynamics and integrator, the
/// controls held), the plant's scoring of the formation (separations,
/// tracking, propellant, tow: [`FormationMetrics::observe`] once per step,
/// of the states the plant reached), the law of every sail with its context evaluated once
/// (one sail process plays them all) and once per sail (a process per
/// sail, each of which evaluates its own).
#[must_use]
pub fn measure(setup: &Setup, ticks: usize) -> Round {
    let ticks = ticks.max(STEPS_PER_PLANT);
    let c = &setup.controller;
    let n = setup.initial.len();
    let mut ctrl = vec![Vector3::zeros(); n];
    c.control_all(0.0, &setup.initial, &mut ctrl);
    let mut step_ns = 0;
    let mut score_ns = 0;
    let mut metrics = FormationMetrics::new(n, setup.metrics.clone());
    let mut done = 0;
    let mut last: Vec<SailState> = setup.initial.clone();
    let mut t_s = 0.0;
    while done < ticks {
        let mut plant = Plant::new(setup.dynamics, &setup.initial, setup.dt_s);
        let k = STEPS_PER_PLANT.min(ticks - done);
        let t0 = monotonic_ns();
        for _ in 0..k {
            plant.step_held(black_box(&ctrl));
        }
        step_ns += monotonic_ns() - t0;
        // The plant scores every step (once the next state is out): once
        // per step here too, of the states this plant reached.
        let t0 = monotonic_ns();
        for j in 0..k {
            let t = (done + j) as f64 * setup.dt_s;
            metrics.observe(t, setup.dt_s, black_box(plant.states()), black_box(&ctrl), |e| {
                black_box(e);
            });
        }
        score_ns += monotonic_ns() - t0;
        done += k;
        last.copy_from_slice(plant.states());
        t_s = plant.t_s();
    }
    let t0 = monotonic_ns();
    for _ in 0..ticks {
        let ctx = c.context(black_box(t_s));
        for i in 0..n {
            black_box(c.control(&ctx, i, black_box(&last)));
        }
    }
    let one_ns = monotonic_ns() - t0;
    let t0 = monotonic_ns();
    for _ in 0..ticks {
        for i in 0..n {
            let ctx = c.context(black_box(t_s));
            black_box(c.control(&ctx, i, black_box(&last)));
        }
    }
    let per_sail_ns = monotonic_ns() - t0;
    let us = |ns: u64| ns as f64 / 1e3 / ticks as f64;
    Round {
        warm: Parts {
            step_us: us(step_ns),
            score_us: us(score_ns),
            law_one_process_us: us(one_ns),
            law_per_sail_us: us(per_sail_ns),
        },
        cold: measure_cold(setup, &ctrl),
    }
}

/// The best full ÷ library floor ratios any node code could reach in one
/// layout, with the compute of [`Compute`] and the floor's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Bound {
    /// Lockstep ticks/s at most: the floor's tick period plus the compute
    /// that lies on the loop's path (the plant's step and the slowest
    /// sail process's law: a state needs the last control, the next state
    /// the step; the scoring runs while the sails compute), against the
    /// floor's period.
    pub lockstep_at_most: f64,
    /// CPU per tick at least: the floor's CPU plus every process's
    /// compute (the step, the scoring and the law of every sail), against
    /// the floor's.
    pub cpu_at_least: f64,
}

impl Bound {
    fn of(floor: &PerTick, on_path_us: f64, total_us: f64) -> Self {
        let period_us = 1e6 / floor.lockstep_ticks_per_s;
        Self {
            lockstep_at_most: period_us / (period_us + on_path_us),
            cpu_at_least: (floor.cpu_us_per_tick + total_us) / floor.cpu_us_per_tick,
        }
    }
}

/// The compute of one lockstep tick of the full loop (bench JSON
/// `compute`): medians over the rounds, each round timed after that
/// round's lockstep loops [µs per tick].
#[derive(Debug, Clone, Serialize)]
pub struct Compute {
    /// Ticks timed per round.
    pub ticks: usize,
    /// The plant's step of every sail (`dynamics.model`, RK4, the controls
    /// held over the step).
    pub step_us: f64,
    /// The plant's scoring of the formation, once per step.
    pub score_us: f64,
    /// The law of every sail, its context once: one sail process.
    pub law_one_process_us: f64,
    /// The law of every sail, its context once per sail: a process each.
    pub law_per_sail_us: f64,
    /// Each round's step.
    pub per_round_step_us: Vec<f64>,
    /// Each round's scoring.
    pub per_round_score_us: Vec<f64>,
    /// Each round's law, one sail process.
    pub per_round_law_one_process_us: Vec<f64>,
    /// Each round's law, a process per sail.
    pub per_round_law_per_sail_us: Vec<f64>,
    /// The best ratios against the library floor with a process per sail.
    pub bound: Bound,
    /// The same with one sail process for every sail.
    pub bound_one_process: Bound,
    /// The parts timed cold ([`EVICT_BYTES`] written before each call,
    /// [`COLD_TICKS`] ticks a round; the medians over the rounds).
    pub cold: Parts,
    /// Bytes written before each cold call.
    pub cold_evict_bytes: usize,
    /// The best ratios with the compute cold, a process per sail.
    pub bound_cold: Bound,
    /// The same with one sail process for every sail.
    pub bound_cold_one_process: Bound,
}

impl Compute {
    /// From the rounds and the library floor's figures in both layouts
    /// (`sails`: how many the law served).
    #[must_use]
    pub fn of(rounds: &[Round], ticks: usize, sails: usize, floor: &PerTick, floor_one: &PerTick) -> Self {
        let (warm, cold) = (Parts::median(rounds, |r| &r.warm), Parts::median(rounds, |r| &r.cold));
        let (bound, bound_one_process) = warm.bounds(floor, floor_one, sails);
        let (bound_cold, bound_cold_one_process) = cold.bounds(floor, floor_one, sails);
        let each = |f: fn(&Parts) -> f64| rounds.iter().map(|r| f(&r.warm)).collect();
        Self {
            ticks,
            step_us: warm.step_us,
            score_us: warm.score_us,
            law_one_process_us: warm.law_one_process_us,
            law_per_sail_us: warm.law_per_sail_us,
            per_round_step_us: each(|p| p.step_us),
            per_round_score_us: each(|p| p.score_us),
            per_round_law_one_process_us: each(|p| p.law_one_process_us),
            per_round_law_per_sail_us: each(|p| p.law_per_sail_us),
            bound,
            bound_one_process,
            cold,
            cold_evict_bytes: EVICT_BYTES,
            bound_cold,
            bound_cold_one_process,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn per_tick(ticks_per_s: f64, cpu_us: f64) -> PerTick {
        PerTick {
            lockstep_ticks_per_s: ticks_per_s,
            cpu_us_per_tick: cpu_us,
            ctx_switches_per_tick: 2.0,
            involuntary_switches_per_tick: 1.0,
            syscalls_per_tick: None,
            per_round_ticks_per_s: vec![ticks_per_s],
            per_round_cpu_us_per_tick: vec![cpu_us],
        }
    }

    #[test]
    fn the_bounds_add_the_compute_to_the_floor() {
        let cold = Parts { step_us: 4.0, score_us: 1.0, law_one_process_us: 0.6, law_per_sail_us: 1.8 };
        let r = |s, o, p| Round {
            warm: Parts { step_us: s, score_us: 0.5, law_one_process_us: o, law_per_sail_us: p },
            cold,
        };
        let rounds = [r(2.0, 0.2, 0.6), r(3.0, 0.4, 1.2), r(2.5, 0.3, 0.9)];
        // 20000 ticks/s: a 50 µs period; 100 µs of CPU (6 processes), 25 µs (one).
        let c = Compute::of(&rounds, 1000, 6, &per_tick(20_000.0, 100.0), &per_tick(40_000.0, 25.0));
        assert_eq!((c.step_us, c.law_one_process_us, c.law_per_sail_us), (2.5, 0.3, 0.9));
        assert_eq!(c.per_round_step_us, [2.0, 3.0, 2.5]);
        assert_eq!((c.score_us, c.per_round_score_us.as_slice()), (0.5, [0.5; 3].as_slice()));
        // On the path: the step and one sail's law (0.9 / 6 = 0.15 µs); the
        // scoring runs while the sails compute, but costs CPU.
        assert_eq!(c.bound.lockstep_at_most, 50.0 / (50.0 + 2.5 + 0.9 / 6.0));
        assert_eq!(c.bound.cpu_at_least, (100.0 + 2.5 + 0.5 + 0.9) / 100.0);
        // One process: a 25 µs period; the step and the whole law.
        assert_eq!(c.bound_one_process.lockstep_at_most, 25.0 / (25.0 + 2.5 + 0.3));
        assert_eq!(c.bound_one_process.cpu_at_least, (25.0 + 2.5 + 0.5 + 0.3) / 25.0);
        // Cold, the same sums of the cold parts.
        assert_eq!(c.bound_cold.lockstep_at_most, 50.0 / (50.0 + 4.0 + 1.8 / 6.0));
        assert_eq!(c.bound_cold.cpu_at_least, (100.0 + 4.0 + 1.0 + 1.8) / 100.0);
        assert_eq!(c.bound_cold_one_process.lockstep_at_most, 25.0 / (25.0 + 4.0 + 0.6));
        assert_eq!(c.bound_cold_one_process.cpu_at_least, (25.0 + 4.0 + 1.0 + 0.6) / 25.0);
    }

    #[test]
    fn the_compute_of_the_default_scenario_is_timed_for_every_part() {
        let s = crate::load::load_scenario(None, &[]).unwrap();
        let setup = Setup::from_scenario(&s);
        let r = measure(&setup, 10);
        // At least one plant's worth of steps was timed, each part took time.
        let w = r.warm;
        assert!(w.step_us > 0.0 && w.score_us > 0.0 && w.law_one_process_us > 0.0 && w.law_per_sail_us > 0.0, "{r:?}");
        let c = r.cold;
        assert!(c.step_us > 0.0 && c.score_us > 0.0 && c.law_one_process_us > 0.0 && c.law_per_sail_us > 0.0, "{r:?}");
    }
}
