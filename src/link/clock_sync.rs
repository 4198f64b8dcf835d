//! The two hosts' clock offset, estimated from the link's own exchanges
//! (NTP's on-wire method, RFC 5905 §8), and the one-way latencies it
//! corrects.
//!
//! Each control that answers a state gives four stamps: T1 (the plant
//! host's bridge sent the state, plant clock), T2 (the sail host's bridge
//! received it, sail clock), T3 (that bridge sent the control, sail clock)
//! and T4 (the plant host's bridge received it, plant clock). Then
//!
//! - offset θ = ((T2 − T1) + (T3 − T4)) / 2 (sail clock − plant clock),
//! - delay δ = (T4 − T1) − (T3 − T2) (the round trip spent on the link),
//!
//! and, whatever the split of δ between the two directions (each ≥ 0),
//! the true offset lies within θ ± δ/2. The sample with the smallest δ of
//! each window is kept (the least queued exchange bounds the offset best);
//! a least-squares line through those minima gives the drift. The offset
//! reported is that line at the middle of the run, and its uncertainty the
//! largest δ/2 among the minima: every window's own bound holds it.
//!
//! Pure: the stamps come in as arguments.

/// One window's least-delay exchange.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Minimum {
    /// T4 of the exchange (plant clock) [ns].
    pub t_ns: u64,
    /// Its offset θ (sail − plant) [ns].
    pub offset_ns: f64,
    /// Its delay δ [ns].
    pub delay_ns: f64,
}

/// Four stamps of one exchange → (θ, δ) [ns], or None when they cannot
/// come from one exchange (δ < 0: a stamp out of order).
#[must_use]
pub fn offset_and_delay(t1_ns: u64, t2_ns: u64, t3_ns: u64, t4_ns: u64) -> Option<(f64, f64)> {
    let (t1, t2, t3, t4) = (t1_ns as i128, t2_ns as i128, t3_ns as i128, t4_ns as i128);
    let delay = (t4 - t1) - (t3 - t2);
    if delay < 0 || t3 < t2 || t4 < t1 {
        return None;
    }
    let offset = ((t2 - t1) + (t3 - t4)) as f64 / 2.0;
    Some((offset, delay as f64))
}

/// The estimator: one minimum per window, kept in a buffer sized at the
/// start (no allocation per sample until it is full; then windows merge).
#[derive(Debug, Clone)]
pub struct ClockSync {
    window_ns: u64,
    window_start_ns: Option<u64>,
    current: Option<Minimum>,
    minima: Vec<Minimum>,
    samples: u64,
    refused: u64,
}

/// What the run's exchanges say of the two clocks (summary.json `link.clock`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClockReport {
    /// Exchanges used.
    pub samples: u64,
    /// Exchanges whose stamps could not come from one exchange (δ < 0).
    pub refused: u64,
    /// Windows (each gave one minimum).
    pub windows: usize,
    /// Window length [s].
    pub window_s: f64,
    /// The instant the offset is given for: midway between the first and
    /// the last window's minimum (plant clock) [ns].
    pub t_mid_ns: u64,
    /// The offset, sail clock − plant clock, at `t_mid_ns` [ns].
    pub offset_ns: f64,
    /// Its uncertainty: the largest δ/2 among the windows' minima [ns].
    pub offset_uncertainty_ns: f64,
    /// The offset's drift: the slope of the minima [ppm = ns per ms].
    pub drift_ppm: f64,
    /// The smallest link delay δ seen [ns].
    pub min_delay_ns: f64,
    /// The largest distance of a window's minimum from the drift line [ns].
    pub max_residual_ns: f64,
    /// Whether the line holds every window within its own δ/2 bound (if
    /// not, the offset moved in a way a constant drift does not describe).
    pub linear: bool,
}

impl ClockSync {
    /// Windows of `window_s`; room for `max_windows` minima before
    /// neighbouring windows merge.
    #[must_use]
    pub fn new(window_s: f64, max_windows: usize) -> Self {
        Self {
            window_ns: (window_s * 1e9).max(1.0) as u64,
            window_start_ns: None,
            current: None,
            minima: Vec::with_capacity(max_windows.max(2)),
            samples: 0,
            refused: 0,
        }
    }

