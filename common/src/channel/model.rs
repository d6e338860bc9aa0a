//! The model itself: each sample's decision (loss, duplication, corruption, jitter, the rate
//! limit's queue, the reorder rule) and its fate.

use super::{dist, DirectionConfig, Draw, Outage, SampleDraws};
use crate::delay::DelayProfile;
use crate::scenario::{Reorder, Scenario};
use crate::Side;
use serde::{Deserialize, Serialize};

/// What becomes of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fate {
    /// Delivered within the run: an intact copy was due by the last tick.
    Delivered,
    /// Lost at random (independent, correlated or Gilbert-Elliott loss).
    LostRandom,
    /// Lost to a scheduled outage (`[[channel.outage]]`).
    LostOutage,
    /// Dropped because `limit_packets` copies were already waiting.
    LostQueue,
    /// Recorded as lost in the per-packet trace the delays are replayed from.
    LostTrace,
    /// Its only copy was corrupted: the receiver rejected it.
    Corrupted,
    /// Sent, but due after the run's last tick: still in flight at the end.
    InFlight,
}

impl Fate {
    /// Every fate, in the order they are declared.
    pub const ALL: [Fate; 7] = [
        Fate::Delivered,
        Fate::LostRandom,
        Fate::LostOutage,
        Fate::LostQueue,
        Fate::LostTrace,
        Fate::Corrupted,
        Fate::InFlight,
    ];

