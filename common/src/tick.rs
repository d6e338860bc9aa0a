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

use crate::arm::Frame;
use crate::coupling::{self, CouplingLaw, Payload, PortObserver, StepInput, WaveBudget};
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
    /// The held remote sample (the sender's initial position, at rest, before any sample).
    pub remote: Payload,
    /// Its sequence number (`None`: the initial position).
    pub seq: Option<u64>,
    /// A newer sample was taken at this tick.
    pub fresh: bool,
    /// `sum |w|^2` of the waves of the samples taken at this tick, each newer than the one
    /// held before it (the wave budget's income).
    pub taken_wave_sq: f64,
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
    line: DelayLine<Payload>,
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
                remote: Payload::at_rest(x0_m),
                seq: None,
                fresh: false,
                taken_wave_sq: 0.0,
            },
            last_read_s: f64::NEG_INFINITY,
            stale: 0,
            late: 0,
        }
    }

    /// A sample `seq` arrived, due at `due_s`.
    pub fn push(&mut self, due_s: f64, seq: u64, sample: Payload) -> Arrival {
        self.line.push(due_s, seq, sample);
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
        self.held.taken_wave_sq = 0.0;
        while let Some((_, seq, x)) = self.line.pop_due(t_s + DELIVERY_EPS_S) {
            if self.held.seq.is_none_or(|h| seq > h) {
                self.held = Held {
                    remote: x,
                    seq: Some(seq),
                    fresh: true,
                    taken_wave_sq: self.held.taken_wave_sq + x.wave.norm_squared(),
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
    /// What the law sends: position, velocity, wave, input energy.
    pub payload: Payload,
}

/// A coupling law's own signals at one logged tick (zeros where the law has none).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawSignals {
    /// The wave sent (`wave`), sqrt(W).
    pub wave_out: Vec2,
    /// The wave used over the step, after the budget (`wave`), sqrt(W).
    pub wave_in: Vec2,
    /// Energy of the waves sent so far (into the channel), J.
    pub wave_sent_j: f64,
    /// Energy of the waves used so far (out of the channel), J.
    pub wave_used_j: f64,
    /// The passivity observer's energy in through this port so far, J (every law).
    pub energy_in_j: f64,
    /// Its energy out through this port so far, net of what the passivity controller
    /// dissipated (`tdpa`: `E_out - E_pc`; the other laws have no controller), J.
    pub energy_out_j: f64,
    /// The observed energy `E_in(remote, delayed) - E_out + E_pc`, J (after the passivity
    /// controller, `tdpa`; what it would be without one, the other laws).
    pub energy_observed_j: f64,
    /// The damping the passivity controller added over the step (`tdpa`), N s/m.
    pub pc_damping_n_s_m: f64,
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
    /// The coupling law's own signals.
    pub law: LawSignals,
}

/// A port's energy figures over a run (every law's observer; `tdpa`'s controller; `wave`'s
/// budget).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PortEnergy {
    /// The observer: energy in and out through the port, the controller's dissipation, the
    /// smallest observed energy.
    pub observer: PortObserver,
    /// Energy of the waves sent, J.
    pub wave_sent_j: f64,
    /// The receiver's wave budget (received, used).
    pub budget: WaveBudget,
}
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
    /// The frame of `state` (position, Jacobian, velocity): made once a tick, after the
    /// step, and used by the sample, the outputs and RK4's first stage.
    frame: Frame,
    monitor: LinkMonitor,
    link: LinkState,
    saturated_ticks: u64,
    stepped: u64,
    contact: ContactMeter,
    law: LawState,
    /// A recorded session (the master of `[operator] kind = "recorded"`): the targets and
    /// the ticks they take effect, and the next one due.
    hand: Option<(crate::hand::Recording, usize)>,
}

/// What the coupling law keeps from tick to tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct LawState {
    /// The wave used over the last step (`wave`: the next outgoing wave is made from it).
    wave_in: Vec2,
    /// The remote position used over the last step (the slave's outgoing wave: its flow).
    remote_x_m: Option<Vec2>,
    /// The position at the last tick (`tdpa`'s position-measured energy).
    x_prev_m: Option<Vec2>,
    /// The port's energies.
    energy: PortEnergy,
}

