//! `teleop`: the command-line front door. Parses arguments, loads the scenario, calls library
//! code, writes run folders, maps errors to exit codes (0 success, 2 bad input, 1 failure).
//! No physics here: that is `common`'s.

mod output;
mod sim_cmd;
mod trajectory;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Bilateral teleoperation with an adaptive gravity regulator under time-varying delays.
#[derive(Debug, Parser)]
#[command(name = "teleop", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario offline (both arms in one process), write trajectory.csv and summary.json.
    Sim(sim_cmd::SimArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim_cmd::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("teleop: error: {err:#}");
            ExitCode::from(net::exit::code_for(&err))
        }
    }
}
