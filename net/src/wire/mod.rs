//! The wire format: the one module that knows how messages look as bytes.
//!
//! A frame is one version byte, one kind byte, the message encoded with bincode 2 (standard
//! configuration, through serde), and a CRC-32 (little endian) of everything before it.
//! bincode's 3.x release is an empty tombstone, so the workspace pins 2.x; call sites never
//! name bincode.
//!
//! Decoding rejects, with a reason that can be counted: an empty payload, a wrong version, a
//! wrong kind, a frame too short to hold a checksum, a checksum that does not match (bits
//! flipped on the way: the channel's `corrupt` impairment, or a broken link), a malformed or
//! oversized body, trailing bytes (a wrong length), and non-finite or absurd numbers. It never
//! panics, whatever the bytes.
//!
//! Messages: the arms publish [`StateMsg`]; the channel emulator relays each one as a
//! [`DeliveryMsg`] stamped with its due time, and in lockstep tells each arm how far it may
//! advance with a [`GrantMsg`] on the same topic (so both arrive in the order sent); it
//! announces t = 0 with [`StartMsg`] and what it has received with [`ReceivedMsg`].

pub use runfolder::ClockMode;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Version of the wire format. Bump it on any change of a message's fields or of the frame.
pub const WIRE_VERSION: u8 = 3;

/// Largest body accepted, bytes: a bound on what a hostile length prefix can make us allocate.
const MAX_BODY_BYTES: usize = 1024;

/// Bytes of the checksum at the end of a frame.
const CRC_BYTES: usize = 4;

/// Largest magnitude accepted for a position (m) or velocity (m/s): an arm of these programs
/// is a metre long; a value past this is garbage, not a measurement.
pub const MAX_ABS_VALUE: f64 = 1.0e3;

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_BODY_BYTES>()
}

/// Why a payload was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum DecodeError {
    /// No bytes at all.
    #[error("empty payload")]
    Empty,
    /// The first byte is not [`WIRE_VERSION`].
    #[error("wire version {0}, expected {WIRE_VERSION}")]
    Version(u8),
    /// The second byte names another message kind (or is missing).
    #[error("message kind {0}, expected {1}")]
    Kind(u8, u8),
    /// The frame's checksum does not match its bytes.
    #[error("checksum mismatch")]
    Checksum,
    /// The body does not decode (truncated, bad tag, oversized string).
    #[error("malformed body")]
    Malformed,
    /// Bytes are left after the message: the length is wrong.
    #[error("{0} trailing bytes")]
    TrailingBytes(usize),
    /// A number is NaN, infinite or absurdly large.
    #[error("non-finite or out-of-range value in {0}")]
    BadValue(&'static str),
}

impl DecodeError {
    /// A short stable name for counting rejections by reason.
    pub fn reason(&self) -> &'static str {
        match self {
            DecodeError::Empty => "empty",
            DecodeError::Version(_) => "version",
            DecodeError::Kind(..) => "kind",
            DecodeError::Checksum => "checksum",
            DecodeError::Malformed => "malformed",
            DecodeError::TrailingBytes(_) => "length",
            DecodeError::BadValue(_) => "value",
        }
    }
}

/// A message that can cross the wire.
pub trait WireMessage: Serialize + DeserializeOwned {
    /// The kind byte.
    const KIND: u8;
    /// Check the decoded values; the default accepts everything.
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
    /// Append the bincode body to `out`; a message sent every tick writes it by hand.
    fn write_body(&self, out: &mut Vec<u8>) {
        bincode::serde::encode_into_std_write(self, out, config())
            .expect("a wire message always encodes into memory");
    }
    /// Read a bincode body: the message and the bytes it took, or `None` if the bytes are not
    /// one. A message received every tick reads it by hand.
    fn read_body(body: &[u8]) -> Option<(Self, usize)> {
        bincode::serde::decode_from_slice(body, config()).ok()
    }
}

/// One arm's state at one tick: what the master and the slave publish, the coupling law's
/// payload (`common::coupling::Payload`) with its stamps.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StateMsg {
    /// Session name the sender belongs to.
    pub session: String,
    /// Tick index of the sender, from 0.
    pub seq: u64,
    /// Simulation time of sending, `seq * dt`, s.
    pub t_send_s: f64,
    /// Wall-clock time of sending, ns since the Unix epoch (virtual in lockstep).
    pub send_unix_ns: u64,
    /// End-effector position, m.
    pub x_m: [f64; 2],
    /// End-effector velocity, m/s.
    pub xd_m_s: [f64; 2],
    /// The wave the law sends (zero but for `wave`), sqrt(W).
    pub wave: [f64; 2],
    /// The energy in through the sender's port so far (its passivity observer's), J.
    pub energy_in_j: f64,
}

