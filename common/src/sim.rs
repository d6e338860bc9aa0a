//! The offline closed-loop simulator: both sides in one process, with one of two delay models.
//!
//! - `continuous` (the paper's model): each side's delayed view of the other is read at every
//!   RK4 stage time from the step-grid history by linear interpolation; both sides are
//!   integrated as one coupled system, so a delay shorter than a step is exact too.
//! - `sampled` (what a network does): each side emits a sample of its position every step; the
//!   channel model ([`crate::channel`], the one the channel emulator runs) decides its fate and
//!   due time, and the receiver holds the latest released sample (highest sequence number).
//!   Each side is stepped tick by tick by [`crate::tick::ArmLoop`], the very type a real-time
//!   process runs.
//!
//! Before t = 0 a delayed signal equals the sender's initial position.

use crate::channel::{ChannelModel, SampleFate};
use crate::coupling::StepInput;
use crate::environment::{ContactMeter, ContactStats};
use crate::metrics::{metrics_from_rows, Faults, RunMetrics};
use crate::rk4;
use crate::scenario::Scenario;
use crate::side::{ArmSide, SideState};
use crate::tick::{ArmLoop, Receiver, SideRow};
pub use crate::trajectory::TrajectoryRow;
use crate::{Side, Vec2};
use nalgebra::SVector;

pub use crate::tick::DELIVERY_EPS_S;

/// Which delay semantics the simulator uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DelayModel {
    /// Interpolated history read at each RK4 stage (the paper's model).
    #[default]
    Continuous,
    /// Zero-order hold of the latest delivered sample (the network's model).
    Sampled,
}

impl DelayModel {
    /// The name used on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            DelayModel::Continuous => "continuous",
            DelayModel::Sampled => "sampled",
        }
    }
}

/// Why an offline run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A state became non-finite.
    #[error(transparent)]
    NonFinite(#[from] NonFinite),
    /// The continuous-delay model is the paper's: a law that sends more than a position, or
    /// keeps energy accounts per sample, needs the sampled model.
    #[error("the continuous-delay model runs the paper's law only; coupling.law = \"{0}\" needs --delay-model sampled (its waves and energy accounts are per sample)")]
    ContinuousNeedsPaper(&'static str),
    /// A live operator is a person: there is nobody to drive an offline run.
    #[error("operator.kind = \"live\" needs a person: drive it with `teleop run` (the live view's panels or --operator keyboard); its run folder's scenario.toml replays the session offline (kind = \"recorded\")")]
    LiveOperator,
    /// A recorded session sets its targets at ticks: the continuous model has none.
    #[error(
        "operator.kind = \"recorded\" sets its targets at ticks: it needs --delay-model sampled"
    )]
    RecordedNeedsSampled,
}

impl DelayModel {
    /// The model `teleop sim` uses when none is asked for: the paper's continuous model for
    /// its law, the sampled model for the others.
    pub fn default_for(sc: &Scenario) -> DelayModel {
        if sc.coupling == crate::coupling::CouplingLaw::Paper && sc.hand == crate::hand::Hand::Model
        {
            DelayModel::Continuous
        } else {
            DelayModel::Sampled
        }
    }
}

/// A state became non-finite: the run is stopped rather than writing NaN.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the {side} state became non-finite at t = {t_s:.6} s (step {step}): {state:?}")]
pub struct NonFinite {
    /// Which side.
    pub side: Side,
    /// When, s.
    pub t_s: f64,
    /// Which step.
    pub step: u64,
    /// The offending `[q, q', a_hat]`.
    pub state: [f64; 6],
}

/// What a run ends with besides its rows: outages and saturation, the slave's contact, and
/// each port's energy figures (the sampled model; none for the continuous model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimEnd {
    /// Outages and saturation.
    pub faults: Faults,
    /// The slave's contact figures.
    pub contact: ContactStats,
    /// The master's and the slave's port.
    pub ports: Option<[crate::metrics::passivity::PortFigures; 2]>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct SimOutput {
    /// Logged rows, t = 0 and the final instant always included.
    pub rows: Vec<TrajectoryRow>,
    /// The fate of every sample, in the order sent (sampled model; empty for continuous).
    pub channel: Vec<SampleFate>,
    /// Figures of the run.
    pub metrics: RunMetrics,
    /// Outages and saturation.
    pub faults: Faults,
}

