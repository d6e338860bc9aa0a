//! What the emulator writes: `channel.csv` (one row per sample received, streamed to disk as
//! each sample's fate becomes final) and `channel.json` (per-direction figures).

use crate::relay::side_index;
use anyhow::Result;
use common::channel::Fate;
use common::Side;
use net::stats::TimingSeries;
use runfolder::channel::ChannelRecord;
use runfolder::emulator::DirectionReport;
use std::path::Path;

/// The `channel.csv` writer and the running figures of each direction.
pub struct ChannelLog {
    csv: runfolder::channel::Writer,
    dirs: [Counts; 2],
    /// Where each final record also goes (`run.mcap`, the live view).
    pub recorder: Option<crate::record::RecordTx>,
    /// `channel.csv` could not be written (said once).
    write_failed: bool,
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
            csv: runfolder::channel::Writer::create(path)?,
            dirs: Default::default(),
            recorder: None,
            write_failed: false,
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
        // A file that cannot be written (a full disk) is said once; the relay goes on, as the
        // arms' control does, and the run fails at its end naming the file (`finish`).
        if let Err(e) = self.csv.write(r) {
            if !self.write_failed {
                self.write_failed = true;
                tracing::warn!("channel-emulator: {e:#}");
            }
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
