//! The channel emulator: the relay between master and slave that applies the asymmetric,
//! time-varying delays as samples pass. It subscribes to both arms' state topics and republishes
//! each sample, byte for byte, on the matching `.../delayed` topic at `t_send + T(t_send)`
//! (`Tm` for master to slave, `Ts` for slave to master), with optional loss, jitter and
//! reordering from the scenario's `[channel]` table.
//!
//! Scheduling: arriving samples go into one min-heap on due time ([`common::delay::DelayLine`],
//! the same queue the offline sampled model uses). One thread waits on a condition variable
//! until shortly before the earliest due time (woken early when a sample arrives), then sleeps
//! the rest through the clock seam with 1 us timer slack and a short spin, and publishes
//! express (unbatched). No busy loop: the arms need the other core.
//!
//! It also runs the coordinated start (see `net::start`) and stops when both arms are gone.

pub mod policy;

use anyhow::{Context, Result};
use common::delay::DelayLine;
use common::Side;
use net::clock::{Clock, SystemClock};
use net::node::{NodeArgs, StopFlag};
use net::secure::Identity;
use net::session::{self, Keys, DEFAULT_ENDPOINT};
use net::start::{self, ArmPresence, ANNOUNCE_PERIOD_MS};
use net::stats::{spread, Spread};
use net::wire::{decode, StartMsg, StateMsg};
use policy::{Direction, Fate};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// How long before a due time the scheduler stops waiting on the condition variable and hands
/// over to the clock's precise sleep, ns.
const HANDOVER_NS: u64 = 300_000;

/// How far into the future a sample's send time may be, s (scheduling, clock offsets).
const FUTURE_TOLERANCE_S: f64 = 0.5;

/// One `channel.csv` row: what happened to one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelRecord {
    /// `master_to_slave` or `slave_to_master`.
    pub direction: &'static str,
    /// The sender's sequence number.
    pub seq: u64,
    /// Simulation time of sending, s.
    pub t_send_s: f64,
    /// `T(t_send)`, s.
    pub nominal_delay_s: f64,
    /// `epoch + t_send + T(t_send)` (+ jitter), ns since the Unix epoch (0 if dropped).
    pub due_unix_ns: u64,
    /// When it was republished, ns since the Unix epoch (0 if dropped).
    pub published_unix_ns: u64,
    /// `published - due`, us.
    pub error_us: f64,
    /// 1 if the channel dropped it.
    pub dropped: u8,
}

/// Per-direction figures of `channel.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DirectionReport {
    /// Samples received from the sender.
    pub samples: u64,
    /// Samples still waiting in the delay line when the run ended (due after the end).
    pub pending_at_end: u64,
    /// Samples the channel dropped on purpose (loss probability).
    pub dropped: u64,
    /// Samples republished.
    pub published: u64,
    /// Publication time minus due time, us.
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
    /// Master to slave (`Tm`).
    pub master_to_slave: DirectionReport,
    /// Slave to master (`Ts`).
    pub slave_to_master: DirectionReport,
    /// Payloads refused on the raw state topics, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// The emulator ran in secure mode (`--tls`: mutual TLS and access control).
    #[serde(default)]
    pub secure: bool,
    /// CPU time used by the emulator process, s (user + system).
    pub cpu_time_s: f64,
}

fn direction_name(from: Side) -> &'static str {
    match from {
        Side::Master => "master_to_slave",
        Side::Slave => "slave_to_master",
    }
}

struct Queued {
    from: Side,
    /// Where to republish: `teleop/<session>/<stream>/state/delayed`.
    out_key: Arc<str>,
    seq: u64,
    t_send_s: f64,
    nominal_delay_s: f64,
    due_unix_ns: u64,
    payload: Vec<u8>,
}

