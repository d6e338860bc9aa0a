//! `summary.json` (written last, atomically: a folder with one is complete) and `pairs.json`.
//! Every summary starts with a [`SummaryHead`] and ends with its [`Provenance`]; a distributed
//! run's says how it compares with its offline twin ([`OfflineComparison`], judged by
//! `common::metrics::judge_twin`, the one rule).

use crate::arm::ArmReport;
use crate::scenario::LoadedScenario;
use crate::ClockMode;
use common::metrics::{RunMetrics, TwinFigures, TwinVerdict};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Where a run came from: enough to repeat it from its own folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Provenance {
    /// `teleop <version>`.
    pub program: String,
    /// SHA-256 of the resolved `scenario.toml`.
    pub scenario_sha256: String,
    /// The scenario's source (a path or `built-in paper`).
    pub scenario_source: String,
    /// The command line, as given.
    pub command_line: Vec<String>,
}

impl Provenance {
    /// Provenance of this process's run of `loaded`.
    pub fn of(loaded: &LoadedScenario) -> Self {
        Provenance {
            program: format!("teleop {}", env!("CARGO_PKG_VERSION")),
            scenario_sha256: loaded.sha256_hex.clone(),
            scenario_source: loaded.source.clone(),
            command_line: std::env::args().collect(),
        }
    }
}

/// What every `summary.json` starts with.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SummaryHead {
    /// Scenario name.
    pub scenario: String,
    /// `sim` or `run`.
    pub kind: String,
    /// `continuous` or `sampled` (a distributed run is always `sampled`).
    pub delay_model: String,
    /// The slave's gravity mode.
    pub slave_gravity: String,
    /// The master's gravity mode.
    pub master_gravity: String,
    /// The run finished.
    pub completed: bool,
}

impl SummaryHead {
    /// The head of a summary of `sc`.
    pub fn of(
        sc: &common::scenario::Scenario,
        kind: &str,
        model: common::sim::DelayModel,
        completed: bool,
    ) -> Self {
        SummaryHead {
            scenario: sc.name.clone(),
            kind: kind.to_string(),
            delay_model: model.name().to_string(),
            slave_gravity: sc.slave.gravity_mode.name().to_string(),
            master_gravity: sc.master.gravity_mode.name().to_string(),
            completed,
        }
    }
}

/// The summary of an offline run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SimSummary {
    /// Scenario, kind, model, modes, completion.
    #[serde(flatten)]
    pub head: SummaryHead,
    /// The figures.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Link outages (sampled model) and actuator saturation.
    pub faults: common::metrics::Faults,
    /// Wall-clock time of the simulation itself (not of writing files), s.
    pub wall_time_s: f64,
    /// Peak resident memory of the process, MB.
    #[serde(default)]
    pub peak_rss_mb: f64,
    /// Where it came from.
    pub provenance: Provenance,
}

/// Per-direction channel figures in `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DirectionSummary {
    /// Samples the emulator received.
    pub samples: u64,
    /// Samples delivered within the run (the model's fate `delivered`).
    pub delivered: u64,
    /// Samples lost at random.
    pub lost_random: u64,
    /// Samples lost to a scheduled outage.
    pub lost_outage: u64,
    /// Samples dropped at a full queue (`limit_packets`).
    pub lost_queue: u64,
    /// Samples a per-packet trace records as lost.
    pub lost_trace: u64,
    /// Samples whose only copy was corrupted.
    pub corrupted: u64,
    /// Samples the channel sent twice.
    pub duplicated: u64,
    /// Copies relayed with a flipped bit.
    pub corrupted_copies_relayed: u64,
    /// Copies published (duplicates and corrupted ones included).
    pub copies_published: u64,
    /// Payloads the receiving arm rejected for a wrong checksum: every corrupted copy, and
    /// nothing else on a clean network.
    pub checksum_rejected: u64,
    /// Samples due after the end of the run.
    pub in_flight: u64,
    /// Samples the receiving arm accepted.
    pub received: u64,
    /// Of those, samples that arrived after the tick that should have used them (used one
    /// tick or more late: the one way a real-time run departs from its offline twin).
    pub late: u64,
    /// How late the latest of them was, us.
    pub late_max_us: f64,
    /// Emulator's own view: publication minus scheduled time, us (real time; null in lockstep).
    pub error_p50_us: Option<f64>,
    /// p99 of the same.
    pub error_p99_us: Option<f64>,
    /// Largest.
    pub error_max_us: Option<f64>,
    /// Receiver's view: how long before its due instant a sample arrived, us (the emulator's
    /// lead minus the hop; real time; null in lockstep).
    pub arrival_lead_p50_us: Option<f64>,
    /// The 1 % of samples that arrived closest to their due instant arrived at least this
    /// long before it, us.
    pub arrival_lead_p01_us: Option<f64>,
}

