//! The scenario file (TOML, schema v1): parsed with serde into raw structs that mirror the file
//! (`deny_unknown_fields`), then validated into typed configuration that the rest of the code
//! uses. Every error names the key and the value (`slave.arm.l1_m: must be > 0, got -0.5`).
//!
//! Parsing works on strings and TOML tables; reading files is the caller's business.

use crate::arm::{ArmParams, Kinematics};
use crate::controller::{ControllerHalf, GravityEstimator};
use crate::delay::DelayProfile;
use crate::link::OnOutage;
use crate::operator::Operator;
use crate::side::{ArmSide, SideState};
use crate::{Side, Vec2};
use serde::{Deserialize, Serialize};

/// The paper's setup (Section 4, slave g = 5, adaptive), also the default scenario.
pub const PAPER_TOML: &str = include_str!("paper.toml");

/// A scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A key has a bad value, a bad type, or should not be there.
    #[error("{key}: {message}")]
    Invalid {
        /// Dotted path of the key, e.g. `slave.arm.m1_kg`.
        key: String,
        /// What is wrong, with the value.
        message: String,
    },
    /// The text is not TOML.
    #[error("not valid TOML: {0}")]
    Syntax(String),
    /// A `--set KEY=VALUE` could not be applied.
    #[error("--set {assignment:?}: {message}")]
    Override {
        /// The assignment as given.
        assignment: String,
        /// Why it was refused.
        message: String,
    },
}

fn invalid(key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Raw schema: what the file says.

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
    /// Channel emulator options (loss, jitter, reordering, outages); defaults to a perfect
    /// channel.
    #[serde(default)]
    pub channel: RawChannel,
    /// What the arms do when their input goes silent.
    #[serde(default)]
    pub link: RawLink,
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
    /// The true arm.
    pub arm: RawArm,
    /// The controller half.
    pub controller: RawController,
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
    /// Position-error weight of `adaptive-filtered`, 1/s, >= 0 (required there).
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
    /// `Tm(t)`: what a master sample suffers on its way to the slave.
    pub master_to_slave: RawDelay,
    /// `Ts(t)`: what a slave sample suffers on its way to the master.
    pub slave_to_master: RawDelay,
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

/// `[channel]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChannel {
    /// Probability that a sample is dropped, in `[0, 1)` (default 0).
    #[serde(default)]
    pub loss_probability: f64,
    /// Extra random delay, uniform in `[0, jitter_s]`, s (default 0).
    #[serde(default)]
    pub jitter_s: f64,
    /// Reorder policy (default `keep-order`).
    #[serde(default)]
    pub reorder: Reorder,
    /// Seed of the loss and jitter random stream (default 1).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Scheduled outages: samples sent inside a window are lost.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outage: Vec<RawOutage>,
}

fn default_seed() -> u64 {
    1
}

impl Default for RawChannel {
    fn default() -> Self {
        RawChannel {
            loss_probability: 0.0,
            jitter_s: 0.0,
            reorder: Reorder::KeepOrder,
            seed: default_seed(),
            outage: Vec::new(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Typed configuration: what the code uses.

/// One side, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct SideConfig {
    /// Which side.
    pub side: Side,
    /// Initial position, m.
    pub x0_m: Vec2,
    /// Initial joint angles from inverse kinematics, rad.
    pub q0_rad: Vec2,
    /// The true arm.
    pub arm: ArmParams,
    /// The controller half.
    pub controller: ControllerHalf,
    /// The gravity mode, as named in the file.
    pub gravity_mode: GravityMode,
    /// `a_hat(0)` as configured, N m.
    pub a_hat0: Vec2,
}

impl SideConfig {
    /// The closed-loop side with its operator (`Operator::None` for the slave).
    pub fn arm_side(&self, operator: Operator) -> ArmSide {
        ArmSide {
            arm: self.arm,
            controller: self.controller,
            operator,
        }
    }

    /// The state at t = 0: at rest at `q0`, with the half's initial estimate.
    pub fn initial_state(&self) -> SideState {
        SideState::at_rest(self.q0_rad, self.controller.initial_a_hat(self.a_hat0))
    }
}

/// A scheduled outage, validated: samples sent by `from` in `[start_s, end_s)` are lost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outage {
    /// Whose samples are lost.
    pub from: Option<Side>,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
}

/// Link supervision, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Silence that counts as an outage, s.
    pub timeout_s: f64,
    /// What an arm does meanwhile.
    pub on_outage: OnOutage,
}

/// Channel options, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelConfig {
    /// Drop probability in `[0, 1)`.
    pub loss_probability: f64,
    /// Extra uniform jitter, s.
    pub jitter_s: f64,
    /// Reorder policy.
    pub reorder: Reorder,
    /// Random seed.
    pub seed: u64,
    /// Scheduled outages.
    pub outages: Vec<Outage>,
}

