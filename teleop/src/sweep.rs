//! `teleop sweep`: a grid of master gains (Km, Bm) run offline on all cores, classified by what
//! the arms do after the input (`stability.motion`: at rest or settling is stable), next to the boundary of condition (11). The runs share one
//! parsed scenario; each point changes only `master.controller.k` and `.b`.

use crate::report::{self, Figure, Kind, Panel, Series};
use anyhow::{Context, Result};
use common::metrics::{speed_growth, StabilityCondition};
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

/// `sc` lengthened, if it must be, so that the verdict has its windows after the input
/// (`common::metrics::motion::min_duration_s`, rounded up to a second).
pub fn long_enough(sc: &Scenario) -> Result<Scenario> {
    match common::metrics::motion::min_duration_s(sc) {
        Some(d) if d > sc.duration_s => Ok(sc.with_duration_s(d.ceil())?),
        _ => Ok(sc.clone()),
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
    /// At rest or settling after the input (`stability.motion`).
    pub stable: bool,
    /// `at-rest`, `settling`, `sustained`, `growing` or `too-short`.
    pub motion: &'static str,
    /// The speed envelope's decay rate after the input, 1/s (NaN if none).
    pub decay_rate_1_s: f64,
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
pub fn evaluate(base: &Scenario, km: f64, bm: f64) -> Point {
    let mut sc = base.clone();
    sc.master.controller.k = km;
    sc.master.controller.b = bm;
    let cond = StabilityCondition::of(&sc).holds;
    // The paper's continuous-delay model for its law, the sampled model for the others.
    match simulate(&sc, DelayModel::default_for(&sc)) {
        Ok(out) => {
            let (peak, growth) = speed_growth(&out.rows, sc.duration_s);
            let motion = out.metrics.stability.motion.as_ref();
            Point {
                km,
                bm,
                condition_holds: cond,
                finite: true,
                peak_speed_last5s_m_s: peak,
                speed_growth: growth,
                stable: motion.is_some_and(|m| m.class.is_stable()),
                motion: motion.map_or("too-short", |m| m.class.name()),
                decay_rate_1_s: motion.and_then(|m| m.decay_rate_1_s).unwrap_or(f64::NAN),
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
            motion: "growing",
            decay_rate_1_s: f64::NAN,
            rms_m: f64::NAN,
            rms_last5s_m: f64::NAN,
        },
    }
}

/// Run the whole grid on `threads` threads, in the grid's order.
pub fn run_grid(base: &Scenario, kms: &[f64], bms: &[f64], threads: usize) -> Vec<Point> {
    let jobs: Vec<(f64, f64)> = bms
        .iter()
        .flat_map(|&b| kms.iter().map(move |&k| (k, b)))
        .collect();
    crate::par::map(&jobs, threads, |&(k, b)| evaluate(base, k, b))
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
    let base = long_enough(&loaded.scenario)?;
    if base.duration_s > loaded.scenario.duration_s {
        println!(
            "  each run lasts {} s (not {} s): the verdict needs {} windows of {} s after the input ends at {} s",
            base.duration_s,
            loaded.scenario.duration_s,
            common::metrics::motion::MIN_WINDOWS,
            common::metrics::motion::window_s(&base),
            common::metrics::motion::quiet_from_s(&base).unwrap_or_default()
        );
    }
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let started = Instant::now();
    let points = run_grid(&base, &kms, &bms, threads);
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
        "  at rest or settling after the input: {stable}; condition (11) holds: {cond}; (11) holds but not stable: {cond_but_unstable}"
    );
    if !args.no_plots {
        let fig = stability_figure(&base, &points, &kms, &bms);
        report::write_figure(&args.out, &fig)?;
    }
    println!("  wrote {}", args.out.display());
    Ok(())
}

/// The empirical stability region over the grid with the boundary of condition (11).
fn stability_figure(sc: &Scenario, points: &[Point], kms: &[f64], bms: &[f64]) -> Figure {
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
                "stable = at rest or settling (its speed envelope decaying at {:.4} 1/s or more) in the {} s after the input (stability.motion)",
                common::metrics::motion::MIN_RATE_1_S,
                sc.duration_s - common::metrics::motion::quiet_from_s(sc).unwrap_or_default()
            ),
            "Km (N/m)",
            "Bm (N s/m)",
            vec![
                Series::new("at rest or settling", report::GREEN, Kind::BigPoints, pick(&|p| p.stable)),
                Series::new("sustained, growing or too short", report::ORANGE, Kind::BigPoints, pick(&|p| p.finite && !p.stable)),
                Series::new("non-finite", report::RED, Kind::BigPoints, pick(&|p| !p.finite)),
                Series::new("boundary of (11): Bm = Km Ks (Tm^2 + Ts^2) / (2 Bs)", report::BLUE, Kind::Line, strong),
                Series::new("boundary of (20): Bm = Km Ks (Tm + Ts)^2 / (4 Bs)", report::GREY, Kind::Thin, weak),
            ],
        )],
    )
}
