//! The per-tick bodies by hand: a sample's [`StateMsg`] written and read, and a delivery made
//! from the frame the relay received, each to bincode's own bytes and acceptance (tested in
//! `tests.rs`). bincode's serde path costs thousands of instructions per message; a sample is
//! sent by each arm and relayed by the emulator every tick.

use super::{DeliveryMsg, StateMsg, WireMessage, CRC_BYTES, MAX_BODY_BYTES, WIRE_VERSION};

/// A bincode body read by hand, accepting exactly what bincode's `standard()` decoder
/// accepts for the fields read (tested on arbitrary and damaged bodies).
pub(super) struct BodyReader<'a> {
    pub(super) bytes: &'a [u8],
    pub(super) at: usize,
}

impl<'a> BodyReader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let b = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(b)
    }
    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.take(N)?.try_into().ok()
    }
    fn varint(&mut self) -> Option<u64> {
        Some(match self.array::<1>()?[0] {
            v @ 0..=250 => u64::from(v),
            251 => u64::from(u16::from_le_bytes(self.array()?)),
            252 => u64::from(u32::from_le_bytes(self.array()?)),
            253 => u64::from_le_bytes(self.array()?),
            _ => return None,
        })
    }
    pub(super) fn f64(&mut self) -> Option<f64> {
        Some(f64::from_le_bytes(self.array()?))
    }
    fn pair(&mut self) -> Option<[f64; 2]> {
        Some([self.f64()?, self.f64()?])
    }
    fn string(&mut self) -> Option<String> {
        let n = usize::try_from(self.varint()?).ok()?;
        if n > MAX_BODY_BYTES {
            return None;
        }
        String::from_utf8(self.take(n)?.to_vec()).ok()
    }
    pub(super) fn state(&mut self) -> Option<StateMsg> {
        Some(StateMsg {
            session: self.string()?,
            seq: self.varint()?,
            t_send_s: self.f64()?,
            send_unix_ns: self.varint()?,
            x_m: self.pair()?,
            xd_m_s: self.pair()?,
            wave: self.pair()?,
            energy_in_j: self.f64()?,
        })
    }
}

/// bincode's variable-length unsigned integer (its `standard()` configuration): one byte up
/// to 250, else a marker byte and the little-endian `u16`, `u32` or `u64`.
pub(super) fn write_varint(out: &mut Vec<u8>, v: u64) {
    if v <= 250 {
        out.push(v as u8);
    } else if v <= u64::from(u16::MAX) {
        out.push(251);
        out.extend_from_slice(&(v as u16).to_le_bytes());
    } else if v <= u64::from(u32::MAX) {
        out.push(252);
        out.extend_from_slice(&(v as u32).to_le_bytes());
    } else {
        out.push(253);
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// The frame of the [`DeliveryMsg`] of a [`StateMsg`] frame that [`decode`] accepted, due at
/// `due_s`: byte for byte `encode(&DeliveryMsg { state, due_s })` for a frame [`encode`] made
/// (bincode writes a struct as its fields in order and an `f64` as its eight little-endian
/// bytes; tested), without encoding the sample again. The relay forwards every sample it
/// receives, and the encoding was a fifth of its receiving thread's instructions.
pub fn delivery_frame(state_frame: &[u8], due_s: f64) -> Vec<u8> {
    let body = state_frame
        .get(2..state_frame.len().saturating_sub(CRC_BYTES))
        .unwrap_or_default();
    super::frame(WIRE_VERSION, DeliveryMsg::KIND, |out| {
        out.extend_from_slice(body);
        out.extend_from_slice(&due_s.to_le_bytes());
    })
}
