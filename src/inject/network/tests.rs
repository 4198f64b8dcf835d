//! The link's faults against their definitions: the same seed giving the
//! same verdicts whatever the order of asking, rates within a binomial 5σ
//! band, the delay distributions, the outage's edges, the lockstep
//! re-send, the delay line and the reorder hold.

use super::*;
use crate::scenario::parse_with_overrides;

fn link(sets: &[&str]) -> LinkFaults {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    let s = parse_with_overrides(crate::scenario::DEFAULT_SCENARIO_TOML, "t", &sets).unwrap_or_else(|e| panic!("{e}"));
    LinkFaults::new(&s)
}

const N: u64 = 100_000;

/// Every fault on, both directions.
const ALL_ON: [&str; 5] = [
    "network.loss_probability=0.1",
    "network.duplicate_probability=0.05",
    "network.reorder_probability=0.2",
    "network.delay=\"lognormal\"",
    "network.delay_us=300",
];

fn verdicts(l: &LinkFaults, dir: Direction, seqs: impl Iterator<Item = u64>) -> Vec<(u64, Verdict)> {
    seqs.map(|q| (q, l.verdict(dir, q, 0, None))).collect()
}

/// `count` of `n` trials within 5 binomial σ of n·p.
fn assert_binomial(count: u64, n: u64, p: f64, what: &str) {
    let sd = (n as f64 * p * (1.0 - p)).sqrt();
    let dev = (count as f64 - n as f64 * p).abs();
    assert!(dev < 5.0 * sd, "{what}: {count} of {n}, expected {} ± {}", n as f64 * p, 5.0 * sd);
}

#[test]
fn the_same_seed_gives_the_same_verdicts_and_another_seed_others() {
    let (a, b) = (link(&ALL_ON), link(&ALL_ON));
    let mut other = ALL_ON.to_vec();
    other.push("network.seed=77");
    let c = link(&other);
    for dir in Direction::ALL {
        let va = verdicts(&a, dir, 0..2000);
        assert_eq!(va, verdicts(&b, dir, 0..2000), "{dir:?}: same seed");
        let vc = verdicts(&c, dir, 0..2000);
        let differ = va.iter().zip(&vc).filter(|(x, y)| x != y).count();
        assert!(differ > 1000, "{dir:?}: another seed changes most verdicts, changed {differ} of 2000");
    }
    // The two directions are different streams.
    let (s, k) = (verdicts(&a, Direction::State, 0..2000), verdicts(&a, Direction::Control, 0..2000));
    assert!(s.iter().zip(&k).filter(|(x, y)| x != y).count() > 1000);
}

#[test]
fn verdicts_do_not_depend_on_the_order_of_asking() {
    let l = link(&ALL_ON);
    let forward = verdicts(&l, Direction::Control, 0..5000);
    // Backwards; then scrambled (k·7919 mod 5003 visits 0..5003 once, 5003
    // being prime), with a state asked between two controls.
    let mut backward = verdicts(&l, Direction::Control, (0..5000).rev());
    backward.reverse();
    assert_eq!(forward, backward);
    let mut scrambled: Vec<(u64, Verdict)> = (0..5003u64)
        .map(|k| k * 7919 % 5003)
        .filter(|&q| q < 5000)
        .map(|q| {
            let _ = l.verdict(Direction::State, q, 0, None);
            (q, l.verdict(Direction::Control, q, 0, None))
        })
        .collect();
    scrambled.sort_by_key(|x| x.0);
    assert_eq!(forward, scrambled);
    // The send time only matters against the outage.
    assert!((0..5000).all(|q| l.verdict(Direction::Control, q, q * 1_000_003, None) == forward[q as usize].1));
}

#[test]
fn loss_duplicate_and_reorder_occur_at_their_rates() {
    let l = link(&ALL_ON);
    for dir in Direction::ALL {
        let (mut lost, mut dup, mut hold) = (0, 0, 0);
        for q in 0..N {
            let v = l.verdict(dir, q, 0, None);
            match v.lost {
                Some(LossCause::Loss) => {
                    lost += 1;
                    assert!(v.duplicate_delay_ns.is_none() && !v.reorder, "a lost message has no duplicate, no hold");
                }
                Some(LossCause::Outage) => panic!("no outage given"),
                None => {
                    dup += u64::from(v.duplicate_delay_ns.is_some());
                    hold += u64::from(v.reorder);
                }
            }
        }
        // Independent draws: a duplicate or a hold needs a delivered message.
        assert_binomial(lost, N, 0.1, &format!("{dir:?} loss"));
        assert_binomial(dup, N, 0.9 * 0.05, &format!("{dir:?} duplicate"));
        assert_binomial(hold, N, 0.9 * 0.2, &format!("{dir:?} reorder"));
    }
}

