//! Secure mode: Zenoh over QUIC (TLS 1.3) with mutual authentication, and access control by
//! identity.
//!
//! Every program presents a certificate signed by the run's CA; its identity is the
//! certificate's common name (`master`, `slave`, `channel-emulator`, `observer`).
//! `teleop certs DIR` makes the CA and the certificates ([`Identity::files`] names them).
//!
//! Who may do what is written down once, here, as Zenoh access-control rules, with
//! `default_permission = deny` on every node:
//!
//! | identity           | may put                          | receives (egress from the emulator)        |
//! |--------------------|----------------------------------|--------------------------------------------|
//! | `master`           | `teleop/*/master/{state,telemetry}` | `start`, `slave/state/delayed`, `operator` |
//! | `slave`            | `teleop/*/slave/{state,telemetry}`  | `start`, `master/state/delayed`            |
//! | `channel-emulator` | `start`, `*/state/delayed`, `operator` | the arms' raw states and telemetry      |
//! | `observer`         | nothing (may subscribe to `teleop/**`) | raw and delayed states (the live view) |
//!
//! A person's inputs (`teleop/*/operator`, `[operator] kind = "live"`) come from the emulator's
//! live view only: no identity may put them into the emulator, and the master takes them from
//! the emulator alone. The live view itself (a WebSocket server without authentication)
//! listens on loopback unless `--live` names another address.
//!
//! The emulator is the gate: it enforces the table on what enters it, and that is what stops a
//! client holding a valid certificate of another program (tested). Zenoh checks the identity
//! of the last hop, not of the origin, so an arm's own rules (only `channel-emulator` may put
//! its delayed input) only refuse a peer that reaches the arm directly; with the emulator's
//! rules switched off, forgeries routed through it do reach the arms (tried). In secure mode
//! the arms open no listener of their own and do not follow gossip: the emulator is their only
//! link. End-to-end authenticity (signed samples) would be the next step if the relay itself
//! were not trusted.

use anyhow::Result;
use runfolder::exit::BadInput;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Who a program is, as its certificate says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Identity {
    /// The master arm.
    Master,
    /// The slave arm.
    Slave,
    /// The relay that applies the delays.
    ChannelEmulator,
    /// A read-only watcher (the live view of `teleop run`).
    Observer,
    /// A robot outside the program (`plant = "ros2"`): its driver's ROS 2 node, which puts
    /// its joint states and takes its arm's efforts ([`crate::ros2::secure`]).
    Robot,
}

impl Identity {
    /// Every identity `teleop certs` issues a certificate for.
    pub const ALL: [Identity; 5] = [
        Identity::Master,
        Identity::Slave,
        Identity::ChannelEmulator,
        Identity::Observer,
        Identity::Robot,
    ];

    /// The certificate's common name, which is also the file stem and the compose service.
    pub fn name(self) -> &'static str {
        match self {
            Identity::Master => "master",
            Identity::Slave => "slave",
            Identity::ChannelEmulator => "channel-emulator",
            Identity::Observer => "observer",
            Identity::Robot => "robot",
        }
    }

    /// The identity of an arm.
    pub fn of_side(side: common::Side) -> Identity {
        match side {
            common::Side::Master => Identity::Master,
            common::Side::Slave => Identity::Slave,
        }
    }

    /// The arm this identity is, if it is one.
    pub fn side(self) -> Option<common::Side> {
        match self {
            Identity::Master => Some(common::Side::Master),
            Identity::Slave => Some(common::Side::Slave),
            Identity::ChannelEmulator | Identity::Observer | Identity::Robot => None,
        }
    }

    /// The files of this identity in a certificate folder.
    pub fn files(self, dir: &Path) -> CertFiles {
        CertFiles {
            ca: dir.join(CA_FILE),
            cert: dir.join(format!("{}.pem", self.name())),
            key: dir.join(format!("{}.key", self.name())),
        }
    }
}

/// The CA certificate every program trusts (the CA's key is not kept).
pub const CA_FILE: &str = "ca.pem";

/// The three files a program needs.
#[derive(Debug, Clone)]
pub struct CertFiles {
    /// The CA certificate (PEM).
    pub ca: PathBuf,
    /// This program's certificate (PEM).
    pub cert: PathBuf,
    /// This program's private key (PEM, PKCS#8).
    pub key: PathBuf,
}

impl CertFiles {
    /// Refuse a folder that lacks one of the files, naming it.
    pub fn check(&self) -> Result<()> {
        for f in [&self.ca, &self.cert, &self.key] {
            if !f.is_file() {
                return Err(BadInput(format!(
                    "--tls: {} not found (make the certificates with `teleop certs DIR`)",
                    f.display()
                ))
                .into());
            }
        }
        Ok(())
    }
}

