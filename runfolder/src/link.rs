//! The folder of `teleop link` (the space link put between two ROS 2 domains): `channel.csv`,
//! one [`LinkRecord`] per message, and `summary.json`, a [`LinkSummary`]. The model's columns
//! are `common::channel`'s decision for the message's place in its direction and its arrival
//! instant: recomputed from `scenario.toml` and the `t_send_s` column, they are equal bit for
//! bit (tested).

use crate::timing::Spread;
use common::channel::Fate;
use serde::{Deserialize, Serialize};

/// A direction of the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkDirection {
    /// `--topic`s: from `--from-domain` to `--to-domain`, on `[delay.master_to_slave]` and
    /// `[channel.master_to_slave]` (the operator's side sends).
    Forward,
    /// `--reverse-topic`s: back, on `[delay.slave_to_master]` and `[channel.slave_to_master]`.
    Reverse,
}

impl LinkDirection {
    /// Both, in order.
    pub const ALL: [LinkDirection; 2] = [LinkDirection::Forward, LinkDirection::Reverse];

    /// `forward` or `reverse`.
    pub fn name(self) -> &'static str {
        match self {
            LinkDirection::Forward => "forward",
            LinkDirection::Reverse => "reverse",
        }
    }

    /// The side of the channel model whose direction this one runs on.
    pub fn sender(self) -> common::Side {
        match self {
            LinkDirection::Forward => common::Side::Master,
            LinkDirection::Reverse => common::Side::Slave,
        }
    }
}

/// What became of one message: the channel model's fate, or the link's own refusal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinkFate {
    /// An intact copy was republished at its due time.
    Delivered,
    /// Lost at random.
    LostRandom,
    /// Lost to a scheduled outage.
    LostOutage,
    /// Dropped at the model's full queue (`limit_packets`).
    LostQueue,
    /// Recorded as lost in the per-packet trace.
    LostTrace,
    /// Its only copy was corrupted (a receiver would reject it: not republished).
    Corrupted,
    /// Still held when the link stopped: never republished.
    InFlight,
    /// Not held: the direction already held `--max-held-mb` of messages (the link's memory
    /// bound, not the model's fate).
    OverBudget,
}

impl LinkFate {
    /// Every fate, in the order they are declared.
    pub const ALL: [LinkFate; 8] = [
        LinkFate::Delivered,
        LinkFate::LostRandom,
        LinkFate::LostOutage,
        LinkFate::LostQueue,
        LinkFate::LostTrace,
        LinkFate::Corrupted,
        LinkFate::InFlight,
        LinkFate::OverBudget,
    ];

    /// The name in `channel.csv` and `summary.json` (the model's fates keep theirs,
    /// [`Fate::name`]).
    pub fn name(self) -> &'static str {
        match self {
            LinkFate::OverBudget => "over-budget",
            LinkFate::Delivered => Fate::Delivered.name(),
            LinkFate::LostRandom => Fate::LostRandom.name(),
            LinkFate::LostOutage => Fate::LostOutage.name(),
            LinkFate::LostQueue => Fate::LostQueue.name(),
            LinkFate::LostTrace => Fate::LostTrace.name(),
            LinkFate::Corrupted => Fate::Corrupted.name(),
            LinkFate::InFlight => Fate::InFlight.name(),
        }
    }
}

impl From<Fate> for LinkFate {
    fn from(f: Fate) -> LinkFate {
        match f {
            Fate::Delivered => LinkFate::Delivered,
            Fate::LostRandom => LinkFate::LostRandom,
            Fate::LostOutage => LinkFate::LostOutage,
            Fate::LostQueue => LinkFate::LostQueue,
            Fate::LostTrace => LinkFate::LostTrace,
            Fate::Corrupted => LinkFate::Corrupted,
            Fate::InFlight => LinkFate::InFlight,
        }
    }
}

