//! The channel model: what happens to each sample on its way from one arm to the other. One
//! pure model, called by the channel emulator (for the samples it relays) and by the offline
//! sampled simulator (for the samples it emulates), so both decide every sample's fate alike.
//!
//! A sample sent at `t_send` with sequence number `seq` is either lost (to a scheduled outage
//! or at random) or delivered at
//!
//! ```text
//! due = t_send + T(t_send) + jitter            (keep-order: due = max(due, previous due))
//! ```
//!
//! and the receiving arm uses it from the first tick `t_i >= due` on (see
//! [`crate::tick::Receiver`]).
//!
//! Randomness is counter-based: the draws of sample `seq` in a direction are ChaCha12 keyed by
//! the scenario's seed, with the direction as the stream and `seq` as the position
//! ([`SampleDraws`]). A sample's fate is a pure function of `(seed, direction, seq, t_send)`
//! (and, with `keep-order`, of the due times before it), never of the order in which samples
//! or streams reach a process: the same seed gives the same losses and the same jitter on
//! every run, offline or distributed.

use crate::delay::DelayProfile;
use crate::scenario::{ChannelConfig, Reorder, Scenario};
use crate::Side;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};

/// 32-bit words of the generator reserved for each sample: 16 draws of 64 bits, of which the
/// model uses the first few ([`Draw`]); the rest keep room for new impairments without
/// moving the existing ones.
const WORDS_PER_SAMPLE: u128 = 32;

/// The slot of each random draw of a sample: fixed, so that adding a draw never shifts another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Draw {
    /// Independent loss.
    Loss = 0,
    /// Jitter.
    Jitter = 1,
}

/// The random numbers of one sample: a pure function of `(seed, direction, seq)`.
#[derive(Debug, Clone)]
pub struct SampleDraws {
    words: [u64; 16],
}

impl SampleDraws {
    /// The draws of sample `seq` of direction `from` under `seed`.
    pub fn of(seed: u64, from: Side, seq: u64) -> SampleDraws {
        let mut rng = ChaCha12Rng::seed_from_u64(seed);
        rng.set_stream(direction_index(from));
        rng.set_word_pos(seq as u128 * WORDS_PER_SAMPLE);
        let mut words = [0u64; 16];
        for w in &mut words {
            *w = rng.next_u64();
        }
        SampleDraws { words }
    }

    /// A uniform number in `[0, 1)` (53 random bits).
    pub fn uniform(&self, d: Draw) -> f64 {
        (self.words[d as usize] >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

fn direction_index(from: Side) -> u64 {
    match from {
        Side::Master => 0,
        Side::Slave => 1,
    }
}

/// The name of a direction in files: `master_to_slave` or `slave_to_master`.
pub fn direction_name(from: Side) -> &'static str {
    match from {
        Side::Master => "master_to_slave",
        Side::Slave => "slave_to_master",
    }
}

/// What becomes of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fate {
    /// Delivered within the run: the receiver used it (or a newer one) from its due tick on.
    Delivered,
    /// Lost at random (`loss_probability`).
    LostRandom,
    /// Lost to a scheduled outage (`[[channel.outage]]`).
    LostOutage,
    /// Delivered by the model, but due after the run's last tick: still in flight at the end.
    InFlight,
}

impl Fate {
    /// The name used in `channel.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Fate::Delivered => "delivered",
            Fate::LostRandom => "lost-random",
            Fate::LostOutage => "lost-outage",
            Fate::InFlight => "in-flight",
        }
    }

    /// Lost, either way.
    pub fn is_lost(self) -> bool {
        matches!(self, Fate::LostRandom | Fate::LostOutage)
    }
}

/// The model's decision on one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// `T(t_send)`, s.
    pub nominal_delay_s: f64,
    /// The random extra delay drawn, s (0 when lost).
    pub jitter_s: f64,
    /// `Some(due_s)` if delivered (simulation time, s), `None` if lost.
    pub due_s: Option<f64>,
    /// Why it was lost, if it was.
    pub lost: Option<Fate>,
}

impl Decision {
    /// The sample's fate in a run that ends at `end_s`.
    pub fn fate(&self, end_s: f64) -> Fate {
        match (self.lost, self.due_s) {
            (Some(f), _) => f,
            (None, Some(due)) if crate::tick::released_by(due, end_s) => Fate::Delivered,
            _ => Fate::InFlight,
        }
    }
}

/// One direction of the channel: the delay profile and impairments of `from`'s samples.
#[derive(Debug, Clone)]
pub struct ChannelModel {
    from: Side,
    delay: DelayProfile,
    config: ChannelConfig,
    last_due_s: f64,
}

impl ChannelModel {
    /// The direction of `from`'s samples in `sc` (`Tm` from the master, `Ts` from the slave).
    pub fn new(sc: &Scenario, from: Side) -> ChannelModel {
        ChannelModel::with(from, sc.delay_from(from).clone(), sc.channel.clone())
    }

