//! The invariants every run of a campaign must keep, each a named check: what `teleop run`
//! documents of its exit, the processes it leaves, its run folder's files, the samples it
//! accounts for, the torques it applied, the arms' speed and its verdict against the twin.

use super::inject::Ran;
use super::plan::{Fault, Kind, Target};
use runfolder::ClockMode;
use serde_json::Value;
use std::path::Path;

/// The checks, in `campaign.csv`'s column order.
pub const CHECKS: [&str; 9] = [
    "ended",
    "orphans",
    "summary",
    "csv",
    "accounting",
    "finite",
    "speed",
    "twin",
    "resources",
];

/// The arms' tip speed no run may exceed, m/s. The paper's arms peaked at 0.501 m/s in every
/// run of seed 1's 1 000-run lockstep and 100-run real-time campaigns, faults or none (the
/// operator's motion sets it; docs/guide/chaos.md); 3 m/s leaves a margin of six for other
/// scenarios and still catches an arm driven by a wrong or garbage input, which runs away at
/// tens of m/s.
pub const SPEED_BOUND_M_S: f64 = 3.0;

/// One check's outcome: `Ok`, or why not.
pub type Outcome = Result<(), String>;

/// What was found of one run.
#[derive(Debug, Clone, Default)]
pub struct Findings {
    /// Per check of [`CHECKS`].
    pub outcomes: Vec<Outcome>,
    /// `summary.json`'s `completed`.
    pub completed: bool,
    /// Who or what ended an incomplete run, from its reason: `master`, `slave`,
    /// `channel-emulator`, `interrupted`, or `other`.
    pub ended_by: String,
    /// The twin verdict of a completed run (`identical`, `within-tolerance`, `outside`).
    pub verdict: String,
    /// Its largest position deviation from the twin, mm.
    pub max_deviation_mm: Option<f64>,
    /// The first 16 hex digits of `trajectory.csv`'s SHA-256 (completed runs).
    pub trajectory_sha256: String,
    /// The arms' peak tip speed, m/s.
    pub peak_speed_m_s: f64,
}

impl Findings {
    /// Every check held.
    pub fn held(&self) -> bool {
        self.outcomes.iter().all(Result::is_ok)
    }
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Check run folder `dir` of a run that suffered `faults` (`ran` says which were applied).
pub fn check(dir: &Path, clock: ClockMode, faults: &[Fault], ran: &Ran) -> Findings {
    let applied: Vec<&Fault> = faults
        .iter()
        .zip(&ran.not_applied)
        .filter(|(_, n)| n.is_none())
        .map(|(f, _)| f)
        .collect();
    let summary = read_json(&dir.join("summary.json"));
    let mut f = Findings {
        completed: summary
            .as_ref()
            .and_then(|s| s["completed"].as_bool())
            .unwrap_or(false),
        ..Findings::default()
    };
    let reason = summary
        .as_ref()
        .and_then(|s| s["reason"].as_str())
        .unwrap_or("");
    if !f.completed {
        f.ended_by = ended_by(reason).into();
    }
    // A full disk is named where `teleop run` could still write: its console, outside the
    // run folder (the folder's own `summary.json` may not fit).
    let console = std::fs::read_to_string(dir.with_extension("log")).unwrap_or_default();
    let full = applied.iter().any(|x| x.kind == Kind::DiskFull);
    let disk_named = console.contains(NO_SPACE) || reason.contains(NO_SPACE);
    if full && !f.completed && disk_named {
        f.ended_by = "disk-full".into();
    }
    let (speed, speed_outcome, finite) = arms(dir);
    f.peak_speed_m_s = speed;
    if let Some(s) = &summary {
        let c = &s["offline_comparison"];
        f.verdict = c["verdict"].as_str().unwrap_or("").into();
        f.max_deviation_mm = c["max_deviation_m"].as_f64().map(|m| m * 1e3);
    }
    if f.completed {
        f.trajectory_sha256 = std::fs::read(dir.join("trajectory.csv"))
            .map(|b| runfolder::scenario::sha256_hex(&b)[..16].to_string())
            .unwrap_or_default();
    }
    f.outcomes = vec![
        ended(clock, &applied, ran, &f),
        if ran.left_behind.is_empty() {
            Ok(())
        } else {
            Err(format!("left behind: {}", ran.left_behind.join(", ")))
        },
        summary_check(dir, summary.as_ref(), full, &console),
        csvs(dir),
        accounting(dir, f.completed),
        finite,
        speed_outcome,
        twin(clock, &applied, &f),
        ran.across
            .as_ref()
            .map_or(Ok(()), super::gauge::Across::check),
    ];
    f
}

fn ended_by(reason: &str) -> &'static str {
    if reason.starts_with("interrupted") {
        return "interrupted";
    }
    for role in ["channel-emulator", "master", "slave"] {
        if reason.contains(&format!("the {role} process")) {
            return role;
        }
    }
    "other"
}

