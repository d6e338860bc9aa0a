//! An arm outside the program (`[<side>] plant = "ros2"`): a robot, or a simulator, over
//! ROS 2, driven as ros2_control drives one.
//!
//! The node subscribes to the robot's `sensor_msgs/JointState` (`[<side>.robot]
//! joint_states`) and keeps the newest valid one; each tick the loop takes it
//! ([`RobotPort::tick`]): a state no older than `max_state_age_s` (its header's stamp to the
//! tick's start; the instant it arrived when unstamped) replaces the model's joint state for
//! the tick ([`ArmLoop::measure`]); an older one, or none yet, is an outage of the plant
//! ([`ArmLoop::set_plant_lost`]: in `damp` the arm is decoupled, in `hold` the controller runs
//! on the newest state it has). The tick's effort, `u` of `M q'' + ... = u` (already clamped to
//! `tau_max_nm` by the controller), goes to `<controller>/commands` as
//! `std_msgs/Float64MultiArray` ([`RobotPort::command`]) through the node's own publishing
//! thread: the loop never waits on the network.
//!
//! Checked at the edge, refused and counted by reason, never applied: a message of another
//! type or type hash (`type`, [`super::typed`]), CDR that does not decode (`cdr`), a message without both of the arm's joints (`names`), positions or velocities
//! whose lengths are not the names' (`lengths`), a value that is not finite (`value`).

use crate::stats::TimingSeries;
use common::scenario::RobotTopics;
use common::tick::ArmLoop;
use common::Vec2;
use hiroz::Builder;
use hiroz_msgs::sensor_msgs::JointState;
use hiroz_msgs::std_msgs::{Float64MultiArray, MultiArrayDimension, MultiArrayLayout};
use runfolder::arm::PlantReport;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Commands the publishing thread may hold (a few ticks: the newest is what matters).
const COMMAND_QUEUE: usize = 8;

/// A valid joint state, in the arm's joint order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Joint angles, rad.
    pub q_rad: Vec2,
    /// Joint rates, rad/s.
    pub qd_rad_s: Vec2,
    /// Its header's stamp, ns since the Unix epoch (0: none).
    pub stamp_ns: u64,
}

/// The arm's two joints' angles and rates from `m`, or why not.
pub fn measured(m: &JointState, joints: &[String; 2]) -> Result<Measured, &'static str> {
    let n = m.name.len();
    if m.position.len() != n || m.velocity.len() != n {
        return Err("lengths");
    }
    let at = |joint: &str| m.name.iter().position(|x| x == joint);
    let (Some(i), Some(j)) = (at(&joints[0]), at(&joints[1])) else {
        return Err("names");
    };
    let (q, qd) = (
        Vec2::new(m.position[i], m.position[j]),
        Vec2::new(m.velocity[i], m.velocity[j]),
    );
    if !(q.iter().chain(qd.iter()).all(|v| v.is_finite())) {
        return Err("value");
    }
    let s = &m.header.stamp;
    let stamp_ns = if s.sec >= 0 {
        s.sec as u64 * 1_000_000_000 + s.nanosec as u64
    } else {
        0
    };
    Ok(Measured {
        q_rad: q,
        qd_rad_s: qd,
        stamp_ns,
    })
}

/// The effort command of `u_nm`, as ros2_control's effort controller takes it (one value per
/// joint, in its joints' order).
pub fn command(u_nm: Vec2) -> Float64MultiArray {
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "joints".into(),
                size: 2,
                stride: 2,
            }],
            data_offset: 0,
        },
        data: vec![u_nm[0], u_nm[1]],
    }
}

/// What the subscription's callback shares with the loop.
#[derive(Default)]
struct Intake {
    /// The newest valid state and the instant it arrived (ns since the Unix epoch).
    newest: Option<(Measured, u64)>,
    received: u64,
    refused: BTreeMap<String, u64>,
}

/// The loop's end of the outside arm.
pub struct RobotPort {
    topics: RobotTopics,
    joints: [String; 2],
    intake: Arc<Mutex<Intake>>,
    queue: Option<SyncSender<Vec2>>,
    thread: Option<JoinHandle<()>>,
    published: Arc<AtomicU64>,
    errors: Arc<AtomicU64>,
    dropped: u64,
    ages_us: TimingSeries,
    measured_ticks: u64,
    outage_ticks: u64,
    outages: u64,
    lost: bool,
    _subscription: Box<dyn Send>,
}

