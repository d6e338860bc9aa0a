//! The gains of each law on each link: the documented defaults per link class
//! ([`common::compare::default_gains`]) or, with `--tune`, the optimum of a search over the
//! law's two main gains as factors of their defaults ([`TuneAxes`]: springs and dampers for
//! `paper` and `tdpa`, springs and `d` for `nuno-pd`, `b_w` and `lambda` for `wave`), by
//! `common::tune::search`: a refined log grid from 1/8 to 8 times the defaults, widened once
//! if the best lies on a side, and said to be at the bound if it still does. Each point is the
//! `free` task with the first seed; the objective is its RMS tracking error, among the points
//! whose arms come to rest (`stability.motion` at rest or settling) and whose master the hand moves at
//! least [`MIN_INPUT_SPEED_M_S`] (`task.input_speed_rms_m_s`: the hand moves the master at least that fast, RMS over the input), the same for every law. Every cell
//! of a law and link then uses those gains.

use super::cells::Cell;
use super::{Axes, GainTable};
use anyhow::Result;
use common::compare::{
    default_gains, law_name, task, Gains, LawParams, Link, TuneAxes, MIN_INPUT_SPEED_M_S,
};
use common::scenario::LawName;
use common::tune::Optimum;
use runfolder::exit::BadInput;

/// What the search found for a law on a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Tuned {
    /// Where it ended.
    pub optimum: Optimum,
    /// The two gains it searched.
    pub axes: TuneAxes,
    /// Every point it tried, log2 of the two factors, with its objective (`None`: refused:
    /// not at rest, or the master too slow under the hand), m.
    pub landscape: Vec<([f64; 2], Option<f64>)>,
}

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
    // A bad `--set` is refused up front, naming the cell, before any search runs; the law's
    // own defaults (which follow the link) are read off the same cell.
    let free = ("free", task("free").expect("the free task is built in"));
    let seed = axes.seeds[0];
    let mut defaults = Vec::new();
    for (law, link, base) in &pairs {
        let cell = Cell::new(*law, link, free, seed, *base, &axes.sets)
            .map_err(|e| BadInput(format!("--tune: {}/{}: {e}", law_name(*law), link.name)))?;
        defaults.push(LawParams::of(&cell.scenario));
    }
    let jobs_in: Vec<_> = pairs.iter().zip(&defaults).collect();
    let found = crate::par::map(&jobs_in, jobs, |((law, link, base), defaults)| {
        let tune_axes = TuneAxes::of(*law);
        let mut landscape = Vec::new();
        let optimum = common::tune::search(|x| {
            let g = tune_axes.apply(*base, **defaults, [x[0].exp2(), x[1].exp2()]);
            let value = Cell::new(*law, link, free, seed, g, &axes.sets)
                .ok()
                .and_then(|cell| {
                    let row = cell.run();
                    let feels_free = row
                        .input_speed_m_s
                        .is_some_and(|v| v >= MIN_INPUT_SPEED_M_S);
                    row.rms_tracking_m.filter(|_| row.stable && feels_free)
                });
            landscape.push((x, value));
            value
        });
        optimum.map(|optimum| Tuned {
            optimum,
            axes: tune_axes,
            landscape,
        })
    });
    for (((law, link, base), defaults), tuned) in jobs_in.into_iter().zip(found) {
        if let Some(t) = tuned {
            let x = t.optimum.x_log2;
            let g = t.axes.apply(*base, *defaults, [x[0].exp2(), x[1].exp2()]);
            table.insert(
                (law_name(*law).to_string(), link.name.clone()),
                (g, Some(t)),
            );
        }
    }
    Ok(table)
}
