//! The one entry point: a run's messages to its MCAP log and, when there is one, to the live
//! view. Called by the offline simulator's sink and by the channel emulator's recording thread.

use crate::live::Live;
use crate::mcap_log::{McapError, McapLog, SchemaDef};
use crate::messages::{json_schema, ArmState, ChannelSample, RobotDescription, Tracking};
use crate::scene;
use crate::sim_ns;
use common::scenario::Scenario;
use common::sim::TrajectoryRow;
use common::tick::SideRow;
use common::Side;
use foxglove::schemas::{log::Level, FrameTransforms, Log, SceneUpdate, Timestamp};
use foxglove::{Encode, RawChannel};
use runfolder::channel::ChannelRecord;
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::Arc;

/// The scene's period, ns of simulation time (25 Hz: a 3D view needs no more; it was every
/// row, 100 Hz, and 58 % of `run.mcap`'s bytes).
pub const SCENE_PERIOD_NS: u64 = 40_000_000;

/// Rows of one arm waiting for the other arm's row of the same step, at most (beyond this
/// the oldest is dropped: the arms are never that far apart, lockstep's lookahead included).
const PENDING_ROWS: usize = 4096;

/// The topics, in the order their channels are declared.
pub const TOPICS: [&str; 11] = [
    "/master/state",
    "/slave/state",
    "/tracking",
    "/scene",
    "/tf",
    "/master/robot_description",
    "/slave/robot_description",
    "/channel/master_to_slave",
    "/channel/slave_to_master",
    "/log",
    "/link",
];

/// How our own messages are encoded (`runfolder::McapEncoding`).
pub use runfolder::McapEncoding as MessageEncoding;

/// What the run is, for the log's metadata.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// `sim` or `run`.
    pub kind: String,
    /// The clock (`offline`, `real`, `lockstep`).
    pub clock: String,
    /// The resolved scenario, TOML.
    pub scenario_toml: String,
    /// Its SHA-256, hex.
    pub scenario_sha256: String,
    /// More metadata entries (delay model, session).
    pub extra: BTreeMap<String, String>,
    /// How our messages are encoded.
    pub encoding: MessageEncoding,
}

/// Messages written, per topic.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RecordStats {
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Bytes of message data written.
    pub bytes: u64,
}

struct Topic {
    mcap: Option<u16>,
    live: Option<Arc<RawChannel>>,
}

/// A link change of one arm, on `/link`.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema, foxglove::Encode)]
pub struct LinkEvent {
    /// Simulation time, s.
    pub t_s: f64,
    /// `master` or `slave`: whose input.
    pub side: &'static str,
    /// `waiting`, `up` or `lost`.
    pub link: &'static str,
}

/// A person's hand target from a tick on, on `/operator` (`[operator] kind = "live"` or
/// `"recorded"`).
#[derive(Debug, Clone, Serialize, schemars::JsonSchema, foxglove::Encode)]
pub struct OperatorTarget {
    /// Simulation time of the tick it took effect, s.
    pub t_s: f64,
    /// That tick.
    pub tick: u64,
    /// The target, m.
    pub target_m: [f64; 2],
}

/// The topic of a person's hand, present when the run has one.
pub const OPERATOR_TOPIC: &str = "/operator";