    /// Add one exchange; returns its (θ, δ) [ns] if it was usable.
    pub fn add(&mut self, t1_ns: u64, t2_ns: u64, t3_ns: u64, t4_ns: u64) -> Option<(f64, f64)> {
        let Some((offset_ns, delay_ns)) = offset_and_delay(t1_ns, t2_ns, t3_ns, t4_ns) else {
            self.refused += 1;
            return None;
        };
        self.samples += 1;
        let start = *self.window_start_ns.get_or_insert(t4_ns);
        if t4_ns.saturating_sub(start) >= self.window_ns {
            self.close_window();
            self.window_start_ns = Some(t4_ns);
        }
        let m = Minimum { t_ns: t4_ns, offset_ns, delay_ns };
        if self.current.is_none_or(|c| delay_ns < c.delay_ns) {
            self.current = Some(m);
        }
        Some((offset_ns, delay_ns))
    }

    fn close_window(&mut self) {
        let Some(c) = self.current.take() else { return };
        if self.minima.len() == self.minima.capacity() {
            // Full: merge neighbours pairwise (keeping each pair's better
            // minimum), so the buffer never grows.
            let merged: usize = self.minima.len() / 2;
            for k in 0..merged {
                let (a, b) = (self.minima[2 * k], self.minima[2 * k + 1]);
                self.minima[k] = if a.delay_ns <= b.delay_ns { a } else { b };
            }
            if self.minima.len() % 2 == 1 {
                self.minima[merged] = self.minima[self.minima.len() - 1];
                self.minima.truncate(merged + 1);
            } else {
                self.minima.truncate(merged);
            }
        }
        self.minima.push(c);
    }

    /// The offset to correct a sail-clock stamp with now, and its δ/2
    /// bound [ns]: the best exchange of the window under way, or of the
    /// last closed one if that is better bounded; None before any.
    #[must_use]
    pub fn current(&self) -> Option<(f64, f64)> {
        let last = self.minima.last().copied();
        let best = match (self.current, last) {
            (Some(c), Some(l)) => Some(if c.delay_ns <= l.delay_ns { c } else { l }),
            (c, l) => c.or(l),
        };
        best.map(|m| (m.offset_ns, m.delay_ns / 2.0))
    }

