//! An arm as a ROS 2 node: what a ROS 2 system (RViz2, rosbag2, `ros2 topic echo`, a node of
//! its own) sees of the run, over rmw_zenoh's conventions through hiroz.
//!
//! The node `<side>` in the namespace of `[ros2]` (default `/teleop`) publishes, every
//! `[ros2] rate_hz` (default 100 Hz), the state of one tick, stamped with that tick's instant
//! (`epoch + step dt`, the same instant the arm's `<side>.csv` row is of):
//! - `<ns>/<side>/joint_states` (`sensor_msgs/JointState`: the URDF's joint names, angles,
//!   rates, and the torques the actuators apply),
//! - `<ns>/<side>/tip_pose` (`geometry_msgs/PoseStamped`, in `world`),
//! - `/tf` (`tf2_msgs/TFMessage`: `world` to the base, and each link in its parent),
//! - `<ns>/master/felt_wrench` (the coupling force the operator's hand feels) or
//!   `<ns>/slave/contact_wrench` (the environment's force on the tip), `geometry_msgs/WrenchStamped`,
//! - `<ns>/<side>/remote_tip_pose` (`geometry_msgs/PoseStamped`): the other arm's tip as this
//!   tick used it, stamped with the instant the other arm was there: what each arm uses and
//!   when, published by the arm that uses it (the relay's delayed topics reach an arm ahead of
//!   their due time; this topic never does),
//! - and once, transient local (a late subscriber still gets it, as from
//!   `robot_state_publisher`), `<ns>/<side>/robot_description` (`std_msgs/String`, the URDF).
//!
//! A live master's node also takes a person's device: `<ns>/operator/target` and
//! `<ns>/cmd_vel` into the hand ([`operator`]).
//!
//! The control loop never waits on it: each tick's [`Snapshot`] is handed to the node's own
//! thread through a bounded queue; when the queue is full the snapshot is dropped and counted
//! (the ROS 2 view is an observer, never a brake). The node's session is its own (hiroz opens
//! one from a configuration), connected where the arm's is, listening where a ROS 2 peer's
//! gossip can reach it.

pub mod link;
pub mod messages;
pub mod operator;
pub mod plant;
pub mod secure;
pub mod typed;

use crate::arm_node::hand::HandInbox;
use anyhow::{anyhow, Context, Result};
use common::chain::Chain;
use common::scenario::Ros2Config;
use common::tick::Snapshot;
use common::Side;
use hiroz::qos::{QosDurability, QosHistory, QosProfile, QosReliability};
use hiroz::Builder;
use runfolder::arm::{PlantReport, Ros2Report};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;

/// Snapshots the node's thread may hold: a second at 100 Hz.
const QUEUE: usize = 100;

/// The instants of a snapshot, ns since the Unix epoch.
#[derive(Debug, Clone, Copy)]
pub struct Stamps {
    /// The tick's.
    pub tick_ns: u64,
    /// The held remote sample's (its tick's; unused before the first sample).
    pub remote_ns: u64,
}

/// An arm as ROS 2 draws it: its URDF and the chain of that URDF the frames come from.
pub struct Robot {
    /// The URDF, as `robot_description` publishes it.
    pub urdf: String,
    /// Its chain from base to tip.
    pub chain: Chain,
    /// The arm itself outside the program (`plant = "ros2"`): its topics.
    pub outside: Option<common::scenario::RobotTopics>,
}

/// The loop's end of the node.
pub struct Ros2Node {
    queue: Option<SyncSender<(Snapshot, Stamps)>>,
    thread: Option<JoinHandle<Ros2Report>>,
    dropped: u64,
    every: u64,
    robot: Option<plant::RobotPort>,
}

/// The topics of `side`'s node, relative to its namespace (and `/tf`, absolute).
pub fn topics(side: Side) -> [String; 5] {
    let s = side.name();
    let wrench = match side {
        Side::Master => "felt_wrench",
        Side::Slave => "contact_wrench",
    };
    [
        format!("{s}/joint_states"),
        format!("{s}/tip_pose"),
        format!("{s}/{wrench}"),
        format!("{s}/robot_description"),
        format!("{s}/remote_tip_pose"),
    ]
}

