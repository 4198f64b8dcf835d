//! Latency measurement with hdrhistogram: the recorders of the loop, the
//! HdrHistogram interval log (`latency.hlog`, format 1.3) and the
//! percentile-distribution text format (`.hgrm`). Values are recorded in
//! ns and reported in µs.

use hdrhistogram::Histogram;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use serde::Serialize;
use std::io::Write;
use std::time::{Duration, SystemTime};

/// A histogram of ns values from 1 ns to 100 s, 3 significant digits.
#[must_use]
pub fn new_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// One histogram in summary.json [µs].
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th.
    pub p99_us: f64,
    /// 99.9th.
    pub p999_us: f64,
    /// 99.99th.
    pub p9999_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Mean (with the percentiles, never alone).
    pub mean_us: f64,
    /// Values recorded (including coordinated-omission corrections).
    pub count: u64,
}

impl Percentiles {
    /// From a ns histogram.
    #[must_use]
    pub fn of(h: &Histogram<u64>) -> Self {
        let q = |p: f64| if h.is_empty() { 0.0 } else { h.value_at_quantile(p) as f64 / 1e3 };
        Self {
            p50_us: q(0.5),
            p90_us: q(0.9),
            p99_us: q(0.99),
            p999_us: q(0.999),
            p9999_us: q(0.9999),
            max_us: if h.is_empty() { 0.0 } else { h.max() as f64 / 1e3 },
            mean_us: if h.is_empty() { 0.0 } else { h.mean() / 1e3 },
            count: h.len(),
        }
    }
}

/// Values a [`Recorder`] holds before they go into its interval.
const PENDING: usize = 64;

/// A histogram recorded by interval: a value goes into the current
/// interval only, and the intervals are folded into the total as they are
/// written ([`Recorder::fold`], or the plant's writer thread).
///
/// A value is first appended to a short preallocated list and goes into
/// the interval with the others ([`Recorder::flush`]): a histogram here
/// is 440 kB, so one value is one cache miss, and a batch of them overlaps
/// its misses. Measured on the 2-core VM (`perf record` of a lockstep
/// plant with 6 sail processes), hdrhistogram's share of the plant's CPU
/// samples went from 2.85 % to 1.46 %. Every read of the interval flushes
/// first.
#[derive(Debug, Clone)]
pub struct Recorder {
    /// Tag in the interval log and file stem of the .hgrm.
    pub tag: String,
    /// Every interval folded so far.
    pub total: Histogram<u64>,
    /// Since the last interval was written (and `pending`).
    interval: Histogram<u64>,
    /// Values not in `interval` yet: (value, the expected interval of the
    /// coordinated-omission correction, or 0 for none) [ns].
    pending: Vec<(u64, u64)>,
}

impl Recorder {
    /// An empty recorder.
    #[must_use]
    pub fn new(tag: impl Into<String>) -> Self {
        Self {
            tag: tag.into(),
            total: new_histogram(),
            interval: new_histogram(),
            pending: Vec::with_capacity(PENDING),
        }
    }

    /// Record a value [ns] (clamped to the histogram's range).
    pub fn record(&mut self, ns: u64) {
        self.hold(ns, 0);
    }

    /// Record a value [ns] with coordinated-omission correction for the
    /// expected interval between samples [ns].
    pub fn record_correct(&mut self, ns: u64, expected_interval_ns: u64) {
        self.hold(ns, expected_interval_ns.max(1));
    }

    fn hold(&mut self, ns: u64, expected_interval_ns: u64) {
        self.pending.push((ns, expected_interval_ns));
        if self.pending.len() == PENDING {
            self.flush();
        }
    }

    /// Put the values held into the interval.
    pub fn flush(&mut self) {
        for (ns, every_ns) in self.pending.drain(..) {
            let v = ns.clamp(1, self.interval.high());
            if every_ns == 0 {
                let _ = self.interval.record(v);
            } else {
                let _ = self.interval.record_correct(v, every_ns);
            }
        }
    }

    /// [`Self::flush`] if half the list is taken: the plant calls it where
    /// a tick has time to spare, so that a full list is rarely flushed
    /// inside a collection.
    pub fn flush_if_half_full(&mut self) {
        if self.pending.len() >= PENDING / 2 {
            self.flush();
        }
    }

    /// The current interval, every value recorded so far in it.
    pub fn interval(&mut self) -> &Histogram<u64> {
        self.flush();
        &self.interval
    }

    /// Swap the current interval (every value recorded so far) with
    /// `other`, which becomes the current interval.
    pub fn swap_interval(&mut self, other: &mut Histogram<u64>) {
        self.flush();
        std::mem::swap(&mut self.interval, other);
    }

