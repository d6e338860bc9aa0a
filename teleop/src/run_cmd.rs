//! `teleop run`: the distributed real-time run. Starts the master, the slave and the channel
//! emulator as three child processes (this same executable, hidden subcommands) on loopback
//! with a fresh session name and a free port, supervises them, then merges their logs into a
//! run folder with the same contract as `teleop sim`, plus timing, channel figures and a
//! comparison against the offline sampled-delay run of the same scenario.

use crate::output::{self, Provenance};
use crate::trajectory;
use anyhow::{bail, Context, Result};
use channel_emulator::ChannelReport;
use common::metrics::{max_deviation_m, RunMetrics};
use common::scenario::Scenario;
use common::sim::{metrics_from_rows, simulate, DelayModel, TrajectoryRow};
use common::Vec2;
use net::arm_node::{read_report, read_rows, ArmReport, ArmRow};
use net::clock::SleepStrategy;
use net::node::StopFlag;
use net::scenario_args::{LoadedScenario, ScenarioArgs};
use net::stats::Spread;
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
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Per-direction channel figures in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DirectionSummary {
    /// Samples the emulator received.
    pub samples: u64,
    /// Samples it dropped on purpose.
    pub dropped: u64,
    /// Emulator's own view: publication minus due time, us.
    pub error_p50_us: f64,
    /// p99 of the same.
    pub error_p99_us: f64,
    /// Largest.
    pub error_max_us: f64,
    /// Receiver's view: arrival minus `t_send + T(t_send)`, us.
    pub e2e_error_p50_us: f64,
    /// p99 of the same.
    pub e2e_error_p99_us: f64,
    /// Largest.
    pub e2e_error_max_us: f64,
    /// Samples the receiving arm accepted and held.
    pub received: u64,
    /// Samples due within the run (`t_send + T(t_send) <= duration`), which a lossless
    /// channel must deliver.
    pub due_within_run: u64,
}

/// Timing of one arm in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TimingSummary {
    /// Steps taken.
    pub ticks: u64,
    /// Ticks later than 100 us.
    pub late_ticks: u64,
    /// Median lateness, us.
    pub lateness_p50_us: f64,
    /// p99 lateness, us.
    pub lateness_p99_us: f64,
    /// Largest lateness, us.
    pub lateness_max_us: f64,
    /// CPU time of the arm's process, s.
    pub cpu_time_s: f64,
    /// States the arm could not hand to its sender (queue full: the link was cut).
    pub send_overflow: u64,
}

impl TimingSummary {
    fn of(r: &ArmReport) -> Self {
        let t = r.timing;
        TimingSummary {
            cpu_time_s: r.cpu_time_s,
            ticks: t.ticks,
            late_ticks: t.late_ticks,
            lateness_p50_us: t.lateness_us.p50,
            lateness_p99_us: t.lateness_us.p99,
            lateness_max_us: t.lateness_us.max,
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
    /// CPU time of the emulator, s.
    pub emulator_cpu_time_s: f64,
}

/// `offline_comparison` of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct OfflineComparison {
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
            let t = m.t_s;
            Ok(TrajectoryRow {
                t_s: t,
                x_m: Vec2::new(m.x1_m, m.x2_m),
                x_s: Vec2::new(s.x1_m, s.x2_m),
                v_m: Vec2::new(m.v1_m_s, m.v2_m_s),
                v_s: Vec2::new(s.v1_m_s, s.v2_m_s),
                a_hat_m: Vec2::new(m.ahat1, m.ahat2),
                a_hat_s: Vec2::new(s.ahat1, s.ahat2),
                tm_s: sc.tm.delay_s(t),
                ts_s: sc.ts.delay_s(t),
                f_h: Vec2::new(m.fh1_n, m.fh2_n),
                x_s_at_master: Vec2::new(m.remote_x1_m, m.remote_x2_m),
                x_m_at_slave: Vec2::new(s.remote_x1_m, s.remote_x2_m),
                tau_m: Vec2::new(m.tau1_nm, m.tau2_nm),
                tau_s: Vec2::new(s.tau1_nm, s.tau2_nm),
            })
        })
        .collect()
}

/// Samples of a sender due within the run under the sampled model.
fn due_within_run(sc: &Scenario, from: common::Side) -> u64 {
    let d = sc.delay_from(from);
    (0..=sc.steps)
        .filter(|&i| {
            let t = sc.t_s(i);
            t + d.delay_s(t) <= sc.duration_s + common::sim::DELIVERY_EPS_S
        })
        .count() as u64
}

