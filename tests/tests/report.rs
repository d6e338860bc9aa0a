//! Figures and the paper report: every PNG decodes to the expected size and is not blank,
//! every SVG parses, REPORT.md has its rows and image links, and a missing or corrupt run
//! folder is refused with a clear error.

use std::collections::HashSet;
use std::path::Path;
use tests::{assert_success, scratch, teleop};

fn check_png(path: &Path) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!(info.width, 1100, "{}", path.display());
    assert!(
        info.height >= 400,
        "{}: height {}",
        path.display(),
        info.height
    );
    let channels = info.color_type.samples();
    let colours: HashSet<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    assert!(
        colours.len() >= 8,
        "{}: only {} distinct colours: blank?",
        path.display(),
        colours.len()
    );
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{}: not XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert!(
        doc.descendants().filter(|n| n.has_tag_name("text")).count() > 5,
        "{}: no text",
        path.display()
    );
}

fn check_plots(dir: &Path, expected: &[&str]) {
    for name in expected {
        check_png(&dir.join(format!("{name}.png")));
        check_svg(&dir.join(format!("{name}.svg")));
    }
}

#[test]
fn sim_renders_every_figure() {
    let dir = scratch("report-sim");
    assert_success(&teleop(&[
        "sim",
        "--set",
        "run.duration_s=6.0",
        "--out",
        dir.to_str().unwrap(),
    ]));
    check_plots(
        &dir.join("plots"),
        &[
            "positions",
            "tracking_error",
            "delays",
            "operator_force",
            "estimates",
        ],
    );
    // Re-rendering a folder works and writes the same set.
    std::fs::remove_dir_all(dir.join("plots")).unwrap();
    assert_success(&teleop(&["report", dir.to_str().unwrap()]));
    check_plots(
        &dir.join("plots"),
        &[
            "positions",
            "tracking_error",
            "delays",
            "operator_force",
            "estimates",
        ],
    );
}

#[test]
fn distributed_run_renders_its_timing_figures() {
    let _rt = tests::realtime_guard();
    let dir = scratch("report-run");
    assert_success(&teleop(&[
        "run",
        "--set",
        "run.duration_s=3.0",
        "--out",
        dir.to_str().unwrap(),
    ]));
    check_plots(
        &dir.join("plots"),
        &[
            "positions",
            "tracking_error",
            "delays",
            "delay_error",
            "operator_force",
            "estimates",
            "lateness",
        ],
    );
}

#[test]
fn paper_report_has_its_rows_and_figures() {
    let dir = scratch("report-paper");
    assert_success(&teleop(&["paper", "--out", dir.to_str().unwrap()]));
    let md = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    for (mode, g) in [
        ("known", 5),
        ("none", 5),
        ("adaptive", 5),
        ("known", 1),
        ("none", 1),
        ("adaptive", 1),
        ("adaptive-filtered", 5),
        ("adaptive-filtered", 1),
    ] {
        let row = format!("| {mode} (g = {g}) |");
        assert!(md.contains(&row), "REPORT.md lacks the row {row}");
    }
    assert!(md.contains("Condition (11): 2 Bm Bs = 4800 > Km Ks (Tm_bar² + Ts_bar²) = 1552"));
    let links: Vec<&str> = md
        .match_indices("](")
        .map(|(i, _)| &md[i + 2..])
        .map(|s| &s[..s.find(')').unwrap()])
        .collect();
    assert!(links.len() >= 16, "{} links", links.len());
    for l in links {
        assert!(
            dir.join(l).exists(),
            "REPORT.md links {l}, which is missing"
        );
    }
    check_png(&dir.join("g5-adaptive/plots/positions.png"));
}

#[test]
fn report_refuses_missing_and_corrupt_folders() {
    let dir = scratch("report-bad");
    let out = teleop(&["report", dir.join("nothing-here").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no such run folder"));

    let run = dir.join("corrupt");
    assert_success(&teleop(&[
        "sim",
        "--set",
        "run.duration_s=1.0",
        "--no-plots",
        "--out",
        run.to_str().unwrap(),
    ]));
    let csv = run.join("trajectory.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, text.replacen("0.7830", "zero-point-seven", 1)).unwrap();
    let out = teleop(&["report", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("trajectory.csv") && err.contains("not a number"),
        "{err}"
    );

    std::fs::write(run.join("summary.json"), "{ not json").unwrap();
    let out = teleop(&["report", run.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("summary.json"));
}
