//! Zenoh sessions and key expressions: the flags every program takes, the configuration they
//! make, and the names of the topics.

use crate::secure::Identity;
use anyhow::{Context, Result};
use runfolder::exit::BadInput;
use std::path::PathBuf;

/// Zenoh flags, flattened into every program's arguments.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Zenoh endpoint to connect to, e.g. `tcp/127.0.0.1:7447`. Repeatable.
    /// Default for the arms: `tcp/127.0.0.1:7447` (the channel emulator's default listener).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447`. Repeatable.
    /// Default for the channel emulator: `tcp/127.0.0.1:7447`.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh mode.
    #[arg(long, value_enum, default_value_t = Mode::Peer)]
    pub mode: Mode,
    /// A full Zenoh configuration file (JSON5); the flags above are applied on top of it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Enable multicast scouting (off by default: endpoints are explicit).
    #[arg(long)]
    pub multicast_scouting: bool,
    /// Secure mode: TLS 1.3 over QUIC with mutual authentication and access control by
    /// identity, with the certificates `teleop certs DIR` made. Endpoints must then be
    /// `quic/...` (the defaults become `quic/127.0.0.1:7447`).
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
}

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer.
    #[default]
    Peer,
    /// Client of a router or peer.
    Client,
    /// Router.
    Router,
}

/// The default endpoint the channel emulator listens on and the arms connect to.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// A loopback port that is free now for TCP, or for UDP (`udp`, a QUIC listener), chosen
/// below Linux's ephemeral range (32768-60999 by default).
///
/// A port that the kernel hands out for `bind(0)` is free only until the next `bind(0)` or
/// outgoing connection takes it: the peers' own random listeners and connections did, about
/// once in a dozen runs of a test, before the emulator bound the port picked for it. Ports
/// below the range are never handed out that way.
pub fn free_loopback_port(udp: bool) -> Result<u16> {
    const LOW: u32 = 20_000;
    const HIGH: u32 = 32_768;
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0)
        ^ std::process::id().wrapping_mul(2_654_435_761);
    let mut x = seed;
    for _ in 0..200 {
        x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        let port = (LOW + (x >> 8) % (HIGH - LOW)) as u16;
        let free = if udp {
            std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok()
        } else {
            std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
        };
        if free {
            return Ok(port);
        }
    }
    anyhow::bail!("no free loopback port in {LOW}..{HIGH}")
}

impl ZenohArgs {
    /// Build the Zenoh configuration of program `who`. `default_connect` / `default_listen`
    /// apply when the user gave neither `--connect` nor `--listen` nor a config file (in
    /// secure mode with `quic/` in place of `tcp/`).
    pub fn config(
        &self,
        who: Identity,
        default_connect: &[&str],
        default_listen: &[&str],
    ) -> Result<zenoh::Config> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| BadInput(format!("--zenoh-config {}: {e}", path.display())))?,
            None => zenoh::Config::default(),
        };
        let mode = match self.mode {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        };
        let set = |config: &mut zenoh::Config, key: &str, value: String| -> Result<()> {
            config
                .insert_json5(key, &value)
                .map_err(|e| BadInput(format!("zenoh config {key} = {value}: {e}")))?;
            Ok(())
        };
        set(&mut config, "mode", format!("{mode:?}"))?;
        if self.zenoh_config.is_none() || self.multicast_scouting {
            set(
                &mut config,
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            )?;
        }
        let explicit =
            !self.connect.is_empty() || !self.listen.is_empty() || self.zenoh_config.is_some();
        let secure = self.tls.is_some();
        let default = |list: &[&str]| -> Vec<String> {
            list.iter()
                .map(|s| match s.strip_prefix("tcp/") {
                    Some(addr) if secure => format!("quic/{addr}"),
                    _ => s.to_string(),
                })
                .collect()
        };
        let (connect, listen): (Vec<String>, Vec<String>) = if explicit {
            (self.connect.clone(), self.listen.clone())
        } else {
            (default(default_connect), default(default_listen))
        };
        if secure {
            for (flag, list) in [("--connect", &connect), ("--listen", &listen)] {
                if let Some(e) = list.iter().find(|e| !e.starts_with("quic/")) {
                    return Err(BadInput(format!(
                        "{flag} {e}: secure mode (--tls) takes quic/ endpoints only"
                    ))
                    .into());
                }
            }
        }
        if !connect.is_empty() {
            set(
                &mut config,
                "connect/endpoints",
                serde_json::to_string(&connect)?,
            )?;
            // Retry quickly: programs may be started in any order.
            set(
                &mut config,
                "connect/retry",
                r#"{"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2.0}"#
                    .into(),
            )?;
        }
        if !listen.is_empty() || (secure && self.zenoh_config.is_none()) {
            // In secure mode an empty list matters: it replaces Zenoh's default plain-TCP
            // listener of a peer, which would be a way around the emulator.
            set(
                &mut config,
                "listen/endpoints",
                serde_json::to_string(&listen)?,
            )?;
        }
        if let Some(dir) = &self.tls {
            for (key, value) in crate::secure::zenoh_settings(who, dir)? {
                set(&mut config, &key, value)?;
            }
            tracing::info!(
                "secure mode as {}: TLS 1.3 over QUIC with mutual authentication (CA {}), access control on",
                who.name(),
                dir.join(crate::secure::CA_FILE).display()
            );
        }
        Ok(config)
    }
}

