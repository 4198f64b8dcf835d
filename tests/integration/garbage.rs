//! Every subcommand, every flag and every scenario key with extreme and
//! garbage values (issue 16, item 2).
//!
//! The flags come from clap itself (`sailtow::cli::Cli` and
//! `sailtow::floor::FloorCli` through `CommandFactory`), hidden ones
//! included, and the keys from the scenario schema, so a new flag or key is
//! covered without an edit here. Each case runs as a child process in its
//! own scratch folder (also its working directory, so default `runs/`
//! folders land there) with short-run settings, so that a value that is
//! valid ends quickly. The property, for every case:
//!
//! - it ends within [`BOUND`] (else it is killed, with its process group,
//!   and the case fails by name);
//! - it is not killed by a signal and does not panic (status 101) or abort
//!   (134): its status is 0, 1 or 2, or one that its binary documents
//!   (`soak`'s verdicts 3–5; the plant's and a sail's 3 = peer gone,
//!   4 = timeout, 5 = injected crash);
//! - the loop commands leave nothing in /dev/shm (nothing that was not
//!   there before the test: another program's live segments are not ours).
//!
//! Deterministic: the values are a fixed list. `sailtow-floor plant` and
//! `sailtow-floor sail` alone wait 20 s for their peer, so only
//! `sailtow-floor run` (the same argument parsers) is driven here.

use super::{assert_no_leftovers, ipc_lock, leaks, sailtow_owned, scratch};
use clap::CommandFactory;
use std::ffi::OsString;
use std::os::unix::ffi::OsStringExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The most one case may take: the slowest valid case is a bench with
/// `--duration-s 1` (seven 1 s measurements) or a `paper` sweep at 1°.
const BOUND: Duration = Duration::from_secs(40);

/// Cases run at once (most wait on a child process).
const WORKERS: usize = 6;

/// Values for a flag: NaN, ±inf, a sign, 0, huge and tiny, beyond u64,
/// empty, a 100 kB string, bytes that are not UTF-8, an empty list item,
/// brackets.
fn flag_values() -> Vec<OsString> {
    let mut v: Vec<OsString> =
        ["nan", "inf", "-inf", "-1", "0", "1", "0.5", "1e300", "1e-300", "18446744073709551616", "", "1,,2", "[]"]
            .iter()
            .map(OsString::from)
            .collect();
    v.push(OsString::from("x".repeat(100_000)));
    v.push(OsString::from_vec(vec![b'1', 0xff, 0xfe, b'2']));
    v
}

/// TOML values for a scenario key of `kind`.
fn key_values(kind: sailtow::scenario::schema::KeyKind) -> Vec<String> {
    use sailtow::scenario::schema::KeyKind;
    let numbers =
        ["nan", "inf", "-inf", "-1", "0", "1", "0.5", "1e300", "1e-300", "9223372036854775807", "\"x\"", "[]", ""];
    let lists = ["[]", "[nan]", "[1e300]", "[-1]", "[0, 0, 0]", "[[1e300, 0, 0]]", "[[0, 0, 0]]", "[[]]", "1", "\"x\""];
    let words = ["\"\"", "\"nan\"", "1", "[]", "true"];
    let mut v: Vec<String> = match kind {
        KeyKind::Float { .. } | KeyKind::Int { .. } | KeyKind::FloatOrWord { .. } | KeyKind::Seed => {
            numbers.iter().map(ToString::to_string).collect()
        }
        KeyKind::Vec3 | KeyKind::Vec3List | KeyKind::FloatList { .. } | KeyKind::IntList { .. } => {
            lists.iter().map(ToString::to_string).collect()
        }
        KeyKind::Enum(_) | KeyKind::Bool => words.iter().map(ToString::to_string).collect(),
    };
    v.push(format!("\"{}\"", "x".repeat(100_000)));
    v
}

/// One child process to run.
struct Case {
    /// What the failure message calls it.
    name: String,
    exe: &'static str,
    args: Vec<OsString>,
    /// Statuses that are allowed besides 0, 1 and 2.
    extra_ok: &'static [i32],
}

