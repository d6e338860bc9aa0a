//! `teleop report DIR`: the figures of a run folder (from `teleop sim` or `teleop run`), as PNG
//! and SVG in `DIR/plots/`.
//!
//! - `plot`: a small plotting engine over plotters (figures of stacked panels, series);
//! - `load`: reading a run folder, every file checked at the edge;
//! - `figures`: the catalogue, which figures a run folder gets;
//! - `heatmap`: a table of numbers as coloured cells (`teleop compare`).

mod figures;
mod heatmap;
mod load;
mod plot;

pub use heatmap::{write_heatmap, HeatMap};

pub use plot::{write_figure, Figure, Kind, Panel, Series, BLUE, GREEN, GREY, ORANGE, RED};

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// Arguments of `teleop report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A run folder written by `teleop sim` or `teleop run`.
    pub dir: PathBuf,
}

pub fn run(args: ReportArgs) -> Result<()> {
    let written = render(&args.dir)?;
    println!(
        "wrote {} figures to {}",
        written.len(),
        args.dir.join("plots").display()
    );
    Ok(())
}

/// Render every figure of the run folder `dir` into `dir/plots/`.
pub fn render(dir: &Path) -> Result<Vec<PathBuf>> {
    let d = load::load(dir)?;
    let figs = figures::figures(&d)?;
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    // Each figure is drawn and encoded on its own (PNG encoding is most of a figure's time),
    // so the cores take figures off one list until it is empty; the result keeps the
    // catalogue's order.
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(figs.len());
    let drawn = crate::par::map(&figs, workers, |f| write_figure(&plots, f));
    let mut out = Vec::new();
    for d in drawn {
        out.extend(d?);
    }
    Ok(out)
}
