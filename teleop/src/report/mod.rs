//! `teleop report DIR`: the figures of a run folder (from `teleop sim` or `teleop run`), as PNG
//! and SVG in `DIR/plots/`.
//!
//! - `plot`: a small plotting engine over plotters (figures of stacked panels, series);
//! - `load`: reading a run folder, every file checked at the edge;
//! - `figures`: the catalogue, which figures a run folder gets.

mod figures;
mod load;
mod plot;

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
    let mut out = Vec::new();
    for f in &figs {
        out.extend(write_figure(&plots, f)?);
    }
    Ok(out)
}
