//! What `summary.json` says of a distributed run: the arms' logs merged on their common grid,
//! timing, the channel's figures per direction, and the comparison against the offline
//! sampled-delay run of the same scenario.

use super::compare::compare_with_offline;
use crate::output::{self, Provenance};
use anyhow::Result;
use channel_emulator::ChannelReport;
use common::metrics::RunMetrics;
use common::sim::DelayModel;
use net::arm_node::ArmReport;
use net::files::read_json;
use net::scenario_args::LoadedScenario;
use net::wire::ClockMode;
use serde::Serialize;
use std::path::Path;

/// Per-direction channel figures in `summary.json`.
#[derive(Debug, Clone, Serialize)]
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
#[derive(Debug, Clone, Serialize)]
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
    fn of(r: &ArmReport) -> Self {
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
#[derive(Debug, Clone, Serialize)]
pub struct TimingPair {
    /// The master's loop.
    pub master: TimingSummary,
    /// The slave's loop.
    pub slave: TimingSummary,
}

/// `channel` of `summary.json`.
#[derive(Debug, Clone, Serialize)]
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
#[derive(Debug, Clone, Serialize)]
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
    /// Distributed RMS tracking error over the offline one.
    pub rms_error_ratio: f64,
    /// The offline run's RMS tracking error, m.
    pub offline_rms_m: f64,
}

/// The summary of a distributed run.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario, kind, model (always `sampled`: the network delivers samples), modes,
    /// completion.
    #[serde(flatten)]
    pub head: output::SummaryHead,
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
}

fn direction(
    emu: &channel_emulator::DirectionReport,
    receiver: &ArmReport,
    real: bool,
) -> DirectionSummary {
    let lead = receiver.inbox.arrival_lead_us;
    DirectionSummary {
        samples: emu.samples,
        delivered: emu.delivered,
        lost_random: emu.lost_random,
        lost_outage: emu.lost_outage,
        lost_queue: emu.lost_queue,
        lost_trace: emu.lost_trace,
        corrupted: emu.corrupted,
        duplicated: emu.duplicated,
        corrupted_copies_relayed: emu.corrupted_copies_relayed,
        copies_published: emu.copies_published,
        checksum_rejected: receiver
            .inbox
            .rejected
            .get("checksum")
            .copied()
            .unwrap_or(0),
        in_flight: emu.in_flight,
        received: receiver.inbox.accepted,
        late: receiver.inbox.late,
        late_max_us: receiver.inbox.late_max_us,
        error_p50_us: real.then_some(emu.error_us.p50),
        error_p99_us: real.then_some(emu.error_us.p99),
        error_max_us: real.then_some(emu.error_us.max),
        arrival_lead_p50_us: real.then_some(lead.p50),
        arrival_lead_p01_us: real.then_some(lead.p01),
    }
}

/// Build the summary of a finished distributed run in `dir` and write its `trajectory.csv`
/// (the arms' logs merged), judging it against the offline run row by row
/// ([`super::compare`]: memory bounded by the delays, not by the run's length).
pub fn summarize(
    dir: &Path,
    loaded: &LoadedScenario,
    session: &str,
    wall_time_s: Option<f64>,
) -> Result<RunSummary> {
    let sc = &loaded.scenario;
    let m_rep: ArmReport = read_json(&dir.join("master.json"))?;
    let s_rep: ArmReport = read_json(&dir.join("slave.json"))?;
    let c_rep: ChannelReport = read_json(&dir.join("channel.json"))?;
    let cmp = compare_with_offline(dir, sc, s_rep.contact)?;
    let metrics = cmp.metrics;
    let completed = m_rep.completed && s_rep.completed && c_rep.completed;
    let real = c_rep.clock == ClockMode::Real;
    let summary = RunSummary {
        head: output::SummaryHead::of(sc, "run", DelayModel::Sampled, completed),
        clock: c_rep.clock,
        dt_s: sc.dt_s,
        metrics,
        timing: TimingPair {
            master: TimingSummary::of(&m_rep),
            slave: TimingSummary::of(&s_rep),
        },
        channel: ChannelSummary {
            master_to_slave: direction(&c_rep.master_to_slave, &s_rep, real),
            slave_to_master: direction(&c_rep.slave_to_master, &m_rep, real),
            rejected: c_rep.rejected.clone(),
            lead_us: c_rep.lead_us,
            grants: c_rep.grants,
            emulator_cpu_time_s: c_rep.cpu_time_s,
        },
        faults: common::metrics::Faults {
            master_link: m_rep.link,
            slave_link: s_rep.link,
            master_saturated_ticks: m_rep.saturated_ticks,
            slave_saturated_ticks: s_rep.saturated_ticks,
        },
        offline_comparison: OfflineComparison {
            identical: cmp.rows_differing == 0,
            rows_differing: cmp.rows_differing,
            channel_identical: cmp.channel_differing == 0,
            channel_differing: cmp.channel_differing,
            first_channel_difference: cmp.first_channel_difference,
            max_deviation_m: cmp.max_deviation_m,
            rms_error_ratio: metrics.tracking.rms_m / cmp.offline_metrics.tracking.rms_m,
            offline_rms_m: cmp.offline_metrics.tracking.rms_m,
        },
        wall_time_s,
        session: session.to_string(),
        secure: c_rep.secure,
        provenance: Provenance::of(loaded),
        peak_rss_mb: net::stats::peak_rss_mb(),
    };
    Ok(summary)
}
