//! An arm's files: `<side>.csv` (one [`ArmRow`] per logged tick, written as the run goes) and
//! `<side>.json` (its [`ArmReport`], written at the end).

use crate::timing::Spread;
use crate::ClockMode;
use common::link::LinkState;
use common::tick::SideRow;
use common::Vec2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One logged tick of an arm: the `<side>.csv` row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmRow {
    /// Tick index.
    pub step: u64,
    /// `step * dt`, s.
    pub t_s: f64,
    /// Position, m.
    pub x1_m: f64,
    /// Position, m.
    pub x2_m: f64,
    /// Velocity, m/s.
    pub v1_m_s: f64,
    /// Velocity, m/s.
    pub v2_m_s: f64,
    /// The remote position used, m.
    pub remote_x1_m: f64,
    /// The remote position used, m.
    pub remote_x2_m: f64,
    /// Sequence number of the remote sample used (-1: the remote's initial position).
    pub remote_seq: i64,
    /// The paper's torque (8), N m.
    pub tau1_nm: f64,
    /// The paper's torque (8), N m.
    pub tau2_nm: f64,
    /// Gravity estimate in use, N m.
    pub ahat1: f64,
    /// Gravity estimate in use, N m.
    pub ahat2: f64,
    /// Operator force (master), N.
    pub fh1_n: f64,
    /// Operator force (master), N.
    pub fh2_n: f64,
    /// The environment's force on the end effector (slave), N.
    #[serde(default)]
    pub fe1_n: f64,
    /// The environment's force on the end effector (slave), N.
    #[serde(default)]
    pub fe2_n: f64,
    /// The coupling force of the half of (8) (master: what the operator feels), N.
    #[serde(default)]
    pub fc1_n: f64,
    /// The coupling force of the half of (8) (master: what the operator feels), N.
    #[serde(default)]
    pub fc2_n: f64,
    /// How late this tick started, us.
    pub lateness_us: f64,
    /// The link supervisor's view of the arm's input (`waiting`, `up`, `lost`).
    #[serde(default = "link_up")]
    pub link: LinkState,
    /// The coupling law's signals (`common::tick::LawSignals`): the wave sent, sqrt(W).
    #[serde(default)]
    pub wave_out1: f64,
    /// The wave sent, sqrt(W).
    #[serde(default)]
    pub wave_out2: f64,
    /// The wave used over the step, after the budget, sqrt(W).
    #[serde(default)]
    pub wave_in1: f64,
    /// The wave used over the step, after the budget, sqrt(W).
    #[serde(default)]
    pub wave_in2: f64,
    /// Energy of the waves sent so far, J.
    #[serde(default)]
    pub wave_sent_j: f64,
    /// Energy of the waves used so far, J.
    #[serde(default)]
    pub wave_used_j: f64,
    /// The passivity observer's energy in through this port so far, J.
    #[serde(default)]
    pub energy_in_j: f64,
    /// Its energy out through this port so far, net of `tdpa`'s controller, J.
    #[serde(default)]
    pub energy_out_j: f64,
    /// The observed energy (after `tdpa`'s controller), J.
    #[serde(default)]
    pub energy_observed_j: f64,
    /// The damping `tdpa`'s controller added over the step, N s/m.
    #[serde(default)]
    pub pc_damping_n_s_m: f64,
}

fn link_up() -> LinkState {
    LinkState::Up
}

/// Tick timing of an arm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Steps taken (`duration / dt` for a complete run).
    pub ticks: u64,
    /// Ticks that started more than `net::arm_node::LATE_THRESHOLD_NS` (100 us) after their deadline.
    pub late_ticks: u64,
    /// Tick lateness, us.
    pub lateness_us: Spread,
}