#[test]
fn network_direction_spares_the_other_direction() {
    let l = link(&[ALL_ON.as_slice(), &["network.direction=\"state\""]].concat());
    assert!(l.hits(Direction::State) && !l.hits(Direction::Control));
    assert!((0..N / 10).all(|q| l.verdict(Direction::Control, q, 0, None) == Verdict::CLEAN));
    assert!((0..1000).any(|q| l.verdict(Direction::State, q, 0, None) != Verdict::CLEAN));
    let l = link(&[ALL_ON.as_slice(), &["network.direction=\"control\""]].concat());
    assert!(!l.hits(Direction::State) && l.hits(Direction::Control));
    assert!((0..N / 10).all(|q| l.verdict(Direction::State, q, 0, None) == Verdict::CLEAN));
    // Off: nothing happens, and the link says so.
    let off = link(&[]);
    assert!(!off.is_active() && off.outage_tick().is_none() && off.outage_window(5).is_none());
    assert!((0..1000).all(|q| Direction::ALL.iter().all(|&d| off.verdict(d, q, 0, None) == Verdict::CLEAN)));
    assert!(link(&ALL_ON).is_active());
}

#[test]
fn a_fixed_delay_is_exact() {
    let l = link(&["network.delay=\"fixed\"", "network.delay_us=250", "network.duplicate_probability=0.5"]);
    let mut dups = 0;
    for q in 0..10_000 {
        let v = l.verdict(Direction::State, q, 0, None);
        assert_eq!((v.lost, v.delay_ns, v.reorder), (None, 250_000, false));
        if let Some(d) = v.duplicate_delay_ns {
            assert_eq!(d, 250_000);
            dups += 1;
        }
    }
    assert!(dups > 4000);
    // A sub-ns part rounds to the nearest ns.
    let l = link(&["network.delay=\"fixed\"", "network.delay_us=0.0016"]);
    assert_eq!(l.verdict(Direction::Control, 3, 0, None).delay_ns, 2);
}

#[test]
fn a_uniform_delay_stays_in_its_range_and_fills_it() {
    let l = link(&["network.delay=\"uniform\"", "network.delay_us=100", "network.delay_max_us=300"]);
    let d: Vec<f64> = (0..N).map(|q| l.verdict(Direction::Control, q, 0, None).delay_ns as f64 / 1e3).collect();
    assert!(d.iter().all(|x| (100.0..=300.0).contains(x)), "a delay outside [100, 300] µs");
    let (lo, hi) = d.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(lo < 100.1 && hi > 299.9, "the range is filled: {lo} .. {hi}");
    // Mean 200 µs, standard error 200/√(12 n).
    let mean = d.iter().sum::<f64>() / N as f64;
    assert!((mean - 200.0).abs() < 5.0 * 200.0 / (12.0 * N as f64).sqrt(), "mean {mean}");
}

#[test]
fn a_lognormal_delay_has_its_median() {
    let l = link(&["network.delay=\"lognormal\"", "network.delay_us=400", "network.delay_log_sigma=0.5"]);
    let mut d: Vec<u64> = (0..N).map(|q| l.verdict(Direction::State, q, 0, None).delay_ns).collect();
    d.sort_unstable();
    let median_us = d[d.len() / 2] as f64 / 1e3;
    assert!((median_us / 400.0 - 1.0).abs() < 0.02, "median {median_us} µs, expected 400 µs ± 2%");
    // σ of ln(delay): the interquartile range of N(0, σ) is 1.349 σ.
    let iqr = (d[3 * d.len() / 4] as f64).ln() - (d[d.len() / 4] as f64).ln();
    assert!((iqr / (1.349 * 0.5) - 1.0).abs() < 0.03, "ln IQR {iqr}");
    // The duplicate's delay is its own draw.
    let l = link(&["network.delay=\"lognormal\"", "network.delay_us=400", "network.duplicate_probability=1"]);
    let v = l.verdict(Direction::State, 1, 0, None);
    assert!(v.duplicate_delay_ns.is_some_and(|d| d != v.delay_ns), "{v:?}");
}

