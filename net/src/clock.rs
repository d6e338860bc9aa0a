//! The clock seam: every reading of the clock and every wait of the arm loop goes through
//! [`Clock`], so the same loop runs in real time ([`SystemClock`]) or in virtual time
//! ([`Lockstep`]), where it reproduces the offline run exactly.
//!
//! An arm's tick `i` waits twice: [`Clock::sleep_until`] its deadline `epoch + i dt` before it
//! publishes, and [`Clock::await_inputs`] after, until every sample it must use at tick `i`
//! is in its inbox. In real time the first is the wall clock and the second returns at once
//! (what has arrived is what there is). In lockstep the first returns at once and the second
//! waits for the channel emulator's grant (conservative parallel discrete-event simulation:
//! the emulator grants each arm the ticks whose inputs it has already relayed, which runs
//! ahead of the other arm by the channel's lower delay bound).
//!
//! On one host (or in containers on one host) all programs share the system clock, which is
//! all the timing here needs. A multi-host run needs the hosts' clocks synchronised well below
//! the delay accuracy wanted (PTP for tens of microseconds, chrony/NTP for about a
//! millisecond), since due times are wall-clock instants computed on one host and met on
//! another.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The system's wall-clock time, ns since the Unix epoch.
pub fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Time source and sleeper of a real-time program.
pub trait Clock: Send + Sync {
    /// Now, ns since the Unix epoch.
    fn now_unix_ns(&self) -> u64;
    /// Return at or just after `deadline_unix_ns` (immediately if it has passed).
    fn sleep_until(&self, deadline_unix_ns: u64);
    /// Set up the calling thread for precise sleeps (called once by each sleeping thread).
    fn prepare_thread(&self) {}
    /// Return once the inputs of tick `tick` are known. Real time: at once.
    fn await_inputs(&self, _tick: u64) -> Result<(), Stalled> {
        Ok(())
    }
    /// Does this clock measure real time? (Lateness and delay errors mean nothing otherwise.)
    fn is_real(&self) -> bool {
        true
    }
    /// Monotonic wall-clock time, ns from an arbitrary origin: how long the loop's own work
    /// takes (its wall time, a flush's timeout), in virtual time too, where
    /// [`Clock::now_unix_ns`] stands still between ticks.
    fn elapsed_ns(&self) -> u64 {
        monotonic_ns()
    }
    /// Wait a little before trying a full queue again (lockstep, where nothing may be lost).
    fn back_off(&self, d: Duration) {
        std::thread::sleep(d)
    }
}

/// Nanoseconds on the process's monotonic clock (from its first reading).
pub fn monotonic_ns() -> u64 {
    static ORIGIN: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    ORIGIN
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_nanos() as u64
}

/// Lockstep: no grant came for a tick within the stall timeout, or a signal stopped the wait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stalled {
    /// The tick waited for.
    pub tick: u64,
    /// How long it waited, s.
    pub timeout_s: f64,
    /// A signal (SIGTERM, SIGINT) ended the wait, not the timeout.
    pub stopped: bool,
}

impl std::fmt::Display for Stalled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.stopped {
            write!(
                f,
                "stopped by a signal while waiting for the grant of tick {}",
                self.tick
            )
        } else {
            write!(
                f,
                "lockstep: no grant for tick {} within {} s (is the channel emulator or the other arm stopped?)",
                self.tick, self.timeout_s
            )
        }
    }
}

impl std::error::Error for Stalled {}

/// Virtual time for the lockstep mode. The arm's inbox hands it the emulator's grants
/// ([`Lockstep::grant`]); the loop's [`Clock::await_inputs`] waits for them. `now` is the
/// deadline of the current tick, so stamps are `epoch + t_i`.
#[derive(Debug)]
pub struct Lockstep {
    now_unix_ns: std::sync::atomic::AtomicU64,
    granted: std::sync::Mutex<u64>,
    wake: std::sync::Condvar,
    stall_timeout: Duration,
    /// A signal ends the wait for a grant (`teleop run` stopping its programs must not find
    /// one stuck until the stall timeout, then kill it mid-row).
    stop: std::sync::OnceLock<crate::node::StopFlag>,
}

impl Lockstep {
    /// A virtual clock at `epoch_unix_ns` (set later with [`Lockstep::set_now`] if unknown)
    /// that gives up waiting for a grant after `stall_timeout`.
    pub fn new(stall_timeout: Duration) -> Lockstep {
        Lockstep {
            now_unix_ns: std::sync::atomic::AtomicU64::new(0),
            granted: std::sync::Mutex::new(0),
            wake: std::sync::Condvar::new(),
            stall_timeout,
            stop: std::sync::OnceLock::new(),
        }
    }