/// The Zenoh settings of secure mode for `who`: TLS with mutual authentication (each side
/// verifies the other's chain against the CA, the client also the server's name) and the
/// access-control rules of [`acl`]. Returned as (key, JSON5 value) pairs for
/// `Config::insert_json5`.
pub fn zenoh_settings(who: Identity, dir: &Path) -> Result<Vec<(String, String)>> {
    let files = who.files(dir);
    files.check()?;
    let path = |p: &Path| -> Result<String> {
        let abs = std::fs::canonicalize(p)
            .map_err(|e| BadInput(format!("--tls: {}: {e}", p.display())))?;
        Ok(serde_json::to_string(&abs.to_string_lossy())?)
    };
    let tls = "transport/link/tls";
    let mut out = vec![
        (format!("{tls}/root_ca_certificate"), path(&files.ca)?),
        (format!("{tls}/listen_certificate"), path(&files.cert)?),
        (format!("{tls}/listen_private_key"), path(&files.key)?),
        (format!("{tls}/connect_certificate"), path(&files.cert)?),
        (format!("{tls}/connect_private_key"), path(&files.key)?),
        (format!("{tls}/enable_mtls"), "true".into()),
        (format!("{tls}/verify_name_on_connect"), "true".into()),
        ("access_control".into(), acl(who).to_string()),
    ];
    if who != Identity::ChannelEmulator {
        out.push(("scouting/gossip/enabled".into(), "false".into()));
    }
    Ok(out)
}

/// One `allow` rule of Zenoh's access control.
pub(crate) fn rule(id: &str, flow: &str, messages: &[&str], key_exprs: &[String]) -> Value {
    json!({
        "id": id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": key_exprs,
    })
}

fn subject(who: Identity) -> Value {
    json!({ "id": who.name(), "cert_common_names": [who.name()] })
}

fn keys(list: &[&str]) -> Vec<String> {
    list.iter().map(|k| format!("teleop/*/{k}")).collect()
}

/// Declarations are metadata (who subscribes to what, who is alive); they carry no samples.
const DECLARATIONS: [&str; 3] = [
    "declare_subscriber",
    "liveliness_token",
    "declare_liveliness_subscriber",
];

/// Rules, subjects and policies of one node's access control.
type Acl = (Vec<Value>, Vec<Value>, Vec<Value>);

