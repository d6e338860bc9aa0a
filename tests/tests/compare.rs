//! `teleop compare`: a cell's row is the same run's figures as `teleop sim` gives them, value
//! for value; `--verify` reruns cells as three processes in lockstep; bad input is refused
//! with exit 2 naming it and nothing written; Ctrl-C leaves a valid partial table.

use std::collections::HashMap;
use std::path::Path;
use tests::{assert_success, json, scratch, teleop, teleop_bin};

fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            head.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// A cell of `compare.csv` against `summary.json` of `teleop sim --delay-model sampled` of the
/// cell's own scenario, computed here from the summary's documented fields.
fn assert_row_is_the_summary(row: &HashMap<String, String>, s: &serde_json::Value) {
    let f = |v: &serde_json::Value| v.as_f64();
    let hypot = |v: &serde_json::Value| v[0].as_f64().unwrap().hypot(v[1].as_f64().unwrap());
    let contact = s["contact"]["walls"].as_u64().unwrap() > 0;
    let p = &s["passivity"];
    let passivity_min = [
        &p["master"]["observed_min_j"],
        &p["slave"]["observed_min_j"],
        &p["channel"]["master_to_slave"]["stored_min_j"],
        &p["channel"]["slave_to_master"]["stored_min_j"],
    ]
    .iter()
    .map(|v| v.as_f64().unwrap())
    .fold(f64::INFINITY, f64::min);
    let expected: Vec<(&str, Option<f64>)> = vec![
        ("k_m", f(&s["stability_condition"]["km"])),
        ("b_m", f(&s["stability_condition"]["bm"])),
        ("k_s", f(&s["stability_condition"]["ks"])),
        ("b_s", f(&s["stability_condition"]["bs"])),
        ("rms_tracking_m", f(&s["tracking"]["rms_m"])),
        ("final_error_m", Some(hypot(&s["tracking"]["final_m"]))),
        ("max_error_m", f(&s["tracking"]["max_m"])),
        ("drift_m", f(&s["task"]["drift_m"])),
        ("input_speed_m_s", f(&s["task"]["input_speed_rms_m_s"])),
        (
            "force_rms_n",
            contact
                .then(|| f(&s["contact"]["force_tracking_rms_n"]))
                .flatten(),
        ),
        (
            "peak_contact_force_n",
            contact.then(|| f(&s["contact"]["peak_force_n"])).flatten(),
        ),
        (
            "penetration_m",
            contact
                .then(|| f(&s["contact"]["max_penetration_m"]))
                .flatten(),
        ),
        (
            "displayed_stiffness_n_m",
            f(&s["task"]["displayed_stiffness_n_m"]),
        ),
        ("passivity_min_j", Some(passivity_min)),
        ("settle_s", f(&s["task"]["settle_s"])),
    ];
    for (col, want) in expected {
        let got: Option<f64> = match row[col].as_str() {
            "" => None,
            text => Some(
                text.parse()
                    .unwrap_or_else(|_| panic!("{col}: {text:?} is not a number")),
            ),
        };
        assert_eq!(got, want, "{col} of {}/{}", row["law"], row["task"]);
    }
    let motion = &s["stability"]["motion"];
    assert_eq!(row["motion"], motion["class"].as_str().unwrap());
    assert_eq!(
        row["stable"] == "true",
        ["at-rest", "settling"].contains(&motion["class"].as_str().unwrap())
    );
    for col in ["decay_rate_1_s", "amplitude_m", "period_s"] {
        let got: Option<f64> = (!row[col].is_empty()).then(|| row[col].parse().unwrap());
        assert_eq!(got, motion[col].as_f64(), "{col}");
    }
}