/// Run a scenario offline, keeping every row (and, in the sampled model, every channel
/// record).
pub fn simulate(scenario: &Scenario, model: DelayModel) -> Result<SimOutput, SimError> {
    let mut sink = Collect::default();
    let end = simulate_into(scenario, model, &mut sink)?;
    let metrics = metrics_from_rows(scenario, &sink.rows, end.contact, end.ports);
    Ok(SimOutput {
        rows: sink.rows,
        channel: sink.channel,
        metrics,
        faults: end.faults,
    })
}

/// Run a scenario offline, handing rows and channel records to `sink` as they are produced;
/// returns what the run ends with.
pub fn simulate_into(
    scenario: &Scenario,
    model: DelayModel,
    sink: &mut dyn Sink,
) -> Result<SimEnd, SimError> {
    match scenario.hand {
        crate::hand::Hand::Live(_) => return Err(SimError::LiveOperator),
        crate::hand::Hand::Recorded(_) if model == DelayModel::Continuous => {
            return Err(SimError::RecordedNeedsSampled)
        }
        _ => {}
    }
    match model {
        DelayModel::Continuous => {
            if scenario.coupling != crate::coupling::CouplingLaw::Paper {
                return Err(SimError::ContinuousNeedsPaper(scenario.coupling.name()));
            }
            Ok(run_continuous(scenario, sink)?)
        }
        DelayModel::Sampled => Ok(run_sampled(scenario, sink, false)?),
    }
}

/// The sampled model with both loops audited ([`ArmLoop::audit`]): every side row carries
/// the work the network's forces did on its arm, as RK4 integrated it (the run otherwise bit
/// for bit [`simulate_into`]'s). For checking the passivity observers against physics.
pub fn simulate_audited(scenario: &Scenario, sink: &mut dyn Sink) -> Result<SimEnd, SimError> {
    if let crate::hand::Hand::Live(_) = scenario.hand {
        return Err(SimError::LiveOperator);
    }
    Ok(run_sampled(scenario, sink, true)?)
}

fn check(side: Side, t_s: f64, step: u64, s: &SideState) -> Result<(), NonFinite> {
    if s.is_finite() {
        Ok(())
    } else {
        let mut state = [0.0; 6];
        state.copy_from_slice(s.0.as_slice());
        Err(NonFinite {
            side,
            t_s,
            step,
            state,
        })
    }
}

fn row(
    sc: &Scenario,
    t_s: f64,
    (master, sm, rm): (&ArmSide, &SideState, Vec2),
    (slave, ss, rs): (&ArmSide, &SideState, Vec2),
) -> TrajectoryRow {
    let om = master.outputs(t_s, sm, &StepInput::position(rm));
    let os = slave.outputs(t_s, ss, &StepInput::position(rs));
    TrajectoryRow {
        t_s,
        x_m: om.x_m,
        x_s: os.x_m,
        v_m: om.xd_m_s,
        v_s: os.xd_m_s,
        a_hat_m: sm.a_hat(),
        a_hat_s: ss.a_hat(),
        tm_s: sc.tm.delay_s(t_s),
        ts_s: sc.ts.delay_s(t_s),
        f_h: om.f_h_n,
        x_s_at_master: rm,
        x_m_at_slave: rs,
        tau_m: om.tau_nm,
        tau_s: os.tau_nm,
        f_e: os.f_env_n,
        f_m: om.f_coupling_n,
        law_m: Default::default(),
        law_s: Default::default(),
    }
}

/// Where a run's output goes, as it is produced: rows and channel records are handed over one
/// by one, so a caller can stream them to disk instead of holding the run in memory.
pub trait Sink {
    /// A logged row.
    fn row(&mut self, row: &TrajectoryRow);
    /// The fate of one sample (sampled model only).
    fn channel(&mut self, _fate: &SampleFate) {}
    /// The two arms' own rows behind the next [`Sink::row`] (sampled model only).
    fn sides(&mut self, _master: &SideRow, _slave: &SideRow) {}
}

/// A sink that keeps everything (what [`simulate`] returns).
#[derive(Debug, Default)]
pub struct Collect {
    /// The rows.
    pub rows: Vec<TrajectoryRow>,
    /// The samples' fates, in the order the samples were sent.
    pub channel: Vec<SampleFate>,
}

impl Sink for Collect {
    fn row(&mut self, row: &TrajectoryRow) {
        self.rows.push(*row);
    }
    fn channel(&mut self, fate: &SampleFate) {
        self.channel.push(*fate);
    }
}