/// The first applied fault that ends a run, as `teleop run` documents: an arm killed (it
/// cannot rejoin), `teleop run` told to stop, the relay killed in lockstep (in real time
/// `teleop run` restarts it and the arms hold until it rejoins).
fn run_ender<'a>(applied: &[&'a Fault], clock: ClockMode) -> Option<&'a Fault> {
    applied
        .iter()
        .find(|f| match f.kind {
            Kind::KillArm | Kind::Term | Kind::DiskFull => true,
            Kind::KillRelay => clock == ClockMode::Lockstep,
            Kind::Stop | Kind::Garbage | Kind::Partition | Kind::Loss => false,
        })
        .copied()
}

/// Longer than this, a lockstep run had a program wait out its stall timeout (20 s by
/// default): lockstep runs took 0.8 s at the median and at most 4.6 s in seed 1's campaigns,
/// kills and 2 s stops included; seed 2's first full disk took 21.9 s (docs/guide/chaos.md).
const LOCKSTEP_STALLED_S: f64 = 20.0;

fn ended(clock: ClockMode, applied: &[&Fault], ran: &Ran, f: &Findings) -> Outcome {
    if ran.hung {
        return Err("hung: killed at the campaign's timeout".into());
    }
    if clock == ClockMode::Lockstep && ran.wall_s > LOCKSTEP_STALLED_S {
        return Err(format!(
            "took {:.1} s: a program waited out its lockstep stall timeout",
            ran.wall_s
        ));
    }
    let code = ran.exit_code;
    match run_ender(applied, clock) {
        Some(e) => {
            let who = match e.kind {
                Kind::Term => "interrupted",
                Kind::DiskFull => "disk-full",
                _ => e.target.role(),
            };
            if code != Some(1) || f.completed || f.ended_by != who {
                return Err(format!(
                    "{e} should end the run (exit 1, incomplete, ended by {who}); exit {code:?}, completed {}, ended by {:?}",
                    f.completed, f.ended_by
                ));
            }
        }
        // Stops and floods do not end a lockstep run; in real time a stopped program may
        // end it, but then it must say so.
        None if clock == ClockMode::Lockstep => {
            if code != Some(0) || !f.completed {
                return Err(format!(
                    "no fault here ends a lockstep run; exit {code:?}, completed {}, ended by {:?}",
                    f.completed, f.ended_by
                ));
            }
        }
        None => {
            if (code == Some(0)) != f.completed || !matches!(code, Some(0 | 1)) {
                return Err(format!(
                    "exit {code:?} with completed {}: they disagree",
                    f.completed
                ));
            }
        }
    }
    Ok(())
}

/// What the kernel's ENOSPC reads as.
const NO_SPACE: &str = "No space left on device";