    /// The fate named `name` in `channel.csv` ([`Fate::name`]), if any.
    pub fn from_name(name: &str) -> Option<Fate> {
        Fate::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The name used in `channel.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Fate::Delivered => "delivered",
            Fate::LostRandom => "lost-random",
            Fate::LostOutage => "lost-outage",
            Fate::LostQueue => "lost-queue",
            Fate::LostTrace => "lost-trace",
            Fate::Corrupted => "corrupted",
            Fate::InFlight => "in-flight",
        }
    }

    /// Lost, one way or another (nothing was sent).
    pub fn is_lost(self) -> bool {
        matches!(
            self,
            Fate::LostRandom | Fate::LostOutage | Fate::LostQueue | Fate::LostTrace
        )
    }
}

/// The model's decision on one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// `T` of this sample (the profile at `t_send`, or its per-packet delay), s.
    pub nominal_delay_s: f64,
    /// The jitter drawn for the first copy, s (0 when nothing was sent).
    pub jitter_s: f64,
    /// When the first copy is due (simulation time, s), if it was sent.
    pub due_s: Option<f64>,
    /// When the duplicate is due, if there is one.
    pub duplicate_due_s: Option<f64>,
    /// The first copy is corrupted.
    pub corrupted: bool,
    /// Why nothing was sent, if nothing was.
    pub lost: Option<Fate>,
    /// The draw that picks the corrupted bit (the emulator takes it modulo the payload's bits).
    pub corrupt_bit_draw: u64,
}

impl Decision {
    /// The intact copies' due times.
    pub fn intact_dues(&self) -> impl Iterator<Item = f64> {
        let first = if self.corrupted { None } else { self.due_s };
        first.into_iter().chain(self.duplicate_due_s)
    }

    /// The sample's fate in a run that ends at `end_s`.
    pub fn fate(&self, end_s: f64) -> Fate {
        if let Some(f) = self.lost {
            return f;
        }
        if self
            .intact_dues()
            .any(|d| crate::tick::released_by(d, end_s))
        {
            Fate::Delivered
        } else if self.corrupted && self.duplicate_due_s.is_none() {
            Fate::Corrupted
        } else {
            Fate::InFlight
        }
    }
}

/// Correlated uniform draws: a Gaussian-copula AR(1) chain (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Copula {
    a: f64,
    z: Option<f64>,
}

impl Copula {
    fn new(rho: f64) -> Copula {
        Copula {
            a: 2.0 * (std::f64::consts::PI * rho / 6.0).sin(),
            z: None,
        }
    }

    /// The next correlated uniform from the independent uniform `u`.
    fn next(&mut self, u: f64) -> f64 {
        if self.a == 0.0 {
            return u;
        }
        let eps = dist::normal_quantile(u.max(f64::MIN_POSITIVE));
        let z = match self.z {
            None => eps,
            Some(z0) => self.a * z0 + (1.0 - self.a * self.a).sqrt() * eps,
        };
        self.z = Some(z);
        dist::normal_cdf(z).min(1.0 - f64::EPSILON)
    }
}

/// The sequential part of a direction's randomness, advanced through every sequence number.
#[derive(Debug, Clone, PartialEq)]
struct Chain {
    next_seq: u64,
    jitter: Copula,
    loss: Copula,
    ge_bad: bool,
}

/// What the chain gives a sample.
#[derive(Debug, Clone, Copy)]
struct Step {
    jitter_u: f64,
    lost: bool,
}

/// One direction of the channel: the delay profile and impairments of `from`'s samples.
#[derive(Debug, Clone)]
pub struct ChannelModel {
    from: Side,
    delay: DelayProfile,
    config: DirectionConfig,
    outages: Vec<Outage>,
    chain: Chain,
    last_due_s: f64,
    link_free_s: f64,
    waiting: std::collections::VecDeque<f64>,
}

impl ChannelModel {
    /// The direction of `from`'s samples in `sc` (`Tm` from the master, `Ts` from the slave).
    pub fn new(sc: &Scenario, from: Side) -> ChannelModel {
        ChannelModel::with(
            from,
            sc.delay_from(from).clone(),
            sc.channel.direction(from).clone(),
            sc.channel.outages.clone(),
        )
    }

    /// The direction of `from`'s samples with `delay`, `config` and `outages`.
    pub fn with(
        from: Side,
        delay: DelayProfile,
        config: DirectionConfig,
        outages: Vec<Outage>,
    ) -> ChannelModel {
        ChannelModel {
            from,
            delay,
            chain: Chain {
                next_seq: 0,
                jitter: Copula::new(config.jitter_correlation),
                loss: Copula::new(config.loss_correlation),
                ge_bad: false,
            },
            config,
            outages,
            last_due_s: f64::NEG_INFINITY,
            link_free_s: f64::NEG_INFINITY,
            waiting: std::collections::VecDeque::new(),
        }
    }

    /// Whose samples this direction carries.
    pub fn from(&self) -> Side {
        self.from
    }

    /// The direction's impairments.
    pub fn config(&self) -> &DirectionConfig {
        &self.config
    }

    /// A lower bound of every due time minus its send time, s: the lookahead a receiver gets
    /// for free (keep-order and the rate only ever add delay).
    pub fn min_delay_s(&self) -> f64 {
        (self.delay.lower_bound_s() + self.config.jitter_range_s().0).max(0.0)
            + self.config.tx_time_s()
    }

    /// An upper bound of every due time minus its send time, s (infinite for a rate without a
    /// limit, whose queue may grow without end).
    pub fn max_delay_s(&self) -> f64 {
        let base = self.delay.upper_bound_s() + self.config.jitter_range_s().1.max(0.0);
        match (self.config.rate_bits_s, self.config.limit_packets) {
            (None, _) => base,
            (Some(_), Some(limit)) => base + (limit + 1) as f64 * self.config.tx_time_s(),
            (Some(_), None) => f64::INFINITY,
        }
    }

    /// Advance the chain through `seq` (and every number before it not yet seen).
    fn step(&mut self, seq: u64) -> Step {
        let c = &self.config;
        let sequential =
            c.jitter_correlation > 0.0 || c.loss_correlation > 0.0 || c.gilbert_elliott.is_some();
        let mut out = Step {
            jitter_u: 0.0,
            lost: false,
        };
        let first = if sequential {
            self.chain.next_seq.min(seq)
        } else {
            seq
        };
        for s in first..=seq {
            let d = SampleDraws::of(c.seed, self.from, s);
            let jitter_u = self.chain.jitter.next(d.uniform(Draw::Jitter));
            let lost = match c.gilbert_elliott {
                Some(ge) => {
                    let loss_p = if self.chain.ge_bad {
                        ge.one_minus_h
                    } else {
                        ge.one_minus_k
                    };
                    let lost = d.uniform(Draw::Loss) < loss_p;
                    let t = d.uniform(Draw::GeTransition);
                    self.chain.ge_bad = if self.chain.ge_bad {
                        t >= ge.r
                    } else {
                        t < ge.p
                    };
                    lost
                }
                None => self.chain.loss.next(d.uniform(Draw::Loss)) < c.loss_probability,
            };
            out = Step { jitter_u, lost };
        }
        self.chain.next_seq = self.chain.next_seq.max(seq + 1);
        out
    }

    /// One copy, ready to leave at `ready_s`, through the link queue, the limit and the reorder
    /// rule: its due time, or `None` if the queue is full.
    fn enqueue(&mut self, t_send_s: f64, ready_s: f64) -> Option<f64> {
        if let Some(limit) = self.config.limit_packets {
            while self.waiting.front().is_some_and(|&d| d <= t_send_s) {
                self.waiting.pop_front();
            }
            if self.waiting.len() as u64 >= limit {
                return None;
            }
        }
        let mut due = ready_s;
        if self.config.rate_bits_s.is_some() {
            due = due.max(self.link_free_s) + self.config.tx_time_s();
            self.link_free_s = due;
        }
        if self.config.reorder == Reorder::KeepOrder {
            due = due.max(self.last_due_s);
        }
        self.last_due_s = self.last_due_s.max(due);
        if self.config.limit_packets.is_some() {
            // Kept sorted (dues rarely go backwards, and only with `allow`).
            let at = self.waiting.partition_point(|&d| d <= due);
            self.waiting.insert(at, due);
        }
        Some(due)
    }

    /// Decide sample `seq`, sent at `t_send_s`. Samples must be decided in increasing sequence
    /// order (a sample that never reaches the channel is simply skipped).
    pub fn decide(&mut self, seq: u64, t_send_s: f64) -> Decision {
        let nominal_delay_s = self.delay.delay_of(seq, t_send_s);
        let mut decision = Decision {
            nominal_delay_s,
            jitter_s: 0.0,
            due_s: None,
            duplicate_due_s: None,
            corrupted: false,
            lost: None,
            corrupt_bit_draw: 0,
        };
        let random = self.config.random();
        let step = if random {
            self.step(seq)
        } else {
            Step {
                jitter_u: 0.0,
                lost: false,
            }
        };
        if self.outages.iter().any(|o| {
            o.from.is_none_or(|f| f == self.from) && t_send_s >= o.start_s && t_send_s < o.end_s
        }) {
            decision.lost = Some(Fate::LostOutage);
            return decision;
        }
        if self.delay.lost_in_trace(seq) {
            decision.lost = Some(Fate::LostTrace);
            return decision;
        }
        if !random {
            decision.due_s = self.enqueue(t_send_s, t_send_s + nominal_delay_s);
            if decision.due_s.is_none() {
                decision.lost = Some(Fate::LostQueue);
            }
            return decision;
        }
        let c = self.config.clone();
        let d = SampleDraws::of(c.seed, self.from, seq);
        let duplicated = d.uniform(Draw::Duplicate) < c.duplicate_probability;
        let copies = 1 + duplicated as u8 - step.lost as u8;
        if copies == 0 {
            decision.lost = Some(Fate::LostRandom);
            return decision;
        }
        let jitter = |u: f64| c.jitter_s * c.jitter_distribution.quantile(u);
        // A delay is never negative: a draw below zero delivers at once, as netem sends a
        // packet whose time to send has passed. (Summed as t + T + jitter, left to right.)
        let ready = |j: f64| {
            if nominal_delay_s + j >= 0.0 {
                t_send_s + nominal_delay_s + j
            } else {
                t_send_s
            }
        };
        decision.jitter_s = if c.jitter_s > 0.0 {
            jitter(step.jitter_u)
        } else {
            0.0
        };
        decision.due_s = self.enqueue(t_send_s, ready(decision.jitter_s));
        if decision.due_s.is_none() {
            decision.lost = Some(Fate::LostQueue);
            return decision;
        }
        decision.corrupted = d.uniform(Draw::Corrupt) < c.corrupt_probability;
        decision.corrupt_bit_draw = d.bits(Draw::CorruptBit);
        if copies == 2 {
            let j = if c.jitter_s > 0.0 {
                jitter(d.uniform(Draw::DuplicateJitter))
            } else {
                0.0
            };
            decision.duplicate_due_s = self.enqueue(t_send_s, ready(j));
        }
        decision
    }
}

/// What the model decided for one sample, as the run folder records it (a `channel.csv` row's
/// model columns: `runfolder::channel::ChannelRecord` adds the emulator's wall-clock ones).
/// Equal for the same scenario and seed, offline and distributed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleFate {
    /// The sender.
    pub from: Side,
    /// The sender's sequence number.
    pub seq: u64,
    /// Simulation time of sending, s.
    pub t_send_s: f64,
    /// `T` of the sample, s.
    pub nominal_delay_s: f64,
    /// The jitter of the first copy, s.
    pub jitter_s: f64,
    /// Due time of the first copy (simulation time, s); `None` if nothing was sent.
    pub due_s: Option<f64>,
    /// The sample's fate.
    pub fate: Fate,
    /// Due time of the duplicate, if the channel sent one.
    pub duplicate_due_s: Option<f64>,
    /// The first copy was corrupted.
    pub corrupted: bool,
}

impl SampleFate {
    /// The fate of sample `seq` of `from`, sent at `t_send_s`, decided `d`, in a run that
    /// ends at `end_s`.
    pub fn of(from: Side, seq: u64, t_send_s: f64, d: &Decision, end_s: f64) -> SampleFate {
        SampleFate {
            from,
            seq,
            t_send_s,
            nominal_delay_s: d.nominal_delay_s,
            jitter_s: d.jitter_s,
            due_s: d.due_s,
            fate: d.fate(end_s),
            duplicate_due_s: d.duplicate_due_s,
            corrupted: d.corrupted,
        }
    }
}