/// What an arm writes to `<side>.json` at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmReport {
    /// `master` or `slave`.
    pub side: String,
    /// All ticks ran.
    pub completed: bool,
    /// Why not, if not.
    pub reason: Option<String>,
    /// t = 0, ns since the Unix epoch.
    pub epoch_unix_ns: u64,
    /// `real` or `lockstep` (then the timing figures are virtual and mean nothing).
    #[serde(default)]
    pub clock: ClockMode,
    /// Tick timing.
    pub timing: Timing,
    /// Wall-clock time from the first tick to the end of the last, s (in lockstep: how fast
    /// virtual time ran).
    #[serde(default)]
    pub loop_wall_s: f64,
    /// The delayed input.
    pub inbox: InboxReport,
    /// Samples handed to the sender.
    pub published: u64,
    /// Samples dropped because the sender's queue was full (the link was cut or congested
    /// for longer than the queue holds).
    #[serde(default)]
    pub send_overflow: u64,
    /// Telemetry items (rows, log lines) dropped at a full queue (real time only).
    #[serde(default)]
    pub telemetry_dropped: u64,
    /// CPU time of the process, s (user + system).
    pub cpu_time_s: f64,
    /// Peak resident memory of the process, MB.
    #[serde(default)]
    pub peak_rss_mb: f64,
    /// Outages of the input.
    pub link: common::link::OutageStats,
    /// Ticks at which the law asked for more than `tau_max_nm`.
    pub saturated_ticks: u64,
    /// Contact with the environment (slave; zeros in free space).
    #[serde(default)]
    pub contact: common::environment::ContactStats,
    /// The port's energy figures (its passivity observer, `tdpa`'s controller, `wave`'s
    /// budget).
    #[serde(default)]
    pub port: common::metrics::passivity::PortFigures,
    /// A person's hand (the master of `[operator] kind = "live"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<HandReport>,
    /// The live session was ended early (`q`): its last tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended_early_at_tick: Option<u64>,
    /// The arm's ROS 2 node (`[ros2]` or `--ros2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<Ros2Report>,
    /// The arm outside the program (`plant = "ros2"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantReport>,
}

/// `plant` of `<side>.json`: an arm outside the program, over ROS 2 (`plant = "ros2"`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantReport {
    /// Where its joint states came from.
    pub joint_states: String,
    /// Where its efforts went.
    pub commands: String,
    /// The bound past which a state counts as an outage, s.
    pub max_state_age_s: f64,
    /// Joint states that arrived.
    pub states_received: u64,
    /// Refused, by reason (`type`, `cdr`, `names`, `lengths`, `value`): never applied.
    pub states_refused: std::collections::BTreeMap<String, u64>,
    /// Ticks that ran on a measured state (fresh or held, within the bound).
    pub measured_ticks: u64,
    /// Ticks whose newest state was older than the bound, or that had none: outages of the
    /// plant (`[link] on_outage` applied).
    pub outage_ticks: u64,
    /// The plant's outages (runs of such ticks).
    pub outages: u64,
    /// The newest state's age at each tick that had one (its stamp to the tick), ms.
    pub state_age_ms: crate::timing::Spread,
    /// Effort commands published, one per tick.
    pub commands_published: u64,
    /// Commands dropped because the publishing thread's queue was full.
    pub commands_dropped: u64,
    /// Puts that failed.
    pub command_errors: u64,
}

/// `ros2` of `<side>.json`: what the arm's ROS 2 node published.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Ros2Report {
    /// Ticks published (each as every message of the node).
    pub published: u64,
    /// Ticks dropped because the node's queue was full (it never holds the loop up).
    pub dropped: u64,
    /// Puts that failed.
    pub errors: u64,
}

/// `hand` of `master.json`: what a person's inputs did.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HandReport {
    /// Inputs that arrived on the operator topic.
    pub received: u64,
    /// Refused, by reason (`checksum`, `value`, `malformed`, `session`, ...).
    pub refused: std::collections::BTreeMap<String, u64>,
    /// Dropped because more than a tick's queue arrived before the next tick.
    pub flood_dropped: u64,
    /// Targets pulled back onto the workspace.
    pub clamped: u64,
    /// Ticks at which the target changed (rows of `operator.csv`).
    pub targets: u64,
    /// From an input's sending to the tick that used it, us.
    pub latency_us: crate::timing::Spread,
}

