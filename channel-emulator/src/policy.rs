//! The channel's policy, pure: when a sample is due, or whether it is lost. Randomness comes
//! from a seeded generator, so a scenario's losses and jitter are the same on every run.

use common::delay::DelayProfile;
use common::scenario::{ChannelConfig, Reorder};
use common::Side;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// What happens to one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fate {
    /// Deliver at `due_s` (simulation time); `nominal_delay_s` is `T(t_send)`.
    Deliver {
        /// `T(t_send)`, s.
        nominal_delay_s: f64,
        /// Delivery time, s after t = 0.
        due_s: f64,
    },
    /// Lost.
    Drop {
        /// `T(t_send)`, s.
        nominal_delay_s: f64,
    },
}

/// One direction of the channel.
#[derive(Debug, Clone)]
pub struct Direction {
    from: Side,
    delay: DelayProfile,
    config: ChannelConfig,
    rng: StdRng,
    last_due_s: f64,
}

impl Direction {
    /// The direction of `from`'s samples with delay `delay`; `stream` separates the random
    /// streams of directions.
    pub fn new(from: Side, delay: DelayProfile, config: ChannelConfig, stream: u64) -> Self {
        Direction {
            from,
            delay,
            rng: StdRng::seed_from_u64(config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ stream),
            config,
            last_due_s: f64::NEG_INFINITY,
        }
    }

    /// Decide the fate of a sample sent at `t_send_s`.
    pub fn fate(&mut self, t_send_s: f64) -> Fate {
        let nominal_delay_s = self.delay.delay_s(t_send_s);
        if self.config.in_outage(self.from, t_send_s) {
            return Fate::Drop { nominal_delay_s };
        }
        if self.config.loss_probability > 0.0
            && self.rng.random::<f64>() < self.config.loss_probability
        {
            return Fate::Drop { nominal_delay_s };
        }
        let jitter_s = if self.config.jitter_s > 0.0 {
            self.rng.random::<f64>() * self.config.jitter_s
        } else {
            0.0
        };
        let mut due_s = t_send_s + nominal_delay_s + jitter_s;
        if self.config.reorder == Reorder::KeepOrder {
            due_s = due_s.max(self.last_due_s);
        }
        self.last_due_s = self.last_due_s.max(due_s);
        Fate::Deliver {
            nominal_delay_s,
            due_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(loss: f64, jitter: f64, reorder: Reorder) -> ChannelConfig {
        ChannelConfig {
            loss_probability: loss,
            jitter_s: jitter,
            reorder,
            seed: 7,
            outages: Vec::new(),
        }
    }

    #[test]
    fn a_perfect_channel_delivers_at_t_send_plus_t_of_t_send() {
        let delay = DelayProfile::Sinusoid {
            offset_s: 0.3,
            amplitude_s: 0.2,
            omega_rad_s: 1.0,
            phase_rad: 0.0,
        };
        let mut d = Direction::new(
            Side::Master,
            delay.clone(),
            config(0.0, 0.0, Reorder::KeepOrder),
            0,
        );
        for i in 0..1000 {
            let t = i as f64 * 0.01;
            assert_eq!(
                d.fate(t),
                Fate::Deliver {
                    nominal_delay_s: delay.delay_s(t),
                    due_s: t + delay.delay_s(t)
                }
            );
        }
    }

    #[test]
    fn loss_rate_is_close_to_the_configured_probability() {
        let mut d = Direction::new(
            Side::Master,
            DelayProfile::Constant { delay_s: 0.1 },
            config(0.1, 0.0, Reorder::KeepOrder),
            0,
        );
        let n = 100_000;
        let lost = (0..n)
            .filter(|i| matches!(d.fate(*i as f64 * 1e-3), Fate::Drop { .. }))
            .count();
        let rate = lost as f64 / n as f64;
        assert!((rate - 0.1).abs() < 0.005, "loss rate {rate}");
    }

    #[test]
    fn keep_order_never_delivers_out_of_order_and_allow_does() {
        let run = |reorder| {
            let mut d = Direction::new(
                Side::Master,
                DelayProfile::Constant { delay_s: 0.1 },
                config(0.0, 0.01, reorder),
                0,
            );
            let dues: Vec<f64> = (0..1000)
                .map(|i| match d.fate(i as f64 * 1e-3) {
                    Fate::Deliver { due_s, .. } => due_s,
                    Fate::Drop { .. } => unreachable!(),
                })
                .collect();
            dues.windows(2).filter(|w| w[1] < w[0]).count()
        };
        assert_eq!(run(Reorder::KeepOrder), 0);
        assert!(run(Reorder::Allow) > 100);
    }
}
