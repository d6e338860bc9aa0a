//! `teleop run`: the distributed real-time run. Starts the master, the slave and the channel
//! emulator as three child processes (this same executable, hidden subcommands) on loopback
//! with a fresh session name and a free port, supervises them, then merges their logs into a
//! run folder with the same contract as `teleop sim`, plus timing, channel figures and a
//! comparison against the offline sampled-delay run of the same scenario.
//!
//! - `supervise`: spawning the three programs and watching them until all exit;
//! - `summary`: what `summary.json` says of a distributed run, and merging the arms' logs;
//! - `collect`: `teleop collect`, the same summary for a run started by hand or by compose;
//! - `healthcheck`: `teleop healthcheck`, compose's readiness probe.

mod collect;
mod compare;
mod healthcheck;
mod keyboard;
pub mod pairs;
mod replay;
mod summary;
mod supervise;

pub use collect::{collect, CollectArgs};
pub use healthcheck::{healthcheck, HealthcheckArgs};
pub use pairs::run_pairs;
use runfolder::summary::{IncompleteSummary, RunSummary};
pub use summary::summarize;
pub use supervise::{run_children, run_pairs_children, Launch, MAX_RELAY_RESTARTS};

use crate::output;
use anyhow::Result;
use net::clock::SleepStrategy;
use net::node::StopFlag;
use runfolder::files::read_json;
use runfolder::scenario::{LoadedScenario, ScenarioArgs};
use runfolder::summary::Provenance;
use runfolder::ClockMode;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `teleop run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output folder. Default: `runs/<scenario name>`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Session name (default: a fresh one per run).
    #[arg(long)]
    pub session: Option<String>,
    /// How long the programs wait for each other at start, s.
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout_s: f64,
    /// Do not render the figures (see `teleop report`).
    #[arg(long)]
    pub no_plots: bool,
    /// How the three programs wait for their deadlines.
    #[arg(long, value_enum, default_value_t = SleepStrategy::SleepSpin)]
    pub sleep: SleepStrategy,
    /// Loopback port of the channel emulator (default: a free one; with ROS 2, 7447, where
    /// rmw_zenoh's nodes look for their router).
    #[arg(long)]
    pub port: Option<u16>,
    /// Secure mode: TLS 1.3 over QUIC with mutual authentication and access control, with the
    /// certificates `teleop certs DIR` made (each program presents its own).
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
    /// `real`: the run takes its duration in wall-clock time. `lockstep`: the three programs
    /// run in virtual time, as fast as they can, and reproduce `teleop sim --delay-model
    /// sampled` bit for bit.
    #[arg(long, value_enum, default_value_t = ClockMode::Real)]
    pub clock: ClockMode,
    /// Real time: how long before its due instant the emulator relays a sample, s (see the
    /// channel emulator's `--relay-lead-s`).
    #[arg(long, default_value_t = net::node::DEFAULT_RELAY_LEAD_S)]
    pub relay_lead_s: f64,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR (default
    /// 127.0.0.1:8765): open a Foxglove WebSocket connection to it. The channel emulator
    /// serves it, off the arms' loops.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = telemetry::live::DEFAULT_ADDR)]
    pub live: Option<String>,
    /// Run N teleoperation pairs (N masters, N slaves) of the scenario through one channel
    /// emulator, each in its own session and folder (`<out>/pair-<k>`, the same files as a
    /// run); `<out>/pairs.json` has each pair's figures and the emulator's load.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub pairs: usize,
    /// How the run's own messages are encoded in `run.mcap` and the live view.
    #[arg(long, value_enum, default_value_t = runfolder::McapEncoding::Protobuf)]
    pub mcap_encoding: runfolder::McapEncoding,
    /// A person drives the master: `live` (from the live view's panels, `--live`) or
    /// `keyboard` (this terminal: arrows, space, q). Without `--scenario` the session runs the
    /// built-in first-session setup (scenarios/session.toml: the slave learns its gravity and
    /// follows the hand on the iss-tdrss link); a scenario whose operator is not
    /// `kind = "live"` gets the default live hand (target at [0.55, 0.45] m, 200 N/m, 40 N s/m).
    #[arg(long, value_enum)]
    pub operator: Option<OperatorSource>,
    /// The link of a person's session (`--operator` without `--scenario`): `lab`, a built-in
    /// preset (`teleop channel presets` lists them) or a link file; its delays and channel
    /// replace the session's (default: iss-tdrss), whose gains are stable on every preset.
    #[arg(long, value_name = "NAME|FILE", requires = "operator")]
    pub link: Option<String>,
    /// Each arm is also a ROS 2 node (`master`, `slave`) on the run's Zenoh endpoint: its
    /// joint states, tip pose, frames (`/tf`), force and URDF, with the scenario's `[ros2]`
    /// or its defaults (domain 0, namespace `/teleop`, 100 Hz); with a live operator the
    /// master also takes `<ns>/operator/target` and `<ns>/cmd_vel`. See the guide's ROS 2
    /// chapter.
    #[arg(long)]
    pub ros2: bool,
}

