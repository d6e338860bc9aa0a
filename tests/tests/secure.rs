//! Secure mode: the three programs over Zenoh/QUIC (TLS 1.3) with mutual authentication and
//! access control by certificate identity. Strangers are let in by nothing; insiders can only
//! put what their identity allows; the run is the run a plain one gives.
//!
//! The intruders below are Zenoh sessions of this test process with hand-made configurations:
//! TLS settings only, and no access-control rules of their own (which would otherwise filter
//! their own forged puts and prove nothing).

use net::wire::{decode, encode, seal_as, DeliveryMsg, StateMsg};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tests::{assert_success, json, num, realtime_guard, scratch, teleop, teleop_bin, workspace};
use zenoh::Wait;

/// The intruders' configuration: TLS settings only ([`tests::tls_client`]).
fn intruder_config(
    mode: &str,
    endpoint: &str,
    ca: &Path,
    identity: Option<(&Path, &Path)>,
) -> zenoh::Config {
    tests::tls_client(mode, endpoint, ca, identity)
}

fn certs(dir: &Path) {
    assert_success(&teleop(&["certs", dir.to_str().unwrap()]));
}

fn sum(v: &serde_json::Value) -> u64 {
    v.as_object()
        .map(|m| m.values().filter_map(|x| x.as_u64()).sum())
        .unwrap_or(0)
}

