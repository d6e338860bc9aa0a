//! Spawning the three programs of a distributed run and supervising them until all exit: a
//! failure of one stops the others, and a program that lingers past the others is stopped.

use anyhow::{bail, Context, Result};
use common::scenario::Scenario;
use net::clock::SleepStrategy;
use net::node::StopFlag;
use runfolder::ClockMode;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Running {
    role: &'static str,
    child: Child,
    log: PathBuf,
    /// How to start it again (the relay, restarted in real time).
    command: Vec<std::ffi::OsString>,
    /// Its run folder.
    out: PathBuf,
}

/// How many times `teleop run` restarts a relay that dies in real time.
pub const MAX_RELAY_RESTARTS: usize = 3;

/// The files a relay writes, moved aside to `<stem>.<n>.<ext>` before it is restarted
/// (the restarted one starts them anew; what the dead one wrote is kept, cut at a whole row).
const RELAY_FILES: [&str; 3] = ["channel.csv", "channel-emulator.log", "run.mcap"];

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// The CSVs a program streams as it runs, which a kill may leave cut inside a row.
fn streamed_files(role: &str) -> &'static [&'static str] {
    match role {
        "master" => &["master.csv", "operator.csv"],
        "slave" => &["slave.csv"],
        _ => &["channel.csv"],
    }
}

/// After `r` died of a signal: cut each file it streamed back to its last whole row, saying
/// so, so that the run folder never holds half a row.
fn cut_killed_files(r: &Running) {
    for name in streamed_files(r.role) {
        match runfolder::files::cut_to_last_row(&r.out.join(name)) {
            Ok(0) => {}
            Ok(n) => eprintln!(
                "teleop: the {} process was killed inside a write: cut {name} back to its last whole row ({n} bytes)",
                r.role
            ),
            Err(e) => eprintln!("teleop: {name}: {e:#}"),
        }
    }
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
            cut_killed_files(r);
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
    /// The live view's address (the channel emulator serves it), if any.
    pub live: Option<String>,
    /// How `run.mcap` encodes the run's messages.
    pub mcap_encoding: runfolder::McapEncoding,
    /// How long the survivors get to notice a dead program before they are stopped too, s:
    /// the samples it sent last are still in flight for up to the delay bound.
    pub grace_s: f64,
    /// This terminal drives the master's hand (`--operator keyboard`).
    pub keyboard: Option<super::keyboard::KeyboardSetup>,
    /// The link in a line, for the status line (`Scenario::link_description`).
    pub link: String,
    /// The arms publish to ROS 2 (`--ros2` or `[ros2]`), the emulator is a Zenoh router.
    pub ros2: bool,
    /// The arms' ROS 2 namespace (`[ros2] namespace` or its default); with several pairs,
    /// pair `k`'s is `<namespace>/pair_<k>`.
    pub ros2_namespace: String,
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
            ros2: false,
            ros2_namespace: common::scenario::DEFAULT_NAMESPACE.into(),
            clock: ClockMode::Real,
            relay_lead_s: net::node::DEFAULT_RELAY_LEAD_S,
            live: None,
            mcap_encoding: runfolder::McapEncoding::Protobuf,
            grace_s: sc.tm.upper_bound_s().max(sc.ts.upper_bound_s()) + sc.link.timeout_s + 0.3,
            keyboard: None,
            link: sc.link_description(),
        }
    }
}

/// Spawn and supervise the three programs until all exit. Any failure stops the others.
pub fn run_children(dir: &Path, launch: &Launch, stop: &StopFlag) -> Result<()> {
    run_pairs_children(
        dir,
        launch,
        &[(launch.session.clone(), dir.to_path_buf())],
        stop,
    )
}

