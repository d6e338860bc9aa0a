//! `channel-emulator`: run the delay-injecting relay. See the library docs.

use clap::Parser;
use std::process::ExitCode;

/// Relay master and slave states with the scenario's delays Tm(t) and Ts(t).
#[derive(Debug, Parser)]
#[command(name = "channel-emulator", version, about)]
struct Args {
    #[command(flatten)]
    node: net::node::NodeArgs,
}

fn main() -> ExitCode {
    net::node::init_logging();
    let args = Args::parse();
    match channel_emulator::run(args.node) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("channel-emulator: error: {e:#}");
            ExitCode::from(net::exit::code_for(&e))
        }
    }
}
