//! The paper scenario through the three real processes over Zenoh, judged against the offline
//! sampled-delay run: same trajectory within 5 mm at every logged step, RMS within 5 %, delays
//! that follow Tm(t) and Ts(t), no loss without loss configured, every tick run. And a lossy
//! channel that drops about what it should and stays stable.
//!
//! Each test uses its own session name and port (`teleop run` picks them), so they may run in
//! parallel.

use tests::{assert_paper_run_criteria, assert_success, csv_numbers, json, num, scratch, teleop};

#[test]
fn paper_scenario_over_zenoh_matches_the_offline_sampled_run() {
    let _rt = tests::realtime_guard();
    let dir = scratch("distributed-paper");
    let out = teleop(&["run", "--out", dir.to_str().unwrap()]);
    assert_success(&out);
    let s = json(&dir.join("summary.json"));
    println!("{}", String::from_utf8_lossy(&out.stdout));
    assert_paper_run_criteria(&s);

    // The delays the emulator applied, from its own log: published - (epoch + t_send) follows
    // the nominal T(t_send) (median within 1 ms, all but 1 % within 20 ms).
    let epoch = num(&json(&dir.join("channel.json")), "epoch_unix_ns");
    let (header, rows) = csv_numbers(&dir.join("channel.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let (t_send, nominal, published) = (
        col("t_send_s"),
        col("nominal_delay_s"),
        col("published_unix_ns"),
    );
    let mut errors: Vec<f64> = rows
        .iter()
        .filter(|r| r[published] > 0.0)
        .map(|r| ((r[published] - epoch) * 1e-9 - r[t_send] - r[nominal]).abs())
        .collect();
    assert!(errors.len() > 30_000, "{} samples relayed", errors.len());
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let p99 = errors[errors.len() * 99 / 100];
    assert!(
        median < 1e-3 && p99 < 20e-3,
        "applied delay error: median {median} s, p99 {p99} s"
    );

    // The merged trajectory has the offline contract.
    let (header, traj) = csv_numbers(&dir.join("trajectory.csv"));
    assert_eq!(header[0], "t_s");
    assert_eq!(traj.len(), 2001);
}

#[test]
fn a_lossy_channel_drops_about_what_it_should_and_stays_stable() {
    let _rt = tests::realtime_guard();
    let dir = scratch("distributed-loss");
    let out = teleop(&[
        "run",
        "--set",
        "channel.loss_probability=0.1",
        "--set",
        "run.duration_s=8.0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    let s = json(&dir.join("summary.json"));
    for d in ["master_to_slave", "slave_to_master"] {
        let samples = num(&s, &format!("channel.{d}.samples"));
        let dropped = num(&s, &format!("channel.{d}.dropped"));
        let rate = dropped / samples;
        // 8000 samples: the binomial standard deviation of the rate is 0.34 %.
        assert!(
            (rate - 0.1).abs() < 0.015,
            "{d}: dropped {dropped} of {samples} ({rate})"
        );
    }
    // Losing one sample in ten at 1 kHz only makes the hold a millisecond older now and then:
    // the run stays close to the lossless offline run and finite.
    assert!(num(&s, "tracking.max_m") < 1.0);
    let dev = num(&s, "offline_comparison.max_deviation_m");
    assert!(
        dev < 0.005,
        "deviation from the lossless offline run {dev} m"
    );
}
