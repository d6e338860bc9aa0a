//! ROS 2: a run's arms as ROS 2 nodes, seen by an outside ROS 2 node written with hiroz (not
//! with our publishing code) that connects to the run's Zenoh endpoint as rmw_zenoh's default
//! configuration connects to its router. It finds our nodes and topics, with their types,
//! through the ROS graph (liveliness tokens), and what it receives equals the run's CSV rows
//! at their stamps.

use hiroz::context::ZContextBuilder;
use hiroz::qos::{QosDurability, QosHistory, QosProfile, QosReliability};
use hiroz::Builder;
use hiroz_msgs::geometry_msgs::PoseStamped;
use hiroz_msgs::sensor_msgs::JointState;
use hiroz_msgs::std_msgs::String as RosString;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tests::{csv_column, json, num, realtime_guard, scratch, teleop, teleop_bin, workspace};
use zenoh::Wait;

/// What the outside node collects.
#[derive(Default)]
struct Seen {
    joints: Vec<JointState>,
    tips: Vec<PoseStamped>,
    /// The slave's `remote_tip_pose`, with the wall-clock instant each arrived, ns.
    remote: Vec<(PoseStamped, u64)>,
    description: Option<String>,
}

fn stamp_ns(t: &hiroz_msgs::builtin_interfaces::Time) -> u64 {
    t.sec as u64 * 1_000_000_000 + t.nanosec as u64
}

/// The graph carries a type as DDS names it (`sensor_msgs::msg::dds_::JointState_`, as
/// rmw_zenoh's liveliness tokens do); `ros2 topic list -t` prints `sensor_msgs/msg/JointState`.
fn ros_type(dds: &str) -> String {
    match dds.split("::").collect::<Vec<_>>()[..] {
        [package, kind, "dds_", name] => {
            format!(
                "{package}/{kind}/{}",
                name.strip_suffix('_').unwrap_or(name)
            )
        }
        _ => dds.to_string(),
    }
}

