//! The raw schema: what the file says, field for field. Serializable, so that the resolved
//! scenario can be written next to a run.

use crate::link::OnOutage;
use serde::{Deserialize, Serialize};

/// The file as written. Serializable so that the resolved scenario can be written next to a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    /// Run length and step.
    pub run: RawRun,
    /// The master side.
    pub master: RawSide,
    /// The slave side.
    pub slave: RawSide,
    /// `Tm(t)` and `Ts(t)`.
    pub delay: RawDelays,
    /// The operator's hand.
    pub operator: RawOperator,
    /// Channel impairments (loss, jitter, duplication, corruption, rate, reordering, outages),
    /// per direction; defaults to a perfect channel.
    #[serde(default, skip_serializing_if = "RawChannel::is_empty")]
    pub channel: RawChannel,
    /// What the arms do when their input goes silent.
    #[serde(default)]
    pub link: RawLink,
    /// What the slave's end effector can touch (default: free space).
    #[serde(default, skip_serializing_if = "RawEnvironment::is_empty")]
    pub environment: RawEnvironment,
    /// The coupling law and its own keys (default: the paper's (8)).
    #[serde(
        default,
        skip_serializing_if = "super::coupling::RawCoupling::is_default"
    )]
    pub coupling: super::coupling::RawCoupling,
    /// The arms as ROS 2 nodes (absent: off, unless a program's `--ros2` turns it on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<super::RawRos2>,
}

/// `[environment]`: the slave's surroundings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEnvironment {
    /// `[[environment.wall]]`: walls the slave's end effector can press into.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub wall: Vec<RawWall>,
    /// `[[environment.push]]`: forces on the slave's end effector over windows of time.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub push: Vec<RawPush>,
}

impl RawEnvironment {
    /// Free space, nothing pushing.
    pub fn is_empty(&self) -> bool {
        self.wall.is_empty() && self.push.is_empty()
    }
}

/// `[[environment.push]]`: `F_d(t) = force_n w(t - start_s)` on the slave's end effector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPush {
    /// The force at full strength, N.
    pub force_n: [f64; 2],
    /// When it starts, s, >= 0.
    pub start_s: f64,
    /// How long it lasts, ramps included, s, > 0.
    pub duration_s: f64,
    /// Each raised-cosine ramp, s (default 0: a step); two must fit in `duration_s`.
    #[serde(default)]
    pub ramp_s: f64,
}

/// The contact laws of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactLawName {
    /// `f = k d + b d'`, limited to pushing (the default).
    #[default]
    KelvinVoigt,
    /// `f = k d^p (1 + alpha d')`, limited to pushing.
    HuntCrossley,
}

/// `[[environment.wall]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawWall {
    /// A point on the wall's surface, m.
    pub point_m: [f64; 2],
    /// Normal pointing out of the wall into free space (normalised on load; zero is an error).
    pub normal: [f64; 2],
    /// Stiffness `k`, N/m (N/m^p for Hunt-Crossley), > 0.
    pub stiffness_n_m: f64,
    /// Damping `b`, N s/m, >= 0 (Kelvin-Voigt only; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_n_s_m: Option<f64>,
    /// `kelvin-voigt` (default) or `hunt-crossley`.
    #[serde(default)]
    pub law: ContactLawName,
    /// Hunt-Crossley exponent `p`, > 0 (default 1.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exponent: Option<f64>,
    /// Hunt-Crossley damping `alpha`, s/m, >= 0 (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_s_m: Option<f64>,
}

/// `[link]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLink {
    /// Silence after which an arm declares its input lost, s (default `0.1 + channel.jitter_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout_s: Option<f64>,
    /// What an arm does while its input is lost (default `hold`).
    #[serde(default)]
    pub on_outage: OnOutage,
}

/// `[[channel.outage]]`: a scheduled link outage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOutage {
    /// Start, s of simulation time.
    pub start_s: f64,
    /// Length, s.
    pub duration_s: f64,
    /// Which way: `master_to_slave`, `slave_to_master` or `both`.
    pub direction: OutageDirection,
}

/// Direction of a scheduled outage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutageDirection {
    /// Samples of the master are lost.
    MasterToSlave,
    /// Samples of the slave are lost.
    SlaveToMaster,
    /// Both.
    Both,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRun {
    /// Scenario name used in titles and folder names (default `"scenario"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Integration and control step, s (0.001 in the paper setup).
    pub dt_s: f64,
    /// Log one row every this many steps (default: a row at least every 10 ms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_every: Option<u32>,
}

/// `[master]` or `[slave]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSide {
    /// Initial end-effector position, m (at rest, elbow branch `q2 in (0, pi)`).
    pub x0_m: [f64; 2],
    /// Where the arm is: `model` (integrated in the program, the default) or `ros2` (outside
    /// it: a robot or a simulator over ROS 2, `[<side>.robot]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<super::PlantKind>,
    /// The true arm.
    pub arm: RawArm,
    /// The controller half.
    pub controller: RawController,
    /// `[<side>.robot]`: the topics of an arm outside the program (`plant = "ros2"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<super::RawRobot>,
}