    /// The report over every window (the one under way included); None
    /// before any exchange.
    #[must_use]
    pub fn report(&self) -> Option<ClockReport> {
        let mut all: Vec<Minimum> = self.minima.clone();
        all.extend(self.current);
        if all.is_empty() {
            return None;
        }
        let n = all.len() as f64;
        let t0 = all[0].t_ns;
        let x: Vec<f64> = all.iter().map(|m| (m.t_ns - t0) as f64).collect();
        let mx = x.iter().sum::<f64>() / n;
        let my = all.iter().map(|m| m.offset_ns).sum::<f64>() / n;
        let sxx: f64 = x.iter().map(|xi| (xi - mx).powi(2)).sum();
        let sxy: f64 = x.iter().zip(&all).map(|(xi, m)| (xi - mx) * (m.offset_ns - my)).sum();
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let line = |xi: f64| my + slope * (xi - mx);
        let t_mid = (x[0] + x[x.len() - 1]) / 2.0;
        let mut max_residual: f64 = 0.0;
        let mut linear = true;
        for (xi, m) in x.iter().zip(&all) {
            let r = (m.offset_ns - line(*xi)).abs();
            max_residual = max_residual.max(r);
            linear &= r <= m.delay_ns / 2.0;
        }
        Some(ClockReport {
            samples: self.samples,
            refused: self.refused,
            windows: all.len(),
            window_s: self.window_ns as f64 / 1e9,
            t_mid_ns: t0 + t_mid as u64,
            offset_ns: line(t_mid),
            offset_uncertainty_ns: all.iter().map(|m| m.delay_ns / 2.0).fold(0.0, f64::max),
            drift_ppm: slope * 1e6,
            min_delay_ns: all.iter().map(|m| m.delay_ns).fold(f64::INFINITY, f64::min),
            max_residual_ns: max_residual,
            linear,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stamps of an exchange at plant time `t`, with the sail clock
    /// `offset` ahead and one-way delays `out`, `back`, `hold` on the sail host.
    fn exchange(t: u64, offset: i64, out: u64, hold: u64, back: u64) -> (u64, u64, u64, u64) {
        let t2 = (t + out) as i64 + offset;
        let t3 = t2 + hold as i64;
        (t, t2 as u64, t3 as u64, t + out + hold + back)
    }

    #[test]
    fn a_symmetric_exchange_gives_the_offset_exactly_and_the_delay() {
        let (a, b, c, d) = exchange(1_000_000, 5_000_000_000, 40_000, 7_000, 40_000);
        let (th, de) = offset_and_delay(a, b, c, d).unwrap();
        assert_eq!(th, 5_000_000_000.0);
        assert_eq!(de, 80_000.0);
        // Asymmetric: off by half the difference, within δ/2.
        let (a, b, c, d) = exchange(1_000_000, -3_000, 10_000, 1_000, 70_000);
        let (th, de) = offset_and_delay(a, b, c, d).unwrap();
        assert_eq!(th, -3_000.0 - 30_000.0);
        assert!((th - -3_000.0).abs() <= de / 2.0);
        assert!(offset_and_delay(10, 5, 4, 20).is_none(), "T3 before T2");
    }

    #[test]
    fn minima_bound_the_true_offset_and_the_line_finds_the_drift() {
        // Sail clock 2 ms ahead, drifting +20 ppm; delays jitter, one
        // exchange per ms for 10 s, windows of 1 s.
        let mut cs = ClockSync::new(1.0, 64);
        let mut rng = crate::rng::Rng::new(7);
        for k in 0..10_000u64 {
            let t = 1_000_000_000 + k * 1_000_000;
            let offset = 2_000_000 + ((t - 1_000_000_000) as f64 * 20e-6) as i64;
            let jitter = |r: &mut crate::rng::Rng| 30_000 + r.next_u64() % 200_000;
            let (a, b, c, d) = exchange(t, offset, jitter(&mut rng), 5_000, jitter(&mut rng));
            cs.add(a, b, c, d).unwrap();
        }
        let r = cs.report().unwrap();
        assert_eq!(r.samples, 10_000);
        assert_eq!(r.windows, 10);
        let true_mid = 2_000_000.0 + (r.t_mid_ns - 1_000_000_000) as f64 * 20e-6;
        assert!((r.offset_ns - true_mid).abs() <= r.offset_uncertainty_ns, "{r:?}");
        assert!(r.offset_uncertainty_ns < 40_000.0, "the least delays are near 60 µs: {r:?}");
        assert!((r.drift_ppm - 20.0).abs() < 5.0, "{r:?}");
        assert!(r.linear);
        let (now, bound) = cs.current().unwrap();
        assert!((now - (2_000_000.0 + 9.999e9 * 20e-6)).abs() < bound + 20_000.0);
    }

    #[test]
    fn a_step_in_the_offset_is_not_called_linear() {
        let mut cs = ClockSync::new(1.0, 64);
        for k in 0..6000u64 {
            let t = k * 1_000_000;
            let offset = if k < 3000 { 0 } else { 10_000_000 };
            let (a, b, c, d) = exchange(t, offset, 50_000, 1_000, 50_000);
            cs.add(a, b, c, d);
        }
        assert!(!cs.report().unwrap().linear);
    }

    #[test]
    fn the_buffer_never_grows_past_its_capacity() {
        let mut cs = ClockSync::new(0.001, 8);
        for k in 0..10_000u64 {
            let (a, b, c, d) = exchange(k * 1_000_000, 0, 10_000 + k % 7, 0, 10_000);
            cs.add(a, b, c, d);
            assert!(cs.minima.capacity() == 8 && cs.minima.len() <= 8);
        }
        let r = cs.report().unwrap();
        assert!(r.windows <= 9);
        assert!(r.offset_ns.abs() <= r.offset_uncertainty_ns);
    }
}