    /// Fold the current interval into the total and start a new one.
    pub fn fold(&mut self) {
        self.flush();
        if !self.interval.is_empty() {
            let _ = self.total.add(&self.interval);
            self.interval.reset();
        }
    }
}

/// Writes `latency.hlog` as the run goes: a header, then one interval per
/// recorder per call of [`HlogWriter::interval`].
pub struct HlogWriter<W: Write> {
    out: W,
    serializer: V2DeflateSerializer,
    start: SystemTime,
}

impl<W: Write> HlogWriter<W> {
    /// Write the header (format version 1.3, start and base time).
    ///
    /// # Errors
    /// IO errors.
    pub fn new(mut out: W, start: SystemTime, comment: &str, interval_s: f64) -> std::io::Result<Self> {
        writeln!(out, "#[{comment}]")?;
        writeln!(out, "#[Histogram log format version 1.3]")?;
        writeln!(out, "#[Values in ns; one interval per histogram every {interval_s} s; tags name the histograms]")?;
        let mut serializer = V2DeflateSerializer::new();
        IntervalLogWriterBuilder::new()
            .with_start_time(start)
            .with_base_time(start)
            .begin_log_with(&mut out, &mut serializer)?;
        writeln!(out, "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"")?;
        Ok(Self { out, serializer, start })
    }

    /// Write one interval per (tag, histogram) for the interval that
    /// started at `from` and lasted `len`, then reset the histograms.
    ///
    /// # Errors
    /// IO or serialization errors.
    pub fn interval_hists(
        &mut self,
        tags: &[String],
        hists: &mut [Histogram<u64>],
        from: SystemTime,
        len: Duration,
    ) -> std::io::Result<()> {
        let start = from.duration_since(self.start).unwrap_or_default();
        for (tag, h) in tags.iter().zip(hists.iter_mut()) {
            let mut w = IntervalLogWriterBuilder::new()
                .begin_log_with(&mut self.out, &mut self.serializer)
                .map_err(std::io::Error::other)?;
            w.write_histogram(h, start, len, Tag::new(tag)).map_err(|e| std::io::Error::other(format!("{e:?}")))?;
            h.reset();
        }
        self.out.flush()
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// HdrHistogram's percentile-distribution text format (the `.hgrm` of
/// `outputPercentileDistribution`), values in µs.
#[must_use]
pub fn hgrm(h: &Histogram<u64>) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "{:>12} {:>14} {:>10} {:>14}\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
    let mut total = 0u64;
    if !h.is_empty() {
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let p = v.quantile_iterated_to();
            let value_us = v.value_iterated_to() as f64 / 1e3;
            if p < 1.0 {
                let _ = writeln!(s, "{value_us:>12.3} {p:>14.12} {total:>10} {:>14.2}", 1.0 / (1.0 - p));
            } else {
                let _ = writeln!(s, "{value_us:>12.3} {p:>14.12} {total:>10}");
            }
        }
    }
    let (mean, sd, max) =
        if h.is_empty() { (0.0, 0.0, 0.0) } else { (h.mean() / 1e3, h.stdev() / 1e3, h.max() as f64 / 1e3) };
    let _ = writeln!(s, "#[Mean    = {mean:>12.3}, StdDeviation   = {sd:>12.3}]");
    let _ = writeln!(s, "#[Max     = {max:>12.3}, Total count    = {:>12}]", h.len());
    let _ = writeln!(s, "#[Buckets = {:>12}, SubBuckets     = {:>12}]", h.buckets(), h.distinct_values());
    s
}

/// Standard base64 (as in interval logs) to bytes.
#[must_use]
pub fn base64_decode(s: &str) -> Vec<u8> {
    let table = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let bytes: Vec<u8> = s.bytes().filter(|c| *c != b'=').collect();
    let mut out = Vec::new();
    for chunk in bytes.chunks(4) {
        let mut acc = 0u32;
        for (k, c) in chunk.iter().enumerate() {
            acc |= u32::from(table(*c)) << (18 - 6 * k);
        }
        for k in 0..chunk.len().saturating_sub(1) {
            out.push((acc >> (16 - 8 * k)) as u8);
        }
    }
    out
}

/// The sum of every interval tagged `tag` in an interval log.
#[must_use]
pub fn histogram_from_hlog(log: &[u8], tag: &str) -> Histogram<u64> {
    use hdrhistogram::serialization::Deserializer;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let mut total = new_histogram();
    let mut de = Deserializer::new();
    for e in IntervalLogIterator::new(log) {
        if let Ok(LogEntry::Interval(h)) = e
            && h.tag().is_some_and(|t| t.as_str() == tag)
        {
            let raw = base64_decode(h.encoded_histogram());
            if let Ok(hist) = de.deserialize::<u64, _>(&mut raw.as_slice()) {
                let _ = total.add(&hist);
            }
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdrhistogram::serialization::Deserializer;
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};

    #[test]
    fn percentiles_and_coordinated_omission() {
        let mut r = Recorder::new("x");
        for v in 1..=1000u64 {
            r.record(v * 1000);
        }
        assert!(r.total.is_empty(), "a value goes into the interval only");
        r.fold();
        assert!(r.interval().is_empty());
        let p = Percentiles::of(&r.total);
        assert_eq!(p.count, 1000);
        assert!((p.p50_us - 500.0).abs() <= 1.0 && (p.max_us - 1000.0).abs() <= 1.0);
        let mut c = Recorder::new("y");
        c.record_correct(10_000_000, 1_000_000); // one 10 ms stall at a 1 ms interval
        c.fold();
        assert_eq!(c.total.len(), 10);
    }

    #[test]
    fn values_held_before_the_interval_are_all_in_it_whenever_it_is_read() {
        let mut r = Recorder::new("x");
        let mut want = new_histogram();
        for v in 0..(3 * PENDING as u64 + 5) {
            if v % 3 == 0 {
                r.record_correct(v * 700_000, 1_000_000);
                want.record_correct((v * 700_000).max(1), 1_000_000).unwrap();
            } else {
                r.record(v * 1_000);
                want.record((v * 1_000).max(1)).unwrap();
            }
            if v % 40 == 0 {
                r.flush_if_half_full();
            }
        }
        r.record(u64::MAX);
        want.record(want.high()).unwrap();
        assert!(r.pending.len() < PENDING, "a full list is flushed at once");
        assert_eq!(*r.interval(), want, "the interval holds every value, corrected as asked, at once");
        let mut other = new_histogram();
        r.record(5);
        r.swap_interval(&mut other);
        want.record(5).unwrap();
        assert_eq!((other, r.interval().len()), (want.clone(), 0), "a swap takes the values held too");
        r.record(9);
        r.fold();
        assert_eq!((r.total.len(), r.interval().len()), (1, 0), "a fold too");
    }

    #[test]
    fn hlog_round_trips_with_tags() {
        let mut a = Recorder::new("round_trip");
        let mut b = Recorder::new("tick_lateness");
        a.record(120_000);
        b.record(30_000);
        let t0 = SystemTime::UNIX_EPOCH + Duration::from_secs(1_700_000_000);
        let mut w = HlogWriter::new(Vec::new(), t0, "test", 1.0).unwrap();
        let tags = [a.tag.clone(), b.tag.clone()];
        w.interval_hists(&tags, &mut [a.interval().clone(), b.interval().clone()], t0, Duration::from_secs(1)).unwrap();
        a.fold();
        b.fold();
        a.record(130_000);
        let next = t0 + Duration::from_secs(1);
        w.interval_hists(&tags, &mut [a.interval().clone(), b.interval().clone()], next, Duration::from_secs(1))
            .unwrap();
        a.fold();
        let bytes = w.into_inner();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(text.contains("#[Histogram log format version 1.3]"));
        let mut tags = Vec::new();
        let mut counts = Vec::new();
        for e in IntervalLogIterator::new(&bytes) {
            if let Ok(LogEntry::Interval(h)) = e {
                tags.push(h.tag().unwrap().as_str().to_string());
                let raw = base64_decode(h.encoded_histogram());
                let hist: Histogram<u64> = Deserializer::new().deserialize(&mut raw.as_slice()).unwrap();
                counts.push(hist.len());
            }
        }
        assert_eq!(tags, vec!["round_trip", "tick_lateness", "round_trip", "tick_lateness"]);
        assert_eq!(counts, vec![1, 1, 1, 0]);
        assert_eq!(a.total.len(), 2);
        assert_eq!(histogram_from_hlog(&bytes, "round_trip").len(), 2);
        assert_eq!(histogram_from_hlog(&bytes, "tick_lateness").len(), 1);
    }

    #[test]
    fn hgrm_has_running_totals_and_footer() {
        let mut r = Recorder::new("x");
        for v in 1..=100u64 {
            r.record(v * 1000);
        }
        r.fold();
        let text = hgrm(&r.total);
        assert!(text.contains("#[Max     ="));
        let last_total: u64 = text
            .lines()
            .rfind(|l| l.split_whitespace().next().is_some_and(|c| c.parse::<f64>().is_ok()))
            .and_then(|l| l.split_whitespace().nth(2))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(last_total, 100);
    }
}
