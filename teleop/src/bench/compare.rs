//! `teleop bench compare`: the default `teleop compare` matrix (4 laws x 7 links x 3 tasks x
//! 3 seeds = 252 runs of 20 s) as a whole process, without and with `--tune`, and with its
//! figures; runs interleaved so a stall of the machine spreads over all of them.

use super::*;

pub(super) fn bench_compare(runs: usize) -> Result<String> {
    let exe = std::env::current_exe().context("finding the teleop binary")?;
    let dir = std::env::temp_dir().join(format!("teleop-bench-compare-{}", std::process::id()));
    let cases: [(&str, &[&str]); 3] = [
        ("default matrix, `--no-plots`", &["--no-plots"]),
        ("default matrix with REPORT.md's figures (its default)", &[]),
        (
            "default matrix, `--tune --no-plots` (the gains searched: 49 to 98 runs per law and link)",
            &["--tune", "--no-plots"],
        ),
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    for _ in 0..runs.max(1) {
        for (i, (_, args)) in cases.iter().enumerate() {
            let started = Instant::now();
            let status = Command::new(&exe)
                .arg("compare")
                .args(*args)
                .arg("--out")
                .arg(&dir)
                .stdout(Stdio::null())
                .status()?;
            times[i].push(started.elapsed().as_secs_f64());
            anyhow::ensure!(status.success(), "teleop compare {args:?} failed: {status}");
        }
    }
    let cells =
        runfolder::files::read_csv::<serde::de::IgnoredAny>(&dir.join("compare.csv"))?.len();
    let _ = std::fs::remove_dir_all(&dir);
    let mut md = String::from("## 8. `teleop compare`\n\n");
    let _ = writeln!(md, "Goal: the default matrix without `--tune` ({cells} runs of 20 s, each an offline sampled run) in at most 15 s on this machine's 2 cores. The whole `teleop compare` process, {} runs of each case, interleaved:\n", runs.max(1));
    let _ = writeln!(
        md,
        "| case | wall time, median [min, max] | cells per second |"
    );
    let _ = writeln!(md, "|---|---|---|");
    for ((name, _), t) in cases.iter().zip(times.iter_mut()) {
        let s = spread(t);
        let _ = writeln!(
            md,
            "| {name} | {:.2} s [{:.2}, {:.2}] | {:.0} |",
            s.p50,
            s.min_value,
            s.max,
            cells as f64 / s.p50
        );
    }
    let _ = writeln!(md, "\nCommand: `teleop bench compare [--runs N]`.");
    Ok(md)
}
