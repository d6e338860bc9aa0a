//! The space link for any ROS 2 system (`teleop link`): messages of chosen topics, taken on one
//! ROS 2 domain and republished on another at the due time the channel model gives them.
//!
//! - Each `--topic` is subscribed on the source domain whatever its type (rmw_zenoh's key
//!   `<domain>/<topic>/<type>/<hash>` with the last two chunks wild); a message's payload (its
//!   CDR bytes) is never decoded and is republished unchanged on the far domain's key of the
//!   same type and hash, with an rmw_zenoh attachment that keeps the source's sequence number
//!   and timestamp and names the link's publisher (its gid), so a far subscriber sees gaps
//!   where the link lost messages.
//! - The graph: the link is the node `/teleop_link` in both domains; for each topic and type it
//!   carries, it declares a publisher on the far side and a subscription on the near side
//!   (liveliness tokens), as soon as a source publisher's token or its first message names the
//!   type, so `ros2 topic list -t` on the far side shows the topic with its type.
//! - The fate and due time of every message are `common::channel::ChannelModel`'s, the one
//!   model of the runs: the forward direction (`--topic`) on the scenario's master-to-slave
//!   delay and impairments, the reverse (`--reverse-topic`) on the slave-to-master ones; each
//!   direction numbers its messages in arrival order and the model decides them in that order
//!   at their arrival instants.
//! - Memory: each direction holds at most `max_held_bytes` of payload; a message that would
//!   exceed it is not held (fate `over-budget`, counted), so the link never grows beyond what
//!   its bound says, whatever the far side or the rate.
//!
//! Threads: Zenoh's callbacks only hand samples to the inbound thread (a bounded queue: a slow
//! link pushes back on Zenoh, it never drops silently); the inbound thread decides each
//! message and holds its copies; one scheduler per direction republishes them ([`held`]).

mod held;
mod intake;
pub mod keys;

use crate::stats::TimingSeries;
use anyhow::{anyhow, Result};
use common::channel::ChannelModel;
use common::scenario::Scenario;
use held::HeldCopy;
/// rmw_zenoh's attachment of a message (sequence number, source timestamp, publisher gid).
pub use hiroz::attachment::Attachment;
use hiroz::attachment::GidArray;
use hiroz_protocol::qos::QosProfile;
use runfolder::files::CsvWriter;
use runfolder::link::{LinkDirection, LinkDirectionReport, LinkFate, LinkRecord, LinkTopic};
use std::collections::{BTreeMap, BTreeSet, BinaryHeap, HashMap};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use zenoh::bytes::ZBytes;
use zenoh::liveliness::LivelinessToken;
use zenoh::Wait;

/// Samples the callbacks may queue for the inbound thread before Zenoh waits.
const INBOUND_QUEUE: usize = 4096;

/// What the link carries.
#[derive(Debug, Clone)]
pub struct LinkSettings {
    /// The domain `forward`'s publishers are on.
    pub from_domain: u32,
    /// The domain they are republished on (and `reverse`'s publishers are on).
    pub to_domain: u32,
    /// Topics carried from `from_domain` to `to_domain`, fully qualified.
    pub forward: Vec<String>,
    /// Topics carried back.
    pub reverse: Vec<String>,
    /// Payload bytes a direction may hold at once.
    pub max_held_bytes: u64,
}

/// A topic of one type on the far side: its publisher and the graph tokens of both sides.
pub(crate) struct Far {
    key: String,
    publisher: FarPublisher,
    gid: GidArray,
    _tokens: [LivelinessToken; 2],
}

