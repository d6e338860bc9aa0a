//! `teleop link`: ROS 2 topics of one domain republished on another through the channel model.
//! The publishers and subscribers are the test's own (hiroz nodes and raw rmw_zenoh keys), on a
//! Zenoh router of the test's (as `rmw_zenohd`). Every message's fate and due time equal the
//! model's for the seed and the recorded arrival instants, the far side receives exactly the
//! delivered ones, byte for byte, at their due times, and its graph shows the topics with their
//! types.

use common::channel::ChannelModel;
use hiroz::attachment::Attachment;
use hiroz::context::ZContextBuilder;
use hiroz::Builder;
use hiroz_msgs::std_msgs::String as RosString;
use runfolder::link::{LinkDirection, LinkFate, LinkRecord, LinkSummary};
use std::collections::{BTreeMap, HashMap};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tests::{realtime_guard, scratch, teleop, teleop_bin};
use zenoh::Wait;

const IMAGE: &str =
    "sensor_msgs::msg::dds_::Image_/RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47";
/// A type no ROS 2 package defines: the link carries it as it carries any other.
const MYSTERY: &str =
    "my_pkg::msg::dds_::Thing_/RIHS01_0000000000000000000000000000000000000000000000000000000000000001";

/// What a raw subscriber received: per `(topic, source seq)`, each copy's payload and wall
/// instant, ns.
type Arrivals = Arc<Mutex<HashMap<(String, i64), Vec<(Vec<u8>, u64)>>>>;

/// A Zenoh router on a free port (as `rmw_zenohd`), its endpoint, and the test's own session
/// on it.
fn router_and_client() -> (String, zenoh::Session, zenoh::Session) {
    let port = net::session::free_loopback_port(false).unwrap();
    let router = router(port);
    let z = zenoh::open(tests::peer_config(port)).wait().unwrap();
    (format!("tcp/127.0.0.1:{port}"), router, z)
}

fn router(port: u16) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""router""#).unwrap();
    c.insert_json5("listen/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh::open(c).wait().unwrap()
}

/// Record every sample on `key` (a data key with wild type and hash) as `topic`.
fn record(
    z: &zenoh::Session,
    key: &str,
    topic: &str,
    into: &Arrivals,
) -> zenoh::pubsub::Subscriber<()> {
    let (into, topic) = (into.clone(), topic.to_string());
    z.declare_subscriber(key)
        .callback(move |s| {
            let now = net::clock::unix_now_ns();
            let seq = s
                .attachment()
                .and_then(|a| Attachment::try_from(a).ok())
                .map_or(-1, |a| a.sequence_number);
            into.lock()
                .unwrap()
                .entry((topic.clone(), seq))
                .or_default()
                .push((s.payload().to_bytes().to_vec(), now));
        })
        .wait()
        .unwrap()
}

fn ros_type(dds: &str) -> String {
    match dds.split("::").collect::<Vec<_>>()[..] {
        [package, kind, "dds_", name] => {
            format!("{package}/{kind}/{}", name.trim_end_matches('_'))
        }
        _ => dds.to_string(),
    }
}

