//! What a campaign's run suffers, drawn from the seed: pure, so that the same seed draws the
//! same faults at the same ticks on any machine and in either clock.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha12Rng;
use std::fmt;

/// A kind of fault (`--faults`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, clap::ValueEnum)]
pub enum Kind {
    /// SIGKILL of the master or the slave.
    KillArm,
    /// SIGKILL of the channel emulator (in real time `teleop run` restarts it at once; in
    /// lockstep the run ends).
    KillRelay,
    /// SIGSTOP of any of the three programs for a drawn time, then SIGCONT.
    Stop,
    /// SIGTERM to `teleop run`.
    Term,
    /// A rogue Zenoh peer floods an arm's delayed input with garbage for a drawn time.
    Garbage,
    /// The run folder, a small tmpfs of its own, filled up: it stays full to the run's end.
    /// Needs root (the mount); not among the default kinds.
    DiskFull,
    /// One arm cut from the relay, both directions, for a drawn time (packet-filter rules on
    /// their TCP connections). Needs root; not among the default kinds.
    Partition,
    /// A drawn share (5-50 %) of the TCP segments between an arm and the relay dropped, both
    /// directions, for a drawn time (the packet filter's random match). Needs root; not among
    /// the default kinds.
    Loss,
}

impl Kind {
    /// The kinds `--faults` draws by default, in its order: those any user may inject.
    pub const ALL: [Kind; 5] = [
        Kind::KillArm,
        Kind::KillRelay,
        Kind::Stop,
        Kind::Term,
        Kind::Garbage,
    ];

    /// The name `--faults` and `campaign.csv` use.
    pub fn name(self) -> &'static str {
        match self {
            Kind::KillArm => "kill-arm",
            Kind::KillRelay => "kill-relay",
            Kind::Stop => "stop",
            Kind::Term => "term",
            Kind::Garbage => "garbage",
            Kind::DiskFull => "disk-full",
            Kind::Partition => "partition",
            Kind::Loss => "loss",
        }
    }

    /// The programs this kind may hit.
    fn targets(self) -> &'static [Target] {
        match self {
            Kind::KillArm | Kind::Garbage | Kind::Partition | Kind::Loss => {
                &[Target::Master, Target::Slave]
            }
            Kind::KillRelay => &[Target::Relay],
            Kind::Stop => &[Target::Master, Target::Slave, Target::Relay],
            Kind::Term | Kind::DiskFull => &[Target::Run],
        }
    }

    /// The drawn duration's range, s: how long a stop or a flood lasts (zero: the fault is
    /// an instant).
    fn duration_range_s(self) -> (f64, f64) {
        match self {
            Kind::Stop | Kind::Partition => (0.1, 2.0),
            Kind::Garbage | Kind::Loss => (0.5, 2.0),
            Kind::KillArm | Kind::KillRelay | Kind::Term | Kind::DiskFull => (0.0, 0.0),
        }
    }
}

/// The program a fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Target {
    /// The master program.
    Master,
    /// The slave program.
    Slave,
    /// The channel emulator.
    Relay,
    /// `teleop run`, the supervisor of the three.
    Run,
}

impl Target {
    /// The program's role: its hidden subcommand, and the name its pause seam answers to.
    pub fn role(self) -> &'static str {
        match self {
            Target::Master => "master",
            Target::Slave => "slave",
            Target::Relay => "channel-emulator",
            Target::Run => "run",
        }
    }
}

/// One fault of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What happens.
    pub kind: Kind,
    /// To which program.
    pub target: Target,
    /// At which tick of the run (`t = tick dt`).
    pub tick: u64,
    /// For how long, s (stops, floods, cuts; zero otherwise), to the ms.
    pub duration_s: f64,
    /// For `loss`, the share of segments dropped, to the percent (zero otherwise).
    pub loss: f64,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}@{}",
            self.kind.name(),
            self.target.role(),
            self.tick
        )?;
        if self.duration_s > 0.0 {
            write!(f, "+{:.3}s", self.duration_s)?;
        }
        if self.loss > 0.0 {
            write!(f, "~{:.0}%", self.loss * 100.0)?;
        }
        Ok(())
    }
}

