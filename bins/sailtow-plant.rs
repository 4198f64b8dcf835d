//! `sailtow-plant`: the plant process of a real-time run. Usually started
//! by `sailtow run`; can be started by hand (docs/ICD.md).

fn main() -> std::process::ExitCode {
    sailtow::cli::procs::plant_main()
}
