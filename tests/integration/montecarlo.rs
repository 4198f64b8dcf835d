//! Monte Carlo across machines (issue 15, item 3): shards run as separate
//! processes and merged equal one run of every seed, file for file; the
//! merge refuses gaps, overlaps, other scenarios, other versions and other
//! campaigns; a case's timeout and retries are counted in its rows;
//! `--dry-run` writes each case's input and runs nothing.

use super::{assert_no_leftovers, ipc_lock, leaks, sailtow, sailtow_owned, scratch};
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// A short campaign: 7 seeds of 2000 s (2000 steps of six sails).
const SETS: [&str; 2] = ["--set", "run.duration_s=2000"];

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn mc(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> =
        ["montecarlo", "--seeds", "7", "--out", out.to_str().unwrap()].iter().map(ToString::to_string).collect();
    a.extend(SETS.iter().chain(extra).map(ToString::to_string));
    a
}

/// Run shards `ks` of 3 as separate processes, all at once, into `d/shard-K`.
fn shards(d: &Path, ks: &[u64], extra: &[&str]) {
    let children: Vec<_> = ks
        .iter()
        .map(|k| {
            let shard = format!("{k}/3");
            let mut a = mc(&d.join(format!("shard-{k}")), extra);
            a.extend(["--shard".into(), shard]);
            Command::new(env!("CARGO_BIN_EXE_sailtow"))
                .args(&a)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("sailtow runs")
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    }
}

fn merge(d: &Path, dirs: &[&str], out: &str) -> Output {
    let mut a = vec!["montecarlo".to_string(), "merge".into()];
    a.extend(dirs.iter().map(|s| d.join(s).display().to_string()));
    a.extend(["--out".into(), d.join(out).display().to_string()]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    sailtow(&a)
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn montecarlo_shards_as_separate_processes_merge_into_the_single_run_byte_for_byte() {
    let d = scratch("mc-shards");
    shards(&d, &[1, 2, 3], &[]);
    // Shard 2 of 3 of seeds 1..7 is the block 3..4.
    let s2 = std::fs::read_to_string(d.join("shard-2/montecarlo.csv")).unwrap();
    let seeds: Vec<&str> = s2.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(seeds, ["3", "4"]);
    let single = sailtow(&mc(&d.join("single"), &[]).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(single.status.success(), "{}", text(&single));
    // Out of order on the command line: the merge orders by seed.
    let merged = merge(&d, &["shard-3", "shard-1", "shard-2"], "merged");
    assert!(merged.status.success(), "{}", text(&merged));
    let (one, all) = (d.join("single"), d.join("merged"));
    assert_eq!(files(&one), files(&all));
    let mut compared = Vec::new();
    for f in files(&one) {
        let (a, b) = (std::fs::read(one.join(&f)).unwrap(), std::fs::read(all.join(&f)).unwrap());
        if f == "cases.csv" {
            // The log of the tries: wall times differ, the seeds and statuses do not.
            let cut = |t: &[u8]| -> Vec<String> {
                String::from_utf8_lossy(t).lines().map(|l| l.split(',').take(3).collect::<Vec<_>>().join(",")).collect()
            };
            assert_eq!(cut(&a), cut(&b));
        } else {
            assert!(a == b, "{f} of the merged shards differs from the single run's");
            compared.push(f);
        }
    }
    for f in ["montecarlo.csv", "summary.json", "shard.json", "min_pair_distance.svg", "dv_mean_per_sail_hist.svg"] {
        assert!(compared.iter().any(|c| c == f), "{f} compared: {compared:?}");
    }
    let csv = std::fs::read_to_string(all.join("montecarlo.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), ["1", "2", "3", "4", "5", "6", "7"]);
    assert!(rows.iter().all(|r| r[8] == "ok"));
    assert_eq!(rows.iter().map(|r| r[7]).collect::<std::collections::BTreeSet<_>>().len(), 7, "7 trajectories");
    // The table: the same figures; the first line says how it was made.
    let table = |o: &Output| -> Vec<String> {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .skip(1)
            .filter(|l| !l.starts_with("run folder"))
            .map(String::from)
            .collect()
    };
    assert_eq!(table(&single), table(&merged));
    assert!(String::from_utf8_lossy(&merged.stdout).contains("merged from 3 shard folder(s)"));
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn montecarlo_merge_refuses_a_gap_an_overlap_another_scenario_version_or_campaign() {
    let d = scratch("mc-refuse");
    shards(&d, &[1, 2, 3], &[]);
    let refused = |o: &Output, says: &[&str]| {
        assert_eq!(o.status.code(), Some(2), "{}", text(o));
        let e = String::from_utf8_lossy(&o.stderr);
        for s in says {
            assert!(e.contains(s), "{s:?} not in: {e}");
        }
    };
    // A gap: shard 2 left out.
    refused(&merge(&d, &["shard-1", "shard-3"], "m1"), &["gap", "seeds 3..4", "shard 2/3"]);
    // An overlap: shard 1 twice.
    refused(&merge(&d, &["shard-1", "shard-2", "shard-3", "shard-1"], "m2"), &["seed 1 is in both", "overlap"]);
    // Another scenario: shard 2 with one more override.
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    shards(&other, &[2], &["--set", "sail.mass_kg=2000"]);
    std::fs::rename(other.join("shard-2"), d.join("shard-2-other")).unwrap();
    refused(
        &merge(&d, &["shard-1", "shard-2-other", "shard-3"], "m3"),
        &["shard-2-other", "scenario_hash", "different scenarios"],
    );
    // Another campaign: 8 seeds.
    let eight = d.join("eight");
    let o = sailtow(&[
        "montecarlo",
        "--seeds",
        "8",
        "--shard",
        "2/3",
        "--out",
        eight.to_str().unwrap(),
        "--set",
        "run.duration_s=2000",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    refused(&merge(&d, &["shard-1", "eight", "shard-3"], "m4"), &["eight", "first_seed, seeds = 1, 8", "1, 7"]);
    // Another version.
    let m = d.join("shard-3/shard.json");
    let t = std::fs::read_to_string(&m).unwrap();
    std::fs::write(&m, t.replace(&format!("\"{}\"", env!("CARGO_PKG_VERSION")), "\"0.0.1\"")).unwrap();
    refused(&merge(&d, &["shard-1", "shard-2", "shard-3"], "m5"), &["shard-3", "sailtow_version = \"0.0.1\""]);
    std::fs::write(&m, t).unwrap();
    // A shard that did not finish, a folder that is no shard, --out onto a shard.
    std::fs::remove_file(d.join("shard-3/montecarlo.csv")).unwrap();
    refused(&merge(&d, &["shard-1", "shard-2", "shard-3"], "m6"), &["shard-3/montecarlo.csv", "did not finish"]);
    refused(&merge(&d, &["shard-1", "other"], "m7"), &["other/shard.json"]);
    refused(&merge(&d, &["shard-1"], "shard-1"), &["--out", "one of the shard folders"]);
    for m in ["m1", "m2", "m3", "m4", "m5", "m6", "m7"] {
        assert!(!d.join(m).join("montecarlo.csv").exists(), "{m}: a refused merge writes nothing");
    }
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn montecarlo_bad_shard_timeout_and_retry_values_exit_2_naming_them() {
    let d = scratch("mc-bad");
    let out = d.join("never");
    for (flag, value, says) in [
        ("--shard", "0/3", "1 ≤ K ≤ N"),
        ("--shard", "4/3", "1 ≤ K ≤ N"),
        ("--shard", "1/0", "K/N"),
        ("--shard", "2", "K/N"),
        ("--shard", "3/8", "N must be from 1 to --seeds (7)"),
        ("--case-timeout-s", "0", "(0, 2.592e6]"),
        ("--case-timeout-s", "nan", "(0, 2.592e6]"),
        ("--retries", "101", "from 0 to 100"),
        ("--retries", "-1", "from 0 to 100"),
    ] {
        let both = format!("{flag}={value}");
        let o = sailtow(&mc(&out, &[&both]).iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {}", text(&o));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(flag) && e.contains(value) && e.contains(says), "{flag} {value}: {e}");
    }
    assert!(!out.join("montecarlo.csv").exists());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn montecarlo_a_case_past_its_timeout_is_tried_again_then_recorded_as_timeout() {
    let d = scratch("mc-timeout");
    // 1 ns: every try passes it at its first check (after the first step).
    let o = sailtow(
        &mc(&d, &["--case-timeout-s", "1e-9", "--retries", "2", "--first-seed", "4"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("7 of 7 case(s) did not end on any try (seeds 4..10 timed out)"),
        "{}",
        text(&o)
    );
    let csv = std::fs::read_to_string(d.join("montecarlo.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 7);
    assert!(rows.iter().all(|r| r.ends_with(",,,,,,,,timeout")), "{csv}");
    let cases = std::fs::read_to_string(d.join("cases.csv")).unwrap();
    assert!(cases.starts_with("seed,status,attempts,wall_s,host\n"));
    let attempts: Vec<&str> = cases.lines().skip(1).map(|l| l.split(',').nth(2).unwrap()).collect();
    assert_eq!(attempts, ["3"; 7], "1 try + 2 retries each: {cases}");
    assert!(!d.join("summary.json").exists(), "no case ended: no aggregate");
    // The merge of such a shard keeps the rows and fails the same way.
    let m = d.join("merged");
    let o = sailtow(&["montecarlo", "merge", d.to_str().unwrap(), "--out", m.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(m.join("montecarlo.csv")).unwrap(), csv);
    // A limit no case reaches changes nothing: the rows of a run without one.
    let (a, b) = (d.join("a"), d.join("b"));
    for (out, extra) in [(&a, &["--case-timeout-s", "600", "--retries", "1"][..]), (&b, &[][..])] {
        let o = sailtow(&mc(out, extra).iter().map(String::as_str).collect::<Vec<_>>());
        assert!(o.status.success(), "{}", text(&o));
    }
    assert_eq!(std::fs::read(a.join("montecarlo.csv")).unwrap(), std::fs::read(b.join("montecarlo.csv")).unwrap());
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn montecarlo_loop_case_past_its_timeout_is_stopped_retried_and_leaves_nothing() {
    let _g = ipc_lock();
    let d = scratch("mc-loop-timeout");
    let mut owned = leaks::Owned::new();
    let o = sailtow_owned(
        &mut owned,
        &[
            "montecarlo",
            "--loop",
            "--seeds",
            "1",
            "--case-timeout-s",
            "0.001",
            "--retries",
            "1",
            "--out",
            d.to_str().unwrap(),
            "--set",
            "loop.mode=lockstep",
            "--set",
            "sail.count=2",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(e.matches("passed its wall limit of 0.001 s").count(), 2, "two tries: {e}");
    assert_eq!(std::fs::read_to_string(d.join("montecarlo.csv")).unwrap().lines().nth(1), Some("1,,,,,,,,timeout"));
    assert_eq!(
        std::fs::read_to_string(d.join("cases.csv")).unwrap().lines().nth(1).unwrap().split(',').nth(2),
        Some("2")
    );
    let sup = std::fs::read_to_string(d.join("seed-1/supervision.csv")).unwrap();
    assert!(sup.contains("wall limit"), "{sup}");
    // The plant was stopped before it wrote a summary: the processes of the
    // run ids it picked (r<pid>-…) are what is owned.
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

#[test]
fn montecarlo_dry_run_writes_each_cases_input_runs_nothing_and_a_case_reruns_alone() {
    let d = scratch("mc-dry");
    let dry = d.join("dry");
    let o = sailtow(
        &mc(&dry, &["--dry-run", "--set", "controller.kind=\"loose\""]).iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("7 case(s), seeds 1..7"), "{}", text(&o));
    assert_eq!(files(&dry), ["cases"], "nothing but the cases: nothing ran");
    assert_eq!(files(&dry.join("cases")), ["1", "2", "3", "4", "5", "6", "7"]);
    for seed in 1..=7 {
        let case = dry.join("cases").join(seed.to_string());
        assert_eq!(files(&case), ["command.sh", "input.json", "scenario.toml"]);
        let input = sailtow::runfolder::read_input(&case).unwrap();
        assert_eq!(input.scenario_text, sailtow::scenario::DEFAULT_SCENARIO_TOML);
        assert_eq!(input.set[..2], ["run.duration_s=2000", "controller.kind=\"loose\""]);
        assert!(input.set.contains(&format!("noise.seed={seed}")), "{:?}", input.set);
    }
    // Case 5 alone, from its folder, equals seed 5 of the campaign.
    let o = Command::new("sh")
        .arg(dry.join("cases/5/command.sh"))
        .env("SAILTOW", env!("CARGO_BIN_EXE_sailtow"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let alone = super::read_json(&dry.join("cases/5/sim/summary.json"));
    let full = d.join("full");
    let o = sailtow(&mc(&full, &["--set", "controller.kind=\"loose\""]).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(full.join("montecarlo.csv")).unwrap();
    let row5 = csv.lines().find(|l| l.starts_with("5,")).unwrap();
    assert_eq!(row5.split(',').nth(7), alone["trajectory_hash"].as_str());
    std::fs::remove_dir_all(d).unwrap();
}
