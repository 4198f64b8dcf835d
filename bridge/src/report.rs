//! link.json: what the plant host's bridge measured of the link. The
//! orchestrator puts it into summary.json as `link`.
//!
//! - `round_trip`: T4 − T1, the state leaving this host to its control
//!   coming back, both on this host's clock: exact.
//! - `link_delay`: δ = (T4 − T1) − (T3 − T2), the round trip less the time
//!   the sail host held the exchange (its sails' compute and its bridge).
//! - `one_way_out` / `one_way_back`: T2 − θ − T1 and T4 − (T3 − θ), with θ
//!   the offset estimate at the time of the exchange; each known only to
//!   within `offset.offset_uncertainty_ns` (`one_way_uncertainty_us`), and
//!   `one_way_trusted` is false (with `why`) when that uncertainty is half
//!   the median or more.

use sailtow::link::clock_sync::ClockReport;
use sailtow::measure::{Percentiles, new_histogram};
use serde::Serialize;

/// The file's name in the run folder.
pub use sailtow::finish::LINK_FILE;

/// One thing that happened to the link.
#[derive(Debug, Clone, Serialize)]
pub struct LinkEvent {
    /// Seconds since the bridge started.
    pub t_s: f64,
    /// `hello`, `peer_up`, `peer_lost`.
    pub event: &'static str,
    /// In words.
    pub detail: String,
}

pub struct Report {
    role: &'static str,
    endpoint: String,
    sails: Vec<usize>,
    pub states_sent: u64,
    pub controls_relayed: u64,
    pub bad_frames: u64,
    first_bad_frame: Option<String>,
    pub peer_lost: u64,
    events: Vec<LinkEvent>,
    /// Exchanges whose state stamps the sail host no longer had.
    unmatched: u64,
    round_trip: hdrhistogram::Histogram<u64>,
    delay: hdrhistogram::Histogram<u64>,
    out: hdrhistogram::Histogram<u64>,
    back: hdrhistogram::Histogram<u64>,
    pub clock: Option<ClockReport>,
    pub faults: Option<serde_json::Value>,
}

impl Report {
    pub fn new(role: &'static str, endpoint: &str, sails: &[usize]) -> Self {
        Self {
            role,
            endpoint: endpoint.to_string(),
            sails: sails.to_vec(),
            states_sent: 0,
            controls_relayed: 0,
            bad_frames: 0,
            first_bad_frame: None,
            peer_lost: 0,
            events: Vec::new(),
            unmatched: 0,
            round_trip: new_histogram(),
            delay: new_histogram(),
            out: new_histogram(),
            back: new_histogram(),
            clock: None,
            faults: None,
        }
    }

    pub fn event(&mut self, since_ns: u64, event: &'static str, detail: String) {
        self.events.push(LinkEvent { t_s: since_ns as f64 / 1e9, event, detail });
    }

    pub fn bad_frame(&mut self, why: &str) {
        self.bad_frames += 1;
        if self.first_bad_frame.is_none() {
            eprintln!("sailtow-bridge {}: refused a frame: {why} (later ones are counted in link.json)", self.role);
            self.first_bad_frame = Some(why.to_string());
        }
    }

    /// One exchange: its stamps, its (θ, δ) if usable, and the estimate
    /// in force (θ̂, its bound).
    pub fn exchange(
        &mut self,
        t1: u64,
        t2: u64,
        t3: u64,
        t4: u64,
        sample: Option<(f64, f64)>,
        now: Option<(f64, f64)>,
    ) {
        if t1 == 0 || sample.is_none() {
            self.unmatched += 1;
            return;
        }
        let _ = self.round_trip.record(t4.saturating_sub(t1).max(1));
        if let Some((_, d)) = sample {
            let _ = self.delay.record((d as u64).max(1));
        }
        if let Some((theta, _)) = now {
            let out = t2 as f64 - theta - t1 as f64;
            let back = t4 as f64 - (t3 as f64 - theta);
            let _ = self.out.record(out.max(1.0) as u64);
            let _ = self.back.record(back.max(1.0) as u64);
        }
    }

    pub fn write(&self, dir: &std::path::Path, faults: &super::faults::Link) -> std::io::Result<()> {
        let u_us = self.clock.as_ref().map(|c| c.offset_uncertainty_ns / 1e3);
        let (p_out, p_back) = (Percentiles::of(&self.out), Percentiles::of(&self.back));
        let smaller = p_out.p50_us.min(p_back.p50_us);
        let (trusted, why) = match u_us {
            None => (false, "no exchange completed: no offset estimate".to_string()),
            Some(u) if self.clock.as_ref().is_some_and(|c| !c.linear) => (
                false,
                format!(
                    "the offset moved in a way a constant drift does not describe (max residual beyond a window's bound); ±{u:.1} µs is not a bound"
                ),
            ),
            Some(u) if u >= 0.5 * smaller => (
                false,
                format!(
                    "the offset is known to ±{u:.1} µs, half or more of the smaller one-way median ({smaller:.1} µs): the round trip's split between the directions is not known"
                ),
            ),
            Some(u) => (
                true,
                format!(
                    "the offset is known to ±{u:.1} µs, less than half the smaller one-way median ({smaller:.1} µs)"
                ),
            ),
        };
        let v = serde_json::json!({
            "role": self.role,
            "endpoint": self.endpoint,
            "remote_sails": self.sails,
            "states_sent": self.states_sent,
            "controls_relayed": self.controls_relayed,
            "bad_frames": self.bad_frames,
            "first_bad_frame": self.first_bad_frame,
            "unmatched_exchanges": self.unmatched,
            "peer_lost": self.peer_lost,
            "events": self.events,
            "round_trip": Percentiles::of(&self.round_trip),
            "link_delay": Percentiles::of(&self.delay),
            "one_way_out": p_out,
            "one_way_back": p_back,
            "one_way_uncertainty_us": u_us,
            "one_way_trusted": trusted,
            "one_way_why": why,
            "offset": self.clock,
            "faults": self.faults,
            "clocks": "round_trip: this host's clock (exact); one_way_*: the sail host's stamps moved onto this host's clock by the offset estimate, each within ± one_way_uncertainty_us",
        });
        std::fs::write(dir.join(LINK_FILE), serde_json::to_string_pretty(&v)? + "\n")?;
        let rows = faults.csv_rows();
        if !rows.is_empty() {
            std::fs::write(dir.join(sailtow::finish::LINK_FAULTS_FILE), rows.concat())?;
        }
        Ok(())
    }
}
