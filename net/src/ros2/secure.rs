//! ROS 2 in secure mode: the arms' ROS 2 nodes go through the same mutual TLS as the rest (each
//! node's session presents its arm's certificate, over QUIC, to the emulator, their only link)
//! and through access rules written here, added to the emulator's and to each node's own
//! (`default_permission = deny` everywhere, as in [`crate::secure`]):
//!
//! | identity   | may put (ROS 2)                                           | receives (ROS 2)                  |
//! |------------|-----------------------------------------------------------|-----------------------------------|
//! | `master`   | `<d>/<ns>/master/**` (its topics and services), `<d>/tf/**` | the graph                        |
//! | `slave`    | `<d>/<ns>/slave/**`, `<d>/tf/**`                           | the graph                         |
//! | `observer` | nothing                                                    | every arm's topic, the graph, the description's history |
//! | `robot`    | an outside arm's `joint_states`                            | that arm's `<controller>/commands` |
//!
//! An arm outside the program (`plant = "ros2"`) adds its topics: the robot's driver, holding
//! the run's `robot` certificate, may put its `joint_states` and receives the efforts; only
//! the arm it is may put on `<controller>/commands` and receive its joint states.
//!
//! `<d>` is the ROS domain and `<ns>` the namespace without its leading `/` (with several pairs,
//! `<ns>/<pair>`). Each identity may declare graph tokens (`@ros2_lv/<d>/**`: their names are
//! not checked, a limit said in the guide) and the history queryables of its own topics
//! (`.../@adv/**`, transient local). No identity may put a person's device topics
//! (`operator/target`, `operator/wrench`, `cmd_vel`) in secure mode: the live view stays the
//! only source of a person's inputs, as the Zenoh operator topic's. Both arms may put `/tf` (one
//! topic, each arm's frames in it): an arm could write the other's frames there; the states
//! and poses are each arm's alone.

use crate::secure::{rule, Identity};
use serde_json::{json, Value};

/// Where a run's ROS 2 traffic lives: its domain and its nodes' namespace.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Scope {
    /// The ROS domain.
    pub domain: u32,
    /// The namespace (`/teleop`; with pairs their common base).
    pub namespace: String,
    /// The arms outside the program, with their robots' topics.
    pub outside: Vec<(common::Side, common::scenario::RobotTopics)>,
}

impl Ros2Scope {
    /// The scope of a run of `sc` with ROS 2 settings `config`.
    pub fn of(sc: &common::scenario::Scenario, config: &common::scenario::Ros2Config) -> Ros2Scope {
        Ros2Scope {
            domain: config.domain_id,
            namespace: config.namespace.clone(),
            outside: [common::Side::Master, common::Side::Slave]
                .into_iter()
                .filter_map(|s| Some((s, sc.side(s).plant.robot()?.clone())))
                .collect(),
        }
    }

    /// The key expressions of `side`'s own topics and services: its node's name under the
    /// namespace, or under one pair's.
    fn own(&self, side: common::Side) -> Vec<String> {
        let (d, ns) = (self.domain, self.namespace.trim_matches('/'));
        let base = if ns.is_empty() {
            d.to_string()
        } else {
            format!("{d}/{ns}")
        };
        let s = side.name();
        vec![
            format!("{base}/{s}/**"),
            format!("{base}/*/{s}/**"),
            format!("{d}/tf/**"),
        ]
    }

    /// The history (`@adv`, transient local) keys under `keys`.
    fn history(keys: &[String]) -> Vec<String> {
        keys.iter()
            .map(|k| format!("{}/@adv/**", k.trim_end_matches("/**")))
            .map(|k| k.replacen("/@adv/**", "/**/@adv/**", 1))
            .collect()
    }

    /// The key expressions of a topic name as a node in the namespace resolves it (absolute,
    /// or relative to the namespace), with its type and hash.
    fn topic(&self, name: &str) -> Vec<String> {
        let path = match name.strip_prefix('/') {
            Some(abs) => abs.to_string(),
            None => format!("{}/{name}", self.namespace.trim_matches('/')),
        };
        let key = format!("{}/{}/**", self.domain, path.trim_start_matches('/'));
        let history = Self::history(std::slice::from_ref(&key));
        [vec![key], history].concat()
    }

    /// An outside arm's robot topics: (its joint states, its commands).
    fn robot(&self, side: common::Side) -> Option<(Vec<String>, Vec<String>)> {
        let (_, t) = self.outside.iter().find(|(s, _)| *s == side)?;
        Some((self.topic(&t.joint_states), self.topic(&t.commands)))
    }

