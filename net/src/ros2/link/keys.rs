//! The names of the link, pure: a ROS 2 topic name checked as rcl checks it, the Zenoh keys a
//! topic's messages travel on (rmw_zenoh's `<domain>/<topic>/<type>/<hash>`), and the graph
//! entities (liveliness tokens) the link declares, formed by hiroz's rmw_zenoh formatter so
//! they are the ones `ros2 topic list -t` reads.

use hiroz::entity::{EndpointEntity, EndpointKind, NodeEntity, TypeHash, TypeInfo};
use hiroz_protocol::qos::{QosDurability, QosHistory, QosProfile};
use hiroz_protocol::KeyExprFormat;

/// The link's node name in both domains.
pub const NODE_NAME: &str = "teleop_link";

/// `name` fully qualified (a relative name is in the root namespace, as a node in `/` would
/// resolve it), or why it is not a topic name: tokens of letters, digits and `_`, not starting
/// with a digit, separated by single `/`, no `__`, no `~` or substitution (the link has no
/// node namespace to expand them in).
pub fn qualify_topic(name: &str) -> Result<String, String> {
    let bare = name.strip_prefix('/').unwrap_or(name);
    if bare.is_empty() {
        return Err("is empty".into());
    }
    for token in bare.split('/') {
        if token.is_empty() {
            return Err("has an empty token (`//` or a trailing `/`)".into());
        }
        if let Some(c) = token
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
        {
            return Err(format!(
                "has {c:?}: a topic name takes letters, digits, `_` and `/`"
            ));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(format!("token {token:?} starts with a digit"));
        }
        if token.contains("__") {
            return Err(format!("token {token:?} holds `__`"));
        }
    }
    Ok(format!("/{bare}"))
}

/// The key expression of every message on `topic` (fully qualified) in `domain`, whatever its
/// type: the two chunks after the topic are its type and type hash (a deeper topic's keys have
/// more chunks, so `/a` does not catch `/a/b`).
pub fn data_subscription(domain: u32, topic: &str) -> String {
    format!("{domain}/{}/*/*", topic.trim_start_matches('/'))
}

/// The type and type hash of a message's `key` on a subscription of [`data_subscription`].
pub fn type_of_key(key: &str) -> Option<(&str, &str)> {
    let mut chunks = key.rsplitn(3, '/');
    let hash = chunks.next()?;
    let type_name = chunks.next()?;
    chunks.next()?;
    Some((type_name, hash))
}

/// The key a message of `topic` with `type_name` and `hash` is published on in `domain`.
pub fn data_key(domain: u32, topic: &str, type_name: &str, hash: &str) -> String {
    format!(
        "{domain}/{}/{type_name}/{hash}",
        topic.trim_start_matches('/')
    )
}

/// The link's node in `domain` (ids are the session's, unique across its entities).
pub fn node(domain: u32, zid: zenoh::session::ZenohId, id: usize) -> NodeEntity {
    NodeEntity::new(
        domain as usize,
        zid,
        id,
        NODE_NAME.into(),
        String::new(),
        String::new(),
    )
}

/// A publisher or subscription of `node` on `topic`, of type `type_name` with `hash` (an RIHS01
/// string; a hash that is not one, e.g. a Humble peer's, is advertised as zero), with `qos`.
pub fn endpoint(
    node: &NodeEntity,
    id: usize,
    kind: EndpointKind,
    topic: &str,
    (type_name, hash): (&str, &str),
    qos: QosProfile,
) -> EndpointEntity {
    EndpointEntity {
        id,
        node: Some(node.clone()),
        kind,
        topic: topic.to_string(),
        type_info: Some(TypeInfo {
            name: type_name.to_string(),
            hash: TypeHash::from_rihs_string(hash).unwrap_or(TypeHash::zero()),
        }),
        qos,
    }
}

/// How many messages a transient-local topic keeps for a late subscriber (`None`: volatile):
/// its history depth, or 42 for keep-all or a depth of zero, as rmw_zenoh rewrites them.
pub fn kept(qos: &QosProfile) -> Option<usize> {
    if qos.durability != QosDurability::TransientLocal {
        return None;
    }
    Some(match qos.history {
        QosHistory::KeepLast(d) if d > 0 => d,
        _ => 42,
    })
}

