//! `teleop report DIR`: the figures of a run folder (from `teleop sim` or `teleop run`), as PNG
//! and SVG in `DIR/plots/`. Text is drawn with an embedded font (DejaVu Sans, see
//! `assets/DejaVuSans-LICENSE.txt`) through plotters' `ab_glyph` feature, so a machine without
//! font packages renders the same figures.

use crate::trajectory;
use anyhow::{Context, Result};
use common::channel::ChannelRecord;
use common::scenario::{GravityMode, Scenario};
use common::sim::TrajectoryRow;
use net::exit::BadInput;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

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

fn register_font() {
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
    name: String,
    color: RGBColor,
    kind: Kind,
    /// Points; for bars, `(x_left, height)` with the bar width in `bar_width`.
    points: Vec<(f64, f64)>,
    bar_width: f64,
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
    caption: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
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
    title: String,
    panels: Vec<Panel>,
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

fn line(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.to_string(),
        color,
        kind: Kind::Line,
        points,
        bar_width: 0.0,
    }
}

fn with_kind(mut s: Series, kind: Kind) -> Series {
    s.kind = kind;
    s
}

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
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

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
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
fn size(panels: usize) -> (u32, u32) {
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

/// A run folder, loaded.
pub struct RunData {
    /// The resolved scenario.
    pub scenario: Scenario,
    /// `sim` or `run`.
    pub kind: String,
    /// Delay model name.
    pub delay_model: String,
    /// The trajectory.
    pub rows: Vec<TrajectoryRow>,
    /// The folder.
    pub dir: PathBuf,
}

fn bad(msg: String) -> anyhow::Error {
    BadInput(msg).into()
}

/// Load a run folder; a missing or corrupt folder is bad input.
pub fn load(dir: &Path) -> Result<RunData> {
    if !dir.is_dir() {
        return Err(bad(format!("{}: no such run folder", dir.display())));
    }
    let summary_path = dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path).map_err(|e| {
        bad(format!(
            "{}: {e} (not a complete run folder)",
            summary_path.display()
        ))
    })?;
    let summary: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("{}: not valid JSON: {e}", summary_path.display())))?;
    let scen_path = dir.join("scenario.toml");
    let scen_text = std::fs::read_to_string(&scen_path)
        .map_err(|e| bad(format!("{}: {e}", scen_path.display())))?;
    let scenario = Scenario::from_toml_str(&scen_text, &[])
        .map_err(|e| bad(format!("{}: {e}", scen_path.display())))?;
    let rows = trajectory::read(&dir.join("trajectory.csv")).map_err(|e| bad(format!("{e:#}")))?;
    if rows.is_empty() {
        return Err(bad(format!(
            "{}: no rows",
            dir.join("trajectory.csv").display()
        )));
    }
    let field = |k: &str| summary[k].as_str().unwrap_or("?").to_string();
    Ok(RunData {
        scenario,
        kind: field("kind"),
        delay_model: field("delay_model"),
        rows,
        dir: dir.to_path_buf(),
    })
}

fn title(d: &RunData, what: &str) -> String {
    let sc = &d.scenario;
    format!(
        "{}: {what} (slave gravity {}, g = {} m/s², {}, {} delays)",
        sc.name,
        sc.slave.gravity_mode.name(),
        sc.slave.arm.g_m_s2,
        if d.kind == "run" {
            "distributed"
        } else {
            "offline"
        },
        d.delay_model
    )
}

fn series_of(rows: &[TrajectoryRow], f: impl Fn(&TrajectoryRow) -> f64) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.t_s, f(r))).collect()
}

fn panel(caption: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        caption: caption.to_string(),
        x_label: "t (s)".into(),
        y_label: y_label.to_string(),
        series,
    }
}