/// Largest magnitude accepted for a wave, sqrt(W): `sqrt(2 b_w) |x'|` for impedances and
/// speeds far beyond any arm here.
pub const MAX_ABS_WAVE: f64 = 1.0e4;

/// Largest input energy accepted, J (a run's port takes in joules; this is garbage).
pub const MAX_ENERGY_J: f64 = 1.0e9;

impl StateMsg {
    /// The message of `payload`, sample `seq` of session `session` sent at `t_send_s`
    /// (`send_unix_ns` on the sender's clock).
    pub fn of(
        session: &str,
        seq: u64,
        t_send_s: f64,
        send_unix_ns: u64,
        payload: &common::coupling::Payload,
    ) -> StateMsg {
        let a = |v: common::Vec2| [v[0], v[1]];
        StateMsg {
            session: session.to_string(),
            seq,
            t_send_s,
            send_unix_ns,
            x_m: a(payload.x_m),
            xd_m_s: a(payload.xd_m_s),
            wave: a(payload.wave),
            energy_in_j: payload.energy_in_j,
        }
    }

    /// The law's payload of a decoded (valid) message.
    pub fn payload(&self) -> common::coupling::Payload {
        let v = |a: [f64; 2]| common::Vec2::new(a[0], a[1]);
        common::coupling::Payload {
            x_m: v(self.x_m),
            xd_m_s: v(self.xd_m_s),
            wave: v(self.wave),
            energy_in_j: self.energy_in_j,
        }
    }
}

impl WireMessage for StateMsg {
    const KIND: u8 = 1;
    /// By hand, byte for byte what bincode writes (tested): every arm encodes one a tick, and
    /// bincode's serde path took about 2 300 instructions for it, a third of a lockstep
    /// tick's on the arm's thread.
    fn read_body(body: &[u8]) -> Option<(Self, usize)> {
        let mut r = BodyReader { bytes: body, at: 0 };
        r.state().map(|m| (m, r.at))
    }
    fn write_body(&self, out: &mut Vec<u8>) {
        write_varint(out, self.session.len() as u64);
        out.extend_from_slice(self.session.as_bytes());
        write_varint(out, self.seq);
        out.extend_from_slice(&self.t_send_s.to_le_bytes());
        write_varint(out, self.send_unix_ns);
        for v in self.x_m.iter().chain(&self.xd_m_s).chain(&self.wave) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.energy_in_j.to_le_bytes());
    }
    fn validate(&self) -> Result<(), DecodeError> {
        let ok = |v: f64| v.is_finite() && v.abs() <= MAX_ABS_VALUE;
        if !(self.t_send_s.is_finite() && self.t_send_s >= 0.0) {
            return Err(DecodeError::BadValue("t_send_s"));
        }
        if !self.x_m.iter().all(|v| ok(*v)) {
            return Err(DecodeError::BadValue("x_m"));
        }
        if !self.xd_m_s.iter().all(|v| ok(*v)) {
            return Err(DecodeError::BadValue("xd_m_s"));
        }
        if !self
            .wave
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_ABS_WAVE)
        {
            return Err(DecodeError::BadValue("wave"));
        }
        if !(self.energy_in_j.is_finite() && (0.0..=MAX_ENERGY_J).contains(&self.energy_in_j)) {
            return Err(DecodeError::BadValue("energy_in_j"));
        }
        Ok(())
    }
}

/// Why a well-formed sample does not belong to this run: the checks every receiver of a
/// [`StateMsg`] applies (the channel emulator and each arm's inbox), written once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SampleError {
    /// Another session's sample.
    #[error("another session")]
    Session,
    /// The send time is not the sender's tick time `seq * dt`, or lies in the future.
    #[error("send time inconsistent with the sequence number, or in the future")]
    Time,
}

impl SampleError {
    /// A short stable name for counting rejections by reason.
    pub fn reason(&self) -> &'static str {
        match self {
            SampleError::Session => "session",
            SampleError::Time => "time",
        }
    }
}