impl ChannelConfig {
    /// Is a sample sent by `from` at `t_send_s` lost to a scheduled outage?
    pub fn in_outage(&self, from: Side, t_send_s: f64) -> bool {
        self.outages.iter().any(|o| {
            o.from.is_none_or(|f| f == from) && t_send_s >= o.start_s && t_send_s < o.end_s
        })
    }
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name for titles and folders.
    pub name: String,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Step, s.
    pub dt_s: f64,
    /// Number of steps, `round(duration / dt)`.
    pub steps: u64,
    /// Log every this many steps.
    pub log_every: u64,
    /// The master side.
    pub master: SideConfig,
    /// The slave side.
    pub slave: SideConfig,
    /// `Tm(t)`, master to slave.
    pub tm: DelayProfile,
    /// `Ts(t)`, slave to master.
    pub ts: DelayProfile,
    /// The operator.
    pub operator: Operator,
    /// Channel emulator options.
    pub channel: ChannelConfig,
    /// Link supervision.
    pub link: LinkConfig,
    /// The raw form, for writing the resolved scenario back out.
    pub raw: RawScenario,
}

impl Scenario {
    /// The built-in paper scenario.
    pub fn paper() -> Scenario {
        Scenario::from_toml_str(PAPER_TOML, &[]).expect("the built-in paper scenario is valid")
    }

    /// Parse and validate a scenario text with `KEY=VALUE` overrides applied in order.
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::Syntax(e.to_string()))?;
        for assignment in overrides {
            apply_override(&mut table, assignment)?;
        }
        Scenario::from_table(table)
    }

    /// Validate a TOML table.
    pub fn from_table(table: toml::Table) -> Result<Scenario, ScenarioError> {
        let raw: RawScenario = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| {
                let key = e.path().to_string();
                invalid(
                    if key == "." { "scenario".into() } else { key },
                    e.into_inner().to_string(),
                )
            })?;
        Scenario::from_raw(raw)
    }

    /// Validate raw structs.
    pub fn from_raw(raw: RawScenario) -> Result<Scenario, ScenarioError> {
        let run = &raw.run;
        let duration_s = positive("run.duration_s", run.duration_s)?;
        let dt_s = positive("run.dt_s", run.dt_s)?;
        if dt_s > duration_s {
            return Err(invalid(
                "run.dt_s",
                format!("must not exceed run.duration_s = {duration_s}, got {dt_s}"),
            ));
        }
        let steps = (duration_s / dt_s).round() as u64;
        let log_every = match run.log_every {
            Some(0) => return Err(invalid("run.log_every", "must be >= 1, got 0")),
            Some(n) => n as u64,
            // A row at least every 10 ms.
            None => ((0.01 / dt_s).floor() as u64).max(1),
        };
        let master = side_config(Side::Master, &raw.master)?;
        let slave = side_config(Side::Slave, &raw.slave)?;
        let tm = delay_profile("delay.master_to_slave", &raw.delay.master_to_slave)?;
        let ts = delay_profile("delay.slave_to_master", &raw.delay.slave_to_master)?;
        let operator = operator(&raw.operator)?;
        let channel = channel(&raw.channel)?;
        let timeout_s = match raw.link.timeout_s {
            Some(t) => positive("link.timeout_s", t)?,
            None => 0.1 + channel.jitter_s,
        };
        let link = LinkConfig {
            timeout_s,
            on_outage: raw.link.on_outage,
        };
        Ok(Scenario {
            name: run.name.clone().unwrap_or_else(|| "scenario".into()),
            duration_s,
            dt_s,
            steps,
            log_every,
            master,
            slave,
            tm,
            ts,
            operator,
            channel,
            link,
            raw,
        })
    }

    /// The resolved scenario as TOML (after overrides), ready to be written next to a run.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(&self.raw).expect("a validated scenario serializes")
    }

    /// A side's configuration.
    pub fn side(&self, side: Side) -> &SideConfig {
        match side {
            Side::Master => &self.master,
            Side::Slave => &self.slave,
        }
    }

    /// A side in closed loop: the master gets the operator, the slave none.
    pub fn arm_side(&self, side: Side) -> ArmSide {
        match side {
            Side::Master => self.master.arm_side(self.operator),
            Side::Slave => self.slave.arm_side(Operator::None),
        }
    }

    /// The delay a sample sent by `from` suffers: `Tm` from the master, `Ts` from the slave.
    pub fn delay_from(&self, from: Side) -> &DelayProfile {
        match from {
            Side::Master => &self.tm,
            Side::Slave => &self.ts,
        }
    }

    /// Time of step `i`, s. Computed as a product, never accumulated, so every program that
    /// steps the same scenario agrees on every bit of every time stamp.
    #[inline]
    pub fn t_s(&self, i: u64) -> f64 {
        i as f64 * self.dt_s
    }
}

