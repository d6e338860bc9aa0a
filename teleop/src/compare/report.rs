//! `REPORT.md` of a comparison: per task a table of laws against links (median over seeds,
//! the spread, unstable cells marked), the heat maps, each law's tracking error on one link,
//! the gains each law used, the command, and a closing paragraph computed from the numbers.

use super::cells::Row;
use super::{Axes, GainTable};
use crate::report::{self, Figure, HeatMap, Kind, Panel, Series};
use anyhow::Result;
use common::compare::{law_name, Gains, Link, LinkClass};
use std::fmt::Write as _;
use std::path::Path;

/// A figure of the rows: its column, what it is (with the unit shown), the factor to that
/// unit, and how to read it from a row.
type Measure<'a> = (&'a str, &'a str, f64, &'a dyn Fn(&Row) -> Option<f64>);

/// From this many seeds on, a cell's spread is the 95 % bootstrap interval of its median
/// (`common::metrics::bootstrap`); below, the seeds' minimum and maximum.
pub const BOOTSTRAP_MIN_SEEDS: usize = 5;

/// The cells of one task, law and link.
struct Group<'a> {
    rows: Vec<&'a Row>,
    /// `task`, `law`, `link`: what the interval's resamples are seeded from.
    key: [&'a str; 3],
}

impl Group<'_> {
    /// How many seeds ended in each class that is not stable, in the order of the marks.
    fn not_stable(&self) -> Vec<(&'static str, usize)> {
        ["sustained", "growing", "too-short"]
            .into_iter()
            .map(|c| (c, self.rows.iter().filter(|r| r.motion == c).count()))
            .filter(|(_, n)| *n > 0)
            .collect()
    }
    /// Seeds that did not come to rest.
    fn unstable(&self) -> usize {
        self.rows.iter().filter(|r| !r.stable).count()
    }
    /// A figure's finite values over the seeds, in row order.
    fn values(&self, f: impl Fn(&Row) -> Option<f64>) -> Vec<f64> {
        self.rows
            .iter()
            .filter_map(|r| f(r))
            .filter(|x| x.is_finite())
            .collect()
    }

    /// The median of a figure over the seeds that have it and its spread: the 95 % bootstrap
    /// interval of the median from [`BOOTSTRAP_MIN_SEEDS`] seeds on (its resamples seeded
    /// from the cell and `what`, drawn from the values in row order), the minimum and maximum
    /// below.
    fn spread(&self, what: &str, f: impl Fn(&Row) -> Option<f64>) -> Option<(f64, f64, f64)> {
        let v = self.values(f);
        let (median, lo, hi) = median_min_max(v.clone())?;
        if v.len() < BOOTSTRAP_MIN_SEEDS {
            return Some((median, lo, hi));
        }
        let [task, law, link] = self.key;
        let seed = common::metrics::bootstrap::seed_of(&[task, law, link, what]);
        let (a, b) = common::metrics::bootstrap::median_interval(&v, seed)?;
        Some((median, a, b))
    }

    /// Median, min and max of a figure over the seeds that have it.
    fn stats(&self, f: impl Fn(&Row) -> Option<f64>) -> Option<(f64, f64, f64)> {
        median_min_max(self.values(f))
    }
}

/// Median, min and max of `v` (`None` if empty).
fn median_min_max(mut v: Vec<f64>) -> Option<(f64, f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let median = common::metrics::bootstrap::median(&mut v);
    Some((median, v[0], v[v.len() - 1]))
}

fn group<'a>(rows: &'a [Row], task: &'a str, law: &'a str, link: &'a str) -> Group<'a> {
    Group {
        rows: rows
            .iter()
            .filter(|r| r.task == task && r.law == law && r.link == link)
            .collect(),
        key: [task, law, link],
    }
}

/// What a table's brackets hold for `seeds` seeds.
fn spread_name(seeds: usize) -> &'static str {
    if seeds >= BOOTSTRAP_MIN_SEEDS {
        "median over seeds [95 % bootstrap interval of the median]"
    } else {
        "median over seeds [min, max]"
    }
}

