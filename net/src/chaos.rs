//! The fault campaign's seam (`teleop chaos`): a program told by `TELEOP_CHAOS_PAUSE` to pause
//! at one of its ticks stops itself there with a real `SIGSTOP`, so that the campaign's fault
//! (a `SIGKILL`, or a `SIGCONT` after a drawn time) lands at that tick, in lockstep as in real
//! time, rather than at whatever tick a wall-clock instant happens to hit.
//!
//! The variable is a comma list of `<role>@<tick>` (`master@2500,slave@100`); the arms read
//! it (a fault on the relay is marked by the master's tick). Unset, or naming another role,
//! nothing happens: the check is a look into a short list per tick. A malformed value is
//! ignored with a warning rather than refused, so that a stray variable cannot stop a run.

/// The environment variable the campaign sets for the program it pauses.
pub const PAUSE_VAR: &str = "TELEOP_CHAOS_PAUSE";

/// The ticks at which the program `role` pauses itself (none unless the campaign asked).
pub fn pause_ticks(role: &str) -> Vec<u64> {
    let Ok(value) = std::env::var(PAUSE_VAR) else {
        return Vec::new();
    };
    let mut ticks = Vec::new();
    for item in value.split(',').filter(|i| !i.trim().is_empty()) {
        match parse(item.trim()) {
            Some((r, tick)) if r == role => ticks.push(tick),
            Some(_) => {}
            None => tracing::warn!("{PAUSE_VAR}: {item:?} is not <role>@<tick>: ignored"),
        }
    }
    ticks
}

fn parse(value: &str) -> Option<(&str, u64)> {
    let (role, tick) = value.split_once('@')?;
    Some((role, tick.trim().parse().ok()?))
}

/// Stop this process (`SIGSTOP` to itself) until someone sends `SIGCONT`, or kills it.
pub fn pause_here(role: &str, tick: u64) {
    tracing::info!("{role}: pausing at tick {tick} for the fault campaign ({PAUSE_VAR})");
    // SAFETY: raise(3) with a valid signal number; SIGSTOP cannot be caught.
    unsafe {
        libc::raise(libc::SIGSTOP);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_variable_names_a_role_and_a_tick() {
        assert_eq!(super::parse("master@2500"), Some(("master", 2500)));
        assert_eq!(super::parse("master"), None);
        assert_eq!(super::parse("master@-1"), None);
        assert_eq!(super::parse("slave@x"), None);
    }
}
