//! `--tune`'s landscapes in REPORT.md: for each law, on one short and one long link of the
//! matrix, the objective over the first box's 5 x 5 grid of its two searched gains (free-motion
//! RMS error, mm; blank where the point was refused: not at rest, or the master slower
//! than `common::compare::MIN_INPUT_SPEED_M_S` under the hand), the cell nearest the optimum marked.

use super::tune::Tuned;
use super::{Axes, GainTable};
use crate::report::{self, HeatMap};
use anyhow::Result;
use common::compare::{law_name, LinkClass};
use std::fmt::Write as _;
use std::path::Path;

/// The landscapes' section and figures, if the gains were tuned.
pub fn write(plots: &Path, out: &mut String, axes: &Axes, gains: &GainTable) -> Result<()> {
    if gains.values().all(|(_, t)| t.is_none()) {
        return Ok(());
    }
    let short = axes.links.iter().find(|l| l.class() != LinkClass::Long);
    let long = axes.links.iter().find(|l| l.class() == LinkClass::Long);
    out.push_str("\n## Landscapes\n\nThe objective `--tune` minimised (free-motion RMS tracking error, mm) over the first box's 5 x 5 grid of each law's two searched gains, as factors of their defaults (blank: refused, the arms not at rest or the master slower than `common::compare::MIN_INPUT_SPEED_M_S` under the hand); `x` marks the grid cell nearest the optimum (after the refinements, and the widening if there was one).\n\n");
    for &law in &axes.laws {
        for link in [short, long].into_iter().flatten() {
            let key = (law_name(law).to_string(), link.name.clone());
            let Some((_, Some(t))) = gains.get(&key) else {
                continue;
            };
            let name = format!("landscape-{}-{}", key.0, key.1);
            report::write_heatmap(plots, &heatmap(&name, &key.0, &key.1, t))?;
            let o = &t.optimum;
            let [a, b] = t.axes.names();
            let _ = writeln!(
                out,
                "- `{}` on `{}`: optimum {a} x{:.3}, {b} x{:.3}, {:.2} mm{}{} ({} points).\n\n  ![{name}](plots/{name}.png)\n",
                key.0,
                key.1,
                o.x_log2[0].exp2(),
                o.x_log2[1].exp2(),
                o.value * 1e3,
                if o.widened { ", box widened once" } else { "" },
                if o.at_bound { ", at the bound" } else { ", interior" },
                o.evaluations
            );
        }
    }
    Ok(())
}

/// The first 25 points (the first box's grid, in the search's order: the first axis outer).
fn heatmap(name: &str, law: &str, link: &str, t: &Tuned) -> HeatMap {
    let grid = &t.landscape[..t.landscape.len().min(25)];
    let factor = |l2: f64| report_factor(l2.exp2());
    let xs: Vec<f64> = grid.iter().step_by(5).map(|p| p.0[0]).collect();
    let ys: Vec<f64> = grid.iter().take(5).map(|p| p.0[1]).collect();
    let nearest = |v: f64, of: &[f64]| {
        (0..of.len())
            .min_by(|&i, &j| (of[i] - v).abs().total_cmp(&(of[j] - v).abs()))
            .unwrap_or(0)
    };
    let (oi, oj) = (
        nearest(t.optimum.x_log2[0], &xs),
        nearest(t.optimum.x_log2[1], &ys),
    );
    let [a, b] = t.axes.names();
    // Rows top to bottom: the second axis from high to low; columns: the first axis.
    let mut values = Vec::new();
    let mut marked = Vec::new();
    for j in (0..ys.len()).rev() {
        values.push(
            (0..xs.len())
                .map(|i| grid.get(i * 5 + j).and_then(|p| p.1).map(|v| v * 1e3))
                .collect(),
        );
        marked.push((0..xs.len()).map(|i| (i, j) == (oi, oj)).collect());
    }
    HeatMap {
        name: name.into(),
        title: format!("{law} on {link}: free-motion RMS error (mm) over {a} and {b}"),
        legend: format!("{a} (factor of the default); rows: {b}"),
        rows: ys.iter().rev().map(|&y| factor(y)).collect(),
        cols: xs.iter().map(|&x| factor(x)).collect(),
        values,
        marked,
        log: true,
        decimals: 1,
    }
}

/// A scale factor as a label: `x0.125`, `x2.83`.
fn report_factor(f: f64) -> String {
    let s = format!("{f:.3}");
    format!("x{}", s.trim_end_matches('0').trim_end_matches('.'))
}
