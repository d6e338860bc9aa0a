//! The figure catalogue: which figures a run folder gets, and what each one shows.

use super::load::{read_channel, RunData};
use super::plot::*;
use anyhow::Result;
use common::scenario::GravityMode;
use common::sim::TrajectoryRow;
use runfolder::channel::ChannelRecord;

/// `<name>: <what> (<setup>, <offline|distributed>, <model> delays; link <link>)`: the
/// plotting engine wraps it to the figure's width.
fn title(d: &RunData, what: &str) -> String {
    let sc = &d.scenario;
    format!(
        "{}: {what} ({}, {}, {} delays; link {})",
        sc.name,
        sc.setup_description(),
        if d.kind == "run" {
            "distributed"
        } else {
            "offline"
        },
        d.delay_model,
        sc.link_description()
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
pub(super) fn figures(d: &RunData) -> Result<Vec<Figure>> {
    let mut figs = vec![positions_figure(d), tracking_figure(d)];
    figs.extend(delay_figures(d)?);
    figs.push(operator_figure(d));
    figs.extend(hand_figure(d));
    if !d.scenario.environment.is_empty() {
        figs.extend(contact_figures(d));
    }
    figs.extend(estimates_figure(d));
    if d.kind == "run" {
        figs.extend(lateness_figure(d));
    }
    Ok(figs)
}

/// Figures 3-8: both arms' positions, coordinate by coordinate.
fn positions_figure(d: &RunData) -> Figure {
    let r = &d.rows;
    Figure {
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
    }
}

/// The tracking error and the delayed error the master feels.
fn tracking_figure(d: &RunData) -> Figure {
    let r = &d.rows;
    Figure {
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
    }
}

/// Figure 1 (the delays, nominal and, with `channel.csv`, applied), the realised jitter, and
/// the emulator's schedule errors (a real-time run).
fn delay_figures(d: &RunData) -> Result<Vec<Figure>> {
    let r = &d.rows;
    let mut figs = Vec::new();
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
    Ok(figs)
}

/// Figure 2: the operator's force.
fn operator_figure(d: &RunData) -> Figure {
    let r = &d.rows;
    Figure {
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
    }
}

/// A person's session (`[operator] kind = "recorded"`, what a live run's folder holds): the
/// hand's target against the master's and the slave's positions, coordinate by coordinate.
fn hand_figure(d: &RunData) -> Option<Figure> {
    let common::hand::Hand::Recorded(events) = &d.scenario.hand else {
        return None;
    };
    let common::operator::Operator::Impedance {
        center_m: start, ..
    } = d.scenario.operator
    else {
        return None;
    };
    let end_s = d.scenario.duration_s;
    let target = |k: usize| -> Vec<(f64, f64)> {
        // A step line: the target holds from its tick to the next.
        let mut pts = vec![(0.0, start[k])];
        for &(tick, p) in events.iter() {
            let t = d.scenario.t_s(tick);
            pts.push((t, pts[pts.len() - 1].1));
            pts.push((t, p[k]));
        }
        pts.push((end_s, pts[pts.len() - 1].1));
        pts
    };
    let r = &d.rows;
    let coord = |k: usize| {
        panel(
            &format!("x{}", k + 1),
            "m",
            vec![
                line(&format!("target x{}", k + 1), GREY, target(k)),
                line(
                    &format!("master x{}", k + 1),
                    BLUE,
                    series_of(r, |r| r.x_m[k]),
                ),
                line(
                    &format!("slave x{}", k + 1),
                    RED,
                    series_of(r, |r| r.x_s[k]),
                ),
            ],
        )
    };
    Some(Figure {
        name: "operator_target".into(),
        title: title(
            d,
            &format!(
                "a person's session: {} target changes and the arms",
                events.len()
            ),
        ),
        panels: vec![coord(0), coord(1)],
    })
}

/// The adaptive sides' gravity estimates against the true `a`.
fn estimates_figure(d: &RunData) -> Option<Figure> {
    let r = &d.rows;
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
    (!est_panels.is_empty()).then(|| Figure {
        name: "estimates".into(),
        title: title(d, "gravity estimates"),
        panels: est_panels,
    })
}

/// A distributed run's tick lateness, from the arms' logs.
fn lateness_figure(d: &RunData) -> Option<Figure> {
    let mut s = Vec::new();
    for (side, color) in [("master", BLUE), ("slave", RED)] {
        let path = d.dir.join(format!("{side}.csv"));
        if let Ok(rows) = runfolder::files::read_csv::<runfolder::arm::ArmRow>(&path) {
            s.push(line(
                side,
                color,
                rows.iter().map(|r| (r.t_s, r.lateness_us)).collect(),
            ));
        }
    }
    (!s.is_empty()).then(|| Figure {
        name: "lateness".into(),
        title: title(d, "tick lateness"),
        panels: vec![panel(
            "lateness of the logged ticks (one every log step)",
            "lateness (us)",
            s,
        )],
    })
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
