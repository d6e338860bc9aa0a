//! The receiving end of an arm: validates what arrives on its delayed input and holds the
//! latest good sample. Garbage is counted by reason and never applied.

use crate::stats::{spread, Spread};
use crate::wire::{decode, StateMsg};
use common::delay::DelayProfile;
use common::Vec2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How far into the future a sample's send time may be (clock offsets, scheduling), s.
/// A sample claiming a later send time than this is garbage.
const FUTURE_TOLERANCE_S: f64 = 0.5;

/// What an inbox saw, for the arm's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InboxReport {
    /// Samples accepted and held (each newer than the one before).
    pub accepted: u64,
    /// Samples that decoded but were older than or equal to the held one (duplicates,
    /// reordering): not applied.
    pub stale: u64,
    /// Refused payloads by reason (`empty`, `version`, `kind`, `malformed`, `length`, `value`,
    /// `session`, `time`).
    pub rejected: BTreeMap<String, u64>,
    /// Arrival time minus `epoch + t_send + T(t_send)`, us, over accepted samples.
    pub e2e_error_us: Spread,
}

/// An arm's delayed input.
#[derive(Debug, Clone)]
pub struct Inbox {
    session: String,
    dt_s: f64,
    delay: DelayProfile,
    epoch_unix_ns: Option<u64>,
    held: Option<(u64, Vec2)>,
    x0_m: Vec2,
    accepted: u64,
    fresh: bool,
    stale: u64,
    rejected: BTreeMap<&'static str, u64>,
    e2e_error_us: Vec<f64>,
}

impl Inbox {
    /// An inbox for session `session` whose sender steps at `dt_s` with delay `delay`, holding
    /// the sender's initial position `x0_m` until a sample arrives.
    pub fn new(session: &str, dt_s: f64, delay: DelayProfile, x0_m: Vec2) -> Self {
        Inbox {
            session: session.to_string(),
            dt_s,
            delay,
            epoch_unix_ns: None,
            held: None,
            x0_m,
            accepted: 0,
            fresh: false,
            stale: 0,
            rejected: BTreeMap::new(),
            e2e_error_us: Vec::with_capacity(1 << 16),
        }
    }

    /// t = 0 is now known; samples before it are refused.
    pub fn set_epoch(&mut self, epoch_unix_ns: u64) {
        self.epoch_unix_ns = Some(epoch_unix_ns);
    }

    fn reject(&mut self, reason: &'static str) {
        *self.rejected.entry(reason).or_default() += 1;
    }

    /// Take a payload that arrived at `arrival_unix_ns`.
    pub fn accept(&mut self, payload: &[u8], arrival_unix_ns: u64) {
        let msg: StateMsg = match decode(payload) {
            Ok(m) => m,
            Err(e) => return self.reject(e.reason()),
        };
        if msg.session != self.session {
            return self.reject("session");
        }
        let Some(epoch) = self.epoch_unix_ns else {
            return self.reject("time");
        };
        // The send time must be the sender's tick time and must not lie in the future.
        let now_s = (arrival_unix_ns as f64 - epoch as f64) * 1e-9;
        let consistent =
            (msg.t_send_s - msg.seq as f64 * self.dt_s).abs() <= 1e-9 * (1.0 + msg.t_send_s);
        if !consistent || msg.t_send_s > now_s + FUTURE_TOLERANCE_S {
            return self.reject("time");
        }
        if self.held.is_some_and(|(seq, _)| msg.seq <= seq) {
            self.stale += 1;
            return;
        }
        self.held = Some((msg.seq, Vec2::new(msg.x_m[0], msg.x_m[1])));
        self.accepted += 1;
        self.fresh = true;
        let due_s = msg.t_send_s + self.delay.delay_s(msg.t_send_s);
        self.e2e_error_us.push((now_s - due_s) * 1e6);
    }

    /// Has a new sample been accepted since the last call? (For the link monitor.)
    pub fn take_fresh(&mut self) -> bool {
        std::mem::take(&mut self.fresh)
    }

    /// The held remote position and its sequence number (`None` before the first sample).
    pub fn held(&self) -> (Vec2, Option<u64>) {
        match self.held {
            Some((seq, x)) => (x, Some(seq)),
            None => (self.x0_m, None),
        }
    }

    /// The report so far.
    pub fn report(&self) -> InboxReport {
        let mut e2e = self.e2e_error_us.clone();
        InboxReport {
            accepted: self.accepted,
            stale: self.stale,
            rejected: self
                .rejected
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
            e2e_error_us: spread(&mut e2e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::encode;

    fn msg(session: &str, seq: u64, x: f64) -> Vec<u8> {
        encode(&StateMsg {
            session: session.into(),
            seq,
            t_send_s: seq as f64 * 0.001,
            send_unix_ns: 0,
            x_m: [x, 0.0],
            xd_m_s: [0.0, 0.0],
        })
    }

    #[test]
    fn holds_the_newest_good_sample_and_counts_the_rest() {
        let epoch = 1_000_000_000_000u64;
        let mut inbox = Inbox::new(
            "s",
            0.001,
            DelayProfile::Constant { delay_s: 0.1 },
            Vec2::new(9.0, 9.0),
        );
        assert_eq!(inbox.held(), (Vec2::new(9.0, 9.0), None));
        inbox.accept(&msg("s", 0, 1.0), epoch); // before the epoch is known
        inbox.set_epoch(epoch);
        let at = |t_s: f64| epoch + (t_s * 1e9) as u64;
        inbox.accept(&msg("s", 5, 1.0), at(0.105));
        inbox.accept(&msg("s", 5, 2.0), at(0.106)); // duplicate
        inbox.accept(&msg("s", 4, 3.0), at(0.107)); // out of order
        inbox.accept(&msg("other", 6, 4.0), at(0.108)); // another session
        inbox.accept(&[1, 2, 3], at(0.109)); // garbage
        inbox.accept(&msg("s", 100_000, 5.0), at(0.110)); // from the future
        assert_eq!(inbox.held(), (Vec2::new(1.0, 0.0), Some(5)));
        let r = inbox.report();
        assert_eq!(r.accepted, 1);
        assert_eq!(r.stale, 2);
        assert_eq!(r.rejected.get("session"), Some(&1));
        assert_eq!(r.rejected.get("time"), Some(&2));
        assert_eq!(
            r.rejected.get("malformed").copied().unwrap_or(0)
                + r.rejected.get("kind").copied().unwrap_or(0),
            1
        );
        assert!(
            (r.e2e_error_us.p50 - 0.0).abs() < 1.0,
            "{:?}",
            r.e2e_error_us
        );
    }
}
