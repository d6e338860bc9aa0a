//! Run folders: `scenario.toml`, `trajectory.csv`, `summary.json`. The summary is written last
//! and atomically (temporary file, then rename), so a folder with a summary is complete.

use anyhow::{Context, Result};
use common::metrics::RunMetrics;
use net::scenario_args::LoadedScenario;
use serde::Serialize;
use std::path::Path;

/// Where a run came from: enough to repeat it from its own folder.
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    /// `teleop <version>`.
    pub program: String,
    /// SHA-256 of the resolved `scenario.toml`.
    pub scenario_sha256: String,
    /// The scenario's source (a path or `built-in paper`).
    pub scenario_source: String,
    /// The command line, as given.
    pub command_line: Vec<String>,
}

impl Provenance {
    /// Provenance of this process's run of `loaded`.
    pub fn of(loaded: &LoadedScenario) -> Self {
        Provenance {
            program: format!("teleop {}", env!("CARGO_PKG_VERSION")),
            scenario_sha256: loaded.sha256_hex.clone(),
            scenario_source: loaded.source.clone(),
            command_line: std::env::args().collect(),
        }
    }
}

/// What every `summary.json` starts with.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryHead {
    /// Scenario name.
    pub scenario: String,
    /// `sim` or `run`.
    pub kind: &'static str,
    /// `continuous` or `sampled` (a distributed run is always `sampled`).
    pub delay_model: &'static str,
    /// The slave's gravity mode.
    pub slave_gravity: &'static str,
    /// The master's gravity mode.
    pub master_gravity: &'static str,
    /// The run finished.
    pub completed: bool,
}

impl SummaryHead {
    /// The head of a summary of `sc`.
    pub fn of(
        sc: &common::scenario::Scenario,
        kind: &'static str,
        model: common::sim::DelayModel,
        completed: bool,
    ) -> Self {
        SummaryHead {
            scenario: sc.name.clone(),
            kind,
            delay_model: model.name(),
            slave_gravity: sc.slave.gravity_mode.name(),
            master_gravity: sc.master.gravity_mode.name(),
            completed,
        }
    }
}

/// The summary of an offline run.
#[derive(Debug, Clone, Serialize)]
pub struct SimSummary {
    /// Scenario, kind, model, modes, completion.
    #[serde(flatten)]
    pub head: SummaryHead,
    /// The figures.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Link outages (sampled model) and actuator saturation.
    pub faults: common::metrics::Faults,
    /// Wall-clock time of the simulation itself (not of writing files), s.
    pub wall_time_s: f64,
    /// Peak resident memory of the process, MB.
    #[serde(default)]
    pub peak_rss_mb: f64,
    /// Where it came from.
    pub provenance: Provenance,
}

/// Create the run folder (and its parents) and write the resolved scenario into it.
pub fn prepare_dir(dir: &Path, loaded: &LoadedScenario) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    // A summary left from an earlier run in the same folder would look valid: remove it first.
    let old = dir.join("summary.json");
    if old.exists() {
        std::fs::remove_file(&old).with_context(|| format!("removing {}", old.display()))?;
    }
    net::files::write_atomic(&dir.join("scenario.toml"), loaded.resolved_toml.as_bytes())?;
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
    let c = &m.stability_condition;
    println!(
        "  tracking |x_m - x_s|          rms {:.4} m  max {:.4} m  last 5 s: rms {:.4} m  max {:.4} m  final [{:+.4}, {:+.4}] m",
        t.rms_m, t.max_m, t.rms_last5s_m, t.max_last5s_m, t.final_m[0], t.final_m[1]
    );
    println!(
        "  delayed  |x_m - x_s(t - Ts)|  rms {:.4} m  max {:.4} m  last 5 s: rms {:.4} m  max {:.4} m",
        d.rms_m, d.max_m, d.rms_last5s_m, d.max_last5s_m
    );
    println!(
        "  condition (11): 2 Bm Bs = {:.1} {} Km Ks (Tm_bar^2 + Ts_bar^2) = {:.1}: {}",
        c.lhs,
        if c.holds { ">" } else { "<=" },
        c.rhs,
        if c.holds { "holds" } else { "does NOT hold" }
    );
    let e = &m.estimates;
    println!(
        "  slave a_hat final [{:.3}, {:.3}] N m, true a [{:.3}, {:.3}] N m",
        e.slave_a_hat_final[0], e.slave_a_hat_final[1], e.slave_a_true[0], e.slave_a_true[1]
    );
}
