//! `[<side>] plant` and `[<side>.robot]`: an arm outside the program. With `plant = "ros2"`
//! the side's program runs no model of the arm's motion: each tick its controller half reads
//! the newest `sensor_msgs/JointState` the robot (or a simulator) publishes on
//! `joint_states`, and publishes the efforts to apply as ros2_control's effort controller
//! takes them (`std_msgs/Float64MultiArray` on `<controller>/commands`). A state older than
//! `max_state_age_s` counts as an outage of the plant (`[link] on_outage` applies).
//!
//! What the world does to a real arm is the world's: an external slave takes no
//! `[environment]` (walls, pushes), an external master no modelled hand (`[operator] kind =
//! "none"`: the person holds the device). Real time only (a robot does not wait for a
//! lockstep grant); the programs refuse `--clock lockstep`.

use super::{invalid, ScenarioError};
use crate::Side;
use serde::{Deserialize, Serialize};

/// `plant` as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The arm integrated in the program (RK4, the paper's model): the default.
    #[default]
    Model,
    /// A robot or simulator outside, over ROS 2.
    Ros2,
}

/// `[<side>.robot]` as written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    /// The robot's `sensor_msgs/JointState` topic (default `/joint_states`, as ros2_control's
    /// joint state broadcaster publishes it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_states: Option<String>,
    /// The effort controller's name: efforts go to `<controller>/commands` (default
    /// `/effort_controller`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<String>,
    /// A state older than this at a tick is an outage of the plant, s (default 0.02).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_state_age_s: Option<f64>,
    /// The robot's names of the arm's two joints, base first (default: the arm's URDF's,
    /// `<side>/q1` and `<side>/q2`, as the side's `robot_description` names them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<String>>,
}

/// The default joint-state topic.
pub const DEFAULT_JOINT_STATES: &str = "/joint_states";
/// The default effort controller.
pub const DEFAULT_CONTROLLER: &str = "/effort_controller";
/// The default bound on a state's age, s: twenty ticks at 1 kHz (a VM's stalls reach tens
/// of milliseconds; a longer silence is an outage).
pub const DEFAULT_MAX_STATE_AGE_S: f64 = 0.02;

/// An external arm's topics, validated (names as ROS 2 resolves them: absolute, or relative
/// to the node's namespace).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotTopics {
    /// Where the robot's joint states come from.
    pub joint_states: String,
    /// Where the efforts go: `<controller>/commands`.
    pub commands: String,
    /// A state older than this at a tick is an outage, s.
    pub max_state_age_s: f64,
    /// The robot's names of the two joints (`None`: the arm's URDF's).
    pub joints: Option<[String; 2]>,
}

/// Where a side's arm is, validated.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PlantSource {
    /// Integrated in the program.
    #[default]
    Model,
    /// Outside, over ROS 2.
    Ros2(RobotTopics),
}

impl PlantSource {
    /// The external arm's topics, if the arm is outside.
    pub fn robot(&self) -> Option<&RobotTopics> {
        match self {
            PlantSource::Model => None,
            PlantSource::Ros2(t) => Some(t),
        }
    }
}

/// Why `name` is not a ROS 2 topic name (absolute `/a/b` or relative `a/b`: tokens of
/// letters, digits and `_` not starting with a digit, as `rcl` validates them).
pub fn check_topic(name: &str) -> Result<(), &'static str> {
    if name == "/" || name.is_empty() {
        return Err("is empty");
    }
    let absolute = if name.starts_with('/') {
        name.to_string()
    } else {
        format!("/{name}")
    };
    super::check_namespace(&absolute)
}

/// `side`'s plant from `plant` and `[<side>.robot]`.
pub(super) fn plant_source(
    side: Side,
    kind: Option<PlantKind>,
    robot: Option<&RawRobot>,
) -> Result<PlantSource, ScenarioError> {
    let p = side.name();
    match (kind.unwrap_or_default(), robot) {
        (PlantKind::Model, None) => Ok(PlantSource::Model),
        (PlantKind::Model, Some(_)) => Err(invalid(
            format!("{p}.robot"),
            format!("only with {p}.plant = \"ros2\" (the arm is the program's model)"),
        )),
        (PlantKind::Ros2, robot) => {
            let robot = robot.cloned().unwrap_or_default();
            let topic = |key: &str, v: Option<String>, default: &str| {
                let v = v.unwrap_or_else(|| default.into());
                check_topic(&v)
                    .map(|()| v.clone())
                    .map_err(|why| invalid(format!("{p}.robot.{key}"), format!("{v:?} {why}")))
            };
            let joint_states = topic("joint_states", robot.joint_states, DEFAULT_JOINT_STATES)?;
            let controller = topic("controller", robot.controller, DEFAULT_CONTROLLER)?;
            let age = robot.max_state_age_s.unwrap_or(DEFAULT_MAX_STATE_AGE_S);
            let max_state_age_s =
                super::validate::positive(&format!("{p}.robot.max_state_age_s"), age)?;
            let joints = match robot.joints {
                None => None,
                Some(names) => {
                    let ok = names.len() == 2
                        && names[0] != names[1]
                        && names.iter().all(|n| !n.is_empty());
                    if !ok {
                        return Err(invalid(
                            format!("{p}.robot.joints"),
                            format!("must name the arm's two joints, base first, got {names:?}"),
                        ));
                    }
                    Some([names[0].clone(), names[1].clone()])
                }
            };
            Ok(PlantSource::Ros2(RobotTopics {
                joint_states,
                commands: format!("{controller}/commands"),
                max_state_age_s,
                joints,
            }))
        }
    }
}

