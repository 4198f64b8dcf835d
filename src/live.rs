//! The live view: `--live ADDR` on `sim`, `run` and `soak` serves the
//! run's channels over the Foxglove WebSocket protocol
//! (the crate `foxglove` 0.30's server; subprotocol `foxglove.sdk.v1`,
//! the current name of `foxglove.websocket.v1` with the same messages: a
//! client that offers only the old name gets HTTP 400), for Foxglove's
//! "Open connection" or any client of that protocol
//! (examples/python/live_client.py is one).
//!
//! **What it serves.** The topics, schemas and messages of run.mcap
//! ([`crate::recording`]), made by the same [`Decoder`] from the same
//! run-folder files, read as they grow: the live view shows what is being
//! recorded, nothing else. `/supervision` comes straight from the
//! orchestrator (its rows reach supervision.csv only at the end), and
//! `/latency/histogram` once the run is over (the plant writes its
//! `.hgrm` files as it ends). A topic is advertised when its file
//! appears; while a connected client has not subscribed to it yet, its
//! messages wait for it (the advertisement and the subscription take a
//! round trip, behind whatever the client has not read yet), and once the
//! run is over for up to [`SUBSCRIBE_HOLD_MS`]: without that, a channel
//! advertised in the period its few messages go out, as the histograms and
//! `/supervision` are, reaches no one.
//!
//! **Off the tick thread.** It runs in the process that started the run
//! (the orchestrator of `run`/`soak`, `sailtow sim` itself), in a thread
//! of its own and one tokio worker: the plant and the sails are other
//! processes and do not know it exists. It reads the files the plant
//! writes anyway, so a client never reaches the loop: watching costs the
//! loop the CPU this thread and the client take from the cores the loop
//! runs on (measured in the README, "A live view").
//!
//! **Throttled.** Every period of 1/[`LIVE_RATE_HZ`] s at most one
//! message per channel goes out: for the state, control and pose topics
//! the newest (the ones it replaces are counted `superseded`); for
//! events, faults, supervision and latency intervals the oldest waiting,
//! with at most [`BACKLOG`] waiting per channel (older ones are counted
//! `dropped`). What each channel published is in live.json in the run
//! folder.
//!
//! **How current.** A row is served once its writer has flushed it: with
//! `--live`, the orchestrator has the plant flush its files every
//! [`FLUSH_EVERY_S`] (a write of what its buffers hold, on the tick thread;
//! without `--live`, when an 8 KiB buffer fills and every report period).
//! `sailtow sim` is not paced, and its rows come as its buffers fill.
//!
//! **Times.** As in run.mcap: the log time is simulated time for the
//! plant's quantities and the wall time from the run's start for
//! supervision and intervals, in ns from that origin (not since the Unix
//! epoch).

use crate::orchestrate::SupervisionEvent;
use crate::recording::{Decoder, Message, RecordingError, Source, TopicCounts};
use anyhow::Context as _;
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::Read;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Messages per second per channel, at most.
pub const LIVE_RATE_HZ: f64 = 60.0;

/// How many messages of an event-like channel wait at most (1 s of them).
pub const BACKLOG: usize = 60;

/// How often the plant flushes its run-folder files while a live view
/// reads them [s] (`sailtow-plant --flush-every-s`): the live view's
/// state is at most this old.
pub const FLUSH_EVERY_S: f64 = 0.05;

/// The file the live view's counts are written to.
pub const LIVE_FILE: &str = "live.json";

/// Once the run is over, how long a channel that a connected client has not
/// subscribed to yet keeps its messages for it, in ms (during the run they
/// wait for it, at most [`BACKLOG`] of an event-like channel).
pub const SUBSCRIBE_HOLD_MS: u64 = 3000;

/// `--live ADDR`: an IP address and a port (0: any free one). The server
/// listens only there: 127.0.0.1 for this machine alone, an interface's
/// address to let others in (there is no authentication).
///
/// # Errors
/// Anything that is not an IP address with a port, in words.
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    s.parse().map_err(|_| {
        format!("must be an IP address and a port, e.g. 127.0.0.1:8765 or [::1]:8765 (port 0: any free one), got {s}")
    })
}