/// `[<side>.arm]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawArm {
    /// kg, > 0.
    pub m1_kg: f64,
    /// kg, > 0.
    pub m2_kg: f64,
    /// m, > 0.
    pub l1_m: f64,
    /// m, > 0.
    pub l2_m: f64,
    /// m/s^2, >= 0.
    pub g_m_s2: f64,
}

/// The gravity modes of the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GravityMode {
    /// Exact `G_t` with the arm's true g.
    Known,
    /// `Ghat = 0`.
    None,
    /// The paper's law (10), transpose corrected.
    Adaptive,
    /// Our filtered law with projection (not in the paper).
    AdaptiveFiltered,
}

impl GravityMode {
    /// The name used in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            GravityMode::Known => "known",
            GravityMode::None => "none",
            GravityMode::Adaptive => "adaptive",
            GravityMode::AdaptiveFiltered => "adaptive-filtered",
        }
    }
}

fn default_gamma() -> [f64; 2] {
    [0.1, 0.1]
}

/// `[<side>.controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawController {
    /// Position gain `Km`/`Ks`, N/m, > 0.
    pub k: f64,
    /// Damping `Bm`/`Bs`, N s/m, > 0.
    pub b: f64,
    /// Gravity mode.
    pub gravity: GravityMode,
    /// Diagonal of `Gamma` (default `[0.1, 0.1]`), > 0.
    #[serde(default = "default_gamma")]
    pub gamma: [f64; 2],
    /// Initial estimate `a_hat(0)`, N m (default zero).
    #[serde(default)]
    pub a_hat0: [f64; 2],
    /// Position-error weight of `adaptive-filtered`, 1/(m^2 s), >= 0 (required there): it
    /// scales `J^T e` (m^2) to the unit of `R^T q'` (1/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Projection box lower corner of `adaptive-filtered`, N m (required there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_min: Option<[f64; 2]>,
    /// Projection box upper corner of `adaptive-filtered`, N m (required there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_max: Option<[f64; 2]>,
    /// Actuator limit: each joint torque is clamped to `[-tau_max_nm, tau_max_nm]`, N m
    /// (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau_max_nm: Option<f64>,
}

/// `[delay]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDelays {
    /// `Tm(t)`: what a master sample suffers on its way to the slave (or from a netem line's
    /// `delay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub master_to_slave: Option<RawDelay>,
    /// `Ts(t)`: what a slave sample suffers on its way to the master (or from a netem line's
    /// `delay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slave_to_master: Option<RawDelay>,
}

/// `[delay.<direction>]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum RawDelay {
    /// `T = delay_s`.
    Constant {
        /// s, >= 0.
        delay_s: f64,
    },
    /// `T = offset_s + amplitude_s sin(omega_rad_s t + phase_rad)`.
    Sinusoid {
        /// s.
        offset_s: f64,
        /// s, `|amplitude_s| <= offset_s`.
        amplitude_s: f64,
        /// rad/s.
        omega_rad_s: f64,
        /// rad (default 0).
        #[serde(default)]
        phase_rad: f64,
    },
    /// Piecewise-linear `[[t_s, delay_s], ...]`, strictly increasing `t_s`.
    Trace {
        /// The points.
        points: Vec<[f64; 2]>,
    },
    /// A recorded delay per sample, replayed in order and looping.
    PacketTrace {
        /// One delay per sample, s, >= 0 (a lost sample's entry is ignored).
        delays_s: Vec<f64>,
        /// Indices of the samples the trace records as lost.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        lost: Vec<u64>,
    },
    /// A CSV of measured delays, read by the program that loads the scenario (the path is
    /// relative to the scenario file) and written into the resolved scenario as `trace`
    /// (`mode = "interpolate"`, rows `t_s,delay_s`) or `packet-trace` (`mode = "per-packet"`,
    /// the `delay_s` column in order).
    TraceFile {
        /// The CSV file.
        file: String,
        /// `interpolate` (default) or `per-packet`.
        #[serde(default)]
        mode: TraceMode,
    },
}

/// How a trace file is replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TraceMode {
    /// Piecewise linear in time, like `trace`.
    #[default]
    Interpolate,
    /// One delay per sample, in order, looping.
    PerPacket,
}

