//! `teleop sweep`: a grid of master gains (Km, Bm) run offline on all cores, classified as
//! empirically stable or not, next to the boundary of condition (11). The runs share one
//! parsed scenario; each point changes only `master.controller.k` and `.b`.

use crate::report::{self, Figure, Kind, Panel, Series};
use anyhow::{Context, Result};
use common::metrics::{speed_growth, StabilityCondition};

/// Below this peak speed the arms count as at rest, m/s.
const AT_REST_M_S: f64 = 1e-3;
use common::scenario::Scenario;
use common::sim::{simulate, DelayModel};
use runfolder::exit::BadInput;
use runfolder::scenario::ScenarioArgs;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `teleop sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Grid of the master position gain Km, N/m: `MIN:MAX:COUNT`, evenly spaced.
    #[arg(long, default_value = "10:2000:10")]
    pub km: String,
    /// Grid of the master damping Bm, N s/m: `MIN:MAX:COUNT`, evenly spaced.
    #[arg(long, default_value = "0.5:60:10")]
    pub bm: String,
    /// A run counts as stable if it stays finite and its speed envelope decays: the peak speed
    /// of either arm over the last 5 s is at most this fraction of the peak over the 5 s
    /// before (or the arms are at rest, below 1 mm/s).
    #[arg(long, default_value_t = 1.0)]
    pub max_growth: f64,
    /// ... and the peak speed of the last 5 s is below this, m/s (an arm whirling around its
    /// base at a steady speed is not what anyone means by stable teleoperation).
    #[arg(long, default_value_t = 1.0)]
    pub max_speed_m_s: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Do not render the figure.
    #[arg(long)]
    pub no_plots: bool,
}

/// The empirical stability test.
#[derive(Debug, Clone, Copy)]
pub struct Criterion {
    /// Largest accepted speed growth over the last 5 s.
    pub max_growth: f64,
    /// Largest accepted peak speed over the last 5 s, m/s.
    pub max_speed_m_s: f64,
}

impl Criterion {
    /// The defaults of `teleop sweep`.
    pub const DEFAULT: Criterion = Criterion {
        max_growth: 1.0,
        max_speed_m_s: 1.0,
    };

    /// The peak speed of the last 5 s, its growth over the 5 s before, and whether the run
    /// counts as stable.
    pub fn judge(&self, rows: &[common::sim::TrajectoryRow], duration_s: f64) -> (f64, f64, bool) {
        let (peak, growth) = speed_growth(rows, duration_s);
        let stable =
            peak < AT_REST_M_S || (growth <= self.max_growth && peak <= self.max_speed_m_s);
        (peak, growth, stable)
    }
}

/// One grid point's result: a `sweep.csv` row.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Point {
    /// Km, N/m.
    pub km: f64,
    /// Bm, N s/m.
    pub bm: f64,
    /// Condition (11) holds.
    pub condition_holds: bool,
    /// The run stayed finite.
    pub finite: bool,
    /// Peak speed over the last 5 s, m/s (NaN if not finite).
    pub peak_speed_last5s_m_s: f64,
    /// That peak over the peak of the 5 s before (NaN if not finite).
    pub speed_growth: f64,
    /// Empirically stable: finite, and decaying or at rest.
    pub stable: bool,
    /// RMS tracking error, m (NaN if not finite).
    pub rms_m: f64,
    /// RMS tracking error over the last 5 s, m.
    pub rms_last5s_m: f64,
}

fn grid(key: &str, spec: &str) -> Result<Vec<f64>> {
    let bad = |why: &str| BadInput(format!("--{key} {spec:?}: {why} (expected MIN:MAX:COUNT)"));
    let parts: Vec<&str> = spec.split(':').collect();
    if parts.len() != 3 {
        return Err(bad("three fields").into());
    }
    let lo: f64 = parts[0]
        .trim()
        .parse()
        .map_err(|_| bad("MIN is not a number"))?;
    let hi: f64 = parts[1]
        .trim()
        .parse()
        .map_err(|_| bad("MAX is not a number"))?;
    let n: usize = parts[2]
        .trim()
        .parse()
        .map_err(|_| bad("COUNT is not a whole number"))?;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) || n == 0 || n > 10_000 {
        return Err(bad("need 0 < MIN <= MAX and 1 <= COUNT <= 10000").into());
    }
    Ok((0..n)
        .map(|i| {
            if n == 1 {
                lo
            } else {
                lo + (hi - lo) * i as f64 / (n - 1) as f64
            }
        })
        .collect())
}

/// Run one grid point.
pub fn evaluate(base: &Scenario, km: f64, bm: f64, crit: Criterion) -> Point {
    let mut sc = base.clone();
    sc.master.controller.k = km;
    sc.master.controller.b = bm;
    let cond = StabilityCondition::of(&sc).holds;
    // The paper's continuous-delay model for its law, the sampled model for the others.
    match simulate(&sc, DelayModel::default_for(&sc)) {
        Ok(out) => {
            let (peak, growth, stable) = crit.judge(&out.rows, sc.duration_s);
            Point {
                km,
                bm,
                condition_holds: cond,
                finite: true,
                peak_speed_last5s_m_s: peak,
                speed_growth: growth,
                stable,
                rms_m: out.metrics.tracking.rms_m,
                rms_last5s_m: out.metrics.tracking.rms_last5s_m,
            }
        }
        Err(_) => Point {
            km,
            bm,
            condition_holds: cond,
            finite: false,
            peak_speed_last5s_m_s: f64::NAN,
            speed_growth: f64::NAN,
            stable: false,
            rms_m: f64::NAN,
            rms_last5s_m: f64::NAN,
        },
    }
}

/// Run the whole grid on `threads` threads, in the grid's order.
pub fn run_grid(
    base: &Scenario,
    kms: &[f64],
    bms: &[f64],
    crit: Criterion,
    threads: usize,
) -> Vec<Point> {
    let jobs: Vec<(f64, f64)> = bms
        .iter()
        .flat_map(|&b| kms.iter().map(move |&k| (k, b)))
        .collect();
    crate::par::map(&jobs, threads, |&(k, b)| evaluate(base, k, b, crit))
}

pub fn run(args: SweepArgs) -> Result<()> {
    let loaded = args.scenario.load()?;
    if loaded.scenario.hand != common::hand::Hand::Model {
        return Err(BadInput(
            "teleop sweep: operator.kind = \"live\" or \"recorded\" is one session, not a model to sweep".into(),
        )
        .into());
    }
    let kms = grid("km", &args.km)?;
    let bms = grid("bm", &args.bm)?;
    for (key, v) in [
        ("--max-growth", args.max_growth),
        ("--max-speed-m-s", args.max_speed_m_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(BadInput(format!("{key}: must be > 0, got {v}")).into());
        }
    }
    let crit = Criterion {
        max_growth: args.max_growth,
        max_speed_m_s: args.max_speed_m_s,
    };
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let started = Instant::now();
    let points = run_grid(&loaded.scenario, &kms, &bms, crit, threads);
    let wall = started.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join("scenario.toml"), &loaded.resolved_toml)?;
    let mut w = csv::Writer::from_path(args.out.join("sweep.csv"))?;
    for p in &points {
        w.serialize(p)?;
    }
    w.flush()?;
    let stable = points.iter().filter(|p| p.stable).count();
    let cond = points.iter().filter(|p| p.condition_holds).count();
    let cond_but_unstable = points
        .iter()
        .filter(|p| p.condition_holds && !p.stable)
        .count();
    println!(
        "{} points ({} Km x {} Bm) in {:.3} s on {threads} threads ({:.1} ms per run per thread)",
        points.len(),
        kms.len(),
        bms.len(),
        wall,
        wall * 1e3 * threads as f64 / points.len() as f64
    );
    println!(
        "  empirically stable: {stable}; condition (11) holds: {cond}; (11) holds but not stable: {cond_but_unstable}"
    );
    if !args.no_plots {
        let fig = stability_figure(&loaded.scenario, &points, &kms, &bms, crit);
        report::write_figure(&args.out, &fig)?;
    }
    println!("  wrote {}", args.out.display());
    Ok(())
}

/// The empirical stability region over the grid with the boundary of condition (11).
fn stability_figure(
    sc: &Scenario,
    points: &[Point],
    kms: &[f64],
    bms: &[f64],
    crit: Criterion,
) -> Figure {
    let ks = sc.slave.controller.k;
    let bs = sc.slave.controller.b;
    let (tm, ts) = (sc.tm.upper_bound_s(), sc.ts.upper_bound_s());
    let k_hi = kms.last().copied().unwrap_or(1.0);
    let b_hi = bms.last().copied().unwrap_or(1.0) * 1.05;
    let n = 200;
    // The boundary lines, drawn only inside the grid's Bm range.
    let curve = |f: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        (0..=n)
            .map(|i| {
                let k = k_hi * i as f64 / n as f64;
                (k, f(k))
            })
            .filter(|p| p.1 <= b_hi)
            .collect()
    };
    // (11): 2 Bm Bs > Km Ks (Tm^2 + Ts^2)  <=>  Bm > Km Ks (Tm^2 + Ts^2) / (2 Bs).
    let strong = curve(&|k| k * ks * (tm * tm + ts * ts) / (2.0 * bs));
    // The proof's (20) needs only 4 Bm Bs > Km Ks (Tm + Ts)^2.
    let weak = curve(&|k| k * ks * (tm + ts).powi(2) / (4.0 * bs));
    let pick = |f: &dyn Fn(&Point) -> bool| -> Vec<(f64, f64)> {
        points
            .iter()
            .filter(|p| f(p))
            .map(|p| (p.km, p.bm))
            .collect()
    };
    Figure::new(
        "stability",
        format!(
            "{}: empirical stability over master gains vs condition (11) (Ks = {ks}, Bs = {bs}, Tm_bar = {tm} s, Ts_bar = {ts} s)",
            sc.name
        ),
        vec![Panel::new(
            &format!(
                "stable = finite, peak speed of the last 5 s below {} m/s and at most {} x that of the 5 s before (or at rest)",
                crit.max_speed_m_s, crit.max_growth
            ),
            "Km (N/m)",
            "Bm (N s/m)",
            vec![
                Series::new("stable (speed envelope decays)", report::GREEN, Kind::BigPoints, pick(&|p| p.stable)),
                Series::new("growing or whirling", report::ORANGE, Kind::BigPoints, pick(&|p| p.finite && !p.stable)),
                Series::new("non-finite", report::RED, Kind::BigPoints, pick(&|p| !p.finite)),
                Series::new("boundary of (11): Bm = Km Ks (Tm^2 + Ts^2) / (2 Bs)", report::BLUE, Kind::Line, strong),
                Series::new("boundary of (20): Bm = Km Ks (Tm + Ts)^2 / (4 Bs)", report::GREY, Kind::Thin, weak),
            ],
        )],
    )
}
