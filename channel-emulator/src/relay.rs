//! The relay's shared state: one channel model per stream, the queue of samples waiting to be
//! relayed, and what is checked when a sample arrives.

use crate::report::ChannelLog;
use common::channel::ChannelModel;
use common::delay::DelayLine;
use common::scenario::Scenario;
use common::Side;
use net::wire::{decode, delivery_frame, StateMsg};
use runfolder::channel::ChannelRecord;
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Condvar, Mutex};

/// How far into the future a sample's send time may be in real time, s (scheduling, clock
/// offsets).
const FUTURE_TOLERANCE_S: f64 = 0.5;

/// A delivery waiting for its time.
pub struct Queued {
    /// Whose sample.
    pub from: Side,
    /// Where to republish: `teleop/<session>/<stream>/state/delayed`.
    pub out_key: Arc<str>,
    /// When to publish it, ns since the Unix epoch (`epoch + due - lead`, or its arrival if
    /// that is later; 0 in lockstep: at once).
    pub publish_unix_ns: u64,
    /// The encoded [`DeliveryMsg`] (with a bit flipped, for a corrupted copy).
    pub payload: Vec<u8>,
    /// The sample's `channel.csv` row, with its first copy, completed when that is published.
    pub record: Option<ChannelRecord>,
}

/// One input stream: `master`, `slave`, or a load test's `master-7`.
pub struct Stream {
    model: ChannelModel,
    out_key: Arc<str>,
    /// Highest sequence number received (lockstep grants).
    highest_seq: Option<u64>,
}

/// How long after an arm's liveliness token is gone its stream counts as ended even if its
/// last samples never came: the token's end travels ahead of data still queued behind it.
pub const GONE_GRACE: std::time::Duration = std::time::Duration::from_millis(500);

/// Bookkeeping of one arm's stream: has it ended, and how far may the receiving arm run.
#[derive(Debug, Clone, Copy, Default)]
pub struct GrantState {
    /// Lockstep: ticks granted so far to the arm that receives this stream.
    pub sent: u64,
    /// When the sender's liveliness token went.
    pub gone_at: Option<std::time::Instant>,
}

/// Everything behind the relay's lock.
pub struct Relay {
    /// Samples waiting to be relayed, by due time: one line per direction (index: the
    /// sender, [`side_index`]), each with its own scheduler in real time, so a destination
    /// whose link is cut or slow holds up only its own line.
    pub lines: [DelayLine<Queued>; 2],
    streams: HashMap<Arc<str>, Stream>,
    sc: Scenario,
    session: String,
    root: String,
    epoch_unix_ns: u64,
    lockstep: bool,
    lead_ns: u64,
    /// `channel.csv` and the direction figures.
    pub log: ChannelLog,
    /// Refused payloads by reason.
    pub rejected: BTreeMap<&'static str, u64>,
    /// Lockstep: per arm stream (`master`, `slave`), the grant of its receiver.
    pub grants: [GrantState; 2],
    /// Lockstep grant messages sent.
    pub grants_sent: u64,
    /// When the last sample arrived (stall detection in lockstep).
    pub last_arrival: std::time::Instant,
    lookahead: [u64; 2],
}

/// The relay with the condition variables its schedulers wait on.
pub struct Shared {
    /// The state.
    pub relay: Mutex<Relay>,
    /// Lockstep: rung when anything was received (or an arm left).
    pub wake: Condvar,
    /// Real time: per direction, rung when a sample became the head of its line.
    pub line_wake: [Condvar; 2],
}

impl Shared {
    /// The shared state of `relay`.
    pub fn new(relay: Relay) -> Shared {
        Shared {
            relay: Mutex::new(relay),
            wake: Condvar::new(),
            line_wake: [Condvar::new(), Condvar::new()],
        }
    }
}

/// Index of a direction by its sender (`master`: master to slave, 0).
pub fn side_index(side: Side) -> usize {
    match side {
        Side::Master => 0,
        Side::Slave => 1,
    }
}

