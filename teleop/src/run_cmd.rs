//! `teleop run`: the distributed real-time run. Starts the master, the slave and the channel
//! emulator as three child processes (this same executable, hidden subcommands) on loopback
//! with a fresh session name and a free port, supervises them, then merges their logs into a
//! run folder with the same contract as `teleop sim`, plus timing, channel figures and a
//! comparison against the offline sampled-delay run of the same scenario.

use crate::output::{self, Provenance};
use crate::trajectory;
use anyhow::{bail, Context, Result};
use channel_emulator::ChannelReport;
use common::channel::ChannelRecord;
use common::metrics::metrics_from_rows;
use common::metrics::{max_deviation_m, RunMetrics};
use common::scenario::Scenario;
use common::sim::{simulate, DelayModel, TrajectoryRow};
use net::arm_node::{ArmReport, ArmRow};
use net::clock::SleepStrategy;
use net::files::{read_csv, read_json};
use net::node::StopFlag;
use net::scenario_args::{LoadedScenario, ScenarioArgs};
use net::wire::ClockMode;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
    /// Loopback port of the channel emulator (default: a free one).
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
}

/// The three roles, in start order.
const ROLES: [&str; 3] = ["channel-emulator", "master", "slave"];

struct Running {
    role: &'static str,
    child: Child,
    log: PathBuf,
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn terminate(children: &mut [Running]) {
    for r in children.iter_mut() {
        if let Ok(None) = r.child.try_wait() {
            // SAFETY: kill(2) on the pid of our own child.
            unsafe {
                libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    for r in children.iter_mut() {
        while Instant::now() < deadline {
            if let Ok(Some(_)) = r.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if let Ok(None) = r.child.try_wait() {
            let _ = r.child.kill();
            let _ = r.child.wait();
        }
    }
}

/// How to launch the three programs.
#[derive(Debug, Clone)]
pub struct Launch {
    /// Session name.
    pub session: String,
    /// Scenario duration, s (for the progress view).
    pub duration_s: f64,
    /// How long the programs wait for each other, s.
    pub start_timeout_s: f64,
    /// Sleep strategy of all three.
    pub sleep: SleepStrategy,
    /// Port of the emulator's listener on loopback (`None`: a free one).
    pub port: Option<u16>,
    /// Certificate folder of the secure mode (`None`: plain TCP).
    pub tls: Option<PathBuf>,
    /// Real time or lockstep.
    pub clock: ClockMode,
    /// How long before its due instant the emulator relays a sample (real time), s.
    pub relay_lead_s: f64,
    /// How long the survivors get to notice a dead program before they are stopped too, s:
    /// the samples it sent last are still in flight for up to the delay bound.
    pub grace_s: f64,
}

impl Launch {
    /// The launch of `sc` under `session` with the default start timeout, strategy and port.
    pub fn new(sc: &Scenario, session: String) -> Launch {
        Launch {
            session,
            duration_s: sc.duration_s,
            start_timeout_s: 30.0,
            sleep: SleepStrategy::default(),
            port: None,
            tls: None,
            clock: ClockMode::Real,
            relay_lead_s: net::node::DEFAULT_RELAY_LEAD_S,
            grace_s: sc.tm.upper_bound_s().max(sc.ts.upper_bound_s()) + sc.link.timeout_s + 0.3,
        }
    }
}

/// Spawn and supervise the three programs until all exit. Any failure stops the others.
pub fn run_children(dir: &Path, launch: &Launch, stop: &StopFlag) -> Result<()> {
    let (session, duration_s, start_timeout_s, sleep) = (
        launch.session.as_str(),
        launch.duration_s,
        launch.start_timeout_s,
        launch.sleep,
    );
    let exe = std::env::current_exe().context("locating the teleop executable")?;
    let port = match launch.port {
        Some(p) => p,
        None => net::session::free_loopback_port(launch.tls.is_some())?,
    };
    let endpoint = match &launch.tls {
        Some(_) => format!("quic/127.0.0.1:{port}"),
        None => format!("tcp/127.0.0.1:{port}"),
    };
    let scenario = dir.join("scenario.toml");
    let mut children: Vec<Running> = Vec::new();
    for role in ROLES {
        let log = dir.join(format!("{role}.log"));
        let file =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut cmd = Command::new(&exe);
        cmd.arg(role)
            .arg("--scenario")
            .arg(&scenario)
            .arg("--session")
            .arg(session)
            .arg("--out")
            .arg(dir)
            .arg("--start-timeout-s")
            .arg(start_timeout_s.to_string())
            .arg("--sleep")
            .arg(
                clap::ValueEnum::to_possible_value(&sleep)
                    .expect("named")
                    .get_name(),
            )
            .arg("--clock")
            .arg(launch.clock.name())
            .arg("--relay-lead-s")
            .arg(launch.relay_lead_s.to_string())
            .arg(if role == "channel-emulator" {
                "--listen"
            } else {
                "--connect"
            })
            .arg(&endpoint)
            .args(
                launch
                    .tls
                    .iter()
                    .flat_map(|d| [std::ffi::OsStr::new("--tls"), d.as_os_str()]),
            )
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file);
        let child = cmd
            .spawn()
            .with_context(|| format!("starting the {role} process"))?;
        children.push(Running { role, child, log });
    }
    let progress =
        crate::progress::Progress::start(&endpoint, launch.tls.as_deref(), session, duration_s);
    let mut done = [false; 3];
    // Once one program has finished, the others must follow within the grace period plus a
    // margin (a stopped process would otherwise hold the run forever).
    let mut first_done: Option<Instant> = None;
    let linger = Duration::from_secs_f64(launch.grace_s + 5.0);
    loop {
        if let Some(p) = &progress {
            p.tick(duration_s);
        }
        if stop.raised() {
            terminate(&mut children);
            bail!("interrupted: stopped the master, the slave and the channel emulator");
        }
        for (i, r) in children.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(status) = r.child.try_wait()? {
                done[i] = true;
                if !status.success() {
                    let role = r.role;
                    let log = r.log.clone();
                    std::thread::sleep(Duration::from_secs_f64(launch.grace_s));
                    terminate(&mut children);
                    bail!(
                        "the {role} process failed ({status}); last lines of {}:\n{}",
                        log.display(),
                        tail(&log, 8)
                    );
                }
            }
        }
        if done.iter().all(|d| *d) {
            return Ok(());
        }
        if done.iter().any(|d| *d) {
            let since = *first_done.get_or_insert_with(Instant::now);
            if since.elapsed() > linger {
                let stuck: Vec<&str> = children
                    .iter()
                    .zip(done)
                    .filter(|(_, d)| !d)
                    .map(|(r, _)| r.role)
                    .collect();
                terminate(&mut children);
                bail!(
                    "the {} process did not finish within {:.1} s of the others (stopped or hung); stopped it",
                    stuck.join(" and "),
                    linger.as_secs_f64()
                );
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Per-direction channel figures in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DirectionSummary {
    /// Samples the emulator received.
    pub samples: u64,
    /// Samples delivered within the run (the model's fate `delivered`).
    pub delivered: u64,
    /// Samples lost at random.
    pub lost_random: u64,
    /// Samples lost to a scheduled outage.
    pub lost_outage: u64,
    /// Samples dropped at a full queue (`limit_packets`).
    pub lost_queue: u64,
    /// Samples a per-packet trace records as lost.
    pub lost_trace: u64,
    /// Samples whose only copy was corrupted.
    pub corrupted: u64,
    /// Samples the channel sent twice.
    pub duplicated: u64,
    /// Copies relayed with a flipped bit.
    pub corrupted_copies_relayed: u64,
    /// Copies published (duplicates and corrupted ones included).
    pub copies_published: u64,
    /// Payloads the receiving arm rejected for a wrong checksum: every corrupted copy, and
    /// nothing else on a clean network.
    pub checksum_rejected: u64,
    /// Samples due after the end of the run.
    pub in_flight: u64,
    /// Samples the receiving arm accepted.
    pub received: u64,
    /// Of those, samples that arrived after the tick that should have used them (used one
    /// tick or more late: the one way a real-time run departs from its offline twin).
    pub late: u64,
    /// How late the latest of them was, us.
    pub late_max_us: f64,
    /// Emulator's own view: publication minus scheduled time, us (real time; null in lockstep).
    pub error_p50_us: Option<f64>,
    /// p99 of the same.
    pub error_p99_us: Option<f64>,
    /// Largest.
    pub error_max_us: Option<f64>,
    /// Receiver's view: how long before its due instant a sample arrived, us (the emulator's
    /// lead minus the hop; real time; null in lockstep).
    pub arrival_lead_p50_us: Option<f64>,
    /// The 1 % of samples that arrived closest to their due instant arrived at least this
    /// long before it, us.
    pub arrival_lead_p01_us: Option<f64>,
}

/// Timing of one arm in `summary.json` (the lateness figures are null in lockstep: virtual
/// ticks are never late).
#[derive(Debug, Clone, Serialize)]
pub struct TimingSummary {
    /// Steps taken.
    pub ticks: u64,
    /// Ticks later than 100 us.
    pub late_ticks: Option<u64>,
    /// Median lateness, us.
    pub lateness_p50_us: Option<f64>,
    /// p99 lateness, us.
    pub lateness_p99_us: Option<f64>,
    /// Largest lateness, us.
    pub lateness_max_us: Option<f64>,
    /// Wall-clock time of the arm's loop, first tick to last, s (lockstep: how fast virtual
    /// time ran).
    pub loop_wall_s: f64,
    /// CPU time of the arm's process, s.
    pub cpu_time_s: f64,
    /// States the arm could not hand to its sender (queue full: the link was cut).
    pub send_overflow: u64,
}

impl TimingSummary {
    fn of(r: &ArmReport) -> Self {
        let t = r.timing;
        let real = r.clock == ClockMode::Real;
        TimingSummary {
            loop_wall_s: r.loop_wall_s,
            cpu_time_s: r.cpu_time_s,
            ticks: t.ticks,
            late_ticks: real.then_some(t.late_ticks),
            lateness_p50_us: real.then_some(t.lateness_us.p50),
            lateness_p99_us: real.then_some(t.lateness_us.p99),
            lateness_max_us: real.then_some(t.lateness_us.max),
            send_overflow: r.send_overflow,
        }
    }
}

/// `timing` of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TimingPair {
    /// The master's loop.
    pub master: TimingSummary,
    /// The slave's loop.
    pub slave: TimingSummary,
}

/// `channel` of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelSummary {
    /// `Tm` direction.
    pub master_to_slave: DirectionSummary,
    /// `Ts` direction.
    pub slave_to_master: DirectionSummary,
    /// Payloads the emulator refused, by reason.
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// How far ahead of its due instant the emulator relayed each sample (real time), us.
    pub lead_us: f64,
    /// Lockstep grants the emulator sent.
    pub grants: u64,
    /// CPU time of the emulator, s.
    pub emulator_cpu_time_s: f64,
}

/// `offline_comparison` of `summary.json`: the run against `teleop sim --delay-model sampled`
/// of the same scenario.
#[derive(Debug, Clone, Serialize)]
pub struct OfflineComparison {
    /// Every logged row equals the offline one, bit for bit.
    pub identical: bool,
    /// Logged rows that differ in any column.
    pub rows_differing: u64,
    /// Every sample's fate and due time (the model's columns of `channel.csv`) equals the
    /// offline model's.
    pub channel_identical: bool,
    /// Samples whose model columns differ (or that only one side has).
    pub channel_differing: u64,
    /// The first sample that differs, run and offline, if any.
    pub first_channel_difference: Option<String>,
    /// Largest distance between the distributed and the offline positions (either arm) at a
    /// logged step, m.
    pub max_deviation_m: f64,
    /// Distributed RMS tracking error over the offline one.
    pub rms_error_ratio: f64,
    /// The offline run's RMS tracking error, m.
    pub offline_rms_m: f64,
}

/// The summary of a distributed run.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario, kind, model (always `sampled`: the network delivers samples), modes,
    /// completion.
    #[serde(flatten)]
    pub head: output::SummaryHead,
    /// `real` or `lockstep`.
    pub clock: ClockMode,
    /// The step, s.
    pub dt_s: f64,
    /// The figures.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Arm loop timing.
    pub timing: TimingPair,
    /// Channel figures.
    pub channel: ChannelSummary,
    /// Link outages seen by the arms and actuator saturation.
    pub faults: common::metrics::Faults,
    /// Against `teleop sim --delay-model sampled`.
    pub offline_comparison: OfflineComparison,
    /// Wall-clock time of the run as `teleop run` saw it, s (null when collected afterwards).
    pub wall_time_s: Option<f64>,
    /// Session name used.
    pub session: String,
    /// The channel emulator ran in secure mode (mutual TLS over QUIC, access control).
    pub secure: bool,
    /// Where it came from.
    pub provenance: Provenance,
}

/// Join the arms' logs into trajectory rows on their common grid.
pub fn merge(sc: &Scenario, master: &[ArmRow], slave: &[ArmRow]) -> Result<Vec<TrajectoryRow>> {
    if master.len() != slave.len() {
        bail!(
            "master.csv has {} rows but slave.csv has {}",
            master.len(),
            slave.len()
        );
    }
    master
        .iter()
        .zip(slave)
        .map(|(m, s)| {
            if m.step != s.step {
                bail!(
                    "master and slave logs disagree on the grid: step {} vs {}",
                    m.step,
                    s.step
                );
            }
            Ok(TrajectoryRow::from_sides(sc, &m.side_row(), &s.side_row()))
        })
        .collect()
}

fn direction(
    emu: &channel_emulator::DirectionReport,
    receiver: &ArmReport,
    real: bool,
) -> DirectionSummary {
    let lead = receiver.inbox.arrival_lead_us;
    DirectionSummary {
        samples: emu.samples,
        delivered: emu.delivered,
        lost_random: emu.lost_random,
        lost_outage: emu.lost_outage,
        lost_queue: emu.lost_queue,
        lost_trace: emu.lost_trace,
        corrupted: emu.corrupted,
        duplicated: emu.duplicated,
        corrupted_copies_relayed: emu.corrupted_copies_relayed,
        copies_published: emu.copies_published,
        checksum_rejected: receiver
            .inbox
            .rejected
            .get("checksum")
            .copied()
            .unwrap_or(0),
        in_flight: emu.in_flight,
        received: receiver.inbox.accepted,
        late: receiver.inbox.late,
        late_max_us: receiver.inbox.late_max_us,
        error_p50_us: real.then_some(emu.error_us.p50),
        error_p99_us: real.then_some(emu.error_us.p99),
        error_max_us: real.then_some(emu.error_us.max),
        arrival_lead_p50_us: real.then_some(lead.p50),
        arrival_lead_p01_us: real.then_some(lead.p01),
    }
}

/// How many samples differ in the model's columns between a run's records and the offline
/// model's (a sample only one of them has counts too), and the first that does.
fn channel_differences(run: &[ChannelRecord], offline: &[ChannelRecord]) -> (u64, Option<String>) {
    use std::collections::BTreeMap;
    let by_key = |v: &[ChannelRecord]| -> BTreeMap<(String, u64), ChannelRecord> {
        v.iter()
            .map(|r| ((r.direction.clone(), r.seq), r.clone()))
            .collect()
    };
    let (a, b) = (by_key(run), by_key(offline));
    let mut n = 0;
    let mut first = None;
    for key in a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))) {
        let (x, y) = (a.get(key), b.get(key));
        if x.map(|r| r.model_part()) != y.map(|r| r.model_part()) {
            n += 1;
            first.get_or_insert_with(|| format!("{key:?}: run {x:?}, offline {y:?}"));
        }
    }
    (n, first)
}

/// Rows that differ in any column, bit for bit (a missing row counts as differing).
fn rows_differing(a: &[TrajectoryRow], b: &[TrajectoryRow]) -> u64 {
    let bits = |r: &TrajectoryRow| crate::trajectory::fields(r).map(f64::to_bits);
    a.len().abs_diff(b.len()) as u64
        + a.iter().zip(b).filter(|(x, y)| bits(x) != bits(y)).count() as u64
}

/// Build the summary of a finished distributed run in `dir`.
pub fn summarize(
    dir: &Path,
    loaded: &LoadedScenario,
    session: &str,
    wall_time_s: Option<f64>,
) -> Result<(RunSummary, Vec<TrajectoryRow>)> {
    let sc = &loaded.scenario;
    let m_rows: Vec<ArmRow> = read_csv(&dir.join("master.csv"))?;
    let s_rows: Vec<ArmRow> = read_csv(&dir.join("slave.csv"))?;
    let m_rep: ArmReport = read_json(&dir.join("master.json"))?;
    let s_rep: ArmReport = read_json(&dir.join("slave.json"))?;
    let c_rep: ChannelReport = read_json(&dir.join("channel.json"))?;
    let channel: Vec<ChannelRecord> = read_csv(&dir.join("channel.csv"))?;
    let rows = merge(sc, &m_rows, &s_rows)?;
    let metrics = metrics_from_rows(sc, &rows, s_rep.contact);
    let offline = simulate(sc, DelayModel::Sampled).context("the offline comparison run")?;
    let max_dev = max_deviation_m(
        rows.iter().map(|r| (r.x_m, r.x_s)),
        offline.rows.iter().map(|r| (r.x_m, r.x_s)),
    );
    let (channel_differing, first_channel_difference) =
        channel_differences(&channel, &offline.channel);
    let differing = rows_differing(&rows, &offline.rows);
    let completed = m_rep.completed && s_rep.completed && c_rep.completed;
    let real = c_rep.clock == ClockMode::Real;
    let summary = RunSummary {
        head: output::SummaryHead::of(sc, "run", DelayModel::Sampled, completed),
        clock: c_rep.clock,
        dt_s: sc.dt_s,
        metrics,
        timing: TimingPair {
            master: TimingSummary::of(&m_rep),
            slave: TimingSummary::of(&s_rep),
        },
        channel: ChannelSummary {
            master_to_slave: direction(&c_rep.master_to_slave, &s_rep, real),
            slave_to_master: direction(&c_rep.slave_to_master, &m_rep, real),
            rejected: c_rep.rejected.clone(),
            lead_us: c_rep.lead_us,
            grants: c_rep.grants,
            emulator_cpu_time_s: c_rep.cpu_time_s,
        },
        faults: common::metrics::Faults {
            master_link: m_rep.link,
            slave_link: s_rep.link,
            master_saturated_ticks: m_rep.saturated_ticks,
            slave_saturated_ticks: s_rep.saturated_ticks,
        },
        offline_comparison: OfflineComparison {
            identical: differing == 0,
            rows_differing: differing,
            channel_identical: channel_differing == 0,
            channel_differing,
            first_channel_difference,
            max_deviation_m: max_dev,
            rms_error_ratio: metrics.tracking.rms_m / offline.metrics.tracking.rms_m,
            offline_rms_m: offline.metrics.tracking.rms_m,
        },
        wall_time_s,
        session: session.to_string(),
        secure: c_rep.secure,
        provenance: Provenance::of(loaded),
    };
    Ok((summary, rows))
}

pub fn run(args: RunArgs) -> Result<()> {
    let loaded = args.scenario.load()?;
    let sc = &loaded.scenario;
    let session = args.session.clone().unwrap_or_else(fresh_session);
    let dir = args
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(&sc.name));
    println!(
        "{}: starting channel-emulator, master and slave (session {session}); {} s of real time",
        sc.name, sc.duration_s
    );
    if let Some(tls) = &args.tls {
        // Refuse a folder without every program's files before anything is written.
        for who in net::secure::Identity::ALL {
            who.files(tls).check()?;
        }
    }
    let launch = Launch {
        start_timeout_s: args.start_timeout_s,
        sleep: args.sleep,
        port: args.port,
        tls: args.tls.clone(),
        clock: args.clock,
        relay_lead_s: args.relay_lead_s,
        ..Launch::new(sc, session)
    };
    let summary = run_to_dir(&loaded, &dir, &launch)?;
    print_run_summary(&summary);
    if !args.no_plots {
        crate::report::render(&dir)?;
    }
    println!("  wrote {}", dir.display());
    Ok(())
}

