//! `teleop bench compare`: `teleop compare` as a whole process: the default matrix (4 laws x
//! 7 links x 3 tasks x 3 seeds) without and with its figures, 30 seeds of the free task,
//! `--tune` of the free task, and the default matrix split into 1, 2 and 4 shards run side by
//! side as processes of one worker thread each (how the matrix scales with the cores it is
//! given); runs interleaved so a stall of the machine spreads over all of them.

use super::*;

/// A case: its name, `teleop compare`'s arguments, and how many shards run side by side
/// (0: one unsharded process).
type Case = (&'static str, &'static [&'static str], usize);

pub(super) fn bench_compare(runs: usize) -> Result<String> {
    let exe = std::env::current_exe().context("finding the teleop binary")?;
    let dir = std::env::temp_dir().join(format!("teleop-bench-compare-{}", std::process::id()));
    let cases: [Case; 7] = [
        ("default matrix, `--no-plots`", &["--no-plots"], 0),
        (
            "default matrix with REPORT.md's figures (its default)",
            &[],
            0,
        ),
        (
            "`--tasks free --seeds 30 --no-plots`",
            &["--tasks", "free", "--seeds", "30", "--no-plots"],
            0,
        ),
        (
            "`--tune --tasks free --no-plots` (the search: 49 to 98 runs per law and link)",
            &["--tune", "--tasks", "free", "--no-plots"],
            0,
        ),
        (
            "default matrix, 1 shard of one thread (`--shard 1/1 --jobs 1`)",
            &["--no-plots", "--jobs", "1"],
            1,
        ),
        (
            "default matrix, 2 shards of one thread each, side by side",
            &["--no-plots", "--jobs", "1"],
            2,
        ),
        (
            "default matrix, 4 shards of one thread each, side by side",
            &["--no-plots", "--jobs", "1"],
            4,
        ),
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut cells = vec![0; cases.len()];
    for _ in 0..runs.max(1) {
        for (i, (_, args, shards)) in cases.iter().enumerate() {
            let started = Instant::now();
            let outs: Vec<PathBuf> = if *shards == 0 {
                vec![dir.join(format!("case{i}"))]
            } else {
                (1..=*shards)
                    .map(|s| dir.join(format!("case{i}-{s}")))
                    .collect()
            };
            let children = outs
                .iter()
                .enumerate()
                .map(|(s, out)| {
                    let mut c = Command::new(&exe);
                    c.arg("compare").args(*args).arg("--out").arg(out);
                    if *shards > 0 {
                        c.arg("--shard").arg(format!("{}/{shards}", s + 1));
                    }
                    c.stdout(Stdio::null()).spawn()
                })
                .collect::<std::io::Result<Vec<_>>>()?;
            for mut child in children {
                let status = child.wait()?;
                anyhow::ensure!(status.success(), "teleop compare {args:?} failed: {status}");
            }
            times[i].push(started.elapsed().as_secs_f64());
            cells[i] = 0;
            for out in &outs {
                cells[i] +=
                    runfolder::files::read_csv::<serde::de::IgnoredAny>(&out.join("compare.csv"))?
                        .len();
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut md = String::from("## 8. `teleop compare`\n\n");
    let _ = writeln!(md, "Goal: the default matrix without `--tune` ({} runs, each an offline sampled run as long as its link needs) in at most 15 s on this machine's 2 cores. The whole `teleop compare` process (for the shards: all of them, started together), {} runs of each case, interleaved:\n", cells[0], runs.max(1));
    let _ = writeln!(
        md,
        "| case | cells | wall time, median [min, max] | cells per second |"
    );
    let _ = writeln!(md, "|---|---|---|---|");
    for (((name, _, _), t), n) in cases.iter().zip(times.iter_mut()).zip(&cells) {
        let s = spread(t);
        let _ = writeln!(
            md,
            "| {name} | {n} | {:.2} s [{:.2}, {:.2}] | {:.0} |",
            s.p50,
            s.min_value,
            s.max,
            *n as f64 / s.p50
        );
    }
    let _ = writeln!(md, "\nCommand: `teleop bench compare [--runs N]`.");
    Ok(md)
}