/// Apply `KEY=VALUE`: `KEY` is a dotted path, `VALUE` a TOML value (`1.0`, `"none"`,
/// `[4.0, 4.0]`); a value that is not TOML is taken as a bare string, so `gravity=none` works.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ScenarioError> {
    let fail = |message: String| ScenarioError::Override {
        assignment: assignment.to_string(),
        message,
    };
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| fail("expected KEY=VALUE".into()))?;
    let key = key.trim();
    let value = value.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if key.is_empty() || parts.iter().any(|p| p.is_empty()) {
        return Err(fail(format!("bad key {key:?}")));
    }
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").expect("the table has v"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let (last, path) = parts.split_last().expect("non-empty");
    let mut cur = table;
    for (i, p) in path.iter().enumerate() {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| fail(format!("{} is not a table", parts[..=i].join("."))))?;
    }
    cur.insert(last.to_string(), parsed);
    Ok(())
}

fn finite(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be finite, got {v}")))
    }
}

fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be > 0, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, ScenarioError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be >= 0, got {v}")))
    }
}

fn vec2(key: &str, v: [f64; 2]) -> Result<Vec2, ScenarioError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(Vec2::new(v[0], v[1]))
    } else {
        Err(invalid(key, format!("must be finite, got {v:?}")))
    }
}

fn side_config(side: Side, raw: &RawSide) -> Result<SideConfig, ScenarioError> {
    let p = side.name();
    let arm = ArmParams {
        m1_kg: positive(&format!("{p}.arm.m1_kg"), raw.arm.m1_kg)?,
        m2_kg: positive(&format!("{p}.arm.m2_kg"), raw.arm.m2_kg)?,
        l1_m: positive(&format!("{p}.arm.l1_m"), raw.arm.l1_m)?,
        l2_m: positive(&format!("{p}.arm.l2_m"), raw.arm.l2_m)?,
        g_m_s2: non_negative(&format!("{p}.arm.g_m_s2"), raw.arm.g_m_s2)?,
    };
    let x0_m = vec2(&format!("{p}.x0_m"), raw.x0_m)?;
    let kinematics: Kinematics = arm.kinematics();
    let q0_rad = kinematics
        .inverse(x0_m)
        .map_err(|e| invalid(format!("{p}.x0_m"), format!("{e}, got {:?}", raw.x0_m)))?;
    let c = &raw.controller;
    let k = positive(&format!("{p}.controller.k"), c.k)?;
    let b = positive(&format!("{p}.controller.b"), c.b)?;
    let gamma_key = format!("{p}.controller.gamma");
    let gamma = vec2(&gamma_key, c.gamma)?;
    let a_hat0 = vec2(&format!("{p}.controller.a_hat0"), c.a_hat0)?;
    let adaptive = matches!(
        c.gravity,
        GravityMode::Adaptive | GravityMode::AdaptiveFiltered
    );
    if adaptive && gamma.iter().any(|g| *g <= 0.0) {
        return Err(invalid(
            &gamma_key,
            format!("must be > 0 in every component, got {:?}", c.gamma),
        ));
    }
    let gravity = match c.gravity {
        GravityMode::Known => GravityEstimator::Known {
            a_true: arm.gravity_params(),
        },
        GravityMode::None => GravityEstimator::None,
        GravityMode::Adaptive => GravityEstimator::Adaptive { gamma },
        GravityMode::AdaptiveFiltered => {
            let need = |name: &str| {
                invalid(
                    format!("{p}.controller.{name}"),
                    "required when gravity = \"adaptive-filtered\"",
                )
            };
            let lambda = non_negative(
                &format!("{p}.controller.lambda"),
                c.lambda.ok_or_else(|| need("lambda"))?,
            )?;
            let a_min = vec2(
                &format!("{p}.controller.a_min"),
                c.a_min.ok_or_else(|| need("a_min"))?,
            )?;
            let a_max = vec2(
                &format!("{p}.controller.a_max"),
                c.a_max.ok_or_else(|| need("a_max"))?,
            )?;
            if (0..2).any(|i| a_min[i] > a_max[i]) {
                return Err(invalid(
                    format!("{p}.controller.a_max"),
                    format!(
                        "must be >= a_min = {:?} in every component, got {:?}",
                        c.a_min.unwrap_or_default(),
                        c.a_max.unwrap_or_default()
                    ),
                ));
            }
            GravityEstimator::AdaptiveFiltered {
                gamma,
                lambda,
                a_min,
                a_max,
            }
        }
    };
    let tau_max_nm = match c.tau_max_nm {
        Some(t) => Some(positive(&format!("{p}.controller.tau_max_nm"), t)?),
        None => None,
    };
    Ok(SideConfig {
        side,
        x0_m,
        q0_rad,
        arm,
        controller: ControllerHalf {
            side,
            kinematics,
            k,
            b,
            gravity,
            tau_max_nm,
        },
        gravity_mode: c.gravity,
        a_hat0,
    })
}

