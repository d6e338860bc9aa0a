//! `teleop channel`: tools for the channel model.
//!
//! - `record DIR`: what the channel did to each sample of a run (its delay, or lost), as
//!   per-packet trace files, and a scenario that replays the run on them (`replay.toml`).
//! - `presets`: every space-link preset of `scenarios/links/` offline: its delay bounds,
//!   condition (11) with its gains, and whether the run stays stable, into `REPORT.md`.

use crate::sweep;
use anyhow::{Context, Result};
use common::metrics::StabilityCondition;
use common::sim::{simulate, DelayModel};
use runfolder::channel::ChannelRecord;
use runfolder::exit::BadInput;
use runfolder::scenario::ScenarioArgs;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `teleop channel`.
#[derive(Debug, clap::Args)]
pub struct ChannelArgs {
    #[command(subcommand)]
    pub which: Which,
}

/// What to do.
#[derive(Debug, clap::Subcommand)]
pub enum Which {
    /// Write what the channel did to every sample of a run (`channel.csv`: the delay of its
    /// earliest intact copy, or `lost`) as per-packet trace files, `trace-master_to_slave.csv`
    /// and `trace-slave_to_master.csv`, and `replay.toml`: the run's scenario on exactly that
    /// channel.
    Record {
        /// A run folder (`teleop run`, or `teleop sim --delay-model sampled`).
        dir: PathBuf,
    },
    /// Run every preset of a folder of link scenarios offline and report condition (11) and
    /// stability.
    Presets {
        /// A folder of link scenarios to run instead of the built-in presets (the files of
        /// `scenarios/links/`, built into the program).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
        /// Where to write REPORT.md.
        #[arg(long, default_value = "runs/links")]
        out: PathBuf,
        /// Skip each preset's 6 x 6 sweep of the master gains (most of the time taken).
        #[arg(long)]
        no_sweep: bool,
    },
}

pub fn run(args: ChannelArgs) -> Result<()> {
    match args.which {
        Which::Record { dir } => record(&dir),
        Which::Presets { dir, out, no_sweep } => presets(dir.as_deref(), &out, !no_sweep),
    }
}

/// What every sample of one direction went through, in sequence order: the delay of its
/// earliest intact copy (jitter, reorder rule and rate included; the receiver uses a sample
/// from its first copy on, a later copy is stale), or `None` if no intact copy was sent
/// (lost, corrupted, dropped at the queue).
fn applied(records: &[ChannelRecord], direction: &str) -> Vec<(f64, Option<f64>)> {
    let mut v: Vec<&ChannelRecord> = records
        .iter()
        .filter(|r| r.direction == direction)
        .collect();
    v.sort_by_key(|r| r.seq);
    v.iter()
        .map(|r| {
            let first = if r.corrupted == 1 { None } else { r.due_s };
            let earliest = first.into_iter().chain(r.duplicate_due_s).reduce(f64::min);
            (r.t_send_s, earliest.map(|d| d - r.t_send_s))
        })
        .collect()
}

fn record(dir: &Path) -> Result<()> {
    let csv_path = dir.join("channel.csv");
    if !csv_path.exists() {
        return Err(BadInput(format!(
            "{}: no channel.csv (a run folder of `teleop run`, or of `teleop sim --delay-model sampled`)",
            dir.display()
        ))
        .into());
    }
    let records: Vec<ChannelRecord> =
        runfolder::files::read_csv(&csv_path).map_err(|e| BadInput(format!("{e:#}")))?;
    let loaded = ScenarioArgs {
        scenario: Some(dir.join("scenario.toml")),
        set: Vec::new(),
    }
    .load()?;
    let mut table: toml::Table = toml::from_str(&loaded.resolved_toml)?;
    for direction in ["master_to_slave", "slave_to_master"] {
        let rows = applied(&records, direction);
        if rows.is_empty() {
            return Err(BadInput(format!("{}: no {direction} samples", csv_path.display())).into());
        }
        let name = format!("trace-{direction}.csv");
        let mut text = String::from("t_s,delay_s\n");
        for (t, d) in &rows {
            match d {
                Some(d) => {
                    let _ = writeln!(text, "{t},{d}");
                }
                None => {
                    let _ = writeln!(text, "{t},lost");
                }
            }
        }
        runfolder::files::write_atomic(&dir.join(&name), text.as_bytes())?;
        let mut delay = toml::Table::new();
        delay.insert("kind".into(), "trace-file".into());
        delay.insert("file".into(), name.clone().into());
        delay.insert("mode".into(), "per-packet".into());
        table
            .entry("delay")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .context("delay is a table")?
            .insert(direction.into(), toml::Value::Table(delay));
        println!(
            "wrote {} ({} samples)",
            dir.join(&name).display(),
            rows.len()
        );
    }
    // The traces now say when each sample arrives, and which never did: the replay's channel
    // keeps only the reorder rule (a perfect channel otherwise).
    let sc = &loaded.scenario;
    let mut channel = toml::Table::new();
    for (name, d) in [
        ("master_to_slave", &sc.channel.master_to_slave),
        ("slave_to_master", &sc.channel.slave_to_master),
    ] {
        let mut t = toml::Table::new();
        t.insert("reorder".into(), toml::Value::try_from(d.reorder)?);
        channel.insert(name.into(), toml::Value::Table(t));
    }
    table.insert("channel".into(), toml::Value::Table(channel));
    let replay = dir.join("replay.toml");
    let text = format!(
        "# The scenario of this run with the delays it applied, one per sample (`teleop channel\n# record`). Replay with: teleop sim --delay-model sampled --scenario {}\n{}",
        replay.display(),
        toml::to_string(&table)?
    );
    runfolder::files::write_atomic(&replay, text.as_bytes())?;
    println!("wrote {}", replay.display());
    Ok(())
}