/// `summary.json` exists, parses, says `completed` and why not; on a full disk it may be
/// missing if `teleop run`'s console names the disk and a file of the folder. No file is
/// left half-written (a `*.tmp` of an atomic write).
fn summary_check(dir: &Path, s: Option<&Value>, full: bool, console: &str) -> Outcome {
    let tmp: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|n| n.ends_with(".tmp"))
                .collect()
        })
        .unwrap_or_default();
    if !tmp.is_empty() {
        return Err(format!("half-written files left: {}", tmp.join(", ")));
    }
    let named = console
        .lines()
        .any(|l| l.contains(NO_SPACE) && l.contains(&*dir.to_string_lossy()));
    if s.is_none() && full && named {
        return Ok(());
    }
    let s = s.ok_or(if full {
        "summary.json missing, and teleop run's console names no file of the full disk"
    } else {
        "summary.json missing or not JSON"
    })?;
    match s["completed"].as_bool() {
        None => Err("summary.json has no completed".into()),
        Some(false) if s["reason"].as_str().is_none_or(str::is_empty) => {
            Err("summary.json: incomplete without a reason".into())
        }
        Some(_) => Ok(()),
    }
}

/// Every CSV of the folder parses to its end, each record as long as the header, and ends
/// on a newline.
fn csvs(dir: &Path) -> Outcome {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    names.sort();
    for path in names {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        let bytes = std::fs::read(&path).map_err(|e| format!("{name}: {e}"))?;
        if bytes.last().is_some_and(|b| *b != b'\n') {
            return Err(format!("{name} ends inside a row"));
        }
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        for (k, rec) in r.records().enumerate() {
            rec.map_err(|e| format!("{name}, record {}: {e}", k + 1))?;
        }
    }
    Ok(())
}

/// The arms' peak tip speed, the speed check and the finiteness check of their CSVs: every
/// number an arm logged (what it measured, held and applied) finite.
fn arms(dir: &Path) -> (f64, Outcome, Outcome) {
    let mut peak = 0.0f64;
    let mut finite = Ok(());
    for side in ["master", "slave"] {
        let Ok(mut r) = csv::Reader::from_path(dir.join(format!("{side}.csv"))) else {
            continue;
        };
        let header = r.headers().cloned().unwrap_or_default();
        let col = |n: &str| header.iter().position(|h| h == n);
        let (v1, v2) = (col("v1_m_s"), col("v2_m_s"));
        for rec in r.records().flatten() {
            if finite.is_ok() {
                if let Some((k, v)) = rec
                    .iter()
                    .enumerate()
                    .find(|(_, v)| v.parse::<f64>().is_ok_and(|x| !x.is_finite()))
                {
                    finite = Err(format!(
                        "{side}.csv: {} = {v} at step {}",
                        &header[k],
                        rec.get(0).unwrap_or("?")
                    ));
                }
            }
            let get = |c: Option<usize>| c.and_then(|c| rec.get(c)?.parse::<f64>().ok());
            if let (Some(a), Some(b)) = (get(v1), get(v2)) {
                peak = peak.max(a.hypot(b));
            }
        }
    }
    let speed = if peak <= SPEED_BOUND_M_S {
        Ok(())
    } else {
        Err(format!(
            "peak tip speed {peak:.3} m/s > {SPEED_BOUND_M_S} m/s"
        ))
    };
    (peak, speed, finite)
}

/// The relays of a run that died and were restarted (`teleop run` keeps what each wrote as
/// `channel.<n>.csv`): the rows each recorded per direction (master to slave, slave to
/// master), and how many samples of one direction may die with them.
struct DeadRelays {
    /// Relays that died and were restarted.
    restarts: usize,
    rows: Vec<[u64; 2]>,
    /// The copies they published, per direction (a first copy, and a duplicate's).
    copies: [u64; 2],
    bound_samples: u64,
}

/// Seconds a dead relay's restart and rejoining take, at most, beyond the delay it held:
/// measured 0.4-0.9 s on this 2-core VM (`teleop run` restarts it within 50 ms; the new
/// Zenoh session and its subscriptions take the rest), doubled.
const RESTART_S: f64 = 2.0;