/// The access-control configuration of `who`'s own Zenoh node (`default_permission = deny`).
pub fn acl(who: Identity) -> Value {
    let (rules, subjects, policies) = match who {
        Identity::ChannelEmulator => emulator_acl(),
        Identity::Master | Identity::Slave => arm_acl(who),
        Identity::Observer => observer_acl(),
        // The robot's driver is not ours: its own rules are its business. None of our
        // programs runs as it; this denies everything.
        Identity::Robot => (Vec::new(), Vec::new(), Vec::new()),
    };
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The emulator's: what each identity may put into it and be sent.
fn emulator_acl() -> Acl {
    let all = vec!["teleop/**".to_string()];
    let mut rules = vec![rule("declarations-out", "egress", &DECLARATIONS, &all)];
    let mut policies = Vec::new();
    for arm in [common::Side::Master, common::Side::Slave] {
        let (me, other) = (arm.name(), arm.other().name());
        let put = format!("{me}-puts-its-state");
        let sub = format!("{me}-subscribes");
        let tok = format!("{me}-is-alive");
        let out = format!("to-{me}");
        rules.push(rule(
            &put,
            "ingress",
            &["put"],
            &keys(&[&format!("{me}/state"), &format!("{me}/telemetry")]),
        ));
        rules.push(rule(
            &sub,
            "ingress",
            &["declare_subscriber"],
            &keys(&["start", &format!("{other}/state/delayed")]),
        ));
        rules.push(rule(
            &tok,
            "ingress",
            &["liveliness_token"],
            &keys(&[&format!("alive/{me}")]),
        ));
        rules.push(rule(
            &out,
            "egress",
            &["put"],
            &keys(&["start", &format!("{other}/state/delayed")]),
        ));
        let mut own = vec![put, sub, tok, out, "declarations-out".to_string()];
        if arm == common::Side::Master {
            // A person's inputs, which the emulator's live view publishes (nobody
            // else may: no ingress rule admits a put on it).
            rules.push(rule(
                "operator-to-master",
                "egress",
                &["put"],
                &keys(&["operator"]),
            ));
            rules.push(rule(
                "master-subscribes-operator",
                "ingress",
                &["declare_subscriber"],
                &keys(&["operator"]),
            ));
            own.push("operator-to-master".into());
            own.push("master-subscribes-operator".into());
        }
        policies.push(json!({
            "subjects": [me],
            "rules": own,
        }));
    }
    let watched = keys(&["*/state", "*/state/delayed"]);
    // The observer may subscribe to anything (`teleop/**`, what a viewer asks for);
    // what it receives is still only the states (`to-observer`).
    rules.push(rule(
        "observer-subscribes",
        "ingress",
        &["declare_subscriber"],
        &all,
    ));
    rules.push(rule("to-observer", "egress", &["put"], &watched));
    policies.push(json!({
        "subjects": ["observer"],
        "rules": ["observer-subscribes", "to-observer", "declarations-out"],
    }));
    let subjects = vec![
        subject(Identity::Master),
        subject(Identity::Slave),
        subject(Identity::Observer),
    ];
    (rules, subjects, policies)
}

/// An arm's: its input from the emulator only, its own state out.
fn arm_acl(who: Identity) -> Acl {
    let all = vec!["teleop/**".to_string()];
    let side = who.side().expect("an arm");
    let (me, other) = (side.name(), side.other().name());
    let mut inputs = keys(&["start", &format!("{other}/state/delayed")]);
    if side == common::Side::Master {
        // A person's inputs (`[operator] kind = "live"`), from the emulator's live view.
        inputs.extend(keys(&["operator"]));
    }
    let rules = vec![
        rule("from-emulator", "ingress", &["put"], &inputs),
        rule("emulator-declarations", "ingress", &DECLARATIONS, &all),
        rule(
            "to-emulator",
            "egress",
            &["put"],
            &keys(&[&format!("{me}/state"), &format!("{me}/telemetry")]),
        ),
        rule(
            "own-declarations",
            "egress",
            &["declare_subscriber"],
            &inputs,
        ),
        rule(
            "own-token",
            "egress",
            &["liveliness_token"],
            &keys(&[&format!("alive/{me}")]),
        ),
    ];
    let policies = vec![json!({
        "subjects": ["channel-emulator"],
        "rules": ["from-emulator", "emulator-declarations", "to-emulator",
                  "own-declarations", "own-token"],
    })];
    (rules, vec![subject(Identity::ChannelEmulator)], policies)
}

/// The observer's: the states in, its subscriptions out.
fn observer_acl() -> Acl {
    let all = vec!["teleop/**".to_string()];
    let watched = keys(&["*/state", "*/state/delayed"]);
    let rules = vec![
        rule("from-emulator", "ingress", &["put"], &watched),
        rule("emulator-declarations", "ingress", &DECLARATIONS, &all),
        rule("own-declarations", "egress", &["declare_subscriber"], &all),
    ];
    let policies = vec![json!({
        "subjects": ["channel-emulator"],
        "rules": ["from-emulator", "emulator-declarations", "own-declarations"],
    })];
    (rules, vec![subject(Identity::ChannelEmulator)], policies)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Zenoh itself accepts every node's rules (its own parser, not ours).
    #[test]
    fn zenoh_accepts_every_acl() {
        for who in Identity::ALL {
            let mut c = zenoh::Config::default();
            c.insert_json5("access_control", &acl(who).to_string())
                .unwrap_or_else(|e| panic!("{}: {e}", who.name()));
        }
    }

    /// Only the emulator's own node lets an arm's raw state in, and only from that arm.
    #[test]
    fn emulator_admits_each_state_only_from_its_arm() {
        let a = acl(Identity::ChannelEmulator);
        let rules = a["rules"].as_array().unwrap();
        let puts_in: Vec<&Value> = rules
            .iter()
            .filter(|r| r["flows"][0] == "ingress" && r["messages"][0] == "put")
            .collect();
        assert_eq!(puts_in.len(), 2);
        for r in puts_in {
            let keys: Vec<&str> = r["key_exprs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap())
                .collect();
            assert!(keys
                .iter()
                .all(|k| !k.contains("delayed") && !k.contains("**")));
        }
    }

    #[test]
    fn a_missing_file_is_named() {
        let dir = std::env::temp_dir().join("teleop-secure-missing-certs");
        let err = zenoh_settings(Identity::Slave, &dir).unwrap_err();
        assert!(err.to_string().contains("ca.pem"), "{err}");
        assert_eq!(runfolder::exit::code_for(&err), runfolder::exit::BAD_INPUT);
    }
}