struct State {
    line: DelayLine<Queued>,
    /// One channel policy per stream (`master`, `slave`, or load-test streams `master-7`...).
    streams: HashMap<Arc<str>, (Direction, Arc<str>)>,
    tm: common::delay::DelayProfile,
    ts: common::delay::DelayProfile,
    channel: common::scenario::ChannelConfig,
    dt_s: f64,
    records: Vec<ChannelRecord>,
    received: [u64; 2],
    rejected: BTreeMap<&'static str, u64>,
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

fn index(side: Side) -> usize {
    match side {
        Side::Master => 0,
        Side::Slave => 1,
    }
}

/// Which arm a stream belongs to, from its name: `master`, `master-<n>` (load tests) or the
/// same for `slave`.
fn stream_side(name: &str) -> Option<Side> {
    let side = |prefix: &str| {
        name == prefix
            || name
                .strip_prefix(prefix)
                .is_some_and(|r| r.starts_with('-'))
    };
    if side("master") {
        Some(Side::Master)
    } else if side("slave") {
        Some(Side::Slave)
    } else {
        None
    }
}

impl Shared {
    /// A raw sample arrived on `teleop/<session>/<stream>/state`.
    fn arrive(
        &self,
        keys: &Keys,
        stream: &str,
        payload: &[u8],
        session: &str,
        epoch_unix_ns: u64,
        arrival_unix_ns: u64,
    ) {
        // Decode outside the lock: it is the costly part and needs no shared state.
        let decoded = decode::<StateMsg>(payload);
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        let msg = match decoded {
            Ok(m) => m,
            Err(e) => {
                *st.rejected.entry(e.reason()).or_default() += 1;
                return;
            }
        };
        let Some(from) = stream_side(stream) else {
            *st.rejected.entry("stream").or_default() += 1;
            return;
        };
        if msg.session != session {
            *st.rejected.entry("session").or_default() += 1;
            return;
        }
        // A send time must be its sender's tick time and must not lie in the future.
        let now_s = (arrival_unix_ns as f64 - epoch_unix_ns as f64) * 1e-9;
        let consistent =
            (msg.t_send_s - msg.seq as f64 * st.dt_s).abs() <= 1e-9 * (1.0 + msg.t_send_s);
        if !consistent || msg.t_send_s > now_s + FUTURE_TOLERANCE_S {
            *st.rejected.entry("time").or_default() += 1;
            return;
        }
        st.received[index(from)] += 1;
        let st = &mut *st;
        let n = st.streams.len() as u64;
        let (direction, out_key) = st.streams.entry(Arc::from(stream)).or_insert_with(|| {
            let delay = match from {
                Side::Master => st.tm.clone(),
                Side::Slave => st.ts.clone(),
            };
            (
                Direction::new(from, delay, st.channel.clone(), n + 1),
                Arc::from(format!("{}/{stream}/state/delayed", keys.root())),
            )
        });
        let out_key = out_key.clone();
        match direction.fate(msg.t_send_s) {
            Fate::Drop { nominal_delay_s } => st.records.push(ChannelRecord {
                direction: direction_name(from),
                seq: msg.seq,
                t_send_s: msg.t_send_s,
                nominal_delay_s,
                due_unix_ns: 0,
                published_unix_ns: 0,
                error_us: 0.0,
                dropped: 1,
            }),
            Fate::Deliver {
                nominal_delay_s,
                due_s,
            } => {
                let due_unix_ns = epoch_unix_ns + (due_s * 1e9).round() as u64;
                st.line.push(
                    due_s,
                    msg.seq,
                    Queued {
                        from,
                        out_key,
                        seq: msg.seq,
                        t_send_s: msg.t_send_s,
                        nominal_delay_s,
                        due_unix_ns,
                        payload: payload.to_vec(),
                    },
                );
                self.wake.notify_one();
            }
        }
    }
}

/// Run the emulator until both arms are gone (or a signal, or the safety deadline).
pub fn run(args: NodeArgs) -> Result<()> {
    let loaded = args.scenario.load()?;
    let sc = loaded.scenario.clone();
    let keys = Keys::new(&args.session)?;
    let stop = StopFlag::install()?;
    let clock = Arc::new(SystemClock::new(args.sleep));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    // The run folder's resolved scenario: whoever collects the run (`teleop collect`) reads it.
    write_if_changed(&args.out.join("scenario.toml"), &loaded.resolved_toml)?;
    let session = session::open(args.zenoh.config(
        Identity::ChannelEmulator,
        &[],
        &[DEFAULT_ENDPOINT],
    )?)?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive("channel"))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring liveliness: {e}"))?;

    let start_pub = session
        .declare_publisher(keys.start())
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring publisher {}: {e}", keys.start()))?;

