//! The run as the robotics tools see it: `run.mcap` in every run folder, decoded with the MCAP
//! crate's reader, and the Foxglove live view (`--live`), spoken to by a real WebSocket client.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::{
    assert_run_matches_offline, assert_success, csv_numbers, json, realtime_guard, scratch, teleop,
    teleop_bin,
};

/// The topics every run's log has.
const TOPICS: [&str; 8] = [
    "/master/state",
    "/slave/state",
    "/tracking",
    "/scene",
    "/channel/master_to_slave",
    "/channel/slave_to_master",
    "/log",
    "/link",
];

struct Msg {
    topic: String,
    log_ns: u64,
    publish_ns: u64,
    data: Vec<u8>,
}

struct McapFile {
    messages: Vec<Msg>,
    /// Topic -> (schema name, schema encoding, schema bytes, message encoding).
    channels: BTreeMap<String, (String, String, usize, String)>,
    metadata: BTreeMap<String, String>,
    attachments: BTreeMap<String, Vec<u8>>,
}

impl McapFile {
    fn read(path: &Path) -> McapFile {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut messages = Vec::new();
        for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
            let m = m.expect("every message decodes");
            messages.push(Msg {
                topic: m.channel.topic.clone(),
                log_ns: m.log_time,
                publish_ns: m.publish_time,
                data: m.data.into_owned(),
            });
        }
        let summary = mcap::Summary::read(&bytes)
            .expect("a summary section")
            .expect("the writer finished the file");
        let mut channels = BTreeMap::new();
        for c in summary.channels.values() {
            let schema = c.schema.as_ref().expect("every channel has a schema");
            channels.insert(
                c.topic.clone(),
                (
                    schema.name.clone(),
                    schema.encoding.clone(),
                    schema.data.len(),
                    c.message_encoding.clone(),
                ),
            );
        }
        let mut metadata = BTreeMap::new();
        for i in &summary.metadata_indexes {
            let md = mcap::read::metadata(&bytes, i).unwrap();
            assert_eq!(md.name, "run");
            metadata.extend(md.metadata);
        }
        let mut attachments = BTreeMap::new();
        for i in &summary.attachment_indexes {
            let a = mcap::read::attachment(&bytes, i).unwrap();
            attachments.insert(a.name.clone(), a.data.into_owned());
        }
        McapFile {
            messages,
            channels,
            metadata,
            attachments,
        }
    }

    fn count(&self, topic: &str) -> usize {
        self.messages.iter().filter(|m| m.topic == topic).count()
    }

    fn of(&self, topic: &str) -> Vec<&Msg> {
        self.messages.iter().filter(|m| m.topic == topic).collect()
    }
}

fn rows_of(path: &Path) -> usize {
    csv_numbers(path).1.len()
}

