//! `sailtow-floor run …`: the library's floor of `sailtow bench`, a minimal
//! plant-and-sails loop written directly on iceoryx2 (src/floor.rs).

use clap::Parser;

fn main() -> std::process::ExitCode {
    match sailtow::floor::main(sailtow::floor::FloorCli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sailtow-floor: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
