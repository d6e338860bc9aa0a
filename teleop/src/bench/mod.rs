//! `teleop bench`: the benchmarks with stated goals, one file each, and `BENCHMARKS.md`.
//!
//! - `sim`: offline paper runs in process, each delay model and coupling law (goal: a 20 s
//!   run in under 5 ms), with `run.mcap` in each encoding, the whole `teleop sim` (goal: 12 ms
//!   with its default outputs; `--baseline BIN` times another build beside it), and a 10 x 10
//!   `(Km, Bm)` sweep against 100 invocations of `teleop sim` (goal: at least 50 times faster).
//! - `loop`: the arms' tick lateness at 1 kHz and 4 kHz, with the other two programs running,
//!   for each sleep strategy (goal: p99 <= 1 ms at 1 kHz).
//! - `lockstep`: how fast virtual time runs across the three processes, against the channel's
//!   lookahead (goal: a 20 s paper run in at most 1 s).
//! - `channel`: delay accuracy and CPU of one emulator under N synthetic 1 kHz streams (goals:
//!   p50 <= 0.2 ms, p99 <= 1 ms at 2 streams; 100 streams with p99 <= 1 ms); `--json FILE`.
//! - `link`: `teleop link` under ROS 2 traffic, 20 topics at 1 kHz and 1 MB images at 30 Hz
//!   through a 1.3 s link (goal: its delay error p99 <= 1 ms), its CPU and memory.
//! - `live`: what the live view and a connected client cost the arms.
//! - `pairs`: how many teleoperation pairs one emulator holds in real time (goal: 4).
//! - `memory`: peak memory of offline and real-time runs of growing length (goal: flat).
//!
//! Figures are medians over repeated runs with their spread (min..max); nothing here is
//! asserted by the test suite. `bench all` rewrites only the measured sections of
//! `BENCHMARKS.md` (between their `<!-- bench:NAME -->` markers, [`report`]); the prose around
//! them is the file's own.

mod channel;
mod compare;
mod link;
mod live;
mod lockstep;
mod memory;
mod pairs;
mod report;
mod sim;
mod tick_loop;

use channel::{bench_channel, ChannelBenchJson};
use compare::bench_compare;
use link::bench_link;
use live::bench_live;
use lockstep::bench_lockstep;
use memory::bench_memory;
use pairs::bench_pairs;
use sim::bench_sim;
use tick_loop::bench_loop;

use crate::run;
use crate::sweep;
use anyhow::{Context, Result};
use common::scenario::{Scenario, PAPER_TOML};
use common::sim::{simulate, DelayModel};
use net::clock::{Clock, SleepStrategy, SystemClock};
use net::session::{Keys, Mode, ZenohArgs};
use net::wire::{decode, encode, ClockMode, DeliveryMsg, StateMsg};
use runfolder::scenario::LoadedScenario;
use runfolder::timing::{spread, Spread};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// Arguments of `teleop bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub which: Which,
    /// Also write the measured section(s) into FILE (e.g. BENCHMARKS.md), between their
    /// `<!-- bench:NAME -->` markers; the rest of the file is kept.
    #[arg(long, value_name = "FILE", global = true)]
    pub write: Option<PathBuf>,
}