/// The figures of a loaded run.
pub fn figures(d: &RunData) -> Result<Vec<Figure>> {
    let r = &d.rows;
    let mut figs = Vec::new();
    figs.push(Figure {
        name: "positions".into(),
        title: title(d, "positions in task space"),
        panels: vec![
            panel(
                "first coordinate",
                "x1 (m)",
                vec![
                    line("x_m1 (master)", BLUE, series_of(r, |r| r.x_m[0])),
                    line("x_s1 (slave)", RED, series_of(r, |r| r.x_s[0])),
                ],
            ),
            panel(
                "second coordinate",
                "x2 (m)",
                vec![
                    line("x_m2 (master)", BLUE, series_of(r, |r| r.x_m[1])),
                    line("x_s2 (slave)", RED, series_of(r, |r| r.x_s[1])),
                ],
            ),
        ],
    });
    figs.push(Figure {
        name: "tracking_error".into(),
        title: title(d, "tracking error"),
        panels: vec![panel(
            "error norms",
            "error (m)",
            vec![
                line(
                    "|x_m - x_s|",
                    PURPLE,
                    series_of(r, |r| (r.x_m - r.x_s).norm()),
                ),
                line(
                    "|x_m - x_s(t - Ts(t))| (what the master feels)",
                    GREEN,
                    series_of(r, |r| (r.x_m - r.x_s_at_master).norm()),
                ),
            ],
        )],
    });
    let mut delay_series = vec![
        line(
            "Tm(t) master to slave (nominal)",
            BLUE,
            series_of(r, |r| r.tm_s),
        ),
        line(
            "Ts(t) slave to master (nominal)",
            RED,
            series_of(r, |r| r.ts_s),
        ),
    ];
    let channel_csv = d.dir.join("channel.csv");
    let mut errors_us: Vec<f64> = Vec::new();
    if channel_csv.exists() {
        let records = read_channel(&channel_csv)?;
        for (dir, color) in [("master_to_slave", GREEN), ("slave_to_master", ORANGE)] {
            let pts: Vec<(f64, f64)> = records
                .iter()
                .filter(|c| c.direction == dir)
                .filter_map(|c| c.due_s.map(|due| (c.t_send_s, due - c.t_send_s)))
                .step_by(10)
                .collect();
            delay_series.push(with_kind(
                line(&format!("{dir}: applied (every 10th sample)"), color, pts),
                Kind::Points,
            ));
        }
        errors_us = records.iter().filter_map(|c| c.error_us).collect();
        figs.extend(jitter_figure(d, &records));
    }
    figs.push(Figure {
        name: "delays".into(),
        title: title(d, "time-varying delays (Figure 1)"),
        panels: vec![Panel {
            caption: "delay of a sample by its send time".into(),
            x_label: "t_send (s)".into(),
            y_label: "delay (s)".into(),
            series: delay_series,
        }],
    });
    if !errors_us.is_empty() {
        figs.push(histogram_figure(d, &errors_us));
    }
    figs.push(Figure {
        name: "operator_force".into(),
        title: title(d, "operator force F_h (Figure 2)"),
        panels: vec![panel(
            "operator force",
            "F_h (N)",
            vec![
                line("F_h1", BLUE, series_of(r, |r| r.f_h[0])),
                line("F_h2", RED, series_of(r, |r| r.f_h[1])),
            ],
        )],
    });
    if !d.scenario.environment.is_empty() {
        figs.extend(contact_figures(d));
    }
    let adaptive =
        |m: GravityMode| matches!(m, GravityMode::Adaptive | GravityMode::AdaptiveFiltered);
    let mut est_panels = Vec::new();
    for (side, cfg, pick) in [
        (
            "slave",
            &d.scenario.slave,
            (|r: &TrajectoryRow| r.a_hat_s) as fn(&TrajectoryRow) -> common::Vec2,
        ),
        ("master", &d.scenario.master, |r: &TrajectoryRow| r.a_hat_m),
    ] {
        if !adaptive(cfg.gravity_mode) {
            continue;
        }
        let a = cfg.arm.gravity_params();
        for i in 0..2 {
            let t_end = r.last().map(|r| r.t_s).unwrap_or(1.0);
            est_panels.push(panel(
                &format!(
                    "{side}: a_{} ({})",
                    i + 1,
                    if i == 0 { "g m2 l2" } else { "g l1 (m1 + m2)" }
                ),
                "N m",
                vec![
                    line(
                        &format!("a_hat_{}", i + 1),
                        BLUE,
                        series_of(r, |r| pick(r)[i]),
                    ),
                    with_kind(
                        line(
                            &format!("true a_{} = {:.3}", i + 1, a[i]),
                            GREY,
                            vec![(0.0, a[i]), (t_end, a[i])],
                        ),
                        Kind::Thin,
                    ),
                ],
            ));
        }
    }
    if !est_panels.is_empty() {
        figs.push(Figure {
            name: "estimates".into(),
            title: title(d, "gravity estimates"),
            panels: est_panels,
        });
    }
    if d.kind == "run" {
        let mut s = Vec::new();
        for (side, color) in [("master", BLUE), ("slave", RED)] {
            let path = d.dir.join(format!("{side}.csv"));
            if let Ok(rows) = net::files::read_csv::<net::arm_node::ArmRow>(&path) {
                s.push(line(
                    &format!("{side}"),
                    color,
                    rows.iter().map(|r| (r.t_s, r.lateness_us)).collect(),
                ));
            }
        }
        if !s.is_empty() {
            figs.push(Figure {
                name: "lateness".into(),
                title: title(d, "tick lateness"),
                panels: vec![panel(
                    "lateness of the logged ticks (one every log step)",
                    "lateness (us)",
                    s,
                )],
            });
        }
    }
    Ok(figs)
}