fn delay_profile(key: &str, raw: &RawDelay) -> Result<DelayProfile, ScenarioError> {
    Ok(match *raw {
        RawDelay::Constant { delay_s } => DelayProfile::Constant {
            delay_s: non_negative(&format!("{key}.delay_s"), delay_s)?,
        },
        RawDelay::Sinusoid {
            offset_s,
            amplitude_s,
            omega_rad_s,
            phase_rad,
        } => {
            let offset_s = non_negative(&format!("{key}.offset_s"), offset_s)?;
            let amplitude_s = finite(&format!("{key}.amplitude_s"), amplitude_s)?;
            if amplitude_s.abs() > offset_s {
                return Err(invalid(
                    format!("{key}.amplitude_s"),
                    format!("|amplitude_s| must not exceed offset_s = {offset_s} (a delay is never negative), got {amplitude_s}"),
                ));
            }
            DelayProfile::Sinusoid {
                offset_s,
                amplitude_s,
                omega_rad_s: finite(&format!("{key}.omega_rad_s"), omega_rad_s)?,
                phase_rad: finite(&format!("{key}.phase_rad"), phase_rad)?,
            }
        }
        RawDelay::Trace { ref points } => {
            let pkey = format!("{key}.points");
            if points.is_empty() {
                return Err(invalid(&pkey, "needs at least one [t_s, delay_s] point"));
            }
            let mut out = Vec::with_capacity(points.len());
            for (i, p) in points.iter().enumerate() {
                let t = finite(&format!("{pkey}[{i}][0]"), p[0])?;
                let d = non_negative(&format!("{pkey}[{i}][1]"), p[1])?;
                if let Some(&(prev, _)) = out.last() {
                    if t <= prev {
                        return Err(invalid(
                            format!("{pkey}[{i}][0]"),
                            format!("times must increase strictly, got {t} after {prev}"),
                        ));
                    }
                }
                out.push((t, d));
            }
            DelayProfile::Trace { points: out }
        }
    })
}

