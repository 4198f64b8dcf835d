//! sailtow: a hardware-in-the-loop style rehearsal rig for a formation of
//! solar-sail gravity tractors (Gong, Li & BaoYin, Celest Mech Dyn Astr
//! 105:159–177, 2009).
//!
//! The modules come in two groups. The pure core (listed once in
//! `src/pure-core.txt`) takes state and time as arguments and returns
//! values: it does no IO, reads no clock and knows no IPC. The shell around
//! it reads clocks, moves messages, writes files and parses the command line.

// Index loops read like the equations in the numerical kernels.
#![allow(clippy::needless_range_loop)]

// ── The pure core ─────────────────────────────────────────────────────────

/// Deflection of the asteroid's orbit, the ring's tow, the replication report.
pub mod analysis;
/// The formation laws: loose (eqs 29–33) and tight (eqs 34–41, 51).
pub mod control;
/// The displaced orbit: ω3, f_c0, stability, eigenvalues, the ring's reference points.
pub mod design;
/// Injection: sensor noise, actuator errors, f_p of eq 5, timing faults.
pub mod inject;
/// The cross-host link's frames and its clock-offset estimate (NTP's on-wire method).
pub mod link;
/// Formation metrics, events and the trajectory hash.
pub mod metrics;
/// Constants, Kepler orbit, frames, dynamics (eqs 10, 17/18), integrators.
pub mod model;
/// SVG line plots as strings.
pub mod plot;
/// The seeded random generator behind every draw.
pub mod rng;
/// Scenario files: every key once, validation, the validated types.
pub mod scenario;
/// The in-process simulation: setup, the sails' motion, `run`.
pub mod sim;
/// One tick of the sampled loop: every per-tick rule, written once.
pub mod tick;

// ── The shell ─────────────────────────────────────────────────────────────

/// The loop against its floors (timer, IPC, threads), interleaved: `sailtow bench`'s measurements.
pub mod bench;
/// The command line (clap): parse, call the library, print.
pub mod cli;
/// The only clock and timer code: the `Clock` trait, the real and the mock clock.
pub mod clock;
/// Finishing a run folder after the run: supervision.csv, summary.json's orchestrator keys, baseline, plots.
pub mod finish;
/// The library's floor: a minimal loop written directly on iceoryx2 (bench).
pub mod floor;
/// Regression gates of bench and soak against a stored baseline.
pub mod gate;
/// The live view: a run's channels over the Foxglove WebSocket protocol (`--live`).
pub mod live;
/// A command's scenario: file or embedded default, `--set` overrides; `BadScenario` (exit 2).
pub mod load;
/// hdrhistogram recorders, the interval log, `.hgrm`.
pub mod measure;
/// Monte Carlo campaigns: seeds, in-process or loop runs, aggregate, files.
pub mod montecarlo;
/// The wire types and service names (docs/ICD.md).
pub mod msg;
/// Two real hosts on one machine: network and mount namespaces joined by a veth pair (tests, bench; root only).
pub mod netns;
/// The plant and sail loops over a transport (iceoryx2, crossbeam), pacing, reports.
pub mod node;
/// Spawn, supervise and collect the processes of a run.
pub mod orchestrate;
/// /proc readings: RSS, faults, context switches, real-time settings.
pub mod procfs;
/// run.mcap: the run folder as one MCAP recording (Foxglove), written after the run.
pub mod recording;
/// Real-time settings each process applies to itself.
pub mod rt;
/// Every file of a run folder: format, writer, reader.
pub mod runfolder;
/// The soak's /proc sampler, what it measured, the verdict and soak.json.
pub mod soak;

#[cfg(test)]
mod tests {
    /// The pure-core list, ARCHITECTURE.md's code map and `.ci/run` agree.
    #[test]
    fn the_pure_core_is_listed_once_and_architecture_md_marks_the_same_paths() {
        let root = env!("CARGO_MANIFEST_DIR");
        let list = std::fs::read_to_string(format!("{root}/src/pure-core.txt")).unwrap();
        let core: Vec<&str> = list.lines().filter(|l| !l.starts_with('#') && !l.is_empty()).collect();
        let arch = std::fs::read_to_string(format!("{root}/ARCHITECTURE.md")).unwrap();
        // Code-map rows: | `path`, … | what | pure |
        let mut marked = Vec::new();
        for row in arch.lines().filter(|l| l.starts_with("| `src/")) {
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let pure = cells[cells.len() - 2].starts_with("yes");
            let mut dir = String::new();
            for path in cells[1].split(',').filter_map(|c| c.trim().strip_prefix('`')?.strip_suffix('`')) {
                // `src/model/constants.rs`, `body.rs`: a bare name is in the first one's folder.
                let path = if path.starts_with("src/") {
                    dir = path.rsplit_once('/').map_or(String::new(), |(d, _)| d.to_string());
                    path.trim_end_matches('/').to_string()
                } else {
                    format!("{dir}/{}", path.trim_end_matches('/'))
                };
                let path = path.as_str();
                let listed = core.iter().any(|c| path == *c || path.starts_with(&format!("{c}/")));
                assert_eq!(pure, listed, "ARCHITECTURE.md marks {path} pure = {pure}; src/pure-core.txt says {listed}");
                marked.push(path.to_string());
            }
        }
        for c in &core {
            assert!(
                marked.iter().any(|m| m == c || m.starts_with(&format!("{c}/"))),
                "{c} is not in ARCHITECTURE.md's code map"
            );
        }
        let ci = std::fs::read_to_string(format!("{root}/.ci/run")).unwrap();
        assert!(ci.contains("src/pure-core.txt"), ".ci/run reads the list");
    }
}
