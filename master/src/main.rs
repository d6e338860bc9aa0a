//! `master`: run the master arm in real time. See the library docs.

use clap::Parser;
use std::process::ExitCode;

/// The master arm of the teleoperation system.
#[derive(Debug, Parser)]
#[command(name = "master", version, about)]
struct Args {
    #[command(flatten)]
    node: net::node::NodeArgs,
}

fn main() -> ExitCode {
    net::node::init_logging();
    let args = Args::parse();
    match master::run(args.node) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("master: error: {e:#}");
            ExitCode::from(net::exit::code_for(&e))
        }
    }
}
