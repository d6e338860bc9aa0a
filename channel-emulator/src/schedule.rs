//! The scheduler: one thread that publishes each queued sample when it is due.
//!
//! Real time: it waits on the condition variable until shortly before the earliest
//! publication instant (`due - lead`; woken early when a sample arrives), then sleeps the rest
//! through the clock seam with 1 us timer slack and a short spin, and publishes express
//! (unbatched). No busy loop: the arms need the other core.
//!
//! Lockstep: it publishes every queued sample at once, then each arm's new grant on the same
//! topic (one publisher per topic, so a grant never overtakes the samples it covers).

use crate::relay::Shared;
use common::Side;
use net::clock::Clock;
use net::node::StopFlag;
use net::wire::{encode, GrantMsg};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// How long before a publication instant the scheduler stops waiting on the condition
/// variable and hands over to the clock's precise sleep, ns.
const HANDOVER_NS: u64 = 300_000;

/// Idle wait of the scheduler, so the end of the run is noticed with a far item queued.
const IDLE: Duration = Duration::from_millis(20);

/// One express publisher per output topic, declared on first use.
struct Publishers<'a> {
    session: &'a zenoh::Session,
    express: bool,
    map: HashMap<Arc<str>, zenoh::pubsub::Publisher<'static>>,
}

impl Publishers<'_> {
    fn put(&mut self, key: &Arc<str>, payload: Vec<u8>) {
        let publisher = match self.map.entry(key.clone()) {
            std::collections::hash_map::Entry::Occupied(e) => Some(e.into_mut()),
            std::collections::hash_map::Entry::Vacant(v) => self
                .session
                .declare_publisher(key.to_string())
                .express(self.express)
                // Block: a cut link delays what was due for it (and the samples behind it,
                // which come from the same cut-off arm); nothing is lost to a VM stall.
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .wait()
                .map_err(|e| tracing::warn!("channel-emulator: declaring {key}: {e}"))
                .ok()
                .map(|p| v.insert(p)),
        };
        if let Some(p) = publisher {
            if let Err(e) = p.put(payload).wait() {
                tracing::warn!("channel-emulator: publishing on {key}: {e}");
            }
        }
    }
}

/// Publish each queued sample at its time until `finished` is raised.
pub fn real_time(
    shared: &Shared,
    session: &zenoh::Session,
    clock: &dyn Clock,
    finished: &StopFlag,
) {
    clock.prepare_thread();
    let mut publishers = Publishers {
        session,
        express: true,
        map: HashMap::new(),
    };
    let mut relay = shared.relay.lock().expect("relay lock");
    loop {
        if finished.raised() {
            return;
        }
        // The line orders by due time in seconds; each item carries its wall-clock instant.
        let Some(at_ns) = relay.line.peek().map(|q| q.publish_unix_ns) else {
            relay = shared.wake.wait_timeout(relay, IDLE).expect("relay lock").0;
            continue;
        };
        let now = clock.now_unix_ns();
        if now + HANDOVER_NS < at_ns {
            let wait = Duration::from_nanos(at_ns - now - HANDOVER_NS).min(IDLE);
            relay = shared.wake.wait_timeout(relay, wait).expect("relay lock").0;
            continue;
        }
        let (_, _, item) = relay.line.pop_due(f64::INFINITY).expect("non-empty");
        drop(relay);
        clock.sleep_until(item.publish_unix_ns);
        publishers.put(&item.out_key, item.payload);
        let published = clock.now_unix_ns();
        relay = shared.relay.lock().expect("relay lock");
        relay.log.copy_published(item.from);
        if let Some(mut r) = item.record {
            r.published_unix_ns = Some(published);
            r.error_us = Some((published as f64 - item.publish_unix_ns as f64) * 1e-3);
            relay.log.record(item.from, &r);
        }
    }
}

/// Lockstep: relay everything at once, then grant each arm what it may now run.
pub fn lockstep(shared: &Shared, session: &zenoh::Session, clock: &dyn Clock, finished: &StopFlag) {
    let mut publishers = Publishers {
        session,
        express: false,
        map: HashMap::new(),
    };
    let (root, session_name) = {
        let r = shared.relay.lock().expect("relay lock");
        (r.root().to_string(), r.session().to_string())
    };
    let grant_key =
        |from: Side| -> Arc<str> { Arc::from(format!("{root}/{}/state/delayed", from.name())) };
    let keys = [grant_key(Side::Master), grant_key(Side::Slave)];
    let mut relay = shared.relay.lock().expect("relay lock");
    let mut idle_rounds = 0u32;
    loop {
        if finished.raised() {
            return;
        }
        let mut items = Vec::new();
        while let Some((_, _, item)) = relay.line.pop_due(f64::INFINITY) {
            items.push(item);
        }
        // Grants are computed under the same lock as the queue was drained: they cover
        // exactly the samples about to be published.
        let mut grants = Vec::new();
        for (k, from) in [Side::Master, Side::Slave].into_iter().enumerate() {
            let g = relay.grant_for(from);
            // After a quiet spell, repeat the current grant (insurance against a grant the
            // arm was not yet subscribed for).
            if g > relay.grants[k].sent || (idle_rounds >= 5 && g > 0) {
                relay.grants[k].sent = g;
                grants.push((k, g));
            }
        }
        if items.is_empty() && grants.is_empty() {
            relay = shared.wake.wait_timeout(relay, IDLE).expect("relay lock").0;
            idle_rounds += 1;
            continue;
        }
        idle_rounds = 0;
        relay.grants_sent += grants.len() as u64;
        drop(relay);
        let mut done = Vec::with_capacity(items.len());
        let mut copies = Vec::with_capacity(items.len());
        for item in items {
            publishers.put(&item.out_key, item.payload);
            copies.push(item.from);
            if let Some(mut r) = item.record {
                r.published_unix_ns = Some(clock.now_unix_ns());
                done.push((item.from, r));
            }
        }
        for (k, ticks) in grants {
            let msg = GrantMsg {
                session: session_name.clone(),
                ticks,
            };
            publishers.put(&keys[k], encode(&msg));
        }
        relay = shared.relay.lock().expect("relay lock");
        for from in copies {
            relay.log.copy_published(from);
        }
        for (from, r) in &done {
            relay.log.record(*from, r);
        }
    }
}
