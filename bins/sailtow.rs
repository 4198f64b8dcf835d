//! `sailtow`: the command line. All logic lives in `sailtow::cli`.

fn main() -> std::process::ExitCode {
    sailtow::cli::main()
}
