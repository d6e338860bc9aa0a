//! A person's device over ROS 2: the master's node takes `<ns>/operator/target`
//! (`geometry_msgs/PoseStamped` in `world`, as a haptic device's driver or an RViz2
//! interactive marker publishes it), `<ns>/operator/wrench` (`geometry_msgs/WrenchStamped` in
//! `world`: the force a haptic device measures the hand applying, its `x`, `y`) and
//! `<ns>/cmd_vel` (`geometry_msgs/Twist`, a joystick's or a keyboard teleop node's), and hands each one to the master's live hand
//! ([`HandInbox`]), where it is shaped, counted, recorded in `operator.csv` and replayed
//! exactly as the Zenoh operator topic's inputs are.
//!
//! Checked here, at the edge: a message of another type or type hash (`type`, [`super::typed`]), CDR that does not decode (`cdr`), a pose in another frame
//! or wrench in another frame (`frame`), a value that is not finite or out of the wire's range (`value`, the same bounds
//! as [`OperatorMsg`]'s). Refused inputs are counted by reason in `master.json`'s `hand`.
//! The planar arm moves in the plane `z = 0`: a target's `z` and its orientation, and a
//! twist's `z` and angular part, are not used (a value that is not finite is refused all the
//! same).

use super::messages::WORLD_FRAME;
use crate::arm_node::hand::HandInbox;
use crate::wire::{OperatorInput, OperatorMsg, WireMessage};
use hiroz::msg::{ZDeserializer, ZMessage};
use hiroz_msgs::geometry_msgs::{PoseStamped, Twist, WrenchStamped};
use std::marker::PhantomData;

/// The topics, relative to the node's namespace.
pub const TARGET_TOPIC: &str = "operator/target";
/// See [`TARGET_TOPIC`].
pub const VELOCITY_TOPIC: &str = "cmd_vel";
/// See [`TARGET_TOPIC`].
pub const WRENCH_TOPIC: &str = "operator/wrench";

/// An input as the hand takes it, with the instant its source stamped (0: none), or why not.
pub type Offered = Result<(OperatorInput, u64), &'static str>;

fn checked(input: OperatorInput, sent_unix_ns: u64, all_finite: bool) -> Offered {
    if !all_finite {
        return Err("value");
    }
    let msg = OperatorMsg {
        session: String::new(),
        seq: 0,
        send_unix_ns: sent_unix_ns,
        input,
    };
    msg.validate().map_err(|e| e.reason())?;
    Ok((input, sent_unix_ns))
}

