//! What every real-time program shares: its flags, logging, and the stop flag set by SIGINT
//! and SIGTERM.

use crate::clock::SleepStrategy;
use crate::session::ZenohArgs;
use crate::wire::ClockMode;
use anyhow::Result;
use common::scenario::Ros2Config;
use common::Side;
use runfolder::scenario::ScenarioArgs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Flags every real-time program takes: the master's and the slave's all, the channel
/// emulator's shared part ([`EmulatorArgs`] adds its own).
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Session name: namespaces every key expression (`teleop/<session>/...`), so several runs
    /// can share one network.
    #[arg(long, default_value = "default")]
    pub session: String,
    /// Folder for this program's logs (CSV and JSON).
    #[arg(long, value_name = "DIR", default_value = "runs/live")]
    pub out: PathBuf,
    /// How long to wait for the other programs before giving up, s.
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout_s: f64,
    /// How the real-time loop waits for its deadlines.
    #[arg(long, value_enum, default_value_t = SleepStrategy::SleepSpin)]
    pub sleep: SleepStrategy,
    /// `real`: wall-clock deadlines. `lockstep`: virtual time, each tick as soon as its inputs
    /// are known; reproduces `teleop sim --delay-model sampled` exactly. All three programs
    /// must use the same.
    #[arg(long, value_enum, default_value_t = ClockMode::Real)]
    pub clock: ClockMode,
    /// Lockstep: give up when no progress is possible for this long (a stopped or dead
    /// program), s.
    #[arg(long, default_value_t = 20.0)]
    pub stall_timeout_s: f64,
    /// Publish this program's side of the run to ROS 2 (rmw_zenoh's conventions, through
    /// hiroz): the scenario's `[ros2]`, or its defaults (domain 0, namespace `/teleop`,
    /// 100 Hz) when it has none. A scenario with `[ros2]` turns it on without the flag.
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 namespace of this program's node, in place of `[ros2] namespace` (`teleop
    /// run --pairs` gives each pair its own: `/teleop/pair_0`, ...).
    #[arg(long, value_name = "NS")]
    pub ros2_namespace: Option<String>,
}

/// The channel emulator's flags: the shared ones and its own.
#[derive(Debug, Clone, clap::Args)]
pub struct EmulatorArgs {
    #[command(flatten)]
    pub node: NodeArgs,
    /// Real time: relay each sample this long before its due instant, s. The receiving arm
    /// holds it until its due tick, so the lead changes nothing in the channel; it only has
    /// to cover the hop and the machine's stalls, or the sample arrives after its tick and is
    /// used one tick late (counted as late).
    #[arg(long, default_value_t = DEFAULT_RELAY_LEAD_S)]
    pub relay_lead_s: f64,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR (`IP:PORT`, default
    /// 127.0.0.1:8765). It sees both arms' streams.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Write no `run.mcap` (the capacity benchmark's synthetic streams).
    #[arg(long)]
    pub no_record: bool,
    /// How the run's own messages are encoded in `run.mcap` and the live view.
    #[arg(long, value_enum, default_value_t = runfolder::McapEncoding::Protobuf)]
    pub mcap_encoding: runfolder::McapEncoding,
    /// Serve several sessions (teleoperation pairs) at once instead of `--session`,
    /// comma-separated, each `NAME` (its files in `--out/NAME`) or `NAME=DIR`. Each has its
    /// own channel models, schedulers, start and files; they share the process and its Zenoh
    /// session.
    #[arg(long, value_name = "LIST")]
    pub sessions: Option<String>,
}

/// Most sessions one channel emulator serves (each has three threads of its own).
pub const MAX_SESSIONS: usize = 64;

/// Default of `--relay-lead-s`: above the longest stalls seen on this kind of machine (the
/// virtual CPUs stop for up to 60 ms with nothing running, 135 ms with a run's three
/// processes on two cores; see BENCHMARKS.md).
pub const DEFAULT_RELAY_LEAD_S: f64 = 0.25;

impl NodeArgs {
    /// Check the numeric flags (exit 2 naming the flag).
    pub fn check(&self) -> Result<()> {
        for (name, v) in [
            ("--start-timeout-s", self.start_timeout_s),
            ("--stall-timeout-s", self.stall_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(
                    runfolder::exit::BadInput(format!("{name}: must be > 0, got {v}")).into(),
                );
            }
        }
        Ok(())
    }

