//! A scenario said in a line, for the status line of a run and the figures' titles: the setup
//! (the coupling law, the slave's gravity and how it is compensated) and the link (each
//! direction's delay, jitter and loss).

use super::Scenario;
use crate::channel::DirectionConfig;
use crate::delay::DelayProfile;

impl Scenario {
    /// `paper coupling, slave gravity adaptive-filtered (g = 5 m/s²)`.
    pub fn setup_description(&self) -> String {
        format!(
            "{} coupling, slave gravity {} (g = {} m/s²)",
            self.coupling.name(),
            self.slave.gravity_mode.name(),
            self.slave.arm.g_m_s2
        )
    }

    /// `0.45 s, 20 ms jitter, 0.1 % loss each way`, or each direction apart when they differ
    /// (`Tm 0.1-0.5 s, Ts 0.9-1.3 s`), and the scheduled outages if any.
    pub fn link_description(&self) -> String {
        let m = direction(&self.tm, &self.channel.master_to_slave);
        let s = direction(&self.ts, &self.channel.slave_to_master);
        let mut out = if m == s {
            format!("{m} each way")
        } else {
            format!("Tm {m}, Ts {s}")
        };
        match self.channel.outages.len() {
            0 => {}
            1 => out.push_str(", 1 outage"),
            n => out.push_str(&format!(", {n} outages")),
        }
        out
    }
}

fn direction(delay: &DelayProfile, c: &DirectionConfig) -> String {
    let (lo, hi) = (delay.lower_bound_s(), delay.upper_bound_s());
    let mut s = if hi - lo < 1e-9 {
        format!("{} s", round3(hi))
    } else {
        format!("{}-{} s", round3(lo), round3(hi))
    };
    if c.jitter_s > 0.0 {
        s.push_str(&format!(", {} ms jitter", round3(c.jitter_s * 1e3)));
    }
    if c.gilbert_elliott.is_some() {
        s.push_str(", bursty loss");
    } else if c.loss_probability > 0.0 {
        s.push_str(&format!(", {} % loss", round3(c.loss_probability * 100.0)));
    }
    s
}

/// Three decimals at most, without trailing zeros (`0.45`, `20`, `0.1`).
fn round3(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

#[cfg(test)]
mod tests {
    use super::super::{Scenario, PAPER_TOML, SESSION_TOML};

    #[test]
    fn the_paper_and_the_session_say_their_link_and_setup() {
        let paper = Scenario::from_toml_str(PAPER_TOML, &[]).unwrap();
        assert_eq!(paper.link_description(), "Tm 0.1-0.5 s, Ts 0.9-1.3 s");
        assert_eq!(
            paper.setup_description(),
            "paper coupling, slave gravity adaptive (g = 5 m/s²)"
        );
        let session = Scenario::from_toml_str(SESSION_TOML, &[]).unwrap();
        assert_eq!(
            session.link_description(),
            "0.45 s, 20 ms jitter, 0.1 % loss each way"
        );
        assert_eq!(
            session.setup_description(),
            "paper coupling, slave gravity adaptive-filtered (g = 5 m/s²)"
        );
    }
}
