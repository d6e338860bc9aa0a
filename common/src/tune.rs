//! The search `teleop compare --tune` runs for each law on each link: a refined log grid over
//! two scale factors (the springs' and the dampers' multipliers of the law's default gains),
//! minimising an objective that may refuse a point (`None`: the run did not come to rest).
//!
//! 1. A 5 x 5 grid over the box `[lo, hi]^2` in log2 space (each side [`BOX_LOG2`] octaves
//!    either way of the defaults: factors 1/8 to 8).
//! 2. [`REFINEMENTS`] times: the 3 x 3 neighbourhood of the best point at half the step.
//! 3. If the best lies on a side of the box, that side is moved out by the box's width once
//!    and the search is run again from its start on the wider box; if the best is still on a
//!    side, the result says so (`at_bound`), so a table never presents a corner as an optimum.
//!
//! Cost: 25 + 8 per refinement points per box (49 with the three refinements), twice when
//! the box is widened. Pure: the caller runs the simulations.

/// The box's half-width, octaves: scale factors from 2^-3 to 2^3.
pub const BOX_LOG2: f64 = 3.0;
/// Refinements of the grid around the best point.
pub const REFINEMENTS: usize = 3;

/// Where the search ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optimum {
    /// The best point, log2 of the two scale factors.
    pub x_log2: [f64; 2],
    /// Its objective.
    pub value: f64,
    /// The point lies on a side of the final box (after the one widening): the optimum may be
    /// beyond it.
    pub at_bound: bool,
    /// The box was widened once.
    pub widened: bool,
    /// Points evaluated.
    pub evaluations: usize,
}

/// Minimise `f` over the box `[lo[i], hi[i]]` (log2 scale) by the refined grid, widening once.
/// `None` if no point of either box is accepted.
pub fn search(mut f: impl FnMut([f64; 2]) -> Option<f64>) -> Option<Optimum> {
    let mut lo = [-BOX_LOG2; 2];
    let mut hi = [BOX_LOG2; 2];
    let mut evaluations = 0;
    let first = refined(&mut f, lo, hi, &mut evaluations);
    let Some((x, v)) = first else {
        return None;
    };
    let on_side = sides(x, lo, hi);
    if on_side.iter().all(|s| *s == 0) {
        return Some(Optimum {
            x_log2: x,
            value: v,
            at_bound: false,
            widened: false,
            evaluations,
        });
    }
    // Widen the sides the best touched by the box's width, once, and search again.
    for i in 0..2 {
        let w = hi[i] - lo[i];
        match on_side[i] {
            -1 => lo[i] -= w,
            1 => hi[i] += w,
            _ => {}
        }
    }
    let (x2, v2) = match refined(&mut f, lo, hi, &mut evaluations) {
        Some((x2, v2)) if v2 <= v => (x2, v2),
        _ => (x, v),
    };
    Some(Optimum {
        x_log2: x2,
        value: v2,
        at_bound: sides(x2, lo, hi).iter().any(|s| *s != 0),
        widened: true,
        evaluations,
    })
}

/// -1, 0 or 1 per axis: on the low side, inside, on the high side (within a hundredth of an
/// octave).
fn sides(x: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> [i8; 2] {
    let mut s = [0; 2];
    for i in 0..2 {
        if x[i] <= lo[i] + 1e-2 {
            s[i] = -1;
        } else if x[i] >= hi[i] - 1e-2 {
            s[i] = 1;
        }
    }
    s
}

/// The 5 x 5 grid then the refinements; the best accepted point.
fn refined(
    f: &mut impl FnMut([f64; 2]) -> Option<f64>,
    lo: [f64; 2],
    hi: [f64; 2],
    evaluations: &mut usize,
) -> Option<([f64; 2], f64)> {
    let mut best: Option<([f64; 2], f64)> = None;
    let mut try_point = |x: [f64; 2], best: &mut Option<([f64; 2], f64)>, n: &mut usize| {
        *n += 1;
        if let Some(v) = f(x).filter(|v| v.is_finite()) {
            if best.is_none_or(|(_, b)| v < b) {
                *best = Some((x, v));
            }
        }
    };
    let step = [(hi[0] - lo[0]) / 4.0, (hi[1] - lo[1]) / 4.0];
    for i in 0..5 {
        for j in 0..5 {
            let x = [lo[0] + i as f64 * step[0], lo[1] + j as f64 * step[1]];
            try_point(x, &mut best, evaluations);
        }
    }
    let mut step = step;
    for _ in 0..REFINEMENTS {
        let (c, _) = best?;
        step = [step[0] / 2.0, step[1] / 2.0];
        for di in -1..=1 {
            for dj in -1..=1 {
                if di == 0 && dj == 0 {
                    continue;
                }
                let x = [
                    (c[0] + di as f64 * step[0]).clamp(lo[0], hi[0]),
                    (c[1] + dj as f64 * step[1]).clamp(lo[1], hi[1]),
                ];
                try_point(x, &mut best, evaluations);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_search_finds_an_interior_minimum_to_its_final_step() {
        // A convex bowl with its minimum at (0.7, -1.2) octaves.
        let f = |x: [f64; 2]| Some((x[0] - 0.7).powi(2) + 2.0 * (x[1] + 1.2).powi(2));
        let o = search(f).unwrap();
        assert!(!o.at_bound && !o.widened, "{o:?}");
        // The final step is 1.5 / 8 octaves: the point is within it on each axis.
        assert!((o.x_log2[0] - 0.7).abs() < 0.19, "{o:?}");
        assert!((o.x_log2[1] + 1.2).abs() < 0.19, "{o:?}");
        assert_eq!(o.evaluations, 25 + 8 * REFINEMENTS);
    }

    #[test]
    fn a_minimum_beyond_the_box_is_reported_at_the_bound_after_one_widening() {
        // Decreasing without end toward large springs: the best is on the high side of the
        // widened box too.
        let o = search(|x: [f64; 2]| Some(-x[0] + x[1] * x[1])).unwrap();
        assert!(o.widened && o.at_bound, "{o:?}");
        assert!((o.x_log2[0] - 9.0).abs() < 1e-9, "{o:?}");
        // A minimum just outside the first box, inside the widened one: found, not at the bound.
        let o = search(|x: [f64; 2]| Some((x[0] - 4.5).powi(2) + x[1] * x[1])).unwrap();
        assert!(o.widened && !o.at_bound, "{o:?}");
        assert!((o.x_log2[0] - 4.5).abs() < 0.4, "{o:?}");
    }

    #[test]
    fn refused_points_are_skipped_and_no_accepted_point_is_none() {
        // Only small dampers are refused (unstable): the best accepted point is kept.
        let o = search(|x: [f64; 2]| (x[1] > -1.0).then(|| (x[0] - 1.0).powi(2) + x[1] * x[1]))
            .unwrap();
        assert!(o.x_log2[1] > -1.0 && !o.at_bound, "{o:?}");
        assert_eq!(search(|_| None), None);
    }
}