/// What the scenario's other tables must be for its external arms: no modelled world on an
/// external slave, no modelled hand on an external master, and two external arms on topics of
/// their own.
pub(super) fn check_external(
    raw: &super::RawScenario,
    master: &PlantSource,
    slave: &PlantSource,
) -> Result<(), ScenarioError> {
    if slave.robot().is_some() && !raw.environment.is_empty() {
        return Err(invalid(
            "slave.plant",
            "an arm outside the program meets the real world: [environment] (walls, pushes) acts on the model plant only; remove it or use plant = \"model\"",
        ));
    }
    if master.robot().is_some() && raw.operator != super::RawOperator::None {
        return Err(invalid(
            "master.plant",
            "an arm outside the program is moved by the person holding it: [operator] kind must be \"none\"",
        ));
    }
    if let (Some(m), Some(s)) = (master.robot(), slave.robot()) {
        if m.joint_states == s.joint_states || m.commands == s.commands {
            return Err(invalid(
                "slave.robot",
                "both arms are outside the program: their joint_states and controller topics must differ",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Scenario, PAPER_TOML};

    fn set(a: &[&str]) -> Result<Scenario, ScenarioError> {
        let a: Vec<String> = a.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml_str(PAPER_TOML, &a)
    }

    #[test]
    fn an_external_slave_takes_ros2_control_defaults_and_turns_ros2_on() {
        let s = set(&["slave.plant=\"ros2\""]).unwrap();
        assert_eq!(
            s.slave.plant,
            PlantSource::Ros2(RobotTopics {
                joint_states: "/joint_states".into(),
                commands: "/effort_controller/commands".into(),
                max_state_age_s: DEFAULT_MAX_STATE_AGE_S,
                joints: None,
            })
        );
        assert_eq!(s.master.plant, PlantSource::Model);
        assert!(s.ros2.is_some());
        let s = set(&[
            "slave.plant=\"ros2\"",
            "slave.robot.joint_states=\"arm/joint_states\"",
            "slave.robot.controller=\"/arm/effort_controller\"",
        ])
        .unwrap();
        let t = s.slave.plant.robot().unwrap();
        assert_eq!(t.joint_states, "arm/joint_states");
        assert_eq!(t.commands, "/arm/effort_controller/commands");
        // The model's scenario writes no new key.
        assert!(!Scenario::paper().to_toml_string().contains("plant"));
    }

    #[test]
    fn what_an_external_arm_cannot_take_is_named() {
        let e = |a: &[&str]| set(a).unwrap_err().to_string();
        assert!(e(&["slave.robot.controller=\"/c\""]).starts_with("slave.robot:"));
        assert!(
            e(&["slave.plant=\"ros2\"", "slave.robot.joint_states=\"/a//b\""])
                .starts_with("slave.robot.joint_states:")
        );
        assert!(
            e(&["slave.plant=\"ros2\"", "slave.robot.max_state_age_s=0"])
                .starts_with("slave.robot.max_state_age_s:")
        );
        assert!(e(&["slave.plant=\"ros2\"", "slave.robot.joints=[\"a\"]"])
            .starts_with("slave.robot.joints:"));
        assert!(e(&["master.plant=\"ros2\""]).starts_with("master.plant:"));
        assert!(e(&["slave.plant=\"robot\""]).contains("plant"));
        assert!(e(&[
            "slave.plant=\"ros2\"",
            "environment.wall=[{point_m=[0.0,1.2],normal=[0.0,-1.0],stiffness_n_m=1000.0}]"
        ])
        .starts_with("slave.plant:"));
        assert!(e(&[
            "master.plant=\"ros2\"",
            "slave.plant=\"ros2\"",
            "operator={kind=\"none\"}"
        ])
        .starts_with("slave.robot:"));
    }

    #[test]
    fn topic_names_follow_rcl() {
        assert!(check_topic("/joint_states").is_ok());
        assert!(check_topic("arm/joint_states").is_ok());
        for bad in ["", "/", "/a/", "a b", "/1a", "a//b"] {
            assert!(check_topic(bad).is_err(), "{bad}");
        }
    }
}
