//! `teleop compare`: which coupling law on which link. A matrix of laws x links x tasks x
//! seeds run offline on all cores (each cell an offline sampled run, the model a distributed
//! run equals bit for bit), `compare.csv` (one row per cell), `REPORT.md` with its tables and
//! heat maps; `--verify K` reruns K cells as three processes in lockstep; `--cell` writes one
//! cell's full run folder; `--shard I/N` and `merge` split it across machines (`shard`). The
//! matrix itself (tasks, links, gains) is `common::compare`.

mod cells;
mod landscape;
pub(crate) mod pool;
mod report;
mod shard;
mod tune;
mod verify;

use anyhow::{Context, Result};
use cells::{Cell, Row};
use common::compare::{self as matrix, law_name, parse_law, Link, DEFAULT_LAWS, TASKS};
use common::scenario::{resolve_files, LawName, LINK_PRESETS};
use runfolder::exit::BadInput;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `teleop compare`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CompareArgs {
    /// `merge DIR...`: join shards (`--shard`) into the matrix's `compare.csv` and REPORT.md.
    #[command(subcommand)]
    pub action: Option<CompareAction>,
    /// Coupling laws, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "paper,nuno-pd,wave,tdpa")]
    pub laws: Vec<String>,
    /// Links: folders (every `*.toml` in them), link files, `lab` (the 5 ms lab link) or the
    /// name of a built-in preset. Default: `lab` and every built-in preset
    /// (`scenarios/links/`).
    #[arg(long, num_args = 1.., value_name = "DIR|FILE|NAME")]
    pub links: Vec<String>,
    /// Tasks, comma-separated: `free`, `contact`, `hold` (`scenarios/tasks/`).
    #[arg(long, value_delimiter = ',', default_value = "free,contact,hold")]
    pub tasks: Vec<String>,
    /// Seeds of the channel per cell: 1..=N.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Override one key in every cell (after the cell's own edits), e.g.
    /// `--set slave.arm.g_m_s2=1.62`. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "runs/compare")]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Search each law's gains per link: the springs' and the dampers' scale factors from
    /// 1/8 to 8 times the defaults (widened once if the best is on a side), minimising the
    /// free-motion tracking error among the runs that come to rest (`common::tune`).
    #[arg(long)]
    pub tune: bool,
    /// Rerun K cells, chosen by `--verify-seed`, as three processes in lockstep and check
    /// they equal their offline runs byte for byte.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub verify: usize,
    /// The seed that chooses the cells `--verify` reruns.
    #[arg(long, default_value_t = 1)]
    pub verify_seed: u64,
    /// Write one cell's full run folder (`LAW/LINK/TASK/SEED`) to `--out` instead of running
    /// the matrix.
    #[arg(long, value_name = "LAW/LINK/TASK/SEED")]
    pub cell: Option<String>,
    /// Do not render the figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Run only shard I of N (`I/N`, from 1): the cells whose index in matrix order is I - 1
    /// modulo N, into `--out` with `shard.json`; `teleop compare merge` joins the shards.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// What `--shard`'s I counts from: 1, or 0 for Kubernetes' `JOB_COMPLETION_INDEX`.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(0..=1))]
    pub shard_base: u8,
}

/// `teleop compare`'s own commands.
#[derive(Debug, clap::Subcommand)]
pub enum CompareAction {
    /// Join the folders of `--shard I/N` runs into `compare.csv` and REPORT.md, byte for byte
    /// what the matrix run on one machine writes.
    Merge(shard::MergeArgs),
}

/// All cores (the default of `--jobs`).
fn all_cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// The arguments that make the matrix (not where it is written, on how many threads, nor
/// which shard): what `shard.json` records and REPORT.md's command shows.
fn matrix_args(args: &CompareArgs) -> Vec<String> {
    let mut v = vec!["--laws".to_string(), args.laws.join(",")];
    if !args.links.is_empty() {
        v.push("--links".into());
        v.extend(args.links.iter().cloned());
    }
    v.extend([
        "--tasks".to_string(),
        args.tasks.join(","),
        "--seeds".to_string(),
        args.seeds.to_string(),
    ]);
    for s in &args.set {
        v.push("--set".into());
        v.push(s.clone());
    }
    if args.tune {
        v.push("--tune".into());
    }
    v
}

