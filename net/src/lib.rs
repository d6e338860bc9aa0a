//! The network edge of the teleoperation system: everything the three real-time programs share
//! that is not physics. The physics and control live in `common`; this crate moves samples.
//!
//! - `wire`: the one place that knows the byte format of a message (version byte + bincode 2).
//! - `scenario_args`, `zenoh_args`: the flags every program takes.
//! - `exit`: exit codes (2 bad input, 1 failure).
//!
//! Invariants: call sites never name bincode; every reading of the clock and every sleep goes
//! through `clock`; nothing here integrates dynamics.

pub mod exit;
pub mod scenario_args;
