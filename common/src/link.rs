//! Link supervision on the receiving side of an arm: when has the other side gone silent, and
//! what does the arm do then. Pure and tick-driven, so the offline sampled model and the
//! real-time arm apply the same rule at the same ticks.
//!
//! The link is `waiting` until the first sample arrives, `up` while samples keep arriving,
//! and `lost` once no sample has arrived for `timeout_s` (or the first one is later than the
//! delay bound plus `timeout_s`). An outage lasts from the last sample before the silence to
//! the first sample after it.

use serde::{Deserialize, Serialize};

/// What an arm does while its link is lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnOutage {
    /// Keep regulating toward the last received position: the P+d spring is passive.
    #[default]
    Hold,
    /// Damping and gravity compensation only: the coupling spring is switched off
    /// (`u = J^T(-b x') + R a_hat`, and adaptation sees no position error).
    Damp,
}

/// State of the link at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// No sample yet, within the expected first delay.
    Waiting,
    /// Samples arriving.
    Up,
    /// Silent for longer than the timeout.
    Lost,
}

impl LinkState {
    /// The name in logs and in `<side>.csv`.
    pub fn name(self) -> &'static str {
        match self {
            LinkState::Waiting => "waiting",
            LinkState::Up => "up",
            LinkState::Lost => "lost",
        }
    }
}

/// Outage figures of one arm's input, part of `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct OutageStats {
    /// Outages detected (silences longer than the timeout).
    pub outages: u64,
    /// Longest outage, from the last sample before it to the first after it (or to the end of
    /// the run), s.
    pub longest_outage_s: f64,
}

/// The link supervisor of one arm's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkMonitor {
    timeout_s: f64,
    first_due_s: f64,
    last_arrival_s: Option<f64>,
    lost_since_s: Option<f64>,
    stats: OutageStats,
}

impl LinkMonitor {
    /// A monitor that declares the link lost after `timeout_s` of silence; the first sample
    /// is expected by `first_expected_s` (the sender's delay bound) plus the timeout.
    pub fn new(timeout_s: f64, first_expected_s: f64) -> Self {
        LinkMonitor {
            timeout_s,
            first_due_s: first_expected_s + timeout_s,
            last_arrival_s: None,
            lost_since_s: None,
            stats: OutageStats::default(),
        }
    }

    /// A sample was accepted at `t_s` (sim time of its arrival).
    pub fn on_sample(&mut self, t_s: f64) {
        if let Some(start) = self.lost_since_s.take() {
            self.stats.longest_outage_s = self.stats.longest_outage_s.max(t_s - start);
        }
        self.last_arrival_s = Some(t_s);
    }

    /// The state at tick time `t_s`; counts a new outage when the link becomes lost.
    pub fn check(&mut self, t_s: f64) -> LinkState {
        if self.lost_since_s.is_some() {
            return LinkState::Lost;
        }
        let silent_since = match self.last_arrival_s {
            Some(t) => t,
            None if t_s <= self.first_due_s => return LinkState::Waiting,
            None => 0.0,
        };
        if t_s - silent_since > self.timeout_s {
            self.lost_since_s = Some(silent_since);
            self.stats.outages += 1;
            LinkState::Lost
        } else if self.last_arrival_s.is_some() {
            LinkState::Up
        } else {
            LinkState::Waiting
        }
    }

    /// Figures so far; an outage still open at `end_s` counts up to `end_s`.
    pub fn stats(&self, end_s: f64) -> OutageStats {
        let mut s = self.stats;
        if let Some(start) = self.lost_since_s {
            s.longest_outage_s = s.longest_outage_s.max(end_s - start);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_counts_and_measures_an_outage() {
        let mut m = LinkMonitor::new(0.1, 0.5);
        assert_eq!(m.check(0.3), LinkState::Waiting);
        m.on_sample(0.4);
        assert_eq!(m.check(0.45), LinkState::Up);
        assert_eq!(m.check(0.55), LinkState::Lost);
        assert_eq!(m.check(1.0), LinkState::Lost);
        m.on_sample(2.4);
        assert_eq!(m.check(2.4), LinkState::Up);
        let s = m.stats(5.0);
        assert_eq!(s.outages, 1);
        assert!((s.longest_outage_s - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_first_sample_that_never_comes_is_an_outage() {
        let mut m = LinkMonitor::new(0.1, 0.5);
        assert_eq!(m.check(0.6), LinkState::Waiting);
        assert_eq!(m.check(0.61), LinkState::Lost);
        assert_eq!(m.stats(3.0).outages, 1);
        assert!((m.stats(3.0).longest_outage_s - 3.0).abs() < 1e-12);
    }
}