/// The port of rmw_zenoh's default router endpoint (`tcp/localhost:7447`): a ROS 2 run's
/// emulator listens there unless `--port` says otherwise.
pub const ROS2_ROUTER_PORT: u16 = 7447;

/// Where a ROS 2 run's nodes are (of `pairs` pairs), for the run's first lines.
fn ros2_line(launch: &Launch, sc: &common::scenario::Scenario, pairs: usize) -> Option<String> {
    if !launch.ros2 {
        return None;
    }
    let ns = launch.ros2_namespace.trim_end_matches('/');
    let nodes = if pairs > 1 {
        format!(
            "{ns}/pair_<k>/master and {ns}/pair_<k>/slave, k = 0..{}",
            pairs - 1
        )
    } else {
        format!("{ns}/master and {ns}/slave")
    };
    Some(format!(
        "  ROS 2: nodes {nodes} (domain {}), the router at tcp/127.0.0.1:{} \
         (RMW_IMPLEMENTATION=rmw_zenoh_cpp; docs/guide/ros2.md)",
        sc.ros2.as_ref().map_or(0, |r| r.domain_id),
        launch.port.unwrap_or(ROS2_ROUTER_PORT)
    ))
}

/// `--operator` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OperatorSource {
    /// The live view's panels (and any other publisher of the operator topic).
    Live,
    /// This terminal's keys.
    Keyboard,
}

/// The live hand `--operator` gives a scenario whose operator is a model.
const DEFAULT_LIVE_HAND: &str =
    "operator={kind=\"live\", start_m=[0.55, 0.45], stiffness_n_m=200.0, damping_n_s_m=40.0}";

impl RunArgs {
    /// The launch these flags ask for, of `sc` under `session` (without the live view).
    fn launch(&self, sc: &common::scenario::Scenario, session: String) -> Launch {
        // The scenario's `[ros2]` turns ROS 2 on as the flag does.
        let ros2_on = self.ros2 || sc.ros2.is_some();
        Launch {
            start_timeout_s: self.start_timeout_s,
            sleep: self.sleep,
            tls: self.tls.clone(),
            clock: self.clock,
            relay_lead_s: self.relay_lead_s,
            mcap_encoding: self.mcap_encoding,
            ros2: ros2_on,
            ros2_namespace: sc
                .ros2
                .as_ref()
                .map_or(common::scenario::DEFAULT_NAMESPACE.into(), |r| {
                    r.namespace.clone()
                }),
            // Where rmw_zenoh's nodes look for their router, unless told otherwise.
            port: self.port.or(ros2_on.then_some(ROS2_ROUTER_PORT)),
            ..Launch::new(sc, session)
        }
    }
}

/// The scenario these flags ask for: a file or the paper; a person's first session when
/// `--operator` comes without `--scenario`.
fn load_scenario(args: &RunArgs) -> Result<LoadedScenario> {
    if args.operator.is_some() && args.scenario.scenario.is_none() {
        return session_scenario(args);
    }
    if args.link.is_some() {
        return Err(runfolder::exit::BadInput(
            "--link puts a person's session on a link: it needs --operator and no --scenario (a scenario file has its own [delay.*] and [channel])".into(),
        )
        .into());
    }
    let loaded = args.scenario.load()?;
    if args.operator.is_some() && loaded.scenario.hand == common::hand::Hand::Model {
        let mut with_hand = args.scenario.clone();
        with_hand.set.push(DEFAULT_LIVE_HAND.into());
        return with_hand.load();
    }
    Ok(loaded)
}