/// The root of the repository (for the shipped scenario files).
fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The folder of a finished `sailtow montecarlo` run (a shard, 1 of 1) for
/// `montecarlo merge`, beside the recorded run.
fn mc_shard(recorded: &Path) -> PathBuf {
    recorded.with_file_name("mc-shard")
}

/// Valid arguments for the command at `path` (`["design", "tight"]`), with
/// short-run settings, as (argument id, token) pairs; `{case}` stands for
/// the case's folder and `{n}` for its number. An argument under test
/// replaces the base one of the same id (`--set` is added to the others).
fn base(path: &[&str], recorded: &Path) -> Vec<(&'static str, String)> {
    let loop_sets = [
        ("set", "--set=loop.mode=lockstep".to_string()),
        ("set", "--set=run.duration_s=50".to_string()),
        ("set", "--set=sail.count=2".to_string()),
        ("set", "--set=loop.connect_timeout_s=5".to_string()),
        ("set", "--set=loop.peer_timeout_s=2".to_string()),
    ];
    let out = ("out", "--out={case}/out".to_string());
    let mut b: Vec<(&'static str, String)> = match path {
        ["design"] => vec![("rho0_m", "--rho0-m=206".into()), ("z0_m", "--z0-m=146".into())],
        ["deflect"] => vec![("tow_years", "--tow-years=0.5".into()), ("coast_years", "--coast-years=0.5".into())],
        ["sim"] => vec![out, ("set", "--set=run.duration_s=50".into()), ("quiet", "--quiet".into())],
        ["run"] => {
            [&loop_sets[..], &[out, ("quiet", "--quiet".into()), ("run_id", "--run-id=garbage-{n}".into())]].concat()
        }
        ["soak"] => vec![
            out,
            ("duration", "--duration=0.3s".into()),
            ("report_every", "--report-every=0.1s".into()),
            ("set", "--set=sail.count=2".into()),
            ("quiet", "--quiet".into()),
        ],
        ["bench"] => vec![
            out,
            ("duration_s", "--duration-s=0.02".into()),
            ("rounds", "--rounds=1".into()),
            ("rate_hz", "--rate-hz=1000".into()),
            ("lockstep_ticks", "--lockstep-ticks=20".into()),
            ("set", "--set=sail.count=2".into()),
        ],
        ["montecarlo"] => vec![
            out,
            ("seeds", "--seeds=2".into()),
            ("set", "--set=run.duration_s=50".into()),
            ("set", "--set=sail.count=2".into()),
        ],
        ["montecarlo", "merge"] => vec![out, ("dirs", mc_shard(recorded).display().to_string())],
        ["replay"] => vec![out, ("run_dir", recorded.display().to_string()), ("quiet", "--quiet".into())],
        ["scenario", "check"] => vec![("file", root().join("config/loose.toml").display().to_string())],
        ["plant"] => vec![
            out,
            ("run_id", "--run-id=garbage-{n}".into()),
            ("set", "--set=loop.connect_timeout_s=1".into()),
            ("set", "--set=sail.count=2".into()),
        ],
        ["sail"] => vec![
            ("run_id", "--run-id=garbage-{n}".into()),
            ("sail", "--sail=0".into()),
            ("set", "--set=loop.connect_timeout_s=1".into()),
            ("set", "--set=sail.count=2".into()),
        ],
        ["floor", "run"] => vec![
            ("run_id", "--run-id=garbage-{n}".into()),
            ("sails", "--sails=1".into()),
            ("ticks", "--ticks=20".into()),
            ("out", "--out={case}/out".into()),
        ],
        _ => vec![],
    };
    if path == ["montecarlo"] {
        b.push(("set", "--set=loop.mode=lockstep".into()));
    }
    b
}

/// Statuses a command documents besides 0, 1 and 2.
fn extra_ok(path: &[&str]) -> &'static [i32] {
    match path {
        ["soak"] => &[3, 4, 5],
        ["plant"] | ["sail"] => &[3, 4, 5],
        _ => &[],
    }
}