    fn graph(&self) -> String {
        format!("@ros2_lv/{}/**", self.domain)
    }

    fn everything(&self) -> Vec<String> {
        vec![
            format!("{}/**", self.domain),
            format!("{}/**/@adv/**", self.domain),
        ]
    }
}

/// What a graph participant declares and asks (tokens, and who is alive).
const GRAPH: [&str; 4] = [
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "reply",
];

/// The rules of `side`'s robot (outside the program), added to `rules`, their ids to
/// `robot`: it puts its joint states (`states`) and receives the efforts (`commands`). Returns
/// the id of the rule that sends the joint states on to `side`.
fn robot_of(
    side: common::Side,
    states: &[String],
    commands: &[String],
    all: &[String],
    rules: &mut Vec<Value>,
    robot: &mut Vec<String>,
) -> String {
    let s = side.name();
    let r = format!("ros2-robot-of-{s}");
    let mut add = |id: String, flow: &str, messages: &[&str], keys: &[String]| {
        rules.push(rule(&id, flow, messages, keys));
        id
    };
    let ids = [
        add(
            format!("{r}-puts"),
            "ingress",
            &["put", "declare_queryable", "reply"],
            states,
        ),
        add(
            format!("{r}-subscribes"),
            "ingress",
            &["declare_subscriber", "query"],
            all,
        ),
        // Who subscribes to anything (a publisher sends only where a subscriber is).
        add(
            format!("{r}-learns"),
            "egress",
            &["declare_subscriber", "declare_queryable", "query"],
            all,
        ),
        add(format!("{r}-gets"), "egress", &["put", "reply"], commands),
    ];
    robot.extend(ids);
    add(
        format!("ros2-{s}-gets-states"),
        "egress",
        &["put", "reply"],
        states,
    )
}

/// Add the ROS 2 rules for `scope` to the emulator's access control `acl` (its rules,
/// subjects and policies as [`crate::secure::acl`] made them).
pub fn add_to_emulator(acl: &mut Value, scope: &Ros2Scope) {
    let mut rules = Vec::new();
    let grant = |acl: &mut Value, subject: &str, ids: Vec<String>| {
        acl["policies"]
            .as_array_mut()
            .expect("policies")
            .push(json!({ "subjects": [subject], "rules": ids }));
    };
    let all = scope.everything();
    let graph = vec![scope.graph()];
    let mut robot_rules: Vec<String> = Vec::new();
    rules.push(rule("ros2-graph-in", "ingress", &GRAPH, &graph));
    rules.push(rule("ros2-graph-out", "egress", &GRAPH, &graph));
    for side in [common::Side::Master, common::Side::Slave] {
        let s = side.name();
        let own = scope.own(side);
        let mut own_all = own.clone();
        own_all.extend(Ros2Scope::history(&own));
        let mut extra = Vec::new();
        if let Some((states, commands)) = scope.robot(side) {
            own_all.extend(commands.clone());
            extra.push(robot_of(
                side,
                &states,
                &commands,
                &all,
                &mut rules,
                &mut robot_rules,
            ));
        }
        rules.push(rule(
            &format!("ros2-{s}-puts"),
            "ingress",
            &["put", "declare_queryable", "reply"],
            &own_all,
        ));
        // Its node's subscriptions (the graph's and the device topics'; nothing is put on
        // the device topics, see above), and the queries of its own subscribers' history.
        rules.push(rule(
            &format!("ros2-{s}-subscribes"),
            "ingress",
            &["declare_subscriber", "query"],
            &all,
        ));
        rules.push(rule(
            &format!("ros2-to-{s}"),
            "egress",
            &["declare_subscriber", "declare_queryable", "query", "reply"],
            &all,
        ));
        grant(
            acl,
            s,
            vec![
                format!("ros2-{s}-puts"),
                format!("ros2-{s}-subscribes"),
                format!("ros2-to-{s}"),
                "ros2-graph-in".into(),
                "ros2-graph-out".into(),
            ]
            .into_iter()
            .chain(extra)
            .collect(),
        );
    }
    if !robot_rules.is_empty() {
        robot_rules.extend(["ros2-graph-in".into(), "ros2-graph-out".into()]);
        grant(acl, Identity::Robot.name(), robot_rules);
        acl["subjects"]
            .as_array_mut()
            .expect("subjects")
            .push(json!({ "id": "robot", "cert_common_names": ["robot"] }));
    }
    rules.push(rule(
        "ros2-observer-subscribes",
        "ingress",
        &["declare_subscriber", "query"],
        &all,
    ));
    rules.push(rule(
        "ros2-to-observer",
        "egress",
        &["put", "reply", "declare_queryable", "declare_subscriber"],
        &all,
    ));
    grant(
        acl,
        "observer",
        vec![
            "ros2-observer-subscribes".into(),
            "ros2-to-observer".into(),
            "ros2-graph-in".into(),
            "ros2-graph-out".into(),
        ],
    );
    acl["rules"].as_array_mut().expect("rules").extend(rules);
}