/// Timing of one arm in `summary.json` (the lateness figures are null in lockstep: virtual
/// ticks are never late).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TimingSummary {
    /// Steps taken.
    pub ticks: u64,
    /// Ticks later than 100 us.
    pub late_ticks: Option<u64>,
    /// Median lateness, us.
    pub lateness_p50_us: Option<f64>,
    /// p99 lateness, us.
    pub lateness_p99_us: Option<f64>,
    /// Largest lateness, us.
    pub lateness_max_us: Option<f64>,
    /// Wall-clock time of the arm's loop, first tick to last, s (lockstep: how fast virtual
    /// time ran).
    pub loop_wall_s: f64,
    /// CPU time of the arm's process, s.
    pub cpu_time_s: f64,
    /// States the arm could not hand to its sender (queue full: the link was cut).
    pub send_overflow: u64,
}

impl TimingSummary {
    pub fn of(r: &ArmReport) -> Self {
        let t = r.timing;
        let real = r.clock == ClockMode::Real;
        TimingSummary {
            loop_wall_s: r.loop_wall_s,
            cpu_time_s: r.cpu_time_s,
            ticks: t.ticks,
            late_ticks: real.then_some(t.late_ticks),
            lateness_p50_us: real.then_some(t.lateness_us.p50),
            lateness_p99_us: real.then_some(t.lateness_us.p99),
            lateness_max_us: real.then_some(t.lateness_us.max),
            send_overflow: r.send_overflow,
        }
    }
}

/// `timing` of `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TimingPair {
    /// The master's loop.
    pub master: TimingSummary,
    /// The slave's loop.
    pub slave: TimingSummary,
}

/// `channel` of `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ChannelSummary {
    /// `Tm` direction.
    pub master_to_slave: DirectionSummary,
    /// `Ts` direction.
    pub slave_to_master: DirectionSummary,
    /// Payloads the emulator refused, by reason.
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// How far ahead of its due instant the emulator relayed each sample (real time), us.
    pub lead_us: f64,
    /// Lockstep grants the emulator sent.
    pub grants: u64,
    /// CPU time of the emulator, s.
    pub emulator_cpu_time_s: f64,
}

/// `offline_comparison` of `summary.json`: the run against `teleop sim --delay-model sampled`
/// of the same scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OfflineComparison {
    /// Every logged row equals the offline one, bit for bit.
    pub identical: bool,
    /// Logged rows that differ in any column.
    pub rows_differing: u64,
    /// Every sample's fate and due time (the model's columns of `channel.csv`) equals the
    /// offline model's.
    pub channel_identical: bool,
    /// Samples whose model columns differ (or that only one side has).
    pub channel_differing: u64,
    /// The first sample that differs, run and offline, if any.
    pub first_channel_difference: Option<String>,
    /// Largest distance between the distributed and the offline positions (either arm) at a
    /// logged step, m.
    pub max_deviation_m: f64,
    /// Distributed RMS tracking error over the offline one (information: the verdict does not
    /// use it).
    pub rms_error_ratio: f64,
    /// The offline run's RMS tracking error, m.
    pub offline_rms_m: f64,
    /// Samples used a tick (or more) late, both directions: the one way a real-time run may
    /// depart from its twin.
    #[serde(default)]
    pub late_samples: u64,
    /// An arm was outside the program (`plant = "ros2"`): the twin is the model of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub external_plant: bool,
    /// `identical`, `within-tolerance`, `external-plant` or `outside`
    /// (`common::metrics::judge_twin`).
    pub verdict: TwinVerdict,
    /// Why `outside`, if it is.
    pub verdict_reason: Option<String>,
}

