//! `slave`: run the slave arm in real time. See the library docs.

use clap::Parser;
use std::process::ExitCode;

/// The slave arm of the teleoperation system.
#[derive(Debug, Parser)]
#[command(name = "slave", version, about)]
struct Args {
    #[command(flatten)]
    node: net::node::NodeArgs,
}

fn main() -> ExitCode {
    net::node::init_logging();
    let args = Args::parse();
    match slave::run(args.node) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("slave: error: {e:#}");
            ExitCode::from(net::exit::code_for(&e))
        }
    }
}