/// What the live view did, per channel (live.json).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LiveReport {
    /// Where it listened.
    pub url: String,
    /// The rate limit per channel [Hz].
    pub rate_hz: f64,
    /// The most clients connected at once.
    pub clients_max: usize,
    /// Messages published, per topic (a client subscribed then received each).
    pub published: TopicCounts,
    /// Newer rows that replaced a state, control or pose message before
    /// it went out, per topic.
    pub superseded: TopicCounts,
    /// Event-like messages dropped because [`BACKLOG`] were waiting.
    pub dropped: TopicCounts,
    /// Rows read from the run folder, per file.
    pub rows_read: BTreeMap<String, u64>,
    /// A file the live view stopped reading, and why.
    pub errors: Vec<String>,
}

/// The live view of a run, serving until [`Live::finish`].
pub struct Live {
    stop: Arc<AtomicBool>,
    clients: Arc<AtomicUsize>,
    tap: crossbeam_channel::Sender<SupervisionEvent>,
    thread: Option<std::thread::JoinHandle<LiveReport>>,
    url: String,
    dir: PathBuf,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live").field("url", &self.url).finish_non_exhaustive()
    }
}

/// The lines a growing file has gained: whole lines only (a row being
/// written stays until its newline comes), its header skipped.
struct Tail {
    path: PathBuf,
    file: Option<File>,
    pending: Vec<u8>,
    /// Lines seen so far (1 is the header).
    line: usize,
    /// Stopped after an error.
    dead: bool,
    /// Its topics are advertised (once the file is there).
    advertised: bool,
}

impl Tail {
    fn new(path: PathBuf) -> Self {
        Self { path, file: None, pending: Vec::with_capacity(1 << 16), line: 0, dead: false, advertised: false }
    }

    /// The new whole lines, numbered; None: the file is not there (yet).
    fn read(&mut self) -> std::io::Result<Option<Vec<(usize, String)>>> {
        if self.file.is_none() {
            match File::open(&self.path) {
                Ok(f) => self.file = Some(f),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
                Err(e) => return Err(e),
            }
        }
        let Some(f) = self.file.as_mut() else { return Ok(None) };
        f.read_to_end(&mut self.pending)?;
        let Some(end) = self.pending.iter().rposition(|b| *b == b'\n') else { return Ok(Some(Vec::new())) };
        let whole: Vec<u8> = self.pending.drain(..=end).collect();
        let mut out = Vec::new();
        for l in String::from_utf8_lossy(&whole).lines() {
            self.line += 1;
            if self.line > 1 && !l.is_empty() {
                out.push((self.line, l.to_string()));
            }
        }
        Ok(Some(out))
    }
}

/// The channels of the server, one per topic, made when first needed.
struct Channels {
    ctx: Arc<foxglove::Context>,
    by_topic: BTreeMap<String, Arc<foxglove::RawChannel>>,
    /// The server's runtime, where a channel is made (None: here).
    runtime: Option<tokio::runtime::Handle>,
}

impl Channels {
    fn advertise(&mut self, topics: Vec<(String, serde_json::Value)>) -> anyhow::Result<()> {
        for (topic, schema) in topics {
            if self.by_topic.contains_key(&topic) {
                continue;
            }
            let name = schema["title"].as_str().unwrap_or(&topic).to_string();
            let data = serde_json::to_vec(&schema)?;
            let (ctx, t) = (self.ctx.clone(), topic.clone());
            let build = move || {
                ctx.channel_builder(t)
                    .message_encoding("json")
                    .schema(foxglove::Schema::new(name, "jsonschema", data))
                    .build_raw()
            };
            // foxglove 0.30.3 queues a channel's advertisement to a client
            // before it enters that client's channel map, and refuses a
            // subscription to a channel not in the map ("Unknown channel
            // ID"). Made on this thread, a client that subscribes in that
            // gap never gets the channel; made on the server's one worker
            // thread, it is done before the subscription is read.
            let made = match &self.runtime {
                None => build(),
                Some(rt) => {
                    let (tx, rx) = std::sync::mpsc::sync_channel(1);
                    rt.spawn(async move {
                        let _ = tx.send(build());
                    });
                    rx.recv().map_err(|_| anyhow::anyhow!("the live view's runtime is gone"))?
                }
            };
            let ch = made.with_context(|| format!("live view: cannot advertise {topic}"))?;
            self.by_topic.insert(topic, ch);
        }
        Ok(())
    }
}