    let mut presence = ArmPresence::watch(&session, &keys)?;
    // Listen to the raw states before deciding t = 0: if the arms are already running (this
    // emulator was restarted under a live session), adopt their epoch instead of a new one.
    let running = start::RunningEpoch::watch(&session, &keys, &args.session)?;
    let fresh = start::emulator_wait_for_arms(
        &mut presence,
        clock.as_ref(),
        Duration::from_secs_f64(args.start_timeout_s),
        &stop,
    )?;
    let epoch = match running.estimate(Duration::from_millis(300)) {
        Some(e) => {
            tracing::warn!(
                "channel-emulator: the arms are already running; rejoining their session at t = {:.3} s",
                (clock.now_unix_ns() as f64 - e as f64) * 1e-9
            );
            e
        }
        None => fresh,
    };
    drop(running);
    let start_msg = StartMsg {
        session: args.session.clone(),
        epoch_unix_ns: epoch,
        scenario_sha256: loaded.fingerprint_bytes(),
    };
    start::announce(&start_pub, &start_msg)?;
    tracing::info!("channel-emulator: both arms present; t = 0 at unix {epoch} ns");

    let shared = Arc::new(Shared {
        state: Mutex::new(State {
            line: DelayLine::new(),
            streams: HashMap::new(),
            tm: sc.tm.clone(),
            ts: sc.ts.clone(),
            channel: sc.channel.clone(),
            dt_s: sc.dt_s,
            records: Vec::with_capacity(2 * sc.steps as usize + 16),
            received: [0, 0],
            rejected: BTreeMap::new(),
        }),
        wake: Condvar::new(),
    });
    // Every stream's raw state: the arms' `master` and `slave`, and a load test's many.
    let _sub = {
        let shared = shared.clone();
        let name = args.session.clone();
        let stream_keys = keys.clone();
        let arrival_clock = clock.clone();
        let prefix = format!("{}/", keys.root());
        session
            .declare_subscriber(keys.all_states())
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let stream = key
                    .strip_prefix(&prefix)
                    .and_then(|k| k.strip_suffix("/state"))
                    .unwrap_or_default();
                let now = arrival_clock.now_unix_ns();
                shared.arrive(
                    &stream_keys,
                    stream,
                    &sample.payload().to_bytes(),
                    &name,
                    epoch,
                    now,
                );
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.all_states()))?
    };

    // Announcer and presence watcher: a thread that repeats the start and notices when the
    // arms are gone. It flags `finished` for the scheduler.
    let finished = StopFlag::never();
    let safety_deadline = Instant::now()
        + Duration::from_nanos(start::START_MARGIN_NS)
        + Duration::from_secs_f64(
            sc.duration_s
                + sc.tm.upper_bound_s()
                + sc.ts.upper_bound_s()
                + sc.channel.jitter_s
                + 10.0,
        );
    let watcher = {
        let finished = finished.clone();
        let stop = stop.clone();
        std::thread::spawn(move || -> Option<String> {
            let mut last_announce = Instant::now();
            loop {
                for who in presence.poll(Duration::from_millis(20)) {
                    tracing::info!("channel-emulator: {who} is gone");
                }
                if !presence.is_alive("master") && !presence.is_alive("slave") {
                    finished.raise();
                    return None;
                }
                if stop.raised() {
                    finished.raise();
                    return Some("stopped by a signal".into());
                }
                if Instant::now() >= safety_deadline {
                    finished.raise();
                    return Some("the arms did not finish in time".into());
                }
                if last_announce.elapsed() >= Duration::from_millis(ANNOUNCE_PERIOD_MS) {
                    let _ = start::announce(&start_pub, &start_msg);
                    last_announce = Instant::now();
                }
            }
        })
    };

    schedule(&shared, &session, clock.as_ref(), &finished);
    let reason = watcher
        .join()
        .unwrap_or(Some("the watcher thread panicked".into()));

    let st = shared.state.lock().expect("state lock");
    let report = report(
        &st,
        &args.session,
        epoch,
        reason.clone(),
        args.zenoh.tls.is_some(),
    );
    write_records(&args.out.join("channel.csv"), &st.records)?;
    net::arm_node::write_report(&args.out.join("channel.json"), &report)?;
    tracing::info!(
        "channel-emulator: master->slave {} samples, error p50 {:.1} us p99 {:.1} us; slave->master {} samples, error p50 {:.1} us p99 {:.1} us; rejected {:?}",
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

/// The scheduler loop: publish each queued sample at its due time.
fn schedule(shared: &Shared, session: &zenoh::Session, clock: &dyn Clock, finished: &StopFlag) {
    clock.prepare_thread();
    // One express publisher per output stream, declared on first use.
    let mut publishers: HashMap<Arc<str>, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    let mut st = shared.state.lock().expect("state lock");
    loop {
        if finished.raised() {
            return;
        }
        // The line orders by due time in seconds; each item carries its wall-clock due instant.
        let Some(due_ns) = st.line.peek().map(|q| q.due_unix_ns) else {
            st = shared
                .wake
                .wait_timeout(st, Duration::from_millis(20))
                .expect("state lock")
                .0;
            continue;
        };
        let now = clock.now_unix_ns();
        if now + HANDOVER_NS < due_ns {
            // Bounded, so that the end of the run is noticed even with a far item queued.
            let wait =
                Duration::from_nanos(due_ns - now - HANDOVER_NS).min(Duration::from_millis(20));
            st = shared.wake.wait_timeout(st, wait).expect("state lock").0;
            continue;
        }
        let (_, _, item) = st.line.pop_due(f64::INFINITY).expect("non-empty");
        drop(st);
        clock.sleep_until(item.due_unix_ns);
        let publisher = match publishers.entry(item.out_key.clone()) {
            std::collections::hash_map::Entry::Occupied(e) => Some(e.into_mut()),
            std::collections::hash_map::Entry::Vacant(v) => session
                .declare_publisher(item.out_key.to_string())
                .express(true)
                // Block: a cut link delays what was due for it (and the samples behind it,
                // which come from the same cut-off arm); nothing is lost to a VM stall.
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .wait()
                .map_err(|e| tracing::warn!("channel-emulator: declaring {}: {e}", item.out_key))
                .ok()
                .map(|p| v.insert(p)),
        };
        let res = match publisher {
            Some(p) => p.put(item.payload).wait(),
            None => Ok(()),
        };
        let published = clock.now_unix_ns();
        st = shared.state.lock().expect("state lock");
        if let Err(e) = res {
            tracing::warn!("channel-emulator: publishing failed: {e}");
        }
        st.records.push(ChannelRecord {
            direction: direction_name(item.from),
            seq: item.seq,
            t_send_s: item.t_send_s,
            nominal_delay_s: item.nominal_delay_s,
            due_unix_ns: item.due_unix_ns,
            published_unix_ns: published,
            error_us: (published as f64 - item.due_unix_ns as f64) * 1e-3,
            dropped: 0,
        });
    }
}

fn report(
    st: &State,
    session: &str,
    epoch: u64,
    reason: Option<String>,
    secure: bool,
) -> ChannelReport {
    let dir = |from: Side| {
        let name = direction_name(from);
        let rows: Vec<&ChannelRecord> = st.records.iter().filter(|r| r.direction == name).collect();
        let mut err: Vec<f64> = rows
            .iter()
            .filter(|r| r.dropped == 0)
            .map(|r| r.error_us)
            .collect();
        DirectionReport {
            samples: st.received[index(from)],
            pending_at_end: st.line.iter().filter(|q| q.from == from).count() as u64,
            dropped: rows.iter().filter(|r| r.dropped == 1).count() as u64,
            published: err.len() as u64,
            error_us: spread(&mut err),
        }
    };
    ChannelReport {
        session: session.to_string(),
        secure,
        completed: reason.is_none(),
        reason,
        epoch_unix_ns: epoch,
        master_to_slave: dir(Side::Master),
        slave_to_master: dir(Side::Slave),
        rejected: st
            .rejected
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect(),
        cpu_time_s: net::stats::cpu_time_s(),
    }
}

/// Write `channel.csv`, sorted by direction then sequence number.
pub fn write_records(path: &Path, records: &[ChannelRecord]) -> Result<()> {
    let mut sorted = records.to_vec();
    sorted.sort_by(|a, b| a.direction.cmp(b.direction).then(a.seq.cmp(&b.seq)));
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in &sorted {
        w.serialize(r)?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Write `text` to `path` atomically, unless it already holds exactly that (under `teleop run`
/// the arms may be reading the same file).
fn write_if_changed(path: &Path, text: &str) -> Result<()> {
    if std::fs::read_to_string(path).is_ok_and(|t| t == text) {
        return Ok(());
    }
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}
