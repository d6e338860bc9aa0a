//! What the emulator writes: `channel.csv` (one row per sample received, streamed to disk as
//! each sample's fate becomes final) and `channel.json` (per-direction figures).

use crate::relay::side_index;
use anyhow::Result;
use common::channel::{ChannelRecord, Fate};
use common::Side;
use net::files::CsvWriter;
use net::stats::{Spread, TimingSeries};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Per-direction figures of `channel.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DirectionReport {
    /// Samples received from the sender.
    pub samples: u64,
    /// Samples delivered within the run (fate `delivered`).
    pub delivered: u64,
    /// Of those, samples actually republished (all of them, unless the run was cut short).
    pub published: u64,
    /// Samples lost at random (`loss_probability`).
    pub lost_random: u64,
    /// Samples lost to a scheduled outage.
    pub lost_outage: u64,
    /// Samples dropped at a full queue (`limit_packets`).
    #[serde(default)]
    pub lost_queue: u64,
    /// Samples a per-packet trace records as lost.
    #[serde(default)]
    pub lost_trace: u64,
    /// Samples whose only copy was corrupted.
    #[serde(default)]
    pub corrupted: u64,
    /// Samples the channel sent twice.
    #[serde(default)]
    pub duplicated: u64,
    /// Copies relayed with a flipped bit (the receiver must reject each).
    #[serde(default)]
    pub corrupted_copies_relayed: u64,
    /// Copies published, duplicates and corrupted ones included.
    #[serde(default)]
    pub copies_published: u64,
    /// Samples due after the run's end (fate `in-flight`).
    pub in_flight: u64,
    /// Delivered samples still queued, unpublished, when the emulator stopped.
    pub pending_at_end: u64,
    /// Publication time minus the time it was scheduled for (due minus the lead, or its
    /// arrival if that is later), us (real time only; percentiles to 3 significant digits,
    /// `net::stats::TimingSeries`).
    pub error_us: Spread,
}

/// `channel.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelReport {
    /// Session name.
    pub session: String,
    /// The run ended normally (both arms finished).
    pub completed: bool,
    /// Why not, if not.
    pub reason: Option<String>,
    /// t = 0, ns since the Unix epoch.
    pub epoch_unix_ns: u64,
    /// `real` or `lockstep`.
    #[serde(default)]
    pub clock: net::wire::ClockMode,
    /// How far ahead of its due instant a sample is relayed in real time, us.
    #[serde(default)]
    pub lead_us: f64,
    /// Master to slave (`Tm`).
    pub master_to_slave: DirectionReport,
    /// Slave to master (`Ts`).
    pub slave_to_master: DirectionReport,
    /// Refused payloads by reason.
    pub rejected: BTreeMap<String, u64>,
    /// The emulator ran in secure mode (`--tls`: mutual TLS and access control).
    #[serde(default)]
    pub secure: bool,
    /// Lockstep grants sent.
    #[serde(default)]
    pub grants: u64,
    /// CPU time used by the emulator process, s (user + system).
    pub cpu_time_s: f64,
    /// Peak resident memory of the process, MB.
    #[serde(default)]
    pub peak_rss_mb: f64,
    /// What went to `run.mcap` and the live view (absent with `--no-record` and no `--live`).
    #[serde(default)]
    pub recording: Option<crate::record::RecordReport>,
}

/// The `channel.csv` writer and the running figures of each direction.
pub struct ChannelLog {
    csv: CsvWriter<ChannelRecord>,
    dirs: [Counts; 2],
    /// Where each final record also goes (`run.mcap`, the live view).
    pub recorder: Option<crate::record::RecordTx>,
}

#[derive(Default)]
struct Counts {
    report: DirectionReport,
    /// Bounded: one value per published sample would grow with the run.
    errors_us: TimingSeries,
}

impl ChannelLog {
    /// Create `path` (its header is written with the first row).
    pub fn create(path: &Path) -> Result<ChannelLog> {
        Ok(ChannelLog {
            csv: CsvWriter::create(path)?,
            dirs: Default::default(),
            recorder: None,
        })
    }

    /// A sample arrived from `from`.
    pub fn received(&mut self, from: Side) {
        self.dirs[side_index(from)].report.samples += 1;
    }

    /// A copy with a flipped bit is about to be relayed.
    pub fn corrupted_copy(&mut self, from: Side) {
        self.dirs[side_index(from)].report.corrupted_copies_relayed += 1;
    }

    /// A copy was published.
    pub fn copy_published(&mut self, from: Side) {
        self.dirs[side_index(from)].report.copies_published += 1;
    }

    /// A sample's fate is final: count it and write its row.
    pub fn record(&mut self, from: Side, r: &ChannelRecord) {
        let d = &mut self.dirs[side_index(from)];
        match r.fate {
            Fate::Delivered => {
                d.report.delivered += 1;
                if r.published_unix_ns.is_some() {
                    d.report.published += 1;
                } else {
                    d.report.pending_at_end += 1;
                }
            }
            Fate::LostRandom => d.report.lost_random += 1,
            Fate::LostOutage => d.report.lost_outage += 1,
            Fate::LostQueue => d.report.lost_queue += 1,
            Fate::LostTrace => d.report.lost_trace += 1,
            Fate::Corrupted => d.report.corrupted += 1,
            Fate::InFlight => d.report.in_flight += 1,
        }
        d.report.duplicated += r.duplicate_due_s.is_some() as u64;
        if let Some(e) = r.error_us {
            d.errors_us.record_us(e);
        }
        if let Err(e) = self.csv.write(r) {
            tracing::warn!("channel-emulator: {e:#}");
        }
        if let Some(tx) = &self.recorder {
            tx.send(crate::record::Item::Channel(
                r.clone(),
                tx.publish_ns(r.published_unix_ns),
            ));
        }
    }

    /// Flush the file and return the figures of both directions (the counts start again).
    pub fn finish(&mut self) -> Result<[DirectionReport; 2]> {
        self.csv.flush()?;
        Ok(std::mem::take(&mut self.dirs).map(|mut d| {
            d.report.error_us = d.errors_us.spread();
            d.report
        }))
    }
}
