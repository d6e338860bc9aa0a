//! `teleop sim` from the outside: its files, its determinism, the six paper cases, and the
//! refusal of every bad scenario in `fixtures/bad` with exit code 2 and the key named.

use tests::{assert_success, csv_numbers, json, num, scratch, teleop, workspace};

const CONTRACT: [&str; 17] = [
    "t_s", "xm1", "xm2", "xs1", "xs2", "vm1", "vm2", "vs1", "vs2", "ahat_m1", "ahat_m2", "ahat_s1",
    "ahat_s2", "tm_s", "ts_s", "fh1", "fh2",
];

#[test]
fn sim_writes_the_documented_files_and_is_byte_identical_across_runs() {
    let dir = scratch("sim-files");
    let (a, b) = (dir.join("a"), dir.join("b"));
    for d in [&a, &b] {
        assert_success(&teleop(&["sim", "--out", d.to_str().unwrap()]));
    }
    let (header, rows) = csv_numbers(&a.join("trajectory.csv"));
    assert_eq!(&header[..17], &CONTRACT);
    assert_eq!(
        rows.len(),
        2001,
        "a row every 10 ms over 20 s, t = 0 and t = 20 included"
    );
    assert_eq!(rows[0][0], 0.0);
    assert!((rows[2000][0] - 20.0).abs() < 1e-9);
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    assert_eq!(
        std::fs::read(a.join("trajectory.csv")).unwrap(),
        std::fs::read(b.join("trajectory.csv")).unwrap(),
        "two runs of the same scenario must give identical bytes"
    );
    let s = json(&a.join("summary.json"));
    for key in [
        "tracking.rms_m",
        "tracking.max_m",
        "tracking.rms_last5s_m",
        "tracking.max_last5s_m",
        "delayed_tracking.rms_m",
        "stability_condition.lhs",
        "stability_condition.rhs",
        "wall_time_s",
    ] {
        assert!(num(&s, key).is_finite(), "{key}");
    }
    assert_eq!(s["stability_condition"]["holds"], true);
    assert_eq!(s["estimates"]["slave_a_true"][1].as_f64(), Some(30.0));
    assert_eq!(
        s["provenance"]["scenario_sha256"].as_str().map(str::len),
        Some(64)
    );
    // The resolved scenario in the folder reproduces the run.
    let again = dir.join("again");
    assert_success(&teleop(&[
        "sim",
        "--scenario",
        a.join("scenario.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]));
    assert_eq!(
        std::fs::read(a.join("trajectory.csv")).unwrap(),
        std::fs::read(again.join("trajectory.csv")).unwrap()
    );
}

/// One row of the paper's Section 4 and what we measured for it (`teleop sim`, continuous
/// model). Regression values in addition to the property tests, with 1 % tolerance.
struct Case {
    g: &'static str,
    mode: &'static str,
    rms_last5s_m: f64,
}

#[test]
fn the_six_paper_cases_and_the_filtered_law() {
    let cases = [
        Case {
            g: "5.0",
            mode: "known",
            rms_last5s_m: 0.0019,
        },
        Case {
            g: "5.0",
            mode: "none",
            rms_last5s_m: 0.0703,
        },
        Case {
            g: "5.0",
            mode: "adaptive",
            rms_last5s_m: 0.0709,
        },
        Case {
            g: "1.0",
            mode: "known",
            rms_last5s_m: 0.0019,
        },
        Case {
            g: "1.0",
            mode: "none",
            rms_last5s_m: 0.1067,
        },
        Case {
            g: "1.0",
            mode: "adaptive",
            rms_last5s_m: 0.1059,
        },
    ];
    let dir = scratch("six-cases");
    let mut measured = std::collections::BTreeMap::new();
    for c in &cases {
        let out = dir.join(format!("{}-{}", c.g, c.mode));
        assert_success(&teleop(&[
            "sim",
            "--set",
            &format!("slave.arm.g_m_s2={}", c.g),
            "--set",
            &format!("slave.controller.gravity=\"{}\"", c.mode),
            "--out",
            out.to_str().unwrap(),
        ]));
        let s = json(&out.join("summary.json"));
        let v = num(&s, "tracking.rms_last5s_m");
        assert!(
            (v - c.rms_last5s_m).abs() <= 0.01 * c.rms_last5s_m + 5e-5,
            "g = {} {}: last-5 s RMS {v} m, expected {} m",
            c.g,
            c.mode,
            c.rms_last5s_m
        );
        measured.insert((c.g, c.mode), v);
    }
    // What the paper claims and what we find: known gravity tracks; the paper's law does not
    // improve on no compensation by more than 2 % (its estimate can move by at most 0.2).
    for g in ["5.0", "1.0"] {
        let (known, none, adaptive) = (
            measured[&(g, "known")],
            measured[&(g, "none")],
            measured[&(g, "adaptive")],
        );
        assert!(known < 0.1 * none, "g = {g}: known {known} vs none {none}");
        assert!(
            (adaptive - none).abs() < 0.02 * none,
            "g = {g}: adaptive {adaptive} vs none {none}"
        );
    }
    // Our filtered law on the same cases gets within a few mm, and learns a.
    for (scenario, a_true) in [
        ("scenarios/mars.toml", [7.42, 22.26]),
        ("scenarios/moon.toml", [3.24, 9.72]),
    ] {
        let out = dir.join(scenario.replace('/', "-"));
        assert_success(&teleop(&[
            "sim",
            "--scenario",
            scenario,
            "--out",
            out.to_str().unwrap(),
        ]));
        let s = json(&out.join("summary.json"));
        assert!(num(&s, "tracking.rms_last5s_m") < 0.005, "{scenario}");
        for (i, a) in a_true.iter().enumerate() {
            let est = s["estimates"]["slave_a_hat_final"][i].as_f64().unwrap();
            assert!(
                (est - a).abs() < 0.02 * a,
                "{scenario}: a_hat[{i}] = {est}, true {a}"
            );
        }
    }
}

#[test]
fn every_bad_scenario_is_refused_with_its_key_and_exit_code_2() {
    let fixtures = workspace().join("tests").join("fixtures").join("bad");
    let dir = scratch("bad");
    let mut n = 0;
    for entry in std::fs::read_dir(&fixtures).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let key = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect-key: "))
            .unwrap_or_else(|| panic!("{} lacks an expect-key line", path.display()))
            .trim()
            .to_string();
        let out_dir = dir.join(path.file_stem().unwrap());
        let out = teleop(&[
            "sim",
            "--scenario",
            path.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", path.display());
        assert!(
            stderr.contains(&key),
            "{}: error should name {key}: {stderr}",
            path.display()
        );
        assert!(!stderr.contains("panicked"), "{}: {stderr}", path.display());
        assert!(
            !out_dir.exists(),
            "{}: no run folder may be written for bad input",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 15, "only {n} fixtures");
}

#[test]
fn bad_arguments_are_refused_with_exit_code_2() {
    for args in [
        vec!["sim", "--set", "slave.arm.l1_m=-0.5"],
        vec!["sim", "--set", "no-equals-sign"],
        vec!["sim", "--delay-model", "quantum"],
        vec!["sim", "--scenario", "does/not/exist.toml"],
        vec!["sim", "--log-every", "0"],
        vec!["run", "--set", "run.dt_s=0"],
        vec!["run", "--session", "bad/session"],
        vec!["run", "--pairs", "0"],
        vec!["run", "--pairs", "65"],
        vec!["run", "--pairs", "2", "--live"],
        vec!["channel-emulator", "--sessions", "a,a"],
        vec!["channel-emulator", "--sessions", "a=,b"],
        vec!["channel-emulator", "--sessions", "a,b/c"],
        vec![
            "channel-emulator",
            "--sessions",
            "a,b",
            "--live",
            "127.0.0.1:0",
        ],
        vec!["bench", "channel", "--seconds", "0"],
        vec![
            "bench",
            "channel",
            "--json",
            "/nonexistent-folder/figures.json",
        ],
        vec!["bench", "channel", "--streams", "0"],
        vec!["bench", "memory", "--offline-s", "-1"],
    ] {
        let out = teleop(&args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = teleop(&["sim", "--set", "slave.arm.l1_m=-0.5"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("slave.arm.l1_m: must be > 0, got -0.5"));
}

#[test]
fn sweep_writes_its_grid_and_figure_and_refuses_bad_grids() {
    let dir = scratch("sweep");
    let out = teleop(&[
        "sweep",
        "--km",
        "10:2000:3",
        "--bm",
        "0.5:60:2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    // (sweep.csv has text columns: `true`/`false`.)
    let text = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(tests::csv_row_count(&dir.join("sweep.csv")), 6);
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    // The paper's gains sit inside the grid's corner: (11) holds at Km = 10, Bm = 60 and not at
    // Km = 2000, and the undamped master (Bm = 0.5) whirls.
    assert!(
        text.lines().any(|l| l.starts_with("10.0,60.0,true,true")),
        "{text}"
    );
    assert!(
        text.lines()
            .any(|l| l.starts_with("2000.0,60.0,false,true")),
        "{text}"
    );
    // With Bm = 60 every Km of the grid comes to rest. The nearly undamped master (Bm = 0.5)
    // whirls at Km = 10 and 2000 (a sustained motion), while at Km = 1005 its whirl decays at
    // 0.06 1/s: settling, and a 200 s run of that point is indeed at rest (7 mm/s at the end;
    // the old 5 s test called it unstable).
    let lines: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let (km, bm, stable, motion) = (col("km"), col("bm"), col("stable"), col("motion"));
    for l in &lines {
        let expect = match (l[km], l[bm]) {
            ("1005.0", "0.5") => ("true", "settling"),
            (_, "0.5") => ("false", "sustained"),
            _ => ("true", l[motion]),
        };
        assert_eq!((l[stable], l[motion]), expect, "{l:?}");
        assert!(
            ["at-rest", "settling", "sustained"].contains(&l[motion]),
            "{l:?}"
        );
    }
    assert!(dir.join("stability.png").exists() && dir.join("stability.svg").exists());
    for bad in ["10:5:3", "a:b:c", "10:20", "10:20:0"] {
        let out = teleop(&["sweep", "--km", bad, "--out", dir.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "--km {bad}");
    }
}

#[test]
fn a_torque_limit_is_applied_and_its_saturation_counted() {
    let dir = scratch("torque-limit");
    let out = teleop(&[
        "sim",
        "--no-plots",
        "--set",
        "slave.controller.tau_max_nm=15.0",
        "--set",
        "master.controller.tau_max_nm=25.0",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    let s = json(&dir.join("summary.json"));
    assert!(
        num(&s, "faults.slave_saturated_ticks") > 0.0,
        "the paper's start asks for more than 15 N m"
    );
    let (header, rows) = csv_numbers(&dir.join("trajectory.csv"));
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    for r in &rows {
        assert!(r.iter().all(|v| v.is_finite()));
        for (c, lim) in [
            ("tau_s1", 15.0),
            ("tau_s2", 15.0),
            ("tau_m1", 25.0),
            ("tau_m2", 25.0),
        ] {
            assert!(
                r[col(c)].abs() <= lim + 1e-9,
                "{c} = {} beyond {lim}",
                r[col(c)]
            );
        }
    }
    let out = teleop(&["sim", "--set", "slave.controller.tau_max_nm=-1.0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("slave.controller.tau_max_nm"));
}

/// The contact scenario: the slave presses into the ceiling, the contact is measured and
/// passive, the force columns are there and the offline models agree on when contact begins.
#[test]
fn the_contact_scenario_touches_measures_and_stays_passive() {
    for model in ["continuous", "sampled"] {
        let dir = scratch(&format!("contact-{model}"));
        assert_success(&teleop(&[
            "sim",
            "--scenario",
            "scenarios/contact.toml",
            "--delay-model",
            model,
            "--out",
            dir.to_str().unwrap(),
        ]));
        let s = json(&dir.join("summary.json"));
        let first = num(&s, "contact.first_contact_s");
        // The hand's target crosses the ceiling, the slave follows Tm later: first contact at
        // 2.73 s (continuous) in the runs so far.
        assert!(
            (2.0..4.0).contains(&first),
            "{model}: first contact {first} s"
        );
        assert!(
            num(&s, "contact.time_in_contact_s") > 3.0,
            "{model}: {}",
            s["contact"]
        );
        let peak = num(&s, "contact.peak_force_n");
        assert!((5.0..50.0).contains(&peak), "{model}: peak force {peak} N");
        assert!(
            num(&s, "contact.wall_work_j") < 0.0,
            "{model}: the wall gave energy: {}",
            s["contact"]
        );
        // The ceiling is stiff: a millimetre or so, never more than 5 mm.
        assert!(num(&s, "contact.max_penetration_m") < 0.005);
        let (h, rows) = csv_numbers(&dir.join("trajectory.csv"));
        let col = |n: &str| {
            h.iter()
                .position(|c| c == n)
                .unwrap_or_else(|| panic!("no {n}"))
        };
        let (fe2, xs2) = (col("fe2"), col("xs2"));
        for r in &rows {
            // The wall pushes down (its normal) exactly when the slave is above x2 = 0.5 m.
            assert!(r[fe2] <= 0.0, "a pull: {r:?}");
            if r[xs2] < 0.5 {
                assert_eq!(r[fe2], 0.0, "a force off the wall: {r:?}");
            }
        }
        for f in ["contact_path.png", "contact_forces.png"] {
            assert!(dir.join("plots").join(f).exists(), "{model}: no {f}");
        }
    }
}

#[test]
fn teleop_contact_writes_its_report() {
    let dir = scratch("contact-report");
    let out = teleop(&["contact", "--out", dir.to_str().unwrap()]);
    assert_success(&out);
    let text = std::fs::read_to_string(dir.join("REPORT.md")).unwrap();
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("| ceiling") || l.starts_with("| floor"))
        .collect();
    assert_eq!(rows.len(), 5, "{text}");
    assert!(text.contains("The discrete contact is passive"), "{text}");
    for id in ["ceiling-known", "moon-floor-adaptive-filtered"] {
        assert!(
            dir.join(id).join("plots/contact_forces.png").exists(),
            "{id}"
        );
    }
}

/// `teleop channel record`: the delays a run applied, written as per-packet traces, replay the
/// run: every row the same but the delay-profile columns (which now show the trace).
#[test]
fn a_recorded_channel_replays_the_run() {
    let dir = scratch("channel-record");
    let run = dir.join("run");
    assert_success(&teleop(&[
        "sim",
        "--no-plots",
        "--delay-model",
        "sampled",
        "--scenario",
        "tests/fixtures/channels/netem-both-ways.toml",
        "--out",
        run.to_str().unwrap(),
    ]));
    assert_success(&teleop(&["channel", "record", run.to_str().unwrap()]));
    let replay = dir.join("replay");
    assert_success(&teleop(&[
        "sim",
        "--no-plots",
        "--delay-model",
        "sampled",
        "--scenario",
        run.join("replay.toml").to_str().unwrap(),
        "--out",
        replay.to_str().unwrap(),
    ]));
    let (h, a) = csv_numbers(&run.join("trajectory.csv"));
    let (_, b) = csv_numbers(&replay.join("trajectory.csv"));
    let skip = [
        h.iter().position(|c| c == "tm_s").unwrap(),
        h.iter().position(|c| c == "ts_s").unwrap(),
    ];
    let differing = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| {
            x.iter()
                .zip(y.iter())
                .enumerate()
                .any(|(i, (p, q))| !skip.contains(&i) && p.to_bits() != q.to_bits())
        })
        .count();
    assert_eq!(a.len(), b.len());
    assert_eq!(differing, 0, "the replay differs in {differing} rows");
    // A folder without channel.csv is bad input.
    let out = teleop(&["channel", "record", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
}

/// Every scenario file of the repository loads and runs (briefly): the presets included.
#[test]
fn every_scenario_file_loads_and_runs() {
    let mut files = Vec::new();
    for sub in ["scenarios", "scenarios/links", "tests/fixtures/channels"] {
        for e in std::fs::read_dir(workspace().join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 13, "{files:?}");
    let dir = scratch("every-scenario");
    // A person's session (`kind = "live"`) needs `teleop run`; offline it runs as a recorded
    // session of the same hand.
    let recorded = "operator={kind=\"recorded\", start_m=[0.55, 0.45], stiffness_n_m=200.0, damping_n_s_m=40.0, targets=[[500.0, 0.6, 0.5]]}";
    for f in files {
        let live = std::fs::read_to_string(&f)
            .unwrap()
            .contains("kind = \"live\"");
        let mut args = vec![
            "sim",
            "--no-plots",
            "--delay-model",
            "sampled",
            "--set",
            "run.duration_s=2.0",
            "--scenario",
            f.to_str().unwrap(),
        ];
        if live {
            args.extend(["--set", recorded]);
        }
        let out_dir = dir.join(f.file_stem().unwrap());
        args.extend(["--out", out_dir.to_str().unwrap()]);
        let out = teleop(&args);
        assert_success(&out);
    }
}

/// The link presets are built into the program: `teleop channel presets` runs them from any
/// folder (it failed outside the repository root, reading `scenarios/links`), `--dir` runs a
/// folder of one's own instead, and a folder that is not there is bad input.
#[test]
fn the_presets_run_from_any_folder_and_dir_overrides_them() {
    let elsewhere = scratch("presets-elsewhere");
    let run_in = |args: &[&str]| {
        std::process::Command::new(tests::teleop_bin())
            .current_dir(&elsewhere)
            .args(args)
            .output()
            .unwrap()
    };
    let out = run_in(&["channel", "presets", "--no-sweep", "--out", "links"]);
    assert_success(&out);
    let report = std::fs::read_to_string(elsewhere.join("links/REPORT.md")).unwrap();
    for name in [
        "earth-moon-l2",
        "ets-vii",
        "iss-tdrss",
        "leo-pass",
        "lunar-rover",
        "moon-direct",
    ] {
        assert!(
            report.contains(&format!("| `{name}` |")),
            "{name} missing:\n{report}"
        );
    }
    let mine = elsewhere.join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::copy(
        workspace().join("scenarios/links/leo-pass.toml"),
        mine.join("my-link.toml"),
    )
    .unwrap();
    let out = run_in(&[
        "channel",
        "presets",
        "--no-sweep",
        "--dir",
        "mine",
        "--out",
        "mine-out",
    ]);
    assert_success(&out);
    let report = std::fs::read_to_string(elsewhere.join("mine-out/REPORT.md")).unwrap();
    assert!(
        report.contains("| `my-link` |") && !report.contains("`ets-vii`"),
        "{report}"
    );
    let out = run_in(&["channel", "presets", "--dir", "no-such-folder"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--dir no-such-folder"));
}
