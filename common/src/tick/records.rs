//! What a tick hands out: the sample it publishes, its log row and the law's signals, the
//! port's energy, and the snapshot a ROS 2 node publishes.

use crate::coupling::{Payload, PortObserver, WaveBudget};
use crate::link::LinkState;
use crate::side::SideOutputs;
use crate::Vec2;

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
    /// Its energy out through this port so far (with `tdpa`'s controller), net of the energy
    /// the port's spring stored at the start (`E_out - E_0`: what the other port must have
    /// paid for), J.
    pub energy_out_j: f64,
    /// The observed energy `E_0 + E_in(remote, delayed) - E_out`, J (after the passivity
    /// controller, `tdpa`; what it would be without one, the other laws).
    pub energy_observed_j: f64,
    /// The damping the passivity controller added over the step (`tdpa`), N s/m.
    pub pc_damping_n_s_m: f64,
    /// The work the network's forces did on the arm up to this tick, as RK4 integrated it,
    /// J: what the arm physically received through the coupling (zero unless the loop is
    /// audited, [`super::ArmLoop::audit`]; not logged to files).
    pub port_work_j: f64,
    /// The heat the side's own damper `-b x'` took from the arm so far, as RK4 integrated it,
    /// J (audited only, like `port_work_j`).
    pub damper_heat_j: f64,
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
    /// The slave's drift tank (`wave`): what its drift term may still give the arm beyond
    /// what the waves carried, J. It starts at the drift spring's store at the start's offset
    /// ([`crate::coupling::port_potential`]), is paid what each step's drift term gave
    /// ([`crate::coupling::drift_power`], as RK4 integrates it), and refilled by what it took and by
    /// the heat of the slave's damper up to its capacity ([`crate::coupling::drift_tank_after`]);
    /// never negative.
    pub drift_tank_j: f64,
    /// Steps the tank could not pay for, taken with the drift term off.
    pub drift_refused_ticks: u64,
}
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// The log row, on logged ticks.
    pub row: Option<SideRow>,
    /// The arm's state at this tick, on the ticks [`super::ArmLoop::snapshot_every`] asks for.
    pub snapshot: Option<Snapshot>,
    /// The link state, if it changed at this tick: `(before, now)`.
    pub link_change: Option<(LinkState, LinkState)>,
    /// The joint torque the actuators apply over the step from this tick, `u` (as
    /// [`Snapshot::effort_nm`]): what an arm outside the program is commanded, N m.
    pub effort_nm: Vec2,
}

/// What an arm is doing at one tick, joint space included: what a ROS 2 node publishes
/// (`sensor_msgs/JointState`, the tip's pose, the forces). Its outputs are the ones the tick's
/// log row carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Tick index.
    pub step: u64,
    /// `step * dt`, s.
    pub t_s: f64,
    /// Joint angles, rad.
    pub q_rad: Vec2,
    /// Joint rates, rad/s.
    pub qd_rad_s: Vec2,
    /// The joint torque the actuators apply over the step, `u` of `M q'' + ... = u` (the
    /// master's `tau_m`, the slave's `-tau_s`), N m.
    pub effort_nm: Vec2,
    /// The tick's outputs (position, velocity, forces).
    pub outputs: SideOutputs,
    /// The remote arm's position the tick used (the held sample's, as `<side>.csv`'s
    /// `remote_x1_m`, `remote_x2_m`), m.
    pub remote_x_m: Vec2,
    /// That sample's sequence number, the remote's tick it was taken at (`None`: no sample
    /// yet, the remote's start position).
    pub remote_seq: Option<u64>,
}