fn print_run_summary(s: &RunSummary) {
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
    let c = &s.offline_comparison;
    if c.identical && c.channel_identical {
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
        write_incomplete_summary(dir, loaded, &launch.session, &reason)?;
        return Err(e);
    }
    let wall_time_s = started.elapsed().as_secs_f64();
    let (summary, rows) = summarize(dir, loaded, &launch.session, Some(wall_time_s))?;
    trajectory::write(&dir.join("trajectory.csv"), &rows)?;
    net::files::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// The summary of a run that did not finish: why, and which programs left a report.
#[derive(Debug, Clone, Serialize)]
pub struct IncompleteSummary {
    /// Scenario name.
    pub scenario: String,
    /// `run`.
    pub kind: &'static str,
    /// Always false.
    pub completed: bool,
    /// What went wrong.
    pub reason: String,
    /// Session name.
    pub session: String,
    /// The programs' own reports, as far as they wrote them (each says how far it got).
    pub reports: std::collections::BTreeMap<String, serde_json::Value>,
    /// Where it came from.
    pub provenance: Provenance,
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
        kind: "run",
        completed: false,
        reason: reason.to_string(),
        session: session.to_string(),
        reports,
        provenance: Provenance::of(loaded),
    };
    net::files::write_json(&dir.join("summary.json"), &s)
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

/// Arguments of `teleop collect`.
#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// The folder the three programs wrote into (`--out` of each).
    pub dir: PathBuf,
    /// Do not render the figures.
    #[arg(long)]
    pub no_plots: bool,
}