/// The liveliness token of `node`.
pub fn node_token(node: &NodeEntity) -> zenoh::Result<zenoh::key_expr::KeyExpr<'static>> {
    Ok(KeyExprFormat::default().node_liveliness_key_expr(node)?.0)
}

/// The liveliness token of `endpoint`.
pub fn endpoint_token(
    endpoint: &EndpointEntity,
) -> zenoh::Result<zenoh::key_expr::KeyExpr<'static>> {
    let zid = endpoint
        .node
        .as_ref()
        .map(|n| n.z_id)
        .ok_or("an endpoint without its node")?;
    Ok(KeyExprFormat::default()
        .liveliness_key_expr(endpoint, &zid)?
        .0)
}

/// The graph tokens of `domain` (history included: the publishers already there).
pub fn graph_of(domain: u32) -> String {
    KeyExprFormat::default().liveliness_pattern(domain as usize)
}

/// A publisher of `topic` that `token` declares, with its type, hash and QoS, unless it is
/// one of `own`'s (the session's) or not a publisher.
pub fn publisher_in(
    token: &zenoh::key_expr::KeyExpr,
    topic_of: impl Fn(&str) -> bool,
    own: zenoh::session::ZenohId,
) -> Option<(String, String, String, QosProfile)> {
    let hiroz::entity::Entity::Endpoint(e) =
        KeyExprFormat::default().parse_liveliness(token).ok()?
    else {
        return None;
    };
    let node = e.node.as_ref()?;
    if e.kind != EndpointKind::Publisher || node.z_id == own || !topic_of(&e.topic) {
        return None;
    }
    let t = e.type_info?;
    Some((e.topic, t.name, t.hash.to_rihs_string(), e.qos))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_are_checked_and_qualified() {
        assert_eq!(qualify_topic("/cmd_vel").unwrap(), "/cmd_vel");
        assert_eq!(qualify_topic("cmd_vel").unwrap(), "/cmd_vel");
        assert_eq!(
            qualify_topic("/camera/image_raw").unwrap(),
            "/camera/image_raw"
        );
        for bad in [
            "", "/", "/a//b", "/a/", "/a b", "/9lives", "/a__b", "~/x", "/{node}",
        ] {
            assert!(qualify_topic(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn keys_as_rmw_zenoh_forms_them() {
        // rmw_zenoh's design document: `0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66...`.
        let hash = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
        let key = data_key(0, "/chatter", "std_msgs::msg::dds_::String_", hash);
        assert_eq!(
            key,
            format!("0/chatter/std_msgs::msg::dds_::String_/{hash}")
        );
        assert_eq!(data_subscription(0, "/chatter"), "0/chatter/*/*");
        assert_eq!(
            type_of_key(&key),
            Some(("std_msgs::msg::dds_::String_", hash))
        );
        assert_eq!(type_of_key("x"), None);
    }

    #[test]
    fn tokens_are_the_ones_the_graph_reads() {
        let zid: zenoh::session::ZenohId = "1234567890abcdef".parse().unwrap();
        let n = node(7, zid, 0);
        let hash = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
        let e = endpoint(
            &n,
            3,
            EndpointKind::Publisher,
            "/camera/image_raw",
            ("std_msgs::msg::dds_::String_", hash),
            QosProfile::default(),
        );
        assert_eq!(
            node_token(&n).unwrap().as_str(),
            format!("@ros2_lv/7/{zid}/0/0/NN/%/%/teleop_link")
        );
        let token = endpoint_token(&e).unwrap();
        assert!(
            token.as_str().starts_with(&format!(
                "@ros2_lv/7/{zid}/0/3/MP/%/%/teleop_link/%camera%image_raw/std_msgs::msg::dds_::String_/{hash}/"
            )),
            "{token}"
        );
        // Another session's publisher of the topic is found, ours is not.
        let other: zenoh::session::ZenohId = "fedcba0987654321".parse().unwrap();
        let found = publisher_in(&token, |t| t == "/camera/image_raw", other).unwrap();
        assert_eq!(found.0, "/camera/image_raw");
        assert_eq!(found.2, hash);
        assert!(publisher_in(&token, |t| t == "/camera/image_raw", zid).is_none());
        assert!(publisher_in(&token, |t| t == "/other", other).is_none());
    }
}