/// What waits to go out on one channel.
#[derive(Default)]
struct Waiting {
    /// State-like: the newest message.
    newest: Option<Message>,
    /// Event-like: the oldest first.
    queue: VecDeque<Message>,
}

/// Whether a topic's messages replace each other (state, control, poses)
/// or each counts (events, faults, supervision, intervals).
fn state_like(topic: &str) -> bool {
    topic.starts_with("/sail/") || topic == "/formation/poses"
}

/// A decoder's messages, collected into `out`.
fn into(out: &mut Vec<Message>) -> impl FnMut(Message) -> Result<(), RecordingError> + '_ {
    |m| {
        out.push(m);
        Ok(())
    }
}

/// The serving thread's state.
struct Server {
    dir: PathBuf,
    sails: usize,
    dec: Decoder,
    tails: Vec<(Source, Tail)>,
    channels: Channels,
    waiting: BTreeMap<String, Waiting>,
    report: LiveReport,
    tap: crossbeam_channel::Receiver<SupervisionEvent>,
    supervision_line: usize,
}

impl Server {
    fn new(
        dir: &Path,
        sails: usize,
        dt_s: f64,
        ctx: Arc<foxglove::Context>,
        tap: crossbeam_channel::Receiver<SupervisionEvent>,
        url: String,
        runtime: Option<tokio::runtime::Handle>,
    ) -> Self {
        Self {
            dir: dir.to_path_buf(),
            sails,
            dec: Decoder::new(sails, dt_s),
            tails: Source::ALL
                .iter()
                .filter(|s| **s != Source::Supervision)
                .map(|s| (*s, Tail::new(dir.join(s.file()))))
                .collect(),
            channels: Channels { ctx, by_topic: BTreeMap::new(), runtime },
            waiting: BTreeMap::new(),
            report: LiveReport { url, rate_hz: LIVE_RATE_HZ, ..LiveReport::default() },
            tap,
            supervision_line: 0,
        }
    }

    /// Read what the files gained and what the orchestrator said; queue it.
    fn gather(&mut self) {
        let mut new: Vec<Message> = Vec::new();
        for (src, tail) in &mut self.tails {
            if tail.dead {
                continue;
            }
            let lines = match tail.read() {
                Ok(Some(l)) => l,
                Ok(None) => continue,
                Err(e) => {
                    tail.dead = true;
                    self.report.errors.push(format!("{}: {e}", tail.path.display()));
                    continue;
                }
            };
            if !tail.advertised {
                tail.advertised = true;
                if let Err(e) = self.channels.advertise(src.topics(self.sails)) {
                    self.report.errors.push(format!("{e:#}"));
                }
            }
            *self.report.rows_read.entry(src.file().to_string()).or_default() += lines.len() as u64;
            for (no, l) in &lines {
                if let Err(e) = self.dec.row(*src, &tail.path, *no, l, false, &mut into(&mut new)) {
                    tail.dead = true;
                    self.report.errors.push(format!("{e}; {} is no longer served", src.file()));
                    break;
                }
            }
        }
        while let Ok(e) = self.tap.try_recv() {
            if self.supervision_line == 0 {
                self.supervision_line = 1;
                if let Err(e) = self.channels.advertise(Source::Supervision.topics(self.sails)) {
                    self.report.errors.push(format!("{e:#}"));
                }
            }
            self.supervision_line += 1;
            let l = crate::finish::supervision_row(&e);
            let path = self.dir.join(Source::Supervision.file());
            let mut emit = into(&mut new);
            if let Err(err) =
                self.dec.row(Source::Supervision, &path, self.supervision_line, l.trim_end(), false, &mut emit)
            {
                self.report.errors.push(err.to_string());
            }
        }
        self.queue(new);
    }

    /// Once the run is over: the last instant's poses, and the whole-run
    /// histograms (`.hgrm`, written by the plant as it ends).
    fn end(&mut self) {
        let mut new: Vec<Message> = Vec::new();
        let _ = self.dec.end(&mut into(&mut new));
        match crate::recording::histogram_messages(&self.dir) {
            Ok(h) if !h.is_empty() => {
                if let Err(e) = self.channels.advertise(vec![crate::recording::histogram_topic()]) {
                    self.report.errors.push(format!("{e:#}"));
                }
                new.extend(h);
            }
            Ok(_) => {}
            Err(e) => self.report.errors.push(e.to_string()),
        }
        self.queue(new);
    }

