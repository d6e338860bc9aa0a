//! `teleop bench sim`: the offline simulator in process (each delay model, each coupling law,
//! with and without `run.mcap` in each encoding), the whole `teleop sim` as a user runs it
//! (side by side with another build of it, `--baseline BIN`), and the sweep against as many
//! `teleop sim` invocations.

use super::*;
use std::path::Path;

pub(super) fn bench_sim(runs: usize, baseline: Option<&Path>) -> Result<String> {
    if let Some(bin) = baseline {
        super::baseline_name(bin)?;
    }
    let sc = Scenario::paper();
    let mut md = String::from("## 1. Offline simulator\n\n");
    let _ = writeln!(md, "Goals: one 20 s paper run (20 000 RK4 steps of both arms) in under 5 ms; the whole `teleop sim` with its default outputs in at most 12 ms; a 10 x 10 (Km, Bm) sweep at least 50 times faster than 100 runs of `teleop sim`.\n");
    let _ = writeln!(md, "| what | wall time per run | simulated s per wall s |");
    let _ = writeln!(md, "|---|---|---|");
    in_process(&mut md, &sc, runs)?;
    recording(&mut md, &sc, runs.min(20))?;
    let _ = writeln!(md);
    whole_process(&mut md, runs.min(20), baseline)?;
    sweep_against_invocations(&mut md, &sc)?;
    let _ = writeln!(md, "Commands: `cargo bench -p common --bench sim` (criterion, the same runs), `teleop bench sim [--baseline OTHER_TELEOP]`, `teleop sweep --km 10:370:10 --bm 5:77:10`.\n");
    Ok(md)
}

/// The simulation alone: both delay models, then the sampled model under each coupling law.
fn in_process(md: &mut String, sc: &Scenario, runs: usize) -> Result<()> {
    let mut cases: Vec<(String, Scenario, DelayModel)> = vec![
        (
            "paper run, continuous delays".into(),
            sc.clone(),
            DelayModel::Continuous,
        ),
        (
            "paper run, sampled delays".into(),
            sc.clone(),
            DelayModel::Sampled,
        ),
    ];
    for law in ["nuno-pd", "wave", "tdpa"] {
        let s = Scenario::from_toml_str(PAPER_TOML, &[format!("coupling.law={law:?}")])?;
        cases.push((
            format!("paper run, sampled delays, `coupling.law = \"{law}\"`"),
            s,
            DelayModel::Sampled,
        ));
    }
    for (what, case, model) in &cases {
        simulate(case, *model)?; // warm up
        let t = time_ms(runs, || {
            std::hint::black_box(simulate(case, *model).expect("finite"));
        });
        let _ = writeln!(
            md,
            "| {what} ({runs} runs) | {} | {:.0} |",
            ms(&t),
            case.duration_s / (t.p50 * 1e-3)
        );
    }
    Ok(())
}

/// What `run.mcap` costs: the same runs through the recording sink, to a file, in each
/// encoding.
fn recording(md: &mut String, sc: &Scenario, runs: usize) -> Result<()> {
    use telemetry::MessageEncoding;
    let path = std::env::temp_dir().join(format!("teleop-bench-{}.mcap", std::process::id()));
    for model in [DelayModel::Continuous, DelayModel::Sampled] {
        for (name, encoding) in [
            ("protobuf", MessageEncoding::Protobuf),
            ("JSON", MessageEncoding::Json),
        ] {
            let info = telemetry::RunInfo {
                kind: "sim".into(),
                clock: "offline".into(),
                scenario_toml: String::new(),
                scenario_sha256: String::new(),
                extra: Default::default(),
                encoding,
            };
            let record = || -> Result<()> {
                let (rec_sc, info, path) = (sc.clone(), info.clone(), path.clone());
                let mut sink = telemetry::RecordingSink::start(move || {
                    telemetry::Recorder::new(&rec_sc, &info, Some(&path), None)
                });
                common::sim::simulate_into(sc, model, &mut sink)?;
                sink.finish()?;
                Ok(())
            };
            record()?;
            let t = time_ms(runs, || record().expect("recording"));
            let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            let _ = writeln!(
                md,
                "| paper run, {} delays, with `run.mcap` in {name} ({runs} runs; {:.2} MB) | {} | {:.0} |",
                model.name(),
                bytes as f64 / 1e6,
                ms(&t),
                sc.duration_s / (t.p50 * 1e-3)
            );
        }
    }
    let _ = std::fs::remove_file(&path);
    Ok(())
}

