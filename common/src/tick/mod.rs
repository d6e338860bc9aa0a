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
use crate::coupling::{self, CouplingLaw, Payload, StepInput};
use crate::environment::{ContactMeter, ContactStats};
use crate::link::{LinkMonitor, LinkState, OnOutage, OutageStats};
pub use crate::receiver::{released_by, Arrival, Held, Receiver, DELIVERY_EPS_S};
use crate::scenario::Scenario;
use crate::side::{ArmSide, SideState, StepWork};
use crate::sim::NonFinite;
use crate::{Side, Vec2};

mod records;

pub use records::{LawSignals, PortEnergy, Sample, SideRow, Snapshot, TickOutcome};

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
    /// Make a [`Snapshot`] every this many ticks (`None`: never).
    snapshot_every: Option<u64>,
    saturated_ticks: u64,
    stepped: u64,
    contact: ContactMeter,
    law: LawState,
    /// The audit of the passivity observers, when asked for ([`ArmLoop::audit`]): the work
    /// the network's forces did on the arm so far, as RK4 integrates it, J.
    audit: Option<StepWork>,
    /// A recorded session (the master of `[operator] kind = "recorded"`): the targets and
    /// the ticks they take effect, and the next one due.
    hand: Option<(crate::hand::Recording, usize)>,
    /// An arm outside the program ([`ArmLoop::measure`]) whose state is too old: in `damp`
    /// mode the arm is decoupled as while the link is lost.
    plant_lost: bool,
}

