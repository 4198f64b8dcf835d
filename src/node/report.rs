//! The plant's measurements and its reports: the histograms of the loop
//! ([`Meas`]) and, once a report period, an interval of them on its way to
//! the writer thread ([`Reporter`]: latency.hlog, intervals.csv, the status
//! line), so that a tick never allocates, compresses or writes a log.

use crate::measure::{HlogWriter, Percentiles, Recorder, new_histogram};
use crate::runfolder::{IntervalCounts, create, write_interval_row};
use crate::tick::Counts;
use hdrhistogram::Histogram;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// The plant's histograms [ns].
#[derive(Debug)]
pub struct Meas {
    /// State published → all controls seen, uncensored (every tick whose
    /// controls all came).
    pub round_trip: Recorder,
    /// The same, coordinated-omission corrected (realtime).
    pub round_trip_co: Recorder,
    /// Complete ticks only.
    pub round_trip_complete: Recorder,
    /// Complete ticks only, coordinated-omission corrected (realtime).
    pub round_trip_complete_co: Recorder,
    /// State published → this sail's control in.
    pub per_sail: Vec<Recorder>,
    /// Sail receive − plant publish.
    pub one_way: Recorder,
    /// The sails' compute time.
    pub compute: Recorder,
    /// Timer wake − scheduled tick (realtime).
    pub lateness: Recorder,
}

impl Meas {
    /// Empty histograms for n sails.
    #[must_use]
    pub fn new(n: usize) -> Self {
        Self {
            round_trip: Recorder::new("round_trip"),
            round_trip_co: Recorder::new("round_trip_co_corrected"),
            round_trip_complete: Recorder::new("round_trip_complete"),
            round_trip_complete_co: Recorder::new("round_trip_complete_co_corrected"),
            per_sail: (0..n).map(|i| Recorder::new(format!("round_trip_sail{i}"))).collect(),
            one_way: Recorder::new("state_one_way"),
            compute: Recorder::new("sail_compute"),
            lateness: Recorder::new("tick_lateness"),
        }
    }

    /// Move every interval histogram into `dst` (same order as
    /// [`Self::all`]) and start the intervals anew with `dst`'s, which the
    /// writer thread has emptied. A swap per histogram: copying or resetting
    /// one (55,000 buckets, 440 kB) on the tick thread took long enough to
    /// make the report tick late.
    fn snapshot_into(&mut self, dst: &mut [Histogram<u64>]) {
        for (d, r) in dst.iter_mut().zip(self.all()) {
            r.swap_interval(d);
        }
    }

    /// Put the values every recorder holds into its interval where half
    /// its list is taken ([`Recorder::flush_if_half_full`]).
    pub fn flush_half_full(&mut self) {
        self.all().for_each(Recorder::flush_if_half_full);
    }

    /// Every recorder: round trip first (the writer thread relies on it).
    pub fn all(&mut self) -> impl Iterator<Item = &mut Recorder> {
        [
            &mut self.round_trip,
            &mut self.one_way,
            &mut self.compute,
            &mut self.lateness,
            &mut self.round_trip_co,
            &mut self.round_trip_complete,
            &mut self.round_trip_complete_co,
        ]
        .into_iter()
        .chain(self.per_sail.iter_mut())
    }

    /// The whole run's percentiles of one recorder.
    #[must_use]
    pub fn percentiles(r: &Recorder) -> Percentiles {
        Percentiles::of(&r.total)
    }
}

/// One report period of interval histograms, and the counts at its end.
struct Snapshot {
    hists: Vec<Histogram<u64>>,
    from: SystemTime,
    len: Duration,
    /// Seconds since the tick loop started, at the end of the interval.
    t_s: f64,
    /// Cumulative counts at the end of the interval.
    at: IntervalCounts,
}

/// What the writer thread ends with: the run's totals (in [`Meas::all`]'s
/// order) and its first error.
type WriterEnd = (Vec<Histogram<u64>>, std::io::Result<()>);

/// The report side of the plant: a pool of preallocated snapshots and the
/// thread that writes them.
pub struct Reporter {
    full_tx: Option<crossbeam_channel::Sender<Snapshot>>,
    free_rx: crossbeam_channel::Receiver<Snapshot>,
    thread: Option<std::thread::JoinHandle<WriterEnd>>,
    report_ns: u64,
    last_report_ns: u64,
    last_interval_ns: u64,
    last_interval_wall: SystemTime,
    loop_start_ns: u64,
}