impl ArmLoop {
    /// `side` of `sc`, at its initial state.
    pub fn new(sc: &Scenario, side: Side) -> ArmLoop {
        let arm = sc.arm_side(side);
        let state = sc.side(side).initial_state();
        ArmLoop {
            frame: frame_of(&arm, &state),
            side,
            arm,
            dt_s: sc.dt_s,
            steps: sc.steps,
            log_every: sc.log_every,
            damp: sc.link.on_outage == OnOutage::Damp,
            state,
            monitor: link_monitor(sc, side.other()),
            link: LinkState::Waiting,
            saturated_ticks: 0,
            stepped: 0,
            contact: ContactMeter::default(),
            law: LawState::default(),
            hand: match (&sc.hand, side) {
                (crate::hand::Hand::Recorded(r), Side::Master) => Some((r.clone(), 0)),
                _ => None,
            },
        }
    }

    /// The recorded session's target that takes effect at tick `i`, if one does.
    fn recorded_target(&mut self, i: u64) -> Option<Vec2> {
        let (events, next) = self.hand.as_mut()?;
        let &(_, target) = events.get(*next).filter(|e| e.0 == i)?;
        *next += 1;
        Some(target)
    }

    /// Set the operator's target (a person's hand, `[operator] kind = "live"` or
    /// `"recorded"`) from this tick on: the impedance hand pulls toward `target_m`.
    pub fn set_hand_target(&mut self, target_m: Vec2) {
        if let crate::operator::Operator::Impedance { center_m, .. } = &mut self.arm.operator {
            *center_m = target_m;
        }
    }

    /// End the run at tick `last` instead (a live session ended early): that tick only logs.
    pub fn end_at(&mut self, last: u64) {
        self.steps = self.steps.min(last);
    }

    /// The last tick of the run.
    pub fn last_tick(&self) -> u64 {
        self.steps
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

    fn law(&self) -> CouplingLaw {
        self.arm.controller.law
    }

    /// Start tick `i`: check the state and return the sample to publish (the law's payload:
    /// position, velocity, wave, input energy).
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
        let (x_m, xd_m_s) = (self.frame.x_m, self.frame.xd_m_s);
        Ok(Sample {
            seq: i,
            t_send_s: t_s,
            payload: Payload {
                x_m,
                xd_m_s,
                wave: self.outgoing_wave(x_m, xd_m_s),
                energy_in_j: self.law.energy.observer.in_j,
            },
        })
    }

    /// The wave to send at this tick, from the state and last step's inputs (`wave` only).
    fn outgoing_wave(&self, x_m: Vec2, xd_m_s: Vec2) -> Vec2 {
        let c = &self.arm.controller;
        coupling::outgoing_wave(
            c.law,
            c.port(),
            (x_m, xd_m_s),
            self.law.remote_x_m.unwrap_or(x_m),
            self.law.wave_in,
        )
    }

    /// Finish tick `i` with what the receiver holds: supervise the link, make the law's inputs
    /// for the step (wave budget, passivity observer and controller), log, count saturation
    /// and step to `t_{i+1}` (the last tick, `i = steps`, only logs).
    pub fn finish(&mut self, i: u64, held: Held) -> TickOutcome {
        let t = self.t_s(i);
        if let Some(target) = self.recorded_target(i) {
            self.set_hand_target(target);
        }
        if held.fresh {
            self.monitor.on_sample(t);
        }
        let link = self.monitor.check(t);
        let link_change = (link != self.link).then_some((self.link, link));
        self.link = link;
        let decoupled = self.damp && link == LinkState::Lost;
        // The inputs the law uses over this step: the held sample, or in `damp` mode while the
        // link is lost the arm's own state, which switches the coupling off.
        let (mut input, wave_out) = self.step_input(&held, decoupled);
        let a_hat = self.state.a_hat();
        let mut out = self.arm.outputs_at(t, &self.frame, a_hat, &input);
        let observed = self.observe(&held, &mut input, &out);
        if observed.f_pc_n != Vec2::zeros() {
            out = self.arm.outputs_at(t, &self.frame, a_hat, &input);
        }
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
        let e = &self.law.energy;
        let row = (i % self.log_every == 0 || i == self.steps).then(|| SideRow {
            step: i,
            t_s: t,
            x_m: out.x_m,
            xd_m_s: out.xd_m_s,
            remote_x_m: held.remote.x_m,
            remote_seq: held.seq,
            tau_nm: out.tau_nm,
            a_hat: self.state.a_hat(),
            f_h_n: out.f_h_n,
            f_env_n: out.f_env_n,
            f_coupling_n: out.f_coupling_n,
            link,
            law: LawSignals {
                wave_out,
                wave_in: input.wave_in,
                wave_sent_j: e.wave_sent_j,
                wave_used_j: e.budget.used_j,
                energy_in_j: e.observer.in_j,
                energy_out_j: e.observer.out_j - e.observer.pc_j,
                energy_observed_j: observed.observed_j,
                pc_damping_n_s_m: observed.damping_n_s_m,
            },
        });
        if i < self.steps {
            self.saturated_ticks += self.arm.saturates_at(&self.frame, a_hat, &input) as u64;
            self.state = if decoupled {
                self.arm.step_decoupled(t, &self.state, self.dt_s)
            } else {
                self.arm
                    .step_from(t, &self.state, &self.frame, self.dt_s, |_| input)
            };
            self.frame = frame_of(&self.arm, &self.state);
            self.stepped += 1;
        }
        self.law.wave_in = input.wave_in;
        self.law.remote_x_m = Some(input.remote.x_m);
        TickOutcome { row, link_change }
    }