/// Every case of every argument of `cmd` (at `path`) and its subcommands.
fn flag_cases(exe: &'static str, cmd: &clap::Command, path: &mut Vec<String>, recorded: &Path, out: &mut Vec<Case>) {
    let p: Vec<&str> = path.iter().map(String::as_str).collect();
    // The top level of `sailtow` is `sailtow run` of the embedded scenario
    // (20 s): it has no argument of its own to test.
    let runs_something = !p.is_empty() || exe.ends_with("sailtow-floor");
    let args: Vec<&clap::Arg> =
        cmd.get_arguments().filter(|a| !matches!(a.get_id().as_str(), "help" | "version")).collect();
    if runs_something && !args.is_empty() {
        let b = base(&p, recorded);
        let shown = if exe.ends_with("sailtow-floor") { p[1..].join(" ") } else { p.join(" ") };
        for a in args {
            let id = a.get_id().as_str();
            let keep: Vec<OsString> =
                b.iter().filter(|(bid, _)| *bid != id || id == "set").map(|(_, tok)| OsString::from(tok)).collect();
            let mut tokens: Vec<(String, OsString)> = Vec::new();
            let takes_values = a.get_action().takes_values();
            match (a.get_long(), takes_values) {
                (Some(long), false) => {
                    tokens.push((format!("--{long}"), OsString::from(format!("--{long}"))));
                    tokens.push((format!("--{long}=x"), OsString::from(format!("--{long}=x"))));
                }
                (Some(long), true) => {
                    for v in flag_values() {
                        let mut t = OsString::from(format!("--{long}="));
                        t.push(&v);
                        tokens.push((format!("--{long}={}", short(&v)), t));
                    }
                }
                (None, _) => {
                    for v in flag_values() {
                        tokens.push((format!("<{id}> {}", short(&v)), v));
                    }
                }
            }
            for (label, tok) in tokens {
                let mut args: Vec<OsString> = path.iter().map(OsString::from).collect();
                if exe.ends_with("sailtow-floor") {
                    args.remove(0);
                }
                args.extend(keep.iter().cloned());
                args.push(tok);
                out.push(Case {
                    name: format!("{} {shown} {label}", exe_name(exe)),
                    exe,
                    args,
                    extra_ok: extra_ok(&p),
                });
            }
        }
    }
    for sc in cmd.get_subcommands() {
        let name = sc.get_name().to_string();
        // See the module doc: these wait 20 s for a peer.
        if exe.ends_with("sailtow-floor") && (name == "plant" || name == "sail") {
            continue;
        }
        path.push(name);
        flag_cases(exe, sc, path, recorded, out);
        path.pop();
    }
}