/// A far publisher: plain for a volatile topic, with a cache of the topic's depth for a
/// transient-local one (what a late ROS 2 subscriber's history query reads), as rmw_zenoh's
/// publishers are. (An advanced publisher for every topic cost the link about a tenth more
/// CPU at 20 kHz, `teleop bench link`.)
pub(crate) enum FarPublisher {
    Plain(zenoh::pubsub::Publisher<'static>),
    Cached(zenoh_ext::AdvancedPublisher<'static>),
}

impl FarPublisher {
    fn put(&self, payload: ZBytes, attachment: ZBytes) -> zenoh::Result<()> {
        match self {
            FarPublisher::Plain(p) => p.put(payload).attachment(attachment).wait(),
            FarPublisher::Cached(p) => p.put(payload).attachment(attachment).wait(),
        }
    }
}

/// Source keys whose messages come through a history subscriber (transient-local topics), so
/// the wildcard subscriber leaves them alone.
pub(crate) type Durable = Arc<std::sync::RwLock<BTreeSet<String>>>;

/// The callback that hands a sample of direction `dir`'s `topic` to the inbound thread.
pub(crate) fn forward(
    tx: SyncSender<Inbound>,
    dir: usize,
    topic: Arc<str>,
) -> impl Fn(zenoh::sample::Sample) + Send + Sync + 'static {
    move |s| {
        let _ = tx.send(Inbound::Message {
            dir,
            topic: topic.clone(),
            key: s.key_expr().as_str().to_string(),
            // A copy of its own: a received payload is a slice of Zenoh's receive batch, which
            // it would keep alive for the whole delay (250 MB held for 3 MB of messages at
            // 20 kHz).
            payload: ZBytes::from(s.payload().to_bytes().into_owned()),
            attachment: s.attachment().cloned(),
        });
    }
}

/// Figures of one topic of a direction.
#[derive(Default)]
struct TopicStats {
    types: BTreeSet<String>,
    received: u64,
    delivered: u64,
    bytes: u64,
}

/// What a direction's threads share, under its lock.
pub(crate) struct State {
    model: ChannelModel,
    next_seq: u64,
    heap: BinaryHeap<HeldCopy>,
    next_order: u64,
    held_bytes: u64,
    held_copies: u64,
    peak_bytes: u64,
    peak_copies: u64,
    stopping: bool,
    received: u64,
    fates: BTreeMap<&'static str, u64>,
    copies_published: u64,
    publish_errors: u64,
    unroutable: u64,
    errors_us: TimingSeries,
    topics: BTreeMap<String, TopicStats>,
}

impl State {
    /// Count a message's settled fate.
    fn settle(&mut self, row: &LinkRecord) {
        *self.fates.entry(row.fate.name()).or_default() += 1;
        if row.fate == LinkFate::Delivered {
            if let Some(t) = self.topics.get_mut(&row.topic) {
                t.delivered += 1;
            }
        }
    }
}

/// One direction of the link.
pub(crate) struct Direction {
    which: LinkDirection,
    near: u32,
    far: u32,
    epoch_unix_ns: u64,
    max_held_bytes: u64,
    state: Mutex<State>,
    wake: Condvar,
}

impl Direction {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// `channel.csv`, written by whichever thread settles a message; the first write error is
/// kept and reported at the end (a full disk is named, the link carries on).
pub(crate) struct RowSink {
    csv: Mutex<(CsvWriter<LinkRecord>, Option<String>)>,
}

impl RowSink {
    fn write(&self, row: &LinkRecord) {
        self.write_rows(std::iter::once(row));
    }

    /// Write (and empty) `rows`.
    fn write_all(&self, rows: &mut Vec<LinkRecord>) {
        self.write_rows(rows.iter());
        rows.clear();
    }

