//! `teleop chaos`: a seeded fault campaign of the real programs. In lockstep the same seed
//! gives the same table byte for byte, and the same trajectories; in real time a stop, a
//! relay killed and a flood of garbage each keep every invariant. Real processes, real
//! signals, real Zenoh sessions.

use std::path::Path;
use tests::{assert_success, realtime_guard, scratch, teleop};

fn campaign(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["chaos", "--out", out.to_str().unwrap()];
    args.extend(extra);
    teleop(&args)
}

fn header(out: &Path) -> csv::StringRecord {
    csv::Reader::from_path(out.join("campaign.csv"))
        .unwrap()
        .headers()
        .unwrap()
        .clone()
}

/// `timing.csv`'s rows, by column.
fn timing(out: &Path) -> Vec<std::collections::HashMap<String, String>> {
    csv::Reader::from_path(out.join("timing.csv"))
        .unwrap()
        .deserialize()
        .map(Result::unwrap)
        .collect()
}

fn rows(out: &Path) -> Vec<csv::StringRecord> {
    csv::Reader::from_path(out.join("campaign.csv"))
        .unwrap()
        .records()
        .map(Result::unwrap)
        .collect()
}

/// Twenty lockstep runs of 6 s, twice, with two jobs and one: every invariant held, the two
/// `campaign.csv` equal byte for byte, every completed run's CSVs too, and a run replayed
/// alone gives its row again.
#[test]
fn a_lockstep_campaign_is_the_same_twice_and_keeps_every_invariant() {
    let _rt = realtime_guard();
    let (a, b) = (scratch("chaos-a"), scratch("chaos-b"));
    let flags = ["--runs", "20", "--seed", "11", "--duration-s", "6"];
    let out_a = campaign(&a, &[&flags[..], &["--jobs", "2"]].concat());
    assert_success(&out_a);
    let out_b = campaign(&b, &flags);
    assert_success(&out_b);
    let bytes = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(
        bytes(&a, "campaign.csv"),
        bytes(&b, "campaign.csv"),
        "two lockstep campaigns of one seed differ"
    );
    let rows = rows(&a);
    assert_eq!(rows.len(), 20);
    let text = String::from_utf8(bytes(&a, "campaign.csv")).unwrap();
    // The seed's draws reach every kind, and the runs end every way the kinds end them.
    for kind in ["kill-arm:", "kill-relay:", "stop:", "term:", "garbage:"] {
        assert!(text.contains(kind), "seed 11 drew no {kind}\n{text}");
    }
    let header = header(&a);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let completed: Vec<&csv::StringRecord> = rows
        .iter()
        .filter(|r| &r[col("completed")] == "true")
        .collect();
    assert!(completed.len() >= 3, "{text}");
    for r in &completed {
        assert_eq!(&r[col("verdict")], "identical", "{r:?}");
        for f in ["trajectory.csv", "master.csv", "slave.csv"] {
            let run = Path::new("runs").join(&r[col("run")]).join(f);
            assert_eq!(
                bytes(&a, run.to_str().unwrap()),
                bytes(&b, run.to_str().unwrap()),
                "run {}: {f}",
                &r[col("run")]
            );
        }
    }
    // A run with faults, replayed alone: its row again.
    let k = rows
        .iter()
        .position(|r| &r[col("faults")] != "none" && &r[col("completed")] == "false")
        .expect("a run ended by a fault");
    let replay = scratch("chaos-replay");
    let out = campaign(
        &replay,
        &["--replay", &format!("11:{k}"), "--duration-s", "6"],
    );
    assert_success(&out);
    let again = self::rows(&replay.join(format!("replay-11-{k}")));
    assert_eq!(again.len(), 1);
    assert_eq!(again[0], rows[k]);
    println!("{text}");
}