/// A figure's table: laws down, links across; `scale` converts to the unit shown.
fn table(
    out: &mut String,
    axes: &Axes,
    rows: &[Row],
    task: &str,
    what: &str,
    scale: f64,
    f: &dyn Fn(&Row) -> Option<f64>,
) {
    let _ = writeln!(out, "\n{what}, {}; a mark `sustained k/n`, `growing k/n` or `too-short k/n` says k of the n seeds did not come to rest after the input: a limit cycle, a growing motion, or too little of the run after the input to tell (`stability.motion` of each cell's `summary.json`).\n", spread_name(axes.seeds.len()));
    let _ = write!(out, "| law |");
    for l in &axes.links {
        let _ = write!(out, " {} |", l.name);
    }
    let _ = write!(out, "\n|---|");
    for _ in &axes.links {
        let _ = write!(out, "---|");
    }
    out.push('\n');
    for &law in &axes.laws {
        let _ = write!(out, "| {} |", law_name(law));
        for l in &axes.links {
            let g = group(rows, task, law_name(law), &l.name);
            let cell = match g.spread(what, f) {
                Some((m, lo, hi)) if g.rows.len() > 1 => format!(
                    "{} [{}, {}]",
                    fmt(m * scale),
                    fmt(lo * scale),
                    fmt(hi * scale)
                ),
                Some((m, _, _)) => fmt(m * scale),
                None => "-".into(),
            };
            let mark: String = g
                .not_stable()
                .iter()
                .map(|(class, k)| format!(" **{class} {k}/{}**", g.rows.len()))
                .collect();
            let _ = write!(out, " {cell}{mark} |");
        }
        out.push('\n');
    }
}

/// Three significant figures, no exponent for the usual range.
fn fmt(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{v:.digits$}")
}

fn heatmap(
    axes: &Axes,
    rows: &[Row],
    task: &str,
    name: &str,
    title: &str,
    scale: f64,
    f: &dyn Fn(&Row) -> Option<f64>,
) -> HeatMap {
    let mut values = Vec::new();
    let mut marked = Vec::new();
    for &law in &axes.laws {
        let gs: Vec<Group> = axes
            .links
            .iter()
            .map(|l| group(rows, task, law_name(law), &l.name))
            .collect();
        values.push(gs.iter().map(|g| g.stats(f).map(|s| s.0 * scale)).collect());
        marked.push(gs.iter().map(|g| g.unstable() > 0).collect());
    }
    HeatMap {
        name: name.into(),
        title: title.into(),
        legend: "link (colour: log scale)".into(),
        rows: axes.laws.iter().map(|l| law_name(*l).to_string()).collect(),
        cols: axes.links.iter().map(|l| l.name.clone()).collect(),
        values,
        marked,
        log: true,
        decimals: 1,
    }
}

/// The link the curves are drawn on: the first long link, else the last.
fn curve_link(links: &[Link]) -> &Link {
    links
        .iter()
        .find(|l| l.class() == LinkClass::Long)
        .unwrap_or(&links[links.len() - 1])
}

/// `|x_m - x_s|` against time for each law on `link` (the `free` task, the first seed).
fn curves(axes: &Axes, gains: &GainTable, link: &Link) -> Result<Figure> {
    let free = ("free", common::compare::task("free").expect("built in"));
    let colors = [
        report::BLUE,
        report::ORANGE,
        report::GREEN,
        report::RED,
        report::GREY,
    ];
    let mut series = Vec::new();
    for (i, &law) in axes.laws.iter().enumerate() {
        let g = gains[&(law_name(law).to_string(), link.name.clone())].0;
        let cell = super::cells::Cell::new(law, link, free, axes.seeds[0], g, &axes.sets)?;
        let pts = match common::sim::simulate(&cell.scenario, common::sim::DelayModel::Sampled) {
            Ok(out) => out
                .rows
                .iter()
                .map(|r| (r.t_s, (r.x_m - r.x_s).norm()))
                .collect(),
            Err(_) => Vec::new(),
        };
        series.push(Series::new(
            law_name(law),
            colors[i % colors.len()],
            Kind::Line,
            pts,
        ));
    }
    Ok(Figure::new(
        "tracking-curves",
        format!(
            "free motion on {} (round trip up to {:.2} s): tracking error of each law, seed {}",
            link.name, link.round_trip_s, axes.seeds[0]
        ),
        vec![Panel::new("|x_m - x_s|", "t (s)", "m", series)],
    ))
}