/// With walls: the paths in the plane with the walls drawn, and the contact force against the
/// force the operator feels.
fn contact_figures(d: &RunData) -> Vec<Figure> {
    let r = &d.rows;
    let walls = d.scenario.environment.walls();
    // Each wall as a segment across the slave's part of the plane.
    let (lo, hi) = r.iter().fold(
        (
            common::Vec2::repeat(f64::INFINITY),
            common::Vec2::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), row| (lo.inf(&row.x_s), hi.sup(&row.x_s)),
    );
    let centre = (lo + hi) * 0.5;
    let half = ((hi - lo).norm() * 0.5).max(0.2) + 0.1;
    let mut path = vec![
        line(
            "slave x_s",
            RED,
            r.iter().map(|r| (r.x_s[0], r.x_s[1])).collect(),
        ),
        with_kind(
            line(
                "master x_m",
                BLUE,
                r.iter().map(|r| (r.x_m[0], r.x_m[1])).collect(),
            ),
            Kind::Thin,
        ),
    ];
    for (i, w) in walls.iter().enumerate() {
        let tangent = common::Vec2::new(-w.normal[1], w.normal[0]);
        let foot = w.point_m + tangent * tangent.dot(&(centre - w.point_m));
        let (a, b) = (foot - tangent * half, foot + tangent * half);
        path.push(line(
            &format!(
                "wall {} (normal [{:.2}, {:.2}])",
                i + 1,
                w.normal[0],
                w.normal[1]
            ),
            GREY,
            vec![(a[0], a[1]), (b[0], b[1])],
        ));
    }
    let n = walls[0].normal;
    let ts = &d.scenario.ts;
    // F_e delayed by the return trip, on the logged grid (zero before t = 0).
    let fe_delayed: Vec<(f64, f64)> = r
        .iter()
        .map(|row| {
            let t = row.t_s - ts.delay_s(row.t_s);
            let i = r.partition_point(|x| x.t_s <= t);
            let fe = if t < 0.0 || i == 0 {
                common::Vec2::zeros()
            } else {
                r[i - 1].f_e
            };
            (row.t_s, fe.dot(&n))
        })
        .collect();
    vec![
        Figure {
            name: "contact_path".into(),
            title: title(d, "paths and walls"),
            panels: vec![Panel {
                caption: "end-effector paths in the plane".into(),
                x_label: "x1 (m)".into(),
                y_label: "x2 (m)".into(),
                series: path,
            }],
        },
        Figure {
            name: "contact_forces".into(),
            title: title(d, "contact force and what the operator feels"),
            panels: vec![
                panel(
                    &format!("along wall 1's normal [{:.2}, {:.2}]", n[0], n[1]),
                    "force (N)",
                    vec![
                        line(
                            "F_e . n (the wall on the slave)",
                            RED,
                            series_of(r, |r| r.f_e.dot(&n)),
                        ),
                        with_kind(
                            line(
                                "F_e(t - Ts(t)) . n (what the operator should feel)",
                                GREY,
                                fe_delayed,
                            ),
                            Kind::Thin,
                        ),
                        line(
                            "F_m . n (what the operator feels)",
                            BLUE,
                            series_of(r, |r| r.f_m.dot(&n)),
                        ),
                    ],
                ),
                panel(
                    "slave penetration into the walls",
                    "penetration (mm)",
                    vec![line(
                        "max over walls of (point - x_s) . n",
                        PURPLE,
                        series_of(r, |row| d.scenario.environment.penetration_m(row.x_s) * 1e3),
                    )],
                ),
            ],
        },
    ]
}