impl ArmRow {
    /// The row of a logged tick, with its lateness.
    pub fn of(r: &SideRow, lateness_us: f64) -> ArmRow {
        ArmRow {
            step: r.step,
            t_s: r.t_s,
            x1_m: r.x_m[0],
            x2_m: r.x_m[1],
            v1_m_s: r.xd_m_s[0],
            v2_m_s: r.xd_m_s[1],
            remote_x1_m: r.remote_x_m[0],
            remote_x2_m: r.remote_x_m[1],
            remote_seq: r.remote_seq.map_or(-1, |s| s as i64),
            tau1_nm: r.tau_nm[0],
            tau2_nm: r.tau_nm[1],
            ahat1: r.a_hat[0],
            ahat2: r.a_hat[1],
            fh1_n: r.f_h_n[0],
            fh2_n: r.f_h_n[1],
            fe1_n: r.f_env_n[0],
            fe2_n: r.f_env_n[1],
            fc1_n: r.f_coupling_n[0],
            fc2_n: r.f_coupling_n[1],
            lateness_us,
            link: r.link,
            wave_out1: r.law.wave_out[0],
            wave_out2: r.law.wave_out[1],
            wave_in1: r.law.wave_in[0],
            wave_in2: r.law.wave_in[1],
            wave_sent_j: r.law.wave_sent_j,
            wave_used_j: r.law.wave_used_j,
            energy_in_j: r.law.energy_in_j,
            energy_out_j: r.law.energy_out_j,
            energy_observed_j: r.law.energy_observed_j,
            pc_damping_n_s_m: r.law.pc_damping_n_s_m,
        }
    }

    /// The law's numbers of the row, in column order (for checking them).
    pub fn law_values(&self) -> [f64; 10] {
        [
            self.wave_out1,
            self.wave_out2,
            self.wave_in1,
            self.wave_in2,
            self.wave_sent_j,
            self.wave_used_j,
            self.energy_in_j,
            self.energy_out_j,
            self.energy_observed_j,
            self.pc_damping_n_s_m,
        ]
    }

    /// The arm's own log row, as the offline model produces it.
    pub fn side_row(&self) -> SideRow {
        SideRow {
            step: self.step,
            t_s: self.t_s,
            x_m: Vec2::new(self.x1_m, self.x2_m),
            xd_m_s: Vec2::new(self.v1_m_s, self.v2_m_s),
            remote_x_m: Vec2::new(self.remote_x1_m, self.remote_x2_m),
            remote_seq: u64::try_from(self.remote_seq).ok(),
            tau_nm: Vec2::new(self.tau1_nm, self.tau2_nm),
            a_hat: Vec2::new(self.ahat1, self.ahat2),
            f_h_n: Vec2::new(self.fh1_n, self.fh2_n),
            f_env_n: Vec2::new(self.fe1_n, self.fe2_n),
            f_coupling_n: Vec2::new(self.fc1_n, self.fc2_n),
            link: self.link,
            law: common::tick::LawSignals {
                wave_out: Vec2::new(self.wave_out1, self.wave_out2),
                wave_in: Vec2::new(self.wave_in1, self.wave_in2),
                wave_sent_j: self.wave_sent_j,
                wave_used_j: self.wave_used_j,
                energy_in_j: self.energy_in_j,
                energy_out_j: self.energy_out_j,
                energy_observed_j: self.energy_observed_j,
                pc_damping_n_s_m: self.pc_damping_n_s_m,
                // Not logged: only an audited offline run measures it.
                port_work_j: 0.0,
                damper_heat_j: 0.0,
            },
        }
    }
}

/// What an inbox saw, for the arm's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InboxReport {
    /// Samples accepted into the receiver.
    pub accepted: u64,
    /// Accepted samples that arrived after their due tick had been read: used one tick (or
    /// more) late. Zero in lockstep.
    pub late: u64,
    /// How late the latest of them arrived after its due instant, us (real time).
    pub late_max_us: f64,
    /// Released samples older than or equal to the held one (duplicates, reordering): not
    /// applied.
    pub stale: u64,
    /// Refused payloads by reason (`empty`, `version`, `kind`, `checksum`, `malformed`,
    /// `length`, `value`, `session`, `time`, `due`).
    pub rejected: BTreeMap<String, u64>,
    /// How long before its due instant each accepted sample arrived, us (real time; the
    /// emulator's lead minus the hop; negative: late).
    pub arrival_lead_us: Spread,
    /// Lockstep grants received.
    pub grants: u64,
}