/// Which law wins where, and where each one breaks: computed from the table.
fn findings(out: &mut String, axes: &Axes, rows: &[Row]) {
    out.push_str("\n## What the numbers say\n\n");
    for (task, _) in &axes.tasks {
        let mut wins: Vec<(String, Vec<String>)> = Vec::new();
        for l in &axes.links {
            // The laws that came to rest on every seed, by median tracking error.
            let mut ranked: Vec<(&str, (f64, f64, f64))> = axes
                .laws
                .iter()
                .filter_map(|&law| {
                    let g = group(rows, task, law_name(law), &l.name);
                    (g.unstable() == 0)
                        .then(|| {
                            g.spread(RMS_WHAT, |r| r.rms_tracking_m)
                                .map(|s| (law_name(law), s))
                        })
                        .flatten()
                })
                .collect();
            ranked.sort_by(|a, b| a.1 .0.total_cmp(&b.1 .0));
            let name = match ranked.as_slice() {
                [] => "no law".to_string(),
                // With intervals, a best whose interval meets the runner-up's wins nothing.
                [best, next, ..]
                    if axes.seeds.len() >= BOOTSTRAP_MIN_SEEDS && next.1 .1 <= best.1 .2 =>
                {
                    format!("no winner (`{}` and `{}` overlap)", best.0, next.0)
                }
                [best, ..] => format!("`{}`", best.0),
            };
            match wins.iter_mut().find(|w| w.0 == name) {
                Some(w) => w.1.push(l.name.clone()),
                None => wins.push((name, vec![l.name.clone()])),
            }
        }
        let parts: Vec<String> = wins
            .iter()
            .map(|(law, links)| format!("{law} on {}", links.join(", ")))
            .collect();
        let _ = write!(
            out,
            "- **{task}**: the least tracking error among the laws at rest or settling after the input on every seed: {}.",
            parts.join("; ")
        );
        let mut broke = Vec::new();
        for &law in &axes.laws {
            let bad: Vec<String> = axes
                .links
                .iter()
                .filter(|l| group(rows, task, law_name(law), &l.name).unstable() > 0)
                .map(|l| l.name.clone())
                .collect();
            if !bad.is_empty() {
                broke.push(format!("`{}` on {}", law_name(law), bad.join(", ")));
            }
        }
        if broke.is_empty() {
            out.push_str(" Every law came to rest (or was settling) on every link.\n");
        } else {
            let _ = writeln!(
                out,
                " Did not come to rest (sustained, growing or too short): {}.",
                broke.join("; ")
            );
        }
    }
}

/// Write `REPORT.md` and its figures into `dir`.
#[allow(clippy::too_many_arguments)]
pub fn write(
    dir: &Path,
    axes: &Axes,
    gains: &GainTable,
    rows: &[Row],
    command: &str,
    no_plots: bool,
) -> Result<()> {
    let mut out = String::new();
    let _ = writeln!(out, "# Coupling laws compared\n\nCommand: `{command}` ({} cells; each cell's wall time is in `timing.csv`, so that this report and `compare.csv` are byte for byte the same however the matrix ran, on one machine or in shards). Every cell is an offline sampled run, the model a distributed lockstep run equals byte for byte; `teleop compare --cell LAW/LINK/TASK/SEED --out DIR` writes any cell's run folder. Figures: `compare.csv` (one row per cell).", rows.len());
    task_sections(&mut out, axes, rows);
    gains_section(&mut out, axes, gains);
    findings(&mut out, axes, rows);
    if !no_plots {
        figures(dir, &mut out, axes, gains, rows)?;
    }
    runfolder::files::write_atomic(&dir.join("REPORT.md"), out.as_bytes())
}

/// The tracking table's title (and what its intervals are seeded from).
const RMS_WHAT: &str = "RMS tracking error `|x_m - x_s|` (mm)";

/// Per task, the tables of its figures.
fn task_sections(out: &mut String, axes: &Axes, rows: &[Row]) {
    let figures: &[Measure] = &[
        ("rms_tracking_m", RMS_WHAT, 1e3, &|r: &Row| r.rms_tracking_m),
        (
            "max_error_m",
            "largest `|x_m - x_s|` (mm)",
            1e3,
            &|r: &Row| r.max_error_m,
        ),
    ];
    for (task, _) in &axes.tasks {
        let _ = writeln!(out, "\n## Task `{task}`");
        for (_, what, scale, f) in figures {
            table(out, axes, rows, task, what, *scale, *f);
        }
        match *task {
            "contact" => {
                table(out, axes, rows, task, "displayed stiffness, `F_h` against the master's depth past the wall (N/m; the wall: 10000)", 1.0, &|r| r.displayed_stiffness_n_m);
                table(
                    out,
                    axes,
                    rows,
                    task,
                    "peak contact force `|F_e|` (N)",
                    1.0,
                    &|r| r.peak_contact_force_n,
                );
                table(
                    out,
                    axes,
                    rows,
                    task,
                    "force tracking RMS `|F_m(t) - F_e(t - Ts)|` (N)",
                    1.0,
                    &|r| r.force_rms_n,
                );
            }
            _ => {
                table(
                    out,
                    axes,
                    rows,
                    task,
                    "drift, `|mean of x_m - x_s|` over the last second (mm)",
                    1e3,
                    &|r| r.drift_m,
                );
                table(
                    out,
                    axes,
                    rows,
                    task,
                    "the master's RMS speed under the hand, over the input (mm/s; `--tune` keeps it at `common::compare::MIN_INPUT_SPEED_M_S` or more)",
                    1e3,
                    &|r| r.input_speed_m_s,
                );
                table(
                    out,
                    axes,
                    rows,
                    task,
                    "time from the last input to both arms at rest (s; `-`: never)",
                    1.0,
                    &|r| r.settle_s,
                );
            }
        }
        table(
            out,
            axes,
            rows,
            task,
            "passivity margin: the most negative energy a port observed or the channel stored (J)",
            1.0,
            &|r| r.passivity_min_j,
        );
    }
}

