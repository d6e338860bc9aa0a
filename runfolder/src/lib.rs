//! What a run folder holds, in one place. Every file a run writes is typed here, with its
//! codec, so "what is in a run folder" has one answer, and the programs that write a folder
//! (`teleop sim`, the arms, the channel emulator, `teleop run` and `collect`) and those that
//! read one (`teleop report`, `collect`, the tests) agree by construction:
//!
//! | file | type | written by |
//! |---|---|---|
//! | `scenario.toml` | [`scenario::LoadedScenario`] (the resolved text) | every program |
//! | `trajectory.csv` | [`trajectory`] (`common::trajectory::TrajectoryRow`) | `teleop sim`, `teleop run`/`collect` |
//! | `master.csv`, `slave.csv` | [`arm::ArmRow`] | each arm |
//! | `master.json`, `slave.json` | [`arm::ArmReport`] | each arm |
//! | `channel.csv` | [`channel::ChannelRecord`] | the channel emulator, `teleop sim --delay-model sampled` |
//! | `channel.json` | [`emulator::ChannelReport`] | the channel emulator |
//! | `summary.json` | [`summary::SimSummary`], [`summary::RunSummary`], [`summary::IncompleteSummary`] | `teleop sim`, `teleop run`/`collect` (last, atomically) |
//! | `pairs.json` | [`summary::PairsReport`] | `teleop run --pairs` |
//! | `channel.csv`, `summary.json` of a link | [`link::LinkRecord`], [`link::LinkSummary`] | `teleop link` |
//!
//! (`run.mcap` is the `telemetry` crate's; the figures in `plots/` are `teleop report`'s.)
//!
//! Not here: how any of it is computed. This crate depends on `common` for the row and figure
//! types and on nothing of the network edge: an offline program reads and writes run folders
//! without `net`.

pub mod arm;
pub mod channel;
pub mod emulator;
pub mod exit;
pub mod files;
pub mod link;
pub mod process;
pub mod scenario;
pub mod summary;
pub mod timing;
pub mod trajectory;

use serde::{Deserialize, Serialize};

/// How the three programs of a distributed run keep time; all three must agree. Part of the
/// start protocol and of every report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Wall-clock deadlines: the run takes its duration in real time.
    #[default]
    Real,
    /// Virtual time: each arm runs a tick as soon as its inputs are known (the emulator's
    /// grants); the run reproduces the offline sampled model exactly, as fast as it can go.
    Lockstep,
}

impl ClockMode {
    /// The name on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Real => "real",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// How a run's own messages are encoded in `run.mcap` and the live view (the scene and the
/// log lines are the Foxglove SDK's protobuf messages either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum McapEncoding {
    /// Protobuf with its descriptor: compact, and what the Foxglove app reads natively.
    #[default]
    Protobuf,
    /// JSON with a JSON Schema: text, for tools that want it.
    Json,
}

impl McapEncoding {
    /// `protobuf` or `json`.
    pub fn name(self) -> &'static str {
        match self {
            McapEncoding::Protobuf => "protobuf",
            McapEncoding::Json => "json",
        }
    }
}
