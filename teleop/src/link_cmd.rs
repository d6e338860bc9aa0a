//! `teleop link`: the space link put between two ROS 2 domains (`net::ros2::link`): the
//! arguments, the checks made before anything starts (each a clear refusal, exit 2), the run
//! folder, and the end of the run.

use anyhow::{Context, Result};
use net::ros2::link::{keys, Link, LinkSettings};
use net::session::{ZenohArgs, DEFAULT_ENDPOINT};
use runfolder::exit::BadInput;
use runfolder::files::CsvWriter;
use runfolder::link::LinkSummary;
use runfolder::scenario::{LoadedScenario, ScenarioArgs};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `teleop link`.
#[derive(Debug, clap::Args)]
pub struct LinkArgs {
    /// The ROS 2 domain (ROS_DOMAIN_ID) of the `--topic`s' publishers: the operator's side.
    #[arg(long, value_name = "ID")]
    pub from_domain: u32,
    /// The ROS 2 domain they are republished on, where the `--reverse-topic`s' publishers are.
    #[arg(long, value_name = "ID")]
    pub to_domain: u32,
    /// A topic carried from --from-domain to --to-domain, any message type (its CDR bytes are
    /// not decoded), on the channel's master-to-slave direction. Repeatable.
    #[arg(long = "topic", value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// A topic carried back, from --to-domain to --from-domain, on the slave-to-master
    /// direction. Repeatable.
    #[arg(long = "reverse-topic", value_name = "TOPIC")]
    pub reverse_topics: Vec<String>,
    /// The link: a built-in space-link preset (iss-tdrss, earth-moon-l2, ...: `teleop
    /// channel presets` lists them).
    #[arg(long, value_name = "NAME", conflicts_with_all = ["netem", "scenario"])]
    pub preset: Option<String>,
    /// The link as a `tc netem` line for both directions, e.g. `'delay 1300ms 20ms loss 1%'`.
    #[arg(long, value_name = "LINE", conflicts_with = "scenario")]
    pub netem: Option<String>,
    /// The link as a scenario file (its `[delay.*]` and `[channel.*]`), with `--set`s on top
    /// (also on a preset or a netem line).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The channel's seed (`channel.seed`): every message's fate follows from it and from the
    /// instants the messages arrive.
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Stop after this many seconds (default: at Ctrl-C or SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// The folder of `scenario.toml`, `channel.csv` and `summary.json`.
    #[arg(long, default_value = "runs/link", value_name = "DIR")]
    pub out: PathBuf,
    /// Payload a direction may hold at once, MiB (rate x delay: 20 topics of 100-byte
    /// messages at 1 kHz and 1 MB images at 30 Hz through 1.3 s hold about 42 MB); a message
    /// beyond it is not held (fate `over-budget`). Refused up front beyond the memory free.
    #[arg(long, default_value_t = 1024, value_name = "MIB")]
    pub max_held_mb: u64,
    /// The Zenoh router or peer of the ROS 2 system (`--connect`, default
    /// `tcp/127.0.0.1:7447`, where rmw_zenoh's `rmw_zenohd` listens).
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Start the link, carry messages until the duration or a signal, write the folder.
pub fn run(args: LinkArgs) -> Result<()> {
    let (settings, loaded) = check(&args)?;
    let mut zenoh = args
        .zenoh
        .config(net::secure::Identity::Observer, &[DEFAULT_ENDPOINT], &[])?;
    // A transient-local topic's far publisher keeps a cache, which needs timestamps on its
    // samples (rmw_zenoh's own configuration turns them on too).
    zenoh
        .insert_json5("timestamping/enabled", "true")
        .map_err(|e| anyhow::anyhow!("timestamping/enabled: {e}"))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    runfolder::files::write_atomic(
        &args.out.join("scenario.toml"),
        loaded.resolved_toml.as_bytes(),
    )?;
    let csv = CsvWriter::create(&args.out.join("channel.csv"))?;
    let stop = net::node::StopFlag::install()?;
    let session = net::session::open(zenoh)?;
    let epoch_unix_ns = net::clock::unix_now_ns();
    let started = Instant::now();
    let link = Link::start(&session, &settings, &loaded.scenario, epoch_unix_ns, csv)?;
    let list = |v: &[String]| {
        if v.is_empty() {
            "nothing".to_string()
        } else {
            v.join(" ")
        }
    };
    eprintln!(
        "teleop link: domain {} -> {}: {}; back: {}; link {} (sha256 {}), seed {}; into {}; {}",
        settings.from_domain,
        settings.to_domain,
        list(&settings.forward),
        list(&settings.reverse),
        loaded.source,
        &loaded.sha256_hex[..12],
        loaded.scenario.channel.master_to_slave.seed,
        args.out.display(),
        match args.duration_s {
            Some(d) => format!("for {d} s"),
            None => "until Ctrl-C".into(),
        }
    );
    let end = args.duration_s.map(Duration::from_secs_f64);
    let mut alone_checked = false;
    while !stop.raised() && end.is_none_or(|e| started.elapsed() < e) {
        std::thread::sleep(Duration::from_millis(20));
        if !alone_checked && started.elapsed() > Duration::from_secs(2) {
            alone_checked = true;
            if connected(&session) == 0 {
                eprintln!(
                    "teleop link: no Zenoh router or peer reached yet (--connect {}): waiting for the ROS 2 system's",
                    args.zenoh.connect.first().map_or(DEFAULT_ENDPOINT, |s| s.as_str())
                );
            }
        }
    }
    let duration_s = started.elapsed().as_secs_f64();
    let ([forward, reverse], csv_error) = link.finish();
    net::session::close_within(session, net::session::CLOSE_WITHIN);
    let completed = !stop.raised() && args.duration_s.is_some();
    let summary = LinkSummary {
        completed: completed && csv_error.is_none(),
        reason: match (&csv_error, stop.raised(), args.duration_s) {
            (Some(e), _, _) => format!("channel.csv is incomplete: {e}"),
            (None, true, _) => "stopped by a signal".into(),
            (None, false, _) => "ran its duration".into(),
        },
        duration_s,
        epoch_unix_ns,
        from_domain: settings.from_domain,
        to_domain: settings.to_domain,
        scenario_sha256: loaded.sha256_hex.clone(),
        max_held_bytes: settings.max_held_bytes,
        cpu_time_s: runfolder::process::cpu_time_s(),
        peak_rss_mb: runfolder::process::peak_rss_mb(),
        forward,
        reverse,
    };
    runfolder::files::write_json(&args.out.join("summary.json"), &summary)?;
    for (name, d) in [("forward", &summary.forward), ("reverse", &summary.reverse)] {
        if d.received > 0 {
            eprintln!(
                "teleop link: {name}: {} received, {} delivered, {} lost; delay error p50 {:.0} us, p99 {:.0} us; held at most {:.1} MB",
                d.received,
                d.fates.get("delivered").copied().unwrap_or(0),
                d.received - d.fates.get("delivered").copied().unwrap_or(0),
                d.error_us.p50,
                d.error_us.p99,
                d.held_peak_bytes as f64 / 1e6
            );
        }
    }
    if let Some(e) = csv_error {
        anyhow::bail!("{}: {e}", args.out.join("channel.csv").display());
    }
    if stop.raised() && args.duration_s.is_some() {
        return Err(runfolder::exit::Interrupted.into());
    }
    Ok(())
}

/// The routers and peers `session` is connected to.
fn connected(session: &zenoh::Session) -> usize {
    use zenoh::Wait as _;
    let info = session.info();
    info.routers_zid().wait().count() + info.peers_zid().wait().count()
}

/// Everything refused before anything starts: the domains, the topics, the link, the bound.
fn check(args: &LinkArgs) -> Result<(LinkSettings, LoadedScenario)> {
    let bad = |why: String| -> anyhow::Error { BadInput(why).into() };
    for (flag, d) in [
        ("--from-domain", args.from_domain),
        ("--to-domain", args.to_domain),
    ] {
        if d > common::scenario::MAX_DOMAIN_ID {
            return Err(bad(format!(
                "{flag} {d}: a ROS 2 domain is 0 to {}",
                common::scenario::MAX_DOMAIN_ID
            )));
        }
    }
    if args.from_domain == args.to_domain {
        return Err(bad(format!(
            "--from-domain and --to-domain are both {}: the link would hear its own messages",
            args.from_domain
        )));
    }
    let qualify = |flag: &str, list: &[String]| -> Result<Vec<String>> {
        let mut out: Vec<String> = Vec::new();
        for t in list {
            let q = keys::qualify_topic(t).map_err(|why| bad(format!("{flag} {t:?}: {why}")))?;
            if out.contains(&q) {
                return Err(bad(format!("{flag} {q}: given twice")));
            }
            out.push(q);
        }
        Ok(out)
    };
    let forward = qualify("--topic", &args.topics)?;
    let reverse = qualify("--reverse-topic", &args.reverse_topics)?;
    if forward.is_empty() && reverse.is_empty() {
        return Err(bad(
            "no topic to carry: give --topic or --reverse-topic".into()
        ));
    }
    if let Some(t) = forward.iter().find(|t| reverse.contains(t)) {
        return Err(bad(format!(
            "{t} is both a --topic and a --reverse-topic: the link would carry its own messages back"
        )));
    }
    if let Some(d) = args.duration_s {
        if !(d.is_finite() && d > 0.0) {
            return Err(bad(format!("--duration-s {d}: must be > 0")));
        }
    }
    if args.zenoh.tls.is_some() {
        return Err(bad(
            "teleop link does not run in secure mode (--tls) yet: ROS 2 traffic would bypass the access rules"
                .into(),
        ));
    }
    let loaded = load_link(args)?;
    for dir in ["master_to_slave", "slave_to_master"] {
        let side = if dir == "master_to_slave" {
            common::Side::Master
        } else {
            common::Side::Slave
        };
        if loaded
            .scenario
            .channel
            .direction(side)
            .rate_bits_s
            .is_some()
        {
            return Err(bad(format!(
                "channel.{dir}.rate_bits_s: the model's rate serialises samples of one nominal size (packet_bytes); ROS 2 messages differ in size (an image is a megabyte), so the link does not apply a rate: remove it"
            )));
        }
    }
    let max_held_bytes = args.max_held_mb.saturating_mul(1 << 20);
    if let Some(free) = available_memory_bytes() {
        if max_held_bytes.saturating_mul(2) > free {
            return Err(bad(format!(
                "--max-held-mb {}: two directions may hold {} MiB, more than the {} MiB of memory available; lower it",
                args.max_held_mb,
                2 * args.max_held_mb,
                free >> 20
            )));
        }
    }
    Ok((
        LinkSettings {
            from_domain: args.from_domain,
            to_domain: args.to_domain,
            forward,
            reverse,
            max_held_bytes,
        },
        loaded,
    ))
}

/// The scenario of the link: a preset, a netem line, or a file, with `--seed` and `--set`.
fn load_link(args: &LinkArgs) -> Result<LoadedScenario> {
    let mut scenario = args.scenario.clone();
    if let Some(seed) = args.seed {
        scenario.set.insert(0, format!("channel.seed={seed}"));
    }
    if let Some(name) = &args.preset {
        let text = common::scenario::link_preset(name).ok_or_else(|| {
            BadInput(format!(
                "--preset {name:?}: no such link preset ({})",
                common::scenario::LINK_PRESETS
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
        return scenario.load_or(text, &format!("preset {name}"));
    }
    if let Some(line) = &args.netem {
        let text = netem_scenario(line);
        return scenario
            .load_or(&text, &format!("netem {line:?}"))
            .map_err(|e| BadInput(format!("--netem: {e:#}")).into());
    }
    if args.scenario.scenario.is_none() {
        return Err(BadInput(
            "which link? give --preset NAME, --netem LINE or --scenario FILE".into(),
        )
        .into());
    }
    scenario.load()
}

/// A scenario whose channel is `line` in both directions (the arms' keys are the paper's: the
/// link uses only its delays and channel).
fn netem_scenario(line: &str) -> String {
    let quoted = toml::Value::String(line.to_string()).to_string();
    let paper = common::scenario::PAPER_TOML;
    // The paper's own [delay.*] tables would give the delay twice: drop them.
    let mut out = String::new();
    let mut skipping = false;
    for l in paper.lines() {
        let t = l.trim_start();
        if t.starts_with('[') {
            skipping = t.starts_with("[delay");
        }
        if !skipping {
            out.push_str(l);
            out.push('\n');
        }
    }
    out.push_str(&format!("\n[delay]\n\n[channel]\nnetem = {quoted}\n"));
    out
}

/// `MemAvailable` of `/proc/meminfo`, bytes (None where there is none).
fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string(Path::new("/proc/meminfo")).ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