/// The whole `teleop sim` of the paper scenario as a user runs it, with its default outputs
/// and with `--no-plots`, this build and (`--baseline`) another, the cases interleaved run by
/// run so that the VM's slow moments fall on all of them alike.
fn whole_process(md: &mut String, runs: usize, baseline: Option<&Path>) -> Result<()> {
    let exe = std::env::current_exe()?;
    let mut programs = vec![("this build", exe)];
    if let Some(b) = baseline {
        programs.push(("baseline", b.to_path_buf()));
    }
    let tmp = std::env::temp_dir().join(format!("teleop-bench-whole-{}", std::process::id()));
    let cases: Vec<(&str, &Path, bool)> = programs
        .iter()
        .flat_map(|(who, bin)| [(*who, bin.as_path(), false), (*who, bin.as_path(), true)])
        .collect();
    let once = |(who, bin, plots): (&str, &Path, bool)| -> Result<(f64, u64)> {
        let out = tmp.join(format!("{}-{plots}", who.replace(' ', "-")));
        let mut cmd = Command::new(bin);
        cmd.args(["sim", "--out"]).arg(&out);
        if !plots {
            cmd.arg("--no-plots");
        }
        let t = Instant::now();
        let status = cmd.stdout(Stdio::null()).stderr(Stdio::null()).status()?;
        let wall_ms = t.elapsed().as_secs_f64() * 1e3;
        anyhow::ensure!(
            status.success(),
            "{} sim failed in the benchmark",
            bin.display()
        );
        let mcap = std::fs::metadata(out.join("run.mcap"))
            .map(|m| m.len())
            .unwrap_or(0);
        Ok((wall_ms, mcap))
    };
    for &c in &cases {
        once(c)?; // warm up (page cache, the binary's pages)
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut sizes = vec![0u64; cases.len()];
    for _ in 0..runs {
        for (i, &c) in cases.iter().enumerate() {
            let (t, bytes) = once(c)?;
            times[i].push(t);
            sizes[i] = bytes;
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let _ = writeln!(md, "The whole process, `teleop sim` of the paper scenario ({runs} runs of each, interleaved; the baseline, when given, is another build of `teleop` timed in the same run):
");
    let _ = writeln!(md, "| program | outputs | wall time | `run.mcap` |");
    let _ = writeln!(md, "|---|---|---|---|");
    for (i, (who, bin, plots)) in cases.iter().enumerate() {
        let what = if *plots {
            "default (CSV, JSON, `run.mcap`, figures)"
        } else {
            "`--no-plots` (CSV, JSON, `run.mcap`)"
        };
        let name = if *who == "baseline" {
            super::baseline_name(bin)?
        } else {
            who.to_string()
        };
        let _ = writeln!(
            md,
            "| {name} | {what} | {} | {:.2} MB |",
            ms(&spread(&mut times[i])),
            sizes[i] as f64 / 1e6
        );
    }
    let _ = writeln!(md);
    Ok(())
}

/// The sweep, in process on all cores, against 100 invocations of `teleop sim` as a user would
/// script them (default: with figures), and without figures.
fn sweep_against_invocations(md: &mut String, sc: &Scenario) -> Result<()> {
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let kms: Vec<f64> = (0..10).map(|i| 10.0 + 40.0 * i as f64).collect();
    let bms: Vec<f64> = (0..10).map(|i| 5.0 + 8.0 * i as f64).collect();
    let sweep_t = time_ms(3, || {
        std::hint::black_box(sweep::run_grid(sc, &kms, &bms, threads));
    });
    let exe = std::env::current_exe()?;
    let tmp = std::env::temp_dir().join(format!("teleop-bench-{}", std::process::id()));
    let invoke = |plots: bool| -> Result<f64> {
        let t = Instant::now();
        for (i, (k, b)) in bms
            .iter()
            .flat_map(|b| kms.iter().map(move |k| (*k, *b)))
            .enumerate()
        {
            let mut cmd = Command::new(&exe);
            cmd.args([
                "sim",
                "--set",
                &format!("master.controller.k={k:?}"),
                "--set",
                &format!("master.controller.b={b:?}"),
            ])
            .arg("--out")
            .arg(tmp.join(format!("p{i}")))
            .stdout(Stdio::null())
            .stderr(Stdio::null());
            if !plots {
                cmd.arg("--no-plots");
            }
            let status = cmd.status()?;
            anyhow::ensure!(status.success(), "teleop sim failed in the benchmark");
        }
        Ok(t.elapsed().as_secs_f64() * 1e3)
    };
    let with_plots = invoke(true)?;
    let without = invoke(false)?;
    let _ = std::fs::remove_dir_all(&tmp);
    let _ = writeln!(md, "| sweep | wall time | against it |");
    let _ = writeln!(md, "|---|---|---|");
    let _ = writeln!(
        md,
        "| 10 x 10 sweep in process on {threads} threads (3 repetitions) | {} for 100 runs | |",
        ms(&sweep_t)
    );
    let _ = writeln!(md, "| 100 x `teleop sim` (with figures, its default) | {with_plots:.0} ms | the sweep is {:.0} times faster |", with_plots / sweep_t.p50);
    let _ = writeln!(
        md,
        "| 100 x `teleop sim --no-plots` | {without:.0} ms | the sweep is {:.0} times faster |\n",
        without / sweep_t.p50
    );
    Ok(())
}