/// Open a Zenoh session.
pub fn open(config: zenoh::Config) -> Result<zenoh::Session> {
    use zenoh::Wait;
    zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("opening the Zenoh session")
}

/// How long a program that is done waits for its Zenoh session to close.
pub const CLOSE_WITHIN: std::time::Duration = std::time::Duration::from_secs(1);

/// Close `session`, waiting at most `within`: a QUIC peer that has already gone never
/// acknowledges the close, and Zenoh would wait its full 10 s for it. The program is about to
/// exit, which ends the closing thread if it is still waiting.
pub fn close_within(session: zenoh::Session, within: std::time::Duration) {
    use zenoh::Wait;
    let (done, closed) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = session.close().wait();
        let _ = done.send(());
    });
    let _ = closed.recv_timeout(within);
}

/// The key expressions of one session: `teleop/<session>/...`.
#[derive(Debug, Clone)]
pub struct Keys {
    root: String,
}

impl Keys {
    /// Keys of session `session` (checked: one non-empty chunk without wildcards).
    pub fn new(session: &str) -> Result<Keys> {
        let valid = !session.is_empty()
            && session
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid {
            return Err(BadInput(format!(
                "--session {session:?}: use letters, digits, '-' and '_' only"
            ))
            .into());
        }
        Ok(Keys {
            root: format!("teleop/{session}"),
        })
    }
    /// Where `side` publishes its state.
    pub fn state(&self, side: common::Side) -> String {
        format!("{}/{}/state", self.root, side.name())
    }
    /// Where the emulator republishes `side`'s state after the delay.
    pub fn delayed(&self, side: common::Side) -> String {
        format!("{}/{}/state/delayed", self.root, side.name())
    }
    /// Where a person's inputs reach the master (`[operator] kind = "live"`).
    pub fn operator(&self) -> String {
        format!("{}/operator", self.root)
    }
    /// Where a live session's early end is announced (`q` at the keyboard).
    pub fn end(&self) -> String {
        format!("{}/end", self.root)
    }
    /// Where `side` publishes its telemetry (logged rows and log lines).
    pub fn telemetry(&self, side: common::Side) -> String {
        format!("{}/{}/telemetry", self.root, side.name())
    }
    /// Both arms' telemetry.
    pub fn all_telemetry(&self) -> String {
        format!("{}/*/telemetry", self.root)
    }
    /// Every stream's raw state (`teleop/<session>/*/state`).
    pub fn all_states(&self) -> String {
        format!("{}/*/state", self.root)
    }
    /// `teleop/<session>`.
    pub fn root(&self) -> &str {
        &self.root
    }
    /// Where the emulator announces t = 0.
    pub fn start(&self) -> String {
        format!("{}/start", self.root)
    }
    /// Liveliness token of a program (`master`, `slave`, `channel`).
    pub fn alive(&self, who: &str) -> String {
        format!("{}/alive/{who}", self.root)
    }
    /// All liveliness tokens of the session.
    pub fn alive_all(&self) -> String {
        format!("{}/alive/*", self.root)
    }
}