/// Which benchmark.
#[derive(Debug, clap::Subcommand)]
pub enum Which {
    /// Offline simulator and sweep.
    Sim {
        /// Repetitions of the paper run per delay model.
        #[arg(long, default_value_t = 50)]
        runs: usize,
        /// Another `teleop` program (say, one built from an older commit) whose whole
        /// `teleop sim` is timed side by side with this one's.
        #[arg(long, value_name = "BIN")]
        baseline: Option<PathBuf>,
    },
    /// Real-time arm loops (each case is a `teleop run`).
    Loop {
        /// Length of each case, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// Lockstep speed against the lookahead (each case is a `teleop run --clock lockstep`).
    Lockstep {
        /// Repetitions per case.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Another `teleop` program whose `teleop run --clock lockstep` is timed side by side
        /// with this one's, the runs alternating.
        #[arg(long, value_name = "BIN")]
        baseline: Option<PathBuf>,
    },
    /// Channel emulator accuracy and capacity.
    Channel {
        /// Stream counts to try, comma-separated.
        #[arg(long, default_value = "2,10,50,100,200")]
        streams: String,
        /// Length of each case, s.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Also write the figures as JSON (per stream count: emulator error p50, p99, max in
        /// us, delivered, sent), to compare from run to run.
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
        /// Another `teleop` program whose channel emulator is measured beside this one's, the
        /// two alternating at each stream count under the same load generator.
        #[arg(long, value_name = "BIN")]
        baseline: Option<PathBuf>,
    },
    /// `teleop link` under ROS 2 traffic: small messages at 1 kHz on each of `--topics`
    /// topics and 1 MB images at 30 Hz, through a constant 1.3 s link.
    Link {
        /// Topics of small messages.
        #[arg(long, default_value_t = 20)]
        topics: usize,
        /// Length of the traffic, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Runs, one table row each.
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// Tick lateness with and without the live view and a connected client (each case is a
    /// `teleop run`).
    Live {
        /// Length of each run, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Runs per case (the cases alternate).
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// How many pairs one channel emulator holds in real time (each a `teleop run --pairs N`).
    Pairs {
        /// Pair counts to try, comma-separated.
        #[arg(long, default_value = "1,2,4,6,8")]
        pairs: String,
        /// Length of each case, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// The default `teleop compare` matrix as a whole process, without and with `--tune`.
    Compare {
        /// Repetitions of each case.
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// Peak memory of offline and real-time runs of growing length (it should not grow).
    Memory {
        /// Offline run lengths, s, comma-separated (`teleop sim`, continuous model).
        #[arg(long, default_value = "3600,86400")]
        offline_s: String,
        /// Real-time run lengths, s, comma-separated (`teleop run`).
        #[arg(long, default_value = "30,300")]
        realtime_s: String,
    },
    /// All of them (about 15 minutes), each section written into BENCHMARKS.md (or
    /// `--write FILE`).
    All,
}

pub fn run(args: BenchArgs) -> Result<()> {
    let write = match &args.which {
        Which::All => Some(args.write.clone().unwrap_or_else(|| "BENCHMARKS.md".into())),
        _ => args.write.clone(),
    };
    // Refuse a file that cannot be written before minutes of measuring, not after.
    if let Some(path) = &write {
        if let Err(e) = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(path)
        {
            return Err(
                runfolder::exit::BadInput(format!("--write {}: {e}", path.display())).into(),
            );
        }
    }
    let sections = sections(args.which)?;
    for (_, md) in &sections {
        println!("{md}");
    }
    if let Some(path) = &write {
        report::write(path, &sections)?;
        println!(
            "wrote the {} section(s) of {}",
            sections
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
            path.display()
        );
    }
    Ok(())
}

/// How a `--baseline` program is named in a table, after checking it exists (bad input, exit
/// 2, if not): its file name only, for where it lies on this machine is nobody's business.
pub(super) fn baseline_name(bin: &Path) -> Result<String> {
    if !bin.is_file() {
        return Err(runfolder::exit::BadInput(format!(
            "--baseline {}: no such program",
            bin.display()
        ))
        .into());
    }
    let file = bin.file_name().unwrap_or(bin.as_os_str());
    Ok(format!("baseline `{}`", file.to_string_lossy()))
}

/// Run the benchmark(s) asked for: each section's name and markdown.
fn sections(which: Which) -> Result<Vec<(&'static str, String)>> {
    let bad = |why: String| -> anyhow::Error { runfolder::exit::BadInput(why).into() };
    let check_seconds = |seconds: f64| {
        if seconds > 0.0 && seconds <= 3600.0 {
            Ok(())
        } else {
            Err(bad(format!(
                "--seconds {seconds}: expected a length in (0, 3600] s"
            )))
        }
    };
    Ok(match which {
        Which::Sim { runs, baseline } => vec![("sim", bench_sim(runs, baseline.as_deref())?)],
        Which::Loop { seconds } => {
            check_seconds(seconds)?;
            vec![("loop", bench_loop(seconds)?)]
        }
        Which::Lockstep { runs, baseline } => {
            vec![("lockstep", bench_lockstep(runs, baseline.as_deref())?)]
        }
        Which::Compare { runs } => vec![("compare", bench_compare(runs)?)],
        Which::Link {
            topics,
            seconds,
            runs,
        } => {
            check_seconds(seconds)?;
            if !(1..=1000).contains(&topics) {
                return Err(bad(format!("--topics {topics}: expected 1 to 1000")));
            }
            vec![("link", bench_link(topics, seconds, runs)?)]
        }
        Which::Live { seconds, runs } => {
            check_seconds(seconds)?;
            vec![("live", bench_live(seconds, runs)?)]
        }
        Which::Pairs { pairs, seconds } => {
            let counts = parse_counts(&pairs)?;
            if counts.iter().any(|&n| n > net::node::MAX_SESSIONS) {
                return Err(bad(format!(
                    "--pairs {pairs:?}: expected 1 to {} pairs",
                    net::node::MAX_SESSIONS
                )));
            }
            check_seconds(seconds)?;
            vec![("pairs", bench_pairs(&counts, seconds)?)]
        }
        Which::Memory {
            offline_s,
            realtime_s,
        } => {
            let (a, b) = (parse_lengths(&offline_s)?, parse_lengths(&realtime_s)?);
            vec![("memory", bench_memory(&a, &b)?)]
        }
        Which::Channel {
            streams,
            seconds,
            json,
            baseline,
        } => {
            let counts = parse_counts(&streams)?;
            check_seconds(seconds)?;
            if let Some(path) = &json {
                std::fs::write(path, b"")
                    .map_err(|e| bad(format!("--json {}: {e}", path.display())))?;
            }
            let (md, cases) = bench_channel(&counts, seconds, baseline.as_deref())?;
            if let Some(path) = &json {
                runfolder::files::write_json(path, &ChannelBenchJson { seconds, cases })?;
                println!("wrote {}", path.display());
            }
            vec![("channel", md)]
        }
        Which::All => vec![
            ("machine", format!("Machine: {}\n", machine())),
            ("sim", bench_sim(50, None)?),
            ("loop", bench_loop(10.0)?),
            ("lockstep", bench_lockstep(5, None)?),
            (
                "channel",
                bench_channel(&[2, 10, 50, 100, 200], 5.0, None)?.0,
            ),
            ("live", bench_live(10.0, 3)?),
            ("pairs", bench_pairs(&[1, 2, 4, 6, 8], 10.0)?),
            ("memory", bench_memory(&[3600.0, 86400.0], &[30.0, 300.0])?),
            ("compare", bench_compare(3)?),
            ("link", bench_link(20, 10.0, 3)?),
        ],
    })
}

pub(super) fn parse_lengths(s: &str) -> Result<Vec<f64>> {
    if s.trim().is_empty() {
        return Ok(Vec::new());
    }
    s.split(',')
        .map(|c| {
            c.trim()
                .parse::<f64>()
                .ok()
                .filter(|d| *d > 0.0 && *d <= 1e5)
                .ok_or_else(|| {
                    runfolder::exit::BadInput(format!(
                        "{s:?}: expected run lengths in (0, 100000] s separated by commas"
                    ))
                    .into()
                })
        })
        .collect()
}

pub(super) fn parse_counts(s: &str) -> Result<Vec<usize>> {
    s.split(',')
        .map(|c| {
            c.trim()
                .parse::<usize>()
                .ok()
                .filter(|n| (1..=1000).contains(n))
                .ok_or_else(|| {
                    runfolder::exit::BadInput(format!(
                        "--streams {s:?}: expected counts in 1..=1000 separated by commas"
                    ))
                    .into()
                })
        })
        .collect()
}

pub(super) fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    format!(
        "{cores} cores ({cpu}), Linux {}, a shared VM whose virtual CPUs stall now and then",
        kernel.trim()
    )
}

pub(super) fn ms(s: &Spread) -> String {
    format!("{:.2} ms [{:.2}, {:.2}]", s.p50, s.min_value, s.max)
}

/// Wall times in ms of `n` calls of `f`.
pub(super) fn time_ms(n: usize, mut f: impl FnMut()) -> Spread {
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    spread(&mut v)
}

/// Median and range of `v`.
pub(super) fn med_range(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}
