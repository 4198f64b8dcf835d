//! The link's floor: a bare Zenoh ping-pong with the link's own payloads
//! (a 1616-byte state frame out, six 104-byte control frames back), the
//! same session settings and publishers, and nothing of sailtow on its
//! path. `scripts/two-hosts.sh floor` runs it between the same two hosts
//! as the loop, interleaved with it.

use super::zsession;
use crossbeam_channel::RecvTimeoutError;
use std::time::Duration;
use zenoh::Wait;

const PING: &str = "sailtow/floor/ping";
const PONG: &str = "sailtow/floor/pong";

/// Answer every ping with `replies` pongs of `pong_bytes`, from Zenoh's
/// callback (the cheapest path the library has), until SIGTERM.
pub fn pong(listen: &str, replies: usize, pong_bytes: usize) -> zenoh::Result<()> {
    let session = zsession::open(Some(listen), None)?;
    let publisher = zsession::publisher(&session, PONG)?;
    let payload = vec![0u8; pong_bytes];
    let _sub = session
        .declare_subscriber(PING)
        .callback(move |_sample| {
            for _ in 0..replies {
                let _ = publisher.put(payload.clone()).wait();
            }
        })
        .wait()?;
    while !sailtow::node::termination_requested() {
        std::thread::sleep(Duration::from_millis(20));
    }
    session.close().wait()
}

/// `count` pings of `ping_bytes` at `rate_hz`; each round trip ends with
/// its `replies`-th pong. Prints the percentiles as JSON.
pub fn ping(connect: &str, count: u64, rate_hz: f64, replies: usize, ping_bytes: usize) -> zenoh::Result<()> {
    let session = zsession::open(None, Some(connect))?;
    let publisher = zsession::publisher(&session, PING)?;
    let (tx, rx) = crossbeam_channel::unbounded::<u64>();
    let _sub = session
        .declare_subscriber(PONG)
        .callback(move |_s| {
            let _ = tx.send(sailtow::clock::monotonic_ns());
        })
        .wait()?;
    let payload = vec![0u8; ping_bytes];
    // Wait for the peer: ping until a pong comes.
    let t_start = sailtow::clock::monotonic_ns();
    loop {
        publisher.put(payload.clone()).wait()?;
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
        if sailtow::clock::monotonic_ns() - t_start > 20_000_000_000 {
            return Err("no pong within 20 s".into());
        }
    }
    std::thread::sleep(Duration::from_millis(200));
    while rx.try_recv().is_ok() {}
    let mut h = sailtow::measure::new_histogram();
    let period_ns = (1e9 / rate_hz) as u64;
    let mut lost = 0u64;
    let mut next = sailtow::clock::monotonic_ns();
    for _ in 0..count {
        next += period_ns;
        let t0 = sailtow::clock::monotonic_ns();
        publisher.put(payload.clone()).wait()?;
        let mut got = 0;
        let mut last = t0;
        while got < replies {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(t) => {
                    got += 1;
                    last = t;
                }
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => break,
            }
        }
        if got == replies {
            let _ = h.record((last - t0).max(1));
        } else {
            lost += 1;
        }
        let now = sailtow::clock::monotonic_ns();
        if next > now {
            std::thread::sleep(Duration::from_nanos(next - now));
        }
    }
    let v = serde_json::json!({
        "what": "bare Zenoh ping-pong: one ping, the replies-th pong ends the round trip",
        "ping_bytes": ping_bytes, "replies": replies, "rate_hz": rate_hz, "lost": lost,
        "round_trip": sailtow::measure::Percentiles::of(&h),
    });
    println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    session.close().wait()
}