/// A deserializer that never fails, so that bad CDR reaches the callback to be counted.
type Checked = super::operator::Checked<<JointState as hiroz::msg::ZMessage>::Serdes>;

impl RobotPort {
    /// Subscribe `node` to the robot's joint states (its joints named `joints`) and start the
    /// thread that publishes its efforts.
    pub fn start(
        node: &hiroz::node::ZNode,
        config: &common::scenario::Ros2Config,
        topics: &RobotTopics,
        joints: [String; 2],
    ) -> anyhow::Result<RobotPort> {
        let intake = Arc::new(Mutex::new(Intake::default()));
        let types = {
            let intake = intake.clone();
            super::typed::watch_other_types::<JointState>(
                node.session(),
                config.domain_id,
                &super::typed::resolve(&config.namespace, &topics.joint_states),
                move || {
                    if let Ok(mut i) = intake.lock() {
                        i.received += 1;
                        *i.refused.entry("type".into()).or_default() += 1;
                    }
                },
            )?
        };
        let subscription = {
            let intake = intake.clone();
            let joints = joints.clone();
            node.create_sub::<JointState>(&topics.joint_states)
                .with_serdes::<Checked>()
                .build_with_callback(move |m: Option<JointState>| {
                    let now = crate::clock::unix_now_ns();
                    let got = m.as_ref().map_or(Err("cdr"), |m| measured(m, &joints));
                    if let Ok(mut intake) = intake.lock() {
                        intake.received += 1;
                        match got {
                            Ok(state) => intake.newest = Some((state, now)),
                            Err(why) => *intake.refused.entry(why.into()).or_default() += 1,
                        }
                    }
                })
                .map_err(|e| {
                    anyhow::anyhow!("ROS 2: subscribing to {}: {e}", topics.joint_states)
                })?
        };
        let publisher = node
            .create_pub::<Float64MultiArray>(&topics.commands)
            .build()
            .map_err(|e| anyhow::anyhow!("ROS 2: publisher {}: {e}", topics.commands))?;
        let (queue, commands) = sync_channel::<Vec2>(COMMAND_QUEUE);
        let (published, errors) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let thread = {
            let (published, errors) = (published.clone(), errors.clone());
            let topic = topics.commands.clone();
            std::thread::Builder::new()
                .name("plant-commands".into())
                .spawn(move || {
                    for u in commands {
                        match publisher.publish(&command(u)) {
                            Ok(()) => published.fetch_add(1, Ordering::Relaxed),
                            Err(e) => {
                                if errors.fetch_add(1, Ordering::Relaxed) == 0 {
                                    tracing::warn!("ROS 2: {topic}: {e}");
                                }
                                0
                            }
                        };
                    }
                })?
        };
        Ok(RobotPort {
            topics: topics.clone(),
            joints,
            intake,
            queue: Some(queue),
            thread: Some(thread),
            published,
            errors,
            dropped: 0,
            ages_us: TimingSeries::new(),
            measured_ticks: 0,
            outage_ticks: 0,
            outages: 0,
            lost: false,
            _subscription: Box::new((subscription, types)),
        })
    }

