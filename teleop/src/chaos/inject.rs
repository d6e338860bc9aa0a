//! One run of a campaign: `teleop run` started as a child with the faults' pauses in its
//! environment (`net::chaos`), and each fault applied with a real signal when the program
//! that marks its tick has stopped itself there.
//!
//! Who marks a fault's tick: the arm it hits; for the relay and for `term`, the master (the
//! relay has no tick of its own). A marker that is not the fault's target is let go at once:
//! a pause of a few hundred microseconds, in real time the polling's latency.
//!
//! In lockstep the faults are applied in the order of their ticks (the master's first at a
//! tie), whichever arm stops first: an arm can run up to a delay ahead of the other, and
//! what a run suffers must not depend on which got there first. An arm stopped at a later
//! tick waits, stopped, for the earlier fault; that cannot deadlock, since the other arm needs
//! only samples from ticks before the stopped one's, up to its own tick less the least delay.
//! In real time they are applied as their markers stop: waiting would lengthen a stop.

use super::gauge::Gauge;
use super::plan::{Fault, Kind, Target};
use super::procs;
use runfolder::ClockMode;
use std::ffi::OsString;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What a run is.
pub struct RunPlan<'a> {
    /// This executable.
    pub exe: &'a Path,
    /// `teleop run`'s scenario flags (`--scenario`, `--set`).
    pub scenario_args: &'a [OsString],
    pub clock: ClockMode,
    /// The run folder.
    pub dir: PathBuf,
    /// `teleop run`'s own output.
    pub log: PathBuf,
    pub session: String,
    pub port: u16,
    pub faults: Vec<Fault>,
    /// Longer than this and the run is hung: killed, and said so.
    pub timeout: Duration,
    /// The scenario's duration: the arms run at least this long.
    pub duration: Duration,
    /// The campaign's Ctrl-C: `teleop run` is told to stop, and the run is not judged.
    pub stop: &'a net::node::StopFlag,
}

/// What became of a run's processes and faults.
#[derive(Debug, Default)]
pub struct Ran {
    /// `teleop run`'s exit code (`None`: killed by a signal, or hung).
    pub exit_code: Option<i32>,
    /// It outlived the timeout and was killed.
    pub hung: bool,
    /// Per fault, in the plan's order: `None` applied, `Some(why not)`.
    pub not_applied: Vec<Option<String>>,
    /// Processes naming the run folder still alive 3 s after `teleop run` ended (killed then).
    pub left_behind: Vec<String>,
    /// Garbage payloads the rogue put.
    pub garbage_sent: u64,
    /// TCP segments the partitions and losses dropped (the packet filter's counts).
    pub segments_dropped: u64,
    /// What `teleop run` and the arms held across the relay's restarts (real time).
    pub across: Option<super::gauge::Across>,
    /// The campaign was interrupted during this run.
    pub interrupted: bool,
    pub wall_s: f64,
}

/// The program that stops itself at `f`'s tick.
fn marker(f: &Fault) -> Target {
    match f.target {
        Target::Relay | Target::Run => Target::Master,
        arm => arm,
    }
}

/// The pause list `net::chaos` reads: each marker at each of its ticks, once.
pub fn pause_variable(faults: &[Fault]) -> String {
    let mut items: Vec<String> = faults
        .iter()
        .map(|f| format!("{}@{}", marker(f).role(), f.tick))
        .collect();
    items.sort();
    items.dedup();
    items.join(",")
}

