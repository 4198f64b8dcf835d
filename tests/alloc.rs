//! Zero allocation in the steady-state tick: a counting global allocator
//! (per thread) around the plant's and the sails' loops, run on threads of
//! this process over real iceoryx2 shared memory, lockstep and realtime,
//! 10,000 ticks after a 1,000-tick warm-up. A count, not a time.
//!
//! Two things inside iceoryx2 0.10 would allocate and are kept out of the
//! tick by design: the per-sample shared state of a loan (sailtow's service
//! variant pools it, `src/node/pool.rs`) and the WaitSet's per-wait `Vec`s
//! (the plant waits on its own epoll set, `clock::Epoll`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const WARM: u64 = 1_000;
const END: u64 = WARM + 10_000;

/// Allocation counts at the warm-up tick and at the end, per case (0:
/// lockstep, 1: realtime) and per side (plant, sail).
static MARKS: [[[AtomicU64; 2]; 2]; 2] = [const { [const { [const { AtomicU64::new(u64::MAX) }; 2] }; 2] }; 2];

fn here() -> u64 {
    ALLOCS.with(Cell::get)
}

fn mark(case: usize, side: usize, k: u64) {
    if k == WARM {
        MARKS[case][side][0].store(here(), Ordering::SeqCst);
    }
    if k == END {
        MARKS[case][side][1].store(here(), Ordering::SeqCst);
    }
}

fn plant_hook<const CASE: usize>(k: u64) {
    mark(CASE, 0, k);
}

fn sail_hook<const CASE: usize>(k: u64) {
    mark(CASE, 1, k);
}

