//! An arm outside the program (`slave.plant = "ros2"`): the slave's program runs only its
//! controller half, on the joint states a robot publishes, and commands efforts as
//! ros2_control's effort controller takes them. The robot here is a plant node written in
//! this test with hiroz (not with our publishing code), in a process of its own: the paper's
//! slave arm integrated with RK4 at 1 kHz on its own clock, the newest effort held over each
//! step (`common::plant::Plant`, the physics alone), publishing `/joint_states` and taking
//! `/effort_controller/commands`. Until its first command it holds still (its brakes), as it
//! does while its driver restarts.

use common::plant::{JointState as ArmState, Plant};
use common::scenario::{Scenario, PAPER_TOML};
use common::Vec2;
use hiroz::context::ZContextBuilder;
use hiroz::Builder;
use hiroz_msgs::builtin_interfaces::Time;
use hiroz_msgs::sensor_msgs::JointState;
use hiroz_msgs::std_msgs::{Float64MultiArray, Header};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tests::{json, num, realtime_guard, scratch, teleop_bin, workspace};
use zenoh::Wait;

/// The scenario both the run and the plant node take.
const SETS: [&str; 2] = ["slave.plant=\"ros2\"", "run.duration_s=6.0"];

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// The robot: run by [`start_plant`] as this test binary's ignored test `plant_node`, in a
/// process of its own, told where by the environment (nothing to do without it).
#[test]
#[ignore = "the plant node's process, started by the tests below"]
fn plant_node() {
    let (Ok(port), Ok(state_file)) = (std::env::var("PLANT_PORT"), std::env::var("PLANT_STATE"))
    else {
        return;
    };
    let sets: Vec<String> = std::env::var("PLANT_SETS")
        .unwrap_or_default()
        .split(';')
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect();
    let sc = Scenario::from_toml_str(PAPER_TOML, &sets).unwrap();
    let state_file = PathBuf::from(state_file);
    // A restarted driver finds the arm where its brakes held it.
    let q0 = std::fs::read_to_string(&state_file)
        .ok()
        .and_then(|t| {
            let v: Vec<f64> = t.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() == 2).then(|| Vec2::new(v[0], v[1]))
        })
        .unwrap_or(sc.slave.q0_rad);
    let mut plant = Plant {
        arm: sc.slave.arm,
        state: ArmState {
            q_rad: q0,
            qd_rad_s: Vec2::zeros(),
        },
    };
    let ctx = match std::env::var("PLANT_TLS") {
        // Secure mode: the run's robot certificate, over QUIC.
        Ok(dir) => ZContextBuilder::default()
            .with_zenoh_config(tls_config(port.parse().unwrap(), Path::new(&dir), "robot"))
            .build(),
        Err(_) => ZContextBuilder::default()
            .with_router_endpoint(format!("tcp/127.0.0.1:{port}"))
            .unwrap()
            .build(),
    }
    .unwrap();
    let node = ctx.create_node("robot").build().unwrap();
    let states = node
        .create_pub::<JointState>("/joint_states")
        .build()
        .unwrap();
    let effort: Arc<Mutex<Option<Vec2>>> = Arc::default();
    let e = effort.clone();
    let _commands = node
        .create_sub::<Float64MultiArray>("/effort_controller/commands")
        .build_with_callback(move |m: Float64MultiArray| {
            if m.data.iter().any(|v| v.abs() >= 400.0) {
                println!("an effort of 400 N m or more");
            }
            if m.data.len() == 2 && m.data.iter().all(|v| v.is_finite()) {
                let first = e.lock().unwrap().replace(Vec2::new(m.data[0], m.data[1]));
                if first.is_none() {
                    println!("commanded");
                }
            }
        })
        .unwrap();
    println!("up");
    let dt_ns = (sc.dt_s * 1e9).round() as u64;
    let mut next = unix_ns() + dt_ns;
    for i in 0u64.. {
        let now = unix_ns();
        if next > now {
            std::thread::sleep(Duration::from_nanos(next - now));
        }
        // Every period that has passed is a step of physics (a stall is caught up).
        while next <= unix_ns() {
            if let Some(u) = *effort.lock().unwrap() {
                plant.step(sc.dt_s, u, Vec2::zeros());
            }
            next += dt_ns;
        }
        let stamp = unix_ns();
        let s = plant.state;
        let u = effort.lock().unwrap().unwrap_or_default();
        states
            .publish(&JointState {
                header: Header {
                    stamp: Time {
                        sec: (stamp / 1_000_000_000) as i32,
                        nanosec: (stamp % 1_000_000_000) as u32,
                    },
                    frame_id: String::new(),
                },
                name: vec!["slave/q1".into(), "slave/q2".into()],
                position: vec![s.q_rad[0], s.q_rad[1]],
                velocity: vec![s.qd_rad_s[0], s.qd_rad_s[1]],
                effort: vec![u[0], u[1]],
            })
            .unwrap();
        if i % 10 == 0 {
            let tmp = state_file.with_extension("tmp");
            std::fs::write(&tmp, format!("{},{}", s.q_rad[0], s.q_rad[1])).unwrap();
            std::fs::rename(&tmp, &state_file).unwrap();
        }
    }
}