    /// The direction of `from`'s samples with `delay` and `config`.
    pub fn with(from: Side, delay: DelayProfile, config: ChannelConfig) -> ChannelModel {
        ChannelModel {
            from,
            delay,
            config,
            last_due_s: f64::NEG_INFINITY,
        }
    }

    /// Whose samples this direction carries.
    pub fn from(&self) -> Side {
        self.from
    }

    /// A lower bound of every due time minus its send time, s: the lookahead a receiver gets
    /// for free (jitter and keep-order only ever add delay).
    pub fn min_delay_s(&self) -> f64 {
        self.delay.lower_bound_s()
    }

    /// An upper bound of every due time minus its send time, s (keep-order never holds a
    /// sample back past the latest due time before it, which obeys the same bound).
    pub fn max_delay_s(&self) -> f64 {
        self.delay.upper_bound_s() + self.config.jitter_s
    }

    /// Decide sample `seq`, sent at `t_send_s`. Samples must be decided in sequence order
    /// (what `keep-order` needs); a sample that never reaches the channel is simply skipped.
    pub fn decide(&mut self, seq: u64, t_send_s: f64) -> Decision {
        let nominal_delay_s = self.delay.delay_s(t_send_s);
        let lost = |fate| Decision {
            nominal_delay_s,
            jitter_s: 0.0,
            due_s: None,
            lost: Some(fate),
        };
        if self.config.in_outage(self.from, t_send_s) {
            return lost(Fate::LostOutage);
        }
        let random = self.config.loss_probability > 0.0 || self.config.jitter_s > 0.0;
        let draws = random.then(|| SampleDraws::of(self.config.seed, self.from, seq));
        if let Some(d) = &draws {
            if d.uniform(Draw::Loss) < self.config.loss_probability {
                return lost(Fate::LostRandom);
            }
        }
        let jitter_s = match &draws {
            Some(d) if self.config.jitter_s > 0.0 => d.uniform(Draw::Jitter) * self.config.jitter_s,
            _ => 0.0,
        };
        let mut due_s = t_send_s + nominal_delay_s + jitter_s;
        if self.config.reorder == Reorder::KeepOrder {
            due_s = due_s.max(self.last_due_s);
        }
        self.last_due_s = self.last_due_s.max(due_s);
        Decision {
            nominal_delay_s,
            jitter_s,
            due_s: Some(due_s),
            lost: None,
        }
    }
}

/// One `channel.csv` row: what happened to one sample. Written by the channel emulator and by
/// `teleop sim --delay-model sampled`; the first seven columns are the model's and agree
/// between the two for the same scenario and seed, the last three are the emulator's
/// real-time measurements (empty offline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelRecord {
    /// `master_to_slave` or `slave_to_master`.
    pub direction: String,
    /// The sender's sequence number.
    pub seq: u64,
    /// Simulation time of sending, s.
    pub t_send_s: f64,
    /// `T(t_send)`, s.
    pub nominal_delay_s: f64,
    /// The random extra delay, s.
    pub jitter_s: f64,
    /// Due time (simulation time, s); empty if lost.
    pub due_s: Option<f64>,
    /// `delivered`, `lost-random`, `lost-outage` or `in-flight`.
    pub fate: Fate,
    /// `epoch + due`, ns since the Unix epoch (real-time runs, delivered samples).
    pub due_unix_ns: Option<u64>,
    /// When the emulator published it, ns since the Unix epoch (real-time runs).
    pub published_unix_ns: Option<u64>,
    /// Publication time minus the time it was scheduled for (`due - lead`, or its arrival if
    /// later), us.
    pub error_us: Option<f64>,
}

impl ChannelRecord {
    /// The model's part of a row.
    pub fn of(from: Side, seq: u64, t_send_s: f64, d: &Decision, end_s: f64) -> ChannelRecord {
        ChannelRecord {
            direction: direction_name(from).to_string(),
            seq,
            t_send_s,
            nominal_delay_s: d.nominal_delay_s,
            jitter_s: d.jitter_s,
            due_s: d.due_s,
            fate: d.fate(end_s),
            due_unix_ns: None,
            published_unix_ns: None,
            error_us: None,
        }
    }

