//! An arm's tick as ROS 2 messages (pure: no session). The arm's frames come from its URDF's
//! chain ([`common::chain::Chain::frames`]), the same tree the run's MCAP log draws; the
//! planar arm's tip is in the plane `z = 0`.

use common::chain::Chain;
use common::tick::Snapshot;
use hiroz_msgs::builtin_interfaces::Time;
use hiroz_msgs::geometry_msgs::{
    Point, Pose, PoseStamped, Quaternion, Transform, TransformStamped, Vector3, Wrench,
    WrenchStamped,
};
use hiroz_msgs::sensor_msgs::JointState;
use hiroz_msgs::std_msgs::Header;
use hiroz_msgs::tf2_msgs::TFMessage;
use nalgebra::Isometry3;

/// The fixed frame both arms' bases hang from (as in the MCAP log).
pub const WORLD_FRAME: &str = "world";

/// `builtin_interfaces/Time` of `ns` since the Unix epoch.
pub fn stamp(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

/// The instant of tick `step` of a run that started at `epoch_unix_ns` with step `dt_ns`.
pub fn tick_stamp_ns(epoch_unix_ns: u64, step: u64, dt_ns: u64) -> u64 {
    epoch_unix_ns + step * dt_ns
}

fn header(ns: u64, frame: &str) -> Header {
    Header {
        stamp: stamp(ns),
        frame_id: frame.into(),
    }
}

/// `sensor_msgs/JointState`: every moving joint of the chain, base to tip.
pub fn joint_state(chain: &Chain, s: &Snapshot, ns: u64) -> JointState {
    JointState {
        header: header(ns, ""),
        name: chain.bodies.iter().map(|b| b.joint.clone()).collect(),
        position: s.q_rad.iter().copied().collect(),
        velocity: s.qd_rad_s.iter().copied().collect(),
        effort: s.effort_nm.iter().copied().collect(),
    }
}

/// `geometry_msgs/PoseStamped` of the tip in [`WORLD_FRAME`]: the position the controller
/// uses (the tick's `x`), the orientation of the chain's tip frame.
pub fn tip_pose(chain: &Chain, s: &Snapshot, ns: u64) -> PoseStamped {
    let tip = chain.place(s.q_rad.as_slice()).tip;
    let x = s.outputs.x_m;
    PoseStamped {
        header: header(ns, WORLD_FRAME),
        pose: Pose {
            position: Point {
                x: x[0],
                y: x[1],
                z: 0.0,
            },
            orientation: quaternion(&tip),
        },
    }
}

/// `geometry_msgs/PoseStamped` of the remote arm's tip as this tick used it (the held
/// sample), stamped with the instant the remote was there (`remote_ns`, its sample's tick),
/// in [`WORLD_FRAME`]; `None` before the first sample. Published at the tick that used it, so
/// its arrival minus its stamp is the sample's age when used: the delay, and any hold.
pub fn remote_tip_pose(s: &Snapshot, remote_ns: u64) -> Option<PoseStamped> {
    s.remote_seq?;
    Some(PoseStamped {
        header: header(remote_ns, WORLD_FRAME),
        pose: Pose {
            position: Point {
                x: s.remote_x_m[0],
                y: s.remote_x_m[1],
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
    })
}

/// `tf2_msgs/TFMessage`: the base in [`WORLD_FRAME`] and every link in its parent.
pub fn transforms(chain: &Chain, s: &Snapshot, ns: u64) -> TFMessage {
    let one = |parent: &str, child: String, pose: &Isometry3<f64>| {
        let t = pose.translation.vector;
        TransformStamped {
            header: header(ns, parent),
            child_frame_id: child,
            transform: Transform {
                translation: Vector3 {
                    x: t.x,
                    y: t.y,
                    z: t.z,
                },
                rotation: quaternion(pose),
            },
        }
    };
    let mut transforms = vec![one(
        WORLD_FRAME,
        chain.base_link.clone(),
        &Isometry3::identity(),
    )];
    for (parent, child, pose) in chain.frames(s.q_rad.as_slice()) {
        transforms.push(one(&parent, child, &pose));
    }
    TFMessage { transforms }
}

/// `geometry_msgs/WrenchStamped` of a planar force at the tip, N (no torque), in
/// [`WORLD_FRAME`].
pub fn wrench(f_n: common::Vec2, ns: u64) -> WrenchStamped {
    WrenchStamped {
        header: header(ns, WORLD_FRAME),
        wrench: Wrench {
            force: Vector3 {
                x: f_n[0],
                y: f_n[1],
                z: 0.0,
            },
            torque: Vector3::default(),
        },
    }
}

fn quaternion(pose: &Isometry3<f64>) -> Quaternion {
    let r = pose.rotation;
    Quaternion {
        x: r.i,
        y: r.j,
        z: r.k,
        w: r.w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::chain::planar::side_robot;
    use common::scenario::Scenario;
    use common::tick::ArmLoop;
    use common::Side;

    /// The messages of the paper master's first tick: the joints by the URDF's names, the
    /// tip where the tick's output says, and a transform tree whose composition puts the tip
    /// frame at that same point.
    #[test]
    fn a_tick_becomes_its_messages() {
        let sc = Scenario::paper();
        let (_, chain) = side_robot(Side::Master, &sc.master.arm);
        let mut arm = ArmLoop::new(&sc, Side::Master);
        arm.snapshot_every(1);
        let held = common::receiver::Receiver::new(sc.slave.x0_m).release(0.0);
        let s = arm.finish(0, held).snapshot.unwrap();
        let js = joint_state(&chain, &s, 1_500_000_000);
        assert_eq!(js.name, ["master/q1", "master/q2"]);
        assert_eq!(js.position, [s.q_rad[0], s.q_rad[1]]);
        assert_eq!(
            (js.header.stamp.sec, js.header.stamp.nanosec),
            (1, 500_000_000)
        );
        let p = tip_pose(&chain, &s, 0);
        assert_eq!(
            [p.pose.position.x, p.pose.position.y],
            [s.outputs.x_m[0], s.outputs.x_m[1]]
        );
        assert!(remote_tip_pose(&s, 0).is_none(), "no sample held yet");
        let mut later = s;
        later.remote_seq = Some(7);
        let r = remote_tip_pose(&later, 7_000_000).unwrap();
        assert_eq!(
            [
                r.pose.position.x,
                r.pose.position.y,
                r.header.stamp.nanosec as f64
            ],
            [s.remote_x_m[0], s.remote_x_m[1], 7e6]
        );
        let tf = transforms(&chain, &s, 0);
        let mut at = Isometry3::identity();
        for t in &tf.transforms {
            let (v, r) = (&t.transform.translation, &t.transform.rotation);
            at *= Isometry3::from_parts(
                nalgebra::Translation3::new(v.x, v.y, v.z),
                nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                    r.w, r.x, r.y, r.z,
                )),
            );
        }
        assert_eq!(tf.transforms.last().unwrap().child_frame_id, "master/tip");
        let tip = at.translation.vector;
        assert!(
            (tip.x - s.outputs.x_m[0]).abs() < 1e-12 && (tip.y - s.outputs.x_m[1]).abs() < 1e-12
        );
    }
}
