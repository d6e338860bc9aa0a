//! A person's hand on the master: the impedance operator's target set from outside while the
//! run goes (`[operator] kind = "live"`), and the same session replayed (`kind = "recorded"`).
//!
//! The hand is the impedance model of [`crate::operator::Operator::Impedance`] with a still
//! target; what a person does is move that target. Inputs reach the master's process (never
//! the delayed channel) and go through the [`Shaper`], which turns them into one target per
//! tick: a target is clamped to the workspace (a disc of `reach_m` around the base, counted),
//! a clicked point is approached at `rate_m_s` (the documented rate limit), a velocity moves
//! the target while commands keep coming and stops `hold_s` after the last; a push (a haptic
//! device's measured force) puts the target where the impedance hand pushes the handle with
//! exactly that force at that tick ([`crate::tick::ArmLoop::hand_target_pushing`]), while
//! commands keep coming, and leaves it there `hold_s` after the last. The master applies
//! the shaper's target at the tick it is computed for and records `(tick, target)` whenever it
//! changes; that list is the session: a `recorded` scenario applies the same targets at the
//! same ticks ([`Recording`]), so the replay is the same run, bit for bit.

use crate::Vec2;
use std::sync::Arc;

/// The limits of a live hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandConfig {
    /// The target before any input, and where a re-centre puts it, m.
    pub start_m: Vec2,
    /// Targets farther than this from the base are pulled back onto the circle, m.
    pub reach_m: f64,
    /// The speed at which the target moves to a clicked point, m/s.
    pub rate_m_s: f64,
    /// A velocity command lasts this long after the last one, s.
    pub hold_s: f64,
    /// An arrow key moves the target this far (the keyboard), m.
    pub step_m: f64,
}

/// One input from a person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandInput {
    /// Put the target here (`/operator/target`, the keyboard's arrows), m.
    Target(Vec2),
    /// Move the target here at the rate limit (`/clicked_point`), m.
    Point(Vec2),
    /// Move the target at this velocity while commands keep coming (`/cmd_vel`), m/s.
    Velocity(Vec2),
    /// The hand pushes the handle with this force while commands keep coming
    /// (`/operator/wrench`, a haptic device's driver), N.
    Push(Vec2),
    /// Back to the start (the keyboard's space).
    Recenter,
}

/// Inputs turned into one target per tick.
#[derive(Debug, Clone)]
pub struct Shaper {
    config: HandConfig,
    target: Vec2,
    goal: Option<Vec2>,
    velocity: Vec2,
    velocity_until_s: f64,
    push: Vec2,
    push_until_s: f64,
    /// Targets pulled back onto the workspace.
    pub clamped: u64,
}

impl Shaper {
    /// At the start.
    pub fn new(config: HandConfig) -> Shaper {
        Shaper {
            target: config.start_m,
            config,
            goal: None,
            velocity: Vec2::zeros(),
            velocity_until_s: f64::NEG_INFINITY,
            push: Vec2::zeros(),
            push_until_s: f64::NEG_INFINITY,
            clamped: 0,
        }
    }

    /// The target now.
    pub fn target(&self) -> Vec2 {
        self.target
    }

    fn clamp(&mut self, p: Vec2) -> Vec2 {
        let r = p.norm();
        if r > self.config.reach_m {
            self.clamped += 1;
            p * (self.config.reach_m / r)
        } else {
            p
        }
    }

    /// Take an input that arrived before the tick at `t_s`.
    pub fn input(&mut self, input: HandInput, t_s: f64) {
        match input {
            HandInput::Target(p) => {
                self.target = self.clamp(p);
                self.goal = None;
            }
            HandInput::Point(p) => self.goal = Some(self.clamp(p)),
            HandInput::Velocity(v) => {
                self.velocity = v;
                self.velocity_until_s = t_s + self.config.hold_s;
                self.goal = None;
            }
            HandInput::Push(f) => {
                self.push = f;
                self.push_until_s = t_s + self.config.hold_s;
                self.goal = None;
                self.velocity_until_s = f64::NEG_INFINITY;
            }
            HandInput::Recenter => {
                self.target = self.config.start_m;
                self.goal = None;
                self.velocity_until_s = f64::NEG_INFINITY;
                self.push_until_s = f64::NEG_INFINITY;
            }
        }
    }

    /// The force the hand pushes with at the tick at `t_s`, N, if a push is on.
    pub fn pushing(&self, t_s: f64) -> Option<Vec2> {
        (t_s < self.push_until_s).then_some(self.push)
    }