/// The realised jitter of each direction that has one, as a histogram, next to what its
/// configured distribution predicts for the same number of samples.
fn jitter_figure(d: &RunData, records: &[ChannelRecord]) -> Option<Figure> {
    let mut panels = Vec::new();
    for (name, from) in [
        ("master_to_slave", common::Side::Master),
        ("slave_to_master", common::Side::Slave),
    ] {
        let cfg = d.scenario.channel.direction(from);
        if cfg.jitter_s <= 0.0 {
            continue;
        }
        let j: Vec<f64> = records
            .iter()
            .filter(|r| r.direction == name && r.due_s.is_some())
            .map(|r| r.jitter_s)
            .collect();
        if j.is_empty() {
            continue;
        }
        let (lo, hi) = cfg.jitter_range_s();
        let bins = 50;
        let w = (hi - lo) / bins as f64;
        let mut counts = vec![0u64; bins];
        for v in &j {
            counts[(((v - lo) / w) as usize).min(bins - 1)] += 1;
        }
        let dist = cfg.jitter_distribution;
        let n = j.len() as f64;
        let expected: Vec<(f64, f64)> = (0..bins)
            .map(|i| {
                let (a, b) = (lo + i as f64 * w, lo + (i + 1) as f64 * w);
                let p = if i == bins - 1 {
                    1.0 - dist.cdf_left(a / cfg.jitter_s)
                } else {
                    dist.cdf_left(b / cfg.jitter_s) - dist.cdf_left(a / cfg.jitter_s)
                };
                (a * 1e3 + w * 5e2, n * p)
            })
            .collect();
        panels.push(Panel {
            caption: format!(
                "{name}: jitter of {} samples ({}, jitter_s = {} s, correlation {})",
                j.len(),
                dist.name(),
                cfg.jitter_s,
                cfg.jitter_correlation
            ),
            x_label: "jitter (ms)".into(),
            y_label: "samples".into(),
            series: vec![
                Series {
                    name: "realised".into(),
                    color: BLUE,
                    kind: Kind::Bars,
                    points: counts
                        .iter()
                        .enumerate()
                        .map(|(i, &c)| ((lo + i as f64 * w) * 1e3, c as f64))
                        .collect(),
                    bar_width: w * 1e3,
                },
                with_kind(line("configured distribution", RED, expected), Kind::Line),
            ],
        });
    }
    (!panels.is_empty()).then(|| Figure {
        name: "jitter".into(),
        title: title(d, "realised jitter against the configured distribution"),
        panels,
    })
}

fn histogram_figure(d: &RunData, errors_us: &[f64]) -> Figure {
    let mut v = errors_us.to_vec();
    v.sort_by(f64::total_cmp);
    // Clip the view at p99.9 so the body of the distribution is visible; say so in the caption.
    let hi = v[((v.len() as f64 * 0.995) as usize).min(v.len() - 1)].max(1.0);
    let lo = v[0].min(0.0);
    let bins = 60;
    let w = (hi - lo) / bins as f64;
    let mut counts = vec![0u64; bins];
    for &e in &v {
        if e <= hi {
            counts[(((e - lo) / w) as usize).min(bins - 1)] += 1;
        }
    }
    let pts = counts
        .iter()
        .enumerate()
        .map(|(i, &c)| (lo + i as f64 * w, c as f64))
        .collect();
    Figure {
        name: "delay_error".into(),
        title: title(d, "delay error of the channel emulator"),
        panels: vec![Panel {
            caption: format!(
                "published minus due time, both directions ({} samples; view clipped at p99.5 = {:.0} us, max {:.0} us)",
                v.len(),
                hi,
                v[v.len() - 1]
            ),
            x_label: "error (us)".into(),
            y_label: "samples".into(),
            series: vec![Series {
                name: "samples per bin".into(),
                color: PURPLE,
                kind: Kind::Bars,
                points: pts,
                bar_width: w,
            }],
        }],
    }
}

fn read_channel(path: &Path) -> Result<Vec<ChannelRecord>> {
    net::files::read_csv(path).map_err(|e| bad(format!("{e:#}")))
}

/// Render every figure of the run folder `dir` into `dir/plots/`.
pub fn render(dir: &Path) -> Result<Vec<PathBuf>> {
    let d = load(dir)?;
    let figs = figures(&d)?;
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let mut out = Vec::new();
    for f in &figs {
        out.extend(write_figure(&plots, f)?);
    }
    Ok(out)
}