/// The faults of run `run` of the campaign seeded `seed`: zero to three, drawn among `kinds`
/// at ticks between 10 % and 80 % of `steps`, in the order of their ticks. A pure function of
/// its arguments (ChaCha12, one stream per run).
pub fn draw(seed: u64, run: u64, kinds: &[Kind], steps: u64) -> Vec<Fault> {
    let mut rng = ChaCha12Rng::seed_from_u64(seed);
    rng.set_stream(run);
    let mut uniform = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    if kinds.is_empty() {
        return Vec::new();
    }
    let n = (uniform() * 4.0) as usize;
    let mut faults: Vec<Fault> = (0..n.min(3))
        .map(|_| {
            let kind = kinds[((uniform() * kinds.len() as f64) as usize).min(kinds.len() - 1)];
            let targets = kind.targets();
            let target =
                targets[((uniform() * targets.len() as f64) as usize).min(targets.len() - 1)];
            let tick = ((0.1 + 0.7 * uniform()) * steps as f64) as u64;
            let (lo, hi) = kind.duration_range_s();
            let duration_s = ((lo + (hi - lo) * uniform()) * 1e3).round() / 1e3;
            // Drawn for `loss` alone: the other kinds' draws stay what they were.
            let loss = if kind == Kind::Loss {
                ((0.05 + 0.45 * uniform()) * 100.0).round() / 100.0
            } else {
                0.0
            };
            Fault {
                kind,
                target,
                tick,
                duration_s,
                loss,
            }
        })
        .collect();
    faults.sort_by_key(|f| f.tick);
    faults
}

/// The faults of a run in `campaign.csv`'s column: `;`-separated, `none` for none.
pub fn describe(faults: &[Fault]) -> String {
    if faults.is_empty() {
        return "none".into();
    }
    faults
        .iter()
        .map(|f| f.to_string())
        .collect::<Vec<_>>()
        .join(";")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_draws_the_same_faults_and_runs_differ() {
        let a: Vec<_> = (0..50).map(|r| draw(7, r, &Kind::ALL, 6000)).collect();
        let b: Vec<_> = (0..50).map(|r| draw(7, r, &Kind::ALL, 6000)).collect();
        assert_eq!(a, b);
        let c: Vec<_> = (0..50).map(|r| draw(8, r, &Kind::ALL, 6000)).collect();
        assert_ne!(a, c);
        // Zero to three per run, each kind drawn, ticks inside the window and in order.
        let counts: Vec<usize> = a.iter().map(Vec::len).collect();
        for n in 0..=3 {
            assert!(counts.contains(&n), "{n} faults never drawn: {counts:?}");
        }
        for kind in Kind::ALL {
            assert!(a.iter().flatten().any(|f| f.kind == kind), "{kind:?}");
        }
        for run in &a {
            assert!(run.windows(2).all(|w| w[0].tick <= w[1].tick));
            for f in run {
                assert!((600..4800).contains(&f.tick), "{f}");
                assert!(f.kind.targets().contains(&f.target), "{f}");
            }
        }
    }

    #[test]
    fn only_the_kinds_asked_for_are_drawn() {
        for r in 0..100 {
            for f in draw(1, r, &[Kind::Stop], 1000) {
                assert_eq!(f.kind, Kind::Stop);
                assert!((0.1..=2.0).contains(&f.duration_s), "{f}");
            }
        }
        assert!(draw(1, 0, &[], 1000).is_empty());
    }

    #[test]
    fn a_fault_reads_as_kind_target_tick_and_duration() {
        let f = Fault {
            kind: Kind::Stop,
            target: Target::Relay,
            tick: 2500,
            duration_s: 0.25,
            loss: 0.0,
        };
        assert_eq!(f.to_string(), "stop:channel-emulator@2500+0.250s");
        let l = Fault {
            kind: Kind::Loss,
            target: Target::Slave,
            loss: 0.27,
            ..f
        };
        assert_eq!(l.to_string(), "loss:slave@2500+0.250s~27%");
        for r in 0..200 {
            for f in draw(3, r, &[Kind::Loss, Kind::Stop], 1000) {
                assert_eq!(f.kind == Kind::Loss, (0.05..=0.5).contains(&f.loss), "{f}");
            }
        }
        assert_eq!(describe(&[]), "none");
    }
}