impl Ros2Node {
    /// Start `side`'s node on a session of `zenoh`, publishing `robot`; with `hand` (a live
    /// master's), its operator topics feed the hand ([`operator`]).
    pub fn start(
        side: Side,
        config: &Ros2Config,
        mut zenoh: zenoh::Config,
        robot: Robot,
        hand: Option<HandInbox>,
    ) -> Result<Ros2Node> {
        let Robot {
            urdf,
            chain,
            outside,
        } = robot;
        // Transient local needs timestamps on the publisher's samples (rmw_zenoh's own config
        // turns them on too).
        zenoh
            .insert_json5("timestamping/enabled", "true")
            .map_err(|e| anyhow!("timestamping/enabled: {e}"))?;
        let ctx = hiroz::context::ZContextBuilder::default()
            .with_domain_id(config.domain_id as usize)
            .with_zenoh_config(zenoh)
            .build()
            .map_err(|e| anyhow!("ROS 2: opening the node's session: {e}"))?;
        let node = ctx
            .create_node(side.name())
            .with_namespace(&config.namespace)
            .build()
            .map_err(|e| anyhow!("ROS 2: creating node {}: {e}", side.name()))?;
        let [joints, tip, wrench, description, remote] = topics(side);
        let err = |topic: &str, e: zenoh::Error| anyhow!("ROS 2: publisher {topic}: {e}");
        let joints = node
            .create_pub(&joints)
            .build()
            .map_err(|e| err(&joints, e))?;
        let tip = node.create_pub(&tip).build().map_err(|e| err(&tip, e))?;
        let wrench = node
            .create_pub(&wrench)
            .build()
            .map_err(|e| err(&wrench, e))?;
        let tf = node.create_pub("/tf").build().map_err(|e| err("/tf", e))?;
        let remote = node
            .create_pub(&remote)
            .build()
            .map_err(|e| err(&remote, e))?;
        let latched = QosProfile {
            reliability: QosReliability::Reliable,
            durability: QosDurability::TransientLocal,
            history: QosHistory::KeepLast(std::num::NonZeroUsize::MIN),
            ..QosProfile::default()
        };
        let description_pub = node
            .create_pub::<hiroz_msgs::std_msgs::String>(&description)
            .with_qos(latched)
            .build()
            .map_err(|e| err(&description, e))?;
        description_pub
            .publish(&hiroz_msgs::std_msgs::String { data: urdf })
            .map_err(|e| err(&description, e))?;
        let operator = hand
            .map(|h| operator::subscribe(&node, config, h))
            .transpose()?;
        let robot = match &outside {
            Some(topics) => {
                let joints = topics.joints.clone().unwrap_or_else(|| {
                    let name = |i: usize| chain.bodies[i].joint.clone();
                    [name(0), name(1)]
                });
                Some(plant::RobotPort::start(&node, config, topics, joints)?)
            }
            None => None,
        };
        let (queue, snapshots) = sync_channel::<(Snapshot, Stamps)>(QUEUE);
        let thread = std::thread::Builder::new()
            .name(format!("{side}-ros2"))
            .spawn(move || {
                // Held until the run ends: the context, the node and the latched description.
                let _keep = (&ctx, &node, &description_pub, &operator);
                let mut stats = Ros2Report::default();
                for (
                    s,
                    Stamps {
                        tick_ns: ns,
                        remote_ns,
                    },
                ) in snapshots
                {
                    let force = match side {
                        Side::Master => s.outputs.f_coupling_n,
                        Side::Slave => s.outputs.f_env_n,
                    };
                    let puts = [
                        joints.publish(&messages::joint_state(&chain, &s, ns)),
                        tip.publish(&messages::tip_pose(&chain, &s, ns)),
                        tf.publish(&messages::transforms(&chain, &s, ns)),
                        wrench.publish(&messages::wrench(force, ns)),
                        messages::remote_tip_pose(&s, remote_ns)
                            .map_or(Ok(()), |p| remote.publish(&p)),
                    ];
                    for e in puts.into_iter().filter_map(Result::err) {
                        stats.errors += 1;
                        if stats.errors == 1 {
                            tracing::warn!("{side}: ROS 2: {e}");
                        }
                    }
                    stats.published += 1;
                }
                let _ = ctx.shutdown();
                stats
            })
            .context("starting the ROS 2 thread")?;
        Ok(Ros2Node {
            queue: Some(queue),
            thread: Some(thread),
            dropped: 0,
            every: config.every,
            robot,
        })
    }

    /// Publish every this many ticks.
    pub fn every(&self) -> u64 {
        self.every
    }

    /// Hand the snapshot of a tick to the node; never waits.
    pub fn publish(&mut self, s: Snapshot, stamps: Stamps) {
        if let Some(q) = &self.queue {
            match q.try_send((s, stamps)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped += 1
                }
            }
        }
    }

    /// The arm outside the program, if it is.
    pub fn robot(&mut self) -> Option<&mut plant::RobotPort> {
        self.robot.as_mut()
    }

    /// Let the node publish what it holds and close it; and what the outside arm did.
    pub fn finish(mut self) -> (Ros2Report, Option<PlantReport>) {
        let plant = self.robot.take().map(plant::RobotPort::finish);
        drop(self.queue.take());
        let mut stats = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        stats.dropped += self.dropped;
        (stats, plant)
    }
}