impl Reporter {
    /// Create latency.hlog and intervals.csv in `dir` and start the writer
    /// thread, scheduled as `writer`. `start_wall`: the wall time of the
    /// log's start; `now_ns`, the loop clock's now; a report every
    /// `report_every_s`.
    ///
    /// # Errors
    /// When a file cannot be created.
    pub fn start(
        dir: &Path,
        run: &str,
        meas: &mut Meas,
        report_every_s: f64,
        status: Option<u64>,
        (start_wall, now_ns): (SystemTime, u64),
        writer: crate::rt::WriterClass,
    ) -> Result<Self, crate::runfolder::FileError> {
        let fe = |what: &str| {
            let what = what.to_string();
            move |source| crate::runfolder::FileError { what, source }
        };
        let mut hlog =
            HlogWriter::new(create(dir, "latency.hlog")?, start_wall, &format!("sailtow run {run}"), report_every_s)
                .map_err(fe("cannot write latency.hlog"))?;
        let mut intervals = create(dir, "intervals.csv")?;
        {
            use std::io::Write;
            writeln!(intervals, "{}", crate::runfolder::INTERVALS_HEADER).map_err(fe("intervals.csv"))?;
        }
        let tags: Vec<String> = meas.all().map(|r| r.tag.clone()).collect();
        let (full_tx, full_rx) = crossbeam_channel::bounded::<Snapshot>(4);
        let (free_tx, free_rx) = crossbeam_channel::bounded::<Snapshot>(4);
        for _ in 0..4 {
            let _ = free_tx.send(Snapshot {
                hists: (0..tags.len()).map(|_| new_histogram()).collect(),
                from: start_wall,
                len: Duration::ZERO,
                t_s: 0.0,
                at: IntervalCounts::default(),
            });
        }
        // The writer folds each interval into the run's totals (the tick
        // thread records a value once), shows the round trip so far on the
        // status line, and empties every histogram before the snapshot
        // goes back.
        let thread = std::thread::spawn(move || -> WriterEnd {
            // Compressing the interval log is a burst of CPU once a report
            // period: realtime, off the CPUs the loop needs; lockstep,
            // time-shared (WriterClass says why).
            writer.apply();
            let mut result = Ok(());
            let mut prev = IntervalCounts::default();
            let mut totals: Vec<Histogram<u64>> = (0..tags.len()).map(|_| new_histogram()).collect();
            for mut snap in full_rx {
                if let Some(rtt) = snap.hists.first()
                    && result.is_ok()
                {
                    let q = |x: f64| rtt.value_at_quantile(x) as f64 / 1e3;
                    let p = (!rtt.is_empty()).then(|| (q(0.5), q(0.99), rtt.max() as f64 / 1e3));
                    result = write_interval_row(&mut intervals, snap.t_s, snap.len.as_secs_f64(), &snap.at, &prev, p)
                        .map_err(|e| std::io::Error::other(format!("intervals.csv: {e}")));
                }
                for (t, h) in totals.iter_mut().zip(&snap.hists) {
                    let _ = t.add(h);
                }
                prev = snap.at;
                if let (Some(planned), Some(rtt_so_far)) = (status, totals.first()) {
                    print_status(&snap, planned, rtt_so_far);
                }
                if result.is_ok() {
                    result = hlog.interval_hists(&tags, &mut snap.hists, snap.from, snap.len);
                }
                for h in snap.hists.iter_mut().filter(|h| !h.is_empty()) {
                    h.reset();
                }
                let _ = free_tx.send(snap);
            }
            if status.is_some() {
                eprintln!();
            }
            (totals, result)
        });
        Ok(Self {
            full_tx: Some(full_tx),
            free_rx,
            thread: Some(thread),
            report_ns: ((report_every_s * 1e9).round() as u64).max(1),
            last_report_ns: now_ns,
            last_interval_ns: now_ns,
            last_interval_wall: start_wall,
            loop_start_ns: now_ns,
        })
    }

    /// When the tick loop started on the loop's clock [ns].
    #[must_use]
    pub fn loop_start_ns(&self) -> u64 {
        self.loop_start_ns
    }

    /// After a tick: whether a report period has passed; if so, the
    /// interval goes to the writer (unless it is behind: the interval then
    /// goes on into the next period).
    pub fn tick(&mut self, now_ns: u64, wall: impl FnOnce() -> SystemTime, meas: &mut Meas, c: &Counts) -> bool {
        if now_ns - self.last_report_ns < self.report_ns {
            return false;
        }
        self.last_report_ns = now_ns;
        if let Ok(snap) = self.free_rx.try_recv() {
            self.send(snap, now_ns, meas, c);
            self.last_interval_ns = now_ns;
            self.last_interval_wall = wall();
        }
        true
    }

    fn send(&mut self, mut snap: Snapshot, now_ns: u64, meas: &mut Meas, c: &Counts) {
        meas.snapshot_into(&mut snap.hists);
        snap.from = self.last_interval_wall;
        snap.len = Duration::from_nanos(now_ns - self.last_interval_ns);
        snap.t_s = (now_ns - self.loop_start_ns) as f64 / 1e9;
        snap.at = IntervalCounts::of(c);
        if let Some(tx) = &self.full_tx {
            let _ = tx.send(snap);
        }
    }

    /// The last interval, then wait for the writer to finish; `meas`'s
    /// totals are then the whole run's (an interval the writer never got is
    /// folded in here).
    ///
    /// # Errors
    /// The writer's first error (latency.hlog or intervals.csv).
    pub fn finish(mut self, now_ns: u64, meas: &mut Meas, c: &Counts) -> Result<(), crate::runfolder::FileError> {
        if let Ok(snap) = self.free_rx.recv_timeout(Duration::from_secs(10)) {
            self.send(snap, now_ns, meas, c);
        }
        self.full_tx = None;
        let fe = |source| crate::runfolder::FileError { what: "latency.hlog".into(), source };
        let result = match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok((totals, r))) => {
                for (rec, t) in meas.all().zip(totals) {
                    rec.total = t;
                }
                r.map_err(fe)
            }
            Some(Err(_)) => Err(fe(std::io::Error::other("writer thread panicked"))),
            None => Ok(()),
        };
        for rec in meas.all() {
            rec.fold();
        }
        result
    }
}

/// The status line (stderr, rewritten in place), on the writer thread.
fn print_status(snap: &Snapshot, ticks_planned: u64, rtt_so_far: &Histogram<u64>) {
    let p = Percentiles::of(rtt_so_far);
    eprint!(
        "\rtick {}/{ticks_planned}  {:.0} ticks/s  rtt p50 {:.1} µs p99 {:.1} µs  late {} missed {}   ",
        snap.at.ticks,
        snap.at.ticks as f64 / snap.t_s.max(1e-9),
        p.p50_us,
        p.p99_us,
        snap.at.late,
        snap.at.missed
    );
}
