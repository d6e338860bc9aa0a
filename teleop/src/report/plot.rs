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

/// A figure's title, px (a heat map's is [`HEATMAP_TITLE_PX`]).
pub(super) const TITLE_PX: u32 = 22;
/// A panel's caption, px.
const CAPTION_PX: u32 = 17;
/// An axis's description, px.
const AXIS_PX: u32 = 15;
/// Space kept free at each side of a line of text, px.
pub(super) const TEXT_MARGIN_PX: u32 = 16;
/// Most lines a title may take; a longer one ends in an ellipsis.
const MAX_TITLE_LINES: usize = 3;

/// The width of `text` drawn at `px` in the figures' font, px.
pub(super) fn text_width(text: &str, px: u32) -> u32 {
    register_font();
    (FONT, px as f64)
        .into_font()
        .box_size(text)
        .map_or(u32::MAX, |(w, _)| w)
}

/// `text` on one line no wider than `width_px` at `px`: cut at a character with an ellipsis
/// when it does not fit.
pub(super) fn shorten(text: &str, px: u32, width_px: u32) -> String {
    if text_width(text, px) <= width_px {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    // The longest prefix that fits with its ellipsis (binary search: width grows with length).
    let (mut lo, mut hi) = (0, chars.len());
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        let cut: String = chars[..mid]
            .iter()
            .collect::<String>()
            .trim_end()
            .to_string()
            + "…";
        if text_width(&cut, px) <= width_px {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    chars[..lo]
        .iter()
        .collect::<String>()
        .trim_end()
        .to_string()
        + "…"
}

/// `text` broken at spaces into at most `max_lines` lines no wider than `width_px` at `px`; a
/// word wider than a line, or the last line of a text that goes on, is shortened.
pub(super) fn wrap(text: &str, px: u32, width_px: u32, max_lines: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut current = String::new();
    for word in text.split_whitespace() {
        let candidate = if current.is_empty() {
            word.to_string()
        } else {
            format!("{current} {word}")
        };
        if current.is_empty() || text_width(&candidate, px) <= width_px {
            current = candidate;
        } else {
            lines.push(std::mem::take(&mut current));
            current = word.to_string();
        }
    }
    if !current.is_empty() || lines.is_empty() {
        lines.push(current);
    }
    if lines.len() > max_lines {
        let rest = lines[max_lines - 1..].join(" ");
        lines.truncate(max_lines - 1);
        lines.push(rest);
    }
    lines
        .into_iter()
        .map(|l| shorten(&l, px, width_px))
        .collect()
}

/// Distance between two title lines, px.
fn line_height(px: u32) -> u32 {
    px * 13 / 10
}

/// The height the title lines take at the top of a figure, px.
pub(super) fn title_height(lines: usize, px: u32) -> u32 {
    10 + line_height(px) * lines.max(1) as u32
}

/// The title of a figure `width_px` wide, as the lines it is drawn in.
pub(super) fn title_lines(title: &str, px: u32, width_px: u32) -> Vec<String> {
    wrap(
        title,
        px,
        width_px.saturating_sub(2 * TEXT_MARGIN_PX),
        MAX_TITLE_LINES,
    )
}

/// Draw `lines` centred at the top of `root`; the area below them is returned.
pub(super) fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lines: &[String],
    px: u32,
) -> Result<DrawingArea<DB, Shift>> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let (w, _) = root.dim_in_pixel();
    let (top, rest) = root.split_vertically(title_height(lines.len(), px));
    let style = TextStyle::from((FONT, px).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (i, line) in lines.iter().enumerate() {
        let y = 6 + (i as u32 * line_height(px)) as i32;
        top.draw(&Text::new(line.clone(), ((w / 2) as i32, y), style.clone()))
            .map_err(plot_err)?;
    }
    Ok(rest)
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    let (w, _) = root.dim_in_pixel();
    let root = draw_title(&root, &title_lines(&fig.title, TITLE_PX, w), TITLE_PX)?;
    let areas = root.split_evenly((fig.panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        let (x0, x1, y0, y1) = bounds(&panel.series);
        let (aw, ah) = area.dim_in_pixel();
        let caption = shorten(
            &panel.caption,
            CAPTION_PX,
            aw.saturating_sub(2 * TEXT_MARGIN_PX),
        );
        let x_desc = shorten(&panel.x_label, AXIS_PX, aw.saturating_sub(150));
        let y_desc = shorten(&panel.y_label, AXIS_PX, ah.saturating_sub(90));
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            // Room for the last tick label, centred on the right edge of the plot.
            .margin_right(32)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .caption(&caption, (FONT, CAPTION_PX))
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&x_desc)
            .y_desc(&y_desc)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, AXIS_PX))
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

/// Width of every figure, px.
const FIGURE_WIDTH_PX: u32 = 1100;

/// Size of `fig`, px: its panels and as many title lines as its title takes.
pub(super) fn size(fig: &Figure) -> (u32, u32) {
    let lines = title_lines(&fig.title, TITLE_PX, FIGURE_WIDTH_PX).len() as u32;
    let extra = lines.saturating_sub(1) * line_height(TITLE_PX);
    (
        FIGURE_WIDTH_PX,
        120 + extra + 330 * fig.panels.len().max(1) as u32,
    )
}

/// Write `fig` as `dir/<name>.png` and `dir/<name>.svg`.
pub fn write_figure(dir: &Path, fig: &Figure) -> Result<[PathBuf; 2]> {
    register_font();
    let png = dir.join(format!("{}.png", fig.name));
    let svg = dir.join(format!("{}.svg", fig.name));
    let wh = size(fig);
    draw(BitMapBackend::new(&png, wh).into_drawing_area(), fig)
        .with_context(|| format!("rendering {}", png.display()))?;
    draw(SVGBackend::new(&svg, wh).into_drawing_area(), fig)
        .with_context(|| format!("rendering {}", svg.display()))?;
    Ok([png, svg])
}
