//! A finished distributed run judged against its offline twin in bounded memory: the arms'
//! logs are merged row by row into `trajectory.csv` while the offline sampled-delay run of the
//! same scenario is simulated beside them, each offline row and channel record compared with
//! the run's as it is produced. Nothing of either run is held beyond what the order of
//! `channel.csv` needs (a record is written when its sample is published, up to the delay after
//! it was sent), so an hour's run is judged in the memory of a minute's.

use anyhow::{bail, Context, Result};
use common::environment::ContactStats;
use common::metrics::passivity::PortFigures;
use common::metrics::{MetricsStream, RunMetrics};
use common::scenario::Scenario;
use common::sim::{simulate_into, DelayModel, Sink, TrajectoryRow};
use runfolder::arm::ArmRow;
use runfolder::channel::ChannelRecord;
use runfolder::files::csv_rows;
use runfolder::trajectory;
use std::collections::HashMap;
use std::path::Path;

/// What the comparison found.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The run's figures, from its merged rows.
    pub metrics: RunMetrics,
    /// The offline run's figures.
    pub offline_metrics: RunMetrics,
    /// Rows that differ in any column, bit for bit (a row only one run has counts too).
    pub rows_differing: u64,
    /// Largest distance between the two runs' positions (either arm) at a row both have, m.
    pub max_deviation_m: f64,
    /// Samples whose model columns differ (a sample only one run has counts too).
    pub channel_differing: u64,
    /// The first of them in `(direction, seq)` order.
    pub first_channel_difference: Option<String>,
}

type Rows = Box<dyn Iterator<Item = Result<ArmRow>>>;

/// Merge `master.csv` and `slave.csv` of `dir` into `trajectory.csv` (written beside them,
/// atomically: a temporary file renamed once every row is in) and compare the run, rows and
/// `channel.csv`, with the offline sampled run of `sc`. `ends` are the slave's contact and both
/// ports' energy figures, from the arms' reports; `contact` is the slave's contact
/// figures from its report.
pub fn compare_with_offline(
    dir: &Path,
    sc: &Scenario,
    contact: ContactStats,
    ports: [PortFigures; 2],
) -> Result<Comparison> {
    let tmp_path = dir.join("trajectory.csv.tmp");
    let judged = judge_into(dir, &tmp_path, sc, (contact, ports));
    if judged.is_err() {
        // Nothing half-written is left behind (an earlier `trajectory.csv` stays as it was).
        let _ = std::fs::remove_file(&tmp_path);
    }
    judged
}

fn judge_into(
    dir: &Path,
    tmp_path: &Path,
    sc: &Scenario,
    (contact, ports): (ContactStats, [PortFigures; 2]),
) -> Result<Comparison> {
    let final_path = dir.join("trajectory.csv");
    let mut judge = Judge {
        run: MergedRows {
            sc,
            master: read_ahead(Box::new(csv_rows(&dir.join("master.csv"))?)),
            slave: read_ahead(Box::new(csv_rows(&dir.join("slave.csv"))?)),
            rows: 0,
        },
        out: trajectory::Writer::for_scenario(tmp_path, sc)?,
        run_metrics: MetricsStream::new(sc),
        offline_metrics: MetricsStream::new(sc),
        rows_differing: 0,
        max_deviation_m: 0.0,
        channel_file: read_ahead(runfolder::channel::rows(&dir.join("channel.csv"))?),
        channel: ChannelComparison::default(),
        error: None,
    };
    let offline_end =
        simulate_into(sc, DelayModel::Sampled, &mut judge).context("the offline comparison run")?;
    if let Some(e) = judge.error.take() {
        return Err(e);
    }
    // What the run has beyond the offline run: every such row and record differs.
    while let Some(r) = judge.run.next_row()? {
        judge.run_only_row(&r)?;
    }
    for rec in judge.channel_file.by_ref() {
        judge.channel.run(rec?);
    }
    let Judge {
        out,
        run_metrics,
        offline_metrics,
        rows_differing,
        max_deviation_m,
        channel,
        ..
    } = judge;
    out.finish()?;
    std::fs::rename(tmp_path, &final_path)
        .with_context(|| format!("renaming to {}", final_path.display()))?;
    let (channel_differing, first_channel_difference) = channel.finish();
    Ok(Comparison {
        metrics: run_metrics.finish(contact, Some(ports)),
        offline_metrics: offline_metrics.finish(offline_end.contact, offline_end.ports),
        rows_differing,
        max_deviation_m,
        channel_differing,
        first_channel_difference,
    })
}

