//! What the run's lasting processes (`teleop run`, the master, the slave) hold across the
//! relay's restarts (real time): sampled just before the relay is first killed, and again
//! once the last restart has settled, while the arms still run. A restart that leaks a file,
//! a thread or memory in any of them shows as growth.

use super::procs::{self, Holdings};
use std::time::{Duration, Instant};

/// How long after a relay's kill before what the others hold is sampled again: `teleop run`
/// restarts it within its 50 ms poll and the arms' Zenoh sessions reconnect within their
/// 100-200 ms retry period; a second leaves room for a stalled VM.
const SETTLE: Duration = Duration::from_millis(1000);

/// How often the settled state is sampled.
const EVERY: Duration = Duration::from_millis(100);

/// The resident memory a process may gain across restarts, KiB: measured 1.45-1.82 MiB across
/// one to three restarts (the new relay's shared-memory segment, Zenoh's buffers; seed 5's
/// kill-relay runs, docs/guide/chaos.md), a margin of two.
pub const RSS_MARGIN_KIB: u64 = 4096;

/// One sample: per lasting process, its role and what it held.
pub type Sample = Vec<(&'static str, Holdings)>;

/// What the lasting processes held across a run's relay restarts.
#[derive(Debug, Clone, Default)]
pub struct Across {
    /// Just before the relay was first killed.
    pub before: Sample,
    /// The last sample settled after the last kill, while all three still ran (`None`: the
    /// run ended first, or a process was gone).
    pub after: Option<Sample>,
    /// Relays killed.
    pub kills: usize,
}

impl Across {
    /// Growth of any resource of any process beyond what is allowed, said; `Ok` if none (or
    /// not measured: no relay killed, or none settled before the end).
    pub fn check(&self) -> Result<(), String> {
        let Some(after) = &self.after else {
            return Ok(());
        };
        let mut grew = Vec::new();
        for ((role, b), (_, a)) in self.before.iter().zip(after) {
            let n = self.kills;
            if a.plain_fds > b.plain_fds {
                grew.push(format!(
                    "{role}: {} files, pipes and event descriptors before the relay was killed, {} after {n} restart(s)",
                    b.plain_fds, a.plain_fds
                ));
            }
            if a.stale_sockets > 0 {
                grew.push(format!(
                    "{role}: {} socket(s) whose other end has gone left open after {n} restart(s)",
                    a.stale_sockets
                ));
            }
            if a.own_threads > b.own_threads {
                grew.push(format!(
                    "{role}: {} threads of its own before, {} after {n} restart(s)",
                    b.own_threads, a.own_threads
                ));
            }
            if a.rss_kib > b.rss_kib + RSS_MARGIN_KIB {
                grew.push(format!(
                    "{role}: {} KiB resident before, {} after {n} restart(s)",
                    b.rss_kib, a.rss_kib
                ));
            }
        }
        if grew.is_empty() {
            Ok(())
        } else {
            Err(grew.join("; "))
        }
    }

    /// The largest growth of each resource over the lasting processes (plain fds, threads of
    /// their own, KiB), when measured; Zenoh's pools' threads in [`Across::pool_growth`].
    pub fn growth(&self) -> Option<(i64, i64, i64)> {
        let after = self.after.as_ref()?;
        let d = |f: fn(&Holdings) -> i64| {
            self.before
                .iter()
                .zip(after)
                .map(|((_, b), (_, a))| f(a) - f(b))
                .max()
                .unwrap_or(0)
        };
        Some((
            d(|h| h.plain_fds as i64),
            d(|h| h.own_threads as i64),
            d(|h| h.rss_kib as i64),
        ))
    }

    /// The largest growth of Zenoh's pools' threads over the lasting processes (reported, not
    /// judged: see [`Holdings::own_threads`]).
    pub fn pool_growth(&self) -> Option<i64> {
        let after = self.after.as_ref()?;
        self.before
            .iter()
            .zip(after)
            .map(|((_, b), (_, a))| {
                (a.threads - a.own_threads) as i64 - (b.threads - b.own_threads) as i64
            })
            .max()
    }
}

/// Samples what the lasting processes hold, as the injector sees them.
#[derive(Debug)]
pub struct Gauge {
    across: Option<Across>,
    last_kill: Option<Instant>,
    last_sample: Option<Instant>,
    /// Past this the arms may be winding down (writing their reports): no more samples.
    until: Instant,
}

fn sample(pids: &[(&'static str, Option<i32>)]) -> Option<Sample> {
    pids.iter()
        .map(|(role, pid)| Some((*role, procs::holdings((*pid)?)?)))
        .collect()
}

impl Gauge {
    /// A gauge for a run started at `started` whose arms run at least `duration`.
    pub fn new(started: Instant, duration: Duration) -> Gauge {
        Gauge {
            across: None,
            last_kill: None,
            last_sample: None,
            until: started + duration,
        }
    }

    /// The relay is about to be killed; `pids` are the lasting processes'.
    pub fn relay_killed(&mut self, pids: &[(&'static str, Option<i32>)]) {
        if self.across.is_none() {
            let Some(before) = sample(pids) else {
                return;
            };
            self.across = Some(Across {
                before,
                ..Across::default()
            });
        }
        if let Some(a) = &mut self.across {
            a.kills += 1;
            a.after = None;
        }
        self.last_kill = Some(Instant::now());
    }

    /// A kill has settled and a sample is due (cheap: the injector asks at every poll).
    pub fn due(&self) -> bool {
        let now = Instant::now();
        self.across.is_some()
            && self.last_kill.is_some_and(|k| now - k >= SETTLE)
            && self.last_sample.is_none_or(|t| now - t >= EVERY)
            && now <= self.until
    }

    /// Sample what the lasting processes hold, if a relay runs (`relay_up`).
    pub fn record(&mut self, pids: &[(&'static str, Option<i32>)], relay_up: bool) {
        self.last_sample = Some(Instant::now());
        if let (Some(a), true) = (&mut self.across, relay_up) {
            if let Some(s) = sample(pids) {
                a.after = Some(s);
            }
        }
    }

    pub fn finish(self) -> Option<Across> {
        self.across
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(plain_fds: usize, own_threads: usize, rss_kib: u64) -> Holdings {
        Holdings {
            fds: plain_fds + 6,
            plain_fds,
            stale_sockets: 0,
            threads: own_threads + 8,
            own_threads,
            rss_kib,
        }
    }

    #[test]
    fn growth_of_a_file_a_thread_or_memory_beyond_the_margin_is_named() {
        let before = vec![("run", h(10, 4, 20_000)), ("master", h(30, 20, 40_000))];
        let mut a = Across {
            before: before.clone(),
            after: Some(before.clone()),
            kills: 2,
        };
        assert_eq!(a.check(), Ok(()));
        assert_eq!(a.growth(), Some((0, 0, 0)));
        a.after = Some(vec![
            ("run", h(11, 4, 20_000 + RSS_MARGIN_KIB)),
            ("master", h(29, 21, 40_000)),
        ]);
        let e = a.check().unwrap_err();
        assert!(
            e.contains("run: 10 files, pipes and event descriptors before"),
            "{e}"
        );
        assert!(e.contains("11 after 2 restart"), "{e}");
        assert!(
            e.contains("master: 20 threads of its own before, 21 after"),
            "{e}"
        );
        assert!(!e.contains("KiB"), "within the margin: {e}");
        assert_eq!(a.growth(), Some((1, 1, RSS_MARGIN_KIB as i64)));
        assert_eq!(a.pool_growth(), Some(0));
        // Zenoh's pools growing is reported, not a failure.
        a.after = Some(vec![
            ("run", h(10, 4, 20_000)),
            (
                "master",
                Holdings {
                    threads: 30,
                    ..h(30, 20, 40_000)
                },
            ),
        ]);
        assert_eq!(a.check(), Ok(()));
        assert_eq!(a.pool_growth(), Some(2));
        a.after = Some(vec![
            ("run", h(10, 4, 20_001 + RSS_MARGIN_KIB)),
            ("master", h(30, 20, 40_000)),
        ]);
        assert!(a.check().unwrap_err().contains("KiB resident"));
        a.after = Some(vec![
            ("run", h(10, 4, 20_000)),
            (
                "master",
                Holdings {
                    stale_sockets: 1,
                    fds: 99,
                    ..h(30, 20, 40_000)
                },
            ),
        ]);
        let e = a.check().unwrap_err();
        assert!(
            e.starts_with("master: 1 socket(s) whose other end has gone"),
            "{e}"
        );
        a.after = None;
        assert_eq!(a.check(), Ok(()), "not measured is not a failure");
        assert_eq!(a.growth(), None);
    }
}