#[test]
fn a_cell_of_compare_csv_is_the_same_runs_figures_from_teleop_sim() {
    let dir = scratch("compare-cell");
    let out = dir.join("matrix");
    let o = teleop(&[
        "compare",
        "--laws",
        "tdpa",
        "--links",
        "iss-tdrss",
        "--tasks",
        "free,contact",
        "--seeds",
        "1",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success(&o);
    let matrix = rows(&out.join("compare.csv"));
    assert_eq!(matrix.len(), 2);
    for row in &matrix {
        let task = &row["task"];
        let cell = dir.join(format!("cell-{task}"));
        let id = format!("tdpa/iss-tdrss/{task}/1");
        assert_success(&teleop(&[
            "compare",
            "--links",
            "iss-tdrss",
            "--cell",
            &id,
            "--no-plots",
            "--out",
            cell.to_str().unwrap(),
        ]));
        let sim = dir.join(format!("sim-{task}"));
        tests::sim_sampled(&cell.join("scenario.toml"), &sim);
        assert_row_is_the_summary(row, &json(&sim.join("summary.json")));
        // The cell's folder is that run: the same rows, byte for byte.
        assert_eq!(
            std::fs::read(cell.join("trajectory.csv")).unwrap(),
            std::fs::read(sim.join("trajectory.csv")).unwrap(),
            "{id}: --cell's trajectory.csv is not teleop sim's"
        );
    }
    // The contact task has contact figures and the free one has none (empty, not 0).
    let by_task = |t: &str| matrix.iter().find(|r| r["task"] == t).unwrap();
    assert!(
        by_task("contact")["peak_contact_force_n"]
            .parse::<f64>()
            .unwrap()
            > 1.0
    );
    assert_eq!(by_task("free")["peak_contact_force_n"], "");
    assert_eq!(by_task("contact")["drift_m"], "");
}

#[test]
fn verify_reruns_cells_in_lockstep_and_says_they_are_byte_identical() {
    let _rt = tests::realtime_guard();
    let out = scratch("compare-verify");
    let o = teleop(&[
        "compare",
        "--laws",
        "paper,wave,tdpa",
        "--links",
        "lab",
        "iss-tdrss",
        "--tasks",
        "free,hold",
        "--seeds",
        "1",
        "--verify",
        "3",
        "--verify-seed",
        "4",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        stdout
            .matches("trajectory.csv byte-identical, figures equal")
            .count(),
        3,
        "{stdout}"
    );
    assert!(
        stdout.contains("3 cells rerun as three processes in lockstep, every one byte-identical"),
        "{stdout}"
    );
}

#[test]
fn bad_input_is_refused_naming_it_and_nothing_is_written() {
    let dir = scratch("compare-bad");
    let empty = dir.join("no-links");
    std::fs::create_dir_all(&empty).unwrap();
    let broken = dir.join("broken.toml");
    std::fs::write(&broken, "[delay.master_to_slave\nkind = ").unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&["--laws", "paper,smith"], "unknown law \"smith\""),
        (&["--links", empty.to_str().unwrap()], "holds no link files"),
        (
            &["--links", broken.to_str().unwrap()],
            "broken.toml: not valid TOML",
        ),
        (&["--set", "slave.controller.k=-1"], "slave.controller.k"),
    ];
    for (i, (args, says)) in cases.iter().enumerate() {
        let out = dir.join(format!("out-{i}"));
        let mut all = vec!["compare", "--out", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let o = teleop(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: {} was written", out.display());
    }
}

#[test]
fn ctrl_c_leaves_a_valid_partial_table_and_says_so() {
    let out = scratch("compare-interrupt");
    // 50 seeds of the default matrix: about 50 s of cells, stopped after 1.5 s.
    let child = std::process::Command::new(teleop_bin())
        .args([
            "compare",
            "--seeds",
            "50",
            "--no-plots",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // What a terminal's Ctrl-C sends.
    let sent = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("interrupted"), "{stdout}");
    let table = rows(&out.join("compare.csv"));
    assert!(
        !table.is_empty() && table.len() < 4 * 7 * 3 * 50,
        "{} rows",
        table.len()
    );
    assert!(table
        .iter()
        .all(|r| r["rms_tracking_m"].parse::<f64>().is_ok() || r["stable"] == "false"));
    assert!(!out.join("REPORT.md").exists());
}

/// `--shard I/N` and `merge`: three shards of a matrix, merged, give the unsharded run's
/// `compare.csv` and `REPORT.md` byte for byte; a shard missing, given twice or of another
/// matrix is refused naming it, with exit code 2.
#[test]
fn sharded_and_merged_is_the_single_run_byte_for_byte() {
    let dir = scratch("compare-shards");
    let matrix = [
        "--laws",
        "paper,wave",
        "--links",
        "lab",
        "iss-tdrss",
        "--tasks",
        "free,hold",
        "--seeds",
        "2",
    ];
    let run = |extra: &[&str], out: &str| {
        let out_dir = dir.join(out);
        let mut args = vec!["compare"];
        args.extend(matrix);
        args.extend(extra);
        args.extend(["--no-plots", "--out", out_dir.to_str().unwrap()]);
        assert_success(&teleop(&args));
        out_dir
    };
    let one = run(&[], "one");
    let shards: Vec<_> = (1..=3)
        .map(|i| run(&["--shard", &format!("{i}/3")], &format!("s{i}")))
        .collect();
    // The shards split the 16 cells: 6, 5, 5.
    let sizes: Vec<usize> = shards
        .iter()
        .map(|s| rows(&s.join("compare.csv")).len())
        .collect();
    assert_eq!(sizes, [6, 5, 5]);
    let merged = dir.join("merged");
    let s: Vec<&str> = shards.iter().map(|p| p.to_str().unwrap()).collect();
    let o = teleop(&[
        "compare",
        "merge",
        s[2],
        s[0],
        s[1],
        "--no-plots",
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_success(&o);
    for f in ["compare.csv", "REPORT.md"] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f} of the merged shards is not the single run's"
        );
    }
    let refused = |args: &[&str], why: &str| {
        let o = teleop(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(why), "{args:?}: {err}");
    };
    let x = dir.join("x");
    let x = x.to_str().unwrap();
    refused(
        &["compare", "merge", s[0], s[2], "--out", x],
        "shard 2/3 is missing",
    );
    refused(
        &["compare", "merge", s[0], s[1], s[1], s[2], "--out", x],
        "shard 2/3 is given twice",
    );
    let other = run(
        &["--shard", "2/3", "--set", "slave.arm.g_m_s2=1.62"],
        "other",
    );
    refused(
        &[
            "compare",
            "merge",
            s[0],
            other.to_str().unwrap(),
            s[2],
            "--out",
            x,
        ],
        "of another matrix",
    );
    refused(
        &["compare", "--shard", "4/3", "--out", x],
        "--shard \"4/3\"",
    );
}
