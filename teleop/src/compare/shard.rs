//! Beyond one machine. `--shard I/N` runs a deterministic 1/N of the matrix (the cells whose
//! index in matrix order is `I - 1` modulo `N`) and writes their `compare.csv` beside a
//! `shard.json` that names the matrix; `teleop compare merge DIR...` checks that the shards
//! are all there, once each and of one matrix, and writes `compare.csv` and `REPORT.md` byte
//! for byte what the unsharded run writes (tested). A batch engine gives each worker its
//! index: Kubernetes' Indexed Job `JOB_COMPLETION_INDEX` (from 0), Slurm's
//! `SLURM_ARRAY_TASK_ID` (from the array's first index), compose a service per shard.

use super::cells::Row;
use super::CompareArgs;
use anyhow::{Context, Result};
use clap::Parser;
use runfolder::exit::BadInput;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The most shards a matrix may be cut into.
pub const MAX_SHARDS: usize = 10_000;

/// One shard of `of`, `index` from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub of: usize,
}

impl Shard {
    /// `I/N` with `base <= I < base + N`, `N <= MAX_SHARDS` (`base` 1, or 0 for an engine that
    /// counts from 0 such as Kubernetes' `JOB_COMPLETION_INDEX`).
    pub fn parse(spec: &str, base: usize) -> Result<Shard> {
        let bad = |why: &str| {
            BadInput(format!(
                "--shard {spec:?}: {why} (expected I/N, {base} <= I <= N{})",
                if base == 0 { " - 1" } else { "" }
            ))
        };
        let (i, n) = spec.split_once('/').ok_or_else(|| bad("no /"))?;
        let i: usize = i
            .trim()
            .parse()
            .map_err(|_| bad("I is not a whole number"))?;
        let of: usize = n
            .trim()
            .parse()
            .map_err(|_| bad("N is not a whole number"))?;
        if !(1..=MAX_SHARDS).contains(&of) || i < base || i - base >= of {
            return Err(bad("out of range").into());
        }
        Ok(Shard {
            index: i - base + 1,
            of,
        })
    }

    /// Does this shard run the cell at matrix index `i`?
    pub fn holds(&self, i: usize) -> bool {
        i % self.of == self.index - 1
    }
}

/// `shard.json`: which shard a folder holds, of which matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The shard's index, from 1.
    pub shard: usize,
    /// Shards in all.
    pub of: usize,
    /// Cells of the whole matrix.
    pub cells: usize,
    /// The matrix's arguments (`teleop compare` without `--out`, `--jobs`, `--shard`).
    pub matrix: Vec<String>,
}

impl Manifest {
    /// Write it into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        runfolder::files::write_atomic(&dir.join("shard.json"), text.as_bytes())
    }
}

/// `teleop compare merge`'s arguments.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shards' output folders, each with its `shard.json` and `compare.csv`.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output folder of the merged matrix.
    #[arg(long, value_name = "DIR", default_value = "runs/compare")]
    pub out: PathBuf,
    /// Worker threads for `--tune`'s search, which the merge repeats to report the gains
    /// (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Do not render the figures.
    #[arg(long)]
    pub no_plots: bool,
}

/// The matrix's own arguments parsed back (`teleop compare` and nothing else).
#[derive(Parser)]
struct Matrix {
    #[command(flatten)]
    args: CompareArgs,
}

