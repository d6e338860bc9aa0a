//! The clock seam: every reading of the wall clock and every sleep of the real-time programs
//! goes through [`Clock`], so that a virtual-time implementation can replace it (lockstep
//! reproduction of the offline run) without touching the loops.
//!
//! On one host (or in containers on one host) all programs share the system clock, which is
//! all the timing here needs. A multi-host run needs the hosts' clocks synchronised well below
//! the delay accuracy wanted (PTP for tens of microseconds, chrony/NTP for about a
//! millisecond), since due times are wall-clock instants computed on one host and met on
//! another.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Time source and sleeper of a real-time program.
pub trait Clock: Send + Sync {
    /// Now, ns since the Unix epoch.
    fn now_unix_ns(&self) -> u64;
    /// Return at or just after `deadline_unix_ns` (immediately if it has passed).
    fn sleep_until(&self, deadline_unix_ns: u64);
    /// Set up the calling thread for precise sleeps (called once by each sleeping thread).
    fn prepare_thread(&self) {}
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
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0)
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