/// Spawn one channel emulator serving every session of `pairs` (each `(session, folder)`) and
/// a master and a slave per session, and supervise them all until all exit. Any failure stops
/// the others. With one pair this is the usual run: every file in `dir`.
pub fn run_pairs_children(
    dir: &Path,
    launch: &Launch,
    pairs: &[(String, PathBuf)],
    stop: &StopFlag,
) -> Result<()> {
    let exe = std::env::current_exe().context("locating the teleop executable")?;
    let port = match launch.port {
        Some(p) => p,
        None => net::session::free_loopback_port(launch.tls.is_some())?,
    };
    let endpoint = match &launch.tls {
        Some(_) => format!("quic/127.0.0.1:{port}"),
        None => format!("tcp/127.0.0.1:{port}"),
    };
    let single = pairs.len() == 1;
    let mut children: Vec<Running> = Vec::new();
    // The emulator first (it listens), then the arms of each pair.
    let emulator_sessions: Vec<std::ffi::OsString> = if single {
        vec!["--session".into(), pairs[0].0.clone().into()]
    } else {
        let list = pairs
            .iter()
            .map(|(s, d)| format!("{s}={}", d.display()))
            .collect::<Vec<_>>()
            .join(",");
        vec!["--sessions".into(), list.into()]
    };
    let emulator_out = if single {
        &pairs[0].1
    } else {
        &dir.to_path_buf()
    };
    let spawn = |role: &'static str,
                 session_args: &[std::ffi::OsString],
                 out: &Path,
                 scenario: &Path,
                 log: PathBuf|
     -> Result<Running> {
        spawn_program(
            &exe,
            launch,
            &endpoint,
            role,
            session_args,
            out,
            scenario,
            log,
        )
    };
    let result = (|| -> Result<()> {
        children.push(spawn(
            "channel-emulator",
            &emulator_sessions,
            emulator_out,
            &pairs[0].1.join("scenario.toml"),
            emulator_out.join("channel-emulator.log"),
        )?);
        for (k, (session, out)) in pairs.iter().enumerate() {
            let mut args: Vec<std::ffi::OsString> = vec!["--session".into(), session.into()];
            if launch.ros2 && !single {
                let base = launch.ros2_namespace.trim_end_matches('/');
                args.extend(["--ros2-namespace".into(), format!("{base}/pair_{k}").into()]);
            }
            for role in ["master", "slave"] {
                children.push(spawn(
                    role,
                    &args,
                    out,
                    &out.join("scenario.toml"),
                    out.join(format!("{role}.log")),
                )?);
            }
        }
        Ok(())
    })();
    if let Err(e) = result {
        terminate(&mut children);
        return Err(e);
    }
    let progress = crate::progress::Progress::start(
        &endpoint,
        launch.tls.as_deref(),
        &pairs[0].0,
        launch.duration_s,
        &launch.link,
    );
    // Held until the run is over; dropping it gives the terminal back.
    let _keyboard = match &launch.keyboard {
        Some(k) => match super::keyboard::Keyboard::start(&endpoint, &pairs[0].0, k.clone()) {
            Ok(k) => Some(k),
            Err(e) => {
                terminate(&mut children);
                return Err(e);
            }
        },
        None => None,
    };
    supervise(children, launch, stop, progress.as_ref(), pairs.len())
}