impl StateMsg {
    /// Check that this sample belongs to `session`, stepped at `dt_s`, and was not sent after
    /// `latest_send_s` (now plus whatever lead the receiver allows).
    pub fn check(&self, session: &str, dt_s: f64, latest_send_s: f64) -> Result<(), SampleError> {
        if self.session != session {
            return Err(SampleError::Session);
        }
        // Senders compute t_send as the product seq * dt, so it matches to rounding.
        let consistent =
            (self.t_send_s - self.seq as f64 * dt_s).abs() <= 1e-9 * (1.0 + self.t_send_s);
        if !consistent || self.t_send_s > latest_send_s {
            return Err(SampleError::Time);
        }
        Ok(())
    }
}

/// A relayed sample: the sender's state, stamped by the channel emulator with the simulation
/// time from which the receiver uses it (its first tick `t_i >= due_s`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeliveryMsg {
    /// The sample as its sender published it.
    pub state: StateMsg,
    /// Due time, s of simulation time: `t_send + T(t_send) + jitter` (and the reorder rule).
    pub due_s: f64,
}

impl WireMessage for DeliveryMsg {
    const KIND: u8 = 3;
    /// By hand, as bincode reads it (tested): an arm receives one a tick.
    fn read_body(body: &[u8]) -> Option<(Self, usize)> {
        let mut r = BodyReader { bytes: body, at: 0 };
        let state = r.state()?;
        let due_s = r.f64()?;
        Some((DeliveryMsg { state, due_s }, r.at))
    }
    fn validate(&self) -> Result<(), DecodeError> {
        self.state.validate()?;
        if !(self.due_s.is_finite() && self.due_s >= self.state.t_send_s) {
            return Err(DecodeError::BadValue("due_s"));
        }
        Ok(())
    }
}

/// Lockstep: the receiving arm may run every tick `i < ticks`, because every sample due by
/// then has already been relayed to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrantMsg {
    /// Session name.
    pub session: String,
    /// Ticks granted, counted from tick 0 (`u64::MAX`: the other arm is gone, run to the end).
    pub ticks: u64,
}

impl WireMessage for GrantMsg {
    const KIND: u8 = 4;
}

/// What arrives on an arm's delayed input.
#[derive(Debug, Clone, PartialEq)]
pub enum Relayed {
    /// A sample of the other arm.
    Delivery(DeliveryMsg),
    /// A lockstep grant.
    Grant(GrantMsg),
}

/// Decode a frame on an arm's delayed input: a delivery or a grant.
pub fn decode_relayed(bytes: &[u8]) -> Result<Relayed, DecodeError> {
    match bytes.get(1) {
        Some(&GrantMsg::KIND) => decode(bytes).map(Relayed::Grant),
        _ => decode(bytes).map(Relayed::Delivery),
    }
}

/// The channel emulator's start announcement: t = 0 is at `epoch_unix_ns`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartMsg {
    /// Session name.
    pub session: String,
    /// Wall-clock time of t = 0, ns since the Unix epoch.
    pub epoch_unix_ns: u64,
    /// SHA-256 of the resolved scenario the emulator runs: the arms refuse a different one.
    pub scenario_sha256: [u8; 32],
    /// The emulator's clock mode: the arms refuse a different one.
    pub clock: ClockMode,
}

impl WireMessage for StartMsg {
    const KIND: u8 = 2;
}

/// The channel emulator's receipt, on the start topic: the highest sequence number it has
/// received from each arm. An arm that has sent its last state waits for this before it
/// leaves, so its last samples are not lost in a queue when its session closes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReceivedMsg {
    /// Session name.
    pub session: String,
    /// Highest sequence number received from the master, if any.
    pub master: Option<u64>,
    /// Highest sequence number received from the slave, if any.
    pub slave: Option<u64>,
}

impl WireMessage for ReceivedMsg {
    const KIND: u8 = 5;
}

/// Longest log line an arm sends, bytes (the rest is cut at a character boundary).
pub const MAX_LOG_TEXT_BYTES: usize = 512;

/// What an arm shows of itself besides its state: the rows it logs and its log lines, on its
/// telemetry topic, for the run's MCAP log and live view (the channel emulator records them).
/// Nothing in the control path reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TelemetryMsg {
    /// Session name.
    pub session: String,
    /// The item.
    pub item: TelemetryItem,
}

/// One telemetry item.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TelemetryItem {
    /// A logged tick: the `<side>.csv` row.
    Row(runfolder::arm::ArmRow),
    /// A log line at simulation time `t_s`.
    Log {
        /// Simulation time, s.
        t_s: f64,
        /// Severity.
        level: LogLevel,
        /// The line.
        text: String,
    },
    /// The arm's last item: it logged `rows` rows in all.
    End {
        /// Rows sent.
        rows: u64,
    },
    /// The master's hand target from tick `tick` (at `t_s`) on (a person's, `kind = "live"`).
    Target {
        /// Simulation time, s.
        t_s: f64,
        /// The tick it took effect.
        tick: u64,
        /// The target, m.
        target_m: [f64; 2],
    },
}

