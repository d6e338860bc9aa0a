//! Every figure the project draws keeps its text inside the image: each title line, caption,
//! axis label, tick label and legend entry of every figure kind (a run's figures offline and
//! distributed, a person's session, contact, the sweep's map, `teleop compare`'s heat maps and
//! curves) is measured with the figures' own font at the size it was drawn and must lie within
//! the image. The runs are given a long scenario name, so a title that is not wrapped runs off
//! the image and fails here, naming the figure and the text.

use plotters::style::IntoFont;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A name long enough that an unwrapped title cannot fit 1 100 px.
const LONG_NAME: &str = "a-person-s-session-on-the-iss-tdrss-link-with-a-long-descriptive-name";

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("teleop/ is in the workspace")
        .to_path_buf()
}

fn teleop(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(args)
        .current_dir(workspace())
        .output()
        .expect("running teleop");
    assert!(
        out.status.success(),
        "teleop {}: {:?}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

fn svgs(dir: &Path, into: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("reading a folder").flatten() {
        let p = e.path();
        if p.is_dir() {
            svgs(&p, into);
        } else if p.extension().is_some_and(|x| x == "svg") {
            into.push(p);
        }
    }
}

/// The width of `text` in the figures' font at plotters' size `px`.
fn width_px(text: &str, px: f64) -> f64 {
    register_font();
    let font = ("sans-serif", px).into_font();
    let (w, _) = font.box_size(text).expect("measuring text");
    w as f64
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = Box::leak(
            std::fs::read(workspace().join("teleop/assets/DejaVuSans.ttf"))
                .expect("the embedded font")
                .into_boxed_slice(),
        );
        plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes)
            .unwrap_or_else(|_| panic!("the font registers"));
    });
}

/// The texts of an SVG that do not fit in it: `(text, why)`.
fn overflowing(svg: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(svg).expect("reading an SVG");
    let doc = roxmltree::Document::parse(&text).expect("an SVG parses");
    let root = doc.root_element();
    let num = |n: roxmltree::Node, a: &str| -> f64 {
        n.attribute(a)
            .and_then(|v| v.trim_end_matches("px").parse().ok())
            .unwrap_or(0.0)
    };
    let (w, h) = (num(root, "width"), num(root, "height"));
    assert!(w > 0.0 && h > 0.0, "{}: no size", svg.display());
    let mut bad = Vec::new();
    for t in doc.descendants().filter(|n| n.has_tag_name("text")) {
        let s: String = t
            .descendants()
            .filter(|n| n.is_text())
            .filter_map(|n| n.text())
            .collect();
        let s = s.trim().to_string();
        if s.is_empty() {
            continue;
        }
        // plotters writes the font size divided by 1.24 (svg.rs, `draw_text`).
        let px = num(t, "font-size") * 1.24;
        let len = width_px(&s, px);
        let (x, y) = (num(t, "x"), num(t, "y"));
        // Rotated text (the y axis's label) runs along y.
        let (pos, limit) = if t
            .attribute("transform")
            .is_some_and(|v| v.contains("rotate"))
        {
            (y, h)
        } else {
            (x, w)
        };
        let (lo, hi) = match t.attribute("text-anchor") {
            Some("middle") => (pos - len / 2.0, pos + len / 2.0),
            Some("end") => (pos - len, pos),
            _ => (pos, pos + len),
        };
        // One pixel of rounding either side (plotters places text on whole pixels).
        if lo < -1.0 || hi > limit + 1.0 {
            bad.push(format!(
                "{:?} ({px:.0} px) spans {lo:.0}..{hi:.0} of 0..{limit:.0}",
                s
            ));
        }
    }
    bad
}

#[test]
fn every_figure_keeps_its_text_inside_the_image() {
    let dir = std::env::temp_dir().join(format!("teleop-figures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = |n: &str| dir.join(n).to_string_lossy().to_string();
    let name = format!("run.name=\"{LONG_NAME}\"");
    // A run offline on a jittered channel with walls: positions, tracking, delays, jitter,
    // operator force, paths and walls, contact forces, estimates.
    teleop(&[
        "sim",
        "--scenario",
        "scenarios/contact.toml",
        "--delay-model",
        "sampled",
        "--set",
        &name,
        "--set",
        "channel.jitter_s=0.01",
        "--set",
        "run.duration_s=3.0",
        "--out",
        &out("offline"),
    ]);
    // A person's session replayed (the target figure), in real time as three processes
    // (tick lateness, the emulator's delay error).
    let session = "operator={kind=\"recorded\", start_m=[0.55, 0.45], stiffness_n_m=200.0, \
                   damping_n_s_m=40.0, targets=[[500.0, 0.6, 0.45], [1500.0, 0.6, 0.5]]}";
    teleop(&[
        "run",
        "--scenario",
        "scenarios/session.toml",
        "--set",
        &name,
        "--set",
        session,
        "--set",
        "run.duration_s=2.5",
        "--out",
        &out("session"),
    ]);
    // The sweep's stability map.
    teleop(&[
        "sweep",
        "--km",
        "10:200:2",
        "--bm",
        "5:60:2",
        "--set",
        &name,
        "--out",
        &out("sweep"),
    ]);
    // teleop compare's heat maps and curves.
    teleop(&[
        "compare",
        "--laws",
        "paper,wave",
        "--links",
        "lab",
        "iss-tdrss",
        "--tasks",
        "free,contact",
        "--seeds",
        "1",
        "--set",
        "run.duration_s=4.0",
        "--out",
        &out("compare"),
    ]);
    let mut files = Vec::new();
    svgs(&dir, &mut files);
    let kinds: BTreeSet<String> = files
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .collect();
    let mut problems = Vec::new();
    for f in &files {
        for b in overflowing(f) {
            problems.push(format!(
                "{}: {b}",
                f.strip_prefix(&dir).unwrap_or(f).display()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    // Every figure kind was drawn (a kind that silently stopped being drawn is not "fitting").
    for kind in [
        "positions",
        "tracking_error",
        "delays",
        "jitter",
        "operator_force",
        "contact_path",
        "contact_forces",
        "estimates",
        "operator_target",
        "lateness",
        "delay_error",
        "stability",
        "tracking-curves",
    ] {
        assert!(
            kinds.iter().any(|k| k == kind),
            "no {kind} figure was drawn; drawn: {kinds:?}"
        );
    }
    assert!(
        kinds.iter().any(|k| k.starts_with("heatmap-")),
        "no heat map was drawn; drawn: {kinds:?}"
    );
    assert!(
        problems.is_empty(),
        "{} texts run off their figure:\n{}",
        problems.len(),
        problems.join("\n")
    );
}