    fn queue(&mut self, new: Vec<Message>) {
        for m in new {
            let w = self.waiting.entry(m.topic.clone()).or_default();
            if state_like(&m.topic) {
                let topic = m.topic.clone();
                if w.newest.replace(m).is_some() {
                    *self.report.superseded.entry(topic).or_default() += 1;
                }
            } else {
                if w.queue.len() >= BACKLOG {
                    w.queue.pop_front();
                    *self.report.dropped.entry(m.topic.clone()).or_default() += 1;
                }
                w.queue.push_back(m);
            }
        }
    }

    /// One period's messages: at most one per channel. With `hold`, a
    /// channel no client has subscribed to keeps its messages.
    fn send(&mut self, hold: bool) {
        for (topic, w) in &mut self.waiting {
            let Some(ch) = self.channels.by_topic.get(topic) else { continue };
            if hold && !ch.has_sinks() {
                continue;
            }
            let m = if state_like(topic) { w.newest.take() } else { w.queue.pop_front() };
            let Some(m) = m else { continue };
            let Ok(bytes) = serde_json::to_vec(&m.json) else { continue };
            ch.log_with_meta(&bytes, foxglove::PartialMetadata { log_time: Some(m.time_ns) });
            *self.report.published.entry(topic.clone()).or_default() += 1;
        }
    }

    fn idle(&self) -> bool {
        self.waiting.values().all(|w| w.newest.is_none() && w.queue.is_empty())
    }
}

