//! The master's live hand (`[operator] kind = "live"`): a person's inputs arrive on
//! `teleop/<s>/operator` (straight from their source, never through the delayed channel),
//! each decoded and checked at the edge, counted by reason when refused; a bounded queue (a
//! flood is dropped and counted); at each tick the inputs that arrived are given to the
//! [`Shaper`], the tick's target set on the arm and, when it changed, written to
//! `operator.csv` (`tick,t_s,x1_m,x2_m`): the session, which `teleop run` turns into the run
//! folder's replayable `scenario.toml`.

use crate::session::Keys;
use crate::stats::TimingSeries;
use crate::wire::{decode, OperatorInput, OperatorMsg};
use anyhow::{Context, Result};
use common::hand::{HandConfig, Shaper};
use common::tick::ArmLoop;
use common::Vec2;
use runfolder::arm::HandReport;
use std::collections::{BTreeMap, VecDeque};
use std::io::Write as _;
use std::path::Path;
use std::sync::{Arc, Mutex};
use zenoh::Wait;

/// Inputs waiting for the next tick, at most.
pub const MAX_PENDING: usize = 1024;

#[derive(Default)]
struct Pending {
    inputs: VecDeque<(OperatorInput, u64)>,
    received: u64,
    refused: BTreeMap<String, u64>,
    flood: u64,
}

/// Where a source hands the master its inputs, checked at its edge: the Zenoh operator topic
/// and the ROS 2 operator topics alike, so that every source is counted, bounded and recorded
/// the same way.
#[derive(Clone)]
pub struct HandInbox(Arc<Mutex<Pending>>);

impl HandInbox {
    /// One input that arrived (sent at `sent_unix_ns`, 0 if its source does not say), or why
    /// it was refused (a [`crate::wire::DecodeError::reason`] or the source's own word).
    pub fn offer(&self, input: Result<(OperatorInput, u64), &'static str>) {
        let Ok(mut p) = self.0.lock() else { return };
        p.received += 1;
        match input {
            Ok(_) if p.inputs.len() >= MAX_PENDING => p.flood += 1,
            Ok(i) => p.inputs.push_back(i),
            Err(why) => *p.refused.entry(why.to_string()).or_default() += 1,
        }
    }
}

/// The live hand of a master.
pub struct LiveHand {
    shaper: Shaper,
    inbox: HandInbox,
    file: std::io::BufWriter<std::fs::File>,
    last: Vec2,
    targets: u64,
    latency_us: TimingSeries,
    _subscription: zenoh::pubsub::Subscriber<()>,
}