/// `<ns>/operator/target`: put the hand's target at the pose's `x`, `y`.
pub fn target_input(m: &PoseStamped) -> Offered {
    if !(m.header.frame_id.is_empty() || m.header.frame_id == WORLD_FRAME) {
        return Err("frame");
    }
    let p = &m.pose.position;
    let o = &m.pose.orientation;
    let finite = [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
        .iter()
        .all(|v| v.is_finite());
    checked(
        OperatorInput::Target([p.x, p.y]),
        stamp_ns(&m.header.stamp),
        finite,
    )
}

/// A header's stamp, ns since the Unix epoch (0: none, or before the epoch).
fn stamp_ns(s: &hiroz_msgs::builtin_interfaces::Time) -> u64 {
    if s.sec >= 0 {
        s.sec as u64 * 1_000_000_000 + s.nanosec as u64
    } else {
        0
    }
}

/// `<ns>/operator/wrench`: the hand pushes the handle with the force's `x`, `y`, N (its `z`
/// and the torque unused, the planar arm's plane).
pub fn wrench_input(m: &WrenchStamped) -> Offered {
    if !(m.header.frame_id.is_empty() || m.header.frame_id == WORLD_FRAME) {
        return Err("frame");
    }
    let (f, t) = (&m.wrench.force, &m.wrench.torque);
    let finite = [f.x, f.y, f.z, t.x, t.y, t.z].iter().all(|v| v.is_finite());
    checked(
        OperatorInput::Push([f.x, f.y]),
        stamp_ns(&m.header.stamp),
        finite,
    )
}

/// `<ns>/cmd_vel`: move the target at the twist's linear `x`, `y`, m/s (a twist has no
/// stamp: its latency is not measured).
pub fn velocity_input(m: &Twist) -> Offered {
    let (l, a) = (&m.linear, &m.angular);
    let finite = [l.x, l.y, l.z, a.x, a.y, a.z].iter().all(|v| v.is_finite());
    checked(OperatorInput::Velocity([l.x, l.y]), 0, finite)
}

/// A deserializer that never fails, so that bad CDR reaches our callback to be counted
/// (hiroz's own would log it and drop it).
pub struct Checked<S>(PhantomData<fn() -> S>);

impl<S> ZDeserializer for Checked<S>
where
    S: for<'a> ZDeserializer<Input<'a> = &'a [u8]>,
{
    type Input<'a> = &'a [u8];
    type Output = Option<S::Output>;
    type Error = std::convert::Infallible;
    fn deserialize(input: &[u8]) -> Result<Self::Output, Self::Error> {
        Ok(S::deserialize(input).ok())
    }
}

/// The subscriptions, held as long as the node lives.
pub struct OperatorTopics {
    _target: [Box<dyn Send>; 2],
    _velocity: [Box<dyn Send>; 2],
    _wrench: [Box<dyn Send>; 2],
}

/// Subscribe `node` (of `config`'s domain and namespace) to the operator topics, each input
/// offered to `inbox`; a message of another type or type hash is refused as `type`
/// ([`super::typed`]).
pub fn subscribe(
    node: &hiroz::node::ZNode,
    config: &common::scenario::Ros2Config,
    inbox: HandInbox,
) -> anyhow::Result<OperatorTopics> {
    fn one<T, F>(
        node: &hiroz::node::ZNode,
        config: &common::scenario::Ros2Config,
        topic: &str,
        inbox: HandInbox,
        convert: F,
    ) -> anyhow::Result<[Box<dyn Send>; 2]>
    where
        T: ZMessage + hiroz::ros_msg::WithTypeInfo + 'static,
        <T as ZMessage>::Serdes: for<'a> ZDeserializer<Input<'a> = &'a [u8], Output = T> + 'static,
        F: Fn(&T) -> Offered + Send + Sync + 'static,
    {
        let other = inbox.clone();
        let types = super::typed::watch_other_types::<T>(
            node.session(),
            config.domain_id,
            &super::typed::resolve(&config.namespace, topic),
            move || other.offer(Err("type")),
        )?;
        let sub = node
            .create_sub::<T>(topic)
            .with_serdes::<Checked<T::Serdes>>()
            .build_with_callback(move |m: Option<T>| {
                inbox.offer(m.as_ref().map_or(Err("cdr"), &convert))
            })
            .map_err(|e| anyhow::anyhow!("ROS 2: subscribing to {topic}: {e}"))?;
        Ok([Box::new(sub), Box::new(types)])
    }
    Ok(OperatorTopics {
        _target: one(node, config, TARGET_TOPIC, inbox.clone(), target_input)?,
        _velocity: one(node, config, VELOCITY_TOPIC, inbox.clone(), velocity_input)?,
        _wrench: one(node, config, WRENCH_TOPIC, inbox, wrench_input)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hiroz_msgs::builtin_interfaces::Time;
    use hiroz_msgs::geometry_msgs::{Point, Pose, Quaternion, Vector3};
    use hiroz_msgs::std_msgs::Header;

    fn pose(frame: &str, x: f64, y: f64) -> PoseStamped {
        PoseStamped {
            header: Header {
                stamp: Time { sec: 2, nanosec: 5 },
                frame_id: frame.into(),
            },
            pose: Pose {
                position: Point { x, y, z: 0.0 },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        }
    }

    #[test]
    fn a_target_in_world_becomes_the_hands_target_and_garbage_is_named() {
        assert_eq!(
            target_input(&pose("world", 0.6, 0.3)),
            Ok((OperatorInput::Target([0.6, 0.3]), 2_000_000_005))
        );
        assert_eq!(
            target_input(&pose("", 0.6, 0.3)).map(|i| i.0),
            Ok(OperatorInput::Target([0.6, 0.3]))
        );
        assert_eq!(target_input(&pose("master/base", 0.6, 0.3)), Err("frame"));
        assert_eq!(target_input(&pose("world", f64::NAN, 0.3)), Err("value"));
        assert_eq!(target_input(&pose("world", 1e9, 0.3)), Err("value"));
        let mut tilted = pose("world", 0.6, 0.3);
        tilted.pose.orientation.w = f64::INFINITY;
        assert_eq!(target_input(&tilted), Err("value"));
    }

    #[test]
    fn a_twist_moves_the_target_within_the_speed_bound() {
        let twist = |x: f64, y: f64| Twist {
            linear: Vector3 { x, y, z: 0.0 },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
        };
        assert_eq!(
            velocity_input(&twist(0.0, 0.1)),
            Ok((OperatorInput::Velocity([0.0, 0.1]), 0))
        );
        assert_eq!(velocity_input(&twist(0.0, 100.0)), Err("value"));
        assert_eq!(velocity_input(&twist(f64::NAN, 0.0)), Err("value"));
    }

    #[test]
    fn a_wrench_in_world_pushes_the_hand_and_garbage_is_named() {
        use hiroz_msgs::geometry_msgs::Wrench;
        let v = |x: f64, y: f64| Vector3 { x, y, z: 0.0 };
        let wrench = |frame: &str, x: f64, y: f64| WrenchStamped {
            header: Header {
                stamp: Time { sec: 3, nanosec: 7 },
                frame_id: frame.into(),
            },
            wrench: Wrench {
                force: v(x, y),
                torque: v(0.0, 0.0),
            },
        };
        assert_eq!(
            wrench_input(&wrench("world", 8.0, -2.0)),
            Ok((OperatorInput::Push([8.0, -2.0]), 3_000_000_007))
        );
        assert_eq!(wrench_input(&wrench("tool0", 8.0, 0.0)), Err("frame"));
        assert_eq!(wrench_input(&wrench("", f64::NAN, 0.0)), Err("value"));
        assert_eq!(wrench_input(&wrench("", 1e4, 0.0)), Err("value"));
    }

    #[test]
    fn bad_cdr_reaches_the_callback_as_none() {
        let bytes = [0u8, 1, 0, 0, 7];
        let out = <Checked<<PoseStamped as ZMessage>::Serdes>>::deserialize(&bytes).unwrap();
        assert!(out.is_none());
    }
}