/// A Zenoh client's configuration for a secure run on `port`, as `who` of the certificates
/// in `dir` (TLS settings only). A QUIC client retries until the run listens.
fn tls_config(port: u16, dir: &Path, who: &str) -> zenoh::Config {
    let (cert, key) = (
        dir.join(format!("{who}.pem")),
        dir.join(format!("{who}.key")),
    );
    let endpoint = format!("quic/127.0.0.1:{port}");
    let mut c = tests::tls_client(
        "client",
        &endpoint,
        &dir.join("ca.pem"),
        Some((&cert, &key)),
    );
    c.insert_json5("connect/exit_on_failure", "false").unwrap();
    c.insert_json5("connect/timeout_ms", "-1").unwrap();
    c
}

/// The plant node's process on the run's `port` (in secure mode with the certificates of
/// `tls`); its lines (`up`, `commanded`) come on the returned receiver.
fn start_plant(
    port: u16,
    state: &Path,
    sets: &[&str],
    tls: Option<&Path>,
) -> (Child, std::sync::mpsc::Receiver<String>) {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    if let Some(dir) = tls {
        cmd.env("PLANT_TLS", dir);
    }
    let mut child = cmd
        .args(["plant_node", "--exact", "--ignored", "--nocapture"])
        .env("PLANT_PORT", port.to_string())
        .env("PLANT_STATE", state)
        .env("PLANT_SETS", sets.join(";"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    (child, rx)
}

/// Wait for the line `want` from a plant node (`secs` at most).
fn wait_line(rx: &std::sync::mpsc::Receiver<String>, want: &str, secs: u64) {
    let until = Instant::now() + Duration::from_secs(secs);
    loop {
        let left = until.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) if l.trim() == want => return,
            Ok(_) => {}
            Err(e) => panic!("the plant node never said {want:?}: {e}"),
        }
    }
}