/// `rows` parsed on a thread of their own, a bounded read-ahead: the files are parsed on the
/// other core while this one runs the offline twin (parsing `channel.csv` and the arms' logs
/// was more than half of the judging's instructions), in memory that does not grow with the
/// run. Dropping the iterator ends the thread at its next row.
fn read_ahead<T: Send + 'static>(
    rows: Box<dyn Iterator<Item = Result<T>> + Send>,
) -> Box<dyn Iterator<Item = Result<T>>> {
    const AHEAD: usize = 1024;
    let (tx, rx) = std::sync::mpsc::sync_channel(AHEAD);
    let spawned = std::thread::Builder::new()
        .name("read-ahead".into())
        .spawn(move || {
            for row in rows {
                if tx.send(row).is_err() {
                    return;
                }
            }
        });
    match spawned {
        Ok(_) => Box::new(rx.into_iter()),
        Err(e) => Box::new(std::iter::once(Err(anyhow::anyhow!(
            "starting a reader thread: {e}"
        )))),
    }
}

/// The arms' logs joined on their common grid, a row at a time.
struct MergedRows<'a> {
    sc: &'a Scenario,
    master: Rows,
    slave: Rows,
    rows: u64,
}

impl MergedRows<'_> {
    fn next_row(&mut self) -> Result<Option<TrajectoryRow>> {
        let (m, s) = match (
            self.master.next().transpose()?,
            self.slave.next().transpose()?,
        ) {
            (None, None) => return Ok(None),
            (Some(m), Some(s)) => (m, s),
            (m, _) => {
                // Count the longer log to the end, to say how long each is.
                let longer = if m.is_some() {
                    &mut self.master
                } else {
                    &mut self.slave
                };
                let rest = 1 + longer.by_ref().count() as u64;
                let (nm, ns) = if m.is_some() {
                    (self.rows + rest, self.rows)
                } else {
                    (self.rows, self.rows + rest)
                };
                bail!("master.csv has {nm} rows but slave.csv has {ns}");
            }
        };
        if m.step != s.step {
            bail!(
                "master and slave logs disagree on the grid: step {} vs {}",
                m.step,
                s.step
            );
        }
        self.rows += 1;
        Ok(Some(TrajectoryRow::from_sides(
            self.sc,
            &m.side_row(),
            &s.side_row(),
        )))
    }
}

/// The [`Sink`] the offline run writes into: each offline row is compared with the run's
/// next, each offline channel record matched with the run's.
struct Judge<'a> {
    run: MergedRows<'a>,
    out: trajectory::Writer,
    run_metrics: MetricsStream,
    offline_metrics: MetricsStream,
    rows_differing: u64,
    max_deviation_m: f64,
    channel_file: Box<dyn Iterator<Item = Result<ChannelRecord>>>,
    channel: ChannelComparison,
    /// The first error (a short log, a bad row): the rest of the run is skipped.
    error: Option<anyhow::Error>,
}

impl Judge<'_> {
    /// A run row with no offline row beside it.
    fn run_only_row(&mut self, r: &TrajectoryRow) -> Result<()> {
        self.out.write(r)?;
        self.run_metrics.push(r);
        self.rows_differing += 1;
        Ok(())
    }

    fn offline_row(&mut self, offline: &TrajectoryRow) -> Result<()> {
        self.offline_metrics.push(offline);
        let Some(run) = self.run.next_row()? else {
            // The offline run has a row the run does not.
            self.rows_differing += 1;
            return Ok(());
        };
        self.out.write(&run)?;
        self.run_metrics.push(&run);
        // Every column, the law's signals included.
        let bits = |r: &TrajectoryRow| {
            let mut v: Vec<u64> = trajectory::fields(r).map(f64::to_bits).to_vec();
            for l in [&r.law_m, &r.law_s] {
                v.extend(trajectory::law_fields(l).map(f64::to_bits));
            }
            v
        };
        if bits(&run) != bits(offline) {
            self.rows_differing += 1;
        }
        let dev = (run.x_m - offline.x_m)
            .norm()
            .max((run.x_s - offline.x_s).norm());
        self.max_deviation_m = self.max_deviation_m.max(dev);
        Ok(())
    }
}

impl Sink for Judge<'_> {
    fn row(&mut self, row: &TrajectoryRow) {
        if self.error.is_none() {
            if let Err(e) = self.offline_row(row) {
                self.error = Some(e);
            }
        }
    }

    fn channel(&mut self, fate: &common::channel::SampleFate) {
        if self.error.is_some() {
            return;
        }
        self.channel.offline(ChannelRecord::of(fate));
        // One of the run's records for each offline one: the two files hold the same samples
        // in nearly the same order, so what waits unmatched stays within the delay's worth.
        match self.channel_file.next() {
            Some(Ok(rec)) => self.channel.run(rec),
            Some(Err(e)) => self.error = Some(e),
            None => {}
        }
    }
}

type Key = (runfolder::channel::Direction, u64);

/// The run's and the offline run's channel records matched by `(direction, seq)` as they come,
/// in any order: a record waits until its twin arrives, then both are compared and dropped.
#[derive(Debug, Default)]
struct ChannelComparison {
    run_waiting: HashMap<Key, ChannelRecord>,
    offline_waiting: HashMap<Key, ChannelRecord>,
    differing: u64,
    first: Option<(Key, String)>,
}