fn operator(raw: &RawOperator) -> Result<Operator, ScenarioError> {
    let window = |active_s: f64, ramp_s: f64| -> Result<(f64, f64), ScenarioError> {
        let active_s = non_negative("operator.active_s", active_s)?;
        let ramp_s = non_negative("operator.ramp_s", ramp_s)?;
        if 2.0 * ramp_s > active_s {
            return Err(invalid(
                "operator.ramp_s",
                format!("two ramps must fit in operator.active_s = {active_s}, got {ramp_s}"),
            ));
        }
        Ok((active_s, ramp_s))
    };
    Ok(match *raw {
        RawOperator::None => Operator::None,
        RawOperator::Rotating {
            amplitude_n,
            omega_rad_s,
            active_s,
            ramp_s,
        } => {
            let (active_s, ramp_s) = window(active_s, ramp_s)?;
            Operator::Rotating {
                amplitude_n: finite("operator.amplitude_n", amplitude_n)?,
                omega_rad_s: finite("operator.omega_rad_s", omega_rad_s)?,
                active_s,
                ramp_s,
            }
        }
        RawOperator::Constant {
            force_n,
            active_s,
            ramp_s,
        } => {
            let (active_s, ramp_s) = window(active_s, ramp_s)?;
            Operator::Constant {
                force_n: vec2("operator.force_n", force_n)?,
                active_s,
                ramp_s,
            }
        }
        RawOperator::Impedance {
            center_m,
            radius_m,
            omega_rad_s,
            stiffness_n_m,
            damping_n_s_m,
        } => Operator::Impedance {
            center_m: vec2("operator.center_m", center_m)?,
            radius_m: non_negative("operator.radius_m", radius_m)?,
            omega_rad_s: finite("operator.omega_rad_s", omega_rad_s)?,
            stiffness_n_m: non_negative("operator.stiffness_n_m", stiffness_n_m)?,
            damping_n_s_m: non_negative("operator.damping_n_s_m", damping_n_s_m)?,
        },
    })
}

fn channel(raw: &RawChannel) -> Result<ChannelConfig, ScenarioError> {
    let p = finite("channel.loss_probability", raw.loss_probability)?;
    if !(0.0..1.0).contains(&p) {
        return Err(invalid(
            "channel.loss_probability",
            format!("must be in [0, 1), got {p}"),
        ));
    }
    let mut outages = Vec::with_capacity(raw.outage.len());
    for (i, o) in raw.outage.iter().enumerate() {
        let start_s = non_negative(&format!("channel.outage[{i}].start_s"), o.start_s)?;
        let duration_s = positive(&format!("channel.outage[{i}].duration_s"), o.duration_s)?;
        outages.push(Outage {
            from: match o.direction {
                OutageDirection::MasterToSlave => Some(Side::Master),
                OutageDirection::SlaveToMaster => Some(Side::Slave),
                OutageDirection::Both => None,
            },
            start_s,
            end_s: start_s + duration_s,
        });
    }
    Ok(ChannelConfig {
        loss_probability: p,
        jitter_s: non_negative("channel.jitter_s", raw.jitter_s)?,
        reorder: raw.reorder,
        seed: raw.seed,
        outages,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_scenario_is_valid_and_round_trips() {
        let s = Scenario::paper();
        assert_eq!(s.steps, 20_000);
        assert_eq!(s.log_every, 10);
        let again = Scenario::from_toml_str(&s.to_toml_string(), &[]).unwrap();
        assert_eq!(again, s);
    }

    #[test]
    fn overrides_take_toml_values_and_bare_strings() {
        let set = |a: &[&str]| {
            let a: Vec<String> = a.iter().map(|s| s.to_string()).collect();
            Scenario::from_toml_str(PAPER_TOML, &a)
        };
        let s = set(&["slave.arm.g_m_s2=1.0", "slave.controller.gravity=none"]).unwrap();
        assert_eq!(s.slave.arm.g_m_s2, 1.0);
        assert_eq!(s.slave.gravity_mode, GravityMode::None);
        let s = set(&[
            "slave.controller.gamma=[4.0, 4.0]",
            "slave.controller.gravity=\"known\"",
        ])
        .unwrap();
        assert_eq!(
            s.slave.controller.gravity,
            GravityEstimator::Known {
                a_true: s.slave.arm.gravity_params()
            }
        );
        let e = set(&["slave.arm.l1_m=-0.5"]).unwrap_err();
        assert_eq!(e.to_string(), "slave.arm.l1_m: must be > 0, got -0.5");
        let e = set(&["slave.arm.m1_kg.x=1"]).unwrap_err();
        assert!(matches!(e, ScenarioError::Override { .. }), "{e}");
        let e = set(&["slave.arm.colour=1"]).unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }
}
