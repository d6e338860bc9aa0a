//! `teleop chaos`: a seeded fault campaign. Each run draws its faults from the seed
//! (`plan`), runs the three programs through `teleop run` with the faults applied by real
//! signals and a rogue Zenoh peer at the ticks drawn (`inject`, `procs`), and checks the
//! invariants on what it left (`check`); `table` writes `campaign.csv` as runs finish and
//! `REPORT.md` at the end. A failed run is one command to replay (`--replay SEED:RUN`).

mod check;
mod cut;
mod disk;
mod gauge;
mod inject;
mod plan;
mod procs;
mod table;

use anyhow::{Context, Result};
use net::node::StopFlag;
use plan::Kind;
use runfolder::exit::BadInput;
use runfolder::scenario::ScenarioArgs;
use runfolder::ClockMode;
use std::ffi::OsString;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Arguments of `teleop chaos`.
#[derive(Debug, clap::Args)]
pub struct ChaosArgs {
    /// How many runs.
    #[arg(long, default_value_t = 20)]
    pub runs: u64,
    /// The campaign's seed: with the run's number it draws the run's faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// `lockstep`: virtual time, every run's outcome fixed by the seed. `real`: the runs in
    /// real time, the same draws, the outcomes measured.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// The kinds of fault drawn (comma list). Default: all but `disk-full`, `partition` and
    /// `loss`, which mount a tmpfs or put packet-filter rules, and so need root.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Kind::ALL.to_vec())]
    pub faults: Vec<Kind>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Each run's duration, s (the scenario's `run.duration_s`).
    #[arg(long, default_value_t = 6.0)]
    pub duration_s: f64,
    /// Output folder: `campaign.csv`, `timing.csv`, `REPORT.md`, `runs/<k>/`. Default:
    /// `runs/chaos`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Runs at once.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Run only run RUN of seed SEED (what a failed run's line prints).
    #[arg(long, value_name = "SEED:RUN")]
    pub replay: Option<String>,
}

fn bad(msg: String) -> anyhow::Error {
    BadInput(msg).into()
}

impl ChaosArgs {
    /// `teleop run`'s scenario flags for every run.
    fn scenario_args(&self) -> Vec<OsString> {
        let mut v: Vec<OsString> = Vec::new();
        if let Some(f) = &self.scenario.scenario {
            v.extend(["--scenario".into(), f.clone().into_os_string()]);
        }
        for s in &self.scenario.set {
            v.extend(["--set".into(), s.into()]);
        }
        v.extend([
            "--set".into(),
            format!("run.duration_s={:?}", self.duration_s).into(),
        ]);
        v
    }

    /// The seed and the runs to do.
    fn runs(&self) -> Result<(u64, Vec<u64>)> {
        let Some(r) = &self.replay else {
            if self.runs == 0 || self.runs > 100_000 {
                return Err(bad(format!("--runs {}: expected 1 to 100000", self.runs)));
            }
            return Ok((self.seed, (0..self.runs).collect()));
        };
        let parsed = r
            .split_once(':')
            .and_then(|(s, k)| Some((s.parse().ok()?, k.parse().ok()?)));
        match parsed {
            Some((seed, run)) => Ok((seed, vec![run])),
            None => Err(bad(format!("--replay {r:?}: expected SEED:RUN, e.g. 7:42"))),
        }
    }

    /// The command that replays run `run` alone.
    fn replay_command(&self, seed: u64, run: u64) -> String {
        let mut words = vec![
            "teleop chaos".to_string(),
            format!("--replay {seed}:{run}"),
            format!("--clock {}", self.clock.name()),
            format!(
                "--faults {}",
                self.faults
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(",")
            ),
            format!("--duration-s {}", self.duration_s),
        ];
        if let Some(f) = &self.scenario.scenario {
            words.push(format!("--scenario {}", f.display()));
        }
        for s in &self.scenario.set {
            words.push(format!("--set '{s}'"));
        }
        words.join(" ")
    }
}

/// One finished run.
pub struct Done {
    pub run: u64,
    pub faults: Vec<plan::Fault>,
    pub ran: inject::Ran,
    pub findings: check::Findings,
}

/// The flags that need no scenario to judge.
fn check_flags(args: &ChaosArgs) -> Result<()> {
    if !(args.duration_s > 0.0 && args.duration_s <= 600.0) {
        return Err(bad(format!(
            "--duration-s {}: expected more than 0 and at most 600 s",
            args.duration_s
        )));
    }
    for k in &args.faults {
        let (needs, may) = match k {
            Kind::DiskFull => (
                "mounts a tmpfs for each run folder, which needs root and the right to mount",
                disk::may_mount(),
            ),
            Kind::Partition | Kind::Loss => (
                "puts packet-filter rules (iptables), which needs root",
                cut::may_filter(),
            ),
            _ => continue,
        };
        if let Err(why) = may {
            return Err(bad(format!("--faults {}: {needs} ({why})", k.name())));
        }
    }
    if args.jobs == 0 {
        return Err(bad("--jobs 0: expected at least 1".into()));
    }
    Ok(())
}