/// The presets to run: every `*.toml` of `dir`, or the built-in ones; each `(name, scenario)`.
fn preset_scenarios(
    dir: Option<&Path>,
) -> Result<Vec<(String, runfolder::scenario::LoadedScenario)>> {
    let Some(dir) = dir else {
        return common::scenario::LINK_PRESETS
            .iter()
            .map(|(name, text)| {
                let sc = common::scenario::Scenario::from_toml_str(text, &[])
                    .with_context(|| format!("built-in preset {name}"))?;
                Ok((
                    name.to_string(),
                    runfolder::scenario::LoadedScenario::new(sc, format!("built-in preset {name}")),
                ))
            })
            .collect();
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| BadInput(format!("--dir {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(BadInput(format!("--dir {}: no .toml file in it", dir.display())).into());
    }
    files
        .into_iter()
        .map(|f| {
            let name = f
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("?")
                .to_string();
            let loaded = ScenarioArgs {
                scenario: Some(f),
                set: Vec::new(),
            }
            .load()?;
            Ok((name, loaded))
        })
        .collect()
}

fn presets(dir: Option<&Path>, out: &Path, sweep: bool) -> Result<()> {
    let presets = preset_scenarios(dir)?;
    let source = dir.map_or("the built-in presets (scenarios/links/)".to_string(), |d| {
        format!("`{}`", d.display())
    });
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut md = String::from("# Space-link presets\n\n");
    let _ = writeln!(md, "Written by `teleop channel presets` (teleop {}) from {}, each run offline with the sampled-delay model (the network's). Tm and Ts are the delay profile's range (the jitter comes on top); condition (11) is the paper's sufficient condition with the preset's gains and the channel's delay bounds (profile plus jitter and queueing); `stable` is `stability.motion`: after the operator lets go the arms are at rest or settling (their speed envelope, over windows twice the round trip long, decays at ln 2 / 120 s or faster); each run is lengthened to hold three such windows after the input.\n", env!("CARGO_PKG_VERSION"), source);
    let _ = writeln!(md, "The last column is a 6 x 6 sweep of the master gains (Km from 10 to 2000 N/m, Bm from 0.5 to 60 N s/m, the rest as in the preset; `teleop sweep --scenario scenarios/links/<preset>.toml` draws the whole region): how many of the 36 points are stable, and at how many condition (11) holds.\n");
    let _ = writeln!(md, "| preset | Tm (s) | Ts (s) | condition (11): 2 Bm Bs vs Km Ks (Tm_bar² + Ts_bar²) | stable | tracking RMS last 5 s (mm) | samples lost m->s / s->m | sweep of (Km, Bm) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    println!(
        "{:<22} {:>12} {:>12} {:>20} {:>8}",
        "preset", "Tm", "Ts", "condition (11)", "stable"
    );
    for (name, loaded) in &presets {
        let sc = &loaded.scenario;
        let c = StabilityCondition::of(sc);
        let bounds = |d: &common::delay::DelayProfile| {
            format!("{:.2}..{:.2}", d.lower_bound_s(), d.upper_bound_s())
        };
        // Long enough for the verdict's windows after the input (a long link needs more).
        let sc = &sweep::long_enough(sc)?;
        let (stable, rms, lost) = match simulate(sc, DelayModel::Sampled) {
            Ok(o) => {
                let motion = o.metrics.stability.motion.as_ref();
                let stable = motion.is_some_and(|m| m.class.is_stable());
                let lost = |d: &str| {
                    o.channel
                        .iter()
                        .filter(|r| {
                            common::channel::direction_name(r.from) == d && r.fate.is_lost()
                        })
                        .count()
                };
                (
                    format!(
                        "{} ({})",
                        if stable { "yes" } else { "no" },
                        motion.map_or("too-short", |m| m.class.name())
                    ),
                    format!("{:.1}", o.metrics.tracking.rms_last5s_m * 1e3),
                    format!("{} / {}", lost("master_to_slave"), lost("slave_to_master")),
                )
            }
            Err(e) => (format!("no: {e}"), "-".into(), "-".into()),
        };
        let cond = format!(
            "{:.0} {} {:.0}: {}",
            c.lhs,
            if c.holds { ">" } else { "<=" },
            c.rhs,
            if c.holds { "holds" } else { "does not hold" }
        );
        // Where the paper's controller stays stable for this link: the sweep's grid of master
        // gains (continuous-delay model, the delay profile without the impairments).
        let region = if sweep {
            let (kms, bms) = (spaced(10.0, 2000.0, 6), spaced(0.5, 60.0, 6));
            let threads = std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1);
            let points = sweep::run_grid(sc, &kms, &bms, threads);
            let n_stable = points.iter().filter(|p| p.stable).count();
            let n_cond = points.iter().filter(|p| p.condition_holds).count();
            format!(
                "{n_stable} of {} stable, (11) holds at {n_cond}",
                points.len()
            )
        } else {
            "not run (`--no-sweep`)".to_string()
        };
        println!(
            "{name:<22} {:>12} {:>12} {:>20} {stable:>8}   sweep: {region}",
            bounds(&sc.tm),
            bounds(&sc.ts),
            if c.holds { "holds" } else { "fails" }
        );
        let _ = writeln!(
            md,
            "| `{name}` | {} | {} | {cond} | {stable} | {rms} | {lost} | {region} |",
            bounds(&sc.tm),
            bounds(&sc.ts)
        );
    }
    let path = out.join("REPORT.md");
    std::fs::write(&path, &md).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

fn spaced(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}