/// The built-in first session (`scenarios/session.toml`), on `--link` if given: the link's
/// tables replace the session's and the user's `--set`s come last. The session keeps its own
/// gains, which are stable on every built-in link (`common/tests/session.rs`).
fn session_scenario(args: &RunArgs) -> Result<LoadedScenario> {
    use common::scenario::{Scenario, SESSION_TOML};
    let Some(spec) = &args.link else {
        return args.scenario.load_or(SESSION_TOML, "built-in session");
    };
    let link = crate::compare::link(spec)?;
    let session =
        Scenario::from_toml_str(SESSION_TOML, &[]).expect("the built-in session is valid");
    let mut sets = vec![format!("run.name=\"session-{}\"", link.name)];
    sets.extend(args.scenario.set.iter().cloned());
    let sc = link
        .scenario(
            SESSION_TOML,
            session.raw.coupling.law,
            session.channel.master_to_slave.seed,
            common::compare::Gains::of(&session),
            &sets,
        )
        .map_err(|e| anyhow::Error::new(e).context(format!("the session on link {}", link.name)))?;
    Ok(LoadedScenario::new(
        sc,
        format!("built-in session on {}", link.name),
    ))
}

pub fn run(args: RunArgs) -> Result<()> {
    let loaded = load_scenario(&args)?;
    let sc = &loaded.scenario;
    let session = args.session.clone().unwrap_or_else(fresh_session);
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&sc.name));
    if !(1..=net::node::MAX_SESSIONS).contains(&args.pairs) {
        return Err(runfolder::exit::BadInput(format!(
            "--pairs {}: expected 1 to {} pairs",
            args.pairs,
            net::node::MAX_SESSIONS
        ))
        .into());
    }
    if let common::hand::Hand::Live(_) = sc.hand {
        let why = if args.clock == ClockMode::Lockstep {
            Some("--clock lockstep: a person does not wait for virtual time (replay the session's scenario.toml in lockstep)")
        } else if args.pairs > 1 {
            Some("--pairs: one person drives one master")
        } else {
            None
        };
        if let Some(why) = why {
            return Err(
                runfolder::exit::BadInput(format!("operator.kind = \"live\" with {why}")).into(),
            );
        }
    }
    net::node::check_plants(sc, args.clock)?;
    if args.pairs > 1 && (sc.master.plant.robot().is_some() || sc.slave.plant.robot().is_some()) {
        return Err(runfolder::exit::BadInput(
            "--pairs with an arm outside the program (plant = \"ros2\"): pairs would share the one robot".into(),
        )
        .into());
    }
    if net::node::ros2_settings(sc, args.ros2)?.is_some()
        && args.port.is_none()
        && std::net::TcpListener::bind(("127.0.0.1", ROS2_ROUTER_PORT)).is_err()
    {
        return Err(runfolder::exit::BadInput(format!(
            "ROS 2 ([ros2] or --ros2): port {ROS2_ROUTER_PORT}, where rmw_zenoh's nodes look \
             for their router, is taken (an rmw_zenohd, or another run?): stop it, or give the \
             run another --port and point your ROS 2 nodes at it"
        ))
        .into());
    }
    if let Some(tls) = &args.tls {
        // Refuse a folder without every program's files before anything is written.
        let outside = sc.master.plant.robot().is_some() || sc.slave.plant.robot().is_some();
        for who in net::secure::Identity::ALL {
            // The robot's files are its driver's, and only an outside arm needs them to exist.
            if who != net::secure::Identity::Robot || outside {
                who.files(tls).check()?;
            }
        }
    }
    if args.pairs > 1 {
        if args.live.is_some() {
            return Err(runfolder::exit::BadInput(
                "--live serves one pair; it cannot be combined with --pairs".into(),
            )
            .into());
        }
        return pairs::run(&args, &loaded, &session, &dir);
    }
    println!(
        "{}: starting channel-emulator, master and slave (session {session}); {} s of real time",
        sc.name, sc.duration_s
    );
    println!(
        "  setup: {}; link: {}",
        sc.setup_description(),
        sc.link_description()
    );
    if let Some(addr) = &args.live {
        // Refuse an address that cannot be served before anything starts (the emulator binds
        // it again a moment later).
        telemetry::live::check_addr(addr).map_err(|e| runfolder::exit::BadInput(e.to_string()))?;
        println!("  live view: open a Foxglove WebSocket connection to ws://{addr}");
    }
    let keyboard = keyboard_setup(&args, sc)?;
    let launch = Launch {
        live: args.live.clone(),
        keyboard,
        ..args.launch(sc, session)
    };
    if let Some(line) = ros2_line(&launch, sc, 1) {
        println!("{line}");
    }
    let summary = run_to_dir(&loaded, &dir, &launch)?;
    print_run_summary(&summary);
    if !args.no_plots {
        crate::report::render(&dir)?;
    }
    println!("  wrote {}", dir.display());
    Ok(())
}

