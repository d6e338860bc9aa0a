//! The arm's sender thread: the loop hands it each state and telemetry item and never waits on
//! the network. A put that blocks on a cut link would freeze the control loop (with the put
//! inline, a 2 s partition froze the slave's loop for 2 s); the sender blocks instead
//! (`Block`: no sample is lost to a VM stall of the Zenoh threads). When its queue is full the
//! loop drops the sample and counts it (real time) or waits (lockstep: nothing may be lost).

use crate::clock::Clock;
use crate::session::Keys;
use crate::wire::{encode, LogLevel, TelemetryItem, TelemetryMsg};
use anyhow::{Context, Result};
use common::Side;
use runfolder::arm::ArmRow;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// States the sender thread may hold, 0.25 s at 1 kHz: longer than any VM stall seen, short
/// enough that what is queued behind a cut link is not much older than the cut.
const SEND_QUEUE: usize = 256;

/// Telemetry items the sender thread may hold: 2.5 s of rows at the default 100 rows/s.
const TELEMETRY_QUEUE: usize = 256;

/// How long a lockstep arm waits for room before trying a full queue again.
const BACK_OFF: Duration = Duration::from_micros(20);

/// What the loop hands to the sender thread.
enum Outgoing {
    /// A state, to publish now.
    State(Vec<u8>),
    /// A telemetry item is waiting in the telemetry queue.
    Telemetry,
    /// Say when everything before has been put (the fault campaign's pause).
    Sync(std::sync::mpsc::Sender<()>),
}

/// What became of a state handed to the sender.
pub(super) enum Handed {
    /// Queued.
    Sent,
    /// The queue was full (real time): dropped.
    Overflow,
}

/// The loop's end of the sender thread.
pub(super) struct Sender {
    outbox: SyncSender<Outgoing>,
    finished: Receiver<()>,
    clock: Arc<dyn Clock>,
    lockstep: bool,
}

/// Start the sender thread of `side`'s state and telemetry topics.
pub(super) fn start(
    session: &zenoh::Session,
    keys: &Keys,
    side: Side,
    run_session: &str,
    clock: Arc<dyn Clock>,
    lockstep: bool,
) -> Result<(Sender, Telemetry)> {
    let state_key = keys.state(side);
    let telemetry_key = keys.telemetry(side);
    let publisher = session
        .declare_publisher(state_key.clone())
        // Real time: each state on its own, now. Lockstep: let Zenoh batch them (throughput
        // is what counts, and the lookahead hides the batching delay).
        .express(!lockstep)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring publisher {state_key}: {e}"))?;
    // Telemetry (the logged rows and log lines, for the run's MCAP log and live view) goes
    // through the same thread, after the states, at a lower priority: nothing in the control
    // path reads it.
    let telemetry_publisher = session
        .declare_publisher(telemetry_key.clone())
        .congestion_control(CongestionControl::Block)
        .priority(Priority::DataLow)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring publisher {telemetry_key}: {e}"))?;
    let (outbox, outgoing) = sync_channel::<Outgoing>(SEND_QUEUE);
    let (telemetry_box, telemetry_out) = sync_channel::<Vec<u8>>(TELEMETRY_QUEUE);
    let (done, finished) = std::sync::mpsc::channel::<()>();
    std::thread::Builder::new()
        .name(format!("{side}-send"))
        .spawn(move || {
            for out in outgoing {
                let (publisher, key, payload) = match out {
                    Outgoing::State(p) => (&publisher, &state_key, p),
                    Outgoing::Telemetry => match telemetry_out.try_recv() {
                        Ok(p) => (&telemetry_publisher, &telemetry_key, p),
                        Err(_) => continue,
                    },
                    Outgoing::Sync(done) => {
                        let _ = done.send(());
                        continue;
                    }
                };
                if let Err(e) = publisher.put(payload).wait() {
                    tracing::warn!("publishing on {key}: {e}");
                }
            }
            // What telemetry is left once the loop has ended (its end marker included).
            for p in telemetry_out.try_iter() {
                if let Err(e) = telemetry_publisher.put(p).wait() {
                    tracing::warn!("publishing on {telemetry_key}: {e}");
                }
            }
            let _ = done.send(());
        })
        .context("starting the sender thread")?;
    let telemetry = Telemetry {
        session: run_session.to_string(),
        queue: telemetry_box,
        outbox: outbox.clone(),
        rows: 0,
        dropped: 0,
        lockstep,
        clock: clock.clone(),
    };
    Ok((
        Sender {
            outbox,
            finished,
            clock,
            lockstep,
        },
        telemetry,
    ))
}

