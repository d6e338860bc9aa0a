//! One arm's tick, written once: the offline sampled model steps each side with [`ArmLoop`],
//! and so does each real-time process (`net::arm_node`), so "the offline model steps each
//! side exactly as a process does" holds by construction.
//!
//! Tick `i` at `t_i = i dt`:
//!
//! 1. [`ArmLoop::begin`]: the state of `t_i` is checked and its sample (position, velocity)
//!    is handed to the caller to publish;
//! 2. the caller releases what has arrived for `t_i` from its [`Receiver`];
//! 3. [`ArmLoop::finish`]: link supervision, the log row, the saturation count and the step
//!    to `t_{i+1}` (coupled, or decoupled while the link is lost in `damp` mode), all with the
//!    same remote position.
//!
//! The delivery rule: a sample due at `due` is used from the first tick `t_i >= due` on
//! ([`released_by`]), and the receiver holds the released sample with the highest sequence
//! number.

use crate::delay::DelayLine;
use crate::environment::{ContactMeter, ContactStats};
use crate::link::{LinkMonitor, LinkState, OnOutage, OutageStats};
use crate::scenario::Scenario;
use crate::side::{ArmSide, SideState};
use crate::sim::NonFinite;
use crate::{Side, Vec2};

/// Tolerance on delivery times, s: a sample due at a tick is released at that tick even if
/// floating point puts its due time a hair after it.
pub const DELIVERY_EPS_S: f64 = 1e-9;

/// Is a sample due at `due_s` released by the tick at `t_s`? The one delivery rule.
#[inline]
pub fn released_by(due_s: f64, t_s: f64) -> bool {
    due_s <= t_s + DELIVERY_EPS_S
}

/// What the receiver holds at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    /// The held remote position, m (the sender's initial position before any sample).
    pub x_m: Vec2,
    /// Its sequence number (`None`: the initial position).
    pub seq: Option<u64>,
    /// A newer sample was taken at this tick.
    pub fresh: bool,
}

/// Whether a sample reached the receiver before the tick that should use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// In time: it will be released at its due tick.
    OnTime,
    /// After its due tick had been read: it is released at the next tick instead.
    Late,
}

/// The receiving end of one direction: samples wait for their due tick in a [`DelayLine`],
/// and the newest released one (highest sequence number) is held.
#[derive(Debug, Clone)]
pub struct Receiver {
    line: DelayLine<Vec2>,
    held: Held,
    last_read_s: f64,
    stale: u64,
    late: u64,
}

impl Receiver {
    /// A receiver that holds `x0_m` (the sender's initial position) until a sample is released.
    pub fn new(x0_m: Vec2) -> Receiver {
        Receiver {
            line: DelayLine::new(),
            held: Held {
                x_m: x0_m,
                seq: None,
                fresh: false,
            },
            last_read_s: f64::NEG_INFINITY,
            stale: 0,
            late: 0,
        }
    }

    /// A sample `seq` with position `x_m` arrived, due at `due_s`.
    pub fn push(&mut self, due_s: f64, seq: u64, x_m: Vec2) -> Arrival {
        self.line.push(due_s, seq, x_m);
        if released_by(due_s, self.last_read_s) {
            self.late += 1;
            Arrival::Late
        } else {
            Arrival::OnTime
        }
    }

    /// Release everything due by the tick at `t_s` and return what is held.
    pub fn release(&mut self, t_s: f64) -> Held {
        self.held.fresh = false;
        while let Some((_, seq, x)) = self.line.pop_due(t_s + DELIVERY_EPS_S) {
            if self.held.seq.is_none_or(|h| seq > h) {
                self.held = Held {
                    x_m: x,
                    seq: Some(seq),
                    fresh: true,
                };
            } else {
                self.stale += 1;
            }
        }
        self.last_read_s = t_s;
        self.held
    }

    /// Released samples that were older than (or the same as) the held one: not used.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Samples that arrived after their due tick had been read.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Samples waiting for their due tick.
    pub fn waiting(&self) -> usize {
        self.line.len()
    }
}

