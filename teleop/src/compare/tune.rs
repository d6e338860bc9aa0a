//! The gains of each law on each link: the documented defaults per link class
//! ([`common::compare::default_gains`]) or, with `--tune`, the optimum of a search over the
//! springs' and the dampers' scale factors around them (`common::tune::search`: a refined
//! log grid from 1/8 to 8 times the defaults, widened once if the best lies on a side, and
//! said to be at the bound if it still does). Each point is the `free` task with the first
//! seed; the objective is its RMS tracking error, among the points whose arms come to rest
//! (`stability.motion` at rest or settling), the same for every law. Every cell of a law and
//! link then uses those gains.

use super::cells::Cell;
use super::{Axes, GainTable};
use anyhow::Result;
use common::compare::{default_gains, law_name, task, Gains, Link};
use common::scenario::LawName;
use runfolder::exit::BadInput;

/// The gains of every `(law, link)` of `axes`.
pub fn gains(axes: &Axes, tune: bool, jobs: usize) -> Result<GainTable> {
    let mut table = GainTable::new();
    let mut pairs: Vec<(LawName, &Link, Gains)> = Vec::new();
    for link in &axes.links {
        for &law in &axes.laws {
            let base = default_gains(law, link.class());
            table.insert((law_name(law).to_string(), link.name.clone()), (base, None));
            pairs.push((law, link, base));
        }
    }
    if !tune {
        return Ok(table);
    }
    // A bad `--set` is refused up front, naming the cell, before any search runs.
    let free = ("free", task("free").expect("the free task is built in"));
    let seed = axes.seeds[0];
    for (law, link, base) in &pairs {
        Cell::new(*law, link, free, seed, *base, &axes.sets)
            .map_err(|e| BadInput(format!("--tune: {}/{}: {e}", law_name(*law), link.name)))?;
    }
    let found = crate::par::map(&pairs, jobs, |(law, link, base)| {
        common::tune::search(|x| {
            let g = base.scaled(x[0].exp2(), x[1].exp2());
            let cell = Cell::new(*law, link, free, seed, g, &axes.sets).ok()?;
            let row = cell.run();
            row.rms_tracking_m.filter(|_| row.stable)
        })
    });
    for ((law, link, base), optimum) in pairs.iter().zip(found) {
        if let Some(o) = optimum {
            let g = base.scaled(o.x_log2[0].exp2(), o.x_log2[1].exp2());
            table.insert(
                (law_name(*law).to_string(), link.name.clone()),
                (g, Some(o)),
            );
        }
    }
    Ok(table)
}
