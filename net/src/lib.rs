//! The network edge of the teleoperation system: everything the three real-time programs share
//! that is not physics. The physics and control live in `common`; this crate moves samples
//! between processes and keeps time.
//!
//! - [`wire`]: the one place that knows the byte format of a message (version byte + bincode 2).
//! - [`session`]: Zenoh flags, configuration and key expressions.
//! - [`secure`]: TLS with mutual authentication and the access-control rules by identity.
//! - [`start`]: the coordinated start (liveliness tokens, epoch announcement).
//! - [`clock`]: the seam through which every clock reading and every sleep goes.
//! - [`inbox`]: validation and hold of an arm's delayed input.
//! - [`arm_node`]: the real-time loop the master and slave programs run.
//! - [`chaos`]: the fault campaign's seam, a pause at a tick.
//! - [`files`]: the run folder's files (atomic writes, the CSV codec of every row type).
//! - [`node`], [`scenario_args`], [`exit`]: flags, logging, signals, exit codes.
//!
//! Invariants: call sites never name bincode; nothing here integrates dynamics (that is
//! `common`'s); payloads from the network are validated before anything uses them.

pub mod arm_node;
pub mod chaos;
pub mod clock;
pub mod inbox;
pub mod node;
pub mod ros2;
pub mod secure;
pub mod session;
pub mod start;
pub mod stats;
pub mod wire;