/// One `channel.csv` row of a link: one message, written when its fate is settled (at its
/// first copy's publication, at once when lost, at the end when still held), so rows are in
/// settling order: sort by `direction, seq` for arrival order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkRecord {
    /// `forward` or `reverse`.
    pub direction: LinkDirection,
    /// The message's place in its direction (both directions count from 0): the channel
    /// model's sequence number.
    pub seq: u64,
    /// The ROS 2 topic, fully qualified.
    pub topic: String,
    /// Its type as the data key names it (`std_msgs::msg::dds_::String_`).
    pub type_name: String,
    /// The publisher's sequence number from its rmw_zenoh attachment (empty without one).
    pub source_seq: Option<i64>,
    /// The payload's size (CDR, forwarded unchanged), bytes.
    pub bytes: u64,
    /// Arrival at the link, s after its start (the model's send time).
    pub t_send_s: f64,
    /// `T` of the message, s.
    pub nominal_delay_s: f64,
    /// The jitter of the first copy, s.
    pub jitter_s: f64,
    /// Due time of the first copy, s after the start; empty if nothing was sent.
    pub due_s: Option<f64>,
    /// Due time of the duplicate, if the model sent one.
    pub duplicate_due_s: Option<f64>,
    /// The first copy was corrupted (1) or not (0).
    pub corrupted: u8,
    /// What became of it.
    pub fate: LinkFate,
    /// When its first intact copy was republished, s after the start.
    pub published_s: Option<f64>,
    /// That instant minus its due time, us.
    pub error_us: Option<f64>,
}

/// One topic of a direction in `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkTopic {
    /// Fully qualified.
    pub topic: String,
    /// The types seen on it (DDS names with their RIHS01 hashes), as `type_name@hash`.
    pub types: Vec<String>,
    /// Messages received from the source domain.
    pub received: u64,
    /// Of those, republished on the far domain.
    pub delivered: u64,
    /// Bytes received.
    pub bytes: u64,
}

/// One direction's figures in `summary.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkDirectionReport {
    /// Its topics.
    pub topics: Vec<LinkTopic>,
    /// Messages received.
    pub received: u64,
    /// Messages by fate (every fate, zeros included).
    pub fates: std::collections::BTreeMap<String, u64>,
    /// Copies republished (duplicates included).
    pub copies_published: u64,
    /// Of those, copies Zenoh refused to publish (logged).
    pub publish_errors: u64,
    /// Messages received whose far side could not be declared (logged): not decided, not in
    /// `channel.csv`, so `received` = the fates' sum + this.
    pub unroutable: u64,
    /// The most bytes held at once.
    pub held_peak_bytes: u64,
    /// The most messages held at once.
    pub held_peak_messages: u64,
    /// Republication instant minus due time, us (first copies).
    pub error_us: Spread,
}

/// `summary.json` of `teleop link`, written last, atomically.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    /// It ran its `--duration-s` (false: stopped by a signal, or without a duration).
    pub completed: bool,
    /// Why it stopped.
    pub reason: String,
    /// How long it carried messages, s.
    pub duration_s: f64,
    /// t = 0 of `t_send_s` and `due_s`, ns since the Unix epoch.
    pub epoch_unix_ns: u64,
    /// The ROS 2 domain of `--topic`s' publishers.
    pub from_domain: u32,
    /// The ROS 2 domain they are republished on.
    pub to_domain: u32,
    /// SHA-256 of `scenario.toml`.
    pub scenario_sha256: String,
    /// `--max-held-mb`, per direction, bytes.
    pub max_held_bytes: u64,
    /// CPU time of the whole process (user + system), s.
    pub cpu_time_s: f64,
    /// Its peak resident memory, MB.
    pub peak_rss_mb: f64,
    /// `--topic`s.
    pub forward: LinkDirectionReport,
    /// `--reverse-topic`s.
    pub reverse: LinkDirectionReport,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_fate_is_named_as_its_csv_column_spells_it() {
        for f in LinkFate::ALL {
            assert_eq!(
                serde_json::to_string(&f).unwrap(),
                format!("\"{}\"", f.name())
            );
        }
        for f in Fate::ALL {
            assert_eq!(LinkFate::from(f).name(), f.name());
        }
    }
}
