//! One teleoperation session served, in its phases: [`serve`] reads as the bird's-eye view.
//!
//! 1. [`record`]: the run folder's resolved scenario and the recorder (`run.mcap`, live view);
//! 2. [`start`]: the liveliness token, the arms' presence, t = 0 (or the running arms' epoch
//!    when this emulator was restarted), the relay and its subscriptions, the announcement;
//! 3. [`relay`]: the schedulers until both arms are gone (and a watcher that repeats the
//!    announcement, sends receipts, and decides when the session is over);
//! 4. [`finish`]: the samples never published, `channel.csv` closed, the recorder closed,
//!    `channel.json`.

use crate::record;
use crate::relay::{self, Relay, Shared};
use crate::report::ChannelLog;
use crate::schedule;
use anyhow::{Context as _, Result};
use common::Side;
use net::clock::{Clock, SystemClock};
use net::node::{EmulatorArgs, StopFlag};
use net::session::Keys;
use net::start::{self, ArmPresence, ANNOUNCE_PERIOD_MS};
use net::wire::{ReceivedMsg, StartMsg};
use runfolder::emulator::ChannelReport;
use runfolder::scenario::LoadedScenario;
use runfolder::ClockMode;
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Most input streams of one session whose key expressions the emulator declares.
const MAX_DECLARED_STREAMS: usize = 4096;

/// What every phase of one session reads.
pub struct Served<'a> {
    /// The emulator's flags.
    pub args: &'a EmulatorArgs,
    /// The resolved scenario.
    pub loaded: &'a LoadedScenario,
    /// The session's name.
    pub name: &'a str,
    /// Its run folder.
    pub out: &'a Path,
    /// The process's Zenoh session (shared by every session served).
    pub zenoh: &'a zenoh::Session,
    /// The wall clock (its precise sleep).
    pub clock: &'a Arc<SystemClock>,
    /// Raised by SIGINT or SIGTERM.
    pub stop: &'a StopFlag,
}

impl Served<'_> {
    fn lockstep(&self) -> bool {
        self.args.node.clock == ClockMode::Lockstep
    }

    fn lead_ns(&self) -> u64 {
        (self.args.relay_lead_s * 1e9).round() as u64
    }
}

/// Serve one session until both arms are gone (or a signal, or the safety deadline).
pub fn serve(cx: &Served, live: Option<telemetry::Live>) -> Result<()> {
    let recording = record(cx, live)?;
    let (started, presence) = start(cx, &recording)?;
    let reason = relay(cx, &started, presence);
    finish(cx, started, recording, reason)
}

/// The recorder, if anything is recorded, with a way to log a line to it and the program's
/// log alike.
pub struct Recording {
    tx: Option<record::RecordTx>,
    thread: Option<record::RecordThread>,
}

impl Recording {
    /// Log `text` at simulation time `t_s`, to this program's log and the run's.
    fn say(&self, t_s: f64, level: telemetry::LogLevel, text: String) {
        match level {
            telemetry::LogLevel::Warning => tracing::warn!("{text}"),
            _ => tracing::info!("{text}"),
        }
        if let Some(tx) = &self.tx {
            tx.send(record::Item::Log(
                t_s,
                level,
                "channel-emulator".into(),
                text,
                tx.publish_ns(None),
            ));
        }
    }
}

