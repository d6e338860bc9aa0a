//! The cells on `jobs` threads: each row to `compare.csv` as soon as its cell finishes
//! (flushed, so the file is a valid table at every moment), a progress bar with the cells
//! done, their rate and the running count of unstable cells, and Ctrl-C: the workers stop
//! taking cells, the file is rewritten in matrix order with what finished.

use super::cells::{Cell, Row};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

/// What the pool did.
pub struct Outcome {
    /// The rows that finished, in matrix order.
    pub rows: Vec<Row>,
    /// Ctrl-C stopped it.
    pub interrupted: bool,
}

/// Run `cells` on `jobs` threads, writing `csv` as they finish.
pub fn run(cells: &[Cell], jobs: usize, csv: &Path) -> Result<Outcome> {
    let stop = Arc::new(AtomicBool::new(false));
    let mut hooks = Vec::new();
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        hooks.push(signal_hook::flag::register(sig, stop.clone())?);
    }
    let bar = progress_bar(cells.len(), "cells");
    let mut writer = runfolder::files::CsvWriter::<Row>::create(csv)?;
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, Row)>();
    let mut done: Vec<Option<Row>> = vec![None; cells.len()];
    let started = std::time::Instant::now();
    let written: Result<()> = std::thread::scope(|s| {
        for _ in 0..jobs.min(cells.len()).max(1) {
            let tx = tx.clone();
            let (next, stop) = (&next, &stop);
            s.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(cell) = cells.get(i) else { break };
                if tx.send((i, cell.run())).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        let mut unstable = 0;
        let mut n = 0;
        for (i, row) in rx {
            unstable += usize::from(!row.stable);
            n += 1;
            writer.write(&row)?;
            writer.flush()?;
            done[i] = Some(row);
            bar.set_position(n as u64);
            bar.set_message(format!(
                "{:.0} cells/s, {unstable} unstable",
                n as f64 / started.elapsed().as_secs_f64().max(1e-9)
            ));
        }
        Ok(())
    });
    bar.finish_and_clear();
    for h in hooks {
        signal_hook::low_level::unregister(h);
    }
    written?;
    let rows: Vec<Row> = done.into_iter().flatten().collect();
    write_rows(csv, &rows)?;
    Ok(Outcome {
        interrupted: stop.load(Ordering::Relaxed) && rows.len() < cells.len(),
        rows,
    })
}

/// `compare.csv` in the order of `rows` (matrix order), atomically, so the table a reader opens
/// is whole either way; and `timing.csv` beside it.
pub fn write_rows(csv: &Path, rows: &[Row]) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut w = csv::Writer::from_writer(&mut bytes);
        for r in rows {
            w.serialize(r)?;
        }
        w.flush()?;
    }
    runfolder::files::write_atomic(csv, &bytes)?;
    write_timing(csv, rows)
}

/// `timing.csv` beside `compare.csv`: each cell's wall time, the one figure that differs
/// between runs.
fn write_timing(csv: &Path, rows: &[Row]) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut w = csv::Writer::from_writer(&mut bytes);
        w.write_record(["law", "link", "task", "seed", "wall_ms"])?;
        for r in rows {
            w.write_record([
                r.law.clone(),
                r.link.clone(),
                r.task.clone(),
                r.seed.to_string(),
                format!("{:.3}", r.wall_ms),
            ])?;
        }
        w.flush()?;
    }
    runfolder::files::write_atomic(&csv.with_file_name("timing.csv"), &bytes)
}

/// A bar of `len` items named `what` on a terminal's stderr, hidden elsewhere (the
/// comparison's cells, the fault campaign's runs).
pub(crate) fn progress_bar(len: usize, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what}, {{elapsed}} {{msg}}"
        ))
        .expect("a valid template"),
    );
    bar
}