#[test]
fn ros2_messages_cross_the_link_at_the_models_due_times_byte_for_byte() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-link");
    let (endpoint, _router, z) = router_and_client();
    let (sent, far): (Arrivals, Arrivals) = Default::default();
    // What the sources published (seen on their own domain) and what arrived across.
    let mut subs = Vec::new();
    for (near, far_d, topic) in [
        (3, 4, "chatter"),
        (3, 4, "camera/image_raw"),
        (3, 4, "mystery"),
        (4, 3, "odom"),
    ] {
        let t = format!("/{topic}");
        subs.push(record(&z, &format!("{near}/{topic}/*/*"), &t, &sent));
        subs.push(record(&z, &format!("{far_d}/{topic}/*/*"), &t, &far));
    }
    // 200 ms one way with 40 ms of normal jitter (reordering allowed), 10 % loss, 5 % duplicates.
    let mut link = Command::new(teleop_bin())
        .args(["link", "--from-domain", "3", "--to-domain", "4"])
        .args(["--topic", "/chatter", "--topic", "camera/image_raw"])
        .args(["--topic", "/mystery", "--reverse-topic", "/odom"])
        .args([
            "--netem",
            "delay 200ms 40ms distribution normal loss 10% duplicate 5%",
        ])
        .args(["--seed", "7", "--duration-s", "4", "--connect", &endpoint])
        .args(["--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let ctx3 = ZContextBuilder::default()
        .with_domain_id(3)
        .with_router_endpoint(endpoint.clone())
        .unwrap()
        .build()
        .unwrap();
    let ctx4 = ZContextBuilder::default()
        .with_domain_id(4)
        .with_router_endpoint(endpoint.clone())
        .unwrap()
        .build()
        .unwrap();
    let talker = ctx3.create_node("talker").build().unwrap();
    let chatter = talker.create_pub::<RosString>("/chatter").build().unwrap();
    let odometer = ctx4.create_node("odometer").build().unwrap();
    // A typed ROS 2 subscriber on the far side, as `ros2 topic echo /chatter` would be.
    let echoed: Arc<Mutex<Vec<String>>> = Default::default();
    let e = echoed.clone();
    let _echo = odometer
        .create_sub::<RosString>("/chatter")
        .build_with_callback(move |m: RosString| e.lock().unwrap().push(m.data))
        .unwrap();
    let odom = odometer.create_pub::<RosString>("/odom").build().unwrap();
    // The image and the unknown type, raw: 1 MB of bytes that are nobody's CDR.
    let raw = |key: String| z.declare_publisher(key).wait().unwrap();
    let image = raw(format!("3/camera/image_raw/{IMAGE}"));
    let mystery = raw(format!("3/mystery/{MYSTERY}"));
    // The router learns of this test's own recording subscriptions on its own time: without a
    // moment's wait the first messages could reach the link but not the recorder.
    std::thread::sleep(Duration::from_millis(500));
    let started = Instant::now();
    let mut k: i64 = 0;
    while started.elapsed() < Duration::from_secs(3) {
        chatter
            .publish(&RosString {
                data: format!("hello {k}"),
            })
            .unwrap();
        odom.publish(&RosString {
            data: format!("odom {k}"),
        })
        .unwrap();
        let att = |seq| {
            zenoh::bytes::ZBytes::from(Attachment {
                sequence_number: seq,
                source_timestamp: net::clock::unix_now_ns() as i64,
                source_gid: [7; 16],
            })
        };
        if k % 10 == 0 {
            let pixels: Vec<u8> = (0..1_000_000u32)
                .map(|i| (i as i64 * 31 + k) as u8)
                .collect();
            image.put(pixels).attachment(att(k / 10)).wait().unwrap();
        }
        mystery
            .put(format!("thing {k}").into_bytes())
            .attachment(att(k))
            .wait()
            .unwrap();
        k += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    // The far side's graph, while the link still runs.
    let graph = ctx4.graph().get_topic_names_and_types();
    let status = link.wait().unwrap();
    let stderr = std::io::read_to_string(link.stderr.take().unwrap()).unwrap();
    assert!(status.success(), "teleop link failed: {stderr}");
    std::thread::sleep(Duration::from_millis(200));
    drop(subs);

    for (topic, ty) in [
        ("/chatter", "std_msgs/msg/String"),
        ("/camera/image_raw", "sensor_msgs/msg/Image"),
        ("/mystery", "my_pkg/msg/Thing"),
    ] {
        assert!(
            graph.iter().any(|(t, y)| t == topic && ros_type(y) == ty),
            "{topic} [{ty}] not in domain 4's graph: {graph:?}"
        );
    }

    let summary: LinkSummary =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(summary.completed, "{}", summary.reason);
    for d in [&summary.forward, &summary.reverse] {
        assert_eq!((d.unroutable, d.publish_errors), (0, 0), "{d:?}");
    }
    let rows: Vec<LinkRecord> = runfolder::files::read_csv(&dir.join("channel.csv")).unwrap();
    let sc = runfolder::scenario::ScenarioArgs {
        scenario: Some(dir.join("scenario.toml")),
        set: vec![],
    }
    .load()
    .unwrap()
    .scenario;
    let sent = sent.lock().unwrap();
    let far = far.lock().unwrap();
    let mut errors_ms = Vec::new();
    for which in LinkDirection::ALL {
        let mut mine: Vec<&LinkRecord> = rows.iter().filter(|r| r.direction == which).collect();
        mine.sort_by_key(|r| r.seq);
        assert!(mine.len() > 250, "{which:?}: only {} messages", mine.len());
        // The model, recomputed from the seed and the arrival instants: equal bit for bit.
        let mut model = ChannelModel::new(&sc, which.sender());
        let mut fates: BTreeMap<String, u64> = BTreeMap::new();
        for (i, r) in mine.iter().enumerate() {
            assert_eq!(r.seq, i as u64, "{which:?}: sequence numbers with a gap");
            let d = model.decide(r.seq, r.t_send_s);
            assert_eq!(
                (
                    d.due_s.map(f64::to_bits),
                    d.duplicate_due_s.map(f64::to_bits)
                ),
                (
                    r.due_s.map(f64::to_bits),
                    r.duplicate_due_s.map(f64::to_bits)
                ),
                "{which:?} seq {}: due times differ from the model's",
                r.seq
            );
            assert_eq!(d.nominal_delay_s.to_bits(), r.nominal_delay_s.to_bits());
            if let Some(f) = d.lost {
                assert_eq!(r.fate, LinkFate::from(f), "seq {}", r.seq);
            }
            *fates.entry(format!("{:?}", r.fate)).or_default() += 1;
            let key = (
                r.topic.clone(),
                r.source_seq.expect("every source attaches one"),
            );
            let original = &sent.get(&key).expect("a row of a message never sent")[0].0;
            assert_eq!(original.len() as u64, r.bytes);
            let arrived = far.get(&key);
            match r.fate {
                LinkFate::Delivered => {
                    let copies =
                        arrived.unwrap_or_else(|| panic!("{key:?} delivered, never arrived"));
                    for (payload, _) in copies {
                        assert!(
                            payload == original,
                            "{key:?}: the payload changed on the way"
                        );
                    }
                    let first = copies.iter().map(|c| c.1).min().unwrap();
                    let due = summary.epoch_unix_ns as f64
                        + r.due_s.unwrap().min(r.duplicate_due_s.unwrap_or(f64::MAX)) * 1e9;
                    errors_ms.push((first as f64 - due) * 1e-6);
                    let expected = 1 + r.duplicate_due_s.is_some() as usize - r.corrupted as usize;
                    assert_eq!(copies.len(), expected, "{key:?}: copies");
                }
                _ => assert!(
                    arrived.is_none(),
                    "{key:?} arrived though its fate is {:?}",
                    r.fate
                ),
            }
        }
        // 10 % loss of a few hundred messages: some lost, most not.
        let lost = fates.get("LostRandom").copied().unwrap_or(0) as f64 / mine.len() as f64;
        assert!(
            (0.04..0.2).contains(&lost),
            "{which:?}: lost {lost}: {fates:?}"
        );
        println!("{which:?}: {} messages, fates {fates:?}", mine.len());
    }
    // Every far arrival is a row's (nothing crosses that the model did not let through).
    for key in far.keys() {
        assert!(
            rows.iter()
                .any(|r| (r.topic.clone(), r.source_seq.unwrap()) == *key),
            "{key:?} arrived with no row"
        );
    }
    // Arrival minus due time, measured by the receiver on the same host: the delay is 200 ms,
    // so a one-tick slip or a wrong delay is tens of ms; a loaded 2-core VM stalls now and then
    // for tens of ms, so the median is held to 5 ms and the worst to 60 ms.
    errors_ms.sort_by(f64::total_cmp);
    let median = errors_ms[errors_ms.len() / 2];
    let min = errors_ms[0];
    let max = errors_ms[errors_ms.len() - 1];
    println!("arrival - due: min {min:.3} ms, median {median:.3} ms, max {max:.3} ms");
    assert!(min > -0.5, "a message arrived {min} ms before its due time");
    assert!(
        median < 5.0 && max < 60.0,
        "median {median} ms, max {max} ms"
    );
    let images = summary
        .forward
        .topics
        .iter()
        .find(|t| t.topic == "/camera/image_raw")
        .unwrap();
    assert!(images.bytes >= 20 * 1_000_000, "{images:?}");
}

#[test]
fn a_link_that_cannot_be_run_is_refused_up_front_naming_why() {
    for (args, why) in [
        (
            &["--topic", "/a", "--preset", "iss-tdrss", "--to-domain", "0"][..],
            "both 0",
        ),
        (
            &[
                "--topic",
                "/a b",
                "--preset",
                "iss-tdrss",
                "--to-domain",
                "1",
            ],
            "--topic \"/a b\"",
        ),
        (
            &[
                "--topic",
                "/a",
                "--reverse-topic",
                "a",
                "--preset",
                "iss-tdrss",
                "--to-domain",
                "1",
            ],
            "both a --topic and a --reverse-topic",
        ),
        (&["--preset", "iss-tdrss", "--to-domain", "1"], "no topic"),
        (&["--topic", "/a", "--to-domain", "1"], "which link"),
        (
            &[
                "--topic",
                "/a",
                "--preset",
                "mars-direct",
                "--to-domain",
                "1",
            ],
            "no such link preset",
        ),
        (
            &[
                "--topic",
                "/a",
                "--netem",
                "delay 1s gaussian",
                "--to-domain",
                "1",
            ],
            "--netem",
        ),
        (
            &[
                "--topic",
                "/a",
                "--netem",
                "delay 1s rate 1mbit",
                "--to-domain",
                "1",
            ],
            "rate_bits_s",
        ),
        (
            &[
                "--topic",
                "/a",
                "--preset",
                "iss-tdrss",
                "--to-domain",
                "233",
            ],
            "--to-domain 233",
        ),
        (
            &[
                "--topic",
                "/a",
                "--preset",
                "iss-tdrss",
                "--to-domain",
                "1",
                "--max-held-mb",
                "100000000",
            ],
            "--max-held-mb",
        ),
    ] {
        let mut all = vec!["link", "--from-domain", "0"];
        all.extend_from_slice(args);
        let out = teleop(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(why), "{all:?}: {err}");
    }
}

#[test]
fn a_direction_never_holds_more_than_its_bound_and_says_what_it_refused() {
    let _rt = realtime_guard();
    let dir = scratch("ros2-link-bound");
    let (endpoint, _router, z) = router_and_client();
    let far: Arrivals = Default::default();
    let _sub = record(&z, "6/camera/image_raw/*/*", "/camera/image_raw", &far);
    // 1 MB images at 20 Hz through 0.5 s: about 10 MB would be held; the bound is 3 MiB.
    let link = Command::new(teleop_bin())
        .args(["link", "--from-domain", "5", "--to-domain", "6"])
        .args(["--topic", "/camera/image_raw", "--netem", "delay 500ms"])
        .args([
            "--max-held-mb",
            "3",
            "--duration-s",
            "3",
            "--connect",
            &endpoint,
        ])
        .args(["--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let image = z
        .declare_publisher(format!("5/camera/image_raw/{IMAGE}"))
        .wait()
        .unwrap();
    for k in 0..30i64 {
        let att = zenoh::bytes::ZBytes::from(Attachment {
            sequence_number: k,
            source_timestamp: 0,
            source_gid: [9; 16],
        });
        image
            .put(vec![k as u8; 1_000_000])
            .attachment(att)
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = link.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: LinkSummary =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let f = &summary.forward;
    assert_eq!(summary.max_held_bytes, 3 << 20);
    assert!(
        f.held_peak_bytes <= 3 << 20,
        "held {} bytes",
        f.held_peak_bytes
    );
    assert!(
        f.held_peak_bytes >= 3_000_000,
        "held only {} bytes",
        f.held_peak_bytes
    );
    let refused = f.fates["over-budget"];
    let delivered = f.fates["delivered"];
    // Three held at a time, each for 0.5 s: about 6 a second pass, the rest are refused.
    assert!(refused >= 10 && delivered >= 6, "{:?}", f.fates);
    assert_eq!(refused + delivered + f.fates["in-flight"], f.received);
    assert_eq!(far.lock().unwrap().len() as u64, delivered);
}

#[test]
fn a_transient_local_topic_reaches_a_late_subscriber_on_the_far_side() {
    use hiroz::qos::{QosDurability, QosHistory, QosProfile, QosReliability};
    let _rt = realtime_guard();
    let dir = scratch("ros2-link-latched");
    let (endpoint, _router, _z) = router_and_client();
    let latched = QosProfile {
        reliability: QosReliability::Reliable,
        durability: QosDurability::TransientLocal,
        history: QosHistory::KeepLast(std::num::NonZeroUsize::MIN),
        ..QosProfile::default()
    };
    let context = |domain: usize| {
        ZContextBuilder::default()
            .with_domain_id(domain)
            .with_router_endpoint(endpoint.clone())
            .unwrap()
            .build()
            .unwrap()
    };
    // The description is published once, before the link exists, as robot_state_publisher does.
    let ctx7 = context(7);
    let publisher_node = ctx7.create_node("robot_state_publisher").build().unwrap();
    let description = publisher_node
        .create_pub::<RosString>("/robot_description")
        .with_qos(latched)
        .build()
        .unwrap();
    description
        .publish(&RosString {
            data: "<robot name=\"far\"/>".into(),
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let link = Command::new(teleop_bin())
        .args(["link", "--from-domain", "7", "--to-domain", "8"])
        .args(["--topic", "/robot_description", "--netem", "delay 300ms"])
        .args(["--duration-s", "3", "--connect", &endpoint])
        .args(["--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A late subscriber on the far side (RViz2's RobotModel), long after the link republished.
    std::thread::sleep(Duration::from_millis(2000));
    let ctx8 = context(8);
    let viewer = ctx8.create_node("rviz").build().unwrap();
    let got: Arc<Mutex<Vec<String>>> = Default::default();
    let g = got.clone();
    let _sub = viewer
        .create_sub::<RosString>("/robot_description")
        .with_qos(latched)
        .build_with_callback(move |m: RosString| g.lock().unwrap().push(m.data))
        .unwrap();
    let out = link.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        *got.lock().unwrap(),
        ["<robot name=\"far\"/>"],
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: LinkSummary =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary.forward.fates["delivered"], 1,
        "{:?}",
        summary.forward
    );
    drop(description);
}