/// Phase 1: the run folder's resolved scenario (whoever collects the run reads it) and the
/// recorder.
fn record(cx: &Served, live: Option<telemetry::Live>) -> Result<Recording> {
    std::fs::create_dir_all(cx.out).with_context(|| format!("creating {}", cx.out.display()))?;
    runfolder::files::write_if_changed(&cx.out.join("scenario.toml"), &cx.loaded.resolved_toml)?;
    if cx.args.no_record && live.is_none() {
        return Ok(Recording {
            thread: None,
            tx: None,
        });
    }
    let info = telemetry::RunInfo {
        kind: "run".into(),
        clock: cx.args.node.clock.name().into(),
        scenario_toml: cx.loaded.resolved_toml.clone(),
        scenario_sha256: cx.loaded.sha256_hex.clone(),
        extra: [
            ("delay_model".to_string(), "sampled".to_string()),
            ("session".to_string(), cx.name.to_string()),
        ]
        .into(),
        encoding: cx.args.mcap_encoding,
    };
    let path = cx.out.join("run.mcap");
    let recorder = telemetry::Recorder::new(
        &cx.loaded.scenario,
        &info,
        (!cx.args.no_record).then_some(path.as_path()),
        live,
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (tx, thread) = record::start(recorder, !cx.lockstep());
    Ok(Recording {
        tx: Some(tx),
        thread: Some(thread),
    })
}

/// What phase 2 set up and the later phases use.
pub struct Started {
    epoch: u64,
    shared: Arc<Shared>,
    start_pub: zenoh::pubsub::Publisher<'static>,
    start_msg: StartMsg,
    telemetry_in: Option<record::TelemetryIn>,
    // Held for the session's life: dropping them ends the subscriptions and the token.
    _sub: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
    _declared: Declared,
    _end: Option<zenoh::pubsub::Subscriber<()>>,
}

type Declared = Arc<Mutex<HashMap<String, Option<zenoh::key_expr::KeyExpr<'static>>>>>;

/// Phase 2: announce this emulator, wait for both arms, decide t = 0 (or adopt the running
/// arms' epoch), build the relay, subscribe to every stream and to the arms' telemetry, and
/// announce the start.
fn start(cx: &Served, rec: &Recording) -> Result<(Started, ArmPresence)> {
    let sc = &cx.loaded.scenario;
    let keys = Keys::new(cx.name)?;
    let token = cx
        .zenoh
        .liveliness()
        .declare_token(keys.alive("channel"))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring liveliness: {e}"))?;
    let start_pub = cx
        .zenoh
        .declare_publisher(keys.start())
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring publisher {}: {e}", keys.start()))?;
    let mut presence = ArmPresence::watch(cx.zenoh, &keys)?;
    // Listen to the raw states before deciding t = 0: if the arms are already running (this
    // emulator was restarted under a live session), adopt their epoch instead of a new one.
    // (Not in lockstep: arms waiting for a grant publish nothing, and cannot be rejoined.)
    let running = (!cx.lockstep())
        .then(|| start::RunningEpoch::watch(cx.zenoh, &keys, cx.name))
        .transpose()?;
    let fresh = start::emulator_wait_for_arms(
        &mut presence,
        cx.clock.as_ref(),
        Duration::from_secs_f64(cx.args.node.start_timeout_s),
        cx.stop,
    )?;
    let epoch = match running
        .as_ref()
        .and_then(|r| r.estimate(Duration::from_millis(300)))
    {
        Some(e) => {
            let t = (cx.clock.now_unix_ns() as f64 - e as f64) * 1e-9;
            rec.say(
                t,
                telemetry::LogLevel::Warning,
                format!("channel-emulator: the arms are already running; rejoining their session at t = {t:.3} s"),
            );
            e
        }
        None => fresh,
    };
    drop(running);
    let mut log = ChannelLog::create(&cx.out.join("channel.csv"))?;
    log.recorder = rec.tx.clone();
    let shared = Arc::new(Shared::new(Relay::new(
        sc,
        cx.name,
        keys.root(),
        epoch,
        cx.lockstep(),
        cx.lead_ns(),
        log,
    )));
    let (sub, declared) = subscribe_streams(cx, &keys, &shared)?;
    let end = match sc.hand {
        common::hand::Hand::Live(_) => Some(watch_end(cx, &keys, &shared)?),
        _ => None,
    };
    // Both arms' telemetry (logged rows, log lines, end markers) to the recorder.
    let telemetry_in = rec
        .tx
        .as_ref()
        .map(|tx| record::TelemetryIn::subscribe(cx.zenoh, &keys, cx.name, tx.clone()))
        .transpose()?;
    let start_msg = StartMsg {
        session: cx.name.to_string(),
        epoch_unix_ns: epoch,
        scenario_sha256: cx.loaded.fingerprint_bytes(),
        clock: cx.args.node.clock,
    };
    start::announce(&start_pub, &start_msg)?;
    rec.say(
        0.0,
        telemetry::LogLevel::Info,
        format!(
            "channel-emulator: both arms present; t = 0 at unix {epoch} ns ({} clock)",
            cx.args.node.clock.name()
        ),
    );
    let started = Started {
        epoch,
        shared,
        start_pub,
        start_msg,
        telemetry_in,
        _sub: sub,
        _token: token,
        _declared: declared,
        _end: end,
    };
    Ok((started, presence))
}

/// A live session's early end (`q` at the keyboard): the relay's run ends at the announced
/// tick (what is decided from then on is judged against the shortened run).
fn watch_end(
    cx: &Served,
    keys: &Keys,
    shared: &Arc<Shared>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let (shared, ours) = (shared.clone(), cx.name.to_string());
    cx.zenoh
        .declare_subscriber(keys.end())
        .callback(move |sample| {
            if let Ok(m) = net::wire::decode::<net::wire::EndMsg>(&sample.payload().to_bytes()) {
                if m.session == ours {
                    if let Ok(mut relay) = shared.relay.lock() {
                        relay.end_at(m.last_tick);
                    }
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.end()))
}

/// Every stream's raw state (the arms' `master` and `slave`, and a load test's many) into the
/// relay. Each stream's key expression is declared once it is first seen (the arms' two at
/// once): Zenoh caches the route of a declared key, and matched an undeclared one against
/// every subscription for every message (`Resource::get_matches`: half the emulator's time at
/// 100 streams; `teleop bench channel`). Kept for the session's life, at most
/// `MAX_DECLARED_STREAMS` of them.
fn subscribe_streams(
    cx: &Served,
    keys: &Keys,
    shared: &Arc<Shared>,
) -> Result<(zenoh::pubsub::Subscriber<()>, Declared)> {
    let declared: Declared = Default::default();
    let declare = {
        let declared = declared.clone();
        let session = cx.zenoh.clone();
        move |key: &str| {
            let Ok(mut d) = declared.lock() else { return };
            if d.len() >= MAX_DECLARED_STREAMS || d.contains_key(key) {
                return;
            }
            d.insert(key.to_string(), None);
            let (session, key, declared) = (session.clone(), key.to_string(), declared.clone());
            // Not from inside Zenoh's callback: a declaration waits on Zenoh's runtime.
            let _ = std::thread::Builder::new()
                .name("declare".into())
                .spawn(move || {
                    if let Ok(ke) = session.declare_keyexpr(key.clone()).wait() {
                        if let Ok(mut d) = declared.lock() {
                            d.insert(key, Some(ke));
                        }
                    }
                });
        }
    };
    for side in ["master", "slave"] {
        declare(&format!("{}/{side}/state", keys.root()));
    }
    let shared = shared.clone();
    let arrival_clock = cx.clock.clone();
    let prefix = format!("{}/", keys.root());
    let sub = cx
        .zenoh
        .declare_subscriber(keys.all_states())
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let stream = key
                .strip_prefix(&prefix)
                .and_then(|k| k.strip_suffix("/state"))
                .unwrap_or_default();
            let now = arrival_clock.now_unix_ns();
            declare(key);
            shared.arrive(stream, &sample.payload().to_bytes(), now);
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.all_states()))?;
    Ok((sub, declared))
}

/// Phase 3: relay until the session is over; returns why it ended early, if it did.
fn relay(cx: &Served, started: &Started, presence: ArmPresence) -> Option<String> {
    let finished = StopFlag::never();
    std::thread::scope(|scope| {
        let watcher = scope.spawn(|| watch(cx, started, presence, &finished));
        let shared = &started.shared;
        if cx.lockstep() {
            schedule::lockstep(shared, cx.zenoh, cx.clock.as_ref(), &finished);
        } else {
            // One scheduler per direction; the slave-to-master one on this thread.
            std::thread::scope(|inner| {
                inner.spawn(|| {
                    schedule::real_time(
                        shared,
                        Side::Master,
                        cx.zenoh,
                        cx.clock.as_ref(),
                        &finished,
                    )
                });
                schedule::real_time(shared, Side::Slave, cx.zenoh, cx.clock.as_ref(), &finished);
            });
        }
        watcher
            .join()
            .unwrap_or(Some("the watcher thread panicked".into()))
    })
}

/// The watcher: repeats the start announcement, sends receipts once an arm's last sample is
/// in, notices the arms going, and raises `finished` when the session is over (both arms gone
/// and their streams ended, a signal, the safety deadline, or a lockstep stall); returns why,
/// if it ended early.
fn watch(
    cx: &Served,
    started: &Started,
    mut presence: ArmPresence,
    finished: &StopFlag,
) -> Option<String> {
    let sc = &cx.loaded.scenario;
    let shared = &started.shared;
    let lockstep = cx.lockstep();
    // Real time: the run cannot take much longer than its duration. Lockstep: no wall-clock
    // bound, but no sample for the stall timeout while the arms are present is a stall.
    let safety_deadline = (!lockstep).then(|| {
        Instant::now()
            + Duration::from_nanos(start::START_MARGIN_NS)
            + Duration::from_secs_f64(
                sc.duration_s
                    + [Side::Master, Side::Slave]
                        .map(|s| common::channel::ChannelModel::new(sc, s).max_delay_s())
                        .iter()
                        .fold(0.0f64, |a, b| a.max(b.min(3600.0)))
                    + 10.0,
            )
    });
    let stall = Duration::from_secs_f64(cx.args.node.stall_timeout_s);
    let mut last_announce = Instant::now();
    let mut last_receipt = (None, None);
    loop {
        for who in presence.poll(Duration::from_millis(20)) {
            tracing::info!("channel-emulator: {who} is gone");
            if let Some(side) = relay::stream_side(&who) {
                if let Ok(mut r) = shared.relay.lock() {
                    r.grants[relay::side_index(side)].gone_at = Some(Instant::now());
                }
            }
        }
        // Lockstep: a stream that ended lets the other arm run on (the scheduler re-reads the
        // grants when woken).
        shared.wake.notify_one();
        // Done when both arms are gone and their streams have ended (their last samples may
        // arrive just after their tokens went).
        let ended = shared
            .relay
            .lock()
            .is_ok_and(|r| r.stream_ended(Side::Master) && r.stream_ended(Side::Slave));
        let why = if !presence.is_alive("master") && !presence.is_alive("slave") && ended {
            Some(None)
        } else if cx.stop.raised() {
            Some(Some("stopped by a signal".to_string()))
        } else if safety_deadline.is_some_and(|d| Instant::now() >= d) {
            Some(Some("the arms did not finish in time".to_string()))
        } else if lockstep
            && shared
                .relay
                .lock()
                .is_ok_and(|r| r.last_arrival.elapsed() > stall)
        {
            Some(Some(format!(
                "lockstep: no sample from the arms for {:.0} s",
                stall.as_secs_f64()
            )))
        } else {
            None
        };
        if let Some(reason) = why {
            finished.raise();
            return reason;
        }
        // Receipts: once an arm's last sample is in, say so (at once, then with every
        // announcement), so the arm may leave.
        let highest = shared
            .relay
            .lock()
            .ok()
            .map(|r| (r.highest_seq(Side::Master), r.highest_seq(Side::Slave)));
        let due_receipt = highest
            .filter(|h| *h != last_receipt && (h.0 == Some(sc.steps) || h.1 == Some(sc.steps)));
        if last_announce.elapsed() >= Duration::from_millis(ANNOUNCE_PERIOD_MS)
            || due_receipt.is_some()
        {
            let _ = start::announce(&started.start_pub, &started.start_msg);
            if let Some((master, slave)) = highest {
                if master == Some(sc.steps) || slave == Some(sc.steps) {
                    let _ = start::announce_received(
                        &started.start_pub,
                        &ReceivedMsg {
                            session: started.start_msg.session.clone(),
                            master,
                            slave,
                        },
                    );
                    last_receipt = (master, slave);
                }
            }
            last_announce = Instant::now();
        }
    }
}

/// Phase 4: what was still queued is written as never published, `channel.csv` closed, the
/// recorder given the arms' last telemetry and closed, and `channel.json` written.
fn finish(
    cx: &Served,
    started: Started,
    recording: Recording,
    reason: Option<String>,
) -> Result<()> {
    let mut relay = started.shared.relay.lock().expect("relay lock");
    // Whatever is still queued was never published: its row says so.
    let mut unpublished = Vec::new();
    for line in &mut relay.lines {
        while let Some((_, _, q)) = line.pop_due(f64::INFINITY) {
            unpublished.extend(q.record.map(|r| (q.from, r)));
        }
    }
    for (from, r) in &unpublished {
        relay.log.record(*from, r);
    }
    let rejected = relay
        .rejected
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    let grants = relay.grants_sent;
    let [m2s, s2m] = relay.log.finish()?;
    relay.log.recorder = None;
    drop(relay);
    // The arms' last telemetry may trail their last states: wait for both end markers, a
    // little, then close the log.
    let mut recording = recording;
    let recorded = match recording.thread.take() {
        Some(thread) => {
            if let Some(t) = started.telemetry_in {
                t.wait_for_both_ends(Duration::from_secs(2));
            }
            recording.say(
                cx.loaded.scenario.duration_s,
                telemetry::LogLevel::Info,
                format!(
                    "channel-emulator: master->slave {} samples, {} delivered; slave->master {} samples, {} delivered; rejected {:?}",
                    m2s.samples, m2s.delivered, s2m.samples, s2m.delivered, rejected
                ),
            );
            // The thread ends once its last sender is gone.
            drop(recording.tx.take());
            Some(thread.join())
        }
        None => None,
    };
    let report = ChannelReport {
        session: cx.name.to_string(),
        completed: reason.is_none(),
        reason: reason.clone(),
        epoch_unix_ns: started.epoch,
        clock: cx.args.node.clock,
        lead_us: cx.lead_ns() as f64 * 1e-3,
        master_to_slave: m2s,
        slave_to_master: s2m,
        rejected,
        secure: cx.args.node.zenoh.tls.is_some(),
        grants,
        cpu_time_s: runfolder::process::cpu_time_s(),
        peak_rss_mb: runfolder::process::peak_rss_mb(),
        recording: recorded,
    };
    runfolder::files::write_json(&cx.out.join("channel.json"), &report)?;
    tracing::info!(
        "channel-emulator [{}]: master->slave {} samples, error p50 {:.1} us p99 {:.1} us; slave->master {} samples, error p50 {:.1} us p99 {:.1} us; rejected {:?}",
        cx.name,
        report.master_to_slave.samples,
        report.master_to_slave.error_us.p50,
        report.master_to_slave.error_us.p99,
        report.slave_to_master.samples,
        report.slave_to_master.error_us.p50,
        report.slave_to_master.error_us.p99,
        report.rejected
    );
    if let Some(r) = reason {
        anyhow::bail!("channel-emulator: {r}");
    }
    Ok(())
}