/// `--operator keyboard`: this terminal drives the hand (a terminal, the plain mode).
fn keyboard_setup(
    args: &RunArgs,
    sc: &common::scenario::Scenario,
) -> Result<Option<keyboard::KeyboardSetup>> {
    use std::io::IsTerminal;
    if args.operator != Some(OperatorSource::Keyboard) {
        return Ok(None);
    }
    let common::hand::Hand::Live(hand) = sc.hand else {
        return Err(runfolder::exit::BadInput(
            "--operator keyboard: the scenario's operator is not live".into(),
        )
        .into());
    };
    if !std::io::stdin().is_terminal() {
        return Err(runfolder::exit::BadInput(
            "--operator keyboard: standard input is not a terminal".into(),
        )
        .into());
    }
    if args.tls.is_some() {
        return Err(runfolder::exit::BadInput(
            "--operator keyboard with --tls: in the secure mode only the live view may publish a person's inputs".into(),
        )
        .into());
    }
    println!(
        "  keyboard: arrows move the target {} mm a press, space re-centres, q ends the session",
        hand.step_m * 1e3
    );
    Ok(Some(keyboard::KeyboardSetup {
        hand,
        round_trip_s: sc.round_trip_bound_s(),
        dt_s: sc.dt_s,
        steps: sc.steps,
    }))
}

pub(crate) fn print_run_summary(s: &RunSummary) {
    println!(
        "{} (slave gravity {}, distributed over Zenoh, {} clock{}){}",
        s.head.scenario,
        s.head.slave_gravity,
        s.clock.name(),
        if s.secure {
            ", secure: mutual TLS over QUIC"
        } else {
            ""
        },
        s.wall_time_s
            .map_or(String::new(), |w| format!(": {w:.1} s wall time"))
    );
    output::print_metrics(&s.metrics);
    output::print_faults(&s.faults);
    let us = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1} us"));
    for (name, t) in [("master", &s.timing.master), ("slave", &s.timing.slave)] {
        let lateness = match t.late_ticks {
            Some(late) => format!(
                "{late} late (> 100 us); lateness p50 {}  p99 {}  max {}",
                us(t.lateness_p50_us),
                us(t.lateness_p99_us),
                us(t.lateness_max_us)
            ),
            None => format!(
                "virtual time: {:.2} s of wall time, {:.0} x real time",
                t.loop_wall_s,
                t.ticks as f64 * s.dt_s / t.loop_wall_s.max(1e-9)
            ),
        };
        println!(
            "  {name:<6} loop: {} ticks, {lateness}{}",
            t.ticks,
            if t.send_overflow > 0 {
                format!(
                    "; {} states dropped at a full sender queue",
                    t.send_overflow
                )
            } else {
                String::new()
            }
        );
    }
    for (name, d) in [
        ("Tm master->slave", &s.channel.master_to_slave),
        ("Ts slave->master", &s.channel.slave_to_master),
    ] {
        let timing = match d.error_p50_us {
            Some(_) => format!(
                "; emulator error p50 {} p99 {}; arrived before due p50 {}, 1st percentile {}",
                us(d.error_p50_us),
                us(d.error_p99_us),
                us(d.arrival_lead_p50_us),
                us(d.arrival_lead_p01_us)
            ),
            None => String::new(),
        };
        let extra = match (d.duplicated, d.corrupted_copies_relayed, d.lost_queue) {
            (0, 0, 0) => String::new(),
            (dup, bad, q) => format!(
                "; {dup} duplicated, {bad} corrupted copies relayed ({} rejected by checksum), {q} dropped at the queue limit",
                d.checksum_rejected
            ),
        };
        println!(
            "  {name}: {} samples, {} delivered, {} lost ({} at random, {} to outages), {} in flight at the end{extra}; {} late{}{timing}",
            d.samples,
            d.delivered,
            d.lost_random + d.lost_outage + d.lost_queue + d.lost_trace,
            d.lost_random,
            d.lost_outage,
            d.in_flight,
            d.late,
            if d.late > 0 {
                format!(" (by up to {:.1} us)", d.late_max_us)
            } else {
                String::new()
            }
        );
    }
    for (side, p) in &s.plants {
        println!(
            "  {side} arm outside (ROS 2, {} -> {}): state age p50 {:.2} ms p99 {:.2} ms max {:.1} ms; {} ticks past {} s ({} outages); {} states, {} refused; {} commands, {} dropped",
            p.joint_states,
            p.commands,
            p.state_age_ms.p50,
            p.state_age_ms.p99,
            p.state_age_ms.max,
            p.outage_ticks,
            p.max_state_age_s,
            p.outages,
            p.states_received,
            p.states_refused.values().sum::<u64>(),
            p.commands_published,
            p.commands_dropped
        );
    }
    let c = &s.offline_comparison;
    if c.external_plant {
        println!(
            "  against the built-in model of the outside arm (the offline sampled-delay run): max deviation {:.3} mm, RMS error ratio {:.4}; {} sample fates differ",
            c.max_deviation_m * 1e3,
            c.rms_error_ratio,
            c.channel_differing
        );
    } else if c.identical && c.channel_identical {
        println!("  against the offline sampled-delay run: identical (every row bit for bit, every sample's fate)");
    } else {
        println!(
            "  against the offline sampled-delay run: max deviation {:.3} mm, RMS error ratio {:.4}; {} rows and {} sample fates differ",
            c.max_deviation_m * 1e3,
            c.rms_error_ratio,
            c.rows_differing,
            c.channel_differing
        );
    }
}