/// The sampled model: each side an [`ArmLoop`], each direction a [`ChannelModel`] feeding the
/// other side's [`Receiver`], in the order a process does it (publish, release, finish).
fn run_sampled(sc: &Scenario, sink: &mut dyn Sink, audit: bool) -> Result<SimEnd, NonFinite> {
    let mut master = ArmLoop::new(sc, Side::Master);
    let mut slave = ArmLoop::new(sc, Side::Slave);
    if audit {
        master.audit();
        slave.audit();
    }
    // to_slave carries master samples (Tm), to_master slave samples (Ts).
    let mut m_to_s = ChannelModel::new(sc, Side::Master);
    let mut s_to_m = ChannelModel::new(sc, Side::Slave);
    let mut to_slave = Receiver::new(sc.master.x0_m);
    let mut to_master = Receiver::new(sc.slave.x0_m);
    for i in 0..=sc.steps {
        let pm = master.begin(i)?;
        let ps = slave.begin(i)?;
        for (p, model, rx) in [
            (&pm, &mut m_to_s, &mut to_slave),
            (&ps, &mut s_to_m, &mut to_master),
        ] {
            let d = model.decide(p.seq, p.t_send_s);
            // Every intact copy due within the run reaches the receiver (a corrupted one is
            // rejected there, so it is not handed over at all).
            for due_s in d.intact_dues() {
                if crate::tick::released_by(due_s, sc.duration_s) {
                    rx.push(due_s, p.seq, p.payload);
                }
            }
            sink.channel(&SampleFate::of(
                model.from(),
                p.seq,
                p.t_send_s,
                &d,
                sc.duration_s,
            ));
        }
        let t = sc.t_s(i);
        let om = master.finish(i, to_master.release(t));
        let os = slave.finish(i, to_slave.release(t));
        if let (Some(m), Some(s)) = (om.row, os.row) {
            sink.sides(&m, &s);
            sink.row(&TrajectoryRow::from_sides(sc, &m, &s));
        }
    }
    let end_s = sc.duration_s;
    let faults = Faults {
        master_link: master.link_stats(end_s),
        slave_link: slave.link_stats(end_s),
        master_saturated_ticks: master.saturated_ticks(),
        slave_saturated_ticks: slave.saturated_ticks(),
    };
    Ok(SimEnd {
        faults,
        contact: slave.contact(),
        ports: Some([master.energy().into(), slave.energy().into()]),
    })
}

/// Step-grid history of one side's position for the continuous model, kept back to the delay
/// bound only: memory follows the delay, not the run's length.
struct History {
    x0_m: Vec2,
    dt_s: f64,
    /// Positions at steps `first ..= first + x_m.len() - 1`.
    x_m: std::collections::VecDeque<Vec2>,
    first: usize,
    keep: usize,
}

impl History {
    /// A history read with delays up to `max_delay_s`.
    fn new(x0_m: Vec2, dt_s: f64, max_delay_s: f64) -> History {
        // A stage at `t in [t_n, t_n + dt]` reads `t - T(t) >= t_n - T_max`, at most
        // `ceil(T_max / dt) + 1` steps back; two more for the interpolation's right end and
        // the rounding of the division.
        let keep = (max_delay_s / dt_s).ceil() as usize + 3;
        History {
            x0_m,
            dt_s,
            x_m: std::collections::VecDeque::with_capacity(keep + 1),
            first: 0,
            keep,
        }
    }

    /// The position at the next step.
    fn push(&mut self, x_m: Vec2) {
        if self.x_m.len() == self.keep {
            self.x_m.pop_front();
            self.first += 1;
        }
        self.x_m.push_back(x_m);
    }

    /// The position at step `k` (kept by construction: `k` is never older than the bound).
    #[inline]
    fn at(&self, k: usize) -> Vec2 {
        self.x_m[k.max(self.first) - self.first]
    }

    /// Position at `tau_s`, which may lie inside the current step `(t_n, t_stage]`: there the
    /// stage's own position `x_stage` at `t_stage` closes the interpolation, which makes a zero
    /// delay exact.
    #[inline]
    fn read(&self, tau_s: f64, t_stage_s: f64, x_stage: Vec2) -> Vec2 {
        if tau_s <= 0.0 {
            return self.x0_m;
        }
        let n = self.first + self.x_m.len() - 1; // index of t_n, the start of the current step
        let t_n = n as f64 * self.dt_s;
        if tau_s >= t_n {
            let span = t_stage_s - t_n;
            if span <= 0.0 {
                return self.at(n);
            }
            let w = ((tau_s - t_n) / span).min(1.0);
            return self.at(n) + (x_stage - self.at(n)) * w;
        }
        // `tau_s > 0`, so truncation is `floor` (a library call on the baseline x86-64
        // target, which has no rounding instruction).
        let steps = tau_s / self.dt_s;
        let k = (steps as usize).min(n - 1);
        let w = steps - k as f64;
        self.at(k) + (self.at(k + 1) - self.at(k)) * w
    }
}

