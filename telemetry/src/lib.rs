//! What a run shows to the robotics tools: every run folder's MCAP log (`run.mcap`) and the
//! Foxglove live view, written from the same messages.
//!
//! - `messages`: our own messages (each arm's state, the tracking error and delays, each
//!   sample's fate), protobuf by default and JSON with JSON Schemas on `--mcap-encoding json`,
//!   built from `common`'s rows and channel records;
//! - `scene`: both arms drawn as geometry (`foxglove.SceneUpdate`), with the delayed position
//!   each arm holds of the other as a ghost, and the walls, at 25 Hz
//!   ([`recorder::SCENE_PERIOD_NS`]): a view, while the states are on their topics every row;
//! - `mcap_log`: the MCAP file, written as the run goes in small chunks;
//! - `live`: the Foxglove WebSocket server (the SDK's, on a tokio runtime of one worker thread);
//! - `client`: a small synchronous client of the same protocol, for the benchmarks and the
//!   tests;
//! - `recorder`: the one entry point, which the offline simulator's sink and the channel
//!   emulator both call.
//!
//! Log times are simulation time (ns from t = 0); publish times are the wall-clock time of
//! recording in a real-time run, and equal to the log time offline and in lockstep. Nothing
//! here runs in an arm's loop: the emulator records from a thread of its own.

pub mod client;
pub mod live;
pub mod mcap_log;
pub mod messages;
pub mod offline;
pub mod operator;
pub mod recorder;
pub mod scene;

/// Severity of a log line (`foxglove.Log`'s levels).
pub use foxglove::schemas::log::Level as LogLevel;
pub use live::{Live, LiveError};
pub use mcap_log::McapLog;
pub use offline::RecordingSink;
pub use recorder::{MessageEncoding, RecordStats, Recorder, RunInfo};

/// Simulation time as a log time, ns.
pub fn sim_ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}
