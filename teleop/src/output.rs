//! Run folders: `scenario.toml`, `trajectory.csv`, `summary.json`. The summary is written last
//! and atomically (temporary file, then rename), so a folder with a summary is complete.

use anyhow::{Context, Result};
use common::metrics::RunMetrics;
use runfolder::scenario::LoadedScenario;
use std::path::Path;

/// Create the run folder (and its parents) and write the resolved scenario into it.
pub fn prepare_dir(dir: &Path, loaded: &LoadedScenario) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    // A summary left from an earlier run in the same folder would look valid: remove it first.
    let old = dir.join("summary.json");
    if old.exists() {
        std::fs::remove_file(&old).with_context(|| format!("removing {}", old.display()))?;
    }
    runfolder::files::write_atomic(&dir.join("scenario.toml"), loaded.resolved_toml.as_bytes())?;
    Ok(())
}

/// One line on outages and saturation, if there were any.
pub fn print_faults(f: &common::metrics::Faults) {
    for (name, l) in [("master", &f.master_link), ("slave", &f.slave_link)] {
        if l.outages > 0 {
            println!(
                "  {name} input: {} outage(s), longest {:.3} s",
                l.outages, l.longest_outage_s
            );
        }
    }
    if f.master_saturated_ticks + f.slave_saturated_ticks > 0 {
        println!(
            "  torque limit reached: master {} steps, slave {} steps",
            f.master_saturated_ticks, f.slave_saturated_ticks
        );
    }
}

/// A short human summary of a run's figures.
pub fn print_metrics(m: &RunMetrics) {
    let t = &m.tracking;
    let d = &m.delayed_tracking;
    println!(
        "  tracking |x_m - x_s|          rms {:.4} m  max {:.4} m  last 5 s: rms {:.4} m  max {:.4} m  final [{:+.4}, {:+.4}] m",
        t.rms_m, t.max_m, t.rms_last5s_m, t.max_last5s_m, t.final_m[0], t.final_m[1]
    );
    println!(
        "  delayed  |x_m - x_s(t - Ts)|  rms {:.4} m  max {:.4} m  last 5 s: rms {:.4} m  max {:.4} m",
        d.rms_m, d.max_m, d.rms_last5s_m, d.max_last5s_m
    );
    print_stability(m);
    let e = &m.estimates;
    println!(
        "  slave a_hat final [{:.3}, {:.3}] N m, true a [{:.3}, {:.3}] N m",
        e.slave_a_hat_final[0], e.slave_a_hat_final[1], e.slave_a_true[0], e.slave_a_true[1]
    );
}

/// The law, its analytic conditions (or why it needs none), the empirical verdict, and each
/// port's and direction's energy figures.
fn print_stability(m: &RunMetrics) {
    let a = &m.stability.analytic;
    for c in &a.conditions {
        println!(
            "  condition {}: {:.1} {} {:.1}: {}",
            c.name,
            c.lhs,
            if c.holds { ">" } else { "<=" },
            c.rhs,
            if c.holds { "holds" } else { "does NOT hold" }
        );
    }
    let e = &m.stability.empirical;
    let verdict = match &m.stability.motion {
        Some(mo) => motion_line(mo),
        None => "no verdict".to_string(),
    };
    println!(
        "  coupling {}: {verdict}; peak speed in the last 5 s {:.3} m/s{}",
        a.law,
        e.peak_speed_last5s_m_s,
        if a.conditions.is_empty() {
            " (no analytic condition: see stability.analytic.note in summary.json)"
        } else {
            ""
        }
    );
    if let Some(p) = &m.passivity {
        let ch = &p.channel;
        println!(
            "  passivity: observed energy min master {:.3} J, slave {:.3} J; channel ({}) stored min m->s {:.3} J, s->m {:.3} J{}",
            p.master.observed_min_j,
            p.slave.observed_min_j,
            ch.counted,
            ch.master_to_slave.stored_min_j,
            ch.slave_to_master.stored_min_j,
            if p.master.pc_active_ticks + p.slave.pc_active_ticks > 0 {
                format!(
                    "; passivity controller dissipated {:.3} J + {:.3} J",
                    p.master.pc_dissipated_j, p.slave.pc_dissipated_j
                )
            } else {
                String::new()
            }
        );
    }
}

/// `stability.motion` in words: the class and its figures.
fn motion_line(m: &common::metrics::motion::Motion) -> String {
    use common::metrics::motion::MotionClass;
    let after = match m.quiet_from_s {
        Some(t) => format!(
            "after the input ends at {t} s, in windows of {:.1} s",
            m.window_s
        ),
        None => "the input never ends".to_string(),
    };
    let rate = m
        .decay_rate_1_s
        .map_or(String::new(), |r| format!(" (envelope rate {r:.4} 1/s)"));
    match m.class {
        MotionClass::AtRest => format!("stable, at rest {after}"),
        MotionClass::Settling => format!("stable, settling {after}{rate}"),
        MotionClass::Sustained => format!(
            "NOT stable: a sustained oscillation {after}, amplitude {} m, period {} s{rate}",
            m.amplitude_m.map_or("-".into(), |a| format!("{a:.3}")),
            m.period_s.map_or("-".into(), |p| format!("{p:.2}"))
        ),
        MotionClass::Growing => format!("NOT stable: growing {after}{rate}"),
        MotionClass::TooShort => {
            format!("undetermined: too short ({after}; lengthen run.duration_s)")
        }
    }
}