/// Which arm a stream belongs to, from its name: `master`, `master-<n>` (load tests) or the
/// same for `slave`.
pub fn stream_side(name: &str) -> Option<Side> {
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

/// Lockstep lookahead of `from`'s samples, in ticks: after sample `k`, every tick
/// `i < k + 1 + lookahead` of the receiver can be run, since any later sample is due no
/// earlier than `t_{k+1} + T_lower` (jitter and keep-order only add delay). The 1 us margin
/// keeps the bound strict under rounding; zero lookahead is a barrier per tick.
pub fn lookahead_ticks(model: &ChannelModel, dt_s: f64) -> u64 {
    (((model.min_delay_s() - 1e-6) / dt_s).floor() + 1.0).max(0.0) as u64
}

impl Relay {
    /// The relay of `sc` for `session`, t = 0 at `epoch_unix_ns`.
    pub fn new(
        sc: &Scenario,
        session: &str,
        root: &str,
        epoch_unix_ns: u64,
        lockstep: bool,
        lead_ns: u64,
        log: ChannelLog,
    ) -> Relay {
        Relay {
            lines: [DelayLine::new(), DelayLine::new()],
            streams: HashMap::new(),
            sc: sc.clone(),
            session: session.to_string(),
            root: root.to_string(),
            epoch_unix_ns,
            lockstep,
            lead_ns,
            log,
            rejected: BTreeMap::new(),
            grants: [GrantState::default(); 2],
            grants_sent: 0,
            last_arrival: std::time::Instant::now(),
            lookahead: [Side::Master, Side::Slave]
                .map(|s| lookahead_ticks(&ChannelModel::new(sc, s), sc.dt_s)),
        }
    }

    /// `teleop/<session>`.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// The session name.
    pub fn session(&self) -> &str {
        &self.session
    }

    /// The highest sequence number received from `from`.
    pub fn highest_seq(&self, from: Side) -> Option<u64> {
        self.streams.get(from.name()).and_then(|s| s.highest_seq)
    }

    /// Has `from`'s stream ended: its last sample (`seq = steps`) arrived, or its sender has
    /// been gone for [`GONE_GRACE`]? Then no sample of it will come any more.
    pub fn stream_ended(&self, from: Side) -> bool {
        let last = self.streams.get(from.name()).and_then(|s| s.highest_seq);
        last == Some(self.sc.steps)
            || self.grants[side_index(from)]
                .gone_at
                .is_some_and(|t| t.elapsed() >= GONE_GRACE)
    }

    /// Lockstep: the grant the arm receiving `from`'s samples may have now.
    pub fn grant_for(&self, from: Side) -> u64 {
        if self.stream_ended(from) {
            return u64::MAX;
        }
        let received = self
            .streams
            .get(from.name())
            .and_then(|s| s.highest_seq)
            .map_or(0, |h| h + 1);
        received + self.lookahead[side_index(from)]
    }

    fn reject(&mut self, reason: &'static str) {
        *self.rejected.entry(reason).or_default() += 1;
    }

    /// A raw sample arrived on `teleop/<session>/<stream>/state` at `arrival_unix_ns`,
    /// already decoded (outside the lock). Returns the direction whose line has a new head
    /// (its scheduler must look again), if any.
    pub fn arrive(
        &mut self,
        stream: &str,
        decoded: Result<StateMsg, net::wire::DecodeError>,
        frame: &[u8],
        arrival_unix_ns: u64,
    ) -> Option<Side> {
        let (msg, from) = match self.admit(stream, decoded, arrival_unix_ns) {
            Ok(admitted) => admitted,
            Err(reason) => {
                self.reject(reason);
                return None;
            }
        };
        let sc = &self.sc;
        let root = &self.root;
        // Looked up by `&str` first: `entry` would allocate the key for every sample.
        if !self.streams.contains_key(stream) {
            self.streams.insert(
                Arc::from(stream),
                Stream {
                    model: ChannelModel::new(sc, from),
                    out_key: Arc::from(format!("{root}/{stream}/state/delayed")),
                    highest_seq: None,
                },
            );
        }
        let Some(s) = self.streams.get_mut(stream) else {
            return None;
        };
        s.highest_seq = Some(msg.seq);
        self.last_arrival = std::time::Instant::now();
        self.log.received(from);
        let d = s.model.decide(msg.seq, msg.t_send_s);
        let out_key = s.out_key.clone();
        let record = ChannelRecord::of(&common::channel::SampleFate::of(
            from,
            msg.seq,
            msg.t_send_s,
            &d,
            sc.duration_s,
        ));
        // The copies to relay: the first (corrupted or not: a corrupted copy is relayed with a
        // flipped bit, and the receiver's checksum rejects it) and the duplicate, each only if
        // due within the run.
        let end_s = sc.duration_s;
        let copies: Vec<(f64, bool)> = d
            .due_s
            .map(|due| (due, d.corrupted))
            .into_iter()
            .chain(d.duplicate_due_s.map(|due| (due, false)))
            .filter(|(due, _)| common::tick::released_by(*due, end_s))
            .collect();
        if copies.is_empty() {
            // Lost, corrupted beyond use, or due after the run's end: final now.
            self.log.record(from, &record);
            return None;
        }
        let copies = Copies {
            dues: &copies,
            corrupt_bit_draw: d.corrupt_bit_draw,
            out_key,
            record,
        };
        self.queue(&msg, frame, from, copies, arrival_unix_ns)
    }

    /// End the run at tick `last_tick` (a live session ended early): samples decided from now
    /// on count as in flight if due after it, and are not relayed.
    pub fn end_at(&mut self, last_tick: u64) {
        if last_tick < self.sc.steps {
            self.sc.steps = last_tick;
            self.sc.duration_s = self.sc.t_s(last_tick);
        }
    }

    /// The checks on arrival: a sample decoded, of a known stream, of this session, at its
    /// tick's time, sent no later than allowed, and not seen before; `Err` is the reason to
    /// count it under.
    fn admit(
        &self,
        stream: &str,
        decoded: Result<StateMsg, net::wire::DecodeError>,
        arrival_unix_ns: u64,
    ) -> Result<(StateMsg, Side), &'static str> {
        let msg = decoded.map_err(|e| e.reason())?;
        let from = stream_side(stream).ok_or("stream")?;
        // Real time: a send time must not lie in the future. Lockstep: a sender cannot be past
        // the ticks it was granted.
        let latest_send_s = if self.lockstep {
            match stream {
                "master" | "slave" => {
                    let g = self.grant_for(from.other());
                    if g == u64::MAX {
                        f64::INFINITY
                    } else {
                        g as f64 * self.sc.dt_s
                    }
                }
                _ => f64::INFINITY,
            }
        } else {
            (arrival_unix_ns as f64 - self.epoch_unix_ns as f64) * 1e-9 + FUTURE_TOLERANCE_S
        };
        msg.check(&self.session, self.sc.dt_s, latest_send_s)
            .map_err(|e| e.reason())?;
        // A stream arrives in order; a sequence number seen before is a replay (or a copy
        // made by a broken network), not a sample: the model decides each sample once.
        let seen = self.streams.get(stream).and_then(|s| s.highest_seq);
        if seen.is_some_and(|h| msg.seq <= h) {
            return Err("replay");
        }
        Ok((msg, from))
    }

    /// Queue the copies of `msg` on its direction's line, the first carrying the sample's
    /// record; the direction whose line has a new head, if any.
    fn queue(
        &mut self,
        msg: &StateMsg,
        frame: &[u8],
        from: Side,
        copies: Copies,
        arrival_unix_ns: u64,
    ) -> Option<Side> {
        let mut record = Some(copies.record);
        let line = &mut self.lines[side_index(from)];
        let head_before = line.peek().map(|q| q.publish_unix_ns);
        for &(due_s, corrupted) in copies.dues {
            let due_unix_ns = self.epoch_unix_ns + (due_s * 1e9).round() as u64;
            // Real time: the lead before the due instant, or now if the delay is shorter.
            let publish_unix_ns = if self.lockstep {
                0
            } else {
                due_unix_ns
                    .saturating_sub(self.lead_ns)
                    .max(arrival_unix_ns)
            };
            // `frame` decoded as `msg`: forwarded as it came, with its due time.
            let mut payload = delivery_frame(frame, due_s);
            if corrupted {
                let bit = (copies.corrupt_bit_draw % (payload.len() as u64 * 8)) as usize;
                payload[bit / 8] ^= 1 << (bit % 8);
                self.log.corrupted_copy(from);
            }
            line.push(
                due_s,
                msg.seq,
                Queued {
                    from,
                    out_key: copies.out_key.clone(),
                    publish_unix_ns,
                    payload,
                    // The sample's row goes with its first copy.
                    record: record.take().map(|r| ChannelRecord {
                        due_unix_ns: Some(due_unix_ns),
                        ..r
                    }),
                },
            );
        }
        let head_after = line.peek().map(|q| q.publish_unix_ns);
        (head_after != head_before).then_some(from)
    }
}