/// Start `teleop run`, apply the plan's faults, wait for it and for what it leaves behind.
pub fn run(plan: &RunPlan<'_>) -> anyhow::Result<Ran> {
    let log = std::fs::File::create(&plan.log)?;
    let disk = plan
        .faults
        .iter()
        .any(|f| f.kind == Kind::DiskFull)
        .then(|| super::disk::Tmpfs::mount(&plan.dir))
        .transpose()?;
    let started = Instant::now();
    let mut child = Command::new(plan.exe)
        .arg("run")
        .args(plan.scenario_args)
        .args(["--no-plots", "--clock", plan.clock.name()])
        .args(["--port", &plan.port.to_string(), "--session", &plan.session])
        .arg("--out")
        .arg(&plan.dir)
        .env(net::chaos::PAUSE_VAR, pause_variable(&plan.faults))
        // A process group of its own: the terminal's Ctrl-C reaches the campaign, which stops
        // its runs; and a program held stopped is never in an orphaned group, which the
        // kernel would hang up (SIGHUP) if the campaign's shell went away.
        .process_group(0)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()?;
    let run_pid = child.id() as i32;
    let rogue = plan
        .faults
        .iter()
        .any(|f| f.kind == Kind::Garbage)
        .then(|| Rogue::start(plan.port, &plan.session));
    let mut ran = Ran {
        not_applied: vec![None; plan.faults.len()],
        ..Ran::default()
    };
    let mut injector = Injector {
        plan,
        run_pid,
        held: Vec::new(),
        done: vec![false; plan.faults.len()],
        seen: Default::default(),
        ended_by: None,
        gauge: Gauge::new(started, plan.duration),
        disk: disk.as_ref(),
        cuts: Vec::new(),
        cuts_made: 0,
    };
    loop {
        if let Some(status) = child.try_wait()? {
            ran.exit_code = status.code();
            break;
        }
        if plan.stop.raised() && !ran.interrupted {
            ran.interrupted = true;
            procs::signal(run_pid, libc::SIGTERM);
        }
        if started.elapsed() > plan.timeout {
            ran.hung = true;
            for p in procs::children(run_pid) {
                procs::signal(p.pid, libc::SIGKILL);
            }
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        injector.step(&mut ran, rogue.as_ref());
        if injector.gauge.due() {
            let relay_up = injector.pid_of(Target::Relay).is_some();
            let lasting = injector.lasting();
            injector.gauge.record(&lasting, relay_up);
        }
        std::thread::sleep(Duration::from_micros(300));
    }
    for k in 0..plan.faults.len() {
        if !injector.done[k] {
            ran.not_applied[k] = Some(match injector.ended_by {
                Some(e) => format!("after {e} ended the run"),
                None => "the run ended first".into(),
            });
        }
    }
    // Whatever is still held stopped must not outlive the run stopped, nor a cut the run.
    for (pid, _) in injector.held.drain(..) {
        procs::signal(pid, libc::SIGCONT);
    }
    for (cut, _) in injector.cuts.drain(..) {
        match cut.mend() {
            Ok(n) => ran.segments_dropped += n,
            Err(e) => ran.left_behind.push(format!("{e:#}")),
        }
    }
    ran.left_behind
        .extend(super::cut::rules_left(&plan.session));
    if let Some(r) = rogue {
        ran.garbage_sent = r.finish();
    }
    ran.across = injector.gauge.finish();
    ran.left_behind = reap(&plan.dir);
    if let Some(d) = disk {
        if let Err(e) = d.finish() {
            ran.left_behind.push(format!("{e:#}"));
        }
    }
    ran.wall_s = started.elapsed().as_secs_f64();
    Ok(ran)
}

/// Wait up to 3 s for every process naming `dir` to end; kill and name those that do not.
fn reap(dir: &Path) -> Vec<String> {
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let left = procs::naming(dir);
        if left.is_empty() {
            return Vec::new();
        }
        if Instant::now() > deadline {
            for p in &left {
                procs::signal(p.pid, libc::SIGCONT);
                procs::signal(p.pid, libc::SIGKILL);
            }
            return left
                .iter()
                .map(|p| p.args.get(1).cloned().unwrap_or_else(|| p.pid.to_string()))
                .collect();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

struct Injector<'a> {
    plan: &'a RunPlan<'a>,
    run_pid: i32,
    /// Processes held stopped, and when to let them go.
    held: Vec<(i32, Instant)>,
    /// Per fault: applied, or given up.
    done: Vec<bool>,
    /// The markers seen running (one not seen yet has not started; one seen and gone ended).
    seen: std::collections::HashSet<Target>,
    /// The fault that ended the run, once applied: none after it is (so that what a run
    /// suffered does not depend on how fast its end spreads).
    ended_by: Option<Fault>,
    gauge: Gauge,
    /// The run folder's own tmpfs, for `disk-full`.
    disk: Option<&'a super::disk::Tmpfs>,
    /// Partitions in force, and when to mend them.
    cuts: Vec<(super::cut::Cut, Instant)>,
    cuts_made: usize,
}

impl Injector<'_> {
    /// The processes a relay's restart must leave as they were.
    fn lasting(&self) -> [(&'static str, Option<i32>); 3] {
        [
            ("run", Some(self.run_pid)),
            ("master", self.pid_of(Target::Master)),
            ("slave", self.pid_of(Target::Slave)),
        ]
    }

    fn pid_of(&self, t: Target) -> Option<i32> {
        match t {
            Target::Run => Some(self.run_pid),
            _ => procs::child_in_role(self.run_pid, t.role()).map(|p| p.pid),
        }
    }

    fn step(&mut self, ran: &mut Ran, rogue: Option<&Rogue>) {
        let now = Instant::now();
        self.held.retain(|(pid, until)| {
            let keep = now < *until;
            if !keep {
                procs::signal(*pid, libc::SIGCONT);
            }
            keep
        });
        while let Some(k) = self.cuts.iter().position(|(_, until)| now >= *until) {
            let (cut, _) = self.cuts.swap_remove(k);
            match cut.mend() {
                Ok(n) => ran.segments_dropped += n,
                Err(e) => ran.left_behind.push(format!("{e:#}")),
            }
        }
        let faults = &self.plan.faults;
        // Lockstep: only the earliest fault's marker may go (the faults are in tick order,
        // the master's first at a tie).
        let first = (0..faults.len())
            .filter(|&k| !self.done[k])
            .min_by_key(|&k| (faults[k].tick, marker(&faults[k]) != Target::Master))
            .map(|k| marker(&faults[k]));
        for m in [Target::Master, Target::Slave] {
            if self.plan.clock == ClockMode::Lockstep && first.is_some_and(|f| f != m) {
                continue;
            }
            // This marker's next tick: its earliest fault not yet applied.
            let Some(tick) = (0..faults.len())
                .filter(|&k| !self.done[k] && marker(&faults[k]) == m)
                .map(|k| faults[k].tick)
                .min()
            else {
                continue;
            };
            let Some(mpid) = self.pid_of(m) else {
                if self.seen.contains(&m) {
                    // Gone before it reached its tick (a fault before ended the run).
                    for k in 0..faults.len() {
                        if !self.done[k] && marker(&faults[k]) == m {
                            ran.not_applied[k] = Some(self.why_not(m));
                            self.done[k] = true;
                        }
                    }
                }
                continue;
            };
            self.seen.insert(m);
            let stopped_here =
                procs::state(mpid) == Some('T') && !self.held.iter().any(|(pid, _)| *pid == mpid);
            if !stopped_here {
                continue;
            }
            for k in 0..faults.len() {
                if !self.done[k] && marker(&faults[k]) == m && faults[k].tick == tick {
                    ran.not_applied[k] = match self.ended_by {
                        Some(e) => Some(format!("after {e} ended the run")),
                        None => self.apply(&faults[k], mpid, rogue),
                    };
                    self.done[k] = true;
                }
            }
            if !self.held.iter().any(|(pid, _)| *pid == mpid) {
                procs::signal(mpid, libc::SIGCONT);
            }
        }
    }

    /// Why a fault whose marker `m` is gone was not applied.
    fn why_not(&self, m: Target) -> String {
        match self.ended_by {
            Some(e) => format!("after {e} ended the run"),
            None => format!("the {} had ended", m.role()),
        }
    }

    /// Apply `f`, its marker `mpid` stopped at its tick; `Some(why)` if it could not be.
    fn apply(&mut self, f: &Fault, mpid: i32, rogue: Option<&Rogue>) -> Option<String> {
        let Some(pid) = self.pid_of(f.target) else {
            return Some(self.why_not(f.target));
        };
        let hold = Duration::from_secs_f64(f.duration_s);
        match f.kind {
            Kind::KillArm => {
                procs::signal(pid, libc::SIGKILL);
                self.ended_by = Some(*f);
            }
            Kind::KillRelay => {
                if self.plan.clock == ClockMode::Real {
                    let lasting = self.lasting();
                    self.gauge.relay_killed(&lasting);
                }
                procs::signal(pid, libc::SIGKILL);
                // In real time `teleop run` restarts it and the run goes on.
                if self.plan.clock == ClockMode::Lockstep {
                    self.ended_by = Some(*f);
                }
            }
            Kind::Term => {
                procs::signal(pid, libc::SIGTERM);
                self.ended_by = Some(*f);
            }
            Kind::Partition | Kind::Loss => {
                let Some(relay) = self.pid_of(Target::Relay) else {
                    return Some(self.why_not(Target::Relay));
                };
                let share = (f.kind == Kind::Loss).then_some(f.loss);
                let n = self.cuts_made;
                match super::cut::Cut::between(pid, relay, &self.plan.session, n, share) {
                    Ok(cut) => {
                        self.cuts_made += 1;
                        self.cuts.push((cut, Instant::now() + hold));
                    }
                    Err(e) => return Some(format!("{e:#}")),
                }
            }
            Kind::DiskFull => {
                if let Some(d) = self.disk {
                    d.fill();
                }
                self.ended_by = Some(*f);
            }
            Kind::Stop => {
                if pid != mpid {
                    procs::signal(pid, libc::SIGSTOP);
                }
                self.held.push((pid, Instant::now() + hold));
            }
            Kind::Garbage => {
                let side = match f.target {
                    Target::Master => common::Side::Master,
                    _ => common::Side::Slave,
                };
                if let Some(r) = rogue {
                    r.flood(side, hold);
                }
            }
        }
        None
    }
}

/// A rogue Zenoh peer on the run's endpoint, opened at the run's start (a session's routes
/// take about half a second to settle) and told when to flood whom.
struct Rogue {
    tx: std::sync::mpsc::Sender<(common::Side, Duration)>,
    done: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<u64>,
}

impl Rogue {
    fn start(port: u16, session: &str) -> Rogue {
        let (tx, rx) = std::sync::mpsc::channel::<(common::Side, Duration)>();
        let done = Arc::new(AtomicBool::new(false));
        let (session, stop) = (session.to_string(), done.clone());
        let thread = std::thread::spawn(move || flood_thread(port, &session, rx, &stop));
        Rogue { tx, done, thread }
    }

    fn flood(&self, side: common::Side, d: Duration) {
        let _ = self.tx.send((side, d));
    }

    /// End the flood and say how many payloads it put.
    fn finish(self) -> u64 {
        self.done.store(true, Ordering::Release);
        drop(self.tx);
        self.thread.join().unwrap_or(0)
    }
}

fn flood_thread(
    port: u16,
    session: &str,
    rx: std::sync::mpsc::Receiver<(common::Side, Duration)>,
    done: &AtomicBool,
) -> u64 {
    use zenoh::Wait;
    // A peer of Zenoh's defaults, listening too (as a stranger's would): the arms, which
    // listen on nothing, then connect to it through the relay's gossip, and its puts reach
    // them directly (a peer does not route for other peers).
    let mut config = zenoh::Config::default();
    let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
    for (key, value) in [
        ("mode", "\"peer\""),
        ("scouting/multicast/enabled", "false"),
        ("connect/endpoints", endpoint.as_str()),
        // The relay may not listen yet: retry as the programs do.
        (
            "connect/retry",
            r#"{"period_init_ms": 100, "period_max_ms": 200, "period_increase_factor": 1.5}"#,
        ),
    ] {
        if config.insert_json5(key, value).is_err() {
            return 0;
        }
    }
    let Ok(z) = zenoh::open(config).wait() else {
        return 0;
    };
    let Ok(keys) = net::session::Keys::new(session) else {
        return 0;
    };
    let mut sent = 0u64;
    let mut rng: u64 = 0x9e37_79b9_7f4a_7c15;
    while let Ok((side, d)) = rx.recv() {
        // The arm's input is the other arm's state, delayed.
        let key = keys.delayed(side.other());
        let until = Instant::now() + d;
        while Instant::now() < until && !done.load(Ordering::Acquire) {
            for p in garbage(session, &mut rng) {
                if z.put(&key, p).wait().is_ok() {
                    sent += 1;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let _ = z.close().wait();
    sent
}

/// One round of garbage for an arm's delayed input: random bytes, a frame cut short, a
/// flipped bit, a NaN position, another session's sample.
fn garbage(session: &str, rng: &mut u64) -> Vec<Vec<u8>> {
    let mut next = || {
        *rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *rng >> 33
    };
    let sample = |session: &str, x: f64| {
        net::wire::encode(&net::wire::DeliveryMsg {
            state: net::wire::StateMsg {
                session: session.into(),
                seq: 1,
                t_send_s: 0.001,
                x_m: [x, x],
                ..Default::default()
            },
            due_s: 0.3,
        })
    };
    let valid = sample(session, 0.5);
    let mut flipped = valid.clone();
    let i = (next() as usize) % flipped.len();
    flipped[i] ^= 1 << (next() % 8);
    vec![
        (0..(next() % 64)).map(|_| next() as u8).collect(),
        valid[..valid.len() / 2].to_vec(),
        flipped,
        sample(session, f64::NAN),
        sample("someone-else", 0.1),
    ]
}

#[cfg(test)]
mod tests {
    use super::super::plan::{Fault, Kind, Target};

    #[test]
    fn each_fault_is_marked_by_the_program_that_has_its_tick() {
        let f = |kind, target, tick| Fault {
            kind,
            target,
            tick,
            duration_s: 0.5,
            loss: 0.0,
        };
        let faults = [
            f(Kind::Stop, Target::Relay, 300),
            f(Kind::KillArm, Target::Slave, 200),
            f(Kind::Term, Target::Run, 300),
            f(Kind::Garbage, Target::Slave, 200),
        ];
        assert_eq!(super::pause_variable(&faults), "master@300,slave@200");
        assert_eq!(super::pause_variable(&[]), "");
    }
}