#[test]
fn strangers_cannot_connect_and_insiders_cannot_forge_the_delayed_inputs() {
    let _rt = realtime_guard();
    let dir = scratch("secure-run");
    let ours = scratch("secure-certs");
    let theirs = scratch("secure-foreign-certs");
    certs(&ours);
    certs(&theirs);
    let port = net::session::free_loopback_port(true).unwrap();
    let endpoint = format!("quic/127.0.0.1:{port}");
    let session = format!("secure{}", std::process::id());
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args(["run", "--no-plots", "--set", "run.duration_s=14.0"])
        .args(["--session", &session, "--port", &port.to_string()])
        .args([
            "--tls",
            ours.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let ca = ours.join("ca.pem");
    let files = |d: &Path, who: &str| (d.join(format!("{who}.pem")), d.join(format!("{who}.key")));

    // 2. Valid certificates of the other programs (master, slave, the observer) from peers
    //    that are not those programs: they connect, but every put onto an arm's delayed input
    //    is refused by access control. The forgeries are plausible (right session, the latest
    //    sequence number plus one, a position 0.2 m off): delivered, they would be accepted.
    let mut intruders = Vec::new();
    for who in ["master", "slave", "observer"] {
        let (cert, key) = files(&ours, who);
        let z = zenoh::open(intruder_config(
            "client",
            &endpoint,
            &ca,
            Some((&cert, &key)),
        ))
        .wait()
        .unwrap_or_else(|e| panic!("a peer with the {who} certificate could not connect: {e}"));
        intruders.push((who, z));
    }
    // The master's certificate may read the slave's delayed state: a template for forgeries.
    let latest: Arc<Mutex<Option<DeliveryMsg>>> = Arc::default();
    let _tap = {
        let latest = latest.clone();
        intruders[0]
            .1
            .declare_subscriber(format!("teleop/{session}/slave/state/delayed"))
            .callback(move |s| {
                if let Ok(m) = decode::<DeliveryMsg>(&s.payload().to_bytes()) {
                    *latest.lock().unwrap() = Some(m);
                }
            })
            .wait()
            .unwrap()
    };
    // 1. Meanwhile, strangers: no certificate, or a certificate of another CA (even one that
    //    says "master"): the emulator refuses the handshake, so a client session cannot open.
    //    Over plain TCP nothing listens at all.
    let strangers = {
        let (ca, endpoint, theirs) = (ca.clone(), endpoint.clone(), theirs.clone());
        std::thread::spawn(move || {
            let (fc, fk) = (theirs.join("master.pem"), theirs.join("master.key"));
            let tcp = endpoint.replace("quic/", "tcp/");
            let mut let_in = Vec::new();
            for (what, endpoint, identity) in [
                ("no certificate", &endpoint, None),
                (
                    "another CA's master certificate",
                    &endpoint,
                    Some((fc.as_path(), fk.as_path())),
                ),
                ("plain TCP", &tcp, None),
            ] {
                let opened = zenoh::open(intruder_config("client", endpoint, &ca, identity)).wait();
                if opened.is_ok() {
                    let_in.push(what);
                }
            }
            let_in
        })
    };
    let started = Instant::now();
    let mut forged = 0u64;
    while started.elapsed() < Duration::from_secs(8) {
        let template = latest.lock().unwrap().clone();
        for (who, z) in &intruders {
            let Some(t) = &template else { continue };
            for side in ["master", "slave"] {
                let fake = DeliveryMsg {
                    state: StateMsg {
                        seq: t.state.seq + 1,
                        x_m: [t.state.x_m[0] + 0.2, t.state.x_m[1] + 0.2],
                        ..t.state.clone()
                    },
                    due_s: t.due_s + 0.001,
                };
                z.put(
                    format!("teleop/{session}/{side}/state/delayed"),
                    encode(&fake),
                )
                .wait()
                .unwrap();
                forged += 1;
            }
            // Raw state under another program's name: refused (the emulator would count
            // another session's message as `session` if it got in).
            if *who != "master" {
                let mut other = t.state.clone();
                other.session = "someone-else".into();
                z.put(format!("teleop/{session}/master/state"), encode(&other))
                    .wait()
                    .unwrap();
            }
        }
        // Control: the master's certificate may put the master's raw state, so a wrong-version
        // payload from it does reach the emulator and is counted there, showing the intruders
        // were connected and their puts went out.
        let frame = encode(&StateMsg {
            session: session.clone(),
            seq: 0,
            t_send_s: 0.0,
            send_unix_ns: 0,
            x_m: [0.0; 2],
            xd_m_s: [0.0; 2],
            ..Default::default()
        });
        let wrong = seal_as(99, frame[1], &frame[2..frame.len() - 4]);
        intruders[0]
            .1
            .put(format!("teleop/{session}/master/state"), wrong)
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(forged > 1000, "only {forged} forgeries sent");
    drop(intruders);
    let let_in = strangers.join().unwrap();
    assert!(
        let_in.is_empty(),
        "the secure emulator opened a session with a client with {let_in:?}"
    );

    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every violation, not just the first: a failure here says all that got through.
    let mut failures = Vec::new();
    let c = json(&dir.join("channel.json"));
    if c["rejected"]["version"].as_u64().unwrap_or(0) == 0 {
        failures.push(format!(
            "control: the master-certificate intruder's put on its own topic never reached the emulator: {}",
            c["rejected"]
        ));
    }
    if c["rejected"]["session"].as_u64().unwrap_or(0) != 0 {
        failures.push(format!(
            "puts of the master's state under another identity got into the emulator: {}",
            c["rejected"]
        ));
    }
    for (arm, from) in [("master", "slave_to_master"), ("slave", "master_to_slave")] {
        let r = json(&dir.join(format!("{arm}.json")));
        let accepted = num(&r, "inbox.accepted");
        let published = num(&c, &format!("{from}.published"));
        if sum(&r["inbox"]["rejected"]) != 0
            || num(&r, "inbox.stale") != 0.0
            || accepted > published
        {
            failures.push(format!(
                "forgeries reached the {arm}'s delayed input: {} (the emulator published {published})",
                r["inbox"]
            ));
        }
    }
    let s = json(&dir.join("summary.json"));
    if s["secure"] != true {
        failures.push(format!("summary.json says secure = {}", s["secure"]));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Nothing got in: the run is its offline twin (bit for bit unless a VM stall made a
    // sample late; see `REAL_TIME_TOLERANCE_M`).
    tests::assert_run_matches_offline(&s);
    tests::assert_everything_delivered(&s);
}

#[test]
fn certs_refuses_to_overwrite_and_run_refuses_a_folder_without_certificates() {
    let dir = scratch("secure-certs-twice");
    certs(&dir);
    let before = std::fs::read(dir.join("slave.key")).unwrap();
    let again = teleop(&["certs", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    assert_eq!(std::fs::read(dir.join("slave.key")).unwrap(), before);
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(dir.join("slave.key"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(
        mode & 0o077,
        0,
        "a private key is readable by others: {mode:o}"
    );

    std::fs::remove_file(dir.join("observer.key")).unwrap();
    let out_dir = scratch("secure-no-run");
    let out = teleop(&[
        "run",
        "--tls",
        dir.to_str().unwrap(),
        "--out",
        out_dir.join("r").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("observer.key"));
    assert!(!out_dir.join("r").exists(), "a refused run left a folder");

    let out = teleop(&[
        "certs",
        "--host",
        "not a name!",
        scratch("secure-bad-host").join("c").to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// In secure mode a person's inputs come from the emulator's live view only: valid
/// certificates of the other programs cannot put them, and the observer may subscribe to
/// `teleop/**` and receives the states it may see, nothing else.
#[test]
fn only_the_live_view_may_move_the_operators_hand_and_the_observer_sees_the_states() {
    use net::wire::{OperatorInput, OperatorMsg};
    let _rt = realtime_guard();
    let dir = scratch("secure-operator");
    let ours = scratch("secure-operator-certs");
    certs(&ours);
    let port = net::session::free_loopback_port(true).unwrap();
    let ws_port = net::session::free_loopback_port(false).unwrap();
    let (endpoint, ws) = (
        format!("quic/127.0.0.1:{port}"),
        format!("127.0.0.1:{ws_port}"),
    );
    let session = format!("secop{}", std::process::id());
    let live =
        "operator={kind=\"live\", start_m=[0.55, 0.45], stiffness_n_m=200.0, damping_n_s_m=40.0}";
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args([
            "run",
            "--no-plots",
            "--set",
            "run.duration_s=7.0",
            "--set",
            live,
        ])
        .args([
            "--session",
            &session,
            "--port",
            &port.to_string(),
            "--live",
            &ws,
        ])
        .args([
            "--tls",
            ours.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut client = telemetry::client::LiveClient::connect(&ws, Duration::from_secs(20)).unwrap();
    client
        .send_op(&serde_json::json!({"op": "advertise", "channels": [
            {"id": 1, "topic": "/operator/target", "encoding": "json", "schemaName": "operator/Target"}]}))
        .unwrap();
    let ca = ours.join("ca.pem");
    let files = |who: &str| {
        (
            ours.join(format!("{who}.pem")),
            ours.join(format!("{who}.key")),
        )
    };
    let mut peers = Vec::new();
    for who in ["master", "slave", "observer"] {
        let (cert, key) = files(who);
        let z = zenoh::open(intruder_config(
            "client",
            &endpoint,
            &ca,
            Some((&cert, &key)),
        ))
        .wait()
        .unwrap_or_else(|e| panic!("{who}: {e}"));
        peers.push((who, z));
    }
    // A watcher of its own (a session's own puts reach its own subscribers without any ACL).
    let (cert, key) = files("observer");
    let watcher = zenoh::open(intruder_config(
        "client",
        &endpoint,
        &ca,
        Some((&cert, &key)),
    ))
    .wait()
    .unwrap();
    let seen: Arc<Mutex<Vec<String>>> = Arc::default();
    let _watch = {
        let seen = seen.clone();
        watcher
            .declare_subscriber("teleop/**")
            .callback(move |s| seen.lock().unwrap().push(s.key_expr().to_string()))
            .wait()
            .unwrap()
    };
    std::thread::sleep(Duration::from_millis(2500));
    let key = format!("teleop/{session}/operator");
    for (i, (_, z)) in peers.iter().enumerate() {
        for k in 0..50 {
            let msg = OperatorMsg {
                session: session.clone(),
                seq: k,
                send_unix_ns: 0,
                input: OperatorInput::Target([0.3 + 0.1 * i as f64, 0.3]),
            };
            z.put(&key, encode(&msg)).wait().unwrap();
        }
    }
    let mut frame = vec![0x01];
    frame.extend_from_slice(&1u32.to_le_bytes());
    frame.extend_from_slice(br#"{"x_m": 0.62, "y_m": 0.38}"#);
    client.send_binary(frame).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let hand = json(&dir.join("master.json"))["hand"].clone();
    assert_eq!(
        num(&hand, "received"),
        1.0,
        "inputs from other identities got in: {hand}"
    );
    let targets = tests::csv_numbers(&dir.join("operator.csv")).1;
    assert_eq!(targets.len(), 1);
    assert_eq!((targets[0][2], targets[0][3]), (0.62, 0.38));
    let seen = seen.lock().unwrap();
    let states = seen
        .iter()
        .filter(|k| k.ends_with("/state") || k.ends_with("/state/delayed"))
        .count();
    assert!(states > 1000, "the observer received {states} states");
    assert_eq!(
        states,
        seen.len(),
        "the observer received more than the states: {:?}",
        seen.iter().find(|k| !k.contains("/state"))
    );
    tests::assert_run_matches_offline(&json(&dir.join("summary.json")));
}

/// ROS 2 in secure mode: the arms' nodes reach the run through the emulator over mutual TLS,
/// and the rules hold for ROS 2 too. An outside hiroz node holding the observer's certificate
/// sees both nodes in the graph and reads the master's tip poses; nodes holding the slave's and
/// the observer's certificates publish forged poses on the master's topic, and none arrives,
/// while every pose a node with the master's certificate publishes there does.
#[test]
fn ros2_in_secure_mode_is_read_by_the_observer_and_forged_by_nobody() {
    use hiroz::Builder;
    use hiroz_msgs::geometry_msgs::{Point, Pose, PoseStamped};
    let _rt = realtime_guard();
    let dir = scratch("secure-ros2");
    let ours = scratch("secure-ros2-certs");
    certs(&ours);
    let port = net::session::free_loopback_port(true).unwrap();
    let endpoint = format!("quic/127.0.0.1:{port}");
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args(["run", "--no-plots", "--ros2", "--set", "run.duration_s=6.0"])
        .args(["--port", &port.to_string(), "--tls", ours.to_str().unwrap()])
        .args(["--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let ca = ours.join("ca.pem");
    let context = |who: &str| {
        let (cert, key) = (
            ours.join(format!("{who}.pem")),
            ours.join(format!("{who}.key")),
        );
        let c = intruder_config("client", &endpoint, &ca, Some((&cert, &key)));
        hiroz::context::ZContextBuilder::default()
            .with_zenoh_config(c)
            .build()
            .unwrap_or_else(|e| panic!("a ROS 2 node with the {who} certificate: {e}"))
    };
    let observer = context("observer");
    let node = observer.create_node("observer").build().unwrap();
    let tips: Arc<Mutex<Vec<f64>>> = Arc::default();
    let t = tips.clone();
    let _tips = node
        .create_sub::<PoseStamped>("/teleop/master/tip_pose")
        .build_with_callback(move |m: PoseStamped| t.lock().unwrap().push(m.pose.position.x))
        .unwrap();
    // The slave's and the observer's certificates forge; the master's own may publish its
    // topic, and does (456 m): the control that shows a put on this topic can arrive.
    let forgers: Vec<_> = ["slave", "observer", "master"]
        .iter()
        .map(|who| context(who))
        .collect();
    let forged = PoseStamped {
        pose: Pose {
            position: Point {
                x: 123.0,
                y: 0.0,
                z: 0.0,
            },
            ..Default::default()
        },
        ..Default::default()
    };
    let pubs: Vec<_> = forgers
        .iter()
        .map(|ctx| {
            let n = ctx.create_node("forger").build().unwrap();
            let p = n
                .create_pub::<PoseStamped>("/teleop/master/tip_pose")
                .build()
                .unwrap();
            (n, p)
        })
        .collect();
    std::thread::sleep(Duration::from_millis(1000));
    let mut own = forged.clone();
    own.pose.position.x = 456.0;
    for _ in 0..20 {
        for (k, (_, p)) in pubs.iter().enumerate() {
            p.publish(if k == 2 { &own } else { &forged }).unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let nodes = observer.graph().get_node_names();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for n in ["master", "slave"] {
        assert!(
            nodes.iter().any(|(a, b)| a == n && b == "/teleop"),
            "/teleop/{n} not in the observer's graph: {nodes:?}"
        );
    }
    let tips = tips.lock().unwrap();
    println!(
        "the observer read {} tip poses; graph {nodes:?}",
        tips.len()
    );
    // 100 Hz for the seconds the observer was subscribed (about 5 s): hundreds.
    assert!(tips.len() > 200, "{}", tips.len());
    assert!(
        tips.iter().all(|x| *x != 123.0),
        "a forged pose got through"
    );
    assert_eq!(
        tips.iter().filter(|x| **x == 456.0).count(),
        20,
        "the master's own puts"
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["secure"], true);
    tests::assert_run_matches_offline(&s);
}
