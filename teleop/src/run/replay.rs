//! A live session made replayable: the master's `operator.csv` (the targets and the ticks
//! they took effect) written into the run folder's `scenario.toml` as `[operator] kind =
//! "recorded"`, the live scenario kept beside it as `scenario.live.toml`. The run is then
//! judged against the offline twin of the replay: `teleop sim --delay-model sampled` and
//! `teleop run --clock lockstep` of `scenario.toml` are the same run.

use anyhow::{Context, Result};
use common::scenario::{RawOperator, Scenario};
use runfolder::scenario::LoadedScenario;
use std::path::Path;

/// The replay of the live run in `dir` whose scenario was `live`.
pub fn recorded(dir: &Path, live: &LoadedScenario) -> Result<LoadedScenario> {
    let path = dir.join("operator.csv");
    let mut targets = Vec::new();
    let mut reader =
        csv::Reader::from_path(&path).with_context(|| format!("reading {}", path.display()))?;
    for (n, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{}: row {}", path.display(), n + 1))?;
        let num = |i: usize| -> Result<f64> {
            row.get(i)
                .and_then(|c| c.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!(
                        "{}: row {}, column {}: not a number",
                        path.display(),
                        n + 1,
                        i + 1
                    )
                })
        };
        targets.push([num(0)?, num(2)?, num(3)?]);
    }
    let mut raw = live.scenario.raw.clone();
    let RawOperator::Live {
        start_m,
        stiffness_n_m,
        damping_n_s_m,
        ..
    } = raw.operator
    else {
        anyhow::bail!("not a live scenario");
    };
    raw.operator = RawOperator::Recorded {
        start_m,
        stiffness_n_m,
        damping_n_s_m,
        targets,
    };
    // Ended early (`q`): the replay ends at the same tick.
    let master: runfolder::arm::ArmReport = runfolder::files::read_json(&dir.join("master.json"))?;
    if let Some(last) = master.ended_early_at_tick {
        raw.run.duration_s = live.scenario.t_s(last);
    }
    let scenario = Scenario::from_raw(raw).context("the recorded session")?;
    runfolder::files::write_atomic(
        &dir.join("scenario.live.toml"),
        live.resolved_toml.as_bytes(),
    )?;
    let replay = LoadedScenario::new(scenario, format!("{} (recorded)", live.source));
    runfolder::files::write_atomic(&dir.join("scenario.toml"), replay.resolved_toml.as_bytes())?;
    Ok(replay)
}
