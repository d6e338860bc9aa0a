//! Time-varying delay profiles `Tm(t)` (master to slave) and `Ts(t)` (slave to master).
//!
//! A profile gives the delay a sample sent at time `t` will suffer, `T(t)`, and its upper bound
//! `T_bar` of Assumption 3, which enters condition (11).

/// A delay profile, in seconds of simulation time.
#[derive(Debug, Clone, PartialEq)]
pub enum DelayProfile {
    /// `T(t) = delay_s`.
    Constant {
        /// The delay, s (>= 0).
        delay_s: f64,
    },
    /// `T(t) = offset_s + amplitude_s sin(omega_rad_s t + phase_rad)`, as in Section 4:
    /// `Tm = 0.3 + 0.2 sin t`, `Ts = 1.1 + 0.2 sin t`.
    Sinusoid {
        /// Mean delay, s.
        offset_s: f64,
        /// Amplitude, s (`|amplitude_s| <= offset_s`, so the delay is never negative).
        amplitude_s: f64,
        /// Angular frequency, rad/s.
        omega_rad_s: f64,
        /// Phase, rad.
        phase_rad: f64,
    },
    /// A measured delay replayed: piecewise-linear through `(t_s, delay_s)` points with strictly
    /// increasing `t_s`, held at the first value before the first point and at the last after.
    Trace {
        /// The points `(t_s, delay_s)`.
        points: Vec<(f64, f64)>,
    },
}

impl DelayProfile {
    /// The delay `T(t)` of a sample sent at `t_s`, s.
    #[inline]
    pub fn delay_s(&self, t_s: f64) -> f64 {
        match self {
            DelayProfile::Constant { delay_s } => *delay_s,
            DelayProfile::Sinusoid {
                offset_s,
                amplitude_s,
                omega_rad_s,
                phase_rad,
            } => offset_s + amplitude_s * (omega_rad_s * t_s + phase_rad).sin(),
            DelayProfile::Trace { points } => interpolate(points, t_s),
        }
    }

    /// The bound `T_bar >= T(t)` for all `t`, s.
    pub fn upper_bound_s(&self) -> f64 {
        match self {
            DelayProfile::Constant { delay_s } => *delay_s,
            DelayProfile::Sinusoid {
                offset_s,
                amplitude_s,
                ..
            } => offset_s + amplitude_s.abs(),
            DelayProfile::Trace { points } => points.iter().map(|p| p.1).fold(0.0, f64::max),
        }
    }
}

fn interpolate(points: &[(f64, f64)], t: f64) -> f64 {
    let Some(first) = points.first() else {
        return 0.0;
    };
    if t <= first.0 {
        return first.1;
    }
    // Index of the first point strictly after t.
    let i = points.partition_point(|p| p.0 <= t);
    if i == points.len() {
        return points[i - 1].1;
    }
    let (t0, d0) = points[i - 1];
    let (t1, d1) = points[i];
    d0 + (d1 - d0) * (t - t0) / (t1 - t0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sinusoid_has_the_paper_bound() {
        let ts = DelayProfile::Sinusoid {
            offset_s: 1.1,
            amplitude_s: 0.2,
            omega_rad_s: 1.0,
            phase_rad: 0.0,
        };
        assert!((ts.delay_s(std::f64::consts::FRAC_PI_2) - 1.3).abs() < 1e-12);
        assert!((ts.upper_bound_s() - 1.3).abs() < 1e-12);
    }

    #[test]
    fn trace_interpolates_and_holds_its_ends() {
        let tr = DelayProfile::Trace {
            points: vec![(1.0, 0.1), (2.0, 0.3), (4.0, 0.2)],
        };
        assert_eq!(tr.delay_s(0.0), 0.1);
        assert!((tr.delay_s(1.5) - 0.2).abs() < 1e-12);
        assert!((tr.delay_s(3.0) - 0.25).abs() < 1e-12);
        assert_eq!(tr.delay_s(2.0), 0.3);
        assert_eq!(tr.delay_s(9.0), 0.2);
        assert_eq!(tr.upper_bound_s(), 0.3);
    }
}

/// A delay line: items wait in a min-heap on their due time and come out in due order.
/// The offline sampled-delay model and the channel emulator both use it, so the network is
/// emulated by the very queue the simulator models it with.
#[derive(Debug, Clone)]
pub struct DelayLine<T> {
    heap: std::collections::BinaryHeap<Pending<T>>,
}

#[derive(Debug, Clone)]
struct Pending<T> {
    due_s: f64,
    seq: u64,
    item: T,
}

impl<T> PartialEq for Pending<T> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}
impl<T> Eq for Pending<T> {}
impl<T> PartialOrd for Pending<T> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl<T> Ord for Pending<T> {
    /// Reversed, so that `BinaryHeap` (a max-heap) yields the earliest due time first; ties
    /// go by sequence number.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other
            .due_s
            .total_cmp(&self.due_s)
            .then_with(|| other.seq.cmp(&self.seq))
    }
}

impl<T> Default for DelayLine<T> {
    fn default() -> Self {
        DelayLine {
            heap: std::collections::BinaryHeap::new(),
        }
    }
}

impl<T> DelayLine<T> {
    /// An empty line.
    pub fn new() -> Self {
        Self::default()
    }
    /// Queue `item` (sequence number `seq`) for delivery at `due_s`.
    pub fn push(&mut self, due_s: f64, seq: u64, item: T) {
        self.heap.push(Pending { due_s, seq, item });
    }
    /// The earliest due time waiting, if any.
    pub fn next_due_s(&self) -> Option<f64> {
        self.heap.peek().map(|p| p.due_s)
    }
    /// Take the earliest item if it is due at `now_s`: `(due_s, seq, item)`.
    pub fn pop_due(&mut self, now_s: f64) -> Option<(f64, u64, T)> {
        if self.heap.peek()?.due_s <= now_s {
            let p = self.heap.pop()?;
            Some((p.due_s, p.seq, p.item))
        } else {
            None
        }
    }
    /// Number of items waiting.
    pub fn len(&self) -> usize {
        self.heap.len()
    }
    /// Nothing is waiting.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}

#[cfg(test)]
mod line_tests {
    use super::DelayLine;

    #[test]
    fn items_leave_in_due_order_and_only_when_due() {
        let mut l = DelayLine::new();
        l.push(2.0, 0, "a");
        l.push(1.0, 1, "b");
        l.push(1.0, 2, "c");
        assert_eq!(l.pop_due(0.5), None);
        assert_eq!(l.pop_due(1.5), Some((1.0, 1, "b")));
        assert_eq!(l.pop_due(1.5), Some((1.0, 2, "c")));
        assert_eq!(l.pop_due(1.5), None);
        assert_eq!(l.next_due_s(), Some(2.0));
    }
}

impl<T> DelayLine<T> {
    /// The waiting items, in no particular order.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.heap.iter().map(|p| &p.item)
    }
    /// The earliest item, without taking it.
    pub fn peek(&self) -> Option<&T> {
        self.heap.peek().map(|p| &p.item)
    }
}