    /// Wait until the robot's first valid state has come (`stop` or `within` end the wait):
    /// an arm outside joins the run's start only once its robot reports.
    pub fn wait_for_first_state(
        &self,
        within: std::time::Duration,
        stop: &crate::node::StopFlag,
    ) -> anyhow::Result<()> {
        let until = std::time::Instant::now() + within;
        while self
            .intake
            .lock()
            .map(|i| i.newest.is_none())
            .unwrap_or(true)
        {
            if std::time::Instant::now() > until || stop.raised() {
                let refused = self
                    .intake
                    .lock()
                    .map(|i| i.refused.clone())
                    .unwrap_or_default();
                anyhow::bail!(
                    "no valid joint state on {} within {within:?} (refused: {refused:?}): is the robot's driver up, on this domain, and does it name the joints {:?}?",
                    self.topics.joint_states,
                    self.joints
                );
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        Ok(())
    }

    /// Before tick `i`'s start at `now_ns`: hand the newest state to `arm`, or mark the plant
    /// lost. `Some(lost)` when that changed at this tick.
    pub fn tick(&mut self, now_ns: u64, arm: &mut ArmLoop) -> Option<bool> {
        let newest = self.intake.lock().ok().and_then(|i| i.newest);
        let age_ns = newest.map(|(m, arrived)| {
            let stamp = if m.stamp_ns > 0 { m.stamp_ns } else { arrived };
            now_ns.saturating_sub(stamp)
        });
        if let Some(a) = age_ns {
            self.ages_us.record_us(a as f64 * 1e-3);
        }
        let fresh = age_ns.is_some_and(|a| a as f64 * 1e-9 <= self.topics.max_state_age_s);
        if let (true, Some((m, _))) = (fresh, newest) {
            arm.measure(m.q_rad, m.qd_rad_s);
            self.measured_ticks += 1;
        } else {
            self.outage_ticks += 1;
        }
        let lost = !fresh;
        arm.set_plant_lost(lost);
        let changed = lost != self.lost;
        self.outages += (changed && lost) as u64;
        self.lost = lost;
        changed.then_some(lost)
    }

    /// Command the tick's effort; never waits (a full queue drops it, counted).
    pub fn command(&mut self, u_nm: Vec2) {
        if let Some(q) = &self.queue {
            if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = q.try_send(u_nm) {
                self.dropped += 1;
            }
        }
    }

    /// Publish what is queued and say what the plant did.
    pub fn finish(mut self) -> PlantReport {
        drop(self.queue.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let intake = self.intake.lock().map(|i| (i.received, i.refused.clone()));
        let (received, refused) = intake.unwrap_or_default();
        let ages = self.ages_us.spread();
        let ms = |us: f64| us * 1e-3;
        PlantReport {
            joint_states: self.topics.joint_states.clone(),
            commands: self.topics.commands.clone(),
            max_state_age_s: self.topics.max_state_age_s,
            states_received: received,
            states_refused: refused,
            measured_ticks: self.measured_ticks,
            outage_ticks: self.outage_ticks,
            outages: self.outages,
            state_age_ms: runfolder::timing::Spread {
                p01: ms(ages.p01),
                p50: ms(ages.p50),
                p99: ms(ages.p99),
                max: ms(ages.max),
                min_value: ms(ages.min_value),
            },
            commands_published: self.published.load(Ordering::Relaxed),
            commands_dropped: self.dropped,
            command_errors: self.errors.load(Ordering::Relaxed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hiroz::msg::ZDeserializer;
    use hiroz_msgs::builtin_interfaces::Time;
    use hiroz_msgs::std_msgs::Header;

    fn state(names: &[&str], q: &[f64], qd: &[f64]) -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: String::new(),
            },
            name: names.iter().map(|s| s.to_string()).collect(),
            position: q.to_vec(),
            velocity: qd.to_vec(),
            effort: vec![],
        }
    }

    #[test]
    fn a_robots_state_is_taken_in_the_arms_joint_order_and_garbage_is_named() {
        let joints = ["slave/q1".to_string(), "slave/q2".to_string()];
        // A robot's message may carry other joints, in any order.
        let m = state(
            &["gripper", "slave/q2", "slave/q1"],
            &[0.0, 1.2, 0.3],
            &[9.0, -0.5, 0.25],
        );
        assert_eq!(
            measured(&m, &joints),
            Ok(Measured {
                q_rad: Vec2::new(0.3, 1.2),
                qd_rad_s: Vec2::new(0.25, -0.5),
                stamp_ns: 3_000_000_004,
            })
        );
        let bad = |m: JointState| measured(&m, &joints).unwrap_err();
        assert_eq!(bad(state(&["slave/q1"], &[0.3], &[0.0])), "names");
        assert_eq!(
            bad(state(&["slave/q1", "slave/q2"], &[0.3, 1.2], &[])),
            "lengths"
        );
        assert_eq!(
            bad(state(
                &["slave/q1", "slave/q2"],
                &[f64::NAN, 1.2],
                &[0.0, 0.0]
            )),
            "value"
        );
        assert_eq!(
            bad(state(
                &["slave/q1", "slave/q2"],
                &[0.3, 1.2],
                &[0.0, f64::INFINITY]
            )),
            "value"
        );
    }

    #[test]
    fn an_effort_command_is_one_value_per_joint() {
        let c = command(Vec2::new(1.5, -2.0));
        assert_eq!(c.data, vec![1.5, -2.0]);
        assert_eq!(c.layout.dim[0].size, 2);
    }

    #[test]
    fn bad_cdr_reaches_the_callback_as_none() {
        assert!(Checked::deserialize(&[0u8, 1, 0, 0, 9]).unwrap().is_none());
    }
}