fn dead_relays(dir: &Path) -> Result<DeadRelays, String> {
    let mut rows = Vec::new();
    let mut copies = [0u64; 2];
    // A relay killed again before it wrote a row leaves a log, not a CSV: the logs count the
    // restarts.
    let restarts = (1..=crate::run::MAX_RELAY_RESTARTS)
        .filter(|n| dir.join(format!("channel-emulator.{n}.log")).exists())
        .count();
    for n in 1..=crate::run::MAX_RELAY_RESTARTS {
        let path = dir.join(format!("channel.{n}.csv"));
        let Ok(mut r) = csv::Reader::from_path(&path) else {
            continue;
        };
        let mut per = [0u64; 2];
        for rec in r.records() {
            let rec = rec.map_err(|e| format!("channel.{n}.csv: {e}"))?;
            let k = usize::from(rec.get(0) == Some("slave_to_master"));
            per[k] += 1;
            // `published_unix_ns` (the first copy) and `duplicate_due_s` (a second).
            copies[k] += u64::from(rec.get(10).is_some_and(|v| !v.is_empty()))
                + u64::from(rec.get(7).is_some_and(|v| !v.is_empty()));
        }
        rows.push(per);
    }
    let text = std::fs::read_to_string(dir.join("scenario.toml")).unwrap_or_default();
    let bound_samples = match common::scenario::Scenario::from_toml_str(&text, &[]) {
        Ok(sc) => {
            let held_s = sc.tm.upper_bound_s().max(sc.ts.upper_bound_s()) + RESTART_S;
            (restarts as f64 * held_s / sc.dt_s).ceil() as u64
        }
        Err(_) => 0,
    };
    Ok(DeadRelays {
        restarts,
        rows,
        copies,
        bound_samples,
    })
}

fn count(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or(0)
}

/// Every sample accounted for, per direction, where each program counted it: the sender's
/// ticks are what it published and what its full queue dropped; the relay's fates add up to
/// what it received; it received no more than the sender published (and, when the run
/// completed, all of it); the receiver accepted no more than the relay published.
fn accounting(dir: &Path, completed: bool) -> Outcome {
    let dead = dead_relays(dir)?;
    let (Some(m), Some(s), Some(c)) = (
        read_json(&dir.join("master.json")),
        read_json(&dir.join("slave.json")),
        read_json(&dir.join("channel.json")),
    ) else {
        // A program killed writes no report: nothing of it to add up.
        return Ok(());
    };
    for (name, from, to) in [("master_to_slave", &m, &s), ("slave_to_master", &s, &m)] {
        let d = &c[name];
        // One sample a tick, tick 0 included, on a run that ran all its ticks.
        let handed = count(from, "published") + count(from, "send_overflow");
        let ticks = count(&from["timing"], "ticks");
        if from["completed"].as_bool() == Some(true) && handed != ticks + 1 {
            return Err(format!(
                "{name}: {ticks} ticks, but {handed} samples published or dropped at the queue"
            ));
        }
        let fates = [
            "delivered",
            "lost_random",
            "lost_outage",
            "lost_queue",
            "lost_trace",
            "corrupted",
            "in_flight",
        ]
        .iter()
        .map(|k| count(d, k))
        .sum::<u64>();
        let received = count(d, "samples");
        if fates != received {
            return Err(format!(
                "{name}: the relay's fates add up to {fates}, it received {received}"
            ));
        }
        // `published` is what the sender thread took; what its full queue refused is
        // `send_overflow`, counted apart, and never reaches the relay.
        let sent = count(from, "published");
        // What relays that died (and were restarted) recorded of this direction, and what
        // died with them: the samples they held and those sent while none was up.
        let recorded: u64 = dead
            .rows
            .iter()
            .map(|r| r[usize::from(name == "slave_to_master")])
            .sum();
        let with_dead = sent.saturating_sub(received + recorded);
        if dead.restarts > 0 {
            if received + recorded > sent || with_dead > dead.bound_samples {
                return Err(format!(
                    "{name}: published {sent}, {recorded} decided by the {} relay(s) that died, {received} received by the last: {with_dead} lost with the dead, more than the {} they could hold",
                    dead.restarts,
                    dead.bound_samples
                ));
            }
        } else if received > sent || (completed && received != sent) {
            return Err(format!(
                "{name}: the sender published {sent} ({} more dropped at its queue), the relay received {received}",
                count(from, "send_overflow")
            ));
        }
        let accepted = count(&to["inbox"], "accepted");
        let copies =
            count(d, "copies_published") + dead.copies[usize::from(name == "slave_to_master")];
        // A relay that died kept its last rows in memory (`RowFile`): what it published
        // then is counted in the bound of what died with it.
        let unrecorded = if dead.restarts == 0 {
            0
        } else {
            dead.bound_samples
        };
        if accepted > copies + unrecorded {
            return Err(format!(
                "{name}: the receiver accepted {accepted}, the relay published {copies} copies"
            ));
        }
    }
    Ok(())
}

