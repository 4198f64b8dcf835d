//! The same loop with threads over crossbeam channels in one process: the
//! plant on the calling thread, one thread per sail. `sailtow bench`
//! compares it with the iceoryx2 processes.

use crate::clock::{TimerFd, monotonic_ns};
use crate::control::Controller;
use crate::measure::Recorder;
use crate::model::SailState;
use crate::msg::{FLAG_STOP, MAX_SAILS, PlantState, SailControl, WIRE_VERSION};
use crate::sim::{Plant, Setup};
use crossbeam_channel::{RecvTimeoutError, bounded};
use nalgebra::Vector3;
use std::time::{Duration, Instant};

/// What a threads run measured.
#[derive(Debug, Clone)]
pub struct ThreadsResult {
    /// State sent → all controls in [ns].
    pub round_trip: Recorder,
    /// Timer wake − scheduled [ns] (realtime).
    pub lateness: Recorder,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks with every control before the deadline.
    pub complete: u64,
    /// Timer periods skipped after overruns.
    pub missed: u64,
    /// Wall time of the tick loop [s].
    pub wall_s: f64,
}

fn wait_readable(fd: i32, timeout_ms: i32) {
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd.
    unsafe {
        libc::poll(&mut p, 1, timeout_ms);
    }
}

/// Run `ticks` ticks; `rate_hz = None` is lockstep.
///
/// # Panics
/// If a thread cannot be started or the timerfd cannot be made.
#[must_use]
pub fn run_threads(setup: &Setup, rate_hz: Option<f64>, deadline_fraction: f64, ticks: u64) -> ThreadsResult {
    let n = setup.initial.len().min(MAX_SAILS);
    let mut res = ThreadsResult {
        round_trip: Recorder::new("round_trip"),
        lateness: Recorder::new("tick_lateness"),
        ticks: 0,
        complete: 0,
        missed: 0,
        wall_s: 0.0,
    };
    let (ctl_tx, ctl_rx) = bounded::<SailControl>(8 * n);
    std::thread::scope(|scope| {
        let mut state_tx = Vec::with_capacity(n);
        for i in 0..n {
            let (tx, rx) = bounded::<PlantState>(1);
            state_tx.push(tx);
            let ctl_tx = ctl_tx.clone();
            let controller = &setup.controller;
            scope.spawn(move || {
                let mut states: Vec<SailState> = Vec::with_capacity(MAX_SAILS);
                loop {
                    let st = match rx.recv_timeout(Duration::from_millis(100)) {
                        Ok(s) => s,
                        Err(RecvTimeoutError::Timeout) => continue,
                        Err(RecvTimeoutError::Disconnected) => return,
                    };
                    if st.flags & FLAG_STOP != 0 {
                        return;
                    }
                    let t_recv_ns = monotonic_ns();
                    states.clear();
                    for k in 0..st.n_sails as usize {
                        states.push(SailState { r_m: Vector3::from(st.pos_m[k]), v_m_s: Vector3::from(st.vel_m_s[k]) });
                    }
                    let u = controller.control(&controller.context(st.t_sim_s), i, &states);
                    let t_send_ns = monotonic_ns();
                    let _ = ctl_tx.send(SailControl {
                        version: WIRE_VERSION,
                        sail: i as u32,
                        tick: st.tick,
                        seq: st.seq,
                        t_recv_ns,
                        t_send_ns,
                        compute_ns: t_send_ns - t_recv_ns,
                        accel_m_s2: [u.x, u.y, u.z],
                    });
                }
            });
        }
        let mut plant = Plant::new(setup.dynamics, &setup.initial, setup.dt_s);
        let mut ctrl = vec![Vector3::<f64>::zeros(); n];
        let mut got = vec![false; n];
        let period_ns = rate_hz.map_or(0, |r| (1e9 / r).round() as u64);
        let t0 = monotonic_ns() + 2_000_000;
        let timer = rate_hz.map(|_| TimerFd::periodic(t0, period_ns).expect("timerfd"));
        let mut slot = 0u64;
        let start = monotonic_ns();
        for k in 0..ticks {
            let mut deadline_ns = u64::MAX;
            if let Some(t) = &timer {
                let fd = t.raw_fd();
                let e = loop {
                    let e = t.expirations();
                    if e > 0 {
                        break e;
                    }
                    wait_readable(fd, 100);
                };
                slot += e;
                res.missed += e - 1;
                let sched = t0 + (slot - 1) * period_ns;
                res.lateness.record_correct(monotonic_ns().saturating_sub(sched), period_ns);
                deadline_ns = sched + (deadline_fraction * period_ns as f64) as u64;
            }
            let mut m = PlantState::empty();
            m.tick = k;
            m.seq = k;
            m.t_sim_s = plant.t_s();
            m.n_sails = n as u32;
            for (i, s) in plant.states().iter().enumerate() {
                m.pos_m[i] = s.r_m.into();
                m.vel_m_s[i] = s.v_m_s.into();
            }
            let t_pub = monotonic_ns();
            m.t_pub_ns = t_pub;
            for tx in &state_tx {
                let _ = tx.try_send(m);
            }
            got.iter_mut().for_each(|g| *g = false);
            let mut left = n;
            while left > 0 {
                let now = monotonic_ns();
                let r = if timer.is_some() {
                    if now >= deadline_ns {
                        break;
                    }
                    ctl_rx.recv_deadline(Instant::now() + Duration::from_nanos(deadline_ns - now))
                } else {
                    ctl_rx.recv_timeout(Duration::from_secs(1))
                };
                match r {
                    Ok(c) if c.tick == k && !got[c.sail as usize] => {
                        got[c.sail as usize] = true;
                        ctrl[c.sail as usize] = Vector3::from(c.accel_m_s2);
                        left -= 1;
                    }
                    Ok(_) => {}
                    Err(_) if timer.is_some() => break,
                    Err(_) => {}
                }
            }
            if left == 0 {
                res.complete += 1;
                let rt = monotonic_ns() - t_pub;
                if timer.is_some() { res.round_trip.record_correct(rt, period_ns) } else { res.round_trip.record(rt) }
            }
            plant.step_held(&ctrl);
            res.ticks += 1;
        }
        res.wall_s = (monotonic_ns() - start) as f64 / 1e9;
        let mut stop = PlantState::empty();
        stop.flags = FLAG_STOP;
        for tx in &state_tx {
            let _ = tx.send_timeout(stop, Duration::from_secs(1));
        }
        drop(state_tx);
    });
    res
}