fn direction(
    emu: &channel_emulator::DirectionReport,
    receiver: &ArmReport,
    due: u64,
) -> DirectionSummary {
    let e: Spread = receiver.inbox.e2e_error_us;
    DirectionSummary {
        samples: emu.samples,
        dropped: emu.dropped,
        error_p50_us: emu.error_us.p50,
        error_p99_us: emu.error_us.p99,
        error_max_us: emu.error_us.max,
        e2e_error_p50_us: e.p50,
        e2e_error_p99_us: e.p99,
        e2e_error_max_us: e.max,
        received: receiver.inbox.accepted,
        due_within_run: due,
    }
}

/// Build the summary of a finished distributed run in `dir`.
pub fn summarize(
    dir: &Path,
    loaded: &LoadedScenario,
    session: &str,
    wall_time_s: Option<f64>,
) -> Result<(RunSummary, Vec<TrajectoryRow>)> {
    let sc = &loaded.scenario;
    let m_rows = read_rows(&dir.join("master.csv"))?;
    let s_rows = read_rows(&dir.join("slave.csv"))?;
    let m_rep: ArmReport = read_report(&dir.join("master.json"))?;
    let s_rep: ArmReport = read_report(&dir.join("slave.json"))?;
    let c_rep: ChannelReport = read_report(&dir.join("channel.json"))?;
    let rows = merge(sc, &m_rows, &s_rows)?;
    let metrics = metrics_from_rows(sc, &rows);
    let offline = simulate(sc, DelayModel::Sampled).context("the offline comparison run")?;
    let max_dev = max_deviation_m(
        rows.iter().map(|r| (r.x_m, r.x_s)),
        offline.rows.iter().map(|r| (r.x_m, r.x_s)),
    );
    let completed = m_rep.completed && s_rep.completed && c_rep.completed;
    let summary = RunSummary {
        head: output::SummaryHead::of(sc, "run", DelayModel::Sampled, completed),
        metrics,
        timing: TimingPair {
            master: TimingSummary::of(&m_rep),
            slave: TimingSummary::of(&s_rep),
        },
        channel: ChannelSummary {
            master_to_slave: direction(
                &c_rep.master_to_slave,
                &s_rep,
                due_within_run(sc, common::Side::Master),
            ),
            slave_to_master: direction(
                &c_rep.slave_to_master,
                &m_rep,
                due_within_run(sc, common::Side::Slave),
            ),
            rejected: c_rep.rejected.clone(),
            emulator_cpu_time_s: c_rep.cpu_time_s,
        },
        faults: common::metrics::Faults {
            master_link: m_rep.link,
            slave_link: s_rep.link,
            master_saturated_ticks: m_rep.saturated_ticks,
            slave_saturated_ticks: s_rep.saturated_ticks,
        },
        offline_comparison: OfflineComparison {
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
        "{} (slave gravity {}, distributed over Zenoh{}){}",
        s.head.scenario,
        s.head.slave_gravity,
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
    for (name, t) in [("master", &s.timing.master), ("slave", &s.timing.slave)] {
        println!(
            "  {name:<6} loop: {} ticks, {} late (> 100 us); lateness p50 {:.1} us  p99 {:.1} us  max {:.1} us{}",
            t.ticks,
            t.late_ticks,
            t.lateness_p50_us,
            t.lateness_p99_us,
            t.lateness_max_us,
            if t.send_overflow > 0 {
                format!("; {} states dropped at a full sender queue", t.send_overflow)
            } else {
                String::new()
            }
        );
    }
    for (name, d) in [
        ("Tm master->slave", &s.channel.master_to_slave),
        ("Ts slave->master", &s.channel.slave_to_master),
    ] {
        println!(
            "  {name}: {} samples, {} dropped; emulator error p50 {:.1} us p99 {:.1} us; end-to-end p50 {:.1} us p99 {:.1} us max {:.1} us",
            d.samples, d.dropped, d.error_p50_us, d.error_p99_us, d.e2e_error_p50_us, d.e2e_error_p99_us, d.e2e_error_max_us
        );
    }
    println!(
        "  against the offline sampled-delay run: max deviation {:.3} mm, RMS error ratio {:.4}",
        s.offline_comparison.max_deviation_m * 1e3,
        s.offline_comparison.rms_error_ratio
    );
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
    output::write_json_atomic(&dir.join("summary.json"), &summary)?;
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
        let v = read_report::<serde_json::Value>(&dir.join(format!("{name}.json"))).unwrap_or_else(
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
    output::write_json_atomic(&dir.join("summary.json"), &s)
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
    let channel: ChannelReport = read_report(&dir.join("channel.json"))?;
    let (summary, rows) = summarize(dir, &loaded, &channel.session, None)?;
    trajectory::write(&dir.join("trajectory.csv"), &rows)?;
    output::write_json_atomic(&dir.join("summary.json"), &summary)?;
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