    /// Put the target at `p` (clamped onto the workspace, counted): the target a push asked
    /// for at this tick, which stays when the push ends.
    pub fn hold_at(&mut self, p: Vec2) -> Vec2 {
        self.target = self.clamp(p);
        self.target
    }

    /// The target for the tick at `t_s`, a tick of `dt_s` after the last.
    pub fn tick(&mut self, t_s: f64, dt_s: f64) -> Vec2 {
        if let Some(goal) = self.goal {
            let to = goal - self.target;
            let step = self.config.rate_m_s * dt_s;
            if to.norm() <= step {
                self.target = goal;
                self.goal = None;
            } else {
                self.target += to * (step / to.norm());
            }
        }
        if t_s < self.velocity_until_s {
            let p = self.target + self.velocity * dt_s;
            self.target = self.clamp(p);
        }
        self.target
    }
}

/// A session: the ticks at which the target changed and the target from then on, in tick
/// order.
pub type Recording = Arc<[(u64, Vec2)]>;

/// Where the operator's target comes from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Hand {
    /// The operator model of `[operator]` alone (every kind but `live` and `recorded`).
    #[default]
    Model,
    /// A person, while the run goes.
    Live(HandConfig),
    /// A session replayed.
    Recorded(Recording),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> HandConfig {
        HandConfig {
            start_m: Vec2::new(0.5, 0.4),
            reach_m: 0.85,
            rate_m_s: 0.5,
            hold_s: 0.3,
            step_m: 0.01,
        }
    }

    #[test]
    fn a_target_is_clamped_onto_the_workspace_and_counted() {
        let mut s = Shaper::new(config());
        s.input(HandInput::Target(Vec2::new(3.0, 4.0)), 0.0);
        assert!((s.tick(0.001, 0.001) - Vec2::new(0.51, 0.68)).norm() < 1e-12);
        assert_eq!(s.clamped, 1);
        s.input(HandInput::Target(Vec2::new(0.1, 0.2)), 0.002);
        assert_eq!(s.tick(0.002, 0.001), Vec2::new(0.1, 0.2));
        assert_eq!(s.clamped, 1);
    }

    #[test]
    fn a_clicked_point_is_approached_at_the_rate_limit() {
        let mut s = Shaper::new(config());
        s.input(HandInput::Point(Vec2::new(0.5, 0.2)), 0.0);
        // 0.2 m at 0.5 m/s: 400 ticks of 1 ms, 0.5 mm each.
        assert!((s.tick(0.001, 0.001)[1] - 0.3995).abs() < 1e-12);
        for i in 2..=400 {
            s.tick(i as f64 * 1e-3, 1e-3);
        }
        assert!((s.target()[1] - 0.2).abs() < 1e-9, "{}", s.target());
        assert_eq!(s.tick(0.4, 1e-3), Vec2::new(0.5, 0.2));
    }

    #[test]
    fn a_velocity_moves_the_target_while_commands_come_and_stops_after_hold_s() {
        let mut s = Shaper::new(config());
        s.input(HandInput::Velocity(Vec2::new(0.1, 0.0)), 0.0);
        for i in 1..=1000 {
            s.tick(i as f64 * 1e-3, 1e-3);
        }
        // Moving for the first 0.3 s only: 0.03 m.
        assert!((s.target()[0] - 0.53).abs() < 2e-4, "{}", s.target());
        s.input(HandInput::Recenter, 1.0);
        assert_eq!(s.tick(1.001, 1e-3), config().start_m);
    }

    #[test]
    fn a_push_lasts_hold_s_after_the_last_and_its_target_stays() {
        let mut s = Shaper::new(config());
        s.input(HandInput::Push(Vec2::new(5.0, 0.0)), 0.0);
        assert_eq!(s.pushing(0.299), Some(Vec2::new(5.0, 0.0)));
        assert_eq!(s.pushing(0.3), None);
        assert_eq!(s.hold_at(Vec2::new(0.6, 0.4)), Vec2::new(0.6, 0.4));
        assert_eq!(s.tick(0.301, 1e-3), Vec2::new(0.6, 0.4));
        assert!((s.hold_at(Vec2::new(3.0, 4.0)) - Vec2::new(0.51, 0.68)).norm() < 1e-12);
        assert_eq!(s.clamped, 1);
    }
}
