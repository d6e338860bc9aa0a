//! `teleop bench link`: `teleop link` as a whole process under ROS 2 traffic from a generator
//! in this process: `topics` topics of 100-byte messages at 1 kHz each and one 30 Hz topic of
//! 1 MB images, through a constant 1.3 s link (about the Earth-Moon light time). Goal: the
//! link's delay error (republication minus due time) p99 <= 1 ms; its CPU and memory said.

use super::*;
use net::ros2::link::Attachment;

/// The link's one-way delay, s.
const DELAY_S: f64 = 1.3;
/// A small message's payload, bytes.
const SMALL_BYTES: usize = 100;
/// An image's payload, bytes.
const IMAGE_BYTES: usize = 1_000_000;
/// Images per second.
const IMAGE_HZ: f64 = 30.0;
const STRING: &str = "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
const IMAGE: &str = "sensor_msgs::msg::dds_::Image_/RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47";

pub(super) fn bench_link(topics: usize, seconds: f64, runs: usize) -> Result<String> {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## 10. `teleop link`: ROS 2 topics through the space link\n"
    );
    let _ = writeln!(md, "Goal: the link's delay error (republication minus due time) p99 <= 1 ms. `teleop link` as a whole process, {seconds} s of traffic through a constant {DELAY_S} s link: {topics} topics of {SMALL_BYTES}-byte messages at 1 kHz each and one topic of {} MB images at {IMAGE_HZ} Hz, published by a generator in the benchmark's process (with the Zenoh router the ROS 2 side would run) on the same 2 cores; {runs} runs, one row each.\n", IMAGE_BYTES / 1_000_000);
    let _ = writeln!(md, "| run | messages/s in | sent | received / delivered by the link | link error p50 / p99 / max (us) | arrival beyond {DELAY_S} s, p50 / p99 / max (ms) | link CPU (% of a core) | peak RSS (MB) | held at most (MB) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for run in 1..=runs {
        let _ = writeln!(md, "| {run} | {} |", one_run(topics, seconds)?);
    }
    let _ = writeln!(md, "\nLink error: the link's own measure, its republication instant minus the message's due time (its arrival at the link + {DELAY_S} s). Arrival beyond {DELAY_S} s: the generator's, a message's arrival on the far domain minus its publication minus {DELAY_S} s (two hops through the router included). Held: payload bytes waiting in the link, the images' 1.3 s x 30 Hz x 1 MB most of it. Command: `teleop bench link [--topics N] [--seconds S] [--runs N]`.");
    Ok(md)
}

/// One run: the table row's cells after the run number.
fn one_run(topics: usize, seconds: f64) -> Result<String> {
    let port = net::session::free_loopback_port(false)?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let router = {
        let z = ZenohArgs {
            listen: vec![endpoint.clone()],
            mode: Mode::Router,
            ..Default::default()
        };
        net::session::open(z.config(net::secure::Identity::Observer, &[], &[])?)?
    };
    let dir = std::env::temp_dir().join(format!("teleop-bench-link-{}", std::process::id()));
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["link", "--from-domain", "0", "--to-domain", "1"]);
    for i in 0..topics {
        cmd.args(["--topic", &format!("/bench/small_{i}")]);
    }
    cmd.args(["--topic", "/bench/image"])
        .args(["--netem", &format!("delay {}ms", DELAY_S * 1e3)])
        .args(["--connect", &endpoint, "--out"])
        .arg(&dir)
        .args(["--duration-s", &format!("{}", seconds + DELAY_S + 3.0)])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut link = cmd.spawn()?;
    let generated = generate(&router, topics, seconds);
    let status = link.wait()?;
    let summary: runfolder::link::LinkSummary =
        runfolder::files::read_json(&dir.join("summary.json"))
            .with_context(|| format!("teleop link wrote no summary ({status})"))?;
    let _ = std::fs::remove_dir_all(&dir);
    let (sent, mut excess_ms) = generated?;
    let f = &summary.forward;
    let delivered = f.fates.get("delivered").copied().unwrap_or(0);
    let e2e = spread(&mut excess_ms);
    Ok(format!(
        "{:.0} | {sent} | {} / {delivered} | {:.0} / {:.0} / {:.0} | {:.2} / {:.2} / {:.2} | {:.0} | {:.0} | {:.1}",
        topics as f64 * 1000.0 + IMAGE_HZ,
        f.received,
        f.error_us.p50,
        f.error_us.p99,
        f.error_us.max,
        e2e.p50,
        e2e.p99,
        e2e.max,
        summary.cpu_time_s / summary.duration_s * 100.0,
        summary.peak_rss_mb,
        f.held_peak_bytes as f64 / 1e6,
    ))
}

