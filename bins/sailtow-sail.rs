//! `sailtow-sail --sail I`: one sail's controller process. Usually started
//! by `sailtow run`; can be started by hand, or replaced by a user's own
//! controller that follows docs/ICD.md.

fn main() -> std::process::ExitCode {
    sailtow::cli::procs::sail_main()
}
