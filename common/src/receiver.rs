//! The receiving end of a side's link: what has arrived, when it may be used, and which
//! sample is held ([`Receiver`]). The delivery rule: a sample due at `due` is used from the
//! first tick `t_i >= due` on ([`released_by`]), and the receiver holds the released sample
//! with the highest sequence number. Each arm's [`crate::tick::ArmLoop`] is handed what its
//! receiver holds at every tick, offline and in the processes alike.

use crate::coupling::Payload;
use crate::delay::DelayLine;
use crate::Vec2;

/// Tolerance on delivery times, s: a sample due at a tick is released at that tick even if
/// floating point puts its due time a hair after it.
pub const DELIVERY_EPS_S: f64 = 1e-9;

/// Is a sample due at `due_s` released by the tick at `t_s`? The one delivery rule.
#[inline]
pub fn released_by(due_s: f64, t_s: f64) -> bool {
    due_s <= t_s + DELIVERY_EPS_S
}

/// What the receiver holds at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    /// The held remote sample (the sender's initial position, at rest, before any sample).
    pub remote: Payload,
    /// Its sequence number (`None`: the initial position).
    pub seq: Option<u64>,
    /// A newer sample was taken at this tick.
    pub fresh: bool,
    /// `sum |w|^2` of the waves of the samples taken at this tick, each newer than the one
    /// held before it (the wave budget's income).
    pub taken_wave_sq: f64,
}

/// Whether a sample reached the receiver before the tick that should use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// In time: it will be released at its due tick.
    OnTime,
    /// After its due tick had been read: it is released at the next tick instead.
    Late,
}

/// The receiving end of one direction: samples wait for their due tick in a [`DelayLine`],
/// and the newest released one (highest sequence number) is held.
#[derive(Debug, Clone)]
pub struct Receiver {
    line: DelayLine<Payload>,
    held: Held,
    last_read_s: f64,
    stale: u64,
    late: u64,
}

impl Receiver {
    /// A receiver that holds `x0_m` (the sender's initial position) until a sample is released.
    pub fn new(x0_m: Vec2) -> Receiver {
        Receiver {
            line: DelayLine::new(),
            held: Held {
                remote: Payload::at_rest(x0_m),
                seq: None,
                fresh: false,
                taken_wave_sq: 0.0,
            },
            last_read_s: f64::NEG_INFINITY,
            stale: 0,
            late: 0,
        }
    }

    /// A sample `seq` arrived, due at `due_s`.
    pub fn push(&mut self, due_s: f64, seq: u64, sample: Payload) -> Arrival {
        self.line.push(due_s, seq, sample);
        if released_by(due_s, self.last_read_s) {
            self.late += 1;
            Arrival::Late
        } else {
            Arrival::OnTime
        }
    }

    /// Release everything due by the tick at `t_s` and return what is held.
    pub fn release(&mut self, t_s: f64) -> Held {
        self.held.fresh = false;
        self.held.taken_wave_sq = 0.0;
        while let Some((_, seq, x)) = self.line.pop_due(t_s + DELIVERY_EPS_S) {
            if self.held.seq.is_none_or(|h| seq > h) {
                self.held = Held {
                    remote: x,
                    seq: Some(seq),
                    fresh: true,
                    taken_wave_sq: self.held.taken_wave_sq + x.wave.norm_squared(),
                };
            } else {
                self.stale += 1;
            }
        }
        self.last_read_s = t_s;
        self.held
    }

    /// Released samples that were older than (or the same as) the held one: not used.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Samples that arrived after their due tick had been read.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Samples waiting for their due tick.
    pub fn waiting(&self) -> usize {
        self.line.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_used_from_its_due_tick_and_the_newest_wins() {
        let mut r = Receiver::new(Vec2::new(9.0, 9.0));
        let dt = 0.001;
        let at = |x: f64| Payload::at_rest(Vec2::new(x, 0.0));
        assert_eq!(r.push(3.0 * dt, 0, at(0.0)), Arrival::OnTime);
        assert_eq!(r.push(5.0 * dt, 2, at(2.0)), Arrival::OnTime);
        assert_eq!(r.push(4.0 * dt, 1, at(1.0)), Arrival::OnTime);
        let seqs: Vec<Option<u64>> = (0..7).map(|i| r.release(i as f64 * dt).seq).collect();
        assert_eq!(seqs, [None, None, None, Some(0), Some(1), Some(2), Some(2)]);
        // A sample due at a tick already read is late and used at the next tick.
        assert_eq!(r.push(5.0 * dt, 3, at(3.0)), Arrival::Late);
        assert_eq!(r.late(), 1);
        let h = r.release(7.0 * dt);
        assert_eq!((h.seq, h.fresh), (Some(3), true));
        // An older sample released later is stale, not used.
        r.push(8.0 * dt, 1, at(5.0));
        let h = r.release(8.0 * dt);
        assert_eq!((h.seq, h.fresh, r.stale()), (Some(3), false, 1));
    }

    #[test]
    fn due_times_a_hair_after_a_tick_are_released_at_it() {
        let t = 1234.0 * 0.001;
        assert!(released_by(t + 1e-12, t));
        assert!(!released_by(t + 1e-6, t));
    }
}
