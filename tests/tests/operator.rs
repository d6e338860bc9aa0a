//! A person in the loop (`[operator] kind = "live"`): inputs published straight to the
//! master during a real-time run move its hand's target; what it applied is the session,
//! written into the run folder's `scenario.toml` as `kind = "recorded"`, which `teleop sim`
//! and a lockstep run replay byte for byte. Malformed input is refused and counted.

use net::wire::{encode, seal, OperatorInput, OperatorMsg};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tests::{assert_success, json, num, realtime_guard, scratch, teleop, teleop_bin, workspace};
use zenoh::Wait;

const LIVE: &str =
    "operator={kind=\"live\", start_m=[0.55, 0.45], stiffness_n_m=200.0, damping_n_s_m=40.0}";

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn teleop_sim_refuses_a_live_operator_and_replays_a_recorded_one() {
    let o = teleop(&[
        "sim",
        "--no-plots",
        "--set",
        LIVE,
        "--out",
        scratch("op-sim").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs a person"));
    let bad = "operator={kind=\"recorded\", start_m=[0.5, 0.4], stiffness_n_m=200.0, damping_n_s_m=40.0, targets=[[10.0, 0.5, 0.3], [5.0, 0.5, 0.2]]}";
    let o = teleop(&["sim", "--delay-model", "sampled", "--set", bad]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("operator.targets[1]: ticks must increase"));
}

#[test]
fn inputs_drive_the_master_and_the_session_replays_byte_for_byte() {
    let _rt = realtime_guard();
    let dir = scratch("op-live");
    let port = net::session::free_loopback_port(false).unwrap();
    let session = format!("live{}", std::process::id());
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args([
            "run",
            "--no-plots",
            "--set",
            "run.duration_s=8.0",
            "--set",
            LIVE,
        ])
        .args([
            "--session",
            &session,
            "--port",
            &port.to_string(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    let key = net::session::Keys::new(&session).unwrap().operator();
    let mut seq = 0;
    let mut send = |input: OperatorInput, to: &str| {
        seq += 1;
        let msg = OperatorMsg {
            session: to.into(),
            seq,
            send_unix_ns: now_ns(),
            input,
        };
        z.put(&key, encode(&msg)).wait().unwrap();
    };
    std::thread::sleep(Duration::from_millis(2500));
    send(OperatorInput::Target([0.65, 0.35]), &session);
    // Refused at the edge, each counted: a NaN, a flipped bit, another session's input.
    send(OperatorInput::Target([f64::NAN, 0.3]), &session);
    let mut flipped = encode(&OperatorMsg {
        session: session.clone(),
        seq: 0,
        send_unix_ns: 0,
        input: OperatorInput::Recenter,
    });
    flipped[5] ^= 0x10;
    z.put(&key, flipped).wait().unwrap();
    send(OperatorInput::Target([0.1, 0.1]), "someone-else");
    z.put(&key, seal(7, b"\x00\x01")).wait().unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    // A flood at 10 kHz for 0.3 s of the same velocity: the run stays on time.
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(300) {
        send(OperatorInput::Velocity([0.0, 0.1]), &session);
        std::thread::sleep(Duration::from_micros(100));
    }
    std::thread::sleep(Duration::from_millis(800));
    send(OperatorInput::Point([0.45, 0.55]), &session);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let master = json(&dir.join("master.json"));
    let hand = &master["hand"];
    assert_eq!(num(hand, "refused.value"), 1.0, "{hand}");
    assert_eq!(num(hand, "refused.checksum"), 1.0, "{hand}");
    assert_eq!(num(hand, "refused.session"), 1.0, "{hand}");
    assert_eq!(num(hand, "refused.malformed"), 1.0, "{hand}");
    assert!(
        num(hand, "targets") > 100.0,
        "the velocity moved the target at every tick: {hand}"
    );
    println!(
        "latency from a published input to the tick that used it: p50 {:.0} us, p99 {:.0} us",
        num(hand, "latency_us.p50"),
        num(hand, "latency_us.p99")
    );
    // The master's path follows the targets: after the first target it heads there.
    let targets = tests::csv_numbers(&dir.join("operator.csv")).1;
    let (first, last) = (&targets[0], &targets[targets.len() - 1]);
    assert_eq!((first[2], first[3]), (0.65, 0.35));
    assert!(
        (last[2] - 0.45).abs() < 1e-9 && (last[3] - 0.55).abs() < 1e-9,
        "{last:?}"
    );

    // The folder's scenario is the session; the run was judged against its replay.
    let scenario = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    assert!(scenario.contains("kind = \"recorded\""), "{scenario}");
    assert!(dir.join("scenario.live.toml").exists());
    let summary = json(&dir.join("summary.json"));
    let sim = dir.join("replay-sim");
    tests::sim_sampled(&dir.join("scenario.toml"), &sim);
    let lockstep = dir.join("replay-lockstep");
    assert_success(&teleop(&[
        "run",
        "--clock",
        "lockstep",
        "--no-plots",
        "--scenario",
        dir.join("scenario.toml").to_str().unwrap(),
        "--out",
        lockstep.to_str().unwrap(),
    ]));
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert_eq!(
        read(&sim),
        read(&lockstep),
        "the lockstep replay is not the offline replay"
    );
    // The targets are in run.mcap on /operator: the live run's as the master applied them,
    // the replays' from the session.
    let applied = tests::csv_row_count(&dir.join("operator.csv"));
    for d in [&sim, &lockstep] {
        let m = tests::mcap::McapFile::read(&d.join("run.mcap"));
        assert_eq!(m.count("/operator"), applied, "{}", d.display());
    }
    if num(&master, "telemetry_dropped") == 0.0 {
        let m = tests::mcap::McapFile::read(&dir.join("run.mcap"));
        assert_eq!(m.count("/operator"), applied, "the live run's run.mcap");
    }
    if summary["offline_comparison"]["late_samples"].as_u64() == Some(0) {
        assert_eq!(read(&dir), read(&sim), "the live run is not its replay");
    } else {
        assert!(
            num(&summary, "offline_comparison.max_deviation_m")
                < common::metrics::REAL_TIME_TOLERANCE_M
        );
    }
}

#[test]
fn a_websocket_client_drives_the_master_through_the_live_view() {
    let _rt = realtime_guard();
    let dir = scratch("op-ws");
    let ws_port = net::session::free_loopback_port(false).unwrap();
    let addr = format!("127.0.0.1:{ws_port}");
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args([
            "run",
            "--no-plots",
            "--set",
            "run.duration_s=7.0",
            "--set",
            LIVE,
            "--live",
            &addr,
        ])
        .args(["--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A client of the protocol written here (not the SDK): advertise, then publish.
    let mut ws = telemetry::client::LiveClient::connect(&addr, Duration::from_secs(20)).unwrap();
    ws.send_op(&serde_json::json!({
        "op": "advertise",
        "channels": [
            {"id": 1, "topic": "/operator/target", "encoding": "json", "schemaName": "operator/Target"},
            {"id": 2, "topic": "/cmd_vel", "encoding": "json", "schemaName": "geometry_msgs/Twist"},
            {"id": 3, "topic": "/tf", "encoding": "json", "schemaName": "tf2_msgs/TFMessage"},
        ]
    }))
    .unwrap();
    let publish = |ws: &mut telemetry::client::LiveClient, id: u32, json: &str| {
        let mut frame = vec![0x01];
        frame.extend_from_slice(&id.to_le_bytes());
        frame.extend_from_slice(json.as_bytes());
        ws.send_binary(frame).unwrap();
    };
    std::thread::sleep(Duration::from_millis(2500));
    publish(&mut ws, 1, r#"{"x_m": 0.62, "y_m": 0.38}"#);
    publish(&mut ws, 1, r#"{"x_m": "NaN", "y_m": 0.38}"#);
    publish(&mut ws, 1, r#"{"x_m": 1e9, "y_m": 0.38}"#);
    publish(&mut ws, 3, r#"{"transforms": []}"#);
    publish(&mut ws, 2, r#"{not json"#);
    std::thread::sleep(Duration::from_millis(1000));
    for _ in 0..25 {
        publish(
            &mut ws,
            2,
            r#"{"linear": {"x": -0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}}"#,
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let counts = json(&dir.join("operator_inputs.json"));
    assert_eq!(num(&counts, "accepted"), 26.0, "{counts}");
    assert_eq!(num(&counts, "refused.json"), 2.0, "{counts}");
    assert_eq!(num(&counts, "refused.value"), 1.0, "{counts}");
    assert_eq!(num(&counts, "refused.topic"), 1.0, "{counts}");
    let hand = json(&dir.join("master.json"))["hand"].clone();
    assert_eq!(num(&hand, "received"), 26.0, "{hand}");
    println!(
        "latency from the live view's receipt to the tick that used it: p50 {:.0} us, p99 {:.0} us",
        num(&hand, "latency_us.p50"),
        num(&hand, "latency_us.p99")
    );
    // The target went to (0.62, 0.38), then moved left at 0.1 m/s for about 0.5 s + hold_s.
    let targets = tests::csv_numbers(&dir.join("operator.csv")).1;
    assert_eq!((targets[0][2], targets[0][3]), (0.62, 0.38));
    let last = &targets[targets.len() - 1];
    assert!(
        (0.62 - last[2] - 0.08).abs() < 0.02,
        "moved {} m",
        0.62 - last[2]
    );
    let sim = dir.join("replay-sim");
    tests::sim_sampled(&dir.join("scenario.toml"), &sim);
    let summary = json(&dir.join("summary.json"));
    if summary["offline_comparison"]["late_samples"].as_u64() == Some(0) {
        assert_eq!(
            std::fs::read(dir.join("trajectory.csv")).unwrap(),
            std::fs::read(sim.join("trajectory.csv")).unwrap(),
            "the live run is not its replay"
        );
    }
}

#[test]
fn the_keyboard_moves_the_target_and_q_ends_the_session_with_a_complete_folder() {
    use std::io::Write;
    let _rt = realtime_guard();
    let dir = scratch("op-keys");
    // A pseudo-terminal for teleop (`script`, util-linux); after it, the terminal's settings,
    // to show they were given back.
    let cmd = format!(
        "{} run --operator keyboard --no-plots --set run.duration_s=12.0 --out {}; stty -a",
        teleop_bin().display(),
        dir.display()
    );
    let mut child = Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .current_dir(workspace())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("running script (util-linux)");
    let mut keys = child.stdin.take().unwrap();
    let mut press = |k: &[u8], wait_ms: u64| {
        keys.write_all(k).unwrap();
        keys.flush().unwrap();
        std::thread::sleep(Duration::from_millis(wait_ms));
    };
    std::thread::sleep(Duration::from_millis(3000));
    for _ in 0..3 {
        press(b"\x1b[A", 100);
    }
    for _ in 0..2 {
        press(b"\x1b[C", 100);
    }
    press(b"x", 1000); // not a key the keyboard uses
    press(b" ", 1000);
    press(b"q", 100);
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    // The terminal was given back: canonical mode and echo again.
    assert!(
        text.contains(" icanon") && text.contains(" echo "),
        "{text}"
    );
    assert!(!text.contains("-icanon"), "{text}");

    // Each arrow moved the target one documented step (10 mm), space re-centred it.
    let targets = tests::csv_numbers(&dir.join("operator.csv")).1;
    let xy: Vec<(f64, f64)> = targets.iter().map(|r| (r[2], r[3])).collect();
    let expected = [
        (0.55, 0.46),
        (0.55, 0.47),
        (0.55, 0.48),
        (0.56, 0.48),
        (0.57, 0.48),
        (0.55, 0.45),
    ];
    assert_eq!(xy.len(), expected.len(), "{xy:?}");
    for (got, want) in xy.iter().zip(expected) {
        assert!(
            (got.0 - want.0).abs() < 1e-12 && (got.1 - want.1).abs() < 1e-12,
            "{xy:?}"
        );
    }
    // q ended the session early, every program at the same tick, with a complete folder that
    // its recorded scenario replays.
    let last = json(&dir.join("master.json"))["ended_early_at_tick"]
        .as_u64()
        .expect("ended early");
    assert!(last < 12_000, "{last}");
    assert_eq!(
        json(&dir.join("slave.json"))["ended_early_at_tick"].as_u64(),
        Some(last)
    );
    let summary = json(&dir.join("summary.json"));
    assert_eq!(summary["completed"], true, "{summary}");
    let sim = dir.join("replay-sim");
    tests::sim_sampled(&dir.join("scenario.toml"), &sim);
    assert_eq!(
        tests::csv_row_count(&sim.join("trajectory.csv")),
        tests::csv_row_count(&dir.join("trajectory.csv"))
    );
    if summary["offline_comparison"]["late_samples"].as_u64() == Some(0) {
        assert_eq!(
            std::fs::read(dir.join("trajectory.csv")).unwrap(),
            std::fs::read(sim.join("trajectory.csv")).unwrap(),
            "the keyboard session is not its replay"
        );
        assert_eq!(
            summary["offline_comparison"]["channel_identical"], true,
            "{summary}"
        );
    }
}
