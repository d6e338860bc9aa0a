//! The scenario file (TOML, schema v1): parsed with serde into raw structs that mirror the file
//! (`raw`, `deny_unknown_fields`), then validated (`validate`) into the typed configuration the
//! rest of the code uses (this module). Every error names the key and the value
//! (`slave.arm.l1_m: must be > 0, got -0.5`). `--set KEY=VALUE` edits the TOML table before
//! validation (`overrides`).
//!
//! Parsing works on strings and TOML tables; reading files is the caller's business.

mod coupling;
mod describe;
mod files;
mod hand;
mod layer;
mod overrides;
mod plant;
mod presets;
mod raw;
mod ros2;
mod validate;

pub use coupling::{
    default_wave_drift_gain_1_s, LawName, RawCoupling, DEFAULT_VELOCITY_GAIN_N_S_M,
    DEFAULT_WAVE_DRIFT_ROUND_TRIPS, DEFAULT_WAVE_IMPEDANCE_N_S_M,
};
pub use files::{parse_trace_csv, resolve_files};
pub use overrides::apply_override;
pub use plant::{check_topic, PlantKind, PlantSource, RawRobot, RobotTopics};
pub use presets::{link_preset, LINK_PRESETS};
pub use raw::*;
pub use ros2::{check_namespace, RawRos2, Ros2Config, DEFAULT_NAMESPACE, MAX_DOMAIN_ID};

use crate::arm::ArmParams;
use crate::controller::ControllerHalf;
use crate::delay::DelayProfile;
use crate::environment::Environment;
use crate::link::OnOutage;
use crate::operator::Operator;
use crate::side::{ArmSide, SideState};
use crate::{Side, Vec2};

/// The paper's setup (Section 4, slave g = 5, adaptive), also the default scenario.
pub const PAPER_TOML: &str = include_str!("paper.toml");

/// A person's first session (`teleop run --operator ...` without a scenario): the slave learns
/// its gravity and follows the hand on the ISS-TDRSS link (`scenarios/session.toml`).
pub const SESSION_TOML: &str = include_str!("../../../scenarios/session.toml");

/// The smallest step a scenario may ask for, s (a microsecond: 10^6 RK4 steps per simulated
/// second; nothing in the model needs finer).
pub const MIN_DT_S: f64 = 1e-6;

/// The most steps a run may have (28 h at 1 kHz): refused up front beyond it, never an abort.
pub const MAX_STEPS: u64 = 100_000_000;

/// The most rows a run may log: the figures are computed from the logged rows, which are
/// kept in memory (about 250 bytes each, so 2.5 GB at this bound).
pub const MAX_LOGGED_ROWS: u64 = 10_000_000;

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

pub(crate) fn invalid(key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        message: message.into(),
    }
}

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
    /// Where the arm is: integrated here, or a robot over ROS 2.
    pub plant: PlantSource,
}

impl SideConfig {
    /// The closed-loop side with its operator (`Operator::None` for the slave).
    pub fn arm_side(&self, operator: Operator, environment: Environment) -> ArmSide {
        ArmSide {
            arm: self.arm,
            controller: self.controller,
            operator,
            environment,
        }
    }

    /// The state at t = 0: at rest at `q0`, with the half's initial estimate.
    pub fn initial_state(&self) -> SideState {
        SideState::at_rest(self.q0_rad, self.controller.initial_a_hat(self.a_hat0))
    }
}

/// Link supervision, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Silence that counts as an outage, s.
    pub timeout_s: f64,
    /// What an arm does meanwhile.
    pub on_outage: OnOutage,
}

pub use crate::channel::{ChannelConfig, DirectionConfig, Outage};

/// The bound of a round trip through `channel` with delays `tm` and `ts`, s: the delays'
/// upper bounds and the jitter's.
pub fn round_trip_bound_s(tm: &DelayProfile, ts: &DelayProfile, channel: &ChannelConfig) -> f64 {
    [
        (tm, &channel.master_to_slave),
        (ts, &channel.slave_to_master),
    ]
    .iter()
    .map(|(d, c)| d.upper_bound_s() + c.jitter_range_s().1.max(0.0))
    .sum::<f64>()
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
    /// The slave's environment (walls; none in free space).
    pub environment: Environment,
    /// Channel emulator options.
    pub channel: ChannelConfig,
    /// Link supervision.
    pub link: LinkConfig,
    /// The coupling law (both sides run it).
    pub coupling: crate::coupling::CouplingLaw,
    /// Where the operator's target comes from (`live`, `recorded`; the model otherwise).
    pub hand: crate::hand::Hand,
    /// The arms as ROS 2 nodes (`[ros2]`; `None`: not unless a program's `--ros2` asks).
    pub ros2: Option<Ros2Config>,
    /// The raw form, for writing the resolved scenario back out.
    pub raw: RawScenario,
}

impl Scenario {
    /// The built-in paper scenario.
    pub fn paper() -> Scenario {
        Scenario::from_toml_str(PAPER_TOML, &[]).expect("the built-in paper scenario is valid")
    }

    /// Parse and validate a scenario text with `KEY=VALUE` overrides applied in order. A
    /// `trace-file` delay profile is refused: use [`Scenario::from_toml_str_reading`].
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str_reading(text, overrides, &mut |_| {
            Err("no file reader was given".into())
        })
    }

    /// [`Scenario::from_toml_str`], reading the files the scenario names (trace files) with
    /// `read` and writing their data into it.
    pub fn from_toml_str_reading(
        text: &str,
        overrides: &[String],
        read: &mut dyn FnMut(&str) -> Result<String, String>,
    ) -> Result<Scenario, ScenarioError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::Syntax(e.to_string()))?;
        for assignment in overrides {
            apply_override(&mut table, assignment)?;
        }
        resolve_files(&mut table, read)?;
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

    /// The same scenario run for `duration_s` (validated again: the step limits apply).
    pub fn with_duration_s(&self, duration_s: f64) -> Result<Scenario, ScenarioError> {
        let mut table = match toml::Value::try_from(&self.raw) {
            Ok(toml::Value::Table(t)) => t,
            _ => return Err(ScenarioError::Syntax("a scenario is a table".into())),
        };
        apply_override(&mut table, &format!("run.duration_s={duration_s:?}"))?;
        Scenario::from_table(table)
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
            Side::Master => self.master.arm_side(self.operator, Environment::none()),
            Side::Slave => self
                .slave
                .arm_side(Operator::None, self.environment.clone()),
        }
    }

    /// The bound of the channel's round trip, s: both delays' upper bounds and their jitter
    /// (what (11) and `wave`'s default drift gain use).
    pub fn round_trip_bound_s(&self) -> f64 {
        round_trip_bound_s(&self.tm, &self.ts, &self.channel)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::GravityEstimator;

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
