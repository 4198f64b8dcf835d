//! The one integration-test binary. Modules:
//! - `cli`: the `sailtow` command line as a user runs it (exit codes,
//!   JSON keys, files written, error texts).

mod cli;
mod scenario;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Run the `sailtow` binary with `args`.
pub fn sailtow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sailtow")).args(args).output().expect("sailtow runs")
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sailtow-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// Parse stdout as JSON, with the output in the panic message otherwise.
pub fn json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}
