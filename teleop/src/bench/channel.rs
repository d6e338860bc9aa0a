//! `teleop bench channel`: one channel emulator's delay accuracy and CPU under N synthetic
//! 1 kHz streams from a load generator in this process.

use super::*;

/// One load case: `n` synthetic 1 kHz streams through a channel-emulator child process.
pub(super) struct LoadResult {
    /// The emulator kept up and finished normally.
    completed: bool,
    /// Samples still queued in the emulator when it stopped.
    pending: u64,
    e2e: Spread,
    emulator: Spread,
    received: usize,
    expected: usize,
    emulator_cpu_pct: f64,
}

/// The load test's constant delay, s.
pub(super) const LOAD_DELAY_S: f64 = 0.5;

/// One case of `teleop bench channel --json`.
#[derive(Debug, serde::Serialize)]
pub(super) struct ChannelCase {
    streams: usize,
    /// Which emulator: `this build` or the baseline's program.
    emulator: String,
    /// Samples the generator published.
    sent: usize,
    /// Samples that came back.
    delivered: usize,
    /// Publication time minus its instant (`due - lead`), us.
    emulator_error_us: Spread,
    /// The generator's arrival time minus that instant, us.
    end_to_end_us: Spread,
    emulator_cpu_pct: f64,
    /// The emulator finished normally (it kept up).
    completed: bool,
    /// Samples still queued when it stopped.
    pending: u64,
    /// Why the case failed, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// `teleop bench channel --json FILE`.
#[derive(Debug, serde::Serialize)]
pub(super) struct ChannelBenchJson {
    pub(super) seconds: f64,
    pub(super) cases: Vec<ChannelCase>,
}

/// One case: a channel emulator child process under `n` synthetic 1 kHz streams for
/// `seconds`, then its own report.
pub(super) fn load_case(n: usize, seconds: f64, program: &Path) -> Result<LoadResult> {
    // A constant 500 ms delay in both directions: the figures are about the relay, not the
    // profile. It is longer than the relay's lead (0.25 s), so every sample is held and
    // published at its instant `due - lead` (with a delay shorter than the lead it would go
    // out as it arrives, and the timing would not be exercised).
    let sets = vec![
        format!("run.duration_s={seconds:?}"),
        format!("delay.master_to_slave={{kind=\"constant\", delay_s={LOAD_DELAY_S:?}}}"),
        format!("delay.slave_to_master={{kind=\"constant\", delay_s={LOAD_DELAY_S:?}}}"),
    ];
    let sc = Scenario::from_toml_str(PAPER_TOML, &sets)?;
    let loaded = LoadedScenario::new(sc.clone(), "bench".into());
    let dir = std::env::temp_dir().join(format!("teleop-bench-channel-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("scenario.toml"), &loaded.resolved_toml)?;
    let session = run::fresh_session();
    let port = net::session::free_loopback_port(false)?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut emu = Command::new(program)
        .args([
            "channel-emulator",
            "--session",
            &session,
            "--listen",
            &endpoint,
            "--start-timeout-s",
            "20",
            // The synthetic streams are not a run: no run.mcap.
            "--no-record",
        ])
        .arg("--scenario")
        .arg(dir.join("scenario.toml"))
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let result = generate(n, seconds, &session, &endpoint, &loaded);
    let status = emu.wait()?;
    let r = emulator_figures(result?, &dir, status, seconds);
    let _ = std::fs::remove_dir_all(&dir);
    r
}

/// The load generator: pose as both arms to the emulator at `endpoint`, publish `n` streams
/// at 1 kHz for `seconds`, and time every sample that comes back against its instant.
fn generate(
    n: usize,
    seconds: f64,
    session: &str,
    endpoint: &str,
    loaded: &LoadedScenario,
) -> Result<LoadResult> {
    let session = session.to_string();
    let z = ZenohArgs {
        connect: vec![endpoint.to_string()],
        mode: Mode::Peer,
        ..Default::default()
    };
    let session_z = net::session::open(z.config(net::secure::Identity::Observer, &[], &[])?)?;
    let keys = Keys::new(&session)?;
    let clock = Arc::new(SystemClock::new(SleepStrategy::SleepSpin));
    let errors = Arc::new(Mutex::new(Vec::<f64>::with_capacity(
        n * (seconds as usize + 1) * 1000,
    )));
    let epoch_cell = Arc::new(Mutex::new(0u64));
    let _sub = {
        let errors = errors.clone();
        let clock = clock.clone();
        let epoch_cell = epoch_cell.clone();
        session_z
            .declare_subscriber(format!("{}/*/state/delayed", keys.root()))
            .callback(move |sample| {
                let now = clock.now_unix_ns();
                if let Ok(m) = decode::<DeliveryMsg>(&sample.payload().to_bytes()) {
                    let epoch = *epoch_cell.lock().expect("epoch");
                    let due = epoch as f64 + m.due_s * 1e9 - net::node::DEFAULT_RELAY_LEAD_S * 1e9;
                    errors
                        .lock()
                        .expect("errors")
                        .push((now as f64 - due) * 1e-3);
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?
    };
    // The keys the generator receives on, declared: Zenoh caches a declared key's route,
    // and matches an undeclared one against every subscription for every message.
    let _declared: Vec<_> = (0..n)
        .map(|i| {
            let side = if i % 2 == 0 { "master" } else { "slave" };
            session_z
                .declare_keyexpr(format!("{}/{side}-{i}/state/delayed", keys.root()))
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))
        })
        .collect::<Result<_>>()?;
    let publishers: Vec<_> = (0..n)
        .map(|i| {
            let side = if i % 2 == 0 { "master" } else { "slave" };
            // Not express: the generator stands for many arms, each sending one sample
            // per tick; one thread sending them unbatched would measure the generator.
            session_z
                .declare_publisher(format!("{}/{side}-{i}/state", keys.root()))
                .express(false)
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))
        })
        .collect::<Result<_>>()?;
    // Pose as both arms for the start protocol.
    let stop = net::node::StopFlag::never();
    let _s = session_z
        .liveliness()
        .declare_token(keys.alive("slave"))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (epoch, _m) = net::start::arm_wait_for_start(
        &session_z,
        &keys,
        &session,
        common::Side::Master,
        loaded.fingerprint_bytes(),
        ClockMode::Real,
        Duration::from_secs(20),
        &stop,
    )?;
    *epoch_cell.lock().expect("epoch") = epoch;
    clock.prepare_thread();
    let ticks = (seconds * 1000.0).round() as u64;
    for i in 0..ticks {
        clock.sleep_until(epoch + i * 1_000_000);
        for (k, p) in publishers.iter().enumerate() {
            let msg = StateMsg {
                session: session.clone(),
                seq: i,
                t_send_s: i as f64 * 0.001,
                send_unix_ns: clock.now_unix_ns(),
                x_m: [0.5, k as f64 * 1e-3],
                xd_m_s: [0.0, 0.0],
                ..Default::default()
            };
            p.put(encode(&msg))
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
    }
    // Let the last samples through, then leave: the emulator stops when both tokens go.
    std::thread::sleep(Duration::from_millis(300));
    let mut e = errors.lock().expect("errors").clone();
    let received = e.len();
    Ok(LoadResult {
        completed: true,
        pending: 0,
        e2e: spread(&mut e),
        emulator: Spread::default(),
        received,
        expected: n * ticks as usize,
        emulator_cpu_pct: 0.0,
    })
}

/// The emulator's side of a case, from its `channel.json`: completion, samples left queued,
/// its schedule error (the worse direction) and its CPU.
fn emulator_figures(
    mut r: LoadResult,
    dir: &std::path::Path,
    status: std::process::ExitStatus,
    seconds: f64,
) -> Result<LoadResult> {
    let rep: runfolder::emulator::ChannelReport =
        runfolder::files::read_json(&dir.join("channel.json"))
            .with_context(|| format!("the channel emulator wrote no report ({status})"))?;
    r.completed = status.success() && rep.completed;
    r.pending = rep.master_to_slave.pending_at_end + rep.slave_to_master.pending_at_end;
    // Both directions together: take the worse of the two.
    let (a, b) = (rep.master_to_slave.error_us, rep.slave_to_master.error_us);
    r.emulator = Spread {
        p01: a.p01.min(b.p01),
        p50: a.p50.max(b.p50),
        p99: a.p99.max(b.p99),
        max: a.max.max(b.max),
        min_value: a.min_value.min(b.min_value),
    };
    r.emulator_cpu_pct = rep.cpu_time_s / (seconds + 0.8) * 100.0;
    Ok(r)
}

pub(super) fn bench_channel(
    counts: &[usize],
    seconds: f64,
    baseline: Option<&Path>,
) -> Result<(String, Vec<ChannelCase>)> {
    let mut programs = vec![("this build".to_string(), std::env::current_exe()?)];
    if let Some(b) = baseline {
        programs.push((super::baseline_name(b)?, b.to_path_buf()));
    }
    let mut md = String::from("## 4. Channel emulator: accuracy and capacity\n\n");
    let _ = writeln!(md, "Goal: p50 <= 0.2 ms and p99 <= 1 ms at 2 streams; at least 100 streams (100 000 samples/s in, as many out) with p99 <= 1 ms. A load generator (one process, one thread, sharing the two cores with the emulator) publishes N synthetic 1 kHz streams through one emulator process with a {:.0} ms delay and receives them back; the emulator's error is its publication time minus the sample's instant (due time minus the 250 ms lead), the end-to-end error is the generator's arrival time minus that instant. {seconds} s per case; with a baseline (another build's emulator, `--baseline`), the two alternate at each stream count, under the same generator.\n", LOAD_DELAY_S * 1e3);
    let _ = writeln!(md, "| streams | emulator | samples/s in | emulator error p50 / p99 / max (us) | end-to-end p50 / p99 / max (us) | delivered | emulator CPU (% of a core) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let mut cases = Vec::new();
    for &n in counts {
        for (who, program) in &programs {
            let case = load_case(n, seconds, program);
            let _ = match &case {
                Ok(r) => writeln!(
                    md,
                    "| {n} | {who} | {} | {:.0} / {:.0} / {:.0} | {:.0} / {:.0} / {:.0} | {} of {}{} | {:.0} |",
                    n * 1000,
                    r.emulator.p50, r.emulator.p99, r.emulator.max,
                    r.e2e.p50, r.e2e.p99, r.e2e.max,
                    r.received, r.expected,
                    if r.completed { String::new() } else { format!(" (overloaded: {} still queued when it gave up)", r.pending) },
                    r.emulator_cpu_pct
                ),
                Err(e) => writeln!(md, "| {n} | {who} | {} | failed: {e:#} | | | |", n * 1000),
            };
            cases.push(match case {
                Ok(r) => ChannelCase {
                    streams: n,
                    emulator: who.clone(),
                    sent: r.expected,
                    delivered: r.received,
                    emulator_error_us: r.emulator,
                    end_to_end_us: r.e2e,
                    emulator_cpu_pct: r.emulator_cpu_pct,
                    completed: r.completed,
                    pending: r.pending,
                    error: None,
                },
                Err(e) => ChannelCase {
                    streams: n,
                    emulator: who.clone(),
                    sent: 0,
                    delivered: 0,
                    emulator_error_us: Spread::default(),
                    end_to_end_us: Spread::default(),
                    emulator_cpu_pct: 0.0,
                    completed: false,
                    pending: 0,
                    error: Some(format!("{e:#}")),
                },
            });
        }
    }
    let counts = counts
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let _ = writeln!(
        md,
        "\nCommand: `teleop bench channel --streams {counts} --json channel-bench.json [--baseline OTHER_TELEOP]`.\n"
    );
    Ok((md, cases))
}