/// Run a plant and two sails on threads for END + 100 ticks with `sets`;
/// the allocations (plant, sail 0) between tick WARM and tick END.
fn steady_state_allocations(case: usize, sets: &[&str], plant_hook: fn(u64), sail_hook: fn(u64)) -> (u64, u64) {
    use sailtow::node::plant::{PlantOptions, run_plant_with};
    use sailtow::node::sail::{SailOptions, run_sail_with};
    let ticks = END + 100;
    let mut all = vec![format!("loop.ticks={ticks}"), "sail.count=2".to_string()];
    all.extend(sets.iter().map(ToString::to_string));
    let s = sailtow::scenario::parse_with_overrides(sailtow::scenario::DEFAULT_SCENARIO_TOML, "loose", &all).unwrap();
    let run_id = format!("alloc{case}-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("sailtow-alloc{case}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The tick log on: its rows must not allocate on the tick thread either.
    let plant = PlantOptions { tick_log: true, ..PlantOptions::new(&run_id, &dir, &s) };
    let setup = sailtow::sim::Setup::from_scenario(&s);
    std::thread::scope(|sc| {
        let p = sc.spawn(|| run_plant_with(&plant, &mut { plant_hook }).unwrap());
        let sails: Vec<_> = (0..2)
            .map(|i| {
                let o = SailOptions {
                    connect_timeout_s: 20.0,
                    peer_timeout_s: 5.0,
                    ..SailOptions::new(&run_id, vec![i], &s, setup.injector.clone())
                };
                let c = &setup.controller;
                let mut hook = move |k: u64| {
                    if i == 0 {
                        sail_hook(k);
                    }
                };
                sc.spawn(move || run_sail_with(&o, c, &mut hook).unwrap())
            })
            .collect();
        let sum = p.join().unwrap();
        for s in sails {
            s.join().unwrap();
        }
        assert_eq!(sum.counts.ticks, ticks, "every tick ran");
        assert_eq!(sum.counts.complete + sum.counts.incomplete, ticks, "every tick complete or not");
    });
    std::fs::remove_dir_all(dir).unwrap();
    let m = |side: usize| {
        let (a, b) = (MARKS[case][side][0].load(Ordering::SeqCst), MARKS[case][side][1].load(Ordering::SeqCst));
        assert!(a != u64::MAX && b != u64::MAX, "case {case} side {side}: the hooks saw ticks {WARM} and {END}");
        b - a
    };
    (m(0), m(1))
}

#[test]
fn the_steady_state_lockstep_tick_allocates_nothing() {
    let got = steady_state_allocations(0, &["loop.mode=lockstep"], plant_hook::<0>, sail_hook::<0>);
    eprintln!("\nlockstep: heap allocations in {} steady-state ticks: plant {}, sail {}", END - WARM, got.0, got.1);
    assert_eq!(got, (0, 0), "heap allocations in {} steady-state lockstep ticks (plant, sail)", END - WARM);
}

#[test]
fn the_steady_state_realtime_tick_allocates_nothing() {
    // 2 kHz: 5.6 s of ticks; late and missed ticks take their own paths,
    // which must not allocate either.
    let got =
        steady_state_allocations(1, &["loop.mode=realtime", "loop.rate_hz=2000"], plant_hook::<1>, sail_hook::<1>);
    eprintln!(
        "\nrealtime at 2 kHz: heap allocations in {} steady-state ticks: plant {}, sail {}",
        END - WARM,
        got.0,
        got.1
    );
    assert_eq!(got, (0, 0), "heap allocations in {} steady-state realtime ticks (plant, sail)", END - WARM);
}

/// The relay's per-message work on the link's faults (`inject::network`):
/// a verdict, the reorder hold, the delay line, the lockstep re-send and
/// the counters, for 100,000 messages after a warm-up, allocate nothing.
#[test]
fn the_link_faults_allocate_nothing_per_message() {
    use sailtow::inject::network::{DelayLine, Direction, LinkFaults, NetCounts, control_seq, state_seq};
    let sets: Vec<String> = [
        "loop.mode=lockstep",
        "network.delay=lognormal",
        "network.delay_us=200",
        "network.loss_probability=0.1",
        "network.duplicate_probability=0.1",
        "network.reorder_probability=0.2",
        "network.outage_at_tick=5",
        "network.outage_s=0.001",
    ]
    .iter()
    .map(ToString::to_string)
    .collect();
    let s = sailtow::scenario::parse_with_overrides(sailtow::scenario::DEFAULT_SCENARIO_TOML, "net", &sets).unwrap();
    let link = LinkFaults::new(&s);
    let mut line = DelayLine::<(Direction, u64)>::new(4096);
    let mut holds = [link.reorder_hold::<(Direction, u64, u64, Option<u64>)>(), link.reorder_hold()];
    let mut counts = NetCounts::default();
    let outage = link.outage_window(5 * 10_000);
    let mut step = |k: u64| {
        let now = k * 10_000;
        for (h, dir) in Direction::ALL.into_iter().enumerate() {
            let seq = if dir == Direction::State { state_seq(k) } else { control_seq(k, 1) };
            let v = link.verdict(dir, seq, now, outage);
            v.events().for_each(|(e, _)| counts.add(e));
            if let Some(r) = link.resend(&v, now, outage) {
                counts.add(r.event(now).0);
                line.push(r.send_at_ns + r.delay_ns, (dir, seq)).unwrap();
            }
            if v.delivered() {
                let o = holds[h].offer(now, (dir, seq, v.delay_ns, v.duplicate_delay_ns), v.reorder);
                if o.held {
                    counts.add(sailtow::inject::network::NetEvent::Reorder);
                }
                for (d, q, delay, dup) in o.iter().chain(holds[h].release_due(now)) {
                    line.push(now + delay, (d, q)).unwrap();
                    if let Some(dd) = dup {
                        line.push(now + dd, (d, q)).unwrap();
                    }
                }
            }
        }
        while line.pop_due(now).is_some() {}
        let _ = line.next_due_ns();
    };
    (0..1_000).for_each(&mut step);
    let before = here();
    (1_000..101_000).for_each(&mut step);
    let allocs = here() - before;
    eprintln!("\nlink faults: heap allocations in 100000 ticks of two messages: {allocs}");
    assert_eq!(allocs, 0, "heap allocations in the link's per-message work");
    assert!(counts.loss > 0 && counts.duplicate > 0 && counts.reorder > 0 && counts.resend > 0 && counts.delay > 0);
}
