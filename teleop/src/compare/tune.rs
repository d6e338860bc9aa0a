//! The gains of each law on each link: the documented defaults per link class
//! ([`common::compare::default_gains`]) or, with `--tune`, the best of a 3 x 3 grid around
//! them: springs and dampers scaled by [`TUNE_SCALES`], each candidate run on the `free`
//! task with the first seed, the stable candidate of least RMS tracking error kept (the
//! defaults if none is stable). Every cell of a law and link then uses those gains.

use super::cells::Cell;
use super::{Axes, GainTable};
use anyhow::Result;
use common::compare::{default_gains, law_name, task, Gains, TUNE_SCALES};
use runfolder::exit::BadInput;

/// The gains of every `(law, link)` of `axes`.
pub fn gains(axes: &Axes, tune: bool, jobs: usize) -> Result<GainTable> {
    let mut table = GainTable::new();
    let free = ("free", task("free").expect("the free task is built in"));
    let seed = axes.seeds[0];
    let mut candidates = Vec::new();
    for link in &axes.links {
        for &law in &axes.laws {
            let base = default_gains(law, link.class());
            table.insert(
                (law_name(law).to_string(), link.name.clone()),
                (base, false),
            );
            if !tune {
                continue;
            }
            for &k in &TUNE_SCALES {
                for &b in &TUNE_SCALES {
                    let g = base.scaled(k, b);
                    let cell = Cell::new(law, link, free, seed, g, &axes.sets).map_err(|e| {
                        BadInput(format!("--tune: {}/{}: {e}", law_name(law), link.name))
                    })?;
                    candidates.push((cell, g));
                }
            }
        }
    }
    let rows = crate::par::map(&candidates, jobs, |(cell, _)| cell.run());
    let mut best: std::collections::BTreeMap<(String, String), (f64, Gains)> = Default::default();
    for ((cell, g), row) in candidates.iter().zip(rows) {
        let Some(rms) = row.rms_tracking_m.filter(|_| row.stable) else {
            continue;
        };
        let key = (row.law.clone(), cell.link.clone());
        let better = best.get(&key).is_none_or(|(r, _)| rms < *r);
        if better {
            best.insert(key, (rms, *g));
        }
    }
    for (key, (_, g)) in best {
        table.insert(key, (g, true));
    }
    Ok(table)
}