    /// The run's ROS 2 settings ([`ros2_settings`]) with `--ros2-namespace` applied.
    pub fn ros2(&self, sc: &common::scenario::Scenario) -> Result<Option<Ros2Config>> {
        let Some(mut config) = ros2_settings(sc, self.ros2)? else {
            return Ok(None);
        };
        if let Some(ns) = &self.ros2_namespace {
            common::scenario::check_namespace(ns).map_err(|why| {
                runfolder::exit::BadInput(format!("--ros2-namespace {ns:?}: {why}"))
            })?;
            config.namespace = ns.clone();
        }
        Ok(Some(config))
    }
}

/// Refuse (exit 2) what an arm outside the program (`plant = "ros2"`) cannot do: a robot
/// does not wait for a lockstep grant.
pub fn check_plants(sc: &common::scenario::Scenario, clock: ClockMode) -> Result<()> {
    let outside = [Side::Master, Side::Slave]
        .into_iter()
        .find(|s| sc.side(*s).plant.robot().is_some());
    if let (Some(side), ClockMode::Lockstep) = (outside, clock) {
        return Err(runfolder::exit::BadInput(format!(
            "{side}.plant = \"ros2\" with --clock lockstep: a robot does not wait for virtual time (run it in real time)"
        ))
        .into());
    }
    Ok(())
}

/// A run's ROS 2 settings, for every program and for `teleop run` alike: the scenario's
/// `[ros2]`, or with `--ros2` (`flag`) its defaults, which must fit the scenario's step;
/// `None`: no ROS 2. In secure mode its traffic goes through the access rules of
/// [`crate::ros2::secure`].
pub fn ros2_settings(sc: &common::scenario::Scenario, flag: bool) -> Result<Option<Ros2Config>> {
    let bad = |why: String| -> anyhow::Error {
        runfolder::exit::BadInput(format!("ROS 2 ([ros2] or --ros2): {why}")).into()
    };
    let config = match (&sc.ros2, flag) {
        (Some(c), _) => c.clone(),
        (None, false) => return Ok(None),
        (None, true) => common::scenario::RawRos2::default()
            .validate(sc.dt_s)
            .map_err(|e| bad(e.to_string()))?,
    };
    Ok(Some(config))
}

impl EmulatorArgs {
    /// The sessions to serve with their folders: `--sessions`, or `--session` in `--out`.
    /// Exit 2 naming the entry for an empty, repeated or invalid name, or too many.
    pub fn session_dirs(&self) -> Result<Vec<(String, PathBuf)>> {
        let Some(list) = &self.sessions else {
            return Ok(vec![(self.node.session.clone(), self.node.out.clone())]);
        };
        let bad = |why: String| -> anyhow::Error { runfolder::exit::BadInput(why).into() };
        let mut v: Vec<(String, PathBuf)> = Vec::new();
        for entry in list.split(',') {
            let (name, dir) = match entry.split_once('=') {
                Some((n, d)) if !d.is_empty() => (n.trim(), PathBuf::from(d)),
                Some(_) => return Err(bad(format!("--sessions: {entry:?} has an empty folder"))),
                None => (entry.trim(), self.node.out.join(entry.trim())),
            };
            crate::session::Keys::new(name)
                .map_err(|e| bad(format!("--sessions: {entry:?}: {e:#}")))?;
            if v.iter().any(|(n, _)| n == name) {
                return Err(bad(format!("--sessions: {name:?} is given twice")));
            }
            v.push((name.to_string(), dir));
        }
        if v.len() > MAX_SESSIONS {
            return Err(bad(format!(
                "--sessions: {} sessions, more than the {MAX_SESSIONS} one emulator serves",
                v.len()
            )));
        }
        Ok(v)
    }

    /// Check the numeric flags and the sessions (exit 2 naming the flag).
    pub fn check(&self) -> Result<()> {
        self.node.check()?;
        self.session_dirs()?;
        if !(self.relay_lead_s.is_finite() && (0.0..=10.0).contains(&self.relay_lead_s)) {
            return Err(runfolder::exit::BadInput(format!(
                "--relay-lead-s: must be in [0, 10], got {}",
                self.relay_lead_s
            ))
            .into());
        }
        Ok(())
    }
}

/// The whole `main` of a real-time program: parse its flags (as `name`), log, run, map the
/// error to an exit code (2 bad input, 1 failure) and print its chain.
pub fn program_main<A: clap::Args + clap::FromArgMatches>(
    name: &'static str,
    about: &'static str,
    run: impl FnOnce(A) -> Result<()>,
) -> std::process::ExitCode {
    use clap::Command;
    use std::io::Write as _;
    let cmd = A::augment_args(Command::new(name))
        .about(about)
        .version(env!("CARGO_PKG_VERSION"));
    let args = match cmd.try_get_matches().and_then(|m| A::from_arg_matches(&m)) {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    init_logging();
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Not `eprintln!`, which panics if stderr cannot be written (a full disk).
            let _ = writeln!(std::io::stderr(), "{name}: error: {e:#}");
            std::process::ExitCode::from(runfolder::exit::code_for(&e))
        }
    }
}

/// Log to stderr; `RUST_LOG` refines (default: info for our crates, warnings for Zenoh and
/// hiroz).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(
            "info,zenoh=warn,zenoh_transport=warn,zenoh_link_tcp=warn,hiroz=warn",
        )
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        // tracing-subscriber reports a failed write with `eprintln!`, which panics when stderr
        // cannot be written: a log on a full disk would kill whichever thread logged (found by
        // `teleop chaos --faults disk-full`: the relay's scheduler died, the arms waited 20 s
        // for grants). A lost log line is not worth a thread.
        .log_internal_errors(false)
        .try_init();
}

/// A flag raised by SIGINT or SIGTERM. Loops poll it and stop cleanly: complete rows, a
/// summary that says `completed: false`.
#[derive(Debug, Clone)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// Register the handlers.
    pub fn install() -> Result<StopFlag> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, flag.clone())?;
        }
        Ok(StopFlag(flag))
    }
    /// A flag no signal raises (tests, library use).
    pub fn never() -> StopFlag {
        StopFlag(Arc::new(AtomicBool::new(false)))
    }
    /// Has a stop been asked for?
    pub fn raised(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
    /// Ask for a stop.
    pub fn raise(&self) {
        self.0.store(true, Ordering::Relaxed)
    }
}
