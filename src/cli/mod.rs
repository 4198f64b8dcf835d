//! The `sailtow` command line (clap). `bins/sailtow.rs` only calls [`main`].

pub mod args;
pub mod bench;
mod deflect;
mod design;
mod host_check;
mod montecarlo;
mod paper;
pub mod procs;
pub mod progress;
mod replay;
pub mod run;
pub mod sails;
mod scenario;
pub mod sim;
pub mod soak;

use clap::{Args, Parser, Subcommand};
use std::process::ExitCode;

use crate::model::{Asteroid, Elements, Sail, constants::AU_M};

/// Formation-flying solar-sail gravity tractors (Gong, Li & BaoYin 2009).
#[derive(Debug, Parser)]
#[command(name = "sailtow", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without one, `sailtow run` on the embedded default scenario.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Displaced-orbit design: ω3, f_c0, β, SRP, stability and eigenvalues.
    Design(design::DesignArgs),
    /// Deflection of the asteroid's orbit by the towing formation.
    Deflect(deflect::DeflectArgs),
    /// The paper replication report: one row per quantitative claim.
    Paper(paper::PaperArgs),
    /// The in-process simulation of a scenario: trajectory, events, summary, plots.
    Sim(sim::SimArgs),
    /// The real-time loop: plant and per-sail processes over iceoryx2 shared memory.
    Run(run::RunArgs),
    /// The sail host's half of a run across two hosts: the link and the sails played here.
    Sails(sails::SailsArgs),
    /// The real-time loop for a long time: a report per period, /proc samples, a verdict and its exit status.
    #[command(after_help = soak::AFTER_HELP)]
    Soak(soak::SoakArgs),
    /// The loop against its floors (timer, IPC, threads), interleaved in one run.
    Bench(bench::BenchArgs),
    /// What this machine offers a real-time loop, and what it means for the figures.
    HostCheck(host_check::HostCheckArgs),
    /// Many seeds of the in-process simulation, aggregated.
    Montecarlo(montecarlo::MonteCarloArgs),
    /// Re-run a recorded run in lockstep with the same injected sequence; check it bit for bit.
    Replay(replay::ReplayArgs),
    /// The plant process of a run (what `sailtow run` starts; also `sailtow-plant`).
    #[command(hide = true)]
    Plant(procs::PlantCli),
    /// A sail process of a run (what `sailtow run` starts; also `sailtow-sail`).
    #[command(hide = true)]
    Sail(procs::SailCli),
    /// Scenario files.
    #[command(subcommand)]
    Scenario(scenario::ScenarioCmd),
}

/// Asteroid element overrides (default: Apophis as in the paper).
#[derive(Debug, Clone, Args)]
pub struct AsteroidArgs {
    /// Semi-major axis [AU].
    #[arg(long, value_name = "AU", default_value_t = crate::model::constants::APOPHIS_A_AU, value_parser = args::positive, allow_negative_numbers = true)]
    pub a_au: f64,
    /// Eccentricity, 0 ≤ e < 1.
    #[arg(long, value_name = "E", default_value_t = crate::model::constants::APOPHIS_E, value_parser = args::eccentricity, allow_negative_numbers = true)]
    pub e: f64,
    /// Inclination [deg].
    #[arg(long, value_name = "DEG", default_value_t = crate::model::constants::APOPHIS_I_DEG, value_parser = args::finite, allow_negative_numbers = true)]
    pub i_deg: f64,
    /// Argument of perihelion [deg].
    #[arg(long, value_name = "DEG", default_value_t = crate::model::constants::APOPHIS_ARGP_DEG, value_parser = args::finite, allow_negative_numbers = true)]
    pub argp_deg: f64,
    /// Longitude of the ascending node [deg].
    #[arg(long, value_name = "DEG", default_value_t = crate::model::constants::APOPHIS_RAAN_DEG, value_parser = args::finite, allow_negative_numbers = true)]
    pub raan_deg: f64,
    /// Asteroid mass [kg].
    #[arg(long, value_name = "KG", default_value_t = crate::model::constants::APOPHIS_MASS_KG, value_parser = args::positive, allow_negative_numbers = true)]
    pub asteroid_mass_kg: f64,
}

impl AsteroidArgs {
    /// The asteroid these flags describe.
    #[must_use]
    pub fn asteroid(&self) -> Asteroid {
        Asteroid {
            elements: Elements {
                a_m: self.a_au * AU_M,
                e: self.e,
                i_rad: self.i_deg.to_radians(),
                argp_rad: self.argp_deg.to_radians(),
                raan_rad: self.raan_deg.to_radians(),
            },
            mass_kg: self.asteroid_mass_kg,
        }
    }
}

/// Sail flags shared by several subcommands.
#[derive(Debug, Clone, Args)]
pub struct SailArgs {
    /// Number of sails on the ring.
    #[arg(long, value_name = "N", default_value_t = 6, value_parser = args::sails)]
    pub sails: u32,
    /// Mass of each sail [kg].
    #[arg(long, value_name = "KG", default_value_t = 2500.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub mass_kg: f64,
    /// Side of each square sail [m].
    #[arg(long, value_name = "M", default_value_t = 100.0, value_parser = args::positive, allow_negative_numbers = true)]
    pub side_m: f64,
    /// Sun angle γ [deg], 0 ≤ γ < 90.
    #[arg(long, value_name = "DEG", default_value_t = 35.0, value_parser = args::sun_angle_deg, allow_negative_numbers = true)]
    pub gamma_deg: f64,
}

impl SailArgs {
    /// The sail these flags describe.
    #[must_use]
    pub fn sail(&self) -> Sail {
        Sail { mass_kg: self.mass_kg, side_m: self.side_m, gamma_rad: self.gamma_deg.to_radians() }
    }
}

/// Number of worker threads for sweeps: the CPUs this process may use.
#[must_use]
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Parse the command line, run, and map the outcome to an exit status:
/// 0 on success, 2 for bad input (clap's and ours), 1 for other failures.
#[must_use]
pub fn main() -> ExitCode {
    // A closed pipe (`sailtow paper | head`) ends the program quietly, as
    // for any Unix filter, instead of panicking in println!.
    // SAFETY: restoring the default disposition of SIGPIPE before any
    // thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let result = match cli.command {
        None => run::run_loop(&run::RunArgs::default()),
        Some(Command::Design(a)) => design::run(&a),
        Some(Command::Deflect(a)) => deflect::run(&a),
        Some(Command::Paper(a)) => paper::run(&a),
        Some(Command::Sim(a)) => sim::run_sim(&a),
        Some(Command::Run(a)) => run::run_loop(&a),
        Some(Command::Sails(a)) => sails::run(&a),
        Some(Command::Soak(a)) => match soak::run_soak(&a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Some(Command::Bench(a)) => match bench::run_bench(&a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Some(Command::HostCheck(a)) => host_check::run(&a),
        Some(Command::Montecarlo(a)) => montecarlo::run_mc(&a),
        Some(Command::Replay(a)) => replay::run(&a),
        Some(Command::Plant(a)) => return procs::plant(a),
        Some(Command::Sail(a)) => return procs::sail(a),
        Some(Command::Scenario(c)) => match scenario::run(&c) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // Bad input (a scenario that does not validate) is status 2.
            ExitCode::from(if e.downcast_ref::<sim::BadScenario>().is_some() { 2 } else { 1 })
        }
    }
}