impl Sender {
    /// Hand a state to the sender: real time drops it when the queue is full, lockstep waits
    /// for room (nothing may be lost) unless `stop` says to stop.
    pub(super) fn state(&self, payload: Vec<u8>, stop: &crate::node::StopFlag) -> Result<Handed> {
        let mut handed = self.outbox.try_send(Outgoing::State(payload));
        while self.lockstep && !stop.raised() {
            match handed {
                Err(TrySendError::Full(p)) => {
                    self.clock.back_off(BACK_OFF);
                    handed = self.outbox.try_send(p);
                }
                _ => break,
            }
        }
        match handed {
            Ok(()) => Ok(Handed::Sent),
            Err(TrySendError::Full(_)) => Ok(Handed::Overflow),
            Err(TrySendError::Disconnected(_)) => anyhow::bail!("the sender thread ended"),
        }
    }

    /// Wait up to `within` for every state handed so far to be put; whether they were.
    pub(super) fn sync(&self, within: Duration) -> bool {
        let (tx, rx) = std::sync::mpsc::channel();
        self.outbox.send(Outgoing::Sync(tx)).is_ok() && rx.recv_timeout(within).is_ok()
    }

    /// Close the queue and wait up to `within` for the thread to hand everything over;
    /// whether it did.
    pub(super) fn flush(self, within: Duration) -> bool {
        drop(self.outbox);
        self.finished.recv_timeout(within).is_ok()
    }
}

/// The arm's telemetry: rows and log lines queued for the sender thread, never waited on in
/// real time (a full queue drops the item and counts it); in lockstep it waits, as states do.
pub(super) struct Telemetry {
    session: String,
    queue: SyncSender<Vec<u8>>,
    outbox: SyncSender<Outgoing>,
    rows: u64,
    pub(super) dropped: u64,
    lockstep: bool,
    clock: Arc<dyn Clock>,
}

impl Telemetry {
    /// Queue `item`; with `wait`, for room up to a second (a cut link may hold the sender).
    fn send(&mut self, item: TelemetryItem, wait: bool) -> bool {
        let mut payload = encode(&TelemetryMsg {
            session: self.session.clone(),
            item,
        });
        let deadline_ns = self.clock.elapsed_ns() + 1_000_000_000;
        loop {
            match self.queue.try_send(payload) {
                Ok(()) => break,
                Err(TrySendError::Full(p)) if wait && self.clock.elapsed_ns() < deadline_ns => {
                    payload = p;
                    self.clock.back_off(BACK_OFF);
                }
                Err(_) => {
                    self.dropped += 1;
                    return false;
                }
            }
        }
        // The sender learns of it through the outbox, in order with the states; if that is
        // full the item waits for the next state's turn.
        let _ = self.outbox.try_send(Outgoing::Telemetry);
        true
    }

    /// A logged row (the `<side>.csv` row).
    pub(super) fn row(&mut self, row: ArmRow) {
        if self.send(TelemetryItem::Row(row), self.lockstep) {
            self.rows += 1;
        }
    }

    /// A log line: to the program's log and to the run's.
    pub(super) fn log(&mut self, t_s: f64, level: LogLevel, text: String) {
        match level {
            LogLevel::Info => tracing::info!("{text}"),
            LogLevel::Warning => tracing::warn!("{text}"),
            LogLevel::Error => tracing::error!("{text}"),
        }
        let mut cut = text.len().min(crate::wire::MAX_LOG_TEXT_BYTES);
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        let text = text[..cut].to_string();
        self.send(TelemetryItem::Log { t_s, level, text }, self.lockstep);
    }

    /// The master's hand target from tick `tick` on.
    pub(super) fn target(&mut self, t_s: f64, tick: u64, target_m: [f64; 2]) {
        self.send(
            TelemetryItem::Target {
                t_s,
                tick,
                target_m,
            },
            self.lockstep,
        );
    }

    /// The end marker: how many rows the recorder should have.
    pub(super) fn end(&mut self) {
        let rows = self.rows;
        self.send(TelemetryItem::End { rows }, true);
    }
}
