//! `teleop`: the command-line front door. Parses arguments, loads the scenario, calls library
//! code, writes run folders, maps errors to exit codes (0 success, 2 bad input, 1 failure).
//! No physics here: that is `common`'s.
//!
//! A library with a thin binary (`src/main.rs`) so that the tests parse the command lines of
//! the README and the guide with this very parser ([`Cli`]): a flag renamed here but not in the
//! docs fails them.

mod arm_cmd;
mod bench;
mod certs;
mod channel_cmd;
mod chaos;
mod compare;
mod contact;
mod link_cmd;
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

/// What `teleop` with no command prints: the tour of the front page, one line a command.
pub const TOUR: &str = "\
teleop: bilateral teleoperation over a long, irregular link. A master arm here, a slave arm in
orbit or on the Moon, the paper's adaptive P+d coupling and three laws from the literature,
offline in milliseconds or as three real-time processes over Zenoh.

A short tour (from the repository's root; `cargo run --release -p teleop -- ARGS` is `teleop ARGS`):
  teleop sim                               the paper's scenario offline: runs/sim-paper/
  teleop run                               the same as three real-time processes over Zenoh (20 s)
  teleop run --clock lockstep              the same in virtual time, byte for byte the offline run
  teleop compare                           4 coupling laws x 7 links x 3 tasks: runs/compare/REPORT.md
  teleop run --operator keyboard           drive the master yourself: arrows, space, q
  teleop run --live                        watch it live in Foxglove: ws://127.0.0.1:8765
  teleop run --ros2            each arm a ROS 2 node: ros2 topic echo /teleop/slave/joint_states
  teleop link --from-domain 0 --to-domain 1 --topic /cmd_vel --preset iss-tdrss   any ROS 2 topics through the link
  teleop paper                             the paper's Section 4 reproduced: runs/paper-report/
  teleop chaos --runs 20                   a seeded fault campaign: kills, stops, garbage; runs/chaos/
  docker/build.sh && docker-compose run --rm report      the three programs in containers
  teleop certs certs && teleop run --tls certs           mutual TLS and access rules
  channel-emulator --listen tcp/0.0.0.0:7447 --session m1     three hosts: docs/guide/by-hand.md

Each command's flags: `teleop help COMMAND` or `teleop COMMAND --help`.
The guide, a chapter a topic: docs/guide/README.md.";

/// Bilateral teleoperation with an adaptive gravity regulator under time-varying delays.
#[derive(Debug, Parser)]
#[command(name = "teleop", version, about, long_about = None, after_help = TOUR)]
pub struct Cli {
    /// What to do; without one, `teleop` prints the tour.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The commands; the hidden ones are the three programs `teleop run` starts.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario offline (both arms in one process), write trajectory.csv and summary.json.
    #[command(after_help = "Examples:
  teleop sim                                   the paper's scenario, runs/sim-paper/
  teleop sim --scenario scenarios/mars.toml --delay-model sampled
  teleop sim --set 'coupling.law=\"wave\"' --no-plots

Guide: docs/guide/scenarios.md")]
    Sim(sim_cmd::SimArgs),
    /// Run a scenario in real time as three processes (master, slave, channel emulator) over
    /// Zenoh on loopback, then write the merged logs, timing and channel figures.
    #[command(after_help = "Examples:
  teleop run                                   the paper's scenario, 20 s, runs/paper/
  teleop run --clock lockstep                  virtual time: equal to `teleop sim --delay-model sampled`
  teleop run --operator keyboard               you drive the master (arrows, space, q)
  teleop run --live                            Foxglove live view on ws://127.0.0.1:8765
  teleop run --pairs 4 --no-plots              four pairs through one relay

Guide: docs/guide/lockstep.md, docs/guide/operator.md")]
    Run(run::RunArgs),
    /// Run a grid of master gains (Km, Bm) offline on all cores and map the empirical
    /// stability region against condition (11).
    #[command(after_help = "Example:
  teleop sweep --km 10:2000:10 --bm 0.5:60:10  100 runs, runs/sweep/stability.png

Guide: docs/guide/paper.md")]
    Sweep(sweep::SweepArgs),
    /// Compare coupling laws on links and tasks: a matrix of offline runs on all cores,
    /// compare.csv and REPORT.md with its tables and heat maps.
    #[command(after_help = "Examples:
  teleop compare                               the default matrix, runs/compare/REPORT.md
  teleop compare --laws paper,wave --links iss-tdrss --tasks free --seeds 1
  teleop compare --cell wave/iss-tdrss/free/1 --out runs/cell

Guide: docs/guide/compare.md")]
    Compare(compare::CompareArgs),
    /// Benchmarks: the offline simulator, the real-time loops, the channel emulator.
    #[command(after_help = "Examples:
  teleop bench sim                             the offline simulator, BENCHMARKS.md section 1
  teleop bench all                             every benchmark (about 15 minutes)

Guide: docs/guide/performance.md")]
    Bench(bench::BenchArgs),
    /// Merge the logs of a distributed run started by hand (three terminals, compose) into
    /// trajectory.csv, summary.json and figures.
    #[command(after_help = "Example:
  teleop collect runs/live                     after the three programs ran by hand

Guide: docs/guide/by-hand.md")]
    Collect(run::CollectArgs),
    /// The channel model's tools: record a run's applied delays as trace files, run the
    /// space-link presets.
    #[command(after_help = "Examples:
  teleop channel presets                       every link preset, runs/links/REPORT.md
  teleop channel record runs/paper             a run's channel as trace files and replay.toml

Guide: docs/guide/channels.md")]
    Channel(channel_cmd::ChannelArgs),
    /// Arms from URDF: a chain's kinematics and dynamics at given or random states.
    #[command(after_help = "Examples:
  teleop arm inspect planar-2link --tip tip --q 0.3,1.2 --gravity 0,-9.81,0
  teleop arm inspect arms/planar-2link.urdf --tip tip --random 5 --seed 1 --json

Guide: docs/guide/arms.md")]
    Arm(arm_cmd::ArmArgs),
    /// The space link for any ROS 2 system: topics taken on one ROS 2 domain, republished on
    /// another at the due time the channel model gives each message (any type, unchanged).
    #[command(after_help = "Examples:
  teleop link --from-domain 0 --to-domain 1 --topic /cmd_vel --reverse-topic /odom --preset iss-tdrss
  teleop link --from-domain 0 --to-domain 1 --topic /camera/image_raw --netem 'delay 1300ms loss 1%' --seed 7 --duration-s 60

Guide: docs/guide/ros2.md")]
    Link(link_cmd::LinkArgs),
    /// A seeded fault campaign: runs of the three programs with kills, stops, a SIGTERM and
    /// garbage drawn from the seed at ticks, every run's invariants checked, campaign.csv
    /// and REPORT.md; a failed run is one command to replay.
    #[command(after_help = "Examples:
  teleop chaos --runs 20 --seed 1              lockstep: the same seed, the same table byte for byte
  teleop chaos --runs 10 --clock real --faults stop,kill-relay
  teleop chaos --replay 1:7                    run 7 of seed 1 alone

Guide: docs/guide/chaos.md")]
    Chaos(chaos::ChaosArgs),
    /// Make a CA and one certificate per program for the secure mode (`--tls DIR`).
    #[command(after_help = "Example:
  teleop certs certs && teleop run --tls certs

Guide: docs/guide/secure.md")]
    Certs(certs::CertsArgs),
    /// Succeed if an address accepts TCP connections (compose healthchecks).
    #[command(hide = true)]
    Healthcheck(run::HealthcheckArgs),
    /// Render the figures of a run folder (PNG and SVG in DIR/plots/).
    #[command(after_help = "Example:
  teleop report runs/sim-paper                 runs/sim-paper/plots/

Guide: docs/guide/viewing.md")]
    Report(report::ReportArgs),
    /// Reproduce Section 4 of the paper: eight cases, their figures and REPORT.md.
    #[command(after_help = "Examples:
  teleop paper                                 eight cases offline, runs/paper-report/REPORT.md
  teleop paper --distributed                   also through the three processes

Guide: docs/guide/paper.md")]
    Paper(paper::PaperArgs),
    /// The slave in contact with a wall, by gravity mode: five cases, their figures and
    /// REPORT.md.
    #[command(after_help = "Example:
  teleop contact                               runs/contact-report/REPORT.md

Guide: docs/guide/contact.md")]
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

/// Run the command line: parse, dispatch, map the error to its exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let Some(command) = cli.command else {
        println!("{TOUR}");
        return ExitCode::SUCCESS;
    };
    let result = match command {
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
        Command::Chaos(args) => chaos::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Arm(args) => arm_cmd::run(args),
        Command::Link(args) => {
            net::node::init_logging();
            link_cmd::run(args)
        }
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
            // Not `eprintln!`, which panics if stderr cannot be written (a full disk).
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr(), "teleop: error: {err:#}");
            ExitCode::from(runfolder::exit::code_for(&err))
        }
    }
}
