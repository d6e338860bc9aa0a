//! `teleop bench lockstep`: how fast virtual time runs across the three processes, against the
//! channel's lookahead.

use super::*;

pub(super) fn bench_lockstep(runs: usize, baseline: Option<&Path>) -> Result<String> {
    let mut md = String::from("## 3. Lockstep: virtual time across the three processes\n\n");
    let _ = writeln!(md, "Goal: a lockstep paper run (20 s simulated) in at most 1 s of wall time, 20 x real time. Each case is a full `teleop run --clock lockstep` ({runs} runs); the loop time is the arms' own first-to-last tick (the slower of the two), the total is the whole command (three processes started, Zenoh sessions opened, the run, the logs merged and compared with the offline run). The lookahead is the channel's lower delay bound: how far an arm may run ahead of what it has received. With a baseline (another build, `--baseline`), the two alternate run by run.\n");
    let _ = writeln!(md, "| delays | program | lookahead (ticks m->s / s->m) | loop wall time (s) | x real time | whole `teleop run` (s) | identical to offline |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let cases: [(&str, Vec<String>); 3] = [
        (
            "the paper's, Tm = 0.3 + 0.2 sin t, Ts = 1.1 + 0.2 sin t",
            vec![],
        ),
        (
            "10 ms constant both ways",
            vec![
                "delay.master_to_slave={kind=\"constant\", delay_s=0.01}".into(),
                "delay.slave_to_master={kind=\"constant\", delay_s=0.01}".into(),
            ],
        ),
        (
            "zero (a barrier per tick)",
            vec![
                "delay.master_to_slave={kind=\"constant\", delay_s=0.0}".into(),
                "delay.slave_to_master={kind=\"constant\", delay_s=0.0}".into(),
            ],
        ),
    ];
    let mut programs = vec![("this build".to_string(), std::env::current_exe()?)];
    if let Some(b) = baseline {
        programs.push((super::baseline_name(b)?, b.to_path_buf()));
    }
    for (name, sets) in cases {
        let sc = Scenario::from_toml_str(PAPER_TOML, &sets)?;
        let look = |from| {
            channel_emulator::relay::lookahead_ticks(
                &common::channel::ChannelModel::new(&sc, from),
                sc.dt_s,
            )
        };
        let (lm, ls) = (look(common::Side::Master), look(common::Side::Slave));
        let mut figures = vec![(Vec::new(), Vec::new(), true); programs.len()];
        // The programs alternate run by run, so that the machine's slow spells fall on both.
        for _ in 0..runs {
            for ((_, program), (loop_s, total_s, identical)) in programs.iter().zip(&mut figures) {
                let (l, t, same) = lockstep_run(program, &sets, name)?;
                loop_s.push(l);
                total_s.push(t);
                *identical &= same;
            }
        }
        for ((who, _), (mut loop_s, mut total_s, identical)) in programs.iter().zip(figures) {
            let l = med_range(&mut loop_s);
            let t = med_range(&mut total_s);
            let _ = writeln!(
                md,
                "| {name} | {who} | {lm} / {ls} | {:.3} [{:.3}, {:.3}] | {:.0} | {:.2} [{:.2}, {:.2}] | {} |",
                l.0, l.1, l.2,
                sc.duration_s / l.0,
                t.0, t.1, t.2,
                if identical { "yes, every run" } else { "NO" }
            );
        }
    }
    let _ = writeln!(
        md,
        "\nCommand: `teleop bench lockstep [--baseline OTHER_TELEOP]`.\n"
    );
    Ok(md)
}

/// One `PROGRAM run --clock lockstep --no-plots` of the paper scenario with `sets`, as a user
/// types it: the arms' loop time (the slower arm's), the whole command's, and whether it
/// equalled its offline twin (rows and sample fates), from its `summary.json`.
fn lockstep_run(program: &Path, sets: &[String], name: &str) -> Result<(f64, f64, bool)> {
    let dir = std::env::temp_dir().join(format!("teleop-bench-lockstep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cmd = Command::new(program);
    cmd.args(["run", "--clock", "lockstep", "--no-plots", "--out"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    for s in sets {
        cmd.args(["--set", s]);
    }
    let started = Instant::now();
    let status = cmd
        .status()
        .with_context(|| format!("starting {}", program.display()))?;
    let total_s = started.elapsed().as_secs_f64();
    if !status.success() {
        anyhow::bail!(
            "{} run --clock lockstep ({name}): {status}",
            program.display()
        );
    }
    let s: serde_json::Value = runfolder::files::read_json(&dir.join("summary.json"))?;
    let loop_s = |side: &str| {
        s["timing"][side]["loop_wall_s"]
            .as_f64()
            .unwrap_or(f64::NAN)
    };
    let cmp = &s["offline_comparison"];
    let same = cmp["identical"] == true && cmp["channel_identical"] == true;
    if same {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        eprintln!(
            "lockstep bench, {name}: {} differs from its offline twin; kept {}",
            program.display(),
            dir.display()
        );
    }
    Ok((loop_s("master").max(loop_s("slave")), total_s, same))
}
