//! `sailtow scenario check`: the shipped scenarios validate; every file in
//! tests/data/bad fails with status 2 and the messages its `# expect:`
//! lines name.

use std::path::{Path, PathBuf};

use super::sailtow;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn check(file: &Path, sets: &[&str]) -> std::process::Output {
    let mut args = vec!["scenario", "check", file.to_str().expect("utf-8 path")];
    for s in sets {
        args.extend(["--set", s]);
    }
    sailtow(&args)
}

fn bad_files() -> Vec<PathBuf> {
    let dir = root().join("tests/data/bad");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn shipped_scenarios_validate() {
    for f in ["config/loose.toml", "config/loose-literal.toml", "config/tight.toml", "config/rehearsal.toml"] {
        let o = check(&root().join(f), &[]);
        assert!(o.status.success(), "{f}: {:?}\n{}", o.status, text(&o.stderr));
        let out = text(&o.stdout);
        assert!(out.contains("is valid") && out.contains("6 sails"), "{f}: {out}");
    }
}

#[test]
fn every_bad_scenario_fails_with_the_expected_messages() {
    let files = bad_files();
    assert!(files.len() >= 8, "expected at least 8 files in tests/data/bad, found {}", files.len());
    for f in files {
        let src = std::fs::read_to_string(&f).unwrap();
        let expects: Vec<&str> = src.lines().filter_map(|l| l.strip_prefix("# expect: ")).collect();
        assert!(!expects.is_empty(), "{}: no `# expect: ` line", f.display());
        let o = check(&f, &[]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {:?}\n{err}", f.display(), o.status);
        assert!(err.starts_with(&format!("error: scenario {}: ", f.display())), "{}: {err}", f.display());
        for e in expects {
            assert!(err.contains(e), "{}: stderr lacks {e:?}:\n{err}", f.display());
        }
        assert!(o.stdout.is_empty(), "{}: a failed check prints nothing on stdout", f.display());
    }
}

#[test]
fn overrides_on_the_command_line() {
    let loose = root().join("config/loose.toml");
    let o = check(&loose, &["sail.count=4", "dynamics.model=simplified", "controller.kind=tight"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(out.contains("4 sails") && out.contains("simplified") && out.contains("tight controller"), "{out}");

    let o = check(&loose, &["junk", "sail.colour=red", "sail.mass_kg=-1"]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("3 problem(s)"), "{err}");
    assert!(err.contains("--set needs KEY=VALUE"), "{err}");
    assert!(err.contains("sail.colour = red: unknown key in --set; allowed in [sail]"), "{err}");
    assert!(err.contains("sail.mass_kg = -1: must be a finite number > 0"), "{err}");
}

#[test]
fn unreadable_scenario_is_status_2_and_names_the_path() {
    let missing = root().join("tests/data/no-such-scenario.toml");
    let o = check(&missing, &[]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot read scenario") && err.contains("no-such-scenario.toml"), "{err}");
}