/// Run `loaded` through the three processes and write the run folder `dir` (no figures).
/// If the run fails or is interrupted, `summary.json` still appears, saying
/// `"completed": false` and why.
pub fn run_to_dir(loaded: &LoadedScenario, dir: &Path, launch: &Launch) -> Result<RunSummary> {
    net::session::Keys::new(&launch.session)?;
    output::prepare_dir(dir, loaded)?;
    let stop = StopFlag::install()?;
    let started = Instant::now();
    if let Err(e) = run_children(dir, launch, &stop) {
        let reason = format!("{e:#}");
        if let Err(w) = write_incomplete_summary(dir, loaded, &launch.session, &reason) {
            // A full disk: say what ended the run and that its summary could not say it.
            return Err(e.context(format!(
                "the run failed and summary.json could not be written ({w:#})"
            )));
        }
        return Err(e);
    }
    let wall_time_s = started.elapsed().as_secs_f64();
    // A person drove it: the session becomes the folder's scenario, and the run is judged
    // against that replay.
    let replay;
    let loaded = if let common::hand::Hand::Live(_) = loaded.scenario.hand {
        replay = replay::recorded(dir, loaded)?;
        &replay
    } else {
        loaded
    };
    let summary = summarize(dir, loaded, &launch.session, Some(wall_time_s))?;
    runfolder::files::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

fn write_incomplete_summary(
    dir: &Path,
    loaded: &LoadedScenario,
    session: &str,
    reason: &str,
) -> Result<()> {
    let mut reports = std::collections::BTreeMap::new();
    for name in ["master", "slave", "channel"] {
        let v = read_json::<serde_json::Value>(&dir.join(format!("{name}.json"))).unwrap_or_else(
            |_| serde_json::Value::String("no report: the process did not write one".into()),
        );
        reports.insert(name.to_string(), v);
    }
    let s = IncompleteSummary {
        scenario: loaded.scenario.name.clone(),
        kind: "run".to_string(),
        completed: false,
        reason: reason.to_string(),
        session: session.to_string(),
        reports,
        provenance: Provenance::of(loaded),
    };
    runfolder::files::write_json(&dir.join("summary.json"), &s)
}

/// A fresh session name: process id and milliseconds.
pub fn fresh_session() -> String {
    format!(
        "run-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis())
            .unwrap_or(0)
    )
}
