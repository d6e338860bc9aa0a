//! A heat map: a table of numbers (rows x columns) drawn as coloured cells with their values
//! written in them, PNG and SVG, for `teleop compare`'s law x link tables. Empty cells are
//! grey; marked cells (unstable runs) are hatched with an `x` and named in the legend line.

use super::plot::{draw_title, plot_err, register_font, shorten, title_height, title_lines, FONT};
use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One heat map.
pub struct HeatMap {
    /// File stem.
    pub name: String,
    /// Title.
    pub title: String,
    /// What the colour shows, with its unit.
    pub legend: String,
    /// Row labels (top to bottom).
    pub rows: Vec<String>,
    /// Column labels (left to right).
    pub cols: Vec<String>,
    /// `values[row][col]`; `None` is drawn empty.
    pub values: Vec<Vec<Option<f64>>>,
    /// `marked[row][col]`: drawn with an `x` (unstable).
    pub marked: Vec<Vec<bool>>,
    /// Colour on a log scale.
    pub log: bool,
    /// Digits after the point in the cells.
    pub decimals: usize,
}

/// A heat map's title, px.
const HEATMAP_TITLE_PX: u32 = 20;

/// viridis at five points, interpolated.
fn color(f: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 5] = [
        (68, 1, 84),
        (59, 82, 139),
        (33, 145, 140),
        (94, 201, 98),
        (253, 231, 37),
    ];
    let f = f.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (f.floor() as usize).min(STOPS.len() - 2);
    let t = f - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    h: &HeatMap,
) -> Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    let (w, _) = root.dim_in_pixel();
    let root = draw_title(
        &root,
        &title_lines(&h.title, HEATMAP_TITLE_PX, w),
        HEATMAP_TITLE_PX,
    )?;
    let legend = shorten(&h.legend, 15, w.saturating_sub(130));
    let scale = |v: f64| if h.log { v.max(1e-300).log10() } else { v };
    let finite: Vec<f64> = h
        .values
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .map(scale)
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (nr, nc) = (h.rows.len(), h.cols.len());
    let (ncols, nrows) = (nc as i32, nr as i32);
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(90)
        // A segmented range `0..n` has n + 1 segments: the last index is the last cell.
        .build_cartesian_2d(
            (0..ncols - 1).into_segmented(),
            (0..nrows - 1).into_segmented(),
        )
        .map_err(plot_err)?;
    // Row 0 is drawn on top.
    let label = |labels: &[String], v: &SegmentValue<i32>, flip: bool| match v {
        SegmentValue::CenterOf(i) => {
            let i = if flip {
                labels.len() as i32 - 1 - i
            } else {
                *i
            };
            usize::try_from(i)
                .ok()
                .and_then(|i| labels.get(i))
                .cloned()
                .unwrap_or_default()
        }
        _ => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nc)
        .y_labels(nr)
        .x_label_formatter(&|v| label(&h.cols, v, false))
        .y_label_formatter(&|v| label(&h.rows, v, true))
        .x_desc(&legend)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(plot_err)?;
    for (r, row) in h.values.iter().enumerate() {
        let y = nrows - 1 - r as i32;
        for (c, v) in row.iter().enumerate() {
            let x = c as i32;
            let fill = match v {
                Some(v) if v.is_finite() => color((scale(*v) - lo) / span),
                _ => RGBColor(200, 200, 200),
            };
            let x0 = || SegmentValue::Exact(x);
            let x1 = || SegmentValue::Exact(x + 1);
            let y0 = || SegmentValue::Exact(y);
            let y1 = || SegmentValue::Exact(y + 1);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0(), y0()), (x1(), y1())],
                    fill.filled(),
                )))
                .map_err(plot_err)?;
            let marked = h
                .marked
                .get(r)
                .and_then(|m| m.get(c))
                .copied()
                .unwrap_or(false);
            if marked {
                chart
                    .draw_series([
                        PathElement::new(vec![(x0(), y0()), (x1(), y1())], RED.stroke_width(2)),
                        PathElement::new(vec![(x0(), y1()), (x1(), y0())], RED.stroke_width(2)),
                    ])
                    .map_err(plot_err)?;
            }
            let text = match v {
                Some(v) if v.is_finite() => format!("{v:.*}", h.decimals),
                _ => "-".to_string(),
            };
            let light = matches!(v, Some(v) if v.is_finite() && (scale(*v) - lo) / span < 0.6);
            let style = TextStyle::from((FONT, 15).into_font())
                .color(if light { &WHITE } else { &BLACK })
                .pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
            let at = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
            chart
                .draw_series(std::iter::once(Text::new(text, at, style)))
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Write `h` as `dir/<name>.png` and `dir/<name>.svg`.
pub fn write_heatmap(dir: &Path, h: &HeatMap) -> Result<[PathBuf; 2]> {
    register_font();
    let png = dir.join(format!("{}.png", h.name));
    let svg = dir.join(format!("{}.svg", h.name));
    let w = 160 + 130 * h.cols.len().max(1) as u32;
    let title = title_lines(&h.title, HEATMAP_TITLE_PX, w).len();
    let wh = (
        w,
        110 + title_height(title, HEATMAP_TITLE_PX) + 60 * h.rows.len().max(1) as u32,
    );
    draw(BitMapBackend::new(&png, wh).into_drawing_area(), h)
        .with_context(|| format!("rendering {}", png.display()))?;
    draw(SVGBackend::new(&svg, wh).into_drawing_area(), h)
        .with_context(|| format!("rendering {}", svg.display()))?;
    Ok([png, svg])
}