/// Writes a run's messages.
pub struct Recorder {
    /// Each arm's chain from the URDF its `robot_description` publishes (`/tf`'s frames).
    chains: [common::chain::Chain; 2],
    mcap: Option<McapLog>,
    live: Option<Live>,
    topics: BTreeMap<&'static str, Topic>,
    scenario: Scenario,
    /// Each arm's rows (with their states) waiting for the other arm's row of the same step.
    pending: [VecDeque<(SideRow, ArmState)>; 2],
    last_link: [Option<&'static str>; 2],
    stats: RecordStats,
    buf: Vec<u8>,
    encoding: MessageEncoding,
    last_scene_ns: Option<u64>,
}

/// The schema and message encoding of one of our messages, `T`, named `name`.
fn ours<T: Encode + schemars::JsonSchema>(
    name: &str,
    encoding: MessageEncoding,
) -> (SchemaDef, String) {
    match encoding {
        MessageEncoding::Json => (
            SchemaDef {
                name: name.into(),
                encoding: "jsonschema".into(),
                data: json_schema::<T>(),
            },
            "json".to_string(),
        ),
        MessageEncoding::Protobuf => {
            let s = T::get_schema().expect("a derived message has a schema");
            (
                SchemaDef {
                    name: s.name,
                    encoding: s.encoding,
                    data: s.data.into_owned(),
                },
                T::get_message_encoding(),
            )
        }
    }
}

fn schemas(encoding: MessageEncoding) -> BTreeMap<&'static str, (SchemaDef, String)> {
    let proto = |s: Option<foxglove::Schema>, enc: String| {
        let s = s.expect("foxglove's schemas carry their descriptor");
        (
            SchemaDef {
                name: s.name,
                encoding: s.encoding,
                data: s.data.into_owned(),
            },
            enc,
        )
    };
    let arm = ours::<ArmState>("teleop.ArmState", encoding);
    let description = ours::<RobotDescription>("teleop.RobotDescription", encoding);
    let sample = ours::<ChannelSample>("teleop.ChannelSample", encoding);
    BTreeMap::from([
        ("/master/state", arm.clone()),
        ("/slave/state", arm),
        ("/tracking", ours::<Tracking>("teleop.Tracking", encoding)),
        (
            "/scene",
            proto(
                SceneUpdate::get_schema(),
                SceneUpdate::get_message_encoding(),
            ),
        ),
        (
            "/tf",
            proto(
                FrameTransforms::get_schema(),
                FrameTransforms::get_message_encoding(),
            ),
        ),
        ("/master/robot_description", description.clone()),
        ("/slave/robot_description", description),
        ("/channel/master_to_slave", sample.clone()),
        ("/channel/slave_to_master", sample),
        (
            "/log",
            proto(Log::get_schema(), Log::get_message_encoding()),
        ),
        ("/link", ours::<LinkEvent>("teleop.LinkEvent", encoding)),
        (
            OPERATOR_TOPIC,
            ours::<OperatorTarget>("teleop.OperatorTarget", encoding),
        ),
    ])
}

