//! The bridge's Zenoh session: peer to peer over TCP, listening only on
//! the address given (or nowhere), no multicast or gossip scouting; the
//! key expressions of a run; subscribers that hand their samples to the
//! bridge's thread through a channel and an eventfd.

use super::{EventFd, Inbound};
use crossbeam_channel::Sender;
use std::sync::Arc;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

/// The key expressions of run `run`.
pub struct Keys {
    /// States, plant host → sail host.
    pub state: String,
    /// Controls, sail host → plant host.
    pub control: String,
    /// The sail host's hello.
    pub hello: String,
    /// The plant host's bridge is up (liveliness token).
    pub plant_alive: String,
    /// The sail host's bridge is up (liveliness token).
    pub sails_alive: String,
}

impl Keys {
    pub fn new(run: &str) -> Self {
        let k = |s: &str| format!("sailtow/{run}/link/{s}");
        Self {
            state: k("state"),
            control: k("control"),
            hello: k("hello"),
            plant_alive: k("alive/plant"),
            sails_alive: k("alive/sails"),
        }
    }
}

/// `--listen` / `--connect` (`sailtow::cli::args::link_endpoint`).
pub fn endpoint(s: &str) -> Result<String, String> {
    sailtow::cli::args::link_endpoint(s)
}

/// Open a peer session listening on `listen` only (None: nowhere) and
/// connecting to `connect` (None: nowhere); Zenoh retries a connection
/// that fails until the peer is up.
pub fn open(listen: Option<&str>, connect: Option<&str>) -> zenoh::Result<zenoh::Session> {
    let mut c = zenoh::Config::default();
    let list =
        |e: Option<&str>| serde_json::to_string(&e.into_iter().collect::<Vec<_>>()).unwrap_or_else(|_| "[]".into());
    c.insert_json5("mode", "\"peer\"")?;
    c.insert_json5("listen/endpoints", &list(listen))?;
    c.insert_json5("connect/endpoints", &list(connect))?;
    c.insert_json5("scouting/multicast/enabled", "false")?;
    c.insert_json5("scouting/gossip/enabled", "false")?;
    // Keep trying to reach a peer that is not up yet; never give up on it.
    c.insert_json5("connect/exit_on_failure", "false")?;
    c.insert_json5("connect/timeout_ms", "-1")?;
    // Admin space and the REST-like plugins stay off (the default).
    zenoh::open(c).wait()
}

/// A publisher for small real-time messages: never batched, never
/// dropped under congestion (the sender blocks instead).
pub fn publisher(s: &zenoh::Session, key: &str) -> zenoh::Result<zenoh::pubsub::Publisher<'static>> {
    s.declare_publisher(key.to_string())
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
}

/// Every sample on `key` goes to `tx`, stamped when Zenoh handed it over,
/// and wakes the bridge's thread.
pub fn subscribe(
    s: &zenoh::Session,
    key: &str,
    tx: &Sender<Inbound>,
    efd: &Arc<EventFd>,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let (tx, efd) = (tx.clone(), efd.clone());
    subscribe_with(s, key, move |bytes, t| {
        let _ = tx.send(Inbound::Frame(bytes.to_vec(), t));
        efd.signal();
    })
}

/// Every sample on `key` goes to `f`, with when Zenoh handed it over
/// (this host's clock) [ns], on Zenoh's own thread.
pub fn subscribe_with(
    s: &zenoh::Session,
    key: &str,
    f: impl Fn(&[u8], u64) + Send + Sync + 'static,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    s.declare_subscriber(key.to_string())
        .callback(move |sample| {
            let t = sailtow::clock::monotonic_ns();
            f(&sample.payload().to_bytes(), t);
        })
        .wait()
}

/// The peer's liveliness token on `key`: up and down, as they happen
/// (one already up counts).
pub fn watch_liveliness(
    s: &zenoh::Session,
    key: &str,
    tx: &Sender<Inbound>,
    efd: &Arc<EventFd>,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let (tx, efd) = (tx.clone(), efd.clone());
    s.liveliness()
        .declare_subscriber(key.to_string())
        .history(true)
        .callback(move |sample| {
            let m = match sample.kind() {
                zenoh::sample::SampleKind::Put => Inbound::PeerUp,
                zenoh::sample::SampleKind::Delete => Inbound::PeerDown,
            };
            let _ = tx.send(m);
            efd.signal();
        })
        .wait()
}
