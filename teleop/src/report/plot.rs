//! A small plotting engine over plotters: a figure is a title and panels stacked vertically,
//! a panel holds series. Text is drawn with an embedded font (DejaVu Sans, see
//! `assets/DejaVuSans-LICENSE.txt`) through plotters' `ab_glyph` feature, so a machine without
//! font packages renders the same figures.

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

pub(super) const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

pub(super) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .unwrap_or_else(|_| panic!("the embedded font is a valid TrueType font"));
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// A 2 px line.
    Line,
    /// A 1 px line.
    Thin,
    /// Small dots (dense samples).
    Points,
    /// Large dots (grid points).
    BigPoints,
    /// Histogram bars.
    Bars,
}

/// One series of a panel.
pub struct Series {
    pub(super) name: String,
    pub(super) color: RGBColor,
    pub(super) kind: Kind,
    /// Points; for bars, `(x_left, height)` with the bar width in `bar_width`.
    pub(super) points: Vec<(f64, f64)>,
    pub(super) bar_width: f64,
}

impl Series {
    /// A series of points drawn as `kind`.
    pub fn new(name: &str, color: RGBColor, kind: Kind, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.to_string(),
            color,
            kind,
            points,
            bar_width: 0.0,
        }
    }
}

/// One chart of a figure.
pub struct Panel {
    pub(super) caption: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) series: Vec<Series>,
}

impl Panel {
    /// A panel with its axes.
    pub fn new(caption: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> Panel {
        Panel {
            caption: caption.to_string(),
            x_label: x_label.to_string(),
            y_label: y_label.to_string(),
            series,
        }
    }
}

/// One figure: a title and panels stacked vertically.
pub struct Figure {
    /// File stem in `plots/`.
    pub name: String,
    pub(super) title: String,
    pub(super) panels: Vec<Panel>,
}

impl Figure {
    /// A figure named `name` (the file stem).
    pub fn new(name: &str, title: String, panels: Vec<Panel>) -> Figure {
        Figure {
            name: name.to_string(),
            title,
            panels,
        }
    }
}

pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
pub const GREY: RGBColor = RGBColor(90, 90, 90);

pub(super) fn line(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.to_string(),
        color,
        kind: Kind::Line,
        points,
        bar_width: 0.0,
    }
}

pub(super) fn with_kind(mut s: Series, kind: Kind) -> Series {
    s.kind = kind;
    s
}

pub(super) fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for &(x, y) in &s.points {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let xr = if s.kind == Kind::Bars {
                x + s.bar_width
            } else {
                x
            };
            x0 = x0.min(x);
            x1 = x1.max(xr);
            let (ya, yb) = if s.kind == Kind::Bars {
                (0.0, y)
            } else {
                (y, y)
            };
            y0 = y0.min(ya);
            y1 = y1.max(yb);
        }
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        if b - a < 1e-12 {
            let d = if a.abs() > 1e-12 { a.abs() * 0.1 } else { 1.0 };
            (a - d, b + d)
        } else {
            let d = (b - a) * 0.05;
            (a - d, b + d)
        }
    };
    let (y0, y1) = pad(y0, y1);
    let (x0, x1) = if x1 - x0 < 1e-12 {
        pad(x0, x1)
    } else {
        (x0, x1)
    };
    (x0, x1, y0, y1)
}

pub(super) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(&fig.title, (FONT, 22)).map_err(plot_err)?;
    let areas = root.split_evenly((fig.panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        let (x0, x1, y0, y1) = bounds(&panel.series);
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .caption(&panel.caption, (FONT, 17))
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(plot_err)?;
        for s in &panel.series {
            let color = s.color;
            let legend_style = color.stroke_width(3);
            let drawn = match s.kind {
                Kind::Line | Kind::Thin => chart
                    .draw_series(LineSeries::new(
                        s.points
                            .iter()
                            .copied()
                            .filter(|p| p.0.is_finite() && p.1.is_finite()),
                        color.stroke_width(if s.kind == Kind::Line { 2 } else { 1 }),
                    ))
                    .map_err(plot_err)?,
                Kind::Points | Kind::BigPoints => {
                    let r = if s.kind == Kind::Points { 1 } else { 5 };
                    chart
                        .draw_series(
                            s.points
                                .iter()
                                .filter(|p| p.0.is_finite() && p.1.is_finite())
                                .map(move |&p| Circle::new(p, r, color.filled())),
                        )
                        .map_err(plot_err)?
                }
                Kind::Bars => chart
                    .draw_series(s.points.iter().map(|&(x, h)| {
                        Rectangle::new([(x, 0.0), (x + s.bar_width, h)], color.mix(0.6).filled())
                    }))
                    .map_err(plot_err)?,
            };
            drawn
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], legend_style));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Size of a figure with `panels` panels, px.
pub(super) fn size(panels: usize) -> (u32, u32) {
    (1100, 120 + 330 * panels.max(1) as u32)
}

/// Write `fig` as `dir/<name>.png` and `dir/<name>.svg`.
pub fn write_figure(dir: &Path, fig: &Figure) -> Result<[PathBuf; 2]> {
    register_font();
    let png = dir.join(format!("{}.png", fig.name));
    let svg = dir.join(format!("{}.svg", fig.name));
    let wh = size(fig.panels.len());
    draw(BitMapBackend::new(&png, wh).into_drawing_area(), fig)
        .with_context(|| format!("rendering {}", png.display()))?;
    draw(SVGBackend::new(&svg, wh).into_drawing_area(), fig)
        .with_context(|| format!("rendering {}", svg.display()))?;
    Ok([png, svg])
}
