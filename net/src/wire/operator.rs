//! The live operator's messages: a person's input to the master's hand, and the early end of
//! a live session.

use super::*;

/// A person's input to the master's hand (`[operator] kind = "live"`), published by a source
/// (the live view's panels through the channel emulator, the keyboard through `teleop run`)
/// straight to the master: it never crosses the delayed channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperatorMsg {
    /// The session it belongs to.
    pub session: String,
    /// The source's own counter.
    pub seq: u64,
    /// When the source sent it, Unix ns (the latency to the tick that used it).
    pub send_unix_ns: u64,
    /// What the person did.
    pub input: OperatorInput,
}

/// One input (see `common::hand::HandInput`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum OperatorInput {
    /// Put the target here, m.
    Target([f64; 2]),
    /// Move the target here at the rate limit, m.
    Point([f64; 2]),
    /// Move the target at this velocity, m/s.
    Velocity([f64; 2]),
    /// Back to the start.
    Recenter,
    /// The hand pushes the handle with this force, N (appended: the variants before it keep
    /// their tags).
    Push([f64; 2]),
}

/// The largest velocity an operator input may ask for, m/s.
pub const MAX_OPERATOR_SPEED_M_S: f64 = 10.0;

/// The largest force an operator input may push with, N (a desk haptic device gives 10 to
/// 40 N; a hand, a few hundred at most).
pub const MAX_OPERATOR_FORCE_N: f64 = 500.0;

impl OperatorInput {
    /// The wire form of a hand's input.
    pub fn of(input: common::hand::HandInput) -> OperatorInput {
        use common::hand::HandInput as H;
        match input {
            H::Target(p) => OperatorInput::Target([p[0], p[1]]),
            H::Point(p) => OperatorInput::Point([p[0], p[1]]),
            H::Velocity(v) => OperatorInput::Velocity([v[0], v[1]]),
            H::Push(f) => OperatorInput::Push([f[0], f[1]]),
            H::Recenter => OperatorInput::Recenter,
        }
    }

    /// As the hand takes it.
    pub fn hand(self) -> common::hand::HandInput {
        use common::hand::HandInput as H;
        let v = |a: [f64; 2]| common::Vec2::new(a[0], a[1]);
        match self {
            OperatorInput::Target(p) => H::Target(v(p)),
            OperatorInput::Point(p) => H::Point(v(p)),
            OperatorInput::Velocity(p) => H::Velocity(v(p)),
            OperatorInput::Push(f) => H::Push(v(f)),
            OperatorInput::Recenter => H::Recenter,
        }
    }
}

impl WireMessage for OperatorMsg {
    const KIND: u8 = 7;
    fn validate(&self) -> Result<(), DecodeError> {
        let ok = |a: &[f64; 2], bound: f64| a.iter().all(|v| v.is_finite() && v.abs() <= bound);
        let fine = match &self.input {
            OperatorInput::Target(p) | OperatorInput::Point(p) => ok(p, MAX_ABS_VALUE),
            OperatorInput::Velocity(v) => ok(v, MAX_OPERATOR_SPEED_M_S),
            OperatorInput::Push(f) => ok(f, MAX_OPERATOR_FORCE_N),
            OperatorInput::Recenter => true,
        };
        if !fine {
            return Err(DecodeError::BadValue("operator input"));
        }
        Ok(())
    }
}

/// A live session ends early: every program's last tick is `last_tick` (a person pressed
/// `q`). Sent far enough ahead (more than the round trip) that every sample decided before it
/// is known is due by then, so the shortened run is still its offline twin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndMsg {
    /// The session.
    pub session: String,
    /// The last tick of the run.
    pub last_tick: u64,
}

impl WireMessage for EndMsg {
    const KIND: u8 = 8;
}
