//! What `summary.json` says of a distributed run: the arms' logs merged on their common grid,
//! timing, the channel's figures per direction, and the comparison against the offline
//! sampled-delay run of the same scenario.

use super::compare::compare_with_offline;
use anyhow::Result;
use common::sim::DelayModel;
use runfolder::arm::ArmReport;
use runfolder::emulator::ChannelReport;
use runfolder::files::read_json;
use runfolder::scenario::LoadedScenario;
use runfolder::summary::{
    ChannelSummary, DirectionSummary, OfflineComparison, Provenance, RunSummary, SummaryHead,
    TimingPair, TimingSummary,
};
use runfolder::ClockMode;
use std::path::Path;

fn direction(
    emu: &runfolder::emulator::DirectionReport,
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
    let cmp = compare_with_offline(dir, sc, s_rep.contact, [m_rep.port, s_rep.port])?;
    let metrics = cmp.metrics.clone();
    let completed = m_rep.completed && s_rep.completed && c_rep.completed;
    let real = c_rep.clock == ClockMode::Real;
    let mut offline_comparison = OfflineComparison {
        identical: cmp.rows_differing == 0,
        rows_differing: cmp.rows_differing,
        channel_identical: cmp.channel_differing == 0,
        channel_differing: cmp.channel_differing,
        first_channel_difference: cmp.first_channel_difference,
        max_deviation_m: cmp.max_deviation_m,
        rms_error_ratio: metrics.tracking.rms_m / cmp.offline_metrics.tracking.rms_m,
        offline_rms_m: cmp.offline_metrics.tracking.rms_m,
        late_samples: m_rep.inbox.late + s_rep.inbox.late,
        external_plant: sc.master.plant.robot().is_some() || sc.slave.plant.robot().is_some(),
        verdict: common::metrics::TwinVerdict::Outside,
        verdict_reason: None,
    };
    // The one rule (`common::metrics::judge_twin`), the same `pairs.json` and the tests use.
    match common::metrics::judge_twin(&offline_comparison.twin_figures(c_rep.clock, completed)) {
        Ok(v) => offline_comparison.verdict = v,
        Err(why) => offline_comparison.verdict_reason = Some(why),
    }
    let summary = RunSummary {
        head: SummaryHead::of(sc, "run", DelayModel::Sampled, completed),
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
        offline_comparison,
        wall_time_s,
        session: session.to_string(),
        secure: c_rep.secure,
        provenance: Provenance::of(loaded),
        peak_rss_mb: runfolder::process::peak_rss_mb(),
        plants: [&m_rep, &s_rep]
            .into_iter()
            .filter_map(|r| Some((r.side.clone(), r.plant.clone()?)))
            .collect(),
    };
    Ok(summary)
}