/// A rogue publisher on the robot's topic, from this test's process: five states with a NaN
/// and five that do not name the arm's joints, 20 ms apart (and, in a plain run, five of
/// another type hash). Each must be refused and counted,
/// and none applied (the run stays as close to the model as without them).
fn publish_garbage(port: u16) {
    let ctx = ZContextBuilder::default()
        .with_router_endpoint(format!("tcp/127.0.0.1:{port}"))
        .unwrap()
        .build()
        .unwrap();
    publish_garbage_as(&ctx);
    // And five of a ROS 2 Humble's rmw_zenoh, which hashes no type: another key, which the
    // typed subscription never sees, refused as `type`.
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    // A new session learns where the subscribers are from the router's declarations, which
    // take up to ~0.5 s to reach it: a put before that goes nowhere (one of five was lost in a
    // CI run without this wait).
    std::thread::sleep(Duration::from_millis(500));
    let humble = "0/joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported";
    for _ in 0..5 {
        z.put(humble, vec![0u8, 1, 0, 0]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// [`publish_garbage`] from `ctx`.
fn publish_garbage_as(ctx: &hiroz::context::ZContext) {
    let node = ctx.create_node("rogue").build().unwrap();
    let rogue = node
        .create_pub::<JointState>("/joint_states")
        .build()
        .unwrap();
    // Let the subscription reach the router (its declarations propagate in ~0.5 s).
    std::thread::sleep(Duration::from_millis(500));
    let state = |names: [&str; 2], q1: f64| JointState {
        header: Header::default(),
        name: names.iter().map(|s| s.to_string()).collect(),
        position: vec![q1, 1.0],
        velocity: vec![0.0, 0.0],
        effort: vec![],
    };
    for _ in 0..5 {
        rogue
            .publish(&state(["slave/q1", "slave/q2"], f64::NAN))
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
        rogue.publish(&state(["elbow", "wrist"], 0.0)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `teleop run` of `sets` into `dir` on a free port (in secure mode with the certificates of
/// `tls`), and that port once it is open.
fn start_run_as(dir: &Path, sets: &[&str], tls: Option<&Path>) -> (Child, u16) {
    let port = net::session::free_loopback_port(tls.is_some()).unwrap();
    let mut cmd = Command::new(teleop_bin());
    cmd.current_dir(workspace())
        .args(["run", "--no-plots", "--port", &port.to_string()])
        .args(["--out", dir.to_str().unwrap()]);
    if let Some(d) = tls {
        cmd.arg("--tls").arg(d);
    }
    for s in sets {
        cmd.args(["--set", s]);
    }
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if tls.is_some() {
        // QUIC: nothing to connect to over TCP; the plant node's client retries.
        return (child, port);
    }
    tests::wait_for_tcp(port);
    (child, port)
}

fn start_run(dir: &Path, sets: &[&str]) -> (Child, u16) {
    start_run_as(dir, sets, None)
}

fn finish_run(run: Child) {
    let out = run.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "teleop run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every tick's effort went out, every state that came was valid, and the age of the state
/// each tick used is what a 1 kHz robot on loopback gives.
fn assert_the_loop_closed(dir: &Path, steps: f64) -> serde_json::Value {
    let s = json(&dir.join("slave.json"));
    let p = &s["plant"];
    println!("slave.json plant: {p}");
    assert_eq!(p["joint_states"], "/joint_states");
    assert_eq!(p["commands"], "/effort_controller/commands");
    assert_eq!(num(p, "command_errors"), 0.0);
    // One command per step; the queue holds eight, and the VM's stalls are shorter.
    assert_eq!(
        num(p, "commands_published") + num(p, "commands_dropped"),
        steps
    );
    assert!(num(p, "commands_dropped") <= 0.001 * steps, "{p}");
    // The robot publishes every 1 ms: about as many states as ticks arrived.
    assert!(num(p, "states_received") > 0.8 * steps, "{p}");
    assert_eq!(
        num(p, "measured_ticks") + num(p, "outage_ticks"),
        steps + 1.0
    );
    p.clone()
}

#[test]
fn an_outside_robot_closes_the_loop_as_the_built_in_plant_does() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-plant");
    let (run, port) = start_run(&dir, &SETS);
    let (mut plant, lines) = start_plant(port, &dir.join("robot-state.txt"), &SETS, None);
    wait_line(&lines, "commanded", 20);
    publish_garbage(port);
    finish_run(run);
    let _ = plant.kill();
    let _ = plant.wait();
    let p = assert_the_loop_closed(&dir, 6000.0);
    assert_eq!(
        p["states_refused"],
        serde_json::json!({"names": 5, "type": 5, "value": 5})
    );
    // A state is at most a period old plus the way over loopback: measured p50 ~0.6 ms,
    // p99 ~1.5 ms; 5 ms for the VM.
    assert!(num(&p, "state_age_ms.p50") < 1.5, "{p}");
    assert!(num(&p, "state_age_ms.p99") < 5.0, "{p}");
    assert!(num(&p, "outage_ticks") < 100.0, "{p}");
    let s = json(&dir.join("summary.json"));
    let cmp = &s["offline_comparison"];
    println!("against the model: {cmp}");
    assert_eq!(cmp["verdict"], "external-plant");
    assert_eq!(cmp["external_plant"], true);
    assert_eq!(cmp["channel_identical"], true);
    // The outside arm against the built-in model of it over the same channel: the torque held
    // over each 1 ms step and a state up to a period old move the paper run by 0.23-1.24 mm
    // over eight runs, more the older the state (the phase between the robot's clock and the
    // arm's is chance: state age p50 0.13 ms gave 0.23 mm, 1.05 ms gave 1.24 mm); held to
    // 2.5 mm. A VM stall ages one state by more: CI measured 3.97 mm with a state 13.4 ms old
    // (p99 1.34 ms), so where the worst state was older than 5 ms the bound is 8 mm, twice
    // that. A wrong sign, joint order or unit would be metres.
    let dev_m = num(cmp, "max_deviation_m");
    let bound_m = if num(&p, "state_age_ms.max") < 5.0 {
        2.5e-3
    } else {
        8e-3
    };
    assert!(dev_m < bound_m, "{dev_m} m (bound {bound_m} m), {p}");
    assert!(
        dev_m > 0.0,
        "an outside plant cannot be bit for bit the model"
    );
    // It tracks as the model does.
    let ratio = num(cmp, "rms_error_ratio");
    assert!((0.5..2.0).contains(&ratio), "{ratio}");
}

#[test]
fn the_loop_survives_the_robots_driver_restarting() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-plant-restart");
    let sets = [
        "slave.plant=\"ros2\"",
        "run.duration_s=8.0",
        "link.on_outage=\"damp\"",
    ];
    let (run, port) = start_run(&dir, &sets);
    let state = dir.join("robot-state.txt");
    let (mut plant, lines) = start_plant(port, &state, &sets, None);
    wait_line(&lines, "commanded", 20);
    std::thread::sleep(Duration::from_secs(3));
    plant.kill().unwrap();
    plant.wait().unwrap();
    let down = Instant::now();
    std::thread::sleep(Duration::from_millis(500));
    let (mut again, lines) = start_plant(port, &state, &sets, None);
    wait_line(&lines, "commanded", 20);
    let downtime_s = down.elapsed().as_secs_f64();
    finish_run(run);
    let _ = again.kill();
    let _ = again.wait();
    let p = assert_the_loop_closed(&dir, 8000.0);
    assert_eq!(p["states_refused"], serde_json::json!({}));
    println!("the driver was down {downtime_s:.3} s");
    // One outage, as long as the driver was down (less the state-age bound of 20 ms; plus
    // the new process's start, which is in the downtime measured here).
    assert_eq!(num(&p, "outages"), 1.0, "{p}");
    let lost_s = num(&p, "outage_ticks") * 1e-3;
    assert!(
        lost_s > 0.4 && lost_s < downtime_s + 0.1,
        "{lost_s} s lost, {downtime_s} s down"
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], true);
    assert_eq!(s["offline_comparison"]["verdict"], "external-plant");
    // Against the model that never stopped: the braked slave falls behind (160 mm in one
    // run), then tracks again (the master 1.4 mm and the slave 0.15 mm from the model at the
    // end in that run; held to 5 mm).
    let twin = tests::twin::offline_twin(Some(&dir.join("scenario.toml")), &[], &dir.join("twin"));
    let read = |d: &Path| runfolder::trajectory::read(&d.join("trajectory.csv")).unwrap();
    let (run, model) = (read(&dir), read(&twin));
    assert_eq!(run.len(), model.len());
    let apart = |r: &common::sim::TrajectoryRow, m: &common::sim::TrajectoryRow| {
        ((r.x_m - m.x_m).norm(), (r.x_s - m.x_s).norm())
    };
    let worst_s = run
        .iter()
        .zip(&model)
        .map(|(r, m)| apart(r, m).1)
        .fold(0.0, f64::max);
    let (end_m, end_s) = apart(run.last().unwrap(), model.last().unwrap());
    println!(
        "from the model: the slave {:.1} mm at worst, the master {:.2} mm and the slave {:.2} mm at the end",
        worst_s * 1e3,
        end_m * 1e3,
        end_s * 1e3
    );
    assert!(
        worst_s > 0.02,
        "the driver's restart left no mark: {worst_s} m"
    );
    assert!(end_m < 5e-3 && end_s < 5e-3, "{end_m} m, {end_s} m");
}

#[test]
fn what_an_outside_arm_cannot_do_is_refused_up_front() {
    // Not beside a real-time run: four programs starting at once would cost its ticks.
    let _rt = realtime_guard();
    let dir = scratch("ros2-plant-refused");
    let out = dir.to_str().unwrap();
    let outside = "slave.plant=\"ros2\"";
    for (args, says) in [
        (
            vec!["--clock", "lockstep", "--set", outside],
            "a robot does not wait for virtual time",
        ),
        (
            vec!["--pairs", "2", "--set", outside],
            "share the one robot",
        ),
        (
            vec!["--set", outside, "--set", "slave.robot.joints=[\"a\"]"],
            "slave.robot.joints",
        ),
        (
            vec![
                "--set",
                outside,
                "--set",
                "slave.robot.controller=\"/a//b\"",
            ],
            "slave.robot.controller",
        ),
    ] {
        let mut all = vec!["run", "--no-plots", "--out", out];
        all.extend(args);
        let o = tests::teleop(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(says), "{all:?}: {err}");
    }
}

#[test]
fn without_its_robot_an_outside_arm_says_what_it_waited_for() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-plant-absent");
    let o = tests::teleop(&[
        "run",
        "--no-plots",
        "--start-timeout-s",
        "2",
        "--set",
        "slave.plant=\"ros2\"",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["completed"], false);
    let why = std::fs::read_to_string(dir.join("slave.log")).unwrap();
    assert!(
        why.contains("no valid joint state on /joint_states") && why.contains("slave/q1"),
        "{why}"
    );
}

#[test]
fn in_secure_mode_only_the_robot_puts_states_and_only_the_slave_commands_it() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-plant-secure");
    let certs = scratch("ros2-plant-certs");
    tests::assert_success(&tests::teleop(&["certs", certs.to_str().unwrap()]));
    let (run, port) = start_run_as(&dir, &SETS, Some(&certs));
    let (mut plant, lines) = start_plant(port, &dir.join("robot-state.txt"), &SETS, Some(&certs));
    wait_line(&lines, "commanded", 30);
    // The master's and the observer's certificates: garbage states (counted if they got in)
    // and 500 N m efforts (the robot says so if one gets to it).
    let forgers: Vec<_> = ["master", "observer"]
        .iter()
        .map(|who| {
            ZContextBuilder::default()
                .with_zenoh_config(tls_config(port, &certs, who))
                .build()
                .unwrap()
        })
        .collect();
    let pubs: Vec<_> = forgers
        .iter()
        .map(|ctx| {
            let n = ctx.create_node("forger").build().unwrap();
            let p = n
                .create_pub::<Float64MultiArray>("/effort_controller/commands")
                .build()
                .unwrap();
            (n, p)
        })
        .collect();
    for ctx in &forgers {
        publish_garbage_as(ctx);
    }
    for _ in 0..20 {
        for (_, p) in &pubs {
            let forged = Float64MultiArray {
                data: vec![500.0, 500.0],
                ..Default::default()
            };
            p.publish(&forged).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    finish_run(run);
    let _ = plant.kill();
    let _ = plant.wait();
    let said: Vec<String> = lines.try_iter().collect();
    assert!(
        !said.iter().any(|l| l.contains("400 N m")),
        "a forged effort reached the robot"
    );
    let p = assert_the_loop_closed(&dir, 6000.0);
    assert_eq!(
        p["states_refused"],
        serde_json::json!({}),
        "forged states got in"
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["secure"], true);
    let dev_m = num(&s["offline_comparison"], "max_deviation_m");
    println!("secure: {dev_m} m from the model; {p}");
    // QUIC's way is longer (state age p99 1.9-2.6 ms against about 1 ms plain): 0.68-1.25 mm
    // from the model seen; held to 3 mm. A forged state or effort is caught above, directly.
    assert!(dev_m < 3e-3, "{dev_m} m");
}
