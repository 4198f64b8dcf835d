//! Zero allocation in the steady-state tick: a counting global allocator
//! (per thread) around the plant's and the sails' loops, run on threads of
//! this process over real iceoryx2 shared memory, lockstep, 10,000 ticks
//! after a 1,000-tick warm-up. A count, not a time.
//!
//! Realtime mode is not covered: its WaitSet (timerfd + listener) allocates
//! two Vecs per wait inside iceoryx2 0.10.
//!
//! Realtime mode is not covered: its WaitSet (timerfd + listener) allocates
//! two Vecs per wait inside iceoryx2 0.10.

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

static PLANT_START: AtomicU64 = AtomicU64::new(u64::MAX);
static PLANT_END: AtomicU64 = AtomicU64::new(u64::MAX);
static SAIL_START: AtomicU64 = AtomicU64::new(u64::MAX);
static SAIL_END: AtomicU64 = AtomicU64::new(u64::MAX);

fn here() -> u64 {
    ALLOCS.with(Cell::get)
}

fn plant_hook(k: u64) {
    if k == WARM {
        PLANT_START.store(here(), Ordering::SeqCst);
    }
    if k == END {
        PLANT_END.store(here(), Ordering::SeqCst);
    }
}

fn sail_hook(k: u64) {
    if k == WARM {
        SAIL_START.store(here(), Ordering::SeqCst);
    }
    if k == END {
        SAIL_END.store(here(), Ordering::SeqCst);
    }
}

#[test]
fn the_steady_state_tick_allocates_nothing() {
    use sailtow::node::plant::{PlantOptions, run_plant};
    use sailtow::node::sail::{SailOptions, run_sail};
    let ticks = END + 100;
    let sets = [
        "loop.mode=lockstep".to_string(),
        format!("loop.ticks={ticks}"),
        format!("run.duration_s={ticks}"),
        "sail.count=2".to_string(),
    ];
    let s = sailtow::scenario::parse_with_overrides(sailtow::scenario::DEFAULT_SCENARIO_TOML, "loose", &sets).unwrap();
    let run_id = format!("alloc-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("sailtow-alloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plant = PlantOptions {
        run_id: run_id.clone(),
        out_dir: dir.clone(),
        loop_cfg: s.run_loop.clone(),
        scenario: s.clone(),
        status_line: false,
        report_every_s: 1.0,
        trivial: false,
        on_tick: Some(plant_hook),
        replay_late: None,
    };
    let setup = sailtow::sim::Setup::from_scenario(&s);
    std::thread::scope(|sc| {
        let p = sc.spawn(|| run_plant(&plant).unwrap());
        let sails: Vec<_> = (0..2)
            .map(|i| {
                let o = SailOptions {
                    run_id: run_id.clone(),
                    sails: vec![i],
                    connect_timeout_s: 20.0,
                    peer_timeout_s: 5.0,
                    wire_version: sailtow::msg::WIRE_VERSION,
                    misbehave: None,
                    trivial: false,
                    on_tick: if i == 0 { Some(sail_hook) } else { None },
                    injector: Some(setup.injector.clone()),
                    incarnation: 0,
                };
                let c = &setup.controller;
                sc.spawn(move || run_sail(&o, c).unwrap())
            })
            .collect();
        let sum = p.join().unwrap();
        for s in sails {
            s.join().unwrap();
        }
        assert_eq!(sum.counts.complete, ticks);
    });
    let plant_allocs = PLANT_END.load(Ordering::SeqCst) - PLANT_START.load(Ordering::SeqCst);
    let sail_allocs = SAIL_END.load(Ordering::SeqCst) - SAIL_START.load(Ordering::SeqCst);
    // sailtow's own code allocates nothing per tick. iceoryx2 0.10 does, once
    // per published sample: `Publisher::loan_uninit` builds a
    // `SampleMutUninit` whose shared state is a fresh Arc
    // (ArcSyncPolicy::new); `send_copy` goes through the same path. The
    // plant publishes one state and a sail one control per tick, so the
    // count is exactly one per tick each; anything more is ours.
    let ticks_measured = END - WARM;
    assert_eq!(
        (plant_allocs, sail_allocs),
        (ticks_measured, ticks_measured),
        "allocations in {ticks_measured} steady-state ticks (plant, sail); expected one per tick each (iceoryx2's loan)"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