/// Publish the traffic for `seconds` once the link is in the graph; each far arrival's time
/// beyond the delay, ms.
fn generate(router: &zenoh::Session, topics: usize, seconds: f64) -> Result<(u64, Vec<f64>)> {
    let z = router;
    let err = |e: zenoh::Error| anyhow::anyhow!("{e}");
    // Wait for the link's node in the far domain: it subscribes before it declares it.
    let up = Instant::now();
    loop {
        let replies = z.liveliness().get("@ros2_lv/1/**").wait().map_err(err)?;
        if replies.iter().any(|r| {
            r.result()
                .is_ok_and(|s| s.key_expr().as_str().ends_with("teleop_link"))
        }) {
            // The router learns of the link's subscriptions on its own time: a moment more.
            std::thread::sleep(Duration::from_millis(500));
            break;
        }
        if up.elapsed() > Duration::from_secs(20) {
            anyhow::bail!("teleop link never came up");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let excess = Arc::new(Mutex::new(Vec::<f64>::with_capacity(
        (seconds as usize + 1) * (topics * 1000 + 31),
    )));
    let _far = {
        let excess = excess.clone();
        z.declare_subscriber("1/bench/**")
            .callback(move |s| {
                let now = net::clock::unix_now_ns();
                if let Some(a) = s.attachment().and_then(|a| Attachment::try_from(a).ok()) {
                    let late = now as f64 - a.source_timestamp as f64 - DELAY_S * 1e9;
                    excess.lock().expect("excess").push(late * 1e-6);
                }
            })
            .wait()
            .map_err(err)?
    };
    let publisher = |key: String| z.declare_publisher(key).wait().map_err(err);
    let small: Vec<_> = (0..topics)
        .map(|i| publisher(format!("0/bench/small_{i}/{STRING}")))
        .collect::<Result<_>>()?;
    let image = publisher(format!("0/bench/image/{IMAGE}"))?;
    let clock = SystemClock::new(SleepStrategy::SleepSpin);
    clock.prepare_thread();
    let start = clock.now_unix_ns();
    let ticks = (seconds * 1000.0).round() as u64;
    let every_image = (1000.0 / IMAGE_HZ) as u64;
    let payload = vec![0x5a_u8; SMALL_BYTES];
    let picture = vec![0xa5_u8; IMAGE_BYTES];
    let mut sent = 0;
    for i in 0..ticks {
        clock.sleep_until(start + i * 1_000_000);
        let att = || {
            zenoh::bytes::ZBytes::from(Attachment {
                sequence_number: i as i64,
                source_timestamp: clock.now_unix_ns() as i64,
                source_gid: [1; 16],
            })
        };
        for p in &small {
            p.put(payload.clone())
                .attachment(att())
                .wait()
                .map_err(err)?;
            sent += 1;
        }
        if i % every_image == 0 {
            image
                .put(picture.clone())
                .attachment(att())
                .wait()
                .map_err(err)?;
            sent += 1;
        }
    }
    // The last messages are due DELAY_S later; the link runs 3 s beyond the traffic.
    std::thread::sleep(Duration::from_secs_f64(DELAY_S + 2.5));
    let v = excess.lock().expect("excess").clone();
    Ok((sent, v))
}