/// The standalone `sailtow-plant` and `sailtow-sail` binaries: the parsers
/// of `sailtow plant` and `sailtow sail` (driven in full above), each flag
/// with NaN, empty and non-UTF-8, from the same valid base.
fn bin_cases(recorded: &Path, out: &mut Vec<Case>) {
    let bins: [(&'static str, &str, clap::Command); 2] = [
        (env!("CARGO_BIN_EXE_sailtow-plant"), "plant", sailtow::cli::procs::PlantCli::command()),
        (env!("CARGO_BIN_EXE_sailtow-sail"), "sail", sailtow::cli::procs::SailCli::command()),
    ];
    let values = [OsString::from("nan"), OsString::from(""), OsString::from_vec(vec![0xff, 0xfe])];
    for (exe, role, cmd) in bins {
        let b = base(&[role], recorded);
        for a in cmd.get_arguments().filter(|a| !matches!(a.get_id().as_str(), "help" | "version")) {
            let (id, Some(long)) = (a.get_id().as_str(), a.get_long()) else { continue };
            let keep = b.iter().filter(|(bid, _)| *bid != id || id == "set").map(|(_, tok)| OsString::from(tok));
            let keep: Vec<OsString> = keep.collect();
            let tokens: Vec<OsString> = if a.get_action().takes_values() {
                values
                    .iter()
                    .map(|v| {
                        let mut t = OsString::from(format!("--{long}="));
                        t.push(v);
                        t
                    })
                    .collect()
            } else {
                vec![OsString::from(format!("--{long}"))]
            };
            for t in tokens {
                let name = format!("{} {}", exe_name(exe), short(&t));
                let args = keep.iter().cloned().chain([t]).collect();
                out.push(Case { name, exe, args, extra_ok: extra_ok(&[role]) });
            }
        }
    }
}

/// Every scenario key through `sailtow sim --set KEY=VALUE`.
fn key_cases(out: &mut Vec<Case>) {
    for k in sailtow::scenario::schema::SCHEMA {
        for v in key_values(k.kind) {
            let args = ["sim", "--quiet", "--out={case}/out", "--set=run.duration_s=50"]
                .iter()
                .map(OsString::from)
                .chain([OsString::from(format!("--set={}={v}", k.path))])
                .collect();
            out.push(Case {
                name: format!("sailtow sim --set {}={}", k.path, short(&OsString::from(&v))),
                exe: env!("CARGO_BIN_EXE_sailtow"),
                args,
                extra_ok: &[],
            });
        }
    }
}

/// A value as a failure message shows it (long ones cut).
fn short(v: &OsString) -> String {
    let s = v.to_string_lossy();
    if s.chars().count() > 24 {
        format!("{}… ({} bytes)", s.chars().take(12).collect::<String>(), v.len())
    } else {
        s.into()
    }
}

fn exe_name(exe: &str) -> &str {
    exe.rsplit('/').next().unwrap_or(exe)
}

/// Run case `n` in `dir`: its wall time, None when the property holds
/// (else what broke), and the pid it ran as.
fn run_case(n: usize, c: &Case, dir: &Path) -> (Duration, Option<String>, u32) {
    std::fs::create_dir_all(dir).expect("case folder");
    let subst = |a: &OsString| -> OsString {
        match a.to_str() {
            Some(s) => OsString::from(s.replace("{case}", &dir.display().to_string()).replace("{n}", &n.to_string())),
            None => a.clone(),
        }
    };
    let args: Vec<OsString> = c.args.iter().map(subst).collect();
    let log = dir.join("output.txt");
    let f = std::fs::File::create(&log).expect("output file");
    let t0 = Instant::now();
    let mut child = Command::new(c.exe)
        .args(&args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(f.try_clone().expect("output file"))
        .stderr(f)
        .process_group(0)
        .spawn()
        .expect("spawn");
    let pid = child.id();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break Some(st);
        }
        if t0.elapsed() > BOUND {
            // SAFETY: kill(2) on the process group this test created.
            unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let tail = || {
        let t = std::fs::read(&log).unwrap_or_default();
        let t = String::from_utf8_lossy(&t[t.len().saturating_sub(600)..]).into_owned();
        t.replace('\n', "\n      ")
    };
    let verdict = match status.map(|s| (s.code(), s)) {
        None => Some(format!("{}: still running after {BOUND:?}, killed", c.name)),
        Some((Some(code), _)) if (0..=2).contains(&code) || c.extra_ok.contains(&code) => None,
        Some((Some(code), _)) => Some(format!("{}: exit status {code}\n      {}", c.name, tail())),
        Some((None, s)) => Some(format!("{}: killed by a signal ({s:?})\n      {}", c.name, tail())),
    };
    let _ = std::fs::remove_dir_all(dir);
    (t0.elapsed(), verdict, pid)
}

#[test]
fn every_flag_and_key_with_garbage_ends_in_time_with_a_documented_status() {
    let _g = ipc_lock();
    // Only what this test's processes make counts as left over (the
    // leak check looks at its own run ids and pids, not at all of /dev/shm).
    let mut owned = leaks::Owned::new();
    let d = scratch("garbage");
    // A recorded run for `sailtow replay`.
    let recorded = d.join("recorded");
    let o = sailtow_owned(
        &mut owned,
        &[
            "run",
            "--quiet",
            "--out",
            recorded.to_str().unwrap(),
            "--set",
            "loop.mode=lockstep",
            "--set",
            "run.duration_s=50",
            "--set",
            "sail.count=2",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    owned = owned.folder(&recorded);
    // A Monte Carlo folder for `sailtow montecarlo merge`.
    let shard = mc_shard(&recorded);
    let o = sailtow_owned(
        &mut owned,
        &[
            "montecarlo",
            "--seeds",
            "2",
            "--out",
            shard.to_str().unwrap(),
            "--set",
            "run.duration_s=50",
            "--set",
            "sail.count=2",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut cases = Vec::new();
    let sailtow_exe: &'static str = env!("CARGO_BIN_EXE_sailtow");
    let floor_exe: &'static str = env!("CARGO_BIN_EXE_sailtow-floor");
    flag_cases(sailtow_exe, &sailtow::cli::Cli::command(), &mut Vec::new(), &recorded, &mut cases);
    flag_cases(floor_exe, &sailtow::floor::FloorCli::command(), &mut vec!["floor".into()], &recorded, &mut cases);
    bin_cases(&recorded, &mut cases);
    let flag_count = cases.len();
    key_cases(&mut cases);
    // Coverage: the enumeration found the commands and flags of the issue.
    for needle in [
        "sailtow bench --duration-s=nan",
        "sailtow deflect --output-step-days=1e-300",
        "sailtow soak --duration=-1",
        "sailtow design tight --p=inf",
        "sailtow scenario check <file>",
        "sailtow replay <run_dir>",
        "sailtow montecarlo --shard=1,,2",
        "sailtow montecarlo --case-timeout-s=1e-300",
        "sailtow montecarlo --dry-run",
        "sailtow montecarlo merge <dirs>",
        "sailtow montecarlo merge --out=",
        "sailtow plant --report-every-s=1e300",
        "sailtow-floor run --sails=1e300",
        "sailtow-plant --report-every-s=nan",
        "sailtow-sail --sail=",
        "sailtow sim --set loop.peer_timeout_s=1e300",
        "sailtow sim --set initial.offsets_m=[[1e300, 0, 0]]",
    ] {
        assert!(cases.iter().any(|c| c.name.starts_with(needle)), "no case {needle:?}");
    }

    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let times = Mutex::new(Vec::new());
    let pids = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..WORKERS {
            s.spawn(|| {
                loop {
                    let n = next.fetch_add(1, Ordering::Relaxed);
                    let Some(c) = cases.get(n) else { break };
                    let dir: PathBuf = d.join(format!("case-{n}"));
                    let (t, verdict, pid) = run_case(n, c, &dir);
                    times.lock().unwrap().push((t, n));
                    pids.lock().unwrap().push(pid);
                    if let Some(f) = verdict {
                        failures.lock().unwrap().push(f);
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    let mut times = times.into_inner().unwrap();
    times.sort_unstable_by(|a, b| b.cmp(a));
    let slowest: Vec<String> =
        times.iter().take(5).map(|(t, n)| format!("{:.1} s {}", t.as_secs_f64(), cases[*n].name)).collect();
    eprintln!(
        "garbage: {} cases ({flag_count} of flags, {} of scenario keys) in {:.1} s, {} failed; slowest: {}",
        cases.len(),
        cases.len() - flag_count,
        t0.elapsed().as_secs_f64(),
        failures.len(),
        slowest.join("; ")
    );
    assert!(
        failures.is_empty(),
        "{} of {} cases broke the property:\n  {}",
        failures.len(),
        cases.len(),
        failures.join("\n  ")
    );
    for n in 0..cases.len() {
        owned = owned.run(&format!("garbage-{n}"));
    }
    for pid in pids.into_inner().unwrap() {
        owned = owned.process(pid);
    }
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}