    fn write_rows<'a>(&self, rows: impl Iterator<Item = &'a LinkRecord>) {
        let mut g = self.csv.lock().unwrap_or_else(|e| e.into_inner());
        for row in rows {
            if g.1.is_none() {
                if let Err(e) = g.0.write(row) {
                    g.1 = Some(format!("{e:#}"));
                }
            }
        }
    }
}

/// What Zenoh's callbacks hand to the inbound thread.
pub(crate) enum Inbound {
    Message {
        dir: usize,
        topic: Arc<str>,
        key: String,
        payload: ZBytes,
        attachment: Option<ZBytes>,
    },
    Publisher {
        dir: usize,
        topic: String,
        type_name: String,
        hash: String,
        qos: QosProfile,
    },
    Stop,
}

/// A running link.
pub struct Link {
    dirs: [Arc<Direction>; 2],
    rows: Arc<RowSink>,
    tx: SyncSender<Inbound>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    graph: Vec<zenoh::pubsub::Subscriber<()>>,
    inbound: Option<JoinHandle<()>>,
    schedulers: Vec<JoinHandle<()>>,
    _nodes: Vec<LivelinessToken>,
}

impl Link {
    /// Start carrying `settings`' topics through `sc`'s channel on `session`, from
    /// `epoch_unix_ns` (t = 0), recording into `csv`.
    pub fn start(
        session: &zenoh::Session,
        settings: &LinkSettings,
        sc: &Scenario,
        epoch_unix_ns: u64,
        csv: CsvWriter<LinkRecord>,
    ) -> Result<Link> {
        let zid = session.zid();
        let nodes = [
            keys::node(settings.from_domain, zid, 0),
            keys::node(settings.to_domain, zid, 1),
        ];
        let dirs = LinkDirection::ALL.map(|which| direction(which, settings, sc, epoch_unix_ns));
        let rows = Arc::new(RowSink {
            csv: Mutex::new((csv, None)),
        });
        let (tx, rx) = sync_channel::<Inbound>(INBOUND_QUEUE);
        let durable: Durable = Default::default();
        let mut subscribers = Vec::new();
        let mut graph = Vec::new();
        for (i, topics) in [&settings.forward, &settings.reverse]
            .into_iter()
            .enumerate()
        {
            let near = dirs[i].near;
            for topic in topics {
                let hand = forward(tx.clone(), i, topic.as_str().into());
                let durable = durable.clone();
                let ke = keys::data_subscription(near, topic);
                let sub = session
                    .declare_subscriber(&ke)
                    .callback(move |s| {
                        let through_history = durable
                            .read()
                            .is_ok_and(|d| d.contains(s.key_expr().as_str()));
                        if !through_history {
                            hand(s)
                        }
                    })
                    .wait()
                    .map_err(|e| anyhow!("subscribing to {ke}: {e}"))?;
                subscribers.push(sub);
            }
            if topics.is_empty() {
                continue;
            }
            graph.push(watch_graph(session, i, near, topics, tx.clone())?);
        }
        // The node last: once the graph shows it, its subscriptions are in place.
        let node_tokens = nodes
            .iter()
            .map(|n| {
                let ke = keys::node_token(n).map_err(|e| anyhow!("{e}"))?;
                session
                    .liveliness()
                    .declare_token(ke)
                    .wait()
                    .map_err(|e| anyhow!("declaring the link's node: {e}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let schedulers = dirs
            .iter()
            .map(|d| {
                let (d, rows) = (d.clone(), rows.clone());
                std::thread::Builder::new()
                    .name(format!("link-{}", d.which.name()))
                    .spawn(move || held::schedule(d, rows))
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        let inbound = {
            let mut inbound = intake::Intake {
                session: session.clone(),
                nodes,
                next_entity: 2,
                far: [HashMap::new(), HashMap::new()],
                dirs: dirs.clone(),
                rows: rows.clone(),
                tx: tx.clone(),
                durable,
                history: Vec::new(),
            };
            std::thread::Builder::new()
                .name("link-inbound".into())
                .spawn(move || inbound.run(rx))?
        };
        Ok(Link {
            dirs,
            rows,
            tx,
            subscribers,
            graph,
            inbound: Some(inbound),
            schedulers,
            _nodes: node_tokens,
        })
    }

    /// Stop: nothing more is taken, what was taken is decided, what is still held is
    /// recorded `in-flight`; each direction's figures, and the first error writing
    /// `channel.csv`, if any.
    pub fn finish(mut self) -> ([LinkDirectionReport; 2], Option<String>) {
        for s in self.subscribers.drain(..) {
            let _ = s.undeclare().wait();
        }
        for g in self.graph.drain(..) {
            let _ = g.undeclare().wait();
        }
        let _ = self.tx.send(Inbound::Stop);
        if let Some(t) = self.inbound.take() {
            let _ = t.join();
        }
        for d in &self.dirs {
            d.lock().stopping = true;
            d.wake.notify_all();
        }
        for t in self.schedulers.drain(..) {
            let _ = t.join();
        }
        let reports = [0, 1].map(|i| {
            let d = &self.dirs[i];
            let mut st = d.lock();
            let held: Vec<HeldCopy> = std::mem::take(&mut st.heap).into_vec();
            for copy in held {
                if let Some(mut row) = copy.row {
                    row.fate = LinkFate::InFlight;
                    st.settle(&row);
                    self.rows.write(&row);
                }
            }
            report(&st)
        });
        let mut g = self.rows.csv.lock().unwrap_or_else(|e| e.into_inner());
        if g.1.is_none() {
            if let Err(e) = g.0.flush() {
                g.1 = Some(format!("{e:#}"));
            }
        }
        (reports, g.1.clone())
    }
}

/// Watch `near`'s graph for publishers of `topics` (those already there too), each handed to
/// the inbound thread as direction `dir`'s.
fn watch_graph(
    session: &zenoh::Session,
    dir: usize,
    near: u32,
    topics: &[String],
    tx: SyncSender<Inbound>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let zid = session.zid();
    let wanted: BTreeSet<String> = topics.iter().cloned().collect();
    let pattern = keys::graph_of(near);
    session
        .liveliness()
        .declare_subscriber(&pattern)
        .history(true)
        .callback(move |s| {
            if s.kind() != zenoh::sample::SampleKind::Put {
                return;
            }
            if let Some((topic, type_name, hash, qos)) =
                keys::publisher_in(s.key_expr(), |t| wanted.contains(t), zid)
            {
                let _ = tx.send(Inbound::Publisher {
                    dir,
                    topic,
                    type_name,
                    hash,
                    qos,
                });
            }
        })
        .wait()
        .map_err(|e| anyhow!("watching the graph {pattern}: {e}"))
}

/// One direction of `settings` on `sc`'s channel, nothing held yet.
fn direction(
    which: LinkDirection,
    settings: &LinkSettings,
    sc: &Scenario,
    epoch_unix_ns: u64,
) -> Arc<Direction> {
    let (near, far) = match which {
        LinkDirection::Forward => (settings.from_domain, settings.to_domain),
        LinkDirection::Reverse => (settings.to_domain, settings.from_domain),
    };
    let topics = match which {
        LinkDirection::Forward => &settings.forward,
        LinkDirection::Reverse => &settings.reverse,
    };
    Arc::new(Direction {
        which,
        near,
        far,
        epoch_unix_ns,
        max_held_bytes: settings.max_held_bytes,
        state: Mutex::new(State {
            model: ChannelModel::new(sc, which.sender()),
            next_seq: 0,
            heap: BinaryHeap::new(),
            next_order: 0,
            held_bytes: 0,
            held_copies: 0,
            peak_bytes: 0,
            peak_copies: 0,
            stopping: false,
            received: 0,
            fates: LinkFate::ALL.iter().map(|f| (f.name(), 0)).collect(),
            copies_published: 0,
            publish_errors: 0,
            unroutable: 0,
            errors_us: TimingSeries::new(),
            topics: topics
                .iter()
                .map(|t| (t.clone(), TopicStats::default()))
                .collect(),
        }),
        wake: Condvar::new(),
    })
}

fn report(st: &State) -> LinkDirectionReport {
    LinkDirectionReport {
        topics: st
            .topics
            .iter()
            .map(|(topic, t)| LinkTopic {
                topic: topic.clone(),
                types: t.types.iter().cloned().collect(),
                received: t.received,
                delivered: t.delivered,
                bytes: t.bytes,
            })
            .collect(),
        received: st.received,
        fates: st.fates.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        copies_published: st.copies_published,
        publish_errors: st.publish_errors,
        unroutable: st.unroutable,
        held_peak_bytes: st.peak_bytes,
        held_peak_messages: st.peak_copies,
        error_us: st.errors_us.spread(),
    }
}