    /// The model's columns only, for comparing runs: equal for the same scenario and seed.
    pub fn model_part(&self) -> (String, u64, u64, u64, u64, Option<u64>, Fate) {
        (
            self.direction.clone(),
            self.seq,
            self.t_send_s.to_bits(),
            self.nominal_delay_s.to_bits(),
            self.jitter_s.to_bits(),
            self.due_s.map(f64::to_bits),
            self.fate,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Outage;

    fn config(loss: f64, jitter: f64, reorder: Reorder, seed: u64) -> ChannelConfig {
        ChannelConfig {
            loss_probability: loss,
            jitter_s: jitter,
            reorder,
            seed,
            outages: Vec::new(),
        }
    }

    fn paper_tm() -> DelayProfile {
        DelayProfile::Sinusoid {
            offset_s: 0.3,
            amplitude_s: 0.2,
            omega_rad_s: 1.0,
            phase_rad: 0.0,
        }
    }

    #[test]
    fn a_perfect_channel_delivers_at_t_send_plus_t_of_t_send() {
        let delay = paper_tm();
        let mut d = ChannelModel::with(
            Side::Master,
            delay.clone(),
            config(0.0, 0.0, Reorder::KeepOrder, 1),
        );
        for i in 0..1000 {
            let t = i as f64 * 0.01;
            let dec = d.decide(i, t);
            assert_eq!(dec.due_s, Some(t + delay.delay_s(t)));
            assert_eq!(dec.lost, None);
        }
    }

    #[test]
    fn loss_rate_is_close_to_the_configured_probability() {
        let mut d = ChannelModel::with(
            Side::Master,
            DelayProfile::Constant { delay_s: 0.1 },
            config(0.1, 0.0, Reorder::KeepOrder, 7),
        );
        let n = 100_000;
        let lost = (0..n)
            .filter(|i| d.decide(*i, *i as f64 * 1e-3).lost.is_some())
            .count();
        // Binomial: the standard deviation of the rate is 0.095 %; 0.5 % is more than 5 sigma.
        let rate = lost as f64 / n as f64;
        assert!((rate - 0.1).abs() < 0.005, "loss rate {rate}");
    }

    /// The determinism contract: a sample's draws depend on (seed, direction, seq) only, not on
    /// which samples were decided before it or in which order directions were created.
    #[test]
    fn fates_are_a_function_of_seed_direction_and_sequence_number() {
        let model = |seed| {
            ChannelModel::with(
                Side::Slave,
                DelayProfile::Constant { delay_s: 0.5 },
                config(0.2, 0.05, Reorder::Allow, seed),
            )
        };
        let all: Vec<Decision> = {
            let mut m = model(7);
            (0..2000).map(|i| m.decide(i, i as f64 * 1e-3)).collect()
        };
        // Every third sample only, in a fresh model: the same decisions for those samples.
        let mut m = model(7);
        for i in (0..2000).step_by(3) {
            assert_eq!(m.decide(i, i as f64 * 1e-3), all[i as usize], "sample {i}");
        }
        // Backwards: the same too (no keep-order state with `allow`).
        let mut m = model(7);
        for i in (0..2000).rev() {
            assert_eq!(m.decide(i, i as f64 * 1e-3), all[i as usize], "sample {i}");
        }
        // Another seed: other draws.
        let mut m = model(8);
        let differ = (0..2000)
            .filter(|&i| m.decide(i, i as f64 * 1e-3) != all[i as usize])
            .count();
        assert!(differ > 1500, "only {differ} of 2000 decisions differ");
        // The other direction under the same seed: other draws as well.
        let a = SampleDraws::of(7, Side::Master, 5).uniform(Draw::Loss);
        let b = SampleDraws::of(7, Side::Slave, 5).uniform(Draw::Loss);
        assert_ne!(a, b);
    }

    #[test]
    fn keep_order_never_delivers_out_of_order_and_allow_does() {
        let run = |reorder| {
            let mut d = ChannelModel::with(
                Side::Master,
                DelayProfile::Constant { delay_s: 0.1 },
                config(0.0, 0.01, reorder, 3),
            );
            let dues: Vec<f64> = (0..1000)
                .map(|i| d.decide(i, i as f64 * 1e-3).due_s.expect("no loss"))
                .collect();
            dues.windows(2).filter(|w| w[1] < w[0]).count()
        };
        assert_eq!(run(Reorder::KeepOrder), 0);
        assert!(run(Reorder::Allow) > 100);
    }

    #[test]
    fn outages_are_lost_before_any_draw_and_fates_name_the_cause() {
        let mut c = config(0.5, 0.0, Reorder::KeepOrder, 1);
        c.outages.push(Outage {
            from: Some(Side::Master),
            start_s: 1.0,
            end_s: 2.0,
        });
        let mut d = ChannelModel::with(Side::Master, DelayProfile::Constant { delay_s: 0.1 }, c);
        for i in 0..3000u64 {
            let t = i as f64 * 1e-3;
            let dec = d.decide(i, t);
            if (1.0..2.0).contains(&t) {
                assert_eq!(dec.fate(3.0), Fate::LostOutage);
            } else {
                assert_ne!(dec.fate(3.0), Fate::LostOutage);
            }
        }
        // Due after the end of the run: in flight.
        let dec = d.decide(3000, 3.0);
        if dec.lost.is_none() {
            assert_eq!(dec.fate(3.0), Fate::InFlight);
            assert_eq!(dec.fate(3.1), Fate::Delivered);
        }
    }

    #[test]
    fn the_lower_and_upper_bounds_hold_for_every_sample() {
        let mut d = ChannelModel::with(Side::Slave, paper_tm(), config(0.1, 0.02, Reorder::KeepOrder, 9));
        for i in 0..20_000u64 {
            let t = i as f64 * 1e-3;
            if let Some(due) = d.decide(i, t).due_s {
                assert!(due - t >= d.min_delay_s() - 1e-12, "sample {i}");
                assert!(due - t <= d.max_delay_s() + 1e-12, "sample {i}");
            }
        }
    }
}