    /// This clock, giving up waiting for a grant as soon as `stop` is raised.
    pub fn stopping_on(self, stop: crate::node::StopFlag) -> Lockstep {
        let _ = self.stop.set(stop);
        self
    }

    /// Set virtual now.
    pub fn set_now(&self, unix_ns: u64) {
        self.now_unix_ns
            .store(unix_ns, std::sync::atomic::Ordering::Relaxed);
    }

    /// The emulator grants ticks `0..ticks` (grants only ever grow).
    pub fn grant(&self, ticks: u64) {
        let mut g = self.granted.lock().unwrap_or_else(|p| p.into_inner());
        if ticks > *g {
            *g = ticks;
            self.wake.notify_all();
        }
    }

    /// Ticks granted so far.
    pub fn granted(&self) -> u64 {
        *self.granted.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Clock for Lockstep {
    fn now_unix_ns(&self) -> u64 {
        self.now_unix_ns.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Virtual time jumps to the deadline.
    fn sleep_until(&self, deadline_unix_ns: u64) {
        self.set_now(deadline_unix_ns);
    }

    fn await_inputs(&self, tick: u64) -> Result<(), Stalled> {
        let mut g = self.granted.lock().unwrap_or_else(|p| p.into_inner());
        let deadline = std::time::Instant::now() + self.stall_timeout;
        while *g <= tick {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let stopped = self.stop.get().is_some_and(|s| s.raised());
            if left.is_zero() || stopped {
                return Err(Stalled {
                    tick,
                    timeout_s: self.stall_timeout.as_secs_f64(),
                    stopped,
                });
            }
            // In slices, to see a signal.
            g = self
                .wake
                .wait_timeout(g, left.min(Duration::from_millis(50)))
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        Ok(())
    }

    fn is_real(&self) -> bool {
        false
    }
}

/// How [`SystemClock`] waits for a deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum SleepStrategy {
    /// `std::thread::sleep` with the kernel's default timer slack (50 us).
    Plain,
    /// `sleep` with the thread's timer slack lowered to 1 us.
    LowSlack,
    /// Low slack, sleeping until 100 us before the deadline, then spinning with yields.
    #[default]
    SleepSpin,
}

/// The system clock (`CLOCK_REALTIME` for stamps, which all programs on a host share).
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    strategy: SleepStrategy,
}

/// How long before a deadline [`SleepStrategy::SleepSpin`] stops sleeping, ns.
const SPIN_NS: u64 = 100_000;

impl SystemClock {
    /// A clock that sleeps with `strategy`. Lowering the timer slack is per thread: call
    /// [`Clock::prepare_thread`] on each thread that sleeps.
    pub fn new(strategy: SleepStrategy) -> Self {
        SystemClock { strategy }
    }
}

#[cfg(target_os = "linux")]
fn set_timer_slack_ns(ns: u64) {
    // SAFETY: prctl(PR_SET_TIMERSLACK) takes an integer argument and touches no memory.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0);
    }
}

#[cfg(not(target_os = "linux"))]
fn set_timer_slack_ns(_ns: u64) {}

impl Clock for SystemClock {
    /// Timer slack 1 us unless the strategy is `plain`.
    fn prepare_thread(&self) {
        if self.strategy != SleepStrategy::Plain {
            set_timer_slack_ns(1_000);
        }
    }

    fn now_unix_ns(&self) -> u64 {
        unix_now_ns()
    }

    fn sleep_until(&self, deadline_unix_ns: u64) {
        let spin = match self.strategy {
            SleepStrategy::SleepSpin => SPIN_NS,
            _ => 0,
        };
        let now = self.now_unix_ns();
        if deadline_unix_ns > now + spin {
            std::thread::sleep(Duration::from_nanos(deadline_unix_ns - now - spin));
        }
        while self.now_unix_ns() < deadline_unix_ns {
            if spin == 0 {
                // Woke early (rare): sleep the remainder rather than spin.
                let now = self.now_unix_ns();
                if deadline_unix_ns > now {
                    std::thread::sleep(Duration::from_nanos(deadline_unix_ns - now));
                }
            } else {
                std::thread::yield_now();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_waits_for_its_grant_and_gives_up_on_a_stall() {
        let c = std::sync::Arc::new(Lockstep::new(Duration::from_millis(300)));
        c.grant(3);
        assert_eq!(c.await_inputs(2), Ok(()));
        let granter = {
            let c = c.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(50));
                c.grant(5);
            })
        };
        assert_eq!(c.await_inputs(4), Ok(()));
        granter.join().unwrap();
        c.grant(1); // grants never shrink
        assert_eq!(c.granted(), 5);
        let e = c.await_inputs(5).unwrap_err();
        assert_eq!(e.tick, 5);
        c.sleep_until(42);
        assert_eq!(c.now_unix_ns(), 42);
        assert!(!c.is_real());
    }
}