/// What an arm publishes at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Tick index.
    pub seq: u64,
    /// `seq * dt`, s.
    pub t_send_s: f64,
    /// End-effector position, m.
    pub x_m: Vec2,
    /// End-effector velocity `J q'`, m/s.
    pub xd_m_s: Vec2,
}

/// One arm's logged tick (the `<side>.csv` row without the real-time columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideRow {
    /// Tick index.
    pub step: u64,
    /// `step * dt`, s.
    pub t_s: f64,
    /// Position, m.
    pub x_m: Vec2,
    /// Velocity, m/s.
    pub xd_m_s: Vec2,
    /// The remote position held at this tick, m.
    pub remote_x_m: Vec2,
    /// Its sequence number (`None`: the remote's initial position).
    pub remote_seq: Option<u64>,
    /// The paper's torque (8) actually applied over the step (in `damp` mode while the link is
    /// lost: the decoupled law's), N m.
    pub tau_nm: Vec2,
    /// Gravity estimate in use, N m.
    pub a_hat: Vec2,
    /// Operator force `F_h` (master), N.
    pub f_h_n: Vec2,
    /// The environment's force `F_e` on the end effector (slave), N.
    pub f_env_n: Vec2,
    /// The coupling force of the half of (8) actually applied, `-k e - b x'` (on the master:
    /// what the operator feels), N.
    pub f_coupling_n: Vec2,
    /// The link supervisor's view of this arm's input at this tick.
    pub link: LinkState,
}

/// What a tick reports besides the new state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// The log row, on logged ticks.
    pub row: Option<SideRow>,
    /// The link state, if it changed at this tick: `(before, now)`.
    pub link_change: Option<(LinkState, LinkState)>,
}

/// One arm in closed loop, tick by tick: what a process runs and what the offline sampled
/// model runs twice.
#[derive(Debug, Clone)]
pub struct ArmLoop {
    side: Side,
    arm: ArmSide,
    dt_s: f64,
    steps: u64,
    log_every: u64,
    damp: bool,
    state: SideState,
    monitor: LinkMonitor,
    link: LinkState,
    saturated_ticks: u64,
    stepped: u64,
    contact: ContactMeter,
}

impl ArmLoop {
    /// `side` of `sc`, at its initial state.
    pub fn new(sc: &Scenario, side: Side) -> ArmLoop {
        ArmLoop {
            side,
            arm: sc.arm_side(side),
            dt_s: sc.dt_s,
            steps: sc.steps,
            log_every: sc.log_every,
            damp: sc.link.on_outage == OnOutage::Damp,
            state: sc.side(side).initial_state(),
            monitor: link_monitor(sc, side.other()),
            link: LinkState::Waiting,
            saturated_ticks: 0,
            stepped: 0,
            contact: ContactMeter::default(),
        }
    }

    /// Which side.
    pub fn side(&self) -> Side {
        self.side
    }

    /// The state at the current tick.
    pub fn state(&self) -> &SideState {
        &self.state
    }

    /// Time of tick `i`, s: a product, never a sum, so every program agrees on every bit.
    #[inline]
    pub fn t_s(&self, i: u64) -> f64 {
        i as f64 * self.dt_s
    }

    /// Start tick `i`: check the state and return the sample to publish.
    pub fn begin(&self, i: u64) -> Result<Sample, NonFinite> {
        let t_s = self.t_s(i);
        if !self.state.is_finite() {
            let mut state = [0.0; 6];
            state.copy_from_slice(self.state.0.as_slice());
            return Err(NonFinite {
                side: self.side,
                t_s,
                step: i,
                state,
            });
        }
        let kin = self.arm.controller.kinematics;
        let q = self.state.q_rad();
        Ok(Sample {
            seq: i,
            t_send_s: t_s,
            x_m: kin.forward(q),
            xd_m_s: kin.jacobian(q) * self.state.qd_rad_s(),
        })
    }

