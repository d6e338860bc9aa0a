//! The wire format: the one module that knows how messages look as bytes.
//!
//! A message is one version byte, one kind byte, then the message encoded with bincode 2
//! (standard configuration, through serde). bincode's 3.x release is an empty tombstone, so the
//! workspace pins 2.x; call sites never name bincode.
//!
//! Decoding rejects, with a reason that can be counted: an empty payload, a wrong version, a
//! wrong kind, a malformed or oversized body, trailing bytes (a wrong length), and non-finite
//! or absurd numbers. It never panics, whatever the bytes.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Version of the wire format. Bump it on any change of a message's fields.
pub const WIRE_VERSION: u8 = 1;

/// Largest body accepted, bytes: a bound on what a hostile length prefix can make us allocate.
const MAX_BODY_BYTES: usize = 1024;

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
}

/// One arm's state at one tick: what the master and the slave publish and the channel
/// emulator relays unchanged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    /// Session name the sender belongs to.
    pub session: String,
    /// Tick index of the sender, from 0.
    pub seq: u64,
    /// Simulation time of sending, `seq * dt`, s.
    pub t_send_s: f64,
    /// Wall-clock time of sending, ns since the Unix epoch.
    pub send_unix_ns: u64,
    /// End-effector position, m.
    pub x_m: [f64; 2],
    /// End-effector velocity, m/s.
    pub xd_m_s: [f64; 2],
}

impl WireMessage for StateMsg {
    const KIND: u8 = 1;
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
        Ok(())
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
}

impl WireMessage for StartMsg {
    const KIND: u8 = 2;
}

/// Encode a message.
pub fn encode<M: WireMessage>(msg: &M) -> Vec<u8> {
    let mut out = vec![WIRE_VERSION, M::KIND];
    bincode::serde::encode_into_std_write(msg, &mut out, config())
        .expect("a wire message always fits the body limit");
    out
}

/// Decode and validate a message.
pub fn decode<M: WireMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    let (&version, rest) = bytes.split_first().ok_or(DecodeError::Empty)?;
    if version != WIRE_VERSION {
        return Err(DecodeError::Version(version));
    }
    let (&kind, body) = rest.split_first().ok_or(DecodeError::Kind(0, M::KIND))?;
    if kind != M::KIND {
        return Err(DecodeError::Kind(kind, M::KIND));
    }
    let (msg, used): (M, usize) =
        bincode::serde::decode_from_slice(body, config()).map_err(|_| DecodeError::Malformed)?;
    if used != body.len() {
        return Err(DecodeError::TrailingBytes(body.len() - used));
    }
    msg.validate()?;
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> StateMsg {
        StateMsg {
            session: "s1".into(),
            seq: 42,
            t_send_s: 0.042,
            send_unix_ns: 1_700_000_000_000_000_000,
            x_m: [0.78, 0.85],
            xd_m_s: [-0.1, 0.2],
        }
    }

    #[test]
    fn round_trip() {
        let m = sample();
        assert_eq!(decode::<StateMsg>(&encode(&m)), Ok(m));
    }

    #[test]
    fn rejects_each_kind_of_garbage_with_its_reason() {
        let good = encode(&sample());
        assert_eq!(decode::<StateMsg>(&[]), Err(DecodeError::Empty));
        let mut v = good.clone();
        v[0] = 9;
        assert_eq!(decode::<StateMsg>(&v), Err(DecodeError::Version(9)));
        assert_eq!(decode::<StartMsg>(&good), Err(DecodeError::Kind(1, 2)));
        assert_eq!(
            decode::<StateMsg>(&good[..good.len() - 3]),
            Err(DecodeError::Malformed)
        );
        let mut v = good.clone();
        v.push(0);
        assert_eq!(decode::<StateMsg>(&v), Err(DecodeError::TrailingBytes(1)));
        for bad in [f64::NAN, f64::INFINITY, 1e9] {
            let mut m = sample();
            m.x_m[1] = bad;
            assert_eq!(
                decode::<StateMsg>(&encode(&m)),
                Err(DecodeError::BadValue("x_m"))
            );
            let mut m = sample();
            m.xd_m_s[0] = bad;
            assert_eq!(
                decode::<StateMsg>(&encode(&m)),
                Err(DecodeError::BadValue("xd_m_s"))
            );
        }
        let mut m = sample();
        m.t_send_s = -1.0;
        assert_eq!(
            decode::<StateMsg>(&encode(&m)),
            Err(DecodeError::BadValue("t_send_s"))
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100_000))]

        /// Whatever the bytes, decoding returns a value or an error, never a panic, and anything
        /// it accepts is finite and in range.
        #[test]
        fn decoding_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..96)) {
            if let Ok(m) = decode::<StateMsg>(&bytes) {
                prop_assert!(m.validate().is_ok());
            }
            let _ = decode::<StartMsg>(&bytes);
        }

        /// The same with a valid header, so that the body decoder itself is exercised.
        #[test]
        fn decoding_arbitrary_bodies_never_panics(body in proptest::collection::vec(any::<u8>(), 0..96)) {
            let mut v = vec![WIRE_VERSION, StateMsg::KIND];
            v.extend_from_slice(&body);
            if let Ok(m) = decode::<StateMsg>(&v) {
                prop_assert!(m.validate().is_ok());
            }
        }

        /// Corrupting one byte of a valid message never yields a panic, and a message that
        /// still decodes is a valid one.
        #[test]
        fn flipping_a_byte_is_caught_or_harmless(i in 0usize..64, flip in 1u8..=255) {
            let mut v = encode(&sample());
            let i = i % v.len();
            v[i] ^= flip;
            if let Ok(m) = decode::<StateMsg>(&v) {
                prop_assert!(m.validate().is_ok());
            }
        }
    }
}
