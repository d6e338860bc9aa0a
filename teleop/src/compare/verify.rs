//! `--verify K`: K cells, chosen by `--verify-seed`, rerun as three processes in lockstep
//! (`teleop run --clock lockstep`, real Zenoh sessions on loopback) next to `teleop sim
//! --delay-model sampled` of the same scenario file. A cell passes if the two
//! `trajectory.csv` are byte-identical and the lockstep run's figures make exactly the
//! matrix's row (wall time aside).

use super::cells::{Cell, Row};
use anyhow::{bail, Context, Result};
use runfolder::scenario::LoadedScenario;
use runfolder::summary::RunSummary;
use std::path::Path;
use std::process::Command;

/// Verify `k` of `cells` (whose rows are `rows`, in the same order) under `out/verify/`.
pub fn run(cells: &[Cell], rows: &[Row], k: usize, seed: u64, out: &Path) -> Result<()> {
    let chosen = choose(cells.len(), k, seed);
    let exe = std::env::current_exe().context("finding the teleop binary")?;
    let mut failed = Vec::new();
    for &i in &chosen {
        let (cell, row) = (&cells[i], &rows[i]);
        let dir = out.join("verify").join(cell.id().replace('/', "-"));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let loaded = LoadedScenario::new(cell.scenario.clone(), cell.id());
        let scenario = dir.join("scenario.toml");
        runfolder::files::write_atomic(&scenario, loaded.resolved_toml.as_bytes())?;
        let (sim, lockstep) = (dir.join("sim"), dir.join("lockstep"));
        for (what, args) in [
            ("sim", vec!["sim", "--delay-model", "sampled"]),
            ("lockstep", vec!["run", "--clock", "lockstep"]),
        ] {
            let to = if what == "sim" { &sim } else { &lockstep };
            let status = Command::new(&exe)
                .args(&args)
                .arg("--scenario")
                .arg(&scenario)
                .arg("--out")
                .arg(to)
                .arg("--no-plots")
                .stdout(std::process::Stdio::null())
                .status()
                .with_context(|| format!("starting teleop {what}"))?;
            if !status.success() {
                bail!("verify {}: teleop {what} failed ({status})", cell.id());
            }
        }
        let same_rows = std::fs::read(sim.join("trajectory.csv"))?
            == std::fs::read(lockstep.join("trajectory.csv"))?;
        let summary: RunSummary = runfolder::files::read_json(&lockstep.join("summary.json"))?;
        let lockstep_row = Row::new(cell, Some(&summary.metrics), 0.0);
        let same_figures = lockstep_row.figures() == row.figures();
        println!(
            "  verify {}: trajectory.csv {}, figures {}",
            cell.id(),
            if same_rows {
                "byte-identical"
            } else {
                "DIFFERS"
            },
            if same_figures {
                "equal to its compare.csv row"
            } else {
                "DIFFER from its compare.csv row"
            }
        );
        if !(same_rows && same_figures) {
            failed.push(cell.id());
        }
    }
    if !failed.is_empty() {
        bail!(
            "verify: {} of {} cells differ from their lockstep runs: {} (folders in {})",
            failed.len(),
            chosen.len(),
            failed.join(", "),
            out.join("verify").display()
        );
    }
    println!(
        "  verify: {} cells rerun as three processes in lockstep, every one byte-identical",
        chosen.len()
    );
    Ok(())
}

/// `k` distinct indices below `n`, chosen by `seed` (a Fisher-Yates shuffle driven by
/// splitmix64: a dozen lines, not worth a dependency for choosing a few cells).
pub fn choose(n: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let mut idx: Vec<usize> = (0..n).collect();
    let k = k.min(n);
    for i in 0..k {
        let j = i + (next() % (n - i) as u64) as usize;
        idx.swap(i, j);
    }
    let mut chosen = idx[..k].to_vec();
    chosen.sort_unstable();
    chosen
}
