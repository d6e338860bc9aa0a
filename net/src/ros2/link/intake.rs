//! The inbound thread of the link: it declares what the far side of a topic needs on first
//! sight, decides each message with its direction's channel model, and holds its copies (or
//! settles its row at once when nothing is held).

use super::held::HeldCopy;
use super::{keys, Direction, Far, FarPublisher, Inbound, RowSink};
use common::channel::Decision;
use hiroz::attachment::Attachment;
use hiroz::entity::{EndpointKind, NodeEntity};
use hiroz_protocol::qos::QosProfile;
use runfolder::link::{LinkDirection, LinkFate, LinkRecord};
use std::collections::HashMap;
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use zenoh::bytes::ZBytes;
use zenoh::liveliness::LivelinessToken;
use zenoh::Wait;
use zenoh_ext::AdvancedPublisherBuilderExt as _;

/// The inbound thread: declares what the far side needs, decides each message, holds it.
pub(super) struct Intake {
    pub(super) session: zenoh::Session,
    pub(super) nodes: [NodeEntity; 2],
    pub(super) next_entity: usize,
    /// Each direction's far sides, by the source's data key.
    pub(super) far: [HashMap<String, Arc<Far>>; 2],
    pub(super) dirs: [Arc<Direction>; 2],
    pub(super) rows: Arc<RowSink>,
    /// Where the history subscribers hand their samples.
    pub(super) tx: std::sync::mpsc::SyncSender<Inbound>,
    /// The source keys they serve.
    pub(super) durable: super::Durable,
    /// The history subscribers of the transient-local topics.
    pub(super) history: Vec<zenoh_ext::AdvancedSubscriber<()>>,
}

impl Intake {
    pub(super) fn run(&mut self, rx: Receiver<Inbound>) {
        for ev in rx {
            match ev {
                Inbound::Stop => break,
                Inbound::Publisher {
                    dir,
                    topic,
                    type_name,
                    hash,
                    qos,
                } => {
                    let _ = self.far(dir, &topic, &type_name, &hash, qos);
                }
                Inbound::Message {
                    dir,
                    topic,
                    key,
                    payload,
                    attachment,
                } => self.message(dir, &topic, &key, payload, attachment),
            }
        }
    }

    /// The far side of `topic` with one type, declared on first sight.
    fn far(
        &mut self,
        dir: usize,
        topic: &str,
        type_name: &str,
        hash: &str,
        qos: QosProfile,
    ) -> Option<Arc<Far>> {
        let d = &self.dirs[dir];
        let id = keys::data_key(d.near, topic, type_name, hash);
        if let Some(f) = self.far[dir].get(&id) {
            return Some(f.clone());
        }
        let (near_node, far_node) = match d.which {
            LinkDirection::Forward => (&self.nodes[0], &self.nodes[1]),
            LinkDirection::Reverse => (&self.nodes[1], &self.nodes[0]),
        };
        let ty = (type_name, hash);
        let publisher = keys::endpoint(
            far_node,
            self.next_entity,
            EndpointKind::Publisher,
            topic,
            ty,
            qos,
        );
        let subscription = keys::endpoint(
            near_node,
            self.next_entity + 1,
            EndpointKind::Subscription,
            topic,
            ty,
            qos,
        );
        self.next_entity += 2;
        let key = keys::data_key(d.far, topic, type_name, hash);
        let declared = (|| -> zenoh::Result<Far> {
            let token = |e: &hiroz::entity::EndpointEntity| -> zenoh::Result<LivelinessToken> {
                self.session
                    .liveliness()
                    .declare_token(keys::endpoint_token(e)?)
                    .wait()
            };
            let plain = self
                .session
                .declare_publisher(key.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block);
            let far_publisher = match keys::kept(&qos) {
                Some(depth) => FarPublisher::Cached(
                    plain
                        .advanced()
                        .cache(zenoh_ext::CacheConfig::default().max_samples(depth))
                        .publisher_detection()
                        .wait()?,
                ),
                None => FarPublisher::Plain(plain.wait()?),
            };
            Ok(Far {
                publisher: far_publisher,
                gid: hiroz::entity::endpoint_gid(&publisher).unwrap_or_default(),
                _tokens: [token(&publisher)?, token(&subscription)?],
                key: key.clone(),
            })
        })();
        match declared {
            Ok(f) => {
                let f = Arc::new(f);
                d.lock()
                    .topics
                    .entry(topic.to_string())
                    .or_default()
                    .types
                    .insert(format!("{type_name}@{hash}"));
                if let Some(depth) = keys::kept(&qos) {
                    self.take_history(dir, topic, &id, depth);
                }
                self.far[dir].insert(id, f.clone());
                Some(f)
            }
            Err(e) => {
                tracing::warn!("teleop link: declaring {key}: {e}");
                None
            }
        }
    }

