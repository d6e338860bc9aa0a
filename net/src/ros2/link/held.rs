//! What a direction of the link holds: the copies waiting for their due time, in a heap, and
//! the scheduler thread that republishes each when it is due.
//!
//! The scheduler waits on the direction's condition variable until shortly before the head's
//! due time (woken early when an arriving copy becomes the head), sleeps the rest through the
//! clock with 1 us timer slack and no spin (spinning before each of 20 000 deadlines a second
//! took the CPU Zenoh's threads needed on two cores: p99 1.1-1.6 ms with it, 0.45-0.67 ms
//! without, `teleop bench link`), and publishes it with congestion control
//! `Block` (a slow far side delays, never drops). A copy that arrives due earlier than the
//! one being slept on waits at most the hand-over (300 us). The head leaves with every copy due
//! within 20 us of it, each at its own instant, under one lock.

use super::{Direction, Far, RowSink};
use crate::clock::{Clock, SleepStrategy, SystemClock};
use hiroz::attachment::Attachment;
use runfolder::link::{LinkFate, LinkRecord};
use std::cmp::Ordering;
use std::sync::Arc;
use std::time::Duration;
use zenoh::bytes::ZBytes;

/// How long before a due time the scheduler stops waiting on the condition variable, ns.
const HANDOVER_NS: u64 = 300_000;

/// Copies due this close after the head leave with it (as the relay's scheduler does), ns.
const BATCH_NS: u64 = 20_000;

/// Idle wait, so that a stop is noticed with nothing or something far away held.
const IDLE: Duration = Duration::from_millis(20);

/// One copy of a message, held until it is due.
pub(super) struct HeldCopy {
    /// When it is due, ns since the Unix epoch.
    pub due_unix_ns: u64,
    /// Arrival order of copies in the direction: equal dues leave in the order they came.
    pub order: u64,
    /// Where it goes.
    pub far: Arc<Far>,
    /// The CDR bytes, unchanged.
    pub payload: ZBytes,
    /// The source's sequence number and timestamp, with the far publisher's gid.
    pub attachment: Attachment,
    /// The message's row, on the copy whose publication settles it (the earliest intact one).
    pub row: Option<Box<LinkRecord>>,
}

impl HeldCopy {
    /// Its size as the memory bound counts it, bytes.
    pub fn bytes(&self) -> u64 {
        self.payload.len() as u64
    }
}

impl PartialEq for HeldCopy {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for HeldCopy {}
impl PartialOrd for HeldCopy {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for HeldCopy {
    /// Reversed: the heap's top is the earliest due.
    fn cmp(&self, other: &Self) -> Ordering {
        (other.due_unix_ns, other.order).cmp(&(self.due_unix_ns, self.order))
    }
}

/// Republish `dir`'s copies at their due times until it stops.
pub(super) fn schedule(dir: Arc<Direction>, rows: Arc<RowSink>) {
    let clock = SystemClock::new(SleepStrategy::LowSlack);
    clock.prepare_thread();
    let mut batch: Vec<HeldCopy> = Vec::new();
    let mut settled: Vec<LinkRecord> = Vec::new();
    loop {
        {
            let mut st = dir.lock();
            loop {
                if st.stopping {
                    return;
                }
                let now = clock.now_unix_ns();
                let wait = match st.heap.peek() {
                    Some(c) if c.due_unix_ns <= now + HANDOVER_NS => break,
                    Some(c) => Duration::from_nanos(c.due_unix_ns - now - HANDOVER_NS).min(IDLE),
                    None => IDLE,
                };
                st = dir
                    .wake
                    .wait_timeout(st, wait)
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
            }
            // The head and every copy due within BATCH_NS of it: one lock, one wake-up.
            let head = st.heap.peek().map_or(0, |c| c.due_unix_ns);
            while st
                .heap
                .peek()
                .is_some_and(|c| c.due_unix_ns <= head + BATCH_NS)
            {
                batch.push(st.heap.pop().expect("just peeked"));
            }
        }
        let mut outcome = Vec::with_capacity(batch.len());
        for copy in &batch {
            clock.sleep_until(copy.due_unix_ns);
            let put = copy
                .far
                .publisher
                .put(copy.payload.clone(), ZBytes::from(copy.attachment.clone()));
            outcome.push((clock.now_unix_ns(), put));
        }
        let mut st = dir.lock();
        for (copy, (published, put)) in batch.drain(..).zip(outcome) {
            st.held_bytes -= copy.bytes();
            st.held_copies -= 1;
            if let Err(e) = put {
                st.publish_errors += 1;
                if st.publish_errors == 1 {
                    tracing::warn!("teleop link: publishing on {}: {e}", copy.far.key);
                }
            }
            st.copies_published += 1;
            if let Some(mut row) = copy.row {
                let epoch = dir.epoch_unix_ns;
                row.published_s = Some(published.saturating_sub(epoch) as f64 * 1e-9);
                let error_us = (published as f64 - copy.due_unix_ns as f64) * 1e-3;
                row.error_us = Some(error_us);
                row.fate = LinkFate::Delivered;
                st.errors_us.record_us(error_us);
                st.settle(&row);
                settled.push(*row);
            }
        }
        drop(st);
        rows.write_all(&mut settled);
    }
}