/// The copies of one sample to relay.
struct Copies<'a> {
    /// Each copy's due time and whether it is corrupted.
    dues: &'a [(f64, bool)],
    /// Which bit a corrupted copy has flipped (the model's draw).
    corrupt_bit_draw: u64,
    /// Where they go.
    out_key: Arc<str>,
    /// The sample's `channel.csv` row.
    record: ChannelRecord,
}

impl Shared {
    /// Decode (outside the lock: it is the costly part) and hand a raw sample to the relay.
    pub fn arrive(&self, stream: &str, payload: &[u8], arrival_unix_ns: u64) {
        let decoded = decode::<StateMsg>(payload);
        let Ok(mut relay) = self.relay.lock() else {
            return;
        };
        let new_head = relay.arrive(stream, decoded, payload, arrival_unix_ns);
        // Lockstep: even a lost sample moves the other arm's grant on. Real time: only a new
        // head changes when its scheduler must wake (a wake-up is a system call; behind the
        // head, the scheduler will get to it).
        if relay.lockstep {
            self.wake.notify_one();
        } else if let Some(from) = new_head {
            self.line_wake[side_index(from)].notify_one();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_named_after_their_arm() {
        assert_eq!(stream_side("master"), Some(Side::Master));
        assert_eq!(stream_side("slave-12"), Some(Side::Slave));
        assert_eq!(stream_side("masterful"), None);
        assert_eq!(stream_side("other"), None);
    }

    #[test]
    fn lookahead_is_the_lower_delay_bound_in_whole_ticks() {
        let sc = Scenario::paper();
        // Tm >= 0.1 s, Ts >= 0.9 s at 1 ms.
        assert_eq!(
            lookahead_ticks(&ChannelModel::new(&sc, Side::Master), 1e-3),
            100
        );
        assert_eq!(
            lookahead_ticks(&ChannelModel::new(&sc, Side::Slave), 1e-3),
            900
        );
        let sc = Scenario::from_toml_str(
            common::scenario::PAPER_TOML,
            &["delay.master_to_slave={kind=\"constant\", delay_s=0.0}".into()],
        )
        .unwrap();
        assert_eq!(
            lookahead_ticks(&ChannelModel::new(&sc, Side::Master), 1e-3),
            0
        );
    }
}
