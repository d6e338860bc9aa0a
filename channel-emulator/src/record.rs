//! The recording thread: `run.mcap` and the live view, fed through a bounded queue so that the
//! relay's threads (Zenoh's callbacks, the scheduler) never wait on a file or a client. A full
//! queue drops the item and counts it (`channel.json` says how many).

use common::Side;
use net::session::Keys;
use net::wire::{decode, LogLevel, TelemetryItem, TelemetryMsg};
use runfolder::arm::ArmRow;
use runfolder::channel::ChannelRecord;
use runfolder::emulator::RecordReport;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use telemetry::LogLevel as Level;
use telemetry::{RecordStats, Recorder};
use zenoh::Wait;

/// Items the recording thread may hold: a few seconds of a paper run's messages.
const QUEUE: usize = 1 << 16;

/// What the relay hands to the recorder.
pub enum Item {
    /// An arm's logged row, with the wall-clock time it arrived (real time).
    Row(Side, ArmRow, Option<u64>),
    /// A log line: simulation time, level, program, text, wall-clock time.
    Log(f64, Level, String, String, Option<u64>),
    /// A sample's fate, with the wall-clock time it was final.
    Channel(ChannelRecord, Option<u64>),
    /// An arm's end marker: the rows it sent.
    End(Side, u64),
    /// The master's hand target: simulation time, tick, target, wall-clock time.
    Target(f64, u64, [f64; 2], Option<u64>),
}

/// The handle the relay's threads use.
#[derive(Clone)]
pub struct RecordTx {
    tx: SyncSender<Item>,
    dropped: Arc<AtomicU64>,
    real_time: bool,
}

impl RecordTx {
    /// The publish time of a record made final now: wall-clock time in real time, none
    /// (the log time) in lockstep.
    pub fn publish_ns(&self, published_unix_ns: Option<u64>) -> Option<u64> {
        self.real_time.then(|| {
            published_unix_ns.unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as u64)
            })
        })
    }

    /// Hand `item` over, never waiting.
    pub fn send(&self, item: Item) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(item) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Both arms' telemetry topics, fed to the recorder: their logged rows, log lines and end
/// markers (a payload that does not decode, or of another session, is ignored: nothing here
/// reaches an arm).
pub struct TelemetryIn {
    ended: Arc<[AtomicBool; 2]>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl TelemetryIn {
    /// Subscribe to `teleop/<session>/*/telemetry`.
    pub fn subscribe(
        session: &zenoh::Session,
        keys: &Keys,
        session_name: &str,
        tx: RecordTx,
    ) -> anyhow::Result<TelemetryIn> {
        let ended: Arc<[AtomicBool; 2]> = Arc::new(Default::default());
        let seen = ended.clone();
        let session_name = session_name.to_string();
        let prefix = format!("{}/", keys.root());
        let sub = session
            .declare_subscriber(keys.all_telemetry())
            .callback(move |sample| {
                let side = sample
                    .key_expr()
                    .as_str()
                    .strip_prefix(&prefix)
                    .and_then(|k| k.strip_suffix("/telemetry"))
                    .and_then(crate::relay::stream_side);
                let msg = decode::<TelemetryMsg>(&sample.payload().to_bytes());
                let (Some(side), Ok(msg)) = (side, msg) else {
                    return;
                };
                if msg.session != session_name {
                    return;
                }
                let wall = tx.publish_ns(None);
                tx.send(match msg.item {
                    TelemetryItem::Row(r) => Item::Row(side, r, wall),
                    TelemetryItem::Log { t_s, level, text } => {
                        Item::Log(t_s, level_of(level), side.name().into(), text, wall)
                    }
                    TelemetryItem::End { rows } => {
                        seen[side as usize].store(true, Ordering::Release);
                        Item::End(side, rows)
                    }
                    TelemetryItem::Target {
                        t_s,
                        tick,
                        target_m,
                    } => Item::Target(t_s, tick, target_m, wall),
                });
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.all_telemetry()))?;
        Ok(TelemetryIn { ended, _sub: sub })
    }

    /// Wait, up to `within`, for both arms' end markers (their last telemetry may trail
    /// their last states), then stop listening.
    pub fn wait_for_both_ends(self, within: std::time::Duration) {
        let deadline = std::time::Instant::now() + within;
        while std::time::Instant::now() < deadline
            && !self.ended.iter().all(|e| e.load(Ordering::Acquire))
        {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
}

fn level_of(level: LogLevel) -> Level {
    match level {
        LogLevel::Info => Level::Info,
        LogLevel::Warning => Level::Warning,
        LogLevel::Error => Level::Error,
    }
}

/// The running thread.
pub struct RecordThread {
    handle: JoinHandle<RecordReport>,
    dropped: Arc<AtomicU64>,
}

/// Start the recording thread around `recorder`.
pub fn start(recorder: Recorder, real_time: bool) -> (RecordTx, RecordThread) {
    let (tx, rx) = sync_channel(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let handle = std::thread::Builder::new()
        .name("record".into())
        .spawn(move || run(recorder, rx))
        .expect("starting the recording thread");
    (
        RecordTx {
            tx,
            dropped: dropped.clone(),
            real_time,
        },
        RecordThread { handle, dropped },
    )
}

impl RecordThread {
    /// Wait for the thread (all senders must be gone) and take its report.
    pub fn join(self) -> RecordReport {
        let mut r = self.handle.join().unwrap_or_else(|_| RecordReport {
            error: Some("the recording thread panicked".into()),
            ..Default::default()
        });
        r.dropped = self.dropped.load(Ordering::Relaxed);
        r
    }
}

fn run(mut recorder: Recorder, rx: Receiver<Item>) -> RecordReport {
    let mut report = RecordReport::default();
    for item in rx {
        if report.error.is_some() {
            continue;
        }
        let result = match item {
            Item::Row(side, row, wall) => {
                report.rows_received[side as usize] += 1;
                recorder.side_row(side, &row.side_row(), wall)
            }
            Item::Log(t_s, level, name, text, wall) => recorder.log(t_s, level, &name, &text, wall),
            Item::Target(t_s, tick, target_m, wall) => {
                recorder.operator_target(t_s, tick, target_m, wall)
            }
            Item::Channel(r, wall) => recorder.channel(&r, wall),
            Item::End(side, rows) => {
                report.rows_announced[side as usize] = Some(rows);
                Ok(())
            }
        };
        if let Err(e) = result {
            tracing::warn!("run.mcap: {e}; recording stops");
            report.error = Some(e.to_string());
        }
    }
    let stats: RecordStats = match recorder.finish() {
        Ok(s) => s,
        Err(e) => {
            report.error.get_or_insert(e.to_string());
            RecordStats::default()
        }
    };
    report.messages = stats.messages;
    report.bytes = stats.bytes;
    report
}