fn channel_rows(dir: &Path, direction: &str) -> usize {
    let text = std::fs::read_to_string(dir.join("channel.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| l.starts_with(&format!("{direction},")))
        .count()
}

/// What every run's log must hold, against the run folder's own files: a message per logged
/// row on each arm's topic, the tracking and the scene, one per sample on each channel topic;
/// schemas; non-decreasing log times on the per-row topics; metadata and the scenario.
fn check_log(dir: &Path, clock: &str) -> McapFile {
    let log = McapFile::read(&dir.join("run.mcap"));
    for t in TOPICS {
        let (name, encoding, len, msg_enc) = log
            .channels
            .get(t)
            .unwrap_or_else(|| panic!("no channel {t}"));
        assert!(*len > 0, "{t}: empty schema {name}");
        let expected = if msg_enc == "json" {
            "jsonschema"
        } else {
            "protobuf"
        };
        assert_eq!(encoding, expected, "{t}: schema {name}");
    }
    assert_eq!(log.channels["/scene"].0, "foxglove.SceneUpdate");
    assert_eq!(log.channels["/log"].0, "foxglove.Log");
    let rows = rows_of(&dir.join("trajectory.csv"));
    for t in ["/master/state", "/slave/state", "/tracking", "/scene"] {
        assert_eq!(log.count(t), rows, "{t}: one message per logged row");
        let times: Vec<u64> = log.of(t).iter().map(|m| m.log_ns).collect();
        assert!(
            times.windows(2).all(|w| w[0] <= w[1]),
            "{t}: log times go backwards"
        );
        assert_eq!(times[0], 0, "{t}: the first row is at t = 0");
    }
    if dir.join("channel.csv").exists() {
        for d in ["master_to_slave", "slave_to_master"] {
            assert_eq!(
                log.count(&format!("/channel/{d}")),
                channel_rows(dir, d),
                "{d}: one message per sample"
            );
        }
    }
    assert!(log.count("/log") >= 1, "no log line");
    let summary = json(&dir.join("summary.json"));
    assert_eq!(
        log.metadata["scenario"],
        summary["scenario"].as_str().unwrap()
    );
    assert_eq!(
        log.metadata["scenario_sha256"],
        summary["provenance"]["scenario_sha256"].as_str().unwrap()
    );
    assert_eq!(log.metadata["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(log.metadata["clock"], clock);
    assert_eq!(
        log.attachments["scenario.toml"],
        std::fs::read(dir.join("scenario.toml")).unwrap(),
        "the attachment is the resolved scenario"
    );
    // The values are the CSV's, exactly: both print the shortest text that reads back to the
    // same double (read here with Rust's exact parser: serde_json's default one may be a unit
    // in the last place off).
    let (head, csv) = csv_numbers(&dir.join("trajectory.csv"));
    let col = |n: &str| head.iter().position(|h| h == n).unwrap();
    for (topic, key, columns) in [
        ("/master/state", "x_m", ["xm1", "xm2"]),
        ("/master/state", "remote_x_m", ["xs_at_m1", "xs_at_m2"]),
        ("/slave/state", "x_m", ["xs1", "xs2"]),
        ("/slave/state", "remote_x_m", ["xm_at_s1", "xm_at_s2"]),
    ] {
        for (i, m) in log.of(topic).iter().enumerate().step_by(97) {
            let v = pair(&m.data, key);
            assert_eq!(
                v,
                [csv[i][col(columns[0])], csv[i][col(columns[1])]],
                "{topic} {key} row {i}"
            );
        }
    }
    log
}

/// The two numbers of `"key":[a,b]` in a JSON message, parsed exactly.
fn pair(json: &[u8], key: &str) -> [f64; 2] {
    let text = std::str::from_utf8(json).unwrap();
    let start = text.find(&format!("\"{key}\":[")).unwrap() + key.len() + 4;
    let end = start + text[start..].find(']').unwrap();
    let mut it = text[start..end]
        .split(',')
        .map(|s| s.parse::<f64>().unwrap());
    [it.next().unwrap(), it.next().unwrap()]
}

#[test]
fn every_offline_run_folder_has_its_mcap_log() {
    for (model, scenario) in [
        ("continuous", None),
        ("sampled", None),
        ("sampled", Some("scenarios/contact.toml")),
    ] {
        let dir = scratch(&format!("viewer-sim-{model}"));
        let mut args = vec!["sim", "--no-plots", "--delay-model", model];
        let path;
        if let Some(s) = scenario {
            path = tests::workspace().join(s);
            args.extend(["--scenario", path.to_str().unwrap()]);
        }
        args.extend([
            "--set",
            "run.duration_s=4.0",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_success(&teleop(&args));
        let log = check_log(&dir, "offline");
        // Offline, the publish time is the log time.
        assert!(log.messages.iter().all(|m| m.publish_ns == m.log_ns));
        assert_eq!(log.metadata["delay_model"], model);
        if model == "continuous" {
            assert_eq!(log.count("/channel/master_to_slave"), 0);
        }
    }
}

#[test]
fn a_truncated_log_reads_up_to_its_last_complete_chunk() {
    let dir = scratch("viewer-truncated");
    assert_success(&teleop(&[
        "sim",
        "--no-plots",
        "--delay-model",
        "sampled",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let whole = std::fs::read(dir.join("run.mcap")).unwrap();
    let full = McapFile::read(&dir.join("run.mcap")).messages;
    // A killed run leaves no summary and no footer, and its last chunk half written.
    let cut = &whole[..whole.len() * 3 / 5];
    let mut read = 0;
    let mut ended_in_error = false;
    for m in mcap::MessageStream::new(cut).expect("the header is intact") {
        match m {
            Ok(m) => {
                let f = &full[read];
                assert_eq!(
                    (m.channel.topic.as_str(), m.log_time),
                    (f.topic.as_str(), f.log_ns)
                );
                assert_eq!(*m.data, *f.data);
                read += 1;
            }
            Err(_) => {
                ended_in_error = true;
                break;
            }
        }
    }
    assert!(
        ended_in_error,
        "a truncated file must end in an error, not silently"
    );
    println!(
        "{read} of {} messages read from the first 60 % of the file",
        full.len()
    );
    // Chunks are 256 KiB uncompressed: everything but the cut chunk's messages is there.
    assert!(
        read > full.len() / 3,
        "only {read} of {} messages",
        full.len()
    );
    assert!(read < full.len());
    assert!(mcap::Summary::read(cut).map_or(true, |s| s.is_none()));
}

#[test]
fn a_lockstep_run_records_both_arms_and_every_sample() {
    let dir = scratch("viewer-lockstep");
    assert_success(&teleop(&[
        "run",
        "--no-plots",
        "--clock",
        "lockstep",
        "--set",
        "run.duration_s=6.0",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let log = check_log(&dir, "lockstep");
    for side in ["master", "slave"] {
        assert_eq!(
            log.count(&format!("/{side}/state")),
            rows_of(&dir.join(format!("{side}.csv")))
        );
    }
    // Both arms' start lines and the emulator's.
    let names: Vec<String> = log
        .of("/log")
        .iter()
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .collect();
    for who in ["master", "slave", "channel-emulator"] {
        assert!(
            names.iter().any(|n| n.contains(who)),
            "no log line from {who}"
        );
    }
    // The offline run of the same scenario writes the same messages on the per-row topics.
    let off = scratch("viewer-lockstep-offline");
    assert_success(&teleop(&[
        "sim",
        "--no-plots",
        "--delay-model",
        "sampled",
        "--scenario",
        dir.join("scenario.toml").to_str().unwrap(),
        "--out",
        off.to_str().unwrap(),
    ]));
    let offline = McapFile::read(&off.join("run.mcap"));
    for t in [
        "/master/state",
        "/slave/state",
        "/tracking",
        "/scene",
        "/link",
    ] {
        let mut a: Vec<&[u8]> = log.of(t).iter().map(|m| m.data.as_slice()).collect();
        let mut b: Vec<&[u8]> = offline.of(t).iter().map(|m| m.data.as_slice()).collect();
        if t == "/link" {
            // Both arms' events on one topic: the emulator receives the two arms' rows in
            // whatever order they come.
            a.sort();
            b.sort();
        }
        assert!(
            a == b,
            "{t}: the lockstep run's messages differ from the offline run's"
        );
    }
    let r = json(&dir.join("channel.json"));
    assert_eq!(r["recording"]["dropped"], 0);
}

/// A Foxglove WebSocket client (protocol `foxglove.sdk.v1`).
struct Client {
    ws: tungstenite::WebSocket<TcpStream>,
}

impl Client {
    /// Connect to `addr`, retrying until `within` has passed.
    fn connect(addr: &str, within: Duration) -> Client {
        let deadline = Instant::now() + within;
        loop {
            match TcpStream::connect(addr) {
                Ok(stream) => {
                    let req = tungstenite::ClientRequestBuilder::new(
                        format!("ws://{addr}/").parse().unwrap(),
                    )
                    .with_sub_protocol("foxglove.sdk.v1");
                    let (ws, resp) = tungstenite::client(req, stream).expect("the handshake");
                    assert_eq!(resp.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
                    ws.get_ref()
                        .set_read_timeout(Some(Duration::from_millis(500)))
                        .unwrap();
                    return Client { ws };
                }
                Err(_) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(100))
                }
                Err(e) => panic!("connecting to {addr}: {e}"),
            }
        }
    }

    fn read(&mut self) -> Option<tungstenite::Message> {
        match self.ws.read() {
            Ok(m) => Some(m),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                None
            }
            Err(e) => panic!("reading: {e}"),
        }
    }

    /// The server info, then the advertised channels (topic -> id), until all of `TOPICS`.
    fn handshake(&mut self) -> (serde_json::Value, BTreeMap<String, u64>) {
        let mut info = None;
        let mut channels = BTreeMap::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        while (info.is_none() || channels.len() < TOPICS.len()) && Instant::now() < deadline {
            if let Some(tungstenite::Message::Text(t)) = self.read() {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => info = Some(v),
                    Some("advertise") => {
                        for c in v["channels"].as_array().unwrap() {
                            assert!(!c["schema"].as_str().unwrap().is_empty(), "{c}");
                            channels.insert(
                                c["topic"].as_str().unwrap().to_string(),
                                c["id"].as_u64().unwrap(),
                            );
                        }
                    }
                    _ => {}
                }
            }
        }
        (info.expect("a serverInfo message"), channels)
    }

    fn subscribe(&mut self, subs: &[(u32, u64)]) {
        let subs: Vec<_> = subs
            .iter()
            .map(|(id, ch)| serde_json::json!({"id": id, "channelId": ch}))
            .collect();
        self.ws
            .send(tungstenite::Message::text(
                serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
            ))
            .unwrap();
    }
}

#[test]
fn the_live_view_serves_a_real_time_run_and_a_stalled_client_costs_it_nothing() {
    let _rt = realtime_guard();
    let dir = scratch("viewer-live");
    let port = net::session::free_loopback_port(false).unwrap();
    let addr = format!("127.0.0.1:{port}");
    let mut run = Command::new(teleop_bin())
        .args([
            "run",
            "--no-plots",
            "--live",
            &addr,
            "--set",
            "run.duration_s=8.0",
            "--out",
        ])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut client = Client::connect(&addr, Duration::from_secs(30));
    let (info, channels) = client.handshake();
    assert!(
        info["name"].as_str().unwrap().starts_with("teleop"),
        "{info}"
    );
    for t in TOPICS {
        assert!(channels.contains_key(t), "{t} not advertised: {channels:?}");
    }
    // A second client subscribes to everything and never reads again: its queue fills and
    // the server drops for it.
    let mut stalled = Client::connect(&addr, Duration::from_secs(5));
    let (_, ch2) = stalled.handshake();
    let all: Vec<(u32, u64)> = ch2
        .values()
        .enumerate()
        .map(|(i, c)| (i as u32 + 1, *c))
        .collect();
    stalled.subscribe(&all);

    client.subscribe(&[(7, channels["/master/state"])]);
    // Count /master/state for 3 s of wall time once the first arrives: the arms log every
    // 10 ms, so 100 messages a second.
    let mut first: Option<Instant> = None;
    let mut count = 0u32;
    let mut last_log_ns = 0u64;
    loop {
        if let Some(tungstenite::Message::Binary(b)) = client.read() {
            assert_eq!(b[0], 1, "message data opcode");
            assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
            let log_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
            assert!(log_ns >= last_log_ns, "log times go backwards");
            last_log_ns = log_ns;
            let v: serde_json::Value = serde_json::from_slice(&b[13..]).unwrap();
            assert!(v["x_m"][0].is_f64(), "{v}");
            first.get_or_insert_with(Instant::now);
            count += 1;
        }
        if first.is_some_and(|f| f.elapsed() >= Duration::from_secs(3)) {
            break;
        }
        assert!(
            run.try_wait().unwrap().is_none(),
            "the run ended before 3 s of messages"
        );
    }
    println!("/master/state: {count} messages in 3 s");
    // 300 expected; the margin is the VM's stalls at both ends of the window (up to 80 ms seen).
    assert!(
        (270..=330).contains(&count),
        "{count} messages in 3 s, expected about 300"
    );
    drop(client);
    let out = run.wait_with_output().unwrap();
    assert_success(&out);
    drop(stalled);
    // The stalled client did stall: the SDK reports its queue full (and drops for it).
    let emulator_log = std::fs::read_to_string(dir.join("channel-emulator.log")).unwrap();
    assert!(
        emulator_log.contains("full"),
        "the second client never filled its queue:\n{emulator_log}"
    );
    let s = json(&dir.join("summary.json"));
    // The stalled client cost the run nothing: it still equals its offline twin.
    assert_run_matches_offline(&s);
    let log = check_log(&dir, "real");
    // Real time: publish times are wall time (2026 or later), log times simulation time.
    assert!(log
        .messages
        .iter()
        .all(|m| m.publish_ns > 1_700_000_000_000_000_000));
    assert!(log.messages.iter().all(|m| m.log_ns < 10_000_000_000));
}

#[test]
fn a_live_address_that_cannot_be_served_is_bad_input() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = taken.local_addr().unwrap().to_string();
    for addr in ["not-an-address", "127.0.0.1:99999", busy.as_str()] {
        let dir = scratch("viewer-bad-live");
        let out = teleop(&[
            "run",
            "--no-plots",
            "--live",
            addr,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "--live {addr}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&format!("--live {addr}")), "{err}");
        assert!(!dir.join("summary.json").exists());
        let out = teleop(&[
            "channel-emulator",
            "--live",
            addr,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "channel-emulator --live {addr}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("--live {addr}")));
    }
}

/// `docs/foxglove-layout.json` only names topics and fields the logs have: every plotted path
/// resolves to a number in a recorded message, and the 3D and log panels read our topics.
#[test]
fn the_foxglove_layout_names_only_what_the_logs_hold() {
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tests::workspace().join("docs/foxglove-layout.json")).unwrap(),
    )
    .expect("the layout is JSON");
    let dir = scratch("viewer-layout");
    assert_success(&teleop(&[
        "sim",
        "--no-plots",
        "--delay-model",
        "sampled",
        "--set",
        "run.duration_s=2.0",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let log = McapFile::read(&dir.join("run.mcap"));
    let configs = layout["configById"].as_object().unwrap();
    let mut plotted = 0;
    for (id, cfg) in configs {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            // `/topic.field` or `/topic.field[i]`.
            let value = p["value"].as_str().unwrap();
            let (topic, rest) = value.split_once('.').unwrap();
            assert!(TOPICS.contains(&topic), "{id}: {topic} is not a topic");
            let (field, index) = match rest.split_once('[') {
                Some((f, i)) => (f, Some(i.trim_end_matches(']').parse::<usize>().unwrap())),
                None => (rest, None),
            };
            let m = log
                .of(topic)
                .into_iter()
                .find(|m| {
                    let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                    !v[field].is_null()
                })
                .unwrap_or_else(|| panic!("{id}: no message on {topic} has {field}"));
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let x = match index {
                Some(i) => &v[field][i],
                None => &v[field],
            };
            assert!(x.is_number(), "{id}: {value} is {x} in {v}");
            plotted += 1;
        }
    }
    assert!(plotted >= 8, "only {plotted} plotted paths");
    assert_eq!(configs["3D!arms"]["followTf"], "world");
    assert_eq!(configs["3D!arms"]["topics"]["/scene"]["visible"], true);
    assert_eq!(configs["Log!log"]["topicToRender"], "/log");
    // Every panel of the layout tree is configured.
    fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Object(o) => {
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            _ => panic!("bad layout node {v}"),
        }
    }
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    assert_eq!(ids.len(), configs.len());
    for id in ids {
        assert!(configs.contains_key(&id), "{id} has no configuration");
    }
}