impl Recorder {
    /// A recorder writing `mcap_path` (if any) and serving `live` (if any).
    pub fn new(
        sc: &Scenario,
        info: &RunInfo,
        mcap_path: Option<&Path>,
        live: Option<Live>,
    ) -> Result<Recorder, McapError> {
        let mut mcap = match mcap_path {
            Some(p) => Some(McapLog::create(p)?),
            None => None,
        };
        let mut topics = BTreeMap::new();
        let defs = schemas(info.encoding);
        let hand: &[&'static str] = if sc.hand == common::hand::Hand::Model {
            &[]
        } else {
            &[OPERATOR_TOPIC]
        };
        for &name in TOPICS.iter().chain(hand) {
            let (schema, encoding) = &defs[name];
            let mcap_id = match &mut mcap {
                Some(m) => Some(m.channel(name, schema, encoding)?),
                None => None,
            };
            let live_ch = live
                .as_ref()
                .and_then(|l| l.channel(name, schema, encoding));
            topics.insert(
                name,
                Topic {
                    mcap: mcap_id,
                    live: live_ch,
                },
            );
        }
        if let Some(m) = &mut mcap {
            let mut meta = BTreeMap::from([
                ("scenario".to_string(), sc.name.clone()),
                ("scenario_sha256".to_string(), info.scenario_sha256.clone()),
                ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                ("clock".to_string(), info.clock.clone()),
                ("kind".to_string(), info.kind.clone()),
                ("dt_s".to_string(), format!("{}", sc.dt_s)),
                ("duration_s".to_string(), format!("{}", sc.duration_s)),
                ("encoding".to_string(), info.encoding.name().to_string()),
            ]);
            meta.extend(info.extra.clone());
            m.metadata("run", meta)?;
            m.attach(
                "scenario.toml",
                "application/toml",
                info.scenario_toml.as_bytes(),
            )?;
        }
        let robot = common::chain::planar::side_robot;
        let (master, slave) = (
            robot(Side::Master, &sc.master.arm),
            robot(Side::Slave, &sc.slave.arm),
        );
        let descriptions = [master.0, slave.0];
        let chains = [master.1, slave.1];
        let mut recorder = Recorder {
            chains,
            mcap,
            live,
            topics,
            scenario: sc.clone(),
            pending: [VecDeque::new(), VecDeque::new()],
            last_link: [None, None],
            stats: RecordStats::default(),
            buf: Vec::with_capacity(4096),
            encoding: info.encoding,
            last_scene_ns: None,
        };
        // Each arm's URDF, once at the start: the frames of `/tf` are its links. Published
        // now in real time (wall time, like every message of such a run), at 0 otherwise.
        let publish_ns = (info.clock == "real").then(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64)
        });
        for (topic, data) in ["/master/robot_description", "/slave/robot_description"]
            .into_iter()
            .zip(descriptions)
        {
            recorder.message(topic, &RobotDescription { data }, 0, publish_ns)?;
        }
        // A recorded session's targets are known from the start (a live one's come as the
        // master applies them).
        if let common::hand::Hand::Recorded(events) = &sc.hand {
            for &(tick, p) in events.iter() {
                recorder.operator_target(sc.t_s(tick), tick, [p[0], p[1]], None)?;
            }
        }
        Ok(recorder)
    }

    /// The live view's address, if there is one.
    pub fn live_addr(&self) -> Option<std::net::SocketAddr> {
        self.live.as_ref().map(|l| l.addr())
    }

    fn emit(&mut self, topic: &'static str, log_ns: u64, publish_ns: u64) -> Result<(), McapError> {
        let Some(t) = self.topics.get(topic) else {
            return Ok(());
        };
        if let Some(id) = t.mcap {
            if let Some(m) = &mut self.mcap {
                m.write(id, log_ns, publish_ns, &self.buf)?;
            }
        }
        if let Some(ch) = &t.live {
            Live::log(ch, log_ns, &self.buf);
        }
        // Looked up by `&str` first: `entry` would allocate the key's `String` per message.
        match self.stats.messages.get_mut(topic) {
            Some(n) => *n += 1,
            None => {
                self.stats.messages.insert(topic.to_string(), 1);
            }
        }
        self.stats.bytes += self.buf.len() as u64;
        Ok(())
    }

    fn message<T: Serialize + Encode>(
        &mut self,
        topic: &'static str,
        msg: &T,
        log_ns: u64,
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        self.buf.clear();
        match self.encoding {
            MessageEncoding::Json => {
                serde_json::to_writer(&mut self.buf, msg).expect("our messages serialize")
            }
            MessageEncoding::Protobuf => msg.encode(&mut self.buf).expect("our messages encode"),
        }
        self.emit(topic, log_ns, publish_ns.unwrap_or(log_ns))
    }

    /// One arm's logged row (offline sampled model, distributed runs). When the other arm's
    /// row of the same step is in too, the pair's tracking and scene follow.
    pub fn side_row(
        &mut self,
        side: Side,
        row: &SideRow,
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        let log_ns = sim_ns(row.t_s);
        let state = ArmState::of_side_row(row);
        let topic = match side {
            Side::Master => "/master/state",
            Side::Slave => "/slave/state",
        };
        self.message(topic, &state, log_ns, publish_ns)?;
        let k = side as usize;
        if self.last_link[k] != Some(state.link) {
            self.last_link[k] = Some(state.link);
            let ev = LinkEvent {
                t_s: row.t_s,
                side: side.name(),
                link: state.link,
            };
            self.message("/link", &ev, log_ns, publish_ns)?;
        }
        // Pair it with the other arm's row of the same step.
        let other = 1 - k;
        while self.pending[other]
            .front()
            .is_some_and(|(r, _)| r.step < row.step)
        {
            self.pending[other].pop_front();
        }
        match self.pending[other].front() {
            Some((r, _)) if r.step == row.step => {
                let (o, o_state) = self.pending[other].pop_front().expect("front exists");
                let ((m, ms), (s, ss)) = match side {
                    Side::Master => ((*row, state), (o, o_state)),
                    Side::Slave => ((o, o_state), (*row, state)),
                };
                let tr = TrajectoryRow::from_sides(&self.scenario, &m, &s);
                self.pair(&tr, &ms, &ss, publish_ns)?;
            }
            _ => {
                if self.pending[k].len() >= PENDING_ROWS {
                    self.pending[k].pop_front();
                }
                self.pending[k].push_back((*row, state));
            }
        }
        Ok(())
    }

    /// A trajectory row with no side rows behind it (the continuous-delay model).
    pub fn trajectory_row(&mut self, row: &TrajectoryRow) -> Result<(), McapError> {
        let log_ns = sim_ns(row.t_s);
        let (m, s) = (
            ArmState::of_trajectory(row, Side::Master),
            ArmState::of_trajectory(row, Side::Slave),
        );
        self.message("/master/state", &m, log_ns, None)?;
        self.message("/slave/state", &s, log_ns, None)?;
        self.pair(row, &m, &s, None)
    }

    fn pair(
        &mut self,
        row: &TrajectoryRow,
        m: &ArmState,
        s: &ArmState,
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        let log_ns = sim_ns(row.t_s);
        self.message("/tracking", &Tracking::of(row), log_ns, publish_ns)?;
        // The 3D scene at [`SCENE_PERIOD_NS`]: a view of the arms, not a record (the states
        // are on their topics at every row).
        if self
            .last_scene_ns
            .is_some_and(|last| log_ns < last + SCENE_PERIOD_NS)
        {
            return Ok(());
        }
        self.last_scene_ns = Some(log_ns);
        let sc = &self.scenario;
        let update = scene::scene(
            log_ns,
            (
                &sc.master.controller.kinematics,
                &sc.slave.controller.kinematics,
            ),
            m,
            s,
            sc.environment.walls(),
        );
        self.buf.clear();
        update.encode(&mut self.buf).expect("a scene encodes");
        self.emit("/scene", log_ns, publish_ns.unwrap_or(log_ns))?;
        let sc = &self.scenario;
        let tf = scene::transforms(
            log_ns,
            [
                (&self.chains[0], &sc.master.controller.kinematics, m.x_m),
                (&self.chains[1], &sc.slave.controller.kinematics, s.x_m),
            ],
        );
        self.buf.clear();
        tf.encode(&mut self.buf).expect("the frames encode");
        self.emit("/tf", log_ns, publish_ns.unwrap_or(log_ns))
    }

    /// One sample's fate.
    pub fn channel(
        &mut self,
        record: &ChannelRecord,
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        let topic = if record.direction == "master_to_slave" {
            "/channel/master_to_slave"
        } else {
            "/channel/slave_to_master"
        };
        self.message(
            topic,
            &ChannelSample::of(record),
            sim_ns(record.t_send_s),
            publish_ns,
        )
    }

    /// The hand's target from tick `tick` (at `t_s`) on.
    pub fn operator_target(
        &mut self,
        t_s: f64,
        tick: u64,
        target_m: [f64; 2],
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        let msg = OperatorTarget {
            t_s,
            tick,
            target_m,
        };
        self.message(OPERATOR_TOPIC, &msg, sim_ns(t_s), publish_ns)
    }

    /// A log line of program `name` at simulation time `t_s`.
    pub fn log(
        &mut self,
        t_s: f64,
        level: Level,
        name: &str,
        text: &str,
        publish_ns: Option<u64>,
    ) -> Result<(), McapError> {
        let log_ns = sim_ns(t_s);
        let msg = Log {
            timestamp: Some(Timestamp::new(
                (log_ns / 1_000_000_000) as u32,
                (log_ns % 1_000_000_000) as u32,
            )),
            level: level as i32,
            message: text.to_string(),
            name: name.to_string(),
            file: String::new(),
            line: 0,
        };
        self.buf.clear();
        msg.encode(&mut self.buf).expect("a log line encodes");
        self.emit("/log", log_ns, publish_ns.unwrap_or(log_ns))
    }

    /// Messages written so far.
    pub fn stats(&self) -> &RecordStats {
        &self.stats
    }

    /// Close the log (summary and footer) and stop the live view.
    pub fn finish(mut self) -> Result<RecordStats, McapError> {
        if let Some(m) = self.mcap.take() {
            m.finish()?;
        }
        drop(self.live.take());
        Ok(self.stats)
    }
}