/// `teleop collect DIR`: merge the logs of a distributed run started by hand or by compose
/// into `trajectory.csv` and `summary.json` (and figures). Fails if any program did not
/// complete.
pub fn collect(args: CollectArgs) -> Result<()> {
    let dir = &args.dir;
    let scenario_path = dir.join("scenario.toml");
    if !scenario_path.exists() {
        return Err(net::exit::BadInput(format!(
            "{}: no scenario.toml: is this the --out folder of a channel emulator?",
            dir.display()
        ))
        .into());
    }
    let loaded = ScenarioArgs {
        scenario: Some(scenario_path),
        set: Vec::new(),
    }
    .load()?;
    let channel: ChannelReport = read_json(&dir.join("channel.json"))?;
    let (summary, rows) = summarize(dir, &loaded, &channel.session, None)?;
    trajectory::write(&dir.join("trajectory.csv"), &rows)?;
    net::files::write_json(&dir.join("summary.json"), &summary)?;
    print_run_summary(&summary);
    if !args.no_plots {
        crate::report::render(dir)?;
    }
    println!("  wrote {}", dir.display());
    if !summary.head.completed {
        bail!(
            "the run did not complete: see master.json, slave.json and channel.json in {}",
            dir.display()
        );
    }
    Ok(())
}

