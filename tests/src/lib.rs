//! Helpers of the integration tests: find (and if needed build) the `teleop` executable, run
//! it, read what it wrote. The tests run real processes on real files; nothing is mocked.
//!
//! - `twin`: a run's offline twin and the one verdict on a run against it;
//! - `hand_run`: the three programs started by hand;
//! - `mcap`: `run.mcap` read back;
//! - `compose`: `docker compose` projects.

pub mod compose;
pub mod hand_run;
pub mod mcap;
pub mod twin;

pub use twin::{assert_run_matches_offline, REAL_TIME_TOLERANCE_M};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// The `teleop` executable of the profile these tests were built with.
///
/// `cargo test --workspace` builds it (the `teleop` package has an integration test of its
/// own, which makes cargo build its binary with the same features as everything else), next to
/// this test binary's `deps/` folder. When a test of this crate is run alone and the binary is
/// missing, it is built here with the same profile.
pub fn teleop_bin() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        let profile_dir = exe
            .parent()
            .and_then(|deps| deps.parent())
            .expect("target/<profile>/deps/<test>")
            .to_path_buf();
        let bin = profile_dir.join("teleop");
        if !bin.exists() {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            cmd.current_dir(workspace())
                .args(["build", "-p", "teleop", "--bin", "teleop"]);
            if profile_dir.file_name().is_some_and(|n| n == "release") {
                cmd.arg("--release");
            }
            let status = cmd.status().expect("running cargo build");
            assert!(status.success(), "building teleop failed");
        }
        bin
    })
    .clone()
}

/// Run `teleop` with `args` in the workspace root.
pub fn teleop(args: &[&str]) -> Output {
    Command::new(teleop_bin())
        .current_dir(workspace())
        .args(args)
        .output()
        .expect("running teleop")
}

/// `teleop sim --delay-model sampled --no-plots` of `scenario` into `out`, which must succeed
/// (the offline model a distributed run is judged against).
pub fn sim_sampled(scenario: &Path, out: &Path) {
    assert_success(&teleop(&[
        "sim",
        "--delay-model",
        "sampled",
        "--no-plots",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
}

/// A Zenoh peer of this test process that reaches a plain run's emulator on loopback `port`
/// (to publish into the run, or to watch it).
pub fn peer_config(port: u16) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"").unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    config
}

/// A Zenoh configuration in `mode` for `endpoint` with the given TLS files and nothing else
/// (no access-control rules of its own, which would filter its own forged puts and prove
/// nothing): the secure tests' intruders and outside nodes.
pub fn tls_client(
    mode: &str,
    endpoint: &str,
    ca: &Path,
    identity: Option<(&Path, &Path)>,
) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let q = |p: &Path| format!("{:?}", p.canonicalize().unwrap().to_string_lossy());
    let mut set = |k: &str, v: String| c.insert_json5(k, &v).unwrap_or_else(|e| panic!("{k}: {e}"));
    set("mode", format!("{mode:?}"));
    set("scouting/multicast/enabled", "false".into());
    set("listen/endpoints", "[]".into());
    set("connect/endpoints", format!("[{endpoint:?}]"));
    set("connect/timeout_ms", "3000".into());
    set("connect/exit_on_failure", "true".into());
    set("transport/link/tls/root_ca_certificate", q(ca));
    if let Some((cert, key)) = identity {
        set("transport/link/tls/enable_mtls", "true".into());
        set("transport/link/tls/connect_certificate", q(cert));
        set("transport/link/tls/connect_private_key", q(key));
    }
    c
}

/// Wait until something listens on loopback TCP `port` (10 s at most).
pub fn wait_for_tcp(port: u16) {
    let up = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            up.elapsed() < std::time::Duration::from_secs(10),
            "nothing listened on port {port}"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A fresh, empty temporary folder under the target directory, unique per test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = workspace()
        .join("target")
        .join("test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("creating scratch folder");
    dir
}

/// Parse a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {}: {e}", path.display()))
}

/// A number at a dotted path of a JSON value.
pub fn num(v: &serde_json::Value, path: &str) -> f64 {
    let mut cur = v;
    for p in path.split('.') {
        cur = &cur[p];
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("{path} is not a number: {cur}"))
}