#[test]
fn the_outage_starts_at_its_tick_inclusive_and_ends_exclusive() {
    // An outage of 0.5 s; the state of tick 7 was published at 1 s.
    let l = link(&["network.outage_at_tick=7", "network.outage_s=0.5", "network.direction=\"state\""]);
    assert_eq!(l.outage_tick(), Some(7));
    let w = l.outage_window(1_000_000_000).unwrap();
    assert_eq!(w, OutageWindow { start_ns: 1_000_000_000, end_ns: 1_500_000_000 });
    for (t, lost) in [(999_999_999, false), (1_000_000_000, true), (1_499_999_999, true), (1_500_000_000, false)] {
        for dir in Direction::ALL {
            // The outage hits both directions, whatever network.direction says.
            let v = l.verdict(dir, 3, t, Some(w));
            let want = if lost { Some(LossCause::Outage) } else { None };
            assert_eq!((v.lost, v.duplicate_delay_ns, v.reorder), (want, None, false), "{dir:?} at {t} ns");
        }
    }
    // Before the window is known nothing is lost to it.
    assert_eq!(l.verdict(Direction::State, 3, 1_200_000_000, None).lost, None);
}

#[test]
fn lockstep_resends_what_the_link_lost_and_realtime_does_not() {
    let lockstep = ["loop.mode=lockstep", "network.loss_probability=1", "network.outage_s=0.01"];
    let l = link(&[lockstep.as_slice(), &["network.resend_after_us=2000"]].concat());
    let lost = l.verdict(Direction::Control, 9, 0, None);
    assert_eq!(lost.lost, Some(LossCause::Loss));
    // No outage in the way: one re-send, resend_after_us later.
    let r = l.resend(&lost, 5_000, None).unwrap();
    assert_eq!((r.send_at_ns, r.attempts, r.delay_ns), (2_005_000, 1, lost.delay_ns));
    assert_eq!(r.event(5_000), (NetEvent::Resend, 2000.0));
    // An outage of 10 ms from t = 0: re-sends at 2, 4, 6, 8 ms are lost,
    // the one at 10 ms (the window's exclusive end) goes through.
    let w = l.outage_window(0).unwrap();
    let out = l.verdict(Direction::State, 1, 0, Some(w));
    assert_eq!(out.lost, Some(LossCause::Outage));
    assert_eq!(l.resend(&out, 0, Some(w)).map(|r| (r.send_at_ns, r.attempts)), Some((10_000_000, 5)));
    assert_eq!(l.resend(&out, 1, Some(w)).map(|r| (r.send_at_ns, r.attempts)), Some((10_000_001, 5)));
    // A delivered message is not re-sent; in realtime nothing is.
    assert_eq!(l.resend(&Verdict::CLEAN, 0, None), None);
    let rt = link(&["loop.mode=realtime", "network.loss_probability=1"]);
    assert_eq!((rt.resend_after_ns(), rt.resend(&lost, 0, None)), (None, None));
    assert_eq!(l.resend_after_ns(), Some(2_000_000));
}

#[test]
fn the_delay_line_releases_in_due_order_and_never_grows() {
    let mut line = DelayLine::new(4);
    assert_eq!((line.capacity(), line.len(), line.next_due_ns(), line.pop_due(u64::MAX)), (4, 0, None, None));
    for (due, m) in [(30, 'c'), (10, 'a'), (30, 'd'), (20, 'b')] {
        line.push(due, m).unwrap();
    }
    assert_eq!(line.push(5, 'x'), Err(DelayLineFull { capacity: 4, due_ns: 5 }));
    assert_eq!(
        line.push(5, 'x').unwrap_err().to_string(),
        "network delay line full: 4 messages pending, one more due at 5 ns refused"
    );
    assert_eq!(line.len(), 4, "a refused push changes nothing");
    assert_eq!(line.next_due_ns(), Some(10));
    assert_eq!(line.pop_due(9), None, "nothing before it is due");
    assert_eq!(line.pop_due(10), Some('a'));
    assert_eq!(line.pop_due(29), Some('b'));
    assert_eq!(line.pop_due(29), None);
    // Equal due times leave in push order.
    assert_eq!((line.pop_due(30), line.pop_due(30), line.pop_due(30)), (Some('c'), Some('d'), None));
    assert!(line.is_empty());
    // Steady state: its storage stays what it was given.
    let mut big = DelayLine::new(64);
    let room = big.allocated();
    assert!(room >= 64);
    let mut g = Rng::new(5);
    let (mut now, mut last) = (0u64, 0u64);
    for _ in 0..200_000 {
        now += 10;
        while big.len() < 64 {
            big.push(now + (g.next_u64() % 1000), ()).unwrap();
        }
        assert!(big.push(now, ()).is_err());
        while let Some(due) = big.next_due_ns().filter(|&d| d <= now) {
            assert!(due >= last, "due times leave in order");
            last = due;
            big.pop_due(now).unwrap();
        }
    }
    assert_eq!(big.allocated(), room, "the line's storage grew");
}

