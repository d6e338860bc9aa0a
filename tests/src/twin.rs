//! A distributed run's offline twin (`teleop sim --delay-model sampled` of the same resolved
//! scenario) and the verdict on the run against it. The verdict is `common::metrics::
//! judge_twin`, the rule `teleop run`, `teleop run --pairs` and `teleop collect` judge by:
//! the tests take it again from the run's own figures rather than trust the `verdict` field.

use crate::{assert_success, num, teleop};
use common::metrics::{judge_twin, TwinFigures, TwinVerdict};
use runfolder::summary::RunSummary;
use std::path::{Path, PathBuf};

/// The tolerance of a real-time run against its offline twin: see
/// [`common::metrics::REAL_TIME_TOLERANCE_M`].
pub use common::metrics::REAL_TIME_TOLERANCE_M;

/// Run the offline twin of `scenario` (a scenario file; `None`: the built-in paper scenario)
/// under `sets` into `out`, and return `out`.
pub fn offline_twin(scenario: Option<&Path>, sets: &[&str], out: &Path) -> PathBuf {
    let mut args = vec!["sim", "--no-plots", "--delay-model", "sampled"];
    let scenario = scenario.map(|p| p.to_str().expect("a UTF-8 path").to_string());
    if let Some(p) = &scenario {
        args.extend(["--scenario", p]);
    }
    for s in sets {
        args.extend(["--set", s]);
    }
    let out_s = out.to_str().expect("a UTF-8 path");
    args.extend(["--out", out_s]);
    assert_success(&teleop(&args));
    out.to_path_buf()
}

/// Parse a distributed run's `summary.json` (as a JSON value) into its type.
pub fn run_summary(s: &serde_json::Value) -> RunSummary {
    serde_json::from_value(s.clone())
        .unwrap_or_else(|e| panic!("summary.json is not a run summary: {e}\n{s}"))
}

/// The acceptance criteria of a distributed run, from its `summary.json`: the same for
/// `teleop run` and for compose. The run must pass the one verdict (taken again from its
/// figures, and equal to the one it recorded); in real time the emulator must also have met
/// its schedule and the samples must have arrived ahead of their due instants.
pub fn assert_run_matches_offline(s: &serde_json::Value) {
    let summary = run_summary(s);
    let verdict = summary.judge();
    assert!(
        verdict.is_ok(),
        "the run does not match its offline twin: {}\n{s}",
        verdict.unwrap_err()
    );
    assert_eq!(
        Ok(summary.offline_comparison.verdict),
        verdict,
        "summary.json's verdict is not the one its figures give"
    );
    if s["clock"] == "real" {
        for dir in ["master_to_slave", "slave_to_master"] {
            // The emulator met its schedule (median within 1 ms; the tails are the VM's
            // stalls), and samples reached the arm about the lead ahead of their due instant.
            let p50 = num(s, &format!("channel.{dir}.error_p50_us"));
            assert!(p50.abs() <= 1000.0, "{dir}: median emulator error {p50} us");
            let lead = num(s, "channel.lead_us");
            let early = num(s, &format!("channel.{dir}.arrival_lead_p50_us"));
            assert!(
                early > 0.0 && early <= lead,
                "{dir}: median arrival {early} us before due, lead {lead} us"
            );
        }
    }
}

/// Two runs' `trajectory.csv` compared row by row, bit for bit, through the file's own
/// contract (`runfolder::trajectory`), not column numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryComparison {
    /// Rows of the first file.
    pub rows: usize,
    /// Rows that differ in any column (or that only one file has).
    pub rows_differing: u64,
    /// Largest distance between the two runs' positions (either arm) at a common row, m.
    pub max_deviation_m: f64,
}

/// Compare `run/trajectory.csv` with `twin/trajectory.csv`.
pub fn compare_trajectories(run: &Path, twin: &Path) -> TrajectoryComparison {
    let read = |d: &Path| {
        runfolder::trajectory::read(&d.join("trajectory.csv"))
            .unwrap_or_else(|e| panic!("{}: {e:#}", d.display()))
    };
    let (a, b) = (read(run), read(twin));
    let mut rows_differing = a.len().abs_diff(b.len()) as u64;
    let mut max_deviation_m = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        let all = |r: &common::sim::TrajectoryRow| {
            let mut v = runfolder::trajectory::fields(r).to_vec();
            v.extend(runfolder::trajectory::law_fields(&r.law_m));
            v.extend(runfolder::trajectory::law_fields(&r.law_s));
            v
        };
        let (fx, fy) = (all(x), all(y));
        if fx.iter().zip(&fy).any(|(p, q)| p.to_bits() != q.to_bits()) {
            rows_differing += 1;
        }
        max_deviation_m = max_deviation_m
            .max((x.x_m - y.x_m).norm())
            .max((x.x_s - y.x_s).norm());
    }
    TrajectoryComparison {
        rows: a.len(),
        rows_differing,
        max_deviation_m,
    }
}

/// The one verdict on a run in `run` against a twin of its own making in `twin` (a twin that
/// reproduces a fault, say), with the run's late samples from its `summary.json` and the
/// channel taken as equal (the twin is built from the run's own channel).
pub fn judge_against(
    run: &Path,
    twin: &Path,
) -> (TrajectoryComparison, Result<TwinVerdict, String>) {
    let s = crate::json(&run.join("summary.json"));
    let c = compare_trajectories(run, twin);
    let late = num(&s, "channel.master_to_slave.late") + num(&s, "channel.slave_to_master.late");
    let figures = TwinFigures {
        completed: s["completed"] == true,
        lockstep: s["clock"] == "lockstep",
        late_samples: late as u64,
        rows_differing: c.rows_differing,
        channel_differing: 0,
        max_deviation_m: c.max_deviation_m,
        external_plant: false,
    };
    (c, judge_twin(&figures))
}