impl LiveHand {
    /// Subscribe to the operator's inputs of `session` and open `dir/operator.csv`.
    pub fn start(
        z: &zenoh::Session,
        keys: &Keys,
        session: &str,
        config: HandConfig,
        dir: &Path,
    ) -> Result<LiveHand> {
        let inbox = HandInbox(Arc::new(Mutex::new(Pending::default())));
        let sink = inbox.clone();
        let ours = session.to_string();
        let subscription = z
            .declare_subscriber(keys.operator())
            .callback(move |sample| {
                sink.offer(match decode::<OperatorMsg>(&sample.payload().to_bytes()) {
                    Err(e) => Err(e.reason()),
                    Ok(m) if m.session != ours => Err("session"),
                    Ok(m) => Ok((m.input, m.send_unix_ns)),
                })
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.operator()))?;
        let path = dir.join("operator.csv");
        let mut file = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
        );
        writeln!(file, "tick,t_s,x1_m,x2_m")?;
        Ok(LiveHand {
            shaper: Shaper::new(config),
            last: config.start_m,
            inbox,
            file,
            targets: 0,
            latency_us: TimingSeries::new(),
            _subscription: subscription,
        })
    }

    /// Where another source (the ROS 2 node's operator topics) hands in its inputs.
    pub fn inbox(&self) -> HandInbox {
        self.inbox.clone()
    }

    /// Before tick `i` at `t_s` (wall clock `now_unix_ns`): take what arrived, set the tick's
    /// target on `arm`, record it if it changed (and return it then).
    pub fn tick(
        &mut self,
        i: u64,
        t_s: f64,
        dt_s: f64,
        now_unix_ns: u64,
        arm: &mut ArmLoop,
    ) -> Result<Option<Vec2>> {
        let arrived: Vec<(OperatorInput, u64)> = match self.inbox.0.lock() {
            Ok(mut p) => p.inputs.drain(..).collect(),
            Err(_) => Vec::new(),
        };
        for (input, sent_ns) in arrived {
            self.shaper.input(input.hand(), t_s);
            // A source that does not stamp its inputs (0) or stamps them from a clock ahead
            // of ours says nothing about the latency.
            if sent_ns > 0 && sent_ns <= now_unix_ns {
                self.latency_us
                    .record_us((now_unix_ns - sent_ns) as f64 * 1e-3);
            }
        }
        let target = match self.shaper.pushing(t_s) {
            Some(push) => match arm.hand_target_pushing(push) {
                Some(p) => self.shaper.hold_at(p),
                None => self.shaper.tick(t_s, dt_s),
            },
            None => self.shaper.tick(t_s, dt_s),
        };
        if target != self.last {
            arm.set_hand_target(target);
            self.last = target;
            self.targets += 1;
            writeln!(self.file, "{i},{t_s},{},{}", target[0], target[1])?;
            return Ok(Some(target));
        }
        Ok(None)
    }

    /// The figures for `master.json`, the file flushed.
    pub fn finish(mut self) -> Result<HandReport> {
        self.file.flush()?;
        let p = self
            .inbox
            .0
            .lock()
            .map_err(|_| anyhow::anyhow!("hand queue lock"))?;
        Ok(HandReport {
            received: p.received,
            refused: p.refused.clone(),
            flood_dropped: p.flood,
            clamped: self.shaper.clamped,
            targets: self.targets,
            latency_us: self.latency_us.spread(),
        })
    }
}

/// Watch for a live session's early end (`q` at the keyboard): the announced last tick into
/// `end` (the earliest, if several come).
pub fn watch_end(
    z: &zenoh::Session,
    keys: &Keys,
    session: &str,
    end: Arc<std::sync::atomic::AtomicU64>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let ours = session.to_string();
    z.declare_subscriber(keys.end())
        .callback(move |sample| {
            if let Ok(m) = decode::<crate::wire::EndMsg>(&sample.payload().to_bytes()) {
                if m.session == ours {
                    end.fetch_min(m.last_tick, std::sync::atomic::Ordering::AcqRel);
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.end()))
}

/// What a side of a live session needs (nothing otherwise): the master its hand, both the
/// session's announced end (`u64::MAX` until then) and the subscription that watches for it.
#[allow(clippy::type_complexity)]
pub fn for_side(
    z: &zenoh::Session,
    keys: &Keys,
    args: &crate::node::NodeArgs,
    sc: &common::scenario::Scenario,
    side: common::Side,
    lockstep: bool,
) -> Result<(
    Option<LiveHand>,
    Arc<std::sync::atomic::AtomicU64>,
    Option<zenoh::pubsub::Subscriber<()>>,
)> {
    let end = Arc::new(std::sync::atomic::AtomicU64::new(u64::MAX));
    let common::hand::Hand::Live(config) = sc.hand else {
        return Ok((None, end, None));
    };
    if lockstep {
        return Err(runfolder::exit::BadInput(
            "operator.kind = \"live\" needs the real clock: a person does not wait for a lockstep grant (replay the session's scenario.toml in lockstep)".into(),
        )
        .into());
    }
    let hand = match side {
        common::Side::Master => Some(LiveHand::start(z, keys, &args.session, config, &args.out)?),
        common::Side::Slave => None,
    };
    let watch = watch_end(z, keys, &args.session, end.clone())?;
    Ok((hand, end, Some(watch)))
}