impl Live {
    /// Start serving run folder `dir` (of `sails` sails, a tick of `dt_s`)
    /// on `addr`; with `wait_s > 0`, return only once a client has
    /// connected, or after `wait_s` seconds (saying so on standard error).
    ///
    /// # Errors
    /// The address cannot be listened on (in use, not this machine's).
    pub fn start(addr: SocketAddr, dir: &Path, sails: usize, dt_s: f64, wait_s: f64) -> anyhow::Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1) // one: channels are made on it (Channels::advertise)
            .thread_name("sailtow-live")
            .enable_all()
            .build()
            .context("live view: cannot start its runtime")?;
        let ctx = foxglove::Context::new();
        let handle = ctx
            .websocket_server()
            .name("sailtow")
            .bind(addr.ip().to_string(), addr.port())
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| crate::load::BadScenario(format!("--live {addr}: cannot listen there: {e}")))?;
        let bound = SocketAddr::new(addr.ip(), handle.port());
        let url = format!("ws://{bound}");
        eprintln!("live: serving {url} (Foxglove: Open connection → Foxglove WebSocket → {url})");
        let stop = Arc::new(AtomicBool::new(false));
        let (tap, rx) = crossbeam_channel::unbounded();
        let mut server = Server::new(dir, sails, dt_s, ctx, rx, url.clone(), Some(runtime.handle().clone()));
        let flag = stop.clone();
        let clients = Arc::new(AtomicUsize::new(0));
        let seen = clients.clone();
        let thread = std::thread::Builder::new()
            .name("sailtow-live".into())
            .spawn(move || {
                let period_ms = (1000.0 / LIVE_RATE_HZ).round() as u64;
                let clock = crate::clock::Stopwatch::start();
                let mut next_ms = 0;
                let mut ended_ms: Option<u64> = None;
                loop {
                    let stopping = flag.load(Ordering::Acquire);
                    server.gather();
                    let now_ms = clock.elapsed_ns() / 1_000_000;
                    if stopping && ended_ms.is_none() {
                        ended_ms = Some(now_ms);
                        server.end();
                    }
                    let n = handle.client_count();
                    server.send(n > 0 && ended_ms.is_none_or(|t| now_ms < t + SUBSCRIBE_HOLD_MS));
                    seen.store(n, Ordering::Release);
                    server.report.clients_max = server.report.clients_max.max(n);
                    if stopping && server.idle() {
                        break;
                    }
                    // The next period starts a period after this one, or
                    // now if this one overran: never two in a row to catch
                    // up, so no channel goes above the rate.
                    let now_ms = clock.elapsed_ns() / 1_000_000;
                    next_ms = (next_ms + period_ms).max(now_ms);
                    crate::clock::sleep_ms(next_ms - now_ms);
                }
                // What was logged goes out before the connections close.
                crate::clock::sleep_ms(200);
                handle.stop().wait_blocking();
                drop(runtime);
                server.report
            })
            .context("live view: cannot start its thread")?;
        let live = Self { stop, clients, tap, thread: Some(thread), url, dir: dir.to_path_buf() };
        if wait_s > 0.0 {
            live.wait_for_client(wait_s);
        }
        Ok(live)
    }

    fn wait_for_client(&self, wait_s: f64) {
        let clock = crate::clock::Stopwatch::start();
        eprintln!("live: waiting up to {wait_s} s for a client before the run starts");
        while clock.elapsed_s() < wait_s {
            if self.clients() > 0 {
                return;
            }
            crate::clock::sleep_ms(20);
        }
        eprintln!("live: no client after {wait_s} s; starting anyway");
    }

    /// The clients connected now (as the serving thread last saw).
    #[must_use]
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Acquire)
    }

    /// Where it serves.
    #[must_use]
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The orchestrator's supervision events go out on `/supervision`.
    #[must_use]
    pub fn supervision_tap(&self) -> crossbeam_channel::Sender<SupervisionEvent> {
        self.tap.clone()
    }

    /// Serve what is left, stop and write live.json; returns its report.
    ///
    /// # Errors
    /// When live.json cannot be written.
    pub fn finish(mut self) -> anyhow::Result<LiveReport> {
        self.stop.store(true, Ordering::Release);
        let report = match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r,
            _ => LiveReport {
                url: self.url.clone(),
                errors: vec!["the live view's thread panicked".into()],
                ..LiveReport::default()
            },
        };
        let p = self.dir.join(LIVE_FILE);
        std::fs::write(&p, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("cannot write {}", p.display()))?;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn msg(topic: &str, k: u64) -> Message {
        Message { topic: topic.into(), time_ns: k, json: json!({ "k": k }) }
    }

    #[test]
    fn a_period_sends_one_message_per_channel_the_newest_state_and_the_oldest_event() {
        let dir = std::env::temp_dir().join(format!("sailtow-live-unit-{}", std::process::id()));
        let (_tx, rx) = crossbeam_channel::unbounded();
        let mut s = Server::new(&dir, 1, 1.0, foxglove::Context::new(), rx, String::new(), None);
        s.channels.advertise(Source::Trajectory.topics(1)).unwrap();
        s.channels.advertise(Source::Faults.topics(1)).unwrap();
        let mut new: Vec<Message> = (0..5).map(|k| msg("/sail/0/state", k)).collect();
        new.extend((0..70).map(|k| msg("/faults", k)));
        s.queue(new);
        s.send(false);
        assert_eq!(s.report.published["/sail/0/state"], 1);
        assert_eq!(s.report.superseded["/sail/0/state"], 4, "the four older states were replaced");
        assert_eq!(s.report.published["/faults"], 1);
        assert_eq!(s.report.dropped["/faults"], 10, "60 wait at most");
        // The newest state went out; the oldest fault kept went out first.
        assert!(s.waiting["/sail/0/state"].newest.is_none());
        assert_eq!(s.waiting["/faults"].queue.front().map(|m| m.time_ns), Some(11));
        for _ in 0..59 {
            s.send(false);
        }
        assert_eq!(s.report.published["/sail/0/state"], 1, "nothing new: nothing sent");
        assert_eq!(s.report.published["/faults"], 60);
        assert!(s.idle());
    }

    #[test]
    fn a_tail_gives_whole_lines_only_and_skips_the_header() {
        let p = std::env::temp_dir().join(format!("sailtow-live-tail-{}.csv", std::process::id()));
        let mut t = Tail::new(p.clone());
        assert!(t.read().unwrap().is_none(), "no file yet");
        std::fs::write(&p, "h\n1,a\n2,").unwrap();
        assert_eq!(t.read().unwrap().unwrap(), vec![(2, "1,a".to_string())]);
        std::fs::write(&p, "h\n1,a\n2,b\n3,c\n").unwrap();
        assert_eq!(t.read().unwrap().unwrap(), vec![(3, "2,b".to_string()), (4, "3,c".to_string())]);
        assert_eq!(t.read().unwrap().unwrap(), Vec::<(usize, String)>::new());
        std::fs::remove_file(p).unwrap();
    }
}