    /// Finish tick `i` with what the receiver holds: supervise the link, log, count
    /// saturation and step to `t_{i+1}` (the last tick, `i = steps`, only logs).
    pub fn finish(&mut self, i: u64, held: Held) -> TickOutcome {
        let t = self.t_s(i);
        if held.fresh {
            self.monitor.on_sample(t);
        }
        let link = self.monitor.check(t);
        let link_change = (link != self.link).then_some((self.link, link));
        self.link = link;
        let decoupled = self.damp && link == LinkState::Lost;
        // The remote position the law uses over this step: the held sample, or in `damp`
        // mode while the link is lost the arm's own position, which switches the spring off.
        let x_used = if decoupled {
            self.arm.controller.kinematics.forward(self.state.q_rad())
        } else {
            held.x_m
        };
        let out = self.arm.outputs(t, &self.state, x_used);
        if !self.arm.environment.is_empty() {
            self.contact.tick(
                &self.arm.environment,
                t,
                self.dt_s,
                out.x_m,
                out.xd_m_s,
                out.f_env_n,
            );
        }
        let row = (i % self.log_every == 0 || i == self.steps).then(|| SideRow {
            step: i,
            t_s: t,
            x_m: out.x_m,
            xd_m_s: out.xd_m_s,
            remote_x_m: held.x_m,
            remote_seq: held.seq,
            tau_nm: out.tau_nm,
            a_hat: self.state.a_hat(),
            f_h_n: out.f_h_n,
            f_env_n: out.f_env_n,
            f_coupling_n: out.f_coupling_n,
            link,
        });
        if i < self.steps {
            self.saturated_ticks += self.arm.saturates(&self.state, x_used) as u64;
            self.state = if decoupled {
                self.arm.step_decoupled(t, &self.state, self.dt_s)
            } else {
                self.arm.step(t, &self.state, self.dt_s, |_| held.x_m)
            };
            self.stepped += 1;
        }
        TickOutcome { row, link_change }
    }

    /// The link state after the last tick.
    pub fn link(&self) -> LinkState {
        self.link
    }

    /// Steps taken so far.
    pub fn stepped(&self) -> u64 {
        self.stepped
    }

    /// Contact figures so far (all zero in free space).
    pub fn contact(&self) -> ContactStats {
        self.contact.stats()
    }

    /// Ticks at which the applied law asked for more than `tau_max_nm`.
    pub fn saturated_ticks(&self) -> u64 {
        self.saturated_ticks
    }

    /// Outages of the input so far; one still open counts up to `end_s`.
    pub fn link_stats(&self, end_s: f64) -> OutageStats {
        self.monitor.stats(end_s)
    }
}

/// The link monitor of the side that receives `from`'s samples.
pub fn link_monitor(sc: &Scenario, from: Side) -> LinkMonitor {
    LinkMonitor::new(sc.link.timeout_s, sc.delay_from(from).upper_bound_s())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_used_from_its_due_tick_and_the_newest_wins() {
        let mut r = Receiver::new(Vec2::new(9.0, 9.0));
        let dt = 0.001;
        assert_eq!(r.push(3.0 * dt, 0, Vec2::new(0.0, 0.0)), Arrival::OnTime);
        assert_eq!(r.push(5.0 * dt, 2, Vec2::new(2.0, 0.0)), Arrival::OnTime);
        assert_eq!(r.push(4.0 * dt, 1, Vec2::new(1.0, 0.0)), Arrival::OnTime);
        let seqs: Vec<Option<u64>> = (0..7).map(|i| r.release(i as f64 * dt).seq).collect();
        assert_eq!(seqs, [None, None, None, Some(0), Some(1), Some(2), Some(2)]);
        // A sample due at a tick already read is late and used at the next tick.
        assert_eq!(r.push(5.0 * dt, 3, Vec2::new(3.0, 0.0)), Arrival::Late);
        assert_eq!(r.late(), 1);
        let h = r.release(7.0 * dt);
        assert_eq!((h.seq, h.fresh), (Some(3), true));
        // An older sample released later is stale, not used.
        r.push(8.0 * dt, 1, Vec2::new(5.0, 5.0));
        let h = r.release(8.0 * dt);
        assert_eq!((h.seq, h.fresh, r.stale()), (Some(3), false, 1));
    }

    #[test]
    fn due_times_a_hair_after_a_tick_are_released_at_it() {
        let t = 1234.0 * 0.001;
        assert!(released_by(t + 1e-12, t));
        assert!(!released_by(t + 1e-6, t));
    }
}