/// The graph an outside node sees: both nodes in /teleop, our topics with their ROS 2 types.
fn assert_the_graph_shows_the_run(ctx: &hiroz::context::ZContext) {
    let want_nodes = [("master", "/teleop"), ("slave", "/teleop")];
    // Each topic with its type, as `ros2 topic list -t` prints them.
    let want_topics: Vec<(&str, &str)> = "\
        /teleop/master/joint_states sensor_msgs/msg/JointState
        /teleop/master/tip_pose geometry_msgs/msg/PoseStamped
        /teleop/master/felt_wrench geometry_msgs/msg/WrenchStamped
        /teleop/master/robot_description std_msgs/msg/String
        /teleop/master/remote_tip_pose geometry_msgs/msg/PoseStamped
        /teleop/slave/joint_states sensor_msgs/msg/JointState
        /teleop/slave/tip_pose geometry_msgs/msg/PoseStamped
        /teleop/slave/remote_tip_pose geometry_msgs/msg/PoseStamped
        /teleop/slave/robot_description std_msgs/msg/String
        /teleop/slave/contact_wrench geometry_msgs/msg/WrenchStamped
        /tf tf2_msgs/msg/TFMessage"
        .lines()
        .filter_map(|l| l.trim().split_once(' '))
        .collect();
    let started = Instant::now();
    let (nodes, topics) = loop {
        let nodes = ctx.graph().get_node_names();
        let topics: Vec<(String, String)> = ctx
            .graph()
            .get_topic_names_and_types()
            .into_iter()
            .map(|(t, ty)| (t, ros_type(&ty)))
            .collect();
        let has_nodes = want_nodes
            .iter()
            .all(|(n, ns)| nodes.iter().any(|(a, b)| a == n && b == ns));
        let has_topics = want_topics
            .iter()
            .all(|(t, ty)| topics.iter().any(|(a, b)| a == t && b == ty));
        if (has_nodes && has_topics) || started.elapsed() > Duration::from_secs(10) {
            break (nodes, topics);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    for (n, ns) in want_nodes {
        assert!(
            nodes.iter().any(|(a, b)| a == n && b == ns),
            "node {ns}/{n} not in the graph: {nodes:?}"
        );
    }
    for (t, ty) in want_topics {
        assert!(
            topics.iter().any(|(a, b)| a == t && b == ty),
            "topic {t} [{ty}] not in the graph: {topics:?}"
        );
    }
    println!("the graph an outside node sees: nodes {nodes:?}\ntopics {topics:?}");
}

/// The first liveliness token of the ROS graph on the run's `port` that `pred` accepts, asked
/// until it is there (a session may still be connecting when `open` returns; 10 s at most).
fn token_where(port: u16, what: &str, pred: impl Fn(&str) -> bool) -> String {
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    let started = Instant::now();
    loop {
        let tokens: Vec<String> = z
            .liveliness()
            .get("@ros2_lv/0/**")
            .wait()
            .unwrap()
            .iter()
            .filter_map(|r| r.into_result().ok().map(|s| s.key_expr().to_string()))
            .collect();
        if let Some(k) = tokens.iter().find(|k| pred(k)) {
            return k.clone();
        }
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "no {what} in {tokens:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The type hash rmw_zenoh on ROS 2 Jazzy puts in std_msgs/msg/String's keys (the `chatter`
/// example of its documentation) is in our description's liveliness token: a ROS 2 subscriber
/// matches our topic only if it is equal.
fn assert_the_description_has_jazzys_type_hash(port: u16) {
    const JAZZY_STRING: &str =
        "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
    let description = token_where(port, "a publisher token of robot_description", |k| {
        k.contains("/MP/") && k.contains("%teleop%master%robot_description")
    });
    assert!(description.contains(JAZZY_STRING), "{description}");
}

/// `teleop run --ros2` of 6 s with `extra` flags into `dir`, and an outside ROS 2 context on
/// its endpoint. The context joins as soon as the endpoint is open, before the arms' nodes
/// exist, so it sees them appear (rmw_zenoh's configuration connects once, so it must wait for
/// the router).
fn start_run(
    dir: &std::path::Path,
    extra: &[&str],
) -> (std::process::Child, u16, hiroz::context::ZContext) {
    let port = net::session::free_loopback_port(false).unwrap();
    let child = Command::new(teleop_bin())
        .current_dir(workspace())
        .args(["run", "--no-plots", "--ros2", "--set", "run.duration_s=6.0"])
        .args(["--port", &port.to_string(), "--out", dir.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    tests::wait_for_tcp(port);
    let ctx = ZContextBuilder::default()
        .with_router_endpoint(format!("tcp/127.0.0.1:{port}"))
        .unwrap()
        .build()
        .unwrap();
    (child, port, ctx)
}

#[test]
fn an_outside_ros2_node_sees_the_arms_and_their_states_equal_the_logs() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-run");
    let (child, port, ctx) = start_run(&dir, &[]);
    let node = ctx.create_node("observer").build().unwrap();

    assert_the_graph_shows_the_run(&ctx);
    assert_the_description_has_jazzys_type_hash(port);

    let seen = Arc::new(Mutex::new(Seen::default()));
    let s = seen.clone();
    let _joints = node
        .create_sub::<JointState>("/teleop/master/joint_states")
        .build_with_callback(move |m: JointState| s.lock().unwrap().joints.push(m))
        .unwrap();
    let s = seen.clone();
    let _remote = node
        .create_sub::<PoseStamped>("/teleop/slave/remote_tip_pose")
        .build_with_callback(move |m: PoseStamped| {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64;
            s.lock().unwrap().remote.push((m, now))
        })
        .unwrap();
    // The same topic's raw samples, below ROS 2: key, payload and attachment as rmw_zenoh
    // subscribers read them.
    let wire = zenoh::open(tests::peer_config(port)).wait().unwrap();
    let raw: Arc<Mutex<Vec<(String, Vec<u8>, Option<Vec<u8>>)>>> = Arc::default();
    let r = raw.clone();
    let _raw = wire
        .declare_subscriber("0/teleop/master/joint_states/**")
        .callback(move |sample| {
            r.lock().unwrap().push((
                sample.key_expr().to_string(),
                sample.payload().to_bytes().to_vec(),
                sample.attachment().map(|a| a.to_bytes().to_vec()),
            ))
        })
        .wait()
        .unwrap();
    let s = seen.clone();
    let _tips = node
        .create_sub::<PoseStamped>("/teleop/master/tip_pose")
        .build_with_callback(move |m: PoseStamped| s.lock().unwrap().tips.push(m))
        .unwrap();
    // Subscribed after it was published: transient local hands it over all the same.
    let latched = QosProfile {
        reliability: QosReliability::Reliable,
        durability: QosDurability::TransientLocal,
        history: QosHistory::KeepLast(std::num::NonZeroUsize::MIN),
        ..QosProfile::default()
    };
    let s = seen.clone();
    let _description = node
        .create_sub::<RosString>("/teleop/master/robot_description")
        .with_qos(latched)
        .build_with_callback(move |m: RosString| s.lock().unwrap().description = Some(m.data))
        .unwrap();

    let out = child.wait_with_output().unwrap();
    tests::assert_success(&out);
    std::thread::sleep(Duration::from_millis(200));
    let seen = seen.lock().unwrap();

    let master = json(&dir.join("master.json"));
    // An integer: as f64 (num) it would be rounded to 256 ns.
    let epoch = master["epoch_unix_ns"].as_u64().expect("epoch_unix_ns");
    let published = num(&master, "ros2.published");
    assert_eq!(num(&master, "ros2.dropped"), 0.0, "{master}");
    // 6 s at 100 Hz, tick 0 and the last included.
    assert_eq!(published, 601.0, "{master}");
    let path = dir.join("master.csv");
    let (steps, x1, x2) = (
        csv_column(&path, "step"),
        csv_column(&path, "x1_m"),
        csv_column(&path, "x2_m"),
    );
    let row_at = |stamp: u64| {
        let k = (stamp - epoch) / 1_000_000;
        assert_eq!((stamp - epoch) % 1_000_000, 0, "a stamp off the tick grid");
        let r = steps
            .iter()
            .position(|s| *s as u64 == k)
            .unwrap_or_else(|| panic!("no master.csv row for step {k}"));
        [x1[r], x2[r]]
    };
    // Subscribed within the first seconds of a 6 s run: most of its messages arrive.
    assert!(seen.tips.len() > 200, "{} tip poses", seen.tips.len());
    for p in &seen.tips {
        let r = row_at(stamp_ns(&p.header.stamp));
        assert_eq!(
            [p.pose.position.x, p.pose.position.y, p.pose.position.z],
            [r[0], r[1], 0.0]
        );
        assert_eq!(p.header.frame_id, "world");
    }
    // The joint angles put the chain's tip where the row says (the planar arm's closed
    // form against the chain's frames: rounding only, 1e-12 m).
    let sc = common::scenario::Scenario::paper();
    let (urdf, chain) = common::chain::planar::side_robot(common::Side::Master, &sc.master.arm);
    assert!(
        seen.joints.len() > 200,
        "{} joint states",
        seen.joints.len()
    );
    for j in &seen.joints {
        assert_eq!(j.name, ["master/q1", "master/q2"]);
        let r = row_at(stamp_ns(&j.header.stamp));
        let x = chain.tip_position(&j.position);
        assert!(
            (x.x - r[0]).abs() < 1e-12 && (x.y - r[1]).abs() < 1e-12,
            "{x:?} vs {r:?}"
        );
    }
    assert_eq!(seen.description.as_deref(), Some(urdf.as_str()));
    assert_the_slave_showed_what_it_used_and_when(&dir, epoch, &seen.remote);
    assert_the_samples_are_rmw_zenohs(&raw.lock().unwrap());
}

#[test]
fn ros2_settings_that_cannot_work_are_refused_up_front() {
    for (args, why) in [
        (
            vec!["run", "--ros2", "--set", "run.dt_s=0.003", "--no-plots"],
            "ros2.rate_hz",
        ),
        (
            vec!["run", "--set", "ros2={namespace=\"teleop\"}", "--no-plots"],
            "ros2.namespace",
        ),
        (
            vec!["master", "--ros2", "--ros2-namespace", "no_slash"],
            "--ros2-namespace",
        ),
    ] {
        let out = teleop(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(why), "{args:?}: {err}");
    }
    // Without --port a ROS 2 run listens where rmw_zenoh looks for its router; taken (here by
    // this test, or by anything else already), the run says so before it starts.
    let _held = std::net::TcpListener::bind(("127.0.0.1", 7447));
    let out = teleop(&["run", "--ros2", "--no-plots"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("port 7447") && err.contains("--port"), "{err}");
}

/// The slave's `remote_tip_pose`: each is the master's position a logged slave tick used
/// (`slave.csv`'s `remote_seq` and `remote_x*_m`, bit for bit), and none arrived before the
/// master was there plus the channel's shortest delay: held until due, never sent ahead.
fn assert_the_slave_showed_what_it_used_and_when(
    dir: &std::path::Path,
    epoch: u64,
    remote: &[(PoseStamped, u64)],
) {
    let path = dir.join("slave.csv");
    let (seqs, x1, x2) = (
        csv_column(&path, "remote_seq"),
        csv_column(&path, "remote_x1_m"),
        csv_column(&path, "remote_x2_m"),
    );
    let sc = common::scenario::Scenario::paper();
    let min_delay_ns =
        (common::channel::ChannelModel::new(&sc, common::Side::Master).min_delay_s() * 1e9) as u64;
    assert!(remote.len() > 200, "{} remote poses", remote.len());
    let mut ages_ms = Vec::new();
    for (p, arrived_ns) in remote {
        let stamp = stamp_ns(&p.header.stamp);
        let seq = ((stamp - epoch) / 1_000_000) as f64;
        let used = seqs
            .iter()
            .zip(x1.iter().zip(&x2))
            .any(|(q, (a, b))| *q == seq && [*a, *b] == [p.pose.position.x, p.pose.position.y]);
        assert!(
            used,
            "no slave.csv row used the master's sample {seq} at {:?}",
            p.pose.position
        );
        assert!(
            *arrived_ns >= stamp + min_delay_ns,
            "sample {seq} arrived {} ms after the master was there, before the channel's {} ms",
            (*arrived_ns as f64 - stamp as f64) * 1e-6,
            min_delay_ns as f64 * 1e-6
        );
        ages_ms.push((*arrived_ns - stamp) as f64 * 1e-6);
    }
    ages_ms.sort_by(f64::total_cmp);
    println!(
        "the slave's remote_tip_pose: {} messages, age on arrival min {:.1} ms, median {:.1} ms, \
         max {:.1} ms (the channel's shortest delay {:.1} ms)",
        ages_ms.len(),
        ages_ms[0],
        ages_ms[ages_ms.len() / 2],
        ages_ms[ages_ms.len() - 1],
        min_delay_ns as f64 * 1e-6
    );
}

/// Raw samples of `/teleop/master/joint_states` in rmw_zenoh's format (its design document,
/// "Topic and Service name mapping" and "Publishers"), read here byte by byte rather than by
/// hiroz: the key `<domain>/<topic>/<DDS type>/RIHS01_<64 hex digits>`; a CDR payload
/// (encapsulation `00 01 00 00`, little-endian CDR); and the attachment rmw_zenoh's
/// subscribers require, `sequence_number: i64`, `source_timestamp: i64` (ns, the publisher's
/// clock), `source_gid: [u8; 16]` in Zenoh's cross-language serialization (little-endian
/// integers; an array as a sequence, its LEB128 length 16 first): 33 bytes, the sequence
/// counting up by one from message to message and the gid the same for all.
fn assert_the_samples_are_rmw_zenohs(raw: &[(String, Vec<u8>, Option<Vec<u8>>)]) {
    assert!(raw.len() > 200, "{} raw samples", raw.len());
    let prefix = "0/teleop/master/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_";
    let mut last: Option<(i64, [u8; 16])> = None;
    for (key, payload, attachment) in raw {
        let hash = key
            .strip_prefix(prefix)
            .unwrap_or_else(|| panic!("key {key}"));
        assert!(
            hash.len() == 64 && hash.bytes().all(|b| b.is_ascii_hexdigit()),
            "{key}"
        );
        assert_eq!(payload[..4], [0, 1, 0, 0], "CDR_LE encapsulation");
        let a = attachment.as_ref().expect("an attachment");
        assert_eq!((a.len(), a[16]), (33, 16), "{a:?}");
        let sn = i64::from_le_bytes(a[0..8].try_into().unwrap());
        let t_ns = i64::from_le_bytes(a[8..16].try_into().unwrap());
        let gid: [u8; 16] = a[17..33].try_into().unwrap();
        assert!(t_ns > 1_700_000_000_000_000_000, "source_timestamp {t_ns}");
        if let Some((prev, g)) = last {
            assert_eq!((sn, gid), (prev + 1, g), "sequence or gid");
        }
        last = Some((sn, gid));
    }
}

/// The data key rmw_zenoh gives the topic of a liveliness token of `kind` (`MS`: a
/// subscription): `<domain>/<topic>/<type>/<type hash>` (its design document's key
/// expressions), from the token's fields `.../<kind>/<enclave>/<ns>/<node>/<topic>/<type>/<hash>/...`.
fn data_key_of_token(token: &str, kind: &str) -> Option<String> {
    let parts: Vec<&str> = token.split('/').collect();
    let at = parts.iter().position(|p| *p == kind)?;
    let (domain, topic, ty, hash) = (
        parts[1],
        parts.get(at + 4)?,
        parts.get(at + 5)?,
        parts.get(at + 6)?,
    );
    let topic = topic.replace('%', "/");
    Some(format!("{domain}/{}/{ty}/{hash}", topic.trim_matches('/')))
}

#[test]
fn a_device_on_ros2_topics_drives_the_master_and_the_session_replays_byte_for_byte() {
    use hiroz_msgs::builtin_interfaces::Time;
    use hiroz_msgs::geometry_msgs::{Point, Pose, Quaternion, Twist, Vector3};
    use hiroz_msgs::geometry_msgs::{Wrench, WrenchStamped};
    use hiroz_msgs::std_msgs::Header;
    let _rt = realtime_guard();
    let dir = scratch("ros2-device");
    let live =
        "operator={kind=\"live\", start_m=[0.55, 0.45], stiffness_n_m=200.0, damping_n_s_m=40.0}";
    let (child, port, ctx) = start_run(&dir, &["--set", live]);
    let node = ctx.create_node("haptic_device").build().unwrap();
    let target = node
        .create_pub::<PoseStamped>("/teleop/operator/target")
        .build()
        .unwrap();
    let cmd_vel = node.create_pub::<Twist>("/teleop/cmd_vel").build().unwrap();
    let push = node
        .create_pub::<WrenchStamped>("/teleop/operator/wrench")
        .build()
        .unwrap();
    let pose = |frame: &str, x: f64, y: f64| {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap();
        PoseStamped {
            header: Header {
                stamp: Time {
                    sec: now.as_secs() as i32,
                    nanosec: now.subsec_nanos(),
                },
                frame_id: frame.into(),
            },
            pose: Pose {
                position: Point { x, y, z: 0.0 },
                orientation: Quaternion {
                    w: 1.0,
                    ..Default::default()
                },
            },
        }
    };
    // The master's subscription in the graph; then its key, for bytes that are not CDR.
    let token = token_where(port, "a subscription token of the target", |t| {
        t.contains("/MS/") && t.contains("%teleop%operator%target")
    });
    let key = data_key_of_token(&token, "MS").unwrap();
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    assert!(
        key.starts_with("0/teleop/operator/target/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_"),
        "{key}"
    );
    // t = 0 comes about a second after the endpoint opens: the inputs fall inside the run.
    std::thread::sleep(Duration::from_millis(2000));
    target.publish(&pose("world", 0.65, 0.35)).unwrap();
    // Refused at the edge, each counted: another frame, a NaN, bytes that are not CDR, another
    // type hash.
    target.publish(&pose("master/base", 0.1, 0.1)).unwrap();
    target.publish(&pose("world", f64::NAN, 0.3)).unwrap();
    z.put(&key, vec![0u8, 1, 0, 0, 7]).wait().unwrap();
    // A pose of another type hash (a ROS 2 Humble's, which hashes no type): another key.
    let (typed, _) = key.rsplit_once('/').unwrap();
    z.put(format!("{typed}/TypeHashNotSupported"), vec![0u8, 1, 0, 0])
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let v3 = |x: f64, y: f64| Vector3 { x, y, z: 0.0 };
    let twist = Twist {
        linear: v3(0.0, 0.1),
        angular: v3(0.0, 0.0),
    };
    for _ in 0..30 {
        cmd_vel.publish(&twist).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(800));
    // A haptic device's force: 10 N along x for 0.3 s, then one in a frame that is not world.
    let wrench = |frame: &str, x: f64| WrenchStamped {
        header: Header {
            frame_id: frame.into(),
            ..Default::default()
        },
        wrench: Wrench {
            force: v3(x, 0.0),
            torque: v3(0.0, 0.0),
        },
    };
    for _ in 0..30 {
        push.publish(&wrench("world", 10.0)).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    push.publish(&wrench("tool0", 10.0)).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    target.publish(&pose("", 0.45, 0.55)).unwrap();
    tests::assert_success(&child.wait_with_output().unwrap());
    let master = json(&dir.join("master.json"));
    let hand = &master["hand"];
    for (why, n) in [("frame", 2.0), ("value", 1.0), ("cdr", 1.0), ("type", 1.0)] {
        assert_eq!(num(hand, &format!("refused.{why}")), n, "{why}: {hand}");
    }
    // While the push lasted (0.3 s of messages and hold_s = 0.3 s after the last), the hand
    // pushed the master with exactly the device's force: F_h = -(10, 0) N in master.csv
    // (to rounding: x + (B x' + f) / K - x, times K); master.csv logs every 10th tick.
    let (f1, f2) = (
        csv_column(&dir.join("master.csv"), "fh1_n"),
        csv_column(&dir.join("master.csv"), "fh2_n"),
    );
    let pushed = f1
        .iter()
        .zip(&f2)
        .filter(|(a, b)| (**a + 10.0).abs() < 1e-9 && b.abs() < 1e-9)
        .count();
    assert!(
        (45..=70).contains(&pushed),
        "{pushed} logged ticks with the device's force"
    );
    assert!(
        num(hand, "targets") > 100.0,
        "the twist moved the target at every tick: {hand}"
    );
    let targets = tests::csv_numbers(&dir.join("operator.csv")).1;
    let (first, last) = (&targets[0], &targets[targets.len() - 1]);
    assert_eq!((first[2], first[3]), (0.65, 0.35));
    assert_eq!((last[2], last[3]), (0.45, 0.55));
    // The folder's scenario is the session: offline, it replays the live run.
    let scenario = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    assert!(scenario.contains("kind = \"recorded\""), "{scenario}");
    let sim = dir.join("replay-sim");
    tests::sim_sampled(&dir.join("scenario.toml"), &sim);
    let summary = json(&dir.join("summary.json"));
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    println!(
        "device to tick: p50 {:.0} us, p99 {:.0} us; late samples {}",
        num(hand, "latency_us.p50"),
        num(hand, "latency_us.p99"),
        summary["offline_comparison"]["late_samples"]
    );
    if summary["offline_comparison"]["late_samples"].as_u64() == Some(0) {
        assert!(read(&dir) == read(&sim), "the live run is not its replay");
    } else {
        assert!(
            num(&summary, "offline_comparison.max_deviation_m")
                < common::metrics::REAL_TIME_TOLERANCE_M,
            "{summary}"
        );
    }
}

#[test]
fn several_pairs_each_have_their_own_namespace() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-pairs");
    let (child, _port, ctx) = start_run(&dir, &["--pairs", "2"]);
    let want: Vec<(String, String)> = ["pair_0", "pair_1"]
        .iter()
        .flat_map(|p| ["master", "slave"].map(|n| (n.to_string(), format!("/teleop/{p}"))))
        .collect();
    let started = Instant::now();
    let nodes = loop {
        let nodes = ctx.graph().get_node_names();
        if want.iter().all(|w| nodes.contains(w)) || started.elapsed() > Duration::from_secs(10) {
            break nodes;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    for w in &want {
        assert!(nodes.contains(w), "{w:?} not in the graph: {nodes:?}");
    }
    let out = child.wait_with_output().unwrap();
    tests::assert_success(&out);
    for k in 0..2 {
        for side in ["master", "slave"] {
            let report = json(&dir.join(format!("pair-{k}")).join(format!("{side}.json")));
            assert_eq!(
                num(&report, "ros2.published"),
                601.0,
                "pair {k} {side}: {report}"
            );
        }
    }
}