pub fn run(args: ChaosArgs) -> Result<()> {
    let (seed, runs) = args.runs()?;
    check_flags(&args)?;
    let mut sc_args = args.scenario.clone();
    sc_args
        .set
        .push(format!("run.duration_s={:?}", args.duration_s));
    let loaded = sc_args.load()?;
    let sc = &loaded.scenario;
    if matches!(sc.hand, common::hand::Hand::Live(_))
        || sc.master.plant.robot().is_some()
        || sc.slave.plant.robot().is_some()
    {
        return Err(bad(
            "teleop chaos runs scenarios of the program alone: no live operator, no arm outside (plant = \"ros2\")".into(),
        ));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/chaos"));
    let out = if args.replay.is_some() {
        out.join(format!("replay-{seed}-{}", runs[0]))
    } else {
        out
    };
    std::fs::create_dir_all(out.join("runs"))
        .with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let exe = std::env::current_exe().context("locating the teleop executable")?;
    let stop = StopFlag::install()?;
    let scenario_args = args.scenario_args();
    println!(
        "chaos: {} run(s) of {} s, seed {seed}, {} clock, faults {}; {}",
        runs.len(),
        args.duration_s,
        args.clock.name(),
        args.faults
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(","),
        out.display()
    );
    let bar = crate::compare::pool::progress_bar(runs.len(), "runs");
    let finished: Mutex<Vec<Done>> = Mutex::new(Vec::new());
    let started = Instant::now();
    let timeout = match args.clock {
        ClockMode::Lockstep => Duration::from_secs_f64(90.0 + 2.0 * args.duration_s),
        ClockMode::Real => Duration::from_secs_f64(60.0 + 2.0 * args.duration_s),
    };
    let campaign = Campaign {
        args: &args,
        seed,
        steps: sc.steps,
        out: &out,
        exe: &exe,
        scenario_args: &scenario_args,
        stop: &stop,
        timeout,
        finished: &finished,
    };
    let errors = crate::par::map(&runs, args.jobs, |&k| -> Result<()> {
        campaign.one(k)?;
        bar.inc(1);
        Ok(())
    });
    bar.finish_and_clear();
    if let Some(e) = errors.into_iter().find_map(Result::err) {
        return Err(e);
    }
    let all = finished.into_inner().expect("campaign lock");
    let head = table::Head {
        seed,
        clock: args.clock,
        duration_s: args.duration_s,
        kinds: args.faults.clone(),
        scenario: loaded.source.clone(),
        wall_s: started.elapsed().as_secs_f64(),
        jobs: args.jobs,
    };
    table::write_report(&out, &head, &all, |k| args.replay_command(seed, k))?;
    let mounts = disk::mounts_under(&out);
    if !mounts.is_empty() {
        anyhow::bail!("the campaign left mounts behind: {}", mounts.join(", "));
    }
    let failed: Vec<&Done> = all.iter().filter(|d| !d.findings.held()).collect();
    println!(
        "  {} run(s), {} faults applied, {} with every invariant held; {:.0} s",
        all.len(),
        all.iter()
            .map(|d| d.ran.not_applied.iter().filter(|n| n.is_none()).count())
            .sum::<usize>(),
        all.len() - failed.len(),
        head.wall_s
    );
    println!("  wrote {}", out.join("REPORT.md").display());
    if stop.raised() {
        println!("  interrupted: campaign.csv holds the runs that finished");
        return Err(runfolder::exit::Interrupted.into());
    }
    if !failed.is_empty() {
        print_failures(&args, seed, &failed);
        anyhow::bail!(
            "{} of {} run(s) broke an invariant",
            failed.len(),
            all.len()
        );
    }
    Ok(())
}

/// Each failed run's broken invariants and the command that replays it.
fn print_failures(args: &ChaosArgs, seed: u64, failed: &[&Done]) {
    for d in failed {
        let broken: Vec<String> = check::CHECKS
            .iter()
            .zip(&d.findings.outcomes)
            .filter_map(|(name, o)| o.as_ref().err().map(|e| format!("{name}: {e}")))
            .collect();
        println!(
            "  run {} ({}) broke {}\n    replay: {}",
            d.run,
            plan::describe(&d.faults),
            broken.join("; "),
            args.replay_command(seed, d.run)
        );
    }
}

/// What every run of a campaign shares.
struct Campaign<'a> {
    args: &'a ChaosArgs,
    seed: u64,
    steps: u64,
    out: &'a std::path::Path,
    exe: &'a std::path::Path,
    scenario_args: &'a [OsString],
    stop: &'a StopFlag,
    timeout: Duration,
    finished: &'a Mutex<Vec<Done>>,
}

impl Campaign<'_> {
    /// Run `k`: draw, run, check, and write the table with it.
    fn one(&self, k: u64) -> Result<()> {
        if self.stop.raised() {
            return Ok(());
        }
        let faults = plan::draw(self.seed, k, &self.args.faults, self.steps);
        let runs = self.out.join("runs");
        let dir = runs.join(k.to_string());
        if dir.exists() {
            std::fs::remove_dir_all(&dir)?;
        }
        let plan = inject::RunPlan {
            exe: self.exe,
            scenario_args: self.scenario_args,
            clock: self.args.clock,
            log: runs.join(format!("{k}.log")),
            dir: dir.clone(),
            session: format!("chaos-{}-{k}-{}", self.seed, std::process::id()),
            port: net::session::free_loopback_port(false)?,
            faults: faults.clone(),
            timeout: self.timeout,
            duration: Duration::from_secs_f64(self.args.duration_s),
            stop: self.stop,
        };
        let ran = inject::run(&plan)?;
        if ran.interrupted {
            return Ok(());
        }
        let findings = check::check(&dir, self.args.clock, &faults, &ran);
        let mut all = self.finished.lock().expect("campaign lock");
        all.push(Done {
            run: k,
            faults,
            ran,
            findings,
        });
        all.sort_by_key(|d| d.run);
        table::write_csv(self.out, &all)
    }
}