/// Arguments of `teleop healthcheck`.
#[derive(Debug, clap::Args)]
pub struct HealthcheckArgs {
    /// Address that must accept a TCP connection, e.g. `127.0.0.1:7447`.
    #[arg(long, conflicts_with = "zenoh", required_unless_present = "zenoh")]
    pub tcp: Option<String>,
    /// Zenoh endpoint that must accept a session, e.g. `quic/127.0.0.1:7447` (in secure mode,
    /// with `--tls`, as the observer).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh: Option<String>,
    /// Certificate folder for `--zenoh` in secure mode.
    #[arg(long, value_name = "DIR", requires = "zenoh")]
    pub tls: Option<PathBuf>,
}

/// `teleop healthcheck`: succeed if `--tcp ADDR` accepts a TCP connection within 1 s, or if a
/// Zenoh client session to `--zenoh ENDPOINT` opens within 2 s (the compose healthcheck of
/// the channel emulator; images have no shell).
pub fn healthcheck(args: HealthcheckArgs) -> Result<()> {
    use std::net::ToSocketAddrs;
    if let Some(endpoint) = args.zenoh {
        let z = net::session::ZenohArgs {
            connect: vec![endpoint.clone()],
            mode: net::session::Mode::Client,
            tls: args.tls,
            ..Default::default()
        };
        let mut config = z.config(net::secure::Identity::Observer, &[], &[])?;
        for (key, value) in [
            ("connect/timeout_ms", "2000"),
            ("connect/exit_on_failure", "true"),
        ] {
            config
                .insert_json5(key, value)
                .map_err(|e| anyhow::anyhow!("{key}: {e}"))?;
        }
        let session = net::session::open(config)
            .with_context(|| format!("opening a Zenoh session to {endpoint}"))?;
        drop(session);
        return Ok(());
    }
    let tcp = args.tcp.unwrap_or_default();
    let addr = tcp
        .to_socket_addrs()
        .map_err(|e| net::exit::BadInput(format!("--tcp {tcp}: {e}")))?
        .next()
        .ok_or_else(|| net::exit::BadInput(format!("--tcp {tcp}: no address")))?;
    std::net::TcpStream::connect_timeout(&addr, Duration::from_secs(1))
        .with_context(|| format!("connecting to {addr}"))?;
    Ok(())
}