/// `[operator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum RawOperator {
    /// No hand.
    None,
    /// The notes' default.
    Rotating {
        /// N.
        amplitude_n: f64,
        /// rad/s.
        omega_rad_s: f64,
        /// s.
        active_s: f64,
        /// s.
        ramp_s: f64,
    },
    /// Constant force with ramps.
    Constant {
        /// N.
        force_n: [f64; 2],
        /// s.
        active_s: f64,
        /// s (default 0.5).
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    /// Spring-damper hand pulling toward a target on a circle.
    Impedance {
        /// m.
        center_m: [f64; 2],
        /// m (default 0: a fixed target).
        #[serde(default)]
        radius_m: f64,
        /// rad/s (default 0).
        #[serde(default)]
        omega_rad_s: f64,
        /// N/m, >= 0.
        stiffness_n_m: f64,
        /// N s/m, >= 0.
        damping_n_s_m: f64,
    },
    /// A person's hand: the impedance hand with a target moved from outside while the run
    /// goes (`teleop run` only; see `common::hand`).
    Live {
        /// The target before any input, m.
        start_m: [f64; 2],
        /// N/m, >= 0.
        stiffness_n_m: f64,
        /// N s/m, >= 0.
        damping_n_s_m: f64,
        /// The workspace: a disc of this radius around the base, m (default 0.95 of the
        /// slave's reach).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reach_m: Option<f64>,
        /// The speed at which the target moves to a clicked point, m/s (default 0.5).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rate_m_s: Option<f64>,
        /// A velocity command lasts this long after the last one, s (default 0.3).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        hold_s: Option<f64>,
        /// The keyboard's step per arrow key, m (default 0.01).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        step_m: Option<f64>,
    },
    /// A live session replayed: the same hand, its target set to `targets` at their ticks.
    Recorded {
        /// The target before the first entry, m.
        start_m: [f64; 2],
        /// N/m, >= 0.
        stiffness_n_m: f64,
        /// N s/m, >= 0.
        damping_n_s_m: f64,
        /// `[tick, x1_m, x2_m]`, ticks strictly increasing: from that tick on, the target.
        #[serde(default)]
        targets: Vec<[f64; 3]>,
    },
}

fn default_ramp() -> f64 {
    0.5
}

/// How the channel emulator may reorder samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reorder {
    /// A sample is never delivered before one sent earlier in the same direction (jitter that
    /// would reorder is absorbed by holding the later sample back).
    #[default]
    KeepOrder,
    /// Each sample is delivered at its own due time, in whatever order that gives.
    Allow,
}

/// `[channel]`, and `[channel.master_to_slave]`, `[channel.slave_to_master]`: the same keys
/// for one direction, each overriding the `[channel]` value (scheduled outages only in
/// `[channel]`). Every key is optional; see `common::channel` for what each does.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChannel {
    /// Probability that a sample is lost at random, in `[0, 1)` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss_probability: Option<f64>,
    /// Rank correlation of successive loss draws, in `[0, 1)` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss_correlation: Option<f64>,
    /// netem's Gilbert-Elliott loss instead of independent loss.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gilbert_elliott: Option<RawGilbertElliott>,
    /// Jitter scale, s (default 0): `[0, jitter_s)` for `uniform`, the standard-deviation-like
    /// sigma of netem's tables otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_s: Option<f64>,
    /// `uniform` (default), `normal`, `pareto` or `paretonormal`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_distribution: Option<crate::channel::JitterDistribution>,
    /// Rank correlation of successive jitter draws, in `[0, 1)` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter_correlation: Option<f64>,
    /// Reorder policy (default `keep-order`; a netem line implies `allow`, netem's behaviour).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reorder: Option<Reorder>,
    /// Seed of the direction's draws (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Probability that a sample is sent twice, in `[0, 1]` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_probability: Option<f64>,
    /// Probability that a bit of a sample's first copy is flipped, in `[0, 1]` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corrupt_probability: Option<f64>,
    /// Link rate, bit/s (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_bits_s: Option<f64>,
    /// Packet size the rate applies to, bytes (default 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub packet_bytes: Option<u32>,
    /// Copies that may wait in the channel at once; more are dropped (default: none, or
    /// netem's 1 000 when a rate is set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_packets: Option<u64>,
    /// The same, spelt as a `tc netem` line (see `common::channel::netem`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub netem: Option<String>,
    /// Scheduled outages (`[channel]` only): samples sent inside a window are lost.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outage: Vec<RawOutage>,
    /// Master-to-slave overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub master_to_slave: Option<Box<RawChannel>>,
    /// Slave-to-master overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slave_to_master: Option<Box<RawChannel>>,
}

impl RawChannel {
    /// Nothing set.
    pub fn is_empty(&self) -> bool {
        *self == RawChannel::default()
    }
}

/// `[channel.gilbert_elliott]`: netem's `gemodel p r 1-h 1-k`, as fractions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGilbertElliott {
    /// Good to bad, per sample.
    pub p: f64,
    /// Bad to good, per sample (default `1 - p`, tc's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<f64>,
    /// Loss in the bad state (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub one_minus_h: Option<f64>,
    /// Loss in the good state (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub one_minus_k: Option<f64>,
}