/// What the coupling law keeps from tick to tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct LawState {
    /// The wave used over the last step (`wave`: the next outgoing wave is made from it).
    wave_in: Vec2,
    /// The remote position used over the last step (the slave's outgoing wave: its flow).
    remote_x_m: Option<Vec2>,
    /// The share of the drift term applied over the last step (the slave's outgoing wave).
    drift: f64,
    /// The position at the last tick (`tdpa`'s position-measured energy).
    x_prev_m: Option<Vec2>,
    /// The port's energies.
    energy: PortEnergy,
    /// Has the observer been given the energy its port stores at the start?
    credited: bool,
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
            snapshot_every: None,
            saturated_ticks: 0,
            stepped: 0,
            contact: ContactMeter::default(),
            law: LawState::default(),
            audit: None,
            hand: match (&sc.hand, side) {
                (crate::hand::Hand::Recorded(r), Side::Master) => Some((r.clone(), 0)),
                _ => None,
            },
            plant_lost: false,
        }
    }

    /// Make a [`Snapshot`] at every `n`-th tick (`n >= 1`; tick 0 included).
    pub fn snapshot_every(&mut self, n: u64) {
        self.snapshot_every = Some(n.max(1));
    }

    /// Measure, at every step, the work the network's forces do on the arm as RK4 integrates
    /// it ([`ArmSide::step_measured`]; the state bit for bit the same), logged as
    /// [`LawSignals::port_work_j`]: the physics the passivity observers' figures are checked
    /// against. Off by default (it costs four force evaluations a step).
    pub fn audit(&mut self) {
        self.audit.get_or_insert_with(StepWork::default);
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

    /// The impedance hand's target that pushes the handle with `push_n` at this tick (a
    /// haptic device's measured force on it), N: the hand's force is `F_h = K_h (x - target) +
    /// B_h x'` in the paper's sign and it pushes with `-F_h`, so `target = x + (B_h x' +
    /// push) / K_h`, with the tip's `x` and `x'` now. `None` without an impedance hand.
    pub fn hand_target_pushing(&self, push_n: Vec2) -> Option<Vec2> {
        match self.arm.operator {
            crate::operator::Operator::Impedance {
                stiffness_n_m: k,
                damping_n_s_m: b,
                ..
            } if k > 0.0 => Some(self.frame.x_m + (b * self.frame.xd_m_s + push_n) / k),
            _ => None,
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

    /// An arm outside the program (`plant = "ros2"`): its measured joint state for the coming
    /// tick takes the place of the model's (the estimate `a_hat` stays the loop's). The step
    /// [`ArmLoop::finish`] then takes is the model's prediction, which carries `a_hat`'s
    /// law over the step and is overwritten by the next measurement.
    pub fn measure(&mut self, q_rad: Vec2, qd_rad_s: Vec2) {
        let y = &mut self.state.0;
        y[0] = q_rad[0];
        y[1] = q_rad[1];
        y[2] = qd_rad_s[0];
        y[3] = qd_rad_s[1];
        self.frame = frame_of(&self.arm, &self.state);
    }

    /// Mark the outside arm's state as too old (or fresh again) for the coming tick: in
    /// `damp` mode a lost plant decouples the arm as a lost link does; in `hold` the
    /// controller keeps running on the newest state it has.
    pub fn set_plant_lost(&mut self, lost: bool) {
        self.plant_lost = lost;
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
        let prev = StepInput {
            remote: coupling::Payload::at_rest(self.law.remote_x_m.unwrap_or(x_m)),
            wave_in: self.law.wave_in,
            drift: self.law.drift,
        };
        coupling::outgoing_wave(c.law, c.port(), (x_m, xd_m_s), &prev)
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
        let decoupled = self.damp && (link == LinkState::Lost || self.plant_lost);
        // The inputs the law uses over this step: the held sample, or in `damp` mode while the
        // link is lost the arm's own state, which switches the coupling off.
        let (mut input, wave_out) = self.step_input(&held, decoupled);
        let planned = input;
        let a_hat = self.state.a_hat();
        let mut out = self.arm.outputs_at(t, &self.frame, a_hat, &input);
        let mut observed = self.observe(&held, &mut input, &out);
        let next = (i < self.steps).then(|| self.step(t, decoupled, &mut input, &mut observed));
        if input != planned {
            // `tdpa`'s controller took back a share, or `wave`'s tank refused the drift term:
            // the outputs of the step actually taken.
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
                energy_out_j: e.observer.out_j - e.observer.initial_j,
                energy_observed_j: observed.observed_j,
                pc_damping_n_s_m: observed.damping_n_s_m,
                port_work_j: self.audit.map_or(0.0, |w| w.port_j),
                damper_heat_j: self.audit.map_or(0.0, |w| w.damper_j),
            },
        });
        let snapshot = self
            .snapshot_every
            .filter(|n| i % n == 0)
            .map(|_| Snapshot {
                step: i,
                t_s: t,
                q_rad: self.state.q_rad(),
                qd_rad_s: self.frame.qd_rad_s,
                effort_nm: self.arm.controller.paper_torque(out.tau_nm),
                outputs: out,
                remote_x_m: held.remote.x_m,
                remote_seq: held.seq,
            });
        if let Some((state, frame)) = next {
            self.saturated_ticks += self.arm.saturates_at(&self.frame, a_hat, &input) as u64;
            self.state = state;
            self.frame = frame;
            self.stepped += 1;
        }
        self.law.wave_in = input.wave_in;
        self.law.remote_x_m = Some(input.remote.x_m);
        self.law.drift = input.drift;
        TickOutcome {
            row,
            snapshot,
            link_change,
            effort_nm: self.arm.controller.paper_torque(out.tau_nm),
        }
    }

    /// The step from `t` with `input` (the arm decoupled in `damp` mode while the link is
    /// lost), and its frame. `tdpa`: the step's energy through the port is then known
    /// exactly ([`coupling::tdpa_step_energy`]); if it let out more than the observed energy
    /// (the controller chose its share on the step's rectangle prediction), the step is taken
    /// again with the whole spring force taken back, which lets nothing out (the arm only
    /// works against a spring anchored where it starts), and the observer counts the step
    /// that was kept. Its sums are the exact work, and never let out what was not put in.
    /// `wave`'s slave: the step's drift work is paid from the drift tank; a step the tank
    /// cannot pay for is taken again with the drift term off (then it gives nothing).
    fn step(
        &mut self,
        t: f64,
        decoupled: bool,
        input: &mut StepInput,
        observed: &mut coupling::Observed,
    ) -> (SideState, Frame) {
        let tdpa = matches!(self.law(), CouplingLaw::Tdpa { .. }) && !decoupled;
        let mut next = self.step_once(t, decoupled, input);
        if tdpa {
            let k = self.arm.controller.k;
            let energy = |next: &(SideState, Frame, StepWork), input: &StepInput| {
                coupling::tdpa_step_energy(k, (self.frame.x_m, next.1.x_m), input.remote.x_m)
            };
            let mut e = energy(&next, input);
            let observer = &self.law.energy.observer;
            if observer.budget_j() + e < 0.0 {
                let f_port = self.arm.controller.port_force(&self.frame, input);
                *observed = observer.cut_whole(f_port, self.frame.xd_m_s, self.dt_s);
                // The spring anchored where the arm starts the step: no force at `x0`.
                input.remote.x_m = self.frame.x_m;
                next = self.step_once(t, decoupled, input);
                e = energy(&next, input);
            }
            self.law.energy.observer.settle(e);
        }
        if self.drifts() && !decoupled {
            let tank = self.law.energy.drift_tank_j;
            if next.2.drift_j > tank && input.drift > 0.0 {
                input.drift = 0.0;
                next = self.step_once(t, decoupled, input);
                self.law.energy.drift_refused_ticks += 1;
            }
            self.law.energy.drift_tank_j =
                coupling::drift_tank_after(self.law(), tank, next.2.drift_j, next.2.damper_j);
        }
        if let Some(sum) = &mut self.audit {
            sum.port_j += next.2.port_j;
            sum.drift_j += next.2.drift_j;
            sum.damper_j += next.2.damper_j;
        }
        (next.0, next.1)
    }

    /// Does this side run a drift term its tank pays for (`wave`'s slave)?
    fn drifts(&self) -> bool {
        matches!(self.law(), CouplingLaw::Wave { .. }) && self.side == Side::Slave
    }

    /// One RK4 step with `input`: the state, its frame and (audited, or paid from the drift
    /// tank) the network's work.
    fn step_once(
        &self,
        t: f64,
        decoupled: bool,
        input: &StepInput,
    ) -> (SideState, Frame, StepWork) {
        let (state, w) = if decoupled {
            let s = self.arm.step_decoupled(t, &self.state, self.dt_s);
            (s, StepWork::default())
        } else if self.audit.is_some() || self.drifts() {
            self.arm
                .step_measured(t, &self.state, &self.frame, self.dt_s, |_| *input)
        } else {
            let s = self
                .arm
                .step_from(t, &self.state, &self.frame, self.dt_s, |_| *input);
            (s, StepWork::default())
        };
        (state, frame_of(&self.arm, &state), w)
    }

    /// The step's inputs from the held sample: the remote sample, and for `wave` the held wave
    /// let out through the budget (with the energy of this tick's outgoing wave counted as
    /// sent); also the wave sent at this tick.
    fn step_input(&mut self, held: &Held, decoupled: bool) -> (StepInput, Vec2) {
        let mut input = StepInput {
            remote: held.remote,
            wave_in: Vec2::zeros(),
            drift: 1.0,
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
        let f_port_n = self.arm.controller.port_force(&self.frame, input);
        if !self.law.credited {
            // The energy the port's spring holds at the start (the start's offset): the
            // network's initial store, which it may give back (without it, `tdpa` would damp
            // the offset's closing as energy it never received).
            let e0_j = self.arm.controller.port_potential(&self.frame, input);
            self.law.energy.observer.initial_j = e0_j;
            if self.drifts() {
                self.law.energy.drift_tank_j = e0_j;
            }
            self.law.credited = true;
        }
        let observed = self.law.energy.observer.tick(
            f_port_n,
            flow,
            held.remote.energy_in_j,
            self.dt_s,
            control,
        );
        // The share taken back is the spring's reference moved toward the arm by `f_pc / k`
        // (the same force at `x0`, `-k (x - r) + f_pc`, as a spring): everything that reads
        // the remote position over the step, the slave's adaptation law included, reads the
        // reference the spring pulls toward.
        if observed.f_pc_n != Vec2::zeros() {
            input.remote.x_m += observed.f_pc_n / self.arm.controller.k;
        }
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