/// The gains each law used on each link.
fn gains_section(out: &mut String, axes: &Axes, gains: &GainTable) {
    out.push_str("\n## Gains\n\nPer law and link, `Km Bm Ks Bs` (N/m, N s/m); then the law's own parameters where `--tune` set them; `tuned`: the optimum `--tune` found (each law's two main gains, `common::compare::TuneAxes`, searched from 1/8 to 8 times their defaults on a refined log grid, the box widened once if the best lay on a side; `at the bound`: it still did, so the optimum may lie beyond; the objective: free-motion RMS error among the runs that come to rest with the master moving at `common::compare::MIN_INPUT_SPEED_M_S` or more under the hand), else the documented default for the link's class (`common::compare::default_gains`).\n\n| law |");
    for l in &axes.links {
        let _ = write!(out, " {} ({}) |", l.name, l.class().name());
    }
    out.push_str("\n|---|");
    for _ in &axes.links {
        out.push_str("---|");
    }
    out.push('\n');
    for &law in &axes.laws {
        let _ = write!(out, "| {} |", law_name(law));
        for l in &axes.links {
            let (g, tuned) = &gains[&(law_name(law).to_string(), l.name.clone())];
            let _ = write!(
                out,
                " {} {} {} {}{}{} |",
                fmt(g.k_m),
                fmt(g.b_m),
                fmt(g.k_s),
                fmt(g.b_s),
                law_params(g),
                match tuned {
                    None => "",
                    Some(t) if t.optimum.at_bound => " tuned, at the bound",
                    Some(_) => " tuned",
                }
            );
        }
        out.push('\n');
    }
}

/// A law's own parameters where the gains set them (`--tune`): ` d 12.5`, ` b_w 3 lambda 0.1`.
fn law_params(g: &Gains) -> String {
    let mut s = String::new();
    for (name, v) in [
        ("d", g.law.d_n_s_m),
        ("b_w", g.law.b_w_n_s_m),
        ("lambda", g.law.lambda_1_s),
    ] {
        if let Some(v) = v {
            let _ = write!(s, ", {name} {}", fmt(v));
        }
    }
    s
}

/// The heat maps and the curves, into `dir/plots/`.
fn figures(
    dir: &Path,
    out: &mut String,
    axes: &Axes,
    gains: &GainTable,
    rows: &[Row],
) -> Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots)?;
    out.push_str("\n## Figures\n\n");
    for (task, _) in &axes.tasks {
        let name = format!("heatmap-tracking-{task}");
        report::write_heatmap(
            &plots,
            &heatmap(
                axes,
                rows,
                task,
                &name,
                &format!(
                    "{task}: RMS tracking error (mm), median over seeds; x = not at rest or settling on some seed"
                ),
                1e3,
                &|r| r.rms_tracking_m,
            ),
        )?;
        let _ = writeln!(out, "![{name}](plots/{name}.png)\n");
    }
    if axes.tasks.iter().any(|t| t.0 == "contact") {
        let name = "heatmap-displayed-stiffness";
        report::write_heatmap(
            &plots,
            &heatmap(
                axes,
                rows,
                "contact",
                name,
                "contact: displayed stiffness (N/m; the wall is 10000), median over seeds",
                1.0,
                &|r| r.displayed_stiffness_n_m,
            ),
        )?;
        let _ = writeln!(out, "![{name}](plots/{name}.png)\n");
    }
    if axes.tasks.iter().any(|t| t.0 == "free") {
        let fig = curves(axes, gains, curve_link(&axes.links))?;
        report::write_figure(&plots, &fig)?;
        out.push_str("![tracking-curves](plots/tracking-curves.png)\n");
    }
    super::landscape::write(&plots, out, axes, gains)
}