/// A completed run in lockstep is its twin bit for bit whatever it suffered (no fault that
/// lets a lockstep run complete touches a sample's fate); in real time a run no stop touched
/// is its twin or within the tolerance, and one a stop touched is reported, not judged.
fn twin(clock: ClockMode, applied: &[&Fault], f: &Findings) -> Outcome {
    if !f.completed {
        return Ok(());
    }
    let touched = applied.iter().any(|x| {
        matches!(x.kind, Kind::Stop | Kind::Partition | Kind::Loss) || x.target == Target::Relay
    });
    let ok = match clock {
        ClockMode::Lockstep => f.verdict == "identical",
        ClockMode::Real if touched => true,
        ClockMode::Real => f.verdict == "identical" || f.verdict == "within-tolerance",
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "verdict {:?}, {:.3} mm from the twin",
            f.verdict,
            f.max_deviation_mm.unwrap_or(f64::NAN)
        ))
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    fn folder(name: &str, files: &[(&str, &str)]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("chaos-check-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (f, text) in files {
            std::fs::write(dir.join(f), text).unwrap();
        }
        dir
    }

    #[test]
    fn a_csv_cut_inside_a_row_or_short_a_field_is_named() {
        let ok = folder("ok", &[("a.csv", "x,y\n1,2\n"), ("empty.csv", "")]);
        assert_eq!(super::csvs(&ok), Ok(()));
        let cut = folder("cut", &[("a.csv", "x,y\n1,2\n3,")]);
        assert_eq!(super::csvs(&cut), Err("a.csv ends inside a row".into()));
        let short = folder("short", &[("b.csv", "x,y\n1,2\n3\n")]);
        assert!(super::csvs(&short)
            .unwrap_err()
            .starts_with("b.csv, record 2"));
    }

    #[test]
    fn a_sample_counted_nowhere_breaks_the_accounting() {
        let arm = |published: u64| {
            format!(
                r#"{{"completed": true, "timing": {{"ticks": 10}}, "published": {published}, "send_overflow": 0, "inbox": {{"accepted": 9}}}}"#
            )
        };
        let relay = |delivered: u64| {
            format!(
                r#"{{"master_to_slave": {{"samples": 11, "delivered": {delivered}, "in_flight": 1, "copies_published": 10}}, "slave_to_master": {{"samples": 11, "delivered": 10, "in_flight": 1, "copies_published": 10}}}}"#
            )
        };
        let good = folder(
            "acc-good",
            &[
                ("master.json", &arm(11)),
                ("slave.json", &arm(11)),
                ("channel.json", &relay(10)),
            ],
        );
        assert_eq!(super::accounting(&good, true), Ok(()));
        // The relay lost one without saying how.
        let lost = folder(
            "acc-lost",
            &[
                ("master.json", &arm(11)),
                ("slave.json", &arm(11)),
                ("channel.json", &relay(9)),
            ],
        );
        assert!(super::accounting(&lost, true)
            .unwrap_err()
            .contains("fates add up to 10"));
        // The master's sender dropped one without counting it.
        let dropped = folder(
            "acc-dropped",
            &[
                ("master.json", &arm(10)),
                ("slave.json", &arm(11)),
                ("channel.json", &relay(10)),
            ],
        );
        assert!(super::accounting(&dropped, true)
            .unwrap_err()
            .contains("10 ticks"));
    }
}
