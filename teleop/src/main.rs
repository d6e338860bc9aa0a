//! `teleop`: the command-line front door. Parses arguments, loads the scenario, calls library
//! code, writes run folders, maps errors to exit codes (0 success, 2 bad input, 1 failure).
//! No physics here: that is `common`'s.

mod bench;
mod certs;
mod channel_cmd;
mod compare;
mod contact;
mod output;
mod paper;
mod par;
mod progress;
mod report;
mod run;
mod sim_cmd;
mod sweep;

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
    /// Run a scenario in real time as three processes (master, slave, channel emulator) over
    /// Zenoh on loopback, then write the merged logs, timing and channel figures.
    Run(run::RunArgs),
    /// Run a grid of master gains (Km, Bm) offline on all cores and map the empirical
    /// stability region against condition (11).
    Sweep(sweep::SweepArgs),
    /// Compare coupling laws on links and tasks: a matrix of offline runs on all cores,
    /// compare.csv and REPORT.md with its tables and heat maps.
    Compare(compare::CompareArgs),
    /// Benchmarks: the offline simulator, the real-time loops, the channel emulator.
    Bench(bench::BenchArgs),
    /// Merge the logs of a distributed run started by hand (three terminals, compose) into
    /// trajectory.csv, summary.json and figures.
    Collect(run::CollectArgs),
    /// The channel model's tools: record a run's applied delays as trace files, run the
    /// space-link presets.
    Channel(channel_cmd::ChannelArgs),
    /// Make a CA and one certificate per program for the secure mode (`--tls DIR`).
    Certs(certs::CertsArgs),
    /// Succeed if an address accepts TCP connections (compose healthchecks).
    #[command(hide = true)]
    Healthcheck(run::HealthcheckArgs),
    /// Render the figures of a run folder (PNG and SVG in DIR/plots/).
    Report(report::ReportArgs),
    /// Reproduce Section 4 of the paper: eight cases, their figures and REPORT.md.
    Paper(paper::PaperArgs),
    /// The slave in contact with a wall, by gravity mode: five cases, their figures and
    /// REPORT.md.
    Contact(contact::ContactArgs),
    /// The master program (what `teleop run` starts; also the `master` binary).
    #[command(hide = true)]
    Master(net::node::NodeArgs),
    /// The slave program (what `teleop run` starts; also the `slave` binary).
    #[command(hide = true)]
    Slave(net::node::NodeArgs),
    /// The channel emulator (what `teleop run` starts; also the `channel-emulator` binary).
    #[command(hide = true, name = "channel-emulator")]
    ChannelEmulator(net::node::EmulatorArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim_cmd::run(args),
        Command::Run(args) => run::run(args),
        Command::Report(args) => report::run(args),
        Command::Collect(args) => run::collect(args),
        Command::Healthcheck(args) => run::healthcheck(args),
        Command::Certs(args) => certs::run(args),
        Command::Channel(args) => channel_cmd::run(args),
        Command::Paper(args) => paper::run(args),
        Command::Contact(args) => contact::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Master(args) => {
            net::node::init_logging();
            master::run(args)
        }
        Command::Slave(args) => {
            net::node::init_logging();
            slave::run(args)
        }
        Command::ChannelEmulator(args) => {
            net::node::init_logging();
            channel_emulator::run(args)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("teleop: error: {err:#}");
            ExitCode::from(runfolder::exit::code_for(&err))
        }
    }
}