    /// The step's inputs from the held sample: the remote sample, and for `wave` the held wave
    /// let out through the budget (with the energy of this tick's outgoing wave counted as
    /// sent); also the wave sent at this tick.
    fn step_input(&mut self, held: &Held, decoupled: bool) -> (StepInput, Vec2) {
        let mut input = StepInput {
            remote: held.remote,
            wave_in: Vec2::zeros(),
            f_hold_n: Vec2::zeros(),
        };
        let mut wave_out = Vec2::zeros();
        if let CouplingLaw::Wave { .. } = self.law() {
            let dt = self.dt_s;
            // The wave `begin` sent at this tick, made again from the same state and inputs.
            wave_out = self.outgoing_wave(self.frame.x_m, self.frame.xd_m_s);
            let e = &mut self.law.energy;
            e.wave_sent_j += 0.5 * dt * wave_out.norm_squared();
            e.budget.receive(held.taken_wave_sq, dt);
            input.wave_in = if decoupled {
                Vec2::zeros()
            } else {
                e.budget.let_out(held.remote.wave, dt).0
            };
        }
        if decoupled {
            input.remote = crate::side::decoupled(&self.frame).remote;
        }
        (input, wave_out)
    }

    /// The passivity observer of this port (every law) and, for `tdpa`, its controller: the
    /// controller's force is put into `input` for the step.
    fn observe(
        &mut self,
        held: &Held,
        input: &mut StepInput,
        out: &crate::side::SideOutputs,
    ) -> coupling::Observed {
        let law = self.law();
        let flow = match law {
            CouplingLaw::Tdpa {
                energy: coupling::TdpaEnergy::Position,
            } => {
                let v = self
                    .law
                    .x_prev_m
                    .map_or(Vec2::zeros(), |p| (out.x_m - p) / self.dt_s);
                self.law.x_prev_m = Some(out.x_m);
                v
            }
            _ => out.xd_m_s,
        };
        let control = matches!(law, CouplingLaw::Tdpa { .. });
        let observed = self.law.energy.observer.tick(
            out.f_coupling_n,
            flow,
            held.remote.energy_in_j,
            self.dt_s,
            control,
        );
        input.f_hold_n = observed.f_pc_n;
        observed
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

    /// The port's energy figures so far.
    pub fn energy(&self) -> PortEnergy {
        self.law.energy
    }
}

/// The frame of a side's state.
fn frame_of(arm: &ArmSide, state: &SideState) -> Frame {
    arm.controller
        .kinematics
        .frame(state.q_rad(), state.qd_rad_s())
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
        let at = |x: f64| Payload::at_rest(Vec2::new(x, 0.0));
        assert_eq!(r.push(3.0 * dt, 0, at(0.0)), Arrival::OnTime);
        assert_eq!(r.push(5.0 * dt, 2, at(2.0)), Arrival::OnTime);
        assert_eq!(r.push(4.0 * dt, 1, at(1.0)), Arrival::OnTime);
        let seqs: Vec<Option<u64>> = (0..7).map(|i| r.release(i as f64 * dt).seq).collect();
        assert_eq!(seqs, [None, None, None, Some(0), Some(1), Some(2), Some(2)]);
        // A sample due at a tick already read is late and used at the next tick.
        assert_eq!(r.push(5.0 * dt, 3, at(3.0)), Arrival::Late);
        assert_eq!(r.late(), 1);
        let h = r.release(7.0 * dt);
        assert_eq!((h.seq, h.fresh), (Some(3), true));
        // An older sample released later is stale, not used.
        r.push(8.0 * dt, 1, at(5.0));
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