/// Severity of a log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LogLevel {
    /// Information.
    Info,
    /// Something went wrong but the run goes on.
    Warning,
    /// The run stops.
    Error,
}

impl WireMessage for TelemetryMsg {
    const KIND: u8 = 6;
    fn validate(&self) -> Result<(), DecodeError> {
        match &self.item {
            TelemetryItem::Row(r) => {
                let ok = |v: f64| v.is_finite() && v.abs() <= 1.0e6;
                let values = [
                    r.t_s,
                    r.x1_m,
                    r.x2_m,
                    r.v1_m_s,
                    r.v2_m_s,
                    r.remote_x1_m,
                    r.remote_x2_m,
                    r.tau1_nm,
                    r.tau2_nm,
                    r.ahat1,
                    r.ahat2,
                    r.fh1_n,
                    r.fh2_n,
                    r.fe1_n,
                    r.fe2_n,
                    r.fc1_n,
                    r.fc2_n,
                    r.lateness_us,
                ];
                let law_ok = r
                    .law_values()
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= 1.0e12);
                if !values.iter().all(|v| ok(*v)) || !law_ok || r.t_s < 0.0 {
                    return Err(DecodeError::BadValue("telemetry row"));
                }
            }
            TelemetryItem::Log { t_s, text, .. } => {
                if !(t_s.is_finite() && *t_s >= 0.0) || text.len() > MAX_LOG_TEXT_BYTES {
                    return Err(DecodeError::BadValue("telemetry log line"));
                }
            }
            TelemetryItem::End { .. } => {}
            TelemetryItem::Target { t_s, target_m, .. } => {
                let ok = |v: f64| v.is_finite() && v.abs() <= 1.0e6;
                if !(ok(*t_s) && *t_s >= 0.0 && target_m.iter().all(|v| ok(*v))) {
                    return Err(DecodeError::BadValue("telemetry target"));
                }
            }
        }
        Ok(())
    }
}

/// Frame `body` as a message of `kind`: header, body, checksum. [`encode`] uses it; tests use
/// it to build frames whose checksum is right but whose body is not.
pub fn seal(kind: u8, body: &[u8]) -> Vec<u8> {
    seal_as(WIRE_VERSION, kind, body)
}

/// [`seal`] with another version byte (what a program of another version would send).
pub fn seal_as(version: u8, kind: u8, body: &[u8]) -> Vec<u8> {
    frame(version, kind, |out| out.extend_from_slice(body))
}

/// The one framing: version and kind bytes, the body `write` appends, its CRC-32.
fn frame(version: u8, kind: u8, write: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut out = Vec::with_capacity(128);
    out.extend_from_slice(&[version, kind]);
    write(&mut out);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Encode a message.
pub fn encode<M: WireMessage>(msg: &M) -> Vec<u8> {
    frame(WIRE_VERSION, M::KIND, |out| msg.write_body(out))
}

/// Decode and validate a message. The checksum comes first: a frame damaged anywhere, its
/// header included, is `checksum`; `version` and `kind` are for intact frames of another
/// program.
pub fn decode<M: WireMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    if bytes.is_empty() {
        return Err(DecodeError::Empty);
    }
    if bytes.len() < 2 + CRC_BYTES {
        return Err(DecodeError::Malformed);
    }
    let (framed, crc) = bytes.split_at(bytes.len() - CRC_BYTES);
    let crc = u32::from_le_bytes(crc.try_into().map_err(|_| DecodeError::Malformed)?);
    if crc32fast::hash(framed) != crc {
        return Err(DecodeError::Checksum);
    }
    let (version, kind, body) = (framed[0], framed[1], &framed[2..]);
    if version != WIRE_VERSION {
        return Err(DecodeError::Version(version));
    }
    if kind != M::KIND {
        return Err(DecodeError::Kind(kind, M::KIND));
    }
    let (msg, used): (M, usize) = M::read_body(body).ok_or(DecodeError::Malformed)?;
    if used != body.len() {
        return Err(DecodeError::TrailingBytes(body.len() - used));
    }
    msg.validate()?;
    Ok(msg)
}

mod body;
mod operator;
pub use body::delivery_frame;
use body::{write_varint, BodyReader};
pub use operator::*;

#[cfg(test)]
mod tests;