impl OfflineComparison {
    /// The figures the verdict is taken from (and a run that did not complete).
    pub fn twin_figures(&self, clock: ClockMode, completed: bool) -> TwinFigures {
        TwinFigures {
            completed,
            lockstep: clock == ClockMode::Lockstep,
            late_samples: self.late_samples,
            rows_differing: self.rows_differing,
            channel_differing: self.channel_differing,
            max_deviation_m: self.max_deviation_m,
            external_plant: self.external_plant,
        }
    }
}

impl RunSummary {
    /// The verdict on this run, taken again from its figures by the one rule.
    pub fn judge(&self) -> Result<TwinVerdict, String> {
        common::metrics::judge_twin(
            &self
                .offline_comparison
                .twin_figures(self.clock, self.head.completed),
        )
    }

    /// Read a distributed run's `summary.json`.
    pub fn read(path: &std::path::Path) -> anyhow::Result<RunSummary> {
        crate::files::read_json(path)
    }
}

/// The summary of a distributed run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    /// Scenario, kind, model (always `sampled`: the network delivers samples), modes,
    /// completion.
    #[serde(flatten)]
    pub head: SummaryHead,
    /// `real` or `lockstep`.
    pub clock: ClockMode,
    /// The step, s.
    pub dt_s: f64,
    /// The figures.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Arm loop timing.
    pub timing: TimingPair,
    /// Channel figures.
    pub channel: ChannelSummary,
    /// Link outages seen by the arms and actuator saturation.
    pub faults: common::metrics::Faults,
    /// Against `teleop sim --delay-model sampled`.
    pub offline_comparison: OfflineComparison,
    /// Wall-clock time of the run as `teleop run` saw it, s (null when collected afterwards).
    pub wall_time_s: Option<f64>,
    /// Session name used.
    pub session: String,
    /// The channel emulator ran in secure mode (mutual TLS over QUIC, access control).
    pub secure: bool,
    /// Where it came from.
    pub provenance: Provenance,
    /// Peak resident memory of the process that judged the run and wrote this summary
    /// (`teleop run` or `teleop collect`), MB.
    pub peak_rss_mb: f64,
    /// The arms outside the program (`plant = "ros2"`), by side: their `<side>.json`'s
    /// `plant` (state age, outages, commands).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub plants: std::collections::BTreeMap<String, crate::arm::PlantReport>,
}

/// The summary of a run that did not finish: why, and which programs left a report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IncompleteSummary {
    /// Scenario name.
    pub scenario: String,
    /// `run`.
    pub kind: String,
    /// Always false.
    pub completed: bool,
    /// What went wrong.
    pub reason: String,
    /// Session name.
    pub session: String,
    /// The programs' own reports, as far as they wrote them (each says how far it got).
    pub reports: std::collections::BTreeMap<String, serde_json::Value>,
    /// Where it came from.
    pub provenance: Provenance,
}

/// One pair's line of `pairs.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairFigures {
    pub session: String,
    pub folder: PathBuf,
    pub completed: bool,
    /// Why not, if not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Equal to the offline twin bit for bit.
    pub identical: bool,
    /// Within the real-time tolerance of the twin (identical, or every sample's fate equal
    /// and within `REAL_TIME_TOLERANCE_M` when some samples were late).
    pub within_tolerance: bool,
    pub max_deviation_m: f64,
    /// Samples used a tick late (both directions).
    pub late_samples: u64,
    /// The worse arm's tick lateness, us (real time).
    pub lateness_p99_us: Option<f64>,
    pub lateness_max_us: Option<f64>,
    /// The worse direction's emulator error, us (real time).
    pub emulator_error_p50_us: Option<f64>,
    pub emulator_error_p99_us: Option<f64>,
}

/// `pairs.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PairsReport {
    pub scenario: String,
    pub clock: ClockMode,
    pub pairs: usize,
    /// Pairs that completed within the real-time tolerance of their twin (lockstep: equal).
    pub pairs_within_tolerance: usize,
    pub tolerance_m: f64,
    pub wall_time_s: f64,
    /// The emulator's CPU time over the run, % of one core.
    pub emulator_cpu_pct: f64,
    pub emulator_peak_rss_mb: f64,
    /// CPU of the busiest arm process, % of one core.
    pub arm_cpu_pct_max: f64,
    pub each: Vec<PairFigures>,
}
