//! The schedulers: the threads that publish each queued sample when it is due.
//!
//! Real time: one thread per direction. Each waits on its direction's condition variable until
//! shortly before the earliest publication instant of its line (`due - lead`; woken early when
//! an arriving sample becomes the head), then sleeps the rest through the clock seam with 1 us
//! timer slack and a short spin, and publishes the head and every sample due within 20 us of
//! it (not express: Zenoh batches only under back-pressure). No busy loop: the arms need the other core. A destination whose
//! link is cut blocks its own thread (congestion control `Block`: nothing is dropped), never
//! the other direction's.
//!
//! Lockstep: it publishes every queued sample at once, then each arm's new grant on the same
//! topic (one publisher per topic, so a grant never overtakes the samples it covers).

use crate::relay::{side_index, Shared};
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

/// One publisher per output topic, declared on first use.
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

/// How far past the batch's instant a sample may be due and still go out with it, ns: samples
/// due within this much of each other are published together, after one wake-up.
const BATCH_WINDOW_NS: u64 = 20_000;

/// Publish each queued sample of direction `from` at its time until `finished` is raised.
/// One such thread runs per direction: a `put` that blocks (a cut link under `Block`) holds up
/// only its own direction's samples.
pub fn real_time(
    shared: &Shared,
    from: Side,
    session: &zenoh::Session,
    clock: &dyn Clock,
    finished: &StopFlag,
) {
    clock.prepare_thread();
    let k = side_index(from);
    let wake = &shared.line_wake[k];
    let mut publishers = Publishers {
        session,
        // Not express: Zenoh's adaptive batching sends each message at once when its link is
        // idle and batches only under back-pressure (`bench channel`: at 10 streams p99 0.3 ms
        // against 1.4 ms express, at 50 streams 2.8 ms against seconds behind).
        express: false,
        map: HashMap::new(),
    };
    let mut batch = Vec::new();
    let mut done = Vec::new();
    let mut relay = shared.relay.lock().expect("relay lock");
    loop {
        if finished.raised() {
            return;
        }
        // The line orders by due time in seconds; each item carries its wall-clock instant.
        let Some(at_ns) = relay.lines[k].peek().map(|q| q.publish_unix_ns) else {
            relay = wake.wait_timeout(relay, IDLE).expect("relay lock").0;
            continue;
        };
        let now = clock.now_unix_ns();
        if now + HANDOVER_NS < at_ns {
            let wait = Duration::from_nanos(at_ns - now - HANDOVER_NS).min(IDLE);
            relay = wake.wait_timeout(relay, wait).expect("relay lock").0;
            continue;
        }
        // The head and whatever is due with it (or already overdue).
        let until = at_ns.max(now) + BATCH_WINDOW_NS;
        while relay.lines[k]
            .peek()
            .is_some_and(|q| q.publish_unix_ns <= until)
        {
            let (_, _, item) = relay.lines[k].pop_due(f64::INFINITY).expect("non-empty");
            batch.push(item);
        }
        drop(relay);
        for item in batch.drain(..) {
            clock.sleep_until(item.publish_unix_ns);
            publishers.put(&item.out_key, item.payload);
            let published = clock.now_unix_ns();
            if let Some(mut r) = item.record {
                r.published_unix_ns = Some(published);
                r.error_us = Some((published as f64 - item.publish_unix_ns as f64) * 1e-3);
                done.push(Some(r));
            } else {
                done.push(None);
            }
        }
        relay = shared.relay.lock().expect("relay lock");
        for r in done.drain(..) {
            relay.log.copy_published(from);
            if let Some(r) = r {
                relay.log.record(from, &r);
            }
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
        // Both directions, in one order the arms cannot tell apart (each arm reads one).
        let mut items = Vec::new();
        for line in &mut relay.lines {
            while let Some((_, _, item)) = line.pop_due(f64::INFINITY) {
                items.push(item);
            }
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