    /// A transient-local topic's source key read through a history subscriber (its
    /// publishers' caches first, then what they publish), as a late ROS 2 subscriber reads it;
    /// the wildcard subscriber leaves the key alone from now on.
    fn take_history(&mut self, dir: usize, topic: &str, key: &str, depth: usize) {
        use zenoh_ext::AdvancedSubscriberBuilderExt as _;
        if let Ok(mut d) = self.durable.write() {
            d.insert(key.to_string());
        }
        let sub = self
            .session
            .declare_subscriber(key.to_string())
            .callback(super::forward(self.tx.clone(), dir, topic.into()))
            .advanced()
            .history(
                zenoh_ext::HistoryConfig::default()
                    .detect_late_publishers()
                    .max_samples(depth),
            )
            .subscriber_detection()
            .wait();
        match sub {
            Ok(s) => self.history.push(s),
            Err(e) => tracing::warn!("teleop link: the history of {key}: {e}"),
        }
    }

    /// Decide one message and hold its copies.
    fn message(
        &mut self,
        dir: usize,
        topic: &str,
        key: &str,
        payload: ZBytes,
        attachment: Option<ZBytes>,
    ) {
        let Some((type_name, hash)) = keys::type_of_key(key) else {
            return;
        };
        let far = match self.far[dir].get(key) {
            Some(f) => f.clone(),
            None => match self.far(dir, topic, type_name, hash, QosProfile::default()) {
                Some(f) => f,
                None => {
                    // Its far side could not be declared (logged): counted, not decided.
                    let mut st = self.dirs[dir].lock();
                    st.received += 1;
                    st.unroutable += 1;
                    return;
                }
            },
        };
        let d = self.dirs[dir].clone();
        let source = attachment.and_then(|a| Attachment::try_from(&a).ok());
        let now = crate::clock::unix_now_ns();
        let t_send_s = now.saturating_sub(d.epoch_unix_ns) as f64 * 1e-9;
        let mut st = d.lock();
        let seq = st.next_seq;
        st.next_seq += 1;
        st.received += 1;
        let bytes = payload.len() as u64;
        if let Some(t) = st.topics.get_mut(topic) {
            t.received += 1;
            t.bytes += bytes;
        }
        let decision = st.model.decide(seq, t_send_s);
        let mut row = LinkRecord {
            direction: d.which,
            seq,
            topic: topic.to_string(),
            type_name: type_name.to_string(),
            source_seq: source.as_ref().map(|a| a.sequence_number),
            bytes,
            t_send_s,
            nominal_delay_s: decision.nominal_delay_s,
            jitter_s: decision.jitter_s,
            due_s: decision.due_s,
            duplicate_due_s: decision.duplicate_due_s,
            corrupted: decision.corrupted as u8,
            fate: LinkFate::Delivered,
            published_s: None,
            error_us: None,
        };
        let dues = intact_dues(&decision);
        let copies = dues.len() as u64;
        let settled = match decision.lost {
            Some(f) => Some(LinkFate::from(f)),
            None if dues.is_empty() => Some(LinkFate::Corrupted),
            None if st.held_bytes + copies * bytes > d.max_held_bytes => Some(LinkFate::OverBudget),
            None => None,
        };
        if let Some(f) = settled {
            row.fate = f;
            st.settle(&row);
            drop(st);
            self.rows.write(&row);
            return;
        }
        let attachment = Attachment {
            sequence_number: source.as_ref().map_or(seq as i64, |a| a.sequence_number),
            source_timestamp: source.as_ref().map_or(now as i64, |a| a.source_timestamp),
            source_gid: far.gid,
        };
        let mut row = Some(Box::new(row));
        let head = st.heap.peek().map(|c| c.due_unix_ns);
        for due_s in dues {
            let due_unix_ns = d.epoch_unix_ns + (due_s * 1e9).round() as u64;
            let order = st.next_order;
            st.next_order += 1;
            st.heap.push(HeldCopy {
                due_unix_ns,
                order,
                far: far.clone(),
                payload: payload.clone(),
                attachment: attachment.clone(),
                row: row.take(),
            });
        }
        st.held_bytes += copies * bytes;
        st.held_copies += copies;
        st.peak_bytes = st.peak_bytes.max(st.held_bytes);
        st.peak_copies = st.peak_copies.max(st.held_copies);
        let new_head = st.heap.peek().map(|c| c.due_unix_ns);
        drop(st);
        if new_head != head {
            d.wake.notify_one();
        }
    }
}

/// The intact copies' due times, earliest first (the row goes with the first: its publication
/// settles the message).
fn intact_dues(d: &Decision) -> Vec<f64> {
    let mut v: Vec<f64> = d.intact_dues().collect();
    v.sort_by(f64::total_cmp);
    v
}