/// Three real-time runs (seed 3's draws with stops, relay kills and garbage: none, a flood
/// then the relay killed, a 1.55 s stop of the master): every invariant held; the flood was
/// refused and counted, the dead relay was restarted, rejoined and the run completed with
/// what it wrote kept aside, and the stopped master's burst of late ticks was counted at its
/// sender's queue.
#[test]
fn real_time_runs_keep_every_invariant_through_a_stop_a_flood_and_a_dead_relay() {
    let _rt = realtime_guard();
    let out = scratch("chaos-real");
    let run = campaign(
        &out,
        &[
            "--clock",
            "real",
            "--runs",
            "3",
            "--seed",
            "3",
            "--faults",
            "stop,kill-relay,garbage",
            "--duration-s",
            "5",
        ],
    );
    assert_success(&run);
    let text = std::fs::read_to_string(out.join("campaign.csv")).unwrap();
    println!("{text}");
    let rows = rows(&out);
    assert_eq!(&rows[0][1], "none");
    assert!(rows[1][1].contains("garbage:master") && rows[1][1].contains("kill-relay"));
    assert!(rows[2][1].starts_with("stop:master"));
    let timing = timing(&out);
    println!("{timing:?}");
    let garbage: u64 = timing[1]["garbage_sent"].parse().unwrap();
    assert!(
        garbage > 100,
        "the rogue put {garbage} payloads\n{timing:?}"
    );
    // The relay's restart was measured: what `teleop run` and the arms held before the kill
    // and once the restart had settled (`resources` held, or the campaign would have failed).
    assert_eq!(timing[1]["relay_restarts"], "1", "{timing:?}");
    for k in ["plain_fds_growth", "threads_growth", "rss_growth_kib"] {
        assert!(
            timing[1][k].parse::<i64>().is_ok(),
            "{k} not measured: {timing:?}"
        );
        assert_eq!(timing[0][k], "", "no relay was killed in run 0: {timing:?}");
    }
    let s = tests::json(&out.join("runs/1/master.json"));
    let rejected: u64 = s["inbox"]["rejected"]
        .as_object()
        .map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum());
    assert!(
        rejected > 0,
        "the master rejected nothing of the flood: {s}"
    );
    let header = header(&out);
    let completed = header.iter().position(|h| h == "completed").unwrap();
    for r in &rows {
        assert_eq!(&r[completed], "true", "every run completes: {r:?}");
    }
    assert!(
        out.join("runs/1/channel.1.csv").exists(),
        "the dead relay's rows were not kept"
    );
    let master = tests::json(&out.join("runs/2/master.json"));
    assert!(
        master["send_overflow"].as_u64().unwrap_or(0) > 0,
        "a master stopped 1.55 s catches up in a burst its queue cannot hold: {master}"
    );
}

/// The effective user is root (`Uid:` of /proc/self/status: real, effective, ...).
fn root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|u| u.split_whitespace().nth(1).map(|e| e == "0"))
        .unwrap()
}

/// A full disk (`disk-full`: each run folder a 32 MiB tmpfs of its own, filled at the drawn
/// tick): the run ends, exit 1, `teleop run`'s console naming the file it could not write;
/// every CSV on a whole row, no half-written file, no mount left behind; the same table
/// twice. Without root it is refused up front.
#[test]
fn seed_2s_full_disks_end_their_runs_naming_the_file_and_leave_no_mount() {
    let _rt = realtime_guard();
    let (a, b) = (scratch("chaos-disk-a"), scratch("chaos-disk-b"));
    let flags = [
        "--runs",
        "8",
        "--seed",
        "2",
        "--faults",
        "disk-full,stop",
        "--duration-s",
        "6",
    ];
    let out_a = campaign(&a, &flags);
    // Not root, or a container without the right to mount: refused up front, saying why.
    if !root() || out_a.status.code() == Some(2) {
        let stderr = String::from_utf8_lossy(&out_a.stderr);
        assert_eq!(out_a.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains("needs root and the right to mount"),
            "{stderr}"
        );
        assert!(!a.join("campaign.csv").exists());
        println!("refused, as it must be here: {stderr}");
        return;
    }
    assert_success(&out_a);
    assert_success(&campaign(&b, &flags));
    let bytes = |d: &Path| std::fs::read(d.join("campaign.csv")).unwrap();
    assert_eq!(
        bytes(&a),
        bytes(&b),
        "two lockstep campaigns of one seed differ"
    );
    let text = String::from_utf8(bytes(&a)).unwrap();
    println!("{text}");
    let header = header(&a);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let full: Vec<csv::StringRecord> = rows(&a)
        .into_iter()
        .filter(|r| &r[col("ended_by")] == "disk-full")
        .collect();
    assert!(
        full.len() >= 2,
        "seed 2 filled fewer than two disks:\n{text}"
    );
    for r in &full {
        assert_eq!(&r[col("exit")], "1", "{r:?}");
        let console =
            std::fs::read_to_string(a.join(format!("runs/{}.log", &r[col("run")]))).unwrap();
        assert!(
            console.contains("No space left on device") && !console.contains("panicked"),
            "{console}"
        );
    }
    let mounts = std::fs::read_to_string("/proc/self/mounts").unwrap();
    for d in [&a, &b] {
        assert!(!mounts.contains(d.to_str().unwrap()), "{mounts}");
    }
}

