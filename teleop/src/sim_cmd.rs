//! `teleop sim`: one offline run.

use crate::output;
use anyhow::{Context, Result};
use common::metrics::MetricsStream;
use common::sim::{simulate_into, DelayModel};
use runfolder::exit::BadInput;
use runfolder::scenario::{LoadedScenario, ScenarioArgs};
use runfolder::summary::{Provenance, SimSummary};
use runfolder::trajectory;
use runfolder::McapEncoding;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `teleop sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Delay semantics: `continuous` (interpolated history, the paper's model) or `sampled`
    /// (zero-order hold of delivered samples, the network's model). Default: `continuous`
    /// for the paper's law, `sampled` for the other coupling laws (their waves and energy
    /// accounts are per sample; `continuous` is refused for them).
    #[arg(long, value_enum)]
    pub delay_model: Option<DelayModelArg>,
    /// Output folder. Default: `runs/sim-<scenario name>`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Log a row every N steps (overrides `run.log_every`; default: every 10 ms).
    #[arg(long, value_name = "N")]
    pub log_every: Option<u32>,
    /// Do not render the figures (see `teleop report`).
    #[arg(long)]
    pub no_plots: bool,
    /// How the run's own messages are encoded in `run.mcap`.
    #[arg(long, value_enum, default_value_t = McapEncoding::Protobuf)]
    pub mcap_encoding: McapEncoding,
}

/// `--delay-model` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DelayModelArg {
    /// Interpolated history read at each RK4 stage.
    Continuous,
    /// Zero-order hold of the latest delivered sample.
    Sampled,
}

impl From<DelayModelArg> for DelayModel {
    fn from(a: DelayModelArg) -> Self {
        match a {
            DelayModelArg::Continuous => DelayModel::Continuous,
            DelayModelArg::Sampled => DelayModel::Sampled,
        }
    }
}

pub fn run(args: SimArgs) -> Result<()> {
    let mut scenario_args = args.scenario.clone();
    if let Some(n) = args.log_every {
        if n == 0 {
            return Err(BadInput("--log-every: must be >= 1, got 0".into()).into());
        }
        scenario_args.set.push(format!("run.log_every={n}"));
    }
    let loaded = scenario_args.load()?;
    let sc = &loaded.scenario;
    let model = match args.delay_model {
        None => DelayModel::default_for(sc),
        Some(m) => DelayModel::from(m),
    };
    match (&sc.hand, model) {
        (common::hand::Hand::Live(_), _) => {
            return Err(BadInput(common::sim::SimError::LiveOperator.to_string()).into())
        }
        (common::hand::Hand::Recorded(_), DelayModel::Continuous) => {
            return Err(BadInput(common::sim::SimError::RecordedNeedsSampled.to_string()).into())
        }
        _ => {}
    }
    if model == DelayModel::Continuous && sc.coupling != common::coupling::CouplingLaw::Paper {
        return Err(BadInput(format!(
            "--delay-model continuous: {}",
            common::sim::SimError::ContinuousNeedsPaper(sc.coupling.name())
        ))
        .into());
    }
    let dir = args
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("sim-{}", sc.name)));

    let summary = simulate_to_dir(&loaded, model, &dir, args.mcap_encoding)?;

    println!(
        "{} (coupling {}, slave gravity {}, g = {} m/s^2, {} delays): {} s in {} steps, computed in {:.1} ms",
        sc.name,
        sc.coupling.name(),
        sc.slave.gravity_mode.name(),
        sc.slave.arm.g_m_s2,
        model.name(),
        sc.duration_s,
        sc.steps,
        summary.wall_time_s * 1e3
    );
    output::print_metrics(&summary.metrics);
    output::print_faults(&summary.faults);
    if !args.no_plots {
        crate::report::render(&dir)?;
    }
    println!("  wrote {}", dir.display());
    Ok(())
}

/// The sink of `teleop sim`: each row to the figures at once, and to `trajectory.csv` and the
/// recorder (`run.mcap`), each sample's fate to `channel.csv`, on threads of their own as they
/// are produced. Nothing is kept: memory does not grow with the run's length.
struct SimSink {
    record: telemetry::RecordingSink,
    files: Files,
    metrics: MetricsStream,
}

impl common::sim::Sink for SimSink {
    fn row(&mut self, row: &common::sim::TrajectoryRow) {
        self.record.row(row);
        self.metrics.push(row);
        self.files.send(FileItem::Row(*row));
    }
    fn channel(&mut self, fate: &common::channel::SampleFate) {
        if self.files.channel {
            self.files.send(FileItem::Fate(*fate));
        }
        self.record.channel(fate);
    }
    fn sides(&mut self, m: &common::tick::SideRow, s: &common::tick::SideRow) {
        self.record.sides(m, s);
    }
}

enum FileItem {
    Row(common::sim::TrajectoryRow),
    Fate(common::channel::SampleFate),
}

/// `trajectory.csv` and `channel.csv`, formatted and written by a thread of their own (the
/// simulator hands each row over a bounded queue and goes on stepping).
struct Files {
    tx: Option<std::sync::mpsc::SyncSender<FileItem>>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
    channel: bool,
}

impl Files {
    fn start(dir: &Path, sc: &common::scenario::Scenario, model: DelayModel) -> Result<Files> {
        let law = sc.coupling != common::coupling::CouplingLaw::Paper;
        let has_channel = model == DelayModel::Sampled;
        let dir = dir.to_path_buf();
        let (tx, rx) = std::sync::mpsc::sync_channel::<FileItem>(4096);
        let thread = std::thread::Builder::new()
            .name("files".into())
            .spawn(move || -> Result<()> {
                // Created here, off the simulator's thread.
                let mut trajectory = trajectory::Writer::create(&dir.join("trajectory.csv"), law)?;
                let mut channel = has_channel
                    .then(|| runfolder::channel::Writer::create(&dir.join("channel.csv")))
                    .transpose()?;
                for item in rx {
                    match item {
                        FileItem::Row(r) => trajectory.write(&r)?,
                        FileItem::Fate(f) => {
                            if let Some(c) = &mut channel {
                                c.write(&runfolder::channel::ChannelRecord::of(&f))?;
                            }
                        }
                    }
                }
                if let Some(mut c) = channel {
                    c.flush()?;
                }
                trajectory.finish()
            })
            .context("starting the file writer")?;
        Ok(Files {
            tx: Some(tx),
            thread: Some(thread),
            channel: has_channel,
        })
    }

    fn send(&self, item: FileItem) {
        // A writer that failed has ended; its error comes out of `finish`.
        if let Some(tx) = &self.tx {
            let _ = tx.send(item);
        }
    }

    fn finish(mut self) -> Result<()> {
        self.tx = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => anyhow::bail!("the file writer thread panicked"),
            None => Ok(()),
        }
    }
}

/// Run `loaded` offline with `model` and write the run folder `dir` (no figures).
pub fn simulate_to_dir(
    loaded: &LoadedScenario,
    model: DelayModel,
    dir: &Path,
    encoding: McapEncoding,
) -> Result<SimSummary> {
    let sc = &loaded.scenario;
    output::prepare_dir(dir, loaded)?;
    let started = Instant::now();
    // `run.mcap`, `trajectory.csv` and `channel.csv` are written as the run goes.
    let info = telemetry::RunInfo {
        kind: "sim".into(),
        clock: "offline".into(),
        scenario_toml: loaded.resolved_toml.clone(),
        scenario_sha256: loaded.sha256_hex.clone(),
        extra: [("delay_model".to_string(), model.name().to_string())].into(),
        encoding,
    };
    let (recorded, mcap) = (sc.clone(), dir.join("run.mcap"));
    let mut sink = SimSink {
        record: telemetry::RecordingSink::start(move || {
            telemetry::Recorder::new(&recorded, &info, Some(&mcap), None)
        }),
        files: Files::start(dir, sc, model)?,
        metrics: MetricsStream::new(sc),
    };
    sink.record.log(
        0.0,
        telemetry::LogLevel::Info,
        &format!(
            "{}: {} s in {} steps of {} s, {} delays, slave gravity {}",
            sc.name,
            sc.duration_s,
            sc.steps,
            sc.dt_s,
            model.name(),
            sc.slave.gravity_mode.name()
        ),
    );
    let end = simulate_into(sc, model, &mut sink)?;
    sink.files.finish()?;
    let metrics = sink.metrics.finish(end.contact, end.ports);
    let faults = end.faults;
    sink.record.finish()?;
    let wall_time_s = started.elapsed().as_secs_f64();
    // The sampled model decides every sample's fate as the channel emulator does: the same
    // `channel.csv` model columns as a distributed run of the scenario (written above).
    let channel_csv = dir.join("channel.csv");
    if model == DelayModel::Continuous && channel_csv.exists() {
        std::fs::remove_file(&channel_csv)
            .with_context(|| format!("removing {}", channel_csv.display()))?;
    }
    let summary = SimSummary {
        head: runfolder::summary::SummaryHead::of(sc, "sim", model, true),
        metrics,
        faults,
        wall_time_s,
        peak_rss_mb: runfolder::process::peak_rss_mb(),
        provenance: Provenance::of(loaded),
    };
    runfolder::files::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}