fn supervise(
    mut children: Vec<Running>,
    launch: &Launch,
    stop: &StopFlag,
    progress: Option<&crate::progress::Progress>,
    pairs: usize,
) -> Result<()> {
    let duration_s = launch.duration_s;
    let mut done = vec![false; children.len()];
    // Once one program has finished, the others must follow within the grace period plus a
    // margin (a stopped process would otherwise hold the run forever).
    let mut first_done: Option<Instant> = None;
    let linger = Duration::from_secs_f64(launch.grace_s + 5.0);
    let mut restarts = 0;
    loop {
        if let Some(p) = progress {
            p.tick(duration_s);
        }
        if stop.raised() {
            terminate(&mut children);
            if pairs == 1 {
                bail!("interrupted: stopped the master, the slave and the channel emulator");
            }
            bail!("interrupted: stopped the {pairs} pairs and the channel emulator");
        }
        for (i, r) in children.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(status) = r.child.try_wait()? {
                done[i] = true;
                if std::os::unix::process::ExitStatusExt::signal(&status).is_some() {
                    cut_killed_files(r);
                }
                if pairs == 1 && restartable(r, &status, launch) && restarts < MAX_RELAY_RESTARTS {
                    restarts += 1;
                    restart_relay(r, &status, restarts)?;
                    done[i] = false;
                    continue;
                }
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
                let stuck: Vec<String> = children
                    .iter()
                    .zip(&done)
                    .filter(|(_, d)| !**d)
                    .map(|(r, _)| format!("{} ({})", r.role, r.log.display()))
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

/// A relay killed by a signal in real time is started again: the arms hold through the
/// outage and it rejoins their session, as one restarted by hand does (in lockstep the arms
/// wait for grants, publish nothing and cannot be rejoined, so the run ends naming it).
fn restartable(r: &Running, status: &std::process::ExitStatus, launch: &Launch) -> bool {
    use std::os::unix::process::ExitStatusExt;
    r.role == "channel-emulator" && launch.clock == ClockMode::Real && status.signal().is_some()
}

/// Move the dead relay's files aside as `<stem>.<n>.<ext>` and start it again.
fn restart_relay(r: &mut Running, status: &std::process::ExitStatus, n: usize) -> Result<()> {
    for name in RELAY_FILES {
        let from = r.out.join(name);
        let (stem, ext) = name.rsplit_once('.').expect("named with an extension");
        if from.exists() {
            std::fs::rename(&from, r.out.join(format!("{stem}.{n}.{ext}")))
                .with_context(|| format!("moving {} aside", from.display()))?;
        }
    }
    eprintln!(
        "teleop: the channel-emulator process died ({status}); restarting it ({n} of {MAX_RELAY_RESTARTS}); what it wrote is in channel.{n}.csv, channel-emulator.{n}.log, run.{n}.mcap"
    );
    let file =
        std::fs::File::create(&r.log).with_context(|| format!("creating {}", r.log.display()))?;
    r.child = Command::new(&r.command[0])
        .args(&r.command[1..])
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .spawn()
        .context("restarting the channel-emulator process")?;
    Ok(())
}

/// Start one program (`role`, this executable's hidden subcommand) of a launch, its output
/// into `log`.
#[allow(clippy::too_many_arguments)]
fn spawn_program(
    exe: &Path,
    launch: &Launch,
    endpoint: &str,
    role: &'static str,
    session_args: &[std::ffi::OsString],
    out: &Path,
    scenario: &Path,
    log: PathBuf,
) -> Result<Running> {
    let file =
        std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let emulator = role == "channel-emulator";
    let mut cmd = Command::new(exe);
    cmd.arg(role)
        .arg("--scenario")
        .arg(scenario)
        .args(session_args)
        .arg("--out")
        .arg(out)
        .arg("--start-timeout-s")
        .arg(launch.start_timeout_s.to_string())
        .arg("--sleep")
        .arg(
            clap::ValueEnum::to_possible_value(&launch.sleep)
                .expect("named")
                .get_name(),
        )
        .arg("--clock")
        .arg(launch.clock.name())
        .arg(if emulator { "--listen" } else { "--connect" })
        .arg(endpoint)
        .args(
            launch
                .tls
                .iter()
                .flat_map(|d| [std::ffi::OsStr::new("--tls"), d.as_os_str()]),
        )
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file);
    if launch.ros2 {
        // The emulator is the run's Zenoh router, as rmw_zenohd is a ROS 2 system's: a ROS 2
        // node sends its gossip only to routers, so through a peer it would never meet ours.
        if emulator {
            cmd.args(["--mode", "router"]);
        }
        // The emulator's rules in secure mode name the ROS 2 keys.
        cmd.arg("--ros2");
    }
    // The emulator's own flags.
    if emulator {
        cmd.arg("--relay-lead-s")
            .arg(launch.relay_lead_s.to_string())
            .args(launch.live.iter().flat_map(|a| ["--live", a.as_str()]))
            .args(["--mcap-encoding", launch.mcap_encoding.name()]);
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("starting the {role} process"))?;
    let command = std::iter::once(cmd.get_program().to_os_string())
        .chain(cmd.get_args().map(|a| a.to_os_string()))
        .collect();
    Ok(Running {
        role,
        child,
        log,
        command,
        out: out.to_path_buf(),
    })
}