/// Partitions (`partition`: DROP rules on the TCP connections between an arm and the relay,
/// both ways, for 0.1-2 s): in lockstep each run is its twin bit for bit however long its
/// arms were cut off, and a run cut for 2.1 s in all cannot have taken less; in real time a
/// run with a relay killed between two partitions keeps every invariant. Losses likewise in
/// lockstep. No rule is left.
/// Without root it is refused up front.
#[test]
fn seed_4s_partitions_and_losses_leave_lockstep_runs_their_twins_and_no_rule_behind() {
    let _rt = realtime_guard();
    let out = scratch("chaos-partition");
    let flags = [
        "--runs",
        "8",
        "--seed",
        "4",
        "--faults",
        "partition",
        "--duration-s",
        "6",
    ];
    let done = campaign(&out, &flags);
    if !root() || done.status.code() == Some(2) {
        let stderr = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains("packet-filter rules"), "{stderr}");
        return;
    }
    assert_success(&done);
    let text = std::fs::read_to_string(out.join("campaign.csv")).unwrap();
    println!("{text}");
    let header = header(&out);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let rows = rows(&out);
    let cut: usize = rows
        .iter()
        .map(|r| r[col("faults")].matches("partition:").count())
        .sum();
    assert!(cut >= 8, "seed 4 drew {cut} partitions\n{text}");
    for r in &rows {
        assert_eq!(&r[col("not_applied")], "", "{r:?}");
        assert_eq!(&r[col("verdict")], "identical", "{r:?}");
    }
    // Run 0 was cut for 0.827 s and 1.283 s; a lockstep run needs both arms' samples, so it
    // cannot end sooner (measured 3.3 s; uncut runs take 0.25 s).
    let wall: f64 = timing(&out)[0]["wall_s"].parse().unwrap();
    assert!(wall > 2.11, "run 0 took {wall} s: the cuts did not hold it");
    // Loss (5-50 % of the segments dropped for 0.5-2 s): TCP retransmits what was dropped,
    // so a lockstep run is its twin still.
    let lossy = scratch("chaos-loss");
    let done = campaign(&lossy, &["--runs", "8", "--seed", "4", "--faults", "loss"]);
    assert_success(&done);
    let text = std::fs::read_to_string(lossy.join("campaign.csv")).unwrap();
    println!("{text}");
    assert!(text.matches("loss:").count() >= 8, "{text}");
    for r in self::rows(&lossy) {
        assert_eq!(&r[col("not_applied")], "", "{r:?}");
        assert_eq!(&r[col("verdict")], "identical", "{r:?}");
    }
    // What the filter's rules dropped, by its own counts, in both campaigns.
    for (d, what) in [(&out, "partitions"), (&lossy, "losses")] {
        let dropped: u64 = timing(d)
            .iter()
            .map(|r| r["segments_dropped"].parse::<u64>().unwrap())
            .sum();
        println!("the {what} dropped {dropped} segments");
        assert!(dropped > 0, "the {what} dropped nothing");
    }
    let real = scratch("chaos-partition-real");
    let replay = campaign(
        &real,
        &[
            "--replay",
            "4:3",
            "--clock",
            "real",
            "--faults",
            "partition,stop,kill-relay",
            "--duration-s",
            "5",
        ],
    );
    assert_success(&replay);
    let text = std::fs::read_to_string(real.join("replay-4-3/campaign.csv")).unwrap();
    println!("{text}");
    assert!(
        text.contains("partition:slave@887+1.000s;kill-relay"),
        "{text}"
    );
    assert!(
        !text.contains("partition:slave@887+1.000s ("),
        "the first cut was not applied: {text}"
    );
    let rules = std::process::Command::new("iptables")
        .args(["-w", "-S", "OUTPUT"])
        .output()
        .unwrap();
    assert!(!String::from_utf8_lossy(&rules.stdout).contains("teleop-chaos"));
}

/// Bad flags exit 2 naming them, before any run.
#[test]
fn bad_flags_are_refused() {
    for (args, says) in [
        (&["chaos", "--faults", "nope"][..], "nope"),
        (&["chaos", "--replay", "x"][..], "--replay"),
        (&["chaos", "--runs", "0"][..], "--runs"),
        (&["chaos", "--duration-s", "0"][..], "--duration-s"),
    ] {
        let out = teleop(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
}

/// What seeds 7 and 1 found, replayed: run 6 of seed 7 killed the master at tick 866, whose
/// `master.csv` then ended inside a row (its writer flushed at a buffer's capacity, not at a
/// row's end); run 17 killed the relay in lockstep, and both arms, waiting for a grant that
/// never came and deaf to SIGTERM until the 20 s stall timeout, were killed by `teleop run`
/// 2 s later, inside a row; run 242 of seed 1 held the master at tick 3343 for the slave's
/// earlier fault while the master's last samples were still in its own queue and Zenoh's
/// batch, so the slave could never reach its tick, until Zenoh's 10 s lease declared the
/// master gone and 215 of its samples were lost unaccounted. All keep every invariant now.
#[test]
fn seeds_7_and_1_replayed_keep_every_invariant() {
    let _rt = realtime_guard();
    for run in ["7:6", "7:17", "1:242"] {
        let out = scratch(&format!("chaos-seed-{}", run.replace(':', "-")));
        let done = campaign(&out, &["--replay", run, "--duration-s", "6"]);
        assert_success(&done);
        let text = std::fs::read_to_string(
            out.join(format!("replay-{}", run.replace(':', "-")))
                .join("campaign.csv"),
        )
        .unwrap();
        let drawn = match run {
            "7:6" => "kill-arm:master@866",
            "7:17" => "kill-relay:channel-emulator@2513",
            _ => "garbage:slave@3268",
        };
        assert!(text.contains(drawn), "{text}");
    }
}
