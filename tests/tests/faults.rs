//! The run survives what a real network and a real operator do: scheduled outages, a dead
//! process, signals, and garbage on the live topics. Real processes, real Zenoh sessions.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::hand_run::HandRun;
use tests::{
    assert_each_arm_saw_an_outage, assert_success, csv_column, csv_numbers, json, num,
    realtime_guard, scratch, teleop, teleop_bin, workspace,
};

/// A 2 s outage in each direction, with the damping-only hold: both arms see it, nothing
/// runs away, and the run matches the offline sampled model with the same outages.
#[test]
fn scheduled_outages_are_detected_held_and_recovered() {
    let _rt = realtime_guard();
    let dir = scratch("faults-outage");
    let out = teleop(&[
        "run",
        "--set",
        "run.duration_s=14.0",
        "--set",
        "channel.outage=[{start_s=3.0, duration_s=2.0, direction=\"master_to_slave\"}, {start_s=8.0, duration_s=2.0, direction=\"slave_to_master\"}]",
        "--set",
        "link.on_outage=\"damp\"",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], true);
    for arm in ["master", "slave"] {
        assert_eq!(num(&s, &format!("faults.{arm}_link.outages")), 1.0, "{arm}");
        let longest = num(&s, &format!("faults.{arm}_link.longest_outage_s"));
        // 2 s of lost samples, give or take the delay's change over the outage (|T'| <= 0.2).
        assert!(
            (1.5..2.5).contains(&longest),
            "{arm}: longest outage {longest} s"
        );
    }
    tests::assert_run_matches_offline(&s);
    tests::assert_everything_delivered(&s);
    let (header, rows) = csv_numbers(&dir.join("trajectory.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let vmax = rows
        .iter()
        .map(|r| (r[col("vm1")].hypot(r[col("vm2")])).max(r[col("vs1")].hypot(r[col("vs2")])))
        .fold(0.0, f64::max);
    assert!(vmax < 2.0, "peak speed {vmax} m/s");
}

/// The slave dies: the master notices the silence, `teleop run` stops the rest, exits
/// non-zero naming the slave, and leaves a summary that says so.
#[test]
fn a_dead_slave_is_detected_and_named() {
    let _rt = realtime_guard();
    let dir = scratch("faults-dead-slave");
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args(["run", "--no-plots", "--out", dir.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    let pattern = format!("slave --scenario {}", dir.join("scenario.toml").display());
    let killed = Command::new("pkill")
        .args(["-KILL", "-f", "--", &pattern])
        .status()
        .unwrap();
    assert!(killed.success(), "no slave process matched {pattern}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the slave process failed"), "{stderr}");
    let m = json(&dir.join("master.json"));
    assert_eq!(m["completed"], false);
    assert!(
        num(&m, "link.outages") >= 1.0,
        "the master should have seen the silence: {m}"
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], false);
    assert!(s["reason"].as_str().unwrap().contains("slave"), "{s}");
}

/// SIGTERM to `teleop run` stops all three within 2 s; every CSV ends on a complete row and
/// the summary says the run did not complete, and why.
#[test]
fn sigterm_stops_everything_cleanly() {
    let _rt = realtime_guard();
    let dir = scratch("faults-sigterm");
    let mut child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args(["run", "--no-plots", "--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    let pid = child.id().to_string();
    let sent = Instant::now();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let status = child.wait().unwrap();
    assert!(!status.success());
    // The children are gone too.
    let pattern = format!("--out {}", dir.display());
    let deadline = sent + Duration::from_secs(2);
    while Command::new("pgrep")
        .args(["-f", "--", &pattern])
        .status()
        .unwrap()
        .success()
    {
        assert!(
            Instant::now() < deadline,
            "children still running 2 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    for f in ["master.csv", "slave.csv", "channel.csv"] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(text.ends_with('\n'), "{f} does not end on a complete row");
        let fields = text.lines().next().unwrap().split(',').count();
        assert!(
            text.lines().all(|l| l.split(',').count() == fields),
            "{f} has a short row"
        );
    }
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], false);
    assert!(s["reason"].as_str().unwrap().contains("interrupted"), "{s}");
    assert_eq!(s["reports"]["master"]["completed"], false);
}

/// Garbage published onto the live topics from a separate Zenoh session is dropped and counted
/// by reason, and the trajectory is the one a clean run gives.
#[test]
fn garbage_on_the_live_topics_changes_nothing() {
    use net::wire::{encode, seal, seal_as, DeliveryMsg, StateMsg};
    use zenoh::Wait;
    let _rt = realtime_guard();
    let dir = scratch("faults-garbage");
    let port = net::session::free_loopback_port(false).unwrap();
    let session = format!("garbage{}", std::process::id());
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args([
            "run",
            "--no-plots",
            "--set",
            "run.duration_s=10.0",
            "--session",
            &session,
        ])
        .args(["--port", &port.to_string(), "--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    // Both arms hold real samples from t = 1.1 s on; inject from then until t = 6 s.
    std::thread::sleep(Duration::from_millis(2500));
    let good = |session: &str, seq: u64, x: f64| StateMsg {
        session: session.into(),
        seq,
        t_send_s: seq as f64 * 0.001,
        send_unix_ns: 0,
        x_m: [x, x],
        xd_m_s: [0.0, 0.0],
        ..Default::default()
    };
    let mut rng: u64 = 0x9e37_79b9;
    let mut next = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        rng >> 33
    };
    // Raw states go to the emulator, deliveries straight to the arms' delayed inputs (as a
    // forger would send them).
    // A delay each receiver accepts: Tm in [0.1, 0.5] s, Ts in [0.9, 1.3] s.
    let delivery = |m: StateMsg, delay_s: f64| {
        let due_s = m.t_send_s + delay_s;
        encode(&DeliveryMsg { state: m, due_s })
    };
    let started = Instant::now();
    let mut sent = 0;
    while started.elapsed() < Duration::from_secs(4) {
        for (t, delay) in [
            ("master/state", None),
            ("slave/state", None),
            ("master/state/delayed", Some(0.3)),
            ("slave/state/delayed", Some(1.1)),
        ] {
            let key = format!("teleop/{session}/{t}");
            let enc = |m: StateMsg| match delay {
                Some(d) => delivery(m, d),
                None => encode(&m),
            };
            let valid = enc(good(&session, 1, 0.5));
            let payloads: Vec<Vec<u8>> = vec![
                (0..(next() % 64)).map(|_| next() as u8).collect(), // random bytes
                valid[..valid.len() / 2].to_vec(),                  // truncated
                seal_as(99, valid[1], &valid[2..valid.len() - 4]),  // another version
                {
                    let mut v = valid.clone();
                    let i = v.len() / 2;
                    v[i] ^= 0x10;
                    v
                }, // a flipped bit
                seal(valid[1], &valid[2..valid.len() - 6]),         // a body cut short, sealed anew
                enc(StateMsg {
                    x_m: [f64::NAN, 0.0],
                    ..good(&session, 2, 0.0)
                }), // NaN
                enc(good(&session, 2, 1e6)),                        // absurd value
                enc(good("someone-else", 3_000, 0.1)),              // another session
                enc(good(&session, 90_000_000, 0.1)),               // from the future
                valid.clone(),                                      // a stale replay
            ];
            for p in payloads {
                z.put(&key, p).wait().unwrap();
                sent += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(sent > 1000);
    let s = json(&dir.join("summary.json"));
    // The garbage changed nothing: the run is its clean offline twin.
    tests::assert_run_matches_offline(&s);
    for arm in ["master", "slave"] {
        let r = json(&dir.join(format!("{arm}.json")));
        let rejected = &r["inbox"]["rejected"];
        for reason in [
            "version",
            "checksum",
            "malformed",
            "value",
            "session",
            "time",
        ] {
            assert!(
                rejected[reason].as_u64().unwrap_or(0) > 0,
                "{arm}: nothing rejected as {reason}: {rejected}"
            );
        }
        assert!(
            num(&r, "inbox.stale") > 0.0,
            "{arm}: the replays should count as stale"
        );
    }
    let c = json(&dir.join("channel.json"));
    for reason in [
        "version",
        "checksum",
        "malformed",
        "value",
        "session",
        "time",
        "replay",
    ] {
        assert!(
            c["rejected"][reason].as_u64().unwrap_or(0) > 0,
            "emulator: nothing rejected as {reason}"
        );
    }
}

/// The channel emulator is killed at about t = 5 s and started again 2 s later: it rejoins the
/// running session (adopting the arms' epoch), both arms report the outage and hold, and the
/// run completes and comes back to the offline trajectory.
#[test]
fn a_restarted_channel_emulator_rejoins_the_running_session() {
    let _rt = realtime_guard();
    // Every tick logged: the arms' logs then name every remote sample used (below).
    let run = HandRun::prepare(
        "faults-emulator-restart",
        "restart",
        &["run.duration_s=16.0", "run.log_every=1"],
    );
    let (dir, scenario) = (&run.dir, &run.scenario);
    let spawn = |role: &str| run.spawn(role, role);
    let mut emulator = spawn("channel-emulator");
    let mut master = spawn("master");
    let mut slave = spawn("slave");
    std::thread::sleep(Duration::from_millis(5500));
    emulator.kill().unwrap();
    let _ = emulator.wait();
    std::thread::sleep(Duration::from_secs(2));
    let log2 = dir.join("channel-emulator.log");
    let mut emulator = spawn("channel-emulator");
    for (name, child) in [
        ("master", &mut master),
        ("slave", &mut slave),
        ("channel-emulator", &mut emulator),
    ] {
        let status = child.wait().unwrap();
        assert!(
            status.success(),
            "{name} failed; see {}",
            dir.join(format!("{name}.log")).display()
        );
    }
    let log = std::fs::read_to_string(&log2).unwrap();
    assert!(
        log.contains("rejoining their session"),
        "the new emulator did not rejoin:\n{log}"
    );
    assert_success(&teleop(&["collect", "--no-plots", dir.to_str().unwrap()]));
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], true);
    assert_each_arm_saw_an_outage(&s, 1.5..4.0);
    // Its twin: the offline run that loses what the dead emulator lost. Each arm's log names
    // the remote sample it used at every tick; the one gap of more than a second in that
    // sequence is the outage (samples the dead emulator held or never received), the others
    // are the single samples a shortening delay skips. Offline, an outage of each direction
    // over exactly those send times loses the same samples; the rest of the run is then the
    // same channel, so the run must equal its twin as any real-time run does.
    let gap = |file: &str| {
        let used: Vec<f64> = csv_column(&dir.join(file), "remote_seq")
            .into_iter()
            .filter(|&q| q >= 0.0)
            .collect();
        let (a, b) = used
            .windows(2)
            .map(|w| (w[0], w[1]))
            .max_by(|x, y| (x.1 - x.0).total_cmp(&(y.1 - y.0)))
            .unwrap();
        assert!(
            b - a > 1000.0,
            "{file}: no outage in the samples used ({a} -> {b})"
        );
        (a, b)
    };
    let dt = num(&s, "dt_s");
    let outage = |(a, b): (f64, f64), direction: &str| {
        format!(
            "{{start_s={}, duration_s={}, direction=\"{direction}\"}}",
            (a + 0.5) * dt,
            (b - a - 1.0) * dt
        )
    };
    let (m_gap, s_gap) = (gap("slave.csv"), gap("master.csv"));
    let twin_dir = dir.join("twin");
    let twin = teleop(&[
        "sim",
        "--no-plots",
        "--scenario",
        scenario.to_str().unwrap(),
        "--delay-model",
        "sampled",
        "--set",
        &format!(
            "channel.outage=[{}, {}]",
            outage(m_gap, "master_to_slave"),
            outage(s_gap, "slave_to_master")
        ),
        "--out",
        twin_dir.to_str().unwrap(),
    ]);
    assert_success(&twin);
    // As any real-time run against its offline twin, by the one rule: equal when no sample
    // was late, else within REAL_TIME_TOLERANCE_M. Measured: 0 late, equal (the twin built
    // from the logs of every 10th tick missed up to 9 samples at the edges and was 2.3 mm
    // off: a one-sample error at an edge is caught).
    let (c, verdict) = tests::twin::judge_against(dir, &twin_dir);
    println!(
        "outage: master samples {m_gap:?} and slave samples {s_gap:?} unused; {} of {} rows differ, max deviation from the twin {:e} m",
        c.rows_differing, c.rows, c.max_deviation_m
    );
    assert!(
        verdict.is_ok(),
        "against the twin with the same outage: {}",
        verdict.unwrap_err()
    );
}

/// A slave restarted into a running session refuses to join (it would run through the
/// ticks it missed in a burst) and says why; the run it left goes on without it.
#[test]
fn a_restarted_arm_refuses_to_join_a_running_session() {
    let _rt = realtime_guard();
    let run = HandRun::prepare("faults-arm-restart", "armrestart", &["run.duration_s=6.0"]);
    let dir = &run.dir;
    let spawn = |role: &str, log: &str| run.spawn(role, log);
    let mut emulator = spawn("channel-emulator", "channel-emulator");
    let mut master = spawn("master", "master");
    let mut slave = spawn("slave", "slave");
    std::thread::sleep(Duration::from_millis(2500));
    slave.kill().unwrap();
    let _ = slave.wait();
    let started = Instant::now();
    let again = spawn("slave", "slave-again").wait().unwrap();
    let text = std::fs::read_to_string(dir.join("slave-again.log")).unwrap();
    println!("{text}");
    assert!(!again.success(), "the restarted slave ran");
    assert!(
        text.contains("an arm cannot join a running session") && text.contains("started"),
        "{text}"
    );
    // It refused at the first announcement it heard (every 100 ms), not after its timeout.
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    assert!(!dir.join("slave-again.csv").exists());
    // The run it left goes on without it: the master runs every tick of its 6 s (holding,
    // its input lost since the slave died) and the emulator ends once the master is gone.
    let finished = |c: &mut std::process::Child, within: Duration| {
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = c.try_wait().unwrap() {
                return Some(status);
            }
            if Instant::now() >= deadline {
                let _ = c.kill();
                let _ = c.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let master_exit = finished(&mut master, Duration::from_secs(20));
    let emulator_exit = finished(&mut emulator, Duration::from_secs(20));
    assert!(
        master_exit.is_some_and(|s| s.success()),
        "master: {master_exit:?}"
    );
    assert!(
        emulator_exit.is_some(),
        "the emulator did not end after the master"
    );
    let m = json(&dir.join("master.json"));
    assert_eq!(m["completed"], true, "{m}");
    assert_eq!(num(&m, "timing.ticks"), 6000.0, "{m}");
    assert!(num(&m, "link.outages") >= 1.0, "{m}");
}
