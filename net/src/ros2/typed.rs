//! What a typed subscription never sees: messages on its topic of another type, or of another
//! type hash (a publisher of another ROS 2 distribution, whose rmw_zenoh hashes types
//! differently or not at all). rmw_zenoh puts the type and its hash in every message's key
//! (`<domain>/<topic>/<type>/<hash>`), so a typed subscriber's key does not match them and
//! they would vanish without a word; a raw subscription on the topic's every type counts them
//! as refused (`type`), and the first is logged, naming what came and what was wanted.

use super::link::keys::{data_subscription, type_of_key};
use hiroz::ros_msg::MessageTypeInfo;
use std::sync::atomic::{AtomicBool, Ordering};
use zenoh::Wait;

/// `topic` as a node in `namespace` resolves it (absolute, or relative to the namespace).
pub fn resolve(namespace: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else {
        format!("{}/{topic}", namespace.trim_end_matches('/'))
    }
}

/// Is a message on `key` of `T` (its type and hash exactly)?
pub fn of_type<T: MessageTypeInfo>(key: &str) -> Option<bool> {
    let (name, hash) = type_of_key(key)?;
    Some(name == T::type_name() && hash == T::type_hash().to_string())
}

/// Call `refuse` for each message on `topic` (fully qualified) of `domain` that is not of `T`;
/// the subscription lives as long as the returned value.
pub fn watch_other_types<T: MessageTypeInfo>(
    session: &zenoh::Session,
    domain: u32,
    topic: &str,
    refuse: impl Fn() + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let said = AtomicBool::new(false);
    let wanted = format!("{} {}", T::type_name(), T::type_hash());
    let name = topic.to_string();
    session
        .declare_subscriber(data_subscription(domain, topic))
        .callback(move |s| {
            let key = s.key_expr().as_str();
            if of_type::<T>(key) == Some(false) {
                refuse();
                if !said.swap(true, Ordering::Relaxed) {
                    let (t, h) = type_of_key(key).unwrap_or_default();
                    tracing::warn!(
                        "ROS 2: {name}: a message of type {t} {h}, refused: this node takes {wanted} (another ROS 2 distribution?)"
                    );
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("ROS 2: watching {topic}'s types: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hiroz_msgs::sensor_msgs::JointState;

    #[test]
    fn a_key_of_another_hash_or_type_is_not_the_subscriptions() {
        let ours = format!(
            "0/joint_states/{}/{}",
            JointState::type_name(),
            JointState::type_hash()
        );
        assert_eq!(of_type::<JointState>(&ours), Some(true));
        // Humble's rmw_zenoh has no type hashes.
        let humble = format!(
            "0/joint_states/{}/TypeHashNotSupported",
            JointState::type_name()
        );
        assert_eq!(of_type::<JointState>(&humble), Some(false));
        let other = format!(
            "0/joint_states/std_msgs::msg::dds_::String_/{}",
            JointState::type_hash()
        );
        assert_eq!(of_type::<JointState>(&other), Some(false));
        assert_eq!(
            resolve("/teleop", "operator/target"),
            "/teleop/operator/target"
        );
        assert_eq!(resolve("/teleop", "/joint_states"), "/joint_states");
        assert_eq!(resolve("/", "cmd_vel"), "/cmd_vel");
    }
}
