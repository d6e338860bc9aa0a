//! `teleop run --pairs N`: N teleoperation pairs of one scenario through one channel emulator,
//! each in its own session and folder, judged each against the offline twin like a single
//! run, with the emulator's load.

use super::{print_run_summary, summarize, write_incomplete_summary, Launch, RunArgs};
use crate::output;
use anyhow::Result;
use common::metrics::REAL_TIME_TOLERANCE_M;
use net::node::StopFlag;
use runfolder::scenario::LoadedScenario;
use runfolder::summary::{PairFigures, PairsReport};
use runfolder::ClockMode;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub(super) fn run(args: &RunArgs, loaded: &LoadedScenario, base: &str, dir: &Path) -> Result<()> {
    let sc = &loaded.scenario;
    let n = args.pairs;
    println!(
        "{}: {n} pairs (sessions {base}-0 .. {base}-{}) through one channel emulator; {} s of {} time",
        sc.name,
        n - 1,
        sc.duration_s,
        args.clock.name()
    );
    let launch = args.launch(sc, base.to_string());
    if let Some(line) = super::ros2_line(&launch, sc, n) {
        println!("{line}");
    }
    let (report, run_error) = run_pairs(loaded, &launch, n, dir, true)?;
    println!(
        "{} of {n} pairs within the real-time tolerance of their offline twins ({} mm{}); emulator CPU {:.0} % of a core, peak {:.1} MB; busiest arm {:.0} %; {:.1} s wall time",
        report.pairs_within_tolerance,
        REAL_TIME_TOLERANCE_M * 1e3,
        if args.clock == ClockMode::Lockstep { ", lockstep: equal" } else { "" },
        report.emulator_cpu_pct,
        report.emulator_peak_rss_mb,
        report.arm_cpu_pct_max,
        report.wall_time_s,
    );
    for p in &report.each {
        let us = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.0}"));
        println!(
            "  {}: {}; max deviation {:.4} mm, {} late samples, lateness p99 {} us, emulator error p50/p99 {}/{} us",
            p.folder.display(),
            if p.within_tolerance { "ok" } else if p.completed { "OUTSIDE the tolerance" } else { "did not complete" },
            p.max_deviation_m * 1e3,
            p.late_samples,
            us(p.lateness_p99_us),
            us(p.emulator_error_p50_us),
            us(p.emulator_error_p99_us),
        );
    }
    println!("  wrote {}", dir.join("pairs.json").display());
    if let Some(e) = run_error {
        return Err(e);
    }
    if report.pairs_within_tolerance < n {
        anyhow::bail!(
            "{} of {n} pairs were not within the tolerance of their offline twins",
            n - report.pairs_within_tolerance
        );
    }
    Ok(())
}

/// Run `n` pairs of `loaded` under `launch` (pair `k`: session `<launch.session>-<k>`,
/// folder `dir/pair-<k>`), judge each, and write `dir/pairs.json`. Returns the report and the
/// run's error, if the programs failed (the report then says which pairs completed).
pub fn run_pairs(
    loaded: &LoadedScenario,
    launch: &Launch,
    n: usize,
    dir: &Path,
    print_each: bool,
) -> Result<(PairsReport, Option<anyhow::Error>)> {
    let sc = &loaded.scenario;
    let base = launch.session.as_str();
    let pairs: Vec<(String, PathBuf)> = (0..n)
        .map(|k| (format!("{base}-{k}"), dir.join(format!("pair-{k}"))))
        .collect();
    for (s, _) in &pairs {
        net::session::Keys::new(s)?;
    }
    std::fs::create_dir_all(dir)?;
    let old = dir.join("pairs.json");
    if old.exists() {
        std::fs::remove_file(&old)?;
    }
    for (_, d) in &pairs {
        output::prepare_dir(d, loaded)?;
    }
    let stop = StopFlag::install()?;
    let started = Instant::now();
    let run_error = super::run_pairs_children(dir, launch, &pairs, &stop).err();
    let wall_time_s = started.elapsed().as_secs_f64();
    let mut each = Vec::new();
    for (session, folder) in &pairs {
        let judged = match &run_error {
            None => summarize(folder, loaded, session, Some(wall_time_s)).and_then(|s| {
                runfolder::files::write_json(&folder.join("summary.json"), &s)?;
                Ok(s)
            }),
            Some(e) => Err(anyhow::anyhow!("{e:#}")),
        };
        each.push(match judged {
            Ok(s) => {
                let c = &s.offline_comparison;
                let late = s.channel.master_to_slave.late + s.channel.slave_to_master.late;
                // The one rule, as `summary.json` and the tests judge by it.
                let within = s.judge().is_ok();
                let worse = |a: Option<f64>, b: Option<f64>| match (a, b) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    (a, b) => a.or(b),
                };
                let (m, sl) = (&s.timing.master, &s.timing.slave);
                let (d1, d2) = (&s.channel.master_to_slave, &s.channel.slave_to_master);
                if print_each {
                    println!("pair {session} ({}):", folder.display());
                    print_run_summary(&s);
                }
                PairFigures {
                    session: session.clone(),
                    folder: folder.clone(),
                    completed: s.head.completed,
                    reason: s.judge().err(),
                    identical: c.identical,
                    within_tolerance: within,
                    max_deviation_m: c.max_deviation_m,
                    late_samples: late,
                    lateness_p99_us: worse(m.lateness_p99_us, sl.lateness_p99_us),
                    lateness_max_us: worse(m.lateness_max_us, sl.lateness_max_us),
                    emulator_error_p50_us: worse(d1.error_p50_us, d2.error_p50_us),
                    emulator_error_p99_us: worse(d1.error_p99_us, d2.error_p99_us),
                }
            }
            Err(e) => {
                let reason = format!("{e:#}");
                let _ = write_incomplete_summary(folder, loaded, session, &reason);
                PairFigures {
                    session: session.clone(),
                    folder: folder.clone(),
                    completed: false,
                    reason: Some(reason),
                    identical: false,
                    within_tolerance: false,
                    max_deviation_m: f64::NAN,
                    late_samples: 0,
                    lateness_p99_us: None,
                    lateness_max_us: None,
                    emulator_error_p50_us: None,
                    emulator_error_p99_us: None,
                }
            }
        });
    }
    // The emulator's own figures (any pair's channel.json: one process).
    let emu: Option<runfolder::emulator::ChannelReport> = pairs
        .iter()
        .find_map(|(_, d)| runfolder::files::read_json(&d.join("channel.json")).ok());
    let arm_cpu = pairs
        .iter()
        .flat_map(|(_, d)| ["master.json", "slave.json"].map(|f| d.join(f)))
        .filter_map(|p| runfolder::files::read_json::<runfolder::arm::ArmReport>(&p).ok())
        .map(|r| r.cpu_time_s)
        .fold(0.0f64, f64::max);
    let wall = wall_time_s.max(1e-9);
    let report = PairsReport {
        scenario: sc.name.clone(),
        clock: launch.clock,
        pairs: n,
        pairs_within_tolerance: each.iter().filter(|p| p.within_tolerance).count(),
        tolerance_m: REAL_TIME_TOLERANCE_M,
        wall_time_s,
        emulator_cpu_pct: emu.as_ref().map_or(0.0, |e| e.cpu_time_s / wall * 100.0),
        emulator_peak_rss_mb: emu.as_ref().map_or(0.0, |e| e.peak_rss_mb),
        arm_cpu_pct_max: arm_cpu / wall * 100.0,
        each,
    };
    runfolder::files::write_json(&dir.join("pairs.json"), &report)?;
    Ok((report, run_error))
}