#[test]
fn a_held_message_is_overtaken_by_exactly_the_next_one() {
    let mut h = ReorderHold::new(None);
    let sent = |o: Offer<u32>| o.iter().collect::<Vec<_>>();
    assert_eq!(sent(h.offer(0, 1, false)), [1]);
    let o = h.offer(1, 2, true);
    assert!(o.held && h.is_holding() && sent(o).is_empty());
    // A message drawn for a hold while one is held releases it instead.
    let o = h.offer(2, 3, true);
    assert_eq!((sent(o), o.held, h.is_holding()), (vec![3, 2], false, false));
    assert_eq!(sent(h.offer(3, 4, false)), [4]);
    assert!(h.offer(4, 5, true).held);
    assert_eq!(sent(h.offer(5, 6, false)), [6, 5]);
    // Without a longest hold only a next message (or take) releases.
    assert!(h.offer(6, 7, true).held);
    assert_eq!((h.next_release_ns(), h.release_due(u64::MAX)), (None, None));
    assert_eq!((h.take(), h.take()), (Some(7), None));
    // Lockstep: the link's longest hold releases it.
    let l = link(&["loop.mode=lockstep", "network.resend_after_us=3"]);
    let mut h = l.reorder_hold::<u32>();
    assert!(h.offer(100, 9, true).held);
    assert_eq!(h.next_release_ns(), Some(3_100));
    assert_eq!(h.release_due(3_099), None);
    assert_eq!(h.release_due(3_100), Some(9));
    assert!(!h.is_holding());
}

#[test]
fn events_carry_their_faults_csv_kinds_and_are_counted() {
    let kinds: Vec<&str> = NetEvent::ALL.iter().map(|e| e.kind()).collect();
    assert_eq!(kinds, ["net_delay", "net_loss", "net_duplicate", "net_reorder", "net_outage", "net_resend"]);
    let ev = |v: Verdict| v.events().collect::<Vec<_>>();
    assert_eq!(ev(Verdict::CLEAN), []);
    assert_eq!(ev(Verdict { lost: Some(LossCause::Loss), delay_ns: 5_000, ..Verdict::CLEAN }), [(NetEvent::Loss, 0.0)]);
    assert_eq!(ev(Verdict { lost: Some(LossCause::Outage), ..Verdict::CLEAN }), [(NetEvent::Outage, 0.0)]);
    let v = Verdict { lost: None, delay_ns: 1_500, duplicate_delay_ns: Some(2_000), reorder: true };
    assert_eq!(ev(v), [(NetEvent::Delay, 1.5), (NetEvent::Duplicate, 2.0)]);
    let mut c = NetCounts::default();
    for e in NetEvent::ALL.iter().chain(&[NetEvent::Loss, NetEvent::Resend, NetEvent::Loss]) {
        c.add(*e);
    }
    assert_eq!(NetEvent::ALL.map(|e| c.get(e)), [1, 3, 1, 1, 1, 2]);
    let json = serde_json::to_value(c).unwrap();
    assert_eq!(
        json,
        serde_json::json!({"delay": 1, "loss": 3, "duplicate": 1, "reorder": 1, "outage": 1, "resend": 2})
    );
    assert_eq!(serde_json::from_value::<NetCounts>(json).unwrap(), c);
}

#[test]
fn message_numbers_are_distinct_per_direction() {
    assert_eq!(state_seq(12), 12);
    assert_eq!((control_seq(0, 0), control_seq(0, 31), control_seq(1, 0)), (0, 31, 32));
    let ids: std::collections::BTreeSet<u64> =
        (0..1000).flat_map(|q| Direction::ALL.map(|d| stream_id(d, q))).collect();
    assert_eq!(ids.len(), 2000);
}