/// The continuous model has no samples, so no outages; saturation is counted.
fn run_continuous(sc: &Scenario, sink: &mut dyn Sink) -> Result<SimEnd, NonFinite> {
    let master = sc.arm_side(Side::Master);
    let slave = sc.arm_side(Side::Slave);
    let (km, ks) = (
        sc.master.controller.kinematics,
        sc.slave.controller.kinematics,
    );
    let (mut sm, mut ss) = (sc.master.initial_state(), sc.slave.initial_state());
    // The master's position is read through Tm, the slave's through Ts.
    let mut hm = History::new(sc.master.x0_m, sc.dt_s, sc.tm.upper_bound_s());
    let mut hs = History::new(sc.slave.x0_m, sc.dt_s, sc.ts.upper_bound_s());
    let mut faults = Faults::default();
    let mut contact = ContactMeter::default();
    for i in 0..=sc.steps {
        let t = sc.t_s(i);
        check(Side::Master, t, i, &sm)?;
        check(Side::Slave, t, i, &ss)?;
        // The frames of the step's start: its positions go to the histories, and RK4's first
        // stage is at this state, so it reuses them (bit for bit what it would make again).
        let fm0 = km.frame(sm.q_rad(), sm.qd_rad_s());
        let fs0 = ks.frame(ss.q_rad(), ss.qd_rad_s());
        let (xm, xs) = (fm0.x_m, fs0.x_m);
        if !slave.environment.is_empty() {
            let fe = slave.environment.force_n(fs0.x_m, fs0.xd_m_s);
            contact.tick(&slave.environment, t, sc.dt_s, fs0.x_m, fs0.xd_m_s, fe);
        }
        hm.push(xm);
        hs.push(xs);
        // Time-only inputs at the three distinct stage times; the first is also t itself.
        let times = rk4::stage_times(t, sc.dt_s);
        let tm = times.map(|t| sc.tm.delay_s(t));
        let ts = times.map(|t| sc.ts.delay_s(t));
        let log = i % sc.log_every == 0 || i == sc.steps;
        let limited =
            sc.master.controller.tau_max_nm.is_some() || sc.slave.controller.tau_max_nm.is_some();
        if log || (limited && i < sc.steps) {
            let rm = hs.read(t - ts[0], t, xs);
            let rs = hm.read(t - tm[0], t, xm);
            if log {
                sink.row(&row(sc, t, (&master, &sm, rm), (&slave, &ss, rs)));
            }
            if limited && i < sc.steps {
                faults.master_saturated_ticks +=
                    master.saturates(&sm, &StepInput::position(rm)) as u64;
                faults.slave_saturated_ticks +=
                    slave.saturates(&ss, &StepInput::position(rs)) as u64;
            }
        }
        if i == sc.steps {
            break;
        }
        let mut y = SVector::<f64, 12>::zeros();
        y.fixed_rows_mut::<6>(0).copy_from(&sm.0);
        y.fixed_rows_mut::<6>(6).copy_from(&ss.0);
        let ff_m = times.map(|t| master.time_force_n(t));
        let ff_s = times.map(|t| slave.time_force_n(t));
        let y = rk4::step_indexed(
            |k, t_stage, y: &SVector<f64, 12>| {
                let v = |i: usize| Vec2::new(y[i], y[i + 1]);
                // Stage index 0 is the first stage alone (the indices are 0, 1, 1, 2).
                let (fm, fs) = if k == 0 {
                    (fm0, fs0)
                } else {
                    (km.frame(v(0), v(2)), ks.frame(v(6), v(8)))
                };
                let rm = hs.read(t_stage - ts[k], t_stage, fs.x_m);
                let rs = hm.read(t_stage - tm[k], t_stage, fm.x_m);
                let mut dy = SVector::<f64, 12>::zeros();
                dy.fixed_rows_mut::<6>(0).copy_from(&master.derivative_at(
                    &fm,
                    v(4),
                    &StepInput::position(rm),
                    ff_m[k],
                ));
                dy.fixed_rows_mut::<6>(6).copy_from(&slave.derivative_at(
                    &fs,
                    v(10),
                    &StepInput::position(rs),
                    ff_s[k],
                ));
                dy
            },
            t,
            &y,
            sc.dt_s,
        );
        sm = master.finish_step(y.fixed_rows::<6>(0).into_owned());
        ss = slave.finish_step(y.fixed_rows::<6>(6).into_owned());
    }
    Ok(SimEnd {
        faults,
        contact: contact.stats(),
        ports: None,
    })
}