/// Each folder's `shard.json`, checked: one matrix, every shard of it once.
fn manifests(dirs: &[PathBuf]) -> Result<Vec<(PathBuf, Manifest)>> {
    let mut manifests: Vec<(PathBuf, Manifest)> = Vec::new();
    for dir in dirs {
        let path = dir.join("shard.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| BadInput(format!("{}: {e} (not a shard's folder?)", path.display())))?;
        let man: Manifest = serde_json::from_str(&text)
            .map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
        manifests.push((dir.clone(), man));
    }
    let (_, first) = &manifests[0];
    for (dir, man) in &manifests {
        if man.matrix != first.matrix || man.of != first.of || man.cells != first.cells {
            return Err(BadInput(format!(
                "{}: shard {}/{} of another matrix than {} ({:?} against {:?})",
                dir.display(),
                man.shard,
                man.of,
                dirs[0].display(),
                man.matrix,
                first.matrix
            ))
            .into());
        }
    }
    for k in 1..=first.of {
        let with: Vec<&PathBuf> = manifests
            .iter()
            .filter(|(_, man)| man.shard == k)
            .map(|(d, _)| d)
            .collect();
        match with.as_slice() {
            [] => return Err(BadInput(format!("shard {k}/{} is missing", first.of)).into()),
            [_] => {}
            [a, b, ..] => {
                return Err(BadInput(format!(
                    "shard {k}/{} is given twice: {} and {}",
                    first.of,
                    a.display(),
                    b.display()
                ))
                .into())
            }
        }
    }
    Ok(manifests)
}

/// Join the shards.
pub fn merge(m: &MergeArgs) -> Result<()> {
    let manifests = manifests(&m.dirs)?;
    let (_, first) = &manifests[0];
    let argv = std::iter::once("compare".to_string()).chain(first.matrix.iter().cloned());
    let args = Matrix::try_parse_from(argv)
        .map_err(|e| BadInput(format!("shard.json's matrix does not parse: {e}")))?
        .args;
    let axes = super::axes(&args)?;
    let jobs = m.jobs.unwrap_or_else(super::all_cores);
    let gains = super::tune::gains(&axes, args.tune, jobs)?;
    let cells = super::build_cells(&axes, &gains)?;
    if cells.len() != first.cells {
        return Err(BadInput(format!(
            "the matrix has {} cells here, {} where the shards ran (other link files?)",
            cells.len(),
            first.cells
        ))
        .into());
    }
    let rows = rows_in_matrix_order(&manifests, &cells, first.of)?;
    std::fs::create_dir_all(&m.out).with_context(|| format!("creating {}", m.out.display()))?;
    super::pool::write_rows(&m.out.join("compare.csv"), &rows)?;
    super::report::write(
        &m.out,
        &axes,
        &gains,
        &rows,
        &super::matrix_command(&args),
        m.no_plots,
    )?;
    println!(
        "  merged {} shards, {} cells: wrote {} and REPORT.md",
        first.of,
        rows.len(),
        m.out.join("compare.csv").display()
    );
    Ok(())
}

/// Every shard's rows, each where the matrix puts it, none missing, none twice, each in the
/// shard that claims it.
fn rows_in_matrix_order(
    manifests: &[(PathBuf, Manifest)],
    cells: &[super::cells::Cell],
    of: usize,
) -> Result<Vec<Row>> {
    let index: std::collections::BTreeMap<(String, String, String, u64), usize> = cells
        .iter()
        .enumerate()
        .map(|(i, c)| {
            (
                (
                    c.task.clone(),
                    super::law_name(c.law).to_string(),
                    c.link.clone(),
                    c.seed,
                ),
                i,
            )
        })
        .collect();
    let mut rows: Vec<Option<Row>> = vec![None; cells.len()];
    for (dir, man) in manifests {
        let shard = Shard {
            index: man.shard,
            of: man.of,
        };
        let path = dir.join("compare.csv");
        let mut reader = csv::Reader::from_path(&path)
            .map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
        for row in reader.deserialize::<Row>() {
            let row = row.map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
            let key = (
                row.task.clone(),
                row.law.clone(),
                row.link.clone(),
                row.seed,
            );
            let i = *index.get(&key).ok_or_else(|| {
                BadInput(format!(
                    "{}: a cell not in the matrix: {key:?}",
                    path.display()
                ))
            })?;
            if !shard.holds(i) || rows[i].is_some() {
                return Err(BadInput(format!(
                    "{}: cell {key:?} is not shard {}/{}'s",
                    path.display(),
                    man.shard,
                    man.of
                ))
                .into());
            }
            rows[i] = Some(row);
        }
    }
    if let Some(i) = rows.iter().position(Option::is_none) {
        let c = &cells[i];
        return Err(BadInput(format!(
            "cell {}/{}/{}/{} is in no shard's compare.csv (shard {}/{} was interrupted?)",
            super::law_name(c.law),
            c.link,
            c.task,
            c.seed,
            i % of + 1,
            of
        ))
        .into());
    }
    Ok(rows.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_matrix_into_disjoint_parts_that_cover_it() {
        let shards: Vec<Shard> = (1..=4)
            .map(|i| Shard::parse(&format!("{i}/4"), 1).unwrap())
            .collect();
        // Counted from 0, the same shards.
        for (i, s) in shards.iter().enumerate() {
            assert_eq!(Shard::parse(&format!("{i}/4"), 0).unwrap(), *s);
        }
        assert!(Shard::parse("4/4", 0).is_err());
        for i in 0..103 {
            assert_eq!(shards.iter().filter(|s| s.holds(i)).count(), 1, "cell {i}");
        }
        for bad in ["0/4", "5/4", "1/0", "a/4", "3", "1/100000"] {
            assert!(Shard::parse(bad, 1).is_err(), "{bad}");
        }
    }
}
