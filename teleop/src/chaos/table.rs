//! What a campaign writes: `campaign.csv` (a row per run, rewritten atomically as each run
//! finishes, so an interrupted campaign leaves a valid partial table; nothing in it depends
//! on timing, so two lockstep campaigns of one seed write it byte for byte), `timing.csv`
//! (what does depend on timing) and `REPORT.md`.

use super::check::CHECKS;
use super::plan::{describe, Kind};
use super::Done;
use anyhow::Result;
use runfolder::ClockMode;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The campaign's settings and cost, for the report's head.
pub struct Head {
    pub seed: u64,
    pub clock: ClockMode,
    pub duration_s: f64,
    pub kinds: Vec<Kind>,
    pub scenario: String,
    pub wall_s: f64,
    pub jobs: usize,
}

fn outcome(o: &super::check::Outcome) -> String {
    match o {
        Ok(()) => "ok".into(),
        Err(e) => format!("FAIL: {e}"),
    }
}

fn not_applied(d: &Done) -> String {
    let v: Vec<String> = d
        .faults
        .iter()
        .zip(&d.ran.not_applied)
        .filter_map(|(f, n)| n.as_ref().map(|why| format!("{f} ({why})")))
        .collect();
    v.join(";")
}

/// `campaign.csv` and `timing.csv` of the runs finished so far, in run order.
pub fn write_csv(out: &Path, all: &[Done]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["run", "faults", "not_applied", "exit"];
    header.extend(CHECKS);
    header.extend([
        "completed",
        "ended_by",
        "verdict",
        "max_deviation_mm",
        "trajectory_sha256",
    ]);
    w.write_record(&header)?;
    for d in all {
        let f = &d.findings;
        let mut row = vec![
            d.run.to_string(),
            describe(&d.faults),
            not_applied(d),
            d.ran.exit_code.map_or("signal".into(), |c| c.to_string()),
        ];
        row.extend(f.outcomes.iter().map(outcome));
        row.extend([
            f.completed.to_string(),
            f.ended_by.clone(),
            f.verdict.clone(),
            f.max_deviation_mm
                .filter(|_| f.completed)
                .map_or(String::new(), |m| format!("{m:.6}")),
            f.trajectory_sha256.clone(),
        ]);
        w.write_record(&row)?;
    }
    runfolder::files::write_atomic(&out.join("campaign.csv"), &w.into_inner()?)?;
    let mut t = csv::Writer::from_writer(Vec::new());
    t.write_record([
        "run",
        "wall_s",
        "peak_speed_m_s",
        "garbage_sent",
        "segments_dropped",
        "relay_restarts",
        "plain_fds_growth",
        "threads_growth",
        "zenoh_pool_threads_growth",
        "rss_growth_kib",
    ])?;
    for d in all {
        let across = d.ran.across.as_ref();
        let growth = across.and_then(super::gauge::Across::growth);
        let g = |f: fn((i64, i64, i64)) -> i64| growth.map_or(String::new(), |v| f(v).to_string());
        t.write_record([
            d.run.to_string(),
            format!("{:.3}", d.ran.wall_s),
            format!("{:.4}", d.findings.peak_speed_m_s),
            d.ran.garbage_sent.to_string(),
            d.ran.segments_dropped.to_string(),
            across.map_or(0, |a| a.kills).to_string(),
            g(|v| v.0),
            g(|v| v.1),
            across
                .and_then(super::gauge::Across::pool_growth)
                .map_or(String::new(), |v| v.to_string()),
            g(|v| v.2),
        ])?;
    }
    runfolder::files::write_atomic(&out.join("timing.csv"), &t.into_inner()?)?;
    Ok(())
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// `REPORT.md`: the fault kinds against the outcomes, how runs ended, the checks, the worst
/// runs and the failed ones with the command that replays each.
pub fn write_report(
    out: &Path,
    head: &Head,
    all: &[Done],
    replay: impl Fn(u64) -> String,
) -> Result<()> {
    let mut r = String::new();
    let kinds: Vec<&str> = head.kinds.iter().map(|k| k.name()).collect();
    writeln!(
        r,
        "# Fault campaign: seed {}, {} runs\n",
        head.seed,
        all.len()
    )?;
    writeln!(
        r,
        "{} clock, {} s a run, faults drawn among {}, scenario {}; {:.0} s of wall time on {} job(s) \
         (run wall time p50 {:.1} s, p99 {:.1} s).\n",
        head.clock.name(),
        head.duration_s,
        kinds.join(", "),
        head.scenario,
        head.wall_s,
        head.jobs,
        percentile(&mut all.iter().map(|d| d.ran.wall_s).collect::<Vec<_>>(), 0.5),
        percentile(&mut all.iter().map(|d| d.ran.wall_s).collect::<Vec<_>>(), 0.99),
    )?;
    kinds_table(&mut r, &head.kinds, all)?;
    let none = all.iter().filter(|d| d.faults.is_empty()).count();
    writeln!(r, "\n{none} run(s) drew no fault.\n")?;
    // How runs ended.
    let mut ended: BTreeMap<String, usize> = BTreeMap::new();
    for d in all {
        let key = if d.findings.completed {
            format!("completed, {}", d.findings.verdict)
        } else {
            format!("incomplete, ended by {}", d.findings.ended_by)
        };
        *ended.entry(key).or_default() += 1;
    }
    writeln!(r, "## How the runs ended\n\n| outcome | runs |\n|---|---:|")?;
    for (k, n) in &ended {
        writeln!(r, "| {k} | {n} |")?;
    }
    writeln!(
        r,
        "\n## Invariants\n\n| check | held | broken |\n|---|---:|---:|"
    )?;
    for (i, name) in CHECKS.iter().enumerate() {
        let broken = all
            .iter()
            .filter(|d| d.findings.outcomes[i].is_err())
            .count();
        writeln!(r, "| {name} | {} | {broken} |", all.len() - broken)?;
    }
    resources(&mut r, all)?;
    // The worst completed runs by deviation, the fastest arms.
    let mut worst: Vec<&Done> = all
        .iter()
        .filter(|d| d.findings.completed && !d.faults.is_empty())
        .collect();
    worst.sort_by(|a, b| {
        b.findings
            .max_deviation_mm
            .unwrap_or(0.0)
            .total_cmp(&a.findings.max_deviation_mm.unwrap_or(0.0))
    });
    if !worst.is_empty() {
        writeln!(
            r,
            "\n## The completed runs furthest from their twin\n\n| run | faults | verdict | max deviation, mm | peak speed, m/s |\n|---:|---|---|---:|---:|"
        )?;
        for d in worst.iter().take(5) {
            writeln!(
                r,
                "| {} | `{}` | {} | {:.3} | {:.3} |",
                d.run,
                describe(&d.faults),
                d.findings.verdict,
                d.findings.max_deviation_mm.unwrap_or(f64::NAN),
                d.findings.peak_speed_m_s
            )?;
        }
    }
    let failed: Vec<&Done> = all.iter().filter(|d| !d.findings.held()).collect();
    writeln!(r, "\n## Runs that broke an invariant\n")?;
    if failed.is_empty() {
        writeln!(r, "None.")?;
    }
    for d in failed {
        writeln!(r, "- run {} (`{}`):", d.run, describe(&d.faults))?;
        for (name, o) in CHECKS.iter().zip(&d.findings.outcomes) {
            if let Err(e) = o {
                writeln!(r, "  - {name}: {e}")?;
            }
        }
        writeln!(r, "  - replay: `{}`", replay(d.run))?;
    }
    runfolder::files::write_atomic(&out.join("REPORT.md"), r.as_bytes())?;
    Ok(())
}

/// What the lasting processes gained across relay restarts, where it was measured.
fn resources(r: &mut String, all: &[Done]) -> std::fmt::Result {
    let grown: Vec<(i64, i64, i64)> = all
        .iter()
        .filter_map(|d| d.ran.across.as_ref()?.growth())
        .collect();
    if grown.is_empty() {
        return Ok(());
    }
    let max = |f: fn(&(i64, i64, i64)) -> i64| grown.iter().map(f).max().unwrap_or(0);
    writeln!(
        r,
        "
Across relay restarts, measured in {} run(s) (`resources`: `teleop run` and the arms \
         sampled before the relay was first killed and once the last restart had settled): the \
         largest growth of any of them was {} file(s), pipe(s) or event descriptor(s), {} thread(s) of its own, {} \
         KiB resident; of Zenoh's runtime pools' threads, {} (per run in `timing.csv`).",
        grown.len(),
        max(|g| g.0),
        max(|g| g.1),
        max(|g| g.2),
        all.iter()
            .filter_map(|d| d.ran.across.as_ref()?.pool_growth())
            .max()
            .unwrap_or(0)
    )
}

/// The fault kinds against the outcomes.
fn kinds_table(r: &mut String, kinds: &[Kind], all: &[Done]) -> std::fmt::Result {
    writeln!(r, "## Faults by kind\n")?;
    writeln!(
        r,
        "| fault | drawn | applied | runs with it | of which every invariant held |"
    )?;
    writeln!(r, "|---|---:|---:|---:|---:|")?;
    for k in kinds {
        let drawn: usize = all
            .iter()
            .map(|d| d.faults.iter().filter(|f| f.kind == *k).count())
            .sum();
        let applied: usize = all
            .iter()
            .map(|d| {
                d.faults
                    .iter()
                    .zip(&d.ran.not_applied)
                    .filter(|(f, n)| f.kind == *k && n.is_none())
                    .count()
            })
            .sum();
        let with: Vec<&Done> = all
            .iter()
            .filter(|d| d.faults.iter().any(|f| f.kind == *k))
            .collect();
        let held = with.iter().filter(|d| d.findings.held()).count();
        writeln!(
            r,
            "| {} | {drawn} | {applied} | {} | {held} |",
            k.name(),
            with.len()
        )?;
    }
    Ok(())
}