/// The access control of `side`'s ROS 2 node's own session: its topics and services out,
/// the graph, the history queries of its subscribers and replies of its publishers' caches,
/// all with the emulator only.
pub fn node_acl(side: common::Side, scope: &Ros2Scope) -> Value {
    let own = scope.own(side);
    let mut own_all = own.clone();
    own_all.extend(Ros2Scope::history(&own));
    let all = scope.everything();
    let graph = vec![scope.graph()];
    let mut states = Vec::new();
    if let Some((s, commands)) = scope.robot(side) {
        own_all.extend(commands);
        states = s;
    }
    let mut rules = vec![
        rule(
            "out",
            "egress",
            &["put", "declare_queryable", "reply"],
            &own_all,
        ),
        rule("asks", "egress", &["declare_subscriber", "query"], &all),
        rule(
            "answers-in",
            "ingress",
            &["query", "reply", "declare_subscriber", "declare_queryable"],
            &all,
        ),
        rule("graph-out", "egress", &GRAPH, &graph),
        rule("graph-in", "ingress", &GRAPH, &graph),
    ];
    let mut ids = vec!["out", "asks", "answers-in", "graph-out", "graph-in"];
    if !states.is_empty() {
        rules.push(rule("robot-states-in", "ingress", &["put"], &states));
        ids.push("robot-states-in");
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{ "id": Identity::ChannelEmulator.name(), "cert_common_names": [Identity::ChannelEmulator.name()] }],
        "policies": [{
            "subjects": [Identity::ChannelEmulator.name()],
            "rules": ids,
        }],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scope() -> Ros2Scope {
        Ros2Scope {
            domain: 0,
            namespace: "/teleop".into(),
            outside: vec![(
                common::Side::Slave,
                common::scenario::RobotTopics {
                    joint_states: "/joint_states".into(),
                    commands: "arm/commands".into(),
                    max_state_age_s: 0.02,
                    joints: None,
                },
            )],
        }
    }

    /// Zenoh itself accepts the rules (its own parser).
    #[test]
    fn zenoh_accepts_the_ros2_rules() {
        let mut emulator = crate::secure::acl(Identity::ChannelEmulator);
        add_to_emulator(&mut emulator, &scope());
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &emulator.to_string())
            .unwrap();
        for side in [common::Side::Master, common::Side::Slave] {
            let mut c = zenoh::Config::default();
            c.insert_json5("access_control", &node_acl(side, &scope()).to_string())
                .unwrap();
        }
    }

    /// An arm puts only under its own node's name (and `/tf`); nobody puts a device topic.
    #[test]
    fn each_arm_puts_only_its_own_topics() {
        let mut acl = crate::secure::acl(Identity::ChannelEmulator);
        add_to_emulator(&mut acl, &scope());
        let rule = |id: &str| {
            acl["rules"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .unwrap()["key_exprs"]
                .clone()
        };
        assert_eq!(
            rule("ros2-master-puts"),
            json!([
                "0/teleop/master/**",
                "0/teleop/*/master/**",
                "0/tf/**",
                "0/teleop/master/**/@adv/**",
                "0/teleop/*/master/**/@adv/**",
                "0/tf/**/@adv/**"
            ])
        );
        assert_eq!(
            rule("ros2-robot-of-slave-puts"),
            json!(["0/joint_states/**", "0/joint_states/**/@adv/**"])
        );
        assert_eq!(
            rule("ros2-robot-of-slave-gets"),
            json!([
                "0/teleop/arm/commands/**",
                "0/teleop/arm/commands/**/@adv/**"
            ])
        );
        let puts: Vec<&Value> = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| {
                r["flows"][0] == "ingress"
                    && r["messages"].as_array().unwrap().contains(&json!("put"))
            })
            .collect();
        for r in puts {
            let text = r["key_exprs"].to_string();
            assert!(
                !text.contains("operator") && !text.contains("cmd_vel"),
                "{r}"
            );
            assert!(!text.contains("\"0/**\""), "{r}");
        }
    }
}