/// `teleop compare ARGS` of the matrix, quoted for a shell.
fn matrix_command(args: &CompareArgs) -> String {
    let mut out = String::from("teleop compare");
    for a in matrix_args(args) {
        out.push(' ');
        if a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
        {
            out.push_str(&a);
        } else {
            out.push_str(&format!("'{a}'"));
        }
    }
    out
}

/// The matrix's axes, validated.
pub struct Axes {
    laws: Vec<LawName>,
    links: Vec<Link>,
    tasks: Vec<(&'static str, &'static str)>,
    seeds: Vec<u64>,
    sets: Vec<String>,
}

pub fn run(args: CompareArgs) -> Result<()> {
    if let Some(CompareAction::Merge(m)) = &args.action {
        return shard::merge(m);
    }
    let shard = args
        .shard
        .as_deref()
        .map(|s| shard::Shard::parse(s, args.shard_base as usize))
        .transpose()?;
    let axes = axes(&args)?;
    let jobs = args.jobs.unwrap_or_else(all_cores);
    if jobs == 0 {
        return Err(BadInput("--jobs: must be >= 1".into()).into());
    }
    if let Some(id) = &args.cell {
        return write_cell(&axes, id, args.tune, jobs, &args.out, args.no_plots);
    }
    let started = std::time::Instant::now();
    let gains = tune::gains(&axes, args.tune, jobs)?;
    let tune_s = started.elapsed().as_secs_f64();
    let all = build_cells(&axes, &gains)?;
    let cells: Vec<Cell> = match shard {
        Some(s) => all
            .iter()
            .enumerate()
            .filter(|(i, _)| s.holds(*i))
            .map(|(_, c)| c.clone())
            .collect(),
        None => all.clone(),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let csv = args.out.join("compare.csv");
    let outcome = pool::run(&cells, jobs, &csv)?;
    let wall_s = started.elapsed().as_secs_f64();
    let unstable = outcome.rows.iter().filter(|r| !r.stable).count();
    println!(
        "{} of {} cells in {:.2} s on {jobs} threads ({:.1} cells/s), {unstable} unstable{}",
        outcome.rows.len(),
        cells.len(),
        wall_s,
        outcome.rows.len() as f64 / wall_s,
        if args.tune {
            format!(" (of which tuning {tune_s:.2} s)")
        } else {
            String::new()
        }
    );
    if outcome.interrupted {
        println!(
            "  interrupted: {} holds the {} cells that finished, in matrix order (a valid partial table); no REPORT.md",
            csv.display(),
            outcome.rows.len()
        );
        return Err(runfolder::exit::Interrupted.into());
    }
    if let Some(s) = shard {
        shard::Manifest {
            shard: s.index,
            of: s.of,
            cells: all.len(),
            matrix: matrix_args(&args),
        }
        .write(&args.out)?;
        println!(
            "  shard {}/{}: {} of the matrix's {} cells in {}; join the shards with `teleop compare merge DIR...`",
            s.index,
            s.of,
            cells.len(),
            all.len(),
            csv.display()
        );
        return Ok(());
    }
    report::write(
        &args.out,
        &axes,
        &gains,
        &outcome.rows,
        &matrix_command(&args),
        args.no_plots,
    )?;
    println!("  wrote {} and REPORT.md", csv.display());
    if args.verify > 0 {
        verify::run(
            &cells,
            &outcome.rows,
            args.verify,
            args.verify_seed,
            &args.out,
        )?;
    }
    Ok(())
}

/// Validate every axis before anything is written.
fn axes(args: &CompareArgs) -> Result<Axes> {
    let mut laws = Vec::new();
    for name in &args.laws {
        let law = parse_law(name.trim()).ok_or_else(|| {
            BadInput(format!(
                "--laws: unknown law {name:?} (expected {})",
                DEFAULT_LAWS
                    .iter()
                    .map(|l| law_name(*l))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
        if !laws.contains(&law) {
            laws.push(law);
        }
    }
    let mut tasks = Vec::new();
    for name in &args.tasks {
        let t = TASKS
            .iter()
            .find(|(n, _)| *n == name.trim())
            .ok_or_else(|| {
                BadInput(format!(
                    "--tasks: unknown task {name:?} (expected free, contact, hold)"
                ))
            })?;
        if !tasks.contains(t) {
            tasks.push(*t);
        }
    }
    if laws.is_empty() || tasks.is_empty() {
        return Err(BadInput("--laws and --tasks need at least one name each".into()).into());
    }
    if args.seeds == 0 || args.seeds > 1000 {
        return Err(BadInput(format!("--seeds: must be 1..=1000, got {}", args.seeds)).into());
    }
    let links = links(&args.links)?;
    let axes = Axes {
        laws,
        links,
        tasks,
        seeds: (1..=args.seeds).collect(),
        sets: args.set.clone(),
    };
    // The user's --set on every task and link, checked once per pair (the seed and the law
    // change nothing a --set could break but the law's own keys, checked per law).
    for link in &axes.links {
        for (task, text) in &axes.tasks {
            for &law in &axes.laws {
                let sc = link
                    .scenario(text, law, 1, matrix::Gains::PAPER, &axes.sets)
                    .map_err(|e| BadInput(format!("task {task} on link {}: {e}", link.name)))?;
                if sc.hand != common::hand::Hand::Model {
                    return Err(BadInput(format!(
                        "--set: task {task}: the tasks' operators are part of the comparison (operator.kind cannot be live or recorded)"
                    ))
                    .into());
                }
            }
        }
    }
    Ok(axes)
}

/// The one link `spec` names (`lab`, a built-in preset or a link file): `teleop run --link`.
pub(crate) fn link(spec: &str) -> Result<Link> {
    if Path::new(spec).is_dir() {
        return Err(BadInput(format!(
            "--link {spec}: a folder; name one link (a file or a preset)"
        ))
        .into());
    }
    let mut found = links(&[spec.to_string()])?;
    Ok(found.remove(0))
}

/// The links `--links` names, in order; the default set without it.
fn links(given: &[String]) -> Result<Vec<Link>> {
    if given.is_empty() {
        let mut links = vec![Link::lab()];
        for (name, text) in LINK_PRESETS {
            links.push(Link::from_toml(name, text).expect("the built-in presets are valid"));
        }
        return Ok(links);
    }
    let mut links: Vec<Link> = Vec::new();
    for spec in given {
        let path = Path::new(spec);
        let found: Vec<Link> = if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .with_context(|| format!("reading {}", path.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(BadInput(format!(
                    "--links {}: the folder holds no link files (*.toml)",
                    path.display()
                ))
                .into());
            }
            files.iter().map(|f| link_file(f)).collect::<Result<_>>()?
        } else if path.is_file() {
            vec![link_file(path)?]
        } else if spec == matrix::LAB_LINK {
            vec![Link::lab()]
        } else if let Some(text) = common::scenario::link_preset(spec) {
            vec![Link::from_toml(spec, text).expect("the built-in presets are valid")]
        } else {
            return Err(BadInput(format!(
                "--links {spec:?}: no such folder, file or built-in link (lab, {})",
                LINK_PRESETS
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
            .into());
        };
        for l in found {
            if links.iter().any(|k| k.name == l.name) {
                return Err(BadInput(format!("--links: two links are called {:?}", l.name)).into());
            }
            links.push(l);
        }
    }
    Ok(links)
}

/// A link file, its trace files read relative to it.
fn link_file(path: &Path) -> Result<Link> {
    let bad = |why: String| BadInput(format!("link {}: {why}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| bad(format!("not valid TOML: {e}")))?;
    resolve_files(&mut table, &mut |f: &str| {
        std::fs::read_to_string(base.join(f))
            .map_err(|e| format!("{}: {e}", base.join(f).display()))
    })
    .map_err(|e| bad(e.to_string()))?;
    let resolved = toml::to_string(&table).map_err(|e| bad(e.to_string()))?;
    Link::from_toml(&name, &resolved).map_err(|e| bad(e.to_string()).into())
}

/// Gains per `(law, link)`, with what `--tune` found if it chose them.
pub type GainTable = BTreeMap<(String, String), (matrix::Gains, Option<tune::Tuned>)>;

/// Every cell, in matrix order: task, link, law, seed.
fn build_cells(axes: &Axes, gains: &GainTable) -> Result<Vec<Cell>> {
    let mut cells = Vec::new();
    for task in &axes.tasks {
        for link in &axes.links {
            for &law in &axes.laws {
                let g = gains[&(law_name(law).to_string(), link.name.clone())].0;
                for &seed in &axes.seeds {
                    cells.push(
                        Cell::new(law, link, *task, seed, g, &axes.sets).map_err(|e| {
                            BadInput(format!("{}/{}/{}: {e}", law_name(law), link.name, task.0))
                        })?,
                    );
                }
            }
        }
    }
    Ok(cells)
}

/// `--cell LAW/LINK/TASK/SEED`: that cell's full run folder, as `teleop sim --delay-model
/// sampled` writes it, and its `compare.csv` row.
fn write_cell(
    axes: &Axes,
    id: &str,
    tune: bool,
    jobs: usize,
    out: &Path,
    no_plots: bool,
) -> Result<()> {
    let bad = |why: &str| {
        BadInput(format!(
            "--cell {id:?}: {why} (expected LAW/LINK/TASK/SEED)"
        ))
    };
    let parts: Vec<&str> = id.split('/').collect();
    let [law, link, task, seed] = parts[..] else {
        return Err(bad("four fields").into());
    };
    let law = parse_law(law).ok_or_else(|| bad("unknown law"))?;
    let link = axes
        .links
        .iter()
        .find(|l| l.name == link)
        .ok_or_else(|| bad("no such link among --links"))?;
    let task = *TASKS
        .iter()
        .find(|(n, _)| *n == task)
        .ok_or_else(|| bad("unknown task"))?;
    let seed: u64 = seed
        .parse()
        .map_err(|_| bad("SEED is not a whole number"))?;
    let one = Axes {
        laws: vec![law],
        links: vec![link.clone()],
        tasks: vec![task],
        seeds: vec![seed],
        sets: axes.sets.clone(),
    };
    let gains = tune::gains(&one, tune, jobs)?;
    let cell = build_cells(&one, &gains)?.remove(0);
    let loaded = runfolder::scenario::LoadedScenario::new(
        cell.scenario.clone(),
        format!("teleop compare --cell {id}"),
    );
    let summary = crate::sim_cmd::simulate_to_dir(
        &loaded,
        common::sim::DelayModel::Sampled,
        out,
        runfolder::McapEncoding::Protobuf,
    )?;
    let row = Row::new(&cell, Some(&summary.metrics), summary.wall_time_s * 1e3);
    runfolder::files::write_csv(&out.join("compare.csv"), &[row])?;
    println!(
        "{id}: gains Km {} Bm {} Ks {} Bs {}",
        cell.scenario.master.controller.k,
        cell.scenario.master.controller.b,
        cell.scenario.slave.controller.k,
        cell.scenario.slave.controller.b
    );
    crate::output::print_metrics(&summary.metrics);
    if !no_plots {
        crate::report::render(out)?;
    }
    println!("  wrote {}", out.display());
    Ok(())
}