/// Read a CSV of numbers into its header and rows. Every cell must be a number: a cell that
/// is not fails the test naming the file, the row and the column (a NaN for it would compare
/// equal to another NaN by bits and hide a difference).
pub fn csv_numbers(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut r =
        csv::Reader::from_path(path).unwrap_or_else(|e| panic!("opening {}: {e}", path.display()));
    let header: Vec<String> = r
        .headers()
        .expect("header")
        .iter()
        .map(|s| s.to_string())
        .collect();
    let rows = r
        .records()
        .enumerate()
        .map(|(i, rec)| {
            rec.expect("record")
                .iter()
                .enumerate()
                .map(|(c, s)| {
                    s.parse::<f64>().unwrap_or_else(|_| {
                        panic!(
                            "{}: row {}, column {:?}: {s:?} is not a number",
                            path.display(),
                            i + 2,
                            header.get(c)
                        )
                    })
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// One numeric column of a CSV (the others may hold text); a cell of it that is not a number
/// fails the test.
pub fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let mut r =
        csv::Reader::from_path(path).unwrap_or_else(|e| panic!("opening {}: {e}", path.display()));
    let col = r
        .headers()
        .expect("header")
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{}: no column {name:?}", path.display()));
    r.records()
        .enumerate()
        .map(|(i, rec)| {
            let rec = rec.expect("record");
            let s = rec.get(col).unwrap_or("");
            s.parse::<f64>().unwrap_or_else(|_| {
                panic!(
                    "{}: row {}, column {name:?}: {s:?} is not a number",
                    path.display(),
                    i + 2
                )
            })
        })
        .collect()
}

/// Rows of a CSV (any cells), without its header.
pub fn csv_row_count(path: &Path) -> usize {
    csv::Reader::from_path(path)
        .unwrap_or_else(|e| panic!("opening {}: {e}", path.display()))
        .records()
        .map(|r| r.expect("record"))
        .count()
}

/// Assert a command succeeded, showing its output otherwise.
pub fn assert_success(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every intact copy the channel relayed reached the receiving arm, every corrupted one was
/// rejected by its checksum, and nothing else arrived (not for runs with forged samples
/// injected).
pub fn assert_everything_delivered(s: &serde_json::Value) {
    for dir in ["master_to_slave", "slave_to_master"] {
        let copies = num(s, &format!("channel.{dir}.copies_published"));
        let corrupted = num(s, &format!("channel.{dir}.corrupted_copies_relayed"));
        let received = num(s, &format!("channel.{dir}.received"));
        assert_eq!(
            received,
            copies - corrupted,
            "{dir}: received {received} of {copies} copies ({corrupted} corrupted)"
        );
        let rejected = num(s, &format!("channel.{dir}.checksum_rejected"));
        assert_eq!(
            rejected, corrupted,
            "{dir}: {rejected} rejected by checksum, {corrupted} corrupted copies relayed"
        );
    }
}

/// [`assert_run_matches_offline`] for the paper scenario: nothing lost, every tick run.
pub fn assert_paper_run_criteria(s: &serde_json::Value) {
    assert_run_matches_offline(s);
    assert_everything_delivered(s);
    for dir in ["master_to_slave", "slave_to_master"] {
        assert_eq!(num(s, &format!("channel.{dir}.samples")), 20_001.0, "{dir}");
        assert_eq!(num(s, &format!("channel.{dir}.lost_random")), 0.0, "{dir}");
        assert_eq!(num(s, &format!("channel.{dir}.lost_outage")), 0.0, "{dir}");
    }
    // Each arm completed exactly duration / dt ticks.
    for arm in ["master", "slave"] {
        assert_eq!(num(s, &format!("timing.{arm}.ticks")), 20_000.0, "{arm}");
    }
}

/// Each arm of a run's `summary.json` saw at least one outage of its input, the longest in
/// `longest_s`.
pub fn assert_each_arm_saw_an_outage(s: &serde_json::Value, longest_s: std::ops::Range<f64>) {
    for arm in ["master", "slave"] {
        assert!(
            num(s, &format!("faults.{arm}_link.outages")) >= 1.0,
            "{arm}: no outage seen"
        );
        let longest = num(s, &format!("faults.{arm}_link.longest_outage_s"));
        assert!(
            longest_s.contains(&longest),
            "{arm}: longest outage {longest} s"
        );
    }
}

/// Serialises the tests that run real-time processes within one test binary. They could run
/// in parallel (each has its own session and port), but two runs of three busy real-time
/// processes on a 2-core machine starve each other by milliseconds, which is what the timing
/// criteria measure. Test binaries themselves run one after the other.
pub fn realtime_guard() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