impl ChannelComparison {
    fn run(&mut self, rec: ChannelRecord) {
        let key = (rec.direction, rec.seq);
        match self.offline_waiting.remove(&key) {
            Some(offline) => self.judge(key, Some(&rec), Some(&offline)),
            None => {
                self.run_waiting.insert(key, rec);
            }
        }
    }

    fn offline(&mut self, rec: ChannelRecord) {
        let key = (rec.direction, rec.seq);
        match self.run_waiting.remove(&key) {
            Some(run) => self.judge(key, Some(&run), Some(&rec)),
            None => {
                self.offline_waiting.insert(key, rec);
            }
        }
    }

    fn judge(&mut self, key: Key, run: Option<&ChannelRecord>, offline: Option<&ChannelRecord>) {
        if run.map(|r| r.model_part()) == offline.map(|r| r.model_part()) {
            return;
        }
        self.differing += 1;
        if self.first.as_ref().is_none_or(|(k, _)| key < *k) {
            let text = format!("{} seq {}: run {run:?}, offline {offline:?}", key.0, key.1);
            self.first = Some((key, text));
        }
    }

    /// Every record still waiting has no twin: each differs. The count, and the first
    /// difference in `(direction, seq)` order.
    fn finish(mut self) -> (u64, Option<String>) {
        for (key, rec) in std::mem::take(&mut self.run_waiting) {
            self.judge(key, Some(&rec), None);
        }
        for (key, rec) in std::mem::take(&mut self.offline_waiting) {
            self.judge(key, None, Some(&rec));
        }
        (self.differing, self.first.map(|(_, text)| text))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::channel::Fate;

    fn rec(direction: &str, seq: u64, due_s: Option<f64>) -> ChannelRecord {
        ChannelRecord {
            direction: if direction == "master_to_slave" {
                runfolder::channel::Direction::MasterToSlave
            } else {
                runfolder::channel::Direction::SlaveToMaster
            },
            seq,
            t_send_s: seq as f64 * 1e-3,
            nominal_delay_s: 0.1,
            jitter_s: 0.0,
            due_s,
            fate: if due_s.is_some() {
                Fate::Delivered
            } else {
                Fate::LostRandom
            },
            duplicate_due_s: None,
            corrupted: 0,
            due_unix_ns: None,
            published_unix_ns: None,
            error_us: None,
        }
    }

    /// The records of a run in the order the emulator writes them (lost ones at once,
    /// delivered ones when published, so out of `seq` order) against the offline run's (in
    /// `seq` order): matched whatever the order, and the differences counted as a sort by
    /// key would count them, with the first in key order.
    #[test]
    fn channel_records_match_in_any_order_and_differences_are_counted_by_key() {
        let offline: Vec<ChannelRecord> = (0..200)
            .flat_map(|seq| {
                let due = (seq % 7 != 0).then_some(seq as f64 * 1e-3 + 0.1);
                [
                    rec("master_to_slave", seq, due),
                    rec("slave_to_master", seq, due),
                ]
            })
            .collect();
        // The run: a lost record comes out 100 samples ahead of its neighbours (it is final
        // on arrival), and three samples differ from the offline run: one with another
        // fate, one missing, one extra.
        let mut run: Vec<ChannelRecord> = offline.clone();
        run.sort_by_key(|r| {
            let written = r.seq + if r.due_s.is_some() { 100 } else { 0 };
            (written, r.direction)
        });
        let changed = run
            .iter()
            .position(|r| r.direction == "slave_to_master" && r.seq == 50)
            .unwrap();
        run[changed].due_s = Some(9.0);
        let missing = run
            .iter()
            .position(|r| r.direction == "master_to_slave" && r.seq == 120)
            .unwrap();
        run.remove(missing);
        run.push(rec("master_to_slave", 999, Some(1.0)));

        let mut c = ChannelComparison::default();
        let mut run_iter = run.iter().cloned();
        for r in &offline {
            c.offline(r.clone());
            if let Some(x) = run_iter.next() {
                c.run(x);
            }
        }
        for x in run_iter {
            c.run(x);
        }
        let waiting = c.run_waiting.len() + c.offline_waiting.len();
        let (n, first) = c.finish();
        assert_eq!(n, 3);
        assert_eq!(
            waiting, 2,
            "only the missing and the extra record are left unmatched"
        );
        let first = first.unwrap();
        assert!(
            first.starts_with("master_to_slave seq 120: run None"),
            "{first}"
        );
    }

    #[test]
    fn identical_records_differ_nowhere() {
        let mut c = ChannelComparison::default();
        for seq in 0..50 {
            c.run(rec("master_to_slave", seq, Some(1.0)));
            c.offline(rec("master_to_slave", seq, Some(1.0)));
        }
        assert_eq!(c.finish(), (0, None));
    }
}
