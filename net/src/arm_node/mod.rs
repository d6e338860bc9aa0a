//! The real-time loop of one arm, shared by the master and the slave programs: its plant and
//! controller half (from `common`), stepped on absolute deadlines, publishing its state every
//! tick and controlling with the latest delayed state of the other arm.
//!
//! Each tick `i` at `epoch + i dt` is `common::tick::ArmLoop`'s, the same the offline sampled
//! model runs: publish the state of `t_i`, wait for the tick's inputs (lockstep only), release
//! what is due from the inbox, then supervise, log and advance the plant by exactly `dt` (a
//! late tick is counted, never stretched). Every clock reading and wait of the loop goes
//! through its [`Clock`].
//!
//! [`run`] is three phases: [`ArmNode::start`] (the session, the sender thread, the inbox and
//! its subscription, the coordinated start), [`ArmNode::tick_loop`], and [`ArmNode::finish`]
//! (flush the sender, wait for the emulator's receipt, write `<side>.json`).
//!
//! - `sender`: the thread that publishes states and telemetry;
//! - `rows`: the thread that writes `<side>.csv`.

pub(crate) mod hand;
mod rows;
mod sender;

use crate::clock::{Clock, Lockstep, SystemClock};
use crate::inbox::Inbox;
use crate::node::{NodeArgs, StopFlag};
use crate::ros2::messages::tick_stamp_ns;
use crate::ros2::{self, Ros2Node};
use crate::secure::Identity;
use crate::session::{self, Keys, DEFAULT_ENDPOINT};
use crate::start;
use crate::wire::{encode, ClockMode, LogLevel, StateMsg};
use anyhow::{bail, Context, Result};
use common::channel::ChannelModel;
use common::link::{LinkState, OnOutage};
use common::scenario::Scenario;
use common::tick::ArmLoop;
use common::Side;
use rows::RowWriter;
use runfolder::arm::{ArmReport, ArmRow, Timing};
use runfolder::scenario::LoadedScenario;
use sender::{Handed, Sender, Telemetry};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::Wait;

/// How long an arm that finished waits for its sender to hand over its last states, and then
/// for the emulator's receipt of the last one, at most.
const SENDER_FLUSH: Duration = Duration::from_secs(5);

/// A tick later than this after its deadline counts as late, ns (a tenth of a 1 kHz period).
pub const LATE_THRESHOLD_NS: u64 = 100_000;

/// Run one arm until the scenario ends (or a signal stops it), writing `<side>.csv` and
/// `<side>.json` into `args.out`.
pub fn run(side: Side, args: NodeArgs) -> Result<()> {
    let mut node = ArmNode::start(side, &args)?;
    let ran = node.tick_loop();
    node.finish(ran)
}

/// An arm that has started: its session and threads, its inbox, and t = 0.
struct ArmNode<'a> {
    side: Side,
    args: &'a NodeArgs,
    loaded: LoadedScenario,
    clock: Arc<dyn Clock>,
    stop: StopFlag,
    session: zenoh::Session,
    sender: Sender,
    telemetry: Telemetry,
    inbox: Arc<Mutex<Inbox>>,
    receipts: start::Receipts,
    epoch: u64,
    /// A person's hand (the master of `[operator] kind = "live"`).
    hand: Option<hand::LiveHand>,
    /// The arm's ROS 2 node (`[ros2]` or `--ros2`).
    ros2: Option<Ros2Node>,
    /// A live session's early end: its last tick (`u64::MAX` until announced).
    end: Arc<std::sync::atomic::AtomicU64>,
    _end_subscription: Option<zenoh::pubsub::Subscriber<()>>,
    // Held until the end: the subscription to the delayed input and the liveliness token.
    subscription: zenoh::pubsub::Subscriber<()>,
    token: zenoh::liveliness::LivelinessToken,
}

/// What the loop did.
struct Ran {
    arm: ArmLoop,
    rows: RowWriter,
    lateness_us: crate::stats::TimingSeries,
    late_ticks: u64,
    published: u64,
    send_overflow: u64,
    loop_wall_s: f64,
    /// Why it stopped before the last tick, if it did.
    reason: Option<String>,
}

impl<'a> ArmNode<'a> {
    /// Load and check everything, open the session, start the sender, subscribe the inbox to
    /// the delayed input, and wait for the emulator's start (t = 0).
    fn start(side: Side, args: &'a NodeArgs) -> Result<ArmNode<'a>> {
        let loaded = args.scenario.load()?;
        let sc = &loaded.scenario;
        let keys = Keys::new(&args.session)?;
        args.check()?;
        crate::node::check_plants(sc, args.clock)?;
        let stop = StopFlag::install()?;
        let lockstep = lockstep_clock(args, &stop);
        let clock: Arc<dyn Clock> = match &lockstep {
            Some(l) => l.clone(),
            None => Arc::new(SystemClock::new(args.sleep)),
        };
        let ros2 = args.ros2(sc)?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let zenoh_config = args
            .zenoh
            .config(Identity::of_side(side), &[DEFAULT_ENDPOINT], &[])?;
        let session = session::open(zenoh_config.clone())?;
        let zenoh_config = ros2_session_config(args, sc, side, ros2.as_ref(), zenoh_config)?;
        let (sender, mut telemetry) = sender::start(
            &session,
            &keys,
            side,
            &args.session,
            clock.clone(),
            lockstep.is_some(),
        )?;
        let remote = side.other();
        // In lockstep the other arm may run ahead of this one by its own lookahead.
        let ahead_s = ChannelModel::new(sc, side).min_delay_s() + sc.dt_s;
        let inbox = Arc::new(Mutex::new(Inbox::new(
            &args.session,
            sc.dt_s,
            &ChannelModel::new(sc, remote),
            sc.side(remote).x0_m,
            lockstep.clone().map(|l| (l, ahead_s)),
        )));
        let subscription = {
            let inbox = inbox.clone();
            let clock = clock.clone();
            session
                .declare_subscriber(keys.delayed(remote))
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    if let Ok(mut inbox) = inbox.lock() {
                        // Under the lock, or t = 0 set in between dates it from a clock at 0.
                        let now = clock.now_unix_ns();
                        inbox.accept(&bytes, now);
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.delayed(remote)))?
        };
        let (hand, end, end_subscription) =
            hand::for_side(&session, &keys, args, sc, side, lockstep.is_some())?;
        // Before the start: a ROS 2 system sees the node while the run waits for t = 0.
        let ros2 = match ros2 {
            Some(c) => {
                let (urdf, chain) = common::chain::planar::side_robot(side, &sc.side(side).arm);
                let outside = sc.side(side).plant.robot().cloned();
                let robot = ros2::Robot {
                    urdf,
                    chain,
                    outside,
                };
                let hand = hand.as_ref().map(hand::LiveHand::inbox);
                Some(Ros2Node::start(side, &c, zenoh_config, robot, hand)?)
            }
            None => None,
        };
        let mut ros2 = ros2;
        if let Some(robot) = ros2.as_mut().and_then(Ros2Node::robot) {
            robot.wait_for_first_state(Duration::from_secs_f64(args.start_timeout_s), &stop)?;
        }
        let receipts = start::Receipts::watch(&session, &keys, &args.session)?;
        let (epoch, token) = start::arm_wait_for_start(
            &session,
            &keys,
            &args.session,
            side,
            loaded.fingerprint_bytes(),
            args.clock,
            Duration::from_secs_f64(args.start_timeout_s),
            &stop,
        )?;
        if let Some(l) = &lockstep {
            l.set_now(epoch);
        }
        inbox.lock().expect("inbox lock").set_epoch(epoch);
        telemetry.log(
            0.0,
            LogLevel::Info,
            format!(
                "{side}: t = 0 at unix {epoch} ns; running {} steps of {} s ({} clock)",
                sc.steps,
                sc.dt_s,
                args.clock.name()
            ),
        );
        Ok(ArmNode {
            side,
            args,
            clock,
            stop,
            session,
            sender,
            telemetry,
            inbox,
            receipts,
            epoch,
            subscription,
            token,
            loaded,
            hand,
            ros2,
            end,
            _end_subscription: end_subscription,
        })
    }

    /// Every tick from 0 to the last, on its deadline (or until a signal, a non-finite
    /// state, a lockstep stall, or the sender's end).
    fn tick_loop(&mut self) -> Ran {
        let (sc, side, clock) = (&self.loaded.scenario, self.side, self.clock.clone());
        let mut ran = Ran {
            arm: ArmLoop::new(sc, side),
            rows: match RowWriter::start(&self.args.out.join(format!("{}.csv", side.name()))) {
                Ok(r) => r,
                Err(e) => return Ran::failed(sc, side, format!("{e:#}")),
            },
            // Lateness into a bounded histogram: memory does not grow with the run.
            lateness_us: crate::stats::TimingSeries::new(),
            late_ticks: 0,
            published: 0,
            send_overflow: 0,
            loop_wall_s: 0.0,
            reason: None,
        };
        if let Some(node) = &self.ros2 {
            ran.arm.snapshot_every(node.every());
        }
        let dt_ns = (sc.dt_s * 1e9).round() as u64;
        clock.prepare_thread();
        let mut loop_started_ns: Option<u64> = None;
        let pauses = crate::chaos::pause_ticks(side.name());
        for i in 0..=sc.steps {
            if self.stop.raised() {
                ran.reason = Some(format!("stopped by a signal at step {i}"));
                break;
            }
            let deadline = self.epoch + i * dt_ns;
            clock.sleep_until(deadline);
            if pauses.contains(&i) {
                self.pause(i);
            }
            let lateness_ns = clock.now_unix_ns().saturating_sub(deadline);
            loop_started_ns.get_or_insert_with(|| clock.elapsed_ns());
            let end = self.end.load(std::sync::atomic::Ordering::Acquire);
            if end < i {
                ran.reason = Some(format!(
                    "the session's end at tick {end} arrived at tick {i}, too late"
                ));
                break;
            }
            ran.arm.end_at(end);
            if let Err(why) = self.tick(i, lateness_ns, &mut ran) {
                ran.reason = Some(why);
                break;
            }
            if i >= ran.arm.last_tick() {
                break;
            }
        }
        ran.loop_wall_s = loop_started_ns.map_or(0.0, |t0| {
            clock.elapsed_ns().saturating_sub(t0) as f64 * 1e-9
        });
        ran
    }

    /// The fault campaign's pause at tick `i` (`crate::chaos`). In lockstep the other arm may
    /// have to reach its own fault's tick while this one is held here, on this arm's samples
    /// of the ticks before: they leave the process first (the sender's queue drained, then
    /// 50 ms for Zenoh's batches, which are flushed within a millisecond).
    fn pause(&self, i: u64) {
        if !self.clock.is_real() {
            self.sender.sync(Duration::from_secs(2));
            std::thread::sleep(Duration::from_millis(50));
        }
        crate::chaos::pause_here(self.side.name(), i);
    }

    /// Tick `i`, `lateness_ns` after its deadline: publish, await the inputs, release,
    /// finish; `Err` says why the loop must stop.
    fn tick(&mut self, i: u64, lateness_ns: u64, ran: &mut Ran) -> Result<(), String> {
        let (sc, side) = (&self.loaded.scenario, self.side);
        let robot = self.ros2.as_mut().and_then(Ros2Node::robot);
        if let Some(change) = robot.and_then(|r| r.tick(self.clock.now_unix_ns(), &mut ran.arm)) {
            log_plant_change(&mut self.telemetry, sc, side, ran.arm.t_s(i), change);
        }
        let sample = ran.arm.begin(i).map_err(|e| e.to_string())?;
        let payload = encode(&StateMsg::of(
            &self.args.session,
            sample.seq,
            sample.t_send_s,
            self.clock.now_unix_ns(),
            &sample.payload,
        ));
        match self.sender.state(payload, &self.stop) {
            Ok(Handed::Sent) => ran.published += 1,
            Ok(Handed::Overflow) => ran.send_overflow += 1,
            Err(e) => return Err(format!("{side}: {e}")),
        }
        self.clock
            .await_inputs(i)
            .map_err(|e| format!("{side}: {e}"))?;
        let t = ran.arm.t_s(i);
        if let Some(hand) = &mut self.hand {
            let changed = hand
                .tick(i, t, sc.dt_s, self.clock.now_unix_ns(), &mut ran.arm)
                .map_err(|e| format!("{side}: operator.csv: {e:#}"))?;
            if let Some(p) = changed {
                self.telemetry.target(t, i, [p[0], p[1]]);
            }
        }
        let held = self.inbox.lock().expect("inbox lock").release(t);
        let out = ran.arm.finish(i, held);
        if let Some(robot) = self.ros2.as_mut().and_then(Ros2Node::robot) {
            if i < sc.steps {
                robot.command(out.effort_nm);
            }
        }
        if let Some(change) = out.link_change {
            log_link_change(&mut self.telemetry, sc, side, t, change);
        }
        if let (Some(node), Some(snapshot)) = (&mut self.ros2, out.snapshot) {
            let dt_ns = (sc.dt_s * 1e9).round() as u64;
            let stamps = ros2::Stamps {
                tick_ns: tick_stamp_ns(self.epoch, i, dt_ns),
                remote_ns: tick_stamp_ns(self.epoch, snapshot.remote_seq.unwrap_or(0), dt_ns),
            };
            node.publish(snapshot, stamps);
        }
        if let Some(r) = out.row {
            let row = ArmRow::of(&r, lateness_ns as f64 * 1e-3);
            self.telemetry.row(row);
            ran.rows.push(row);
        }
        if i < sc.steps {
            ran.lateness_us.record_us(lateness_ns as f64 * 1e-3);
            if lateness_ns > LATE_THRESHOLD_NS {
                ran.late_ticks += 1;
            }
        }
        Ok(())
    }
}

impl ArmNode<'_> {
    /// Hand over what the sender holds, wait for the emulator's receipt of the last state,
    /// and write `<side>.json`; the run's error, if it stopped early.
    fn finish(self, ran: Ran) -> Result<()> {
        let ArmNode {
            side,
            args,
            loaded,
            session,
            sender,
            mut telemetry,
            inbox,
            receipts,
            epoch,
            subscription,
            token,
            hand,
            ros2,
            ..
        } = self;
        let sc = &loaded.scenario;
        let Ran {
            arm,
            rows,
            lateness_us,
            late_ticks,
            published,
            send_overflow,
            loop_wall_s,
            reason,
        } = ran;
        if let Some(r) = &reason {
            telemetry.log(arm.t_s(arm.stepped()), LogLevel::Error, r.clone());
        }
        telemetry.end();
        let telemetry_dropped = telemetry.dropped;
        drop(telemetry);
        // Let the sender hand over what it holds before the liveliness token goes (the
        // emulator takes the token's end to mean no more samples will come); bounded, because
        // a dead link can block a put, and a stopped run must still write its files.
        let flush = if reason.is_none() {
            SENDER_FLUSH
        } else {
            Duration::from_millis(200)
        };
        if !sender.flush(flush) {
            tracing::warn!("{side}: the sender had not handed everything over after {flush:?}");
        } else if reason.is_none() && !receipts.wait_for(side, arm.last_tick(), SENDER_FLUSH) {
            // A put returns once Zenoh has queued it; the emulator's receipt says it arrived.
            tracing::warn!(
                "{side}: no receipt for the last state from the channel emulator within {SENDER_FLUSH:?}"
            );
        }
        drop(token);
        let (ros2_report, plant) = ros2.map(Ros2Node::finish).unzip();
        let plant = plant.flatten();
        let ticks = arm.stepped();
        let report = ArmReport {
            side: side.name().to_string(),
            completed: reason.is_none(),
            reason: reason.clone(),
            epoch_unix_ns: epoch,
            clock: args.clock,
            loop_wall_s,
            timing: Timing {
                ticks,
                late_ticks,
                lateness_us: lateness_us.spread(),
            },
            inbox: inbox.lock().expect("inbox lock").report(),
            published,
            send_overflow,
            telemetry_dropped,
            cpu_time_s: runfolder::process::cpu_time_s(),
            peak_rss_mb: runfolder::process::peak_rss_mb(),
            link: arm.link_stats(sc.duration_s.min(ticks as f64 * sc.dt_s)),
            saturated_ticks: arm.saturated_ticks(),
            contact: arm.contact(),
            port: arm.energy().into(),
            hand: hand.map(|h| h.finish()).transpose()?,
            ended_early_at_tick: (arm.last_tick() < sc.steps).then(|| arm.last_tick()),
            ros2: ros2_report,
            plant,
        };
        rows.finish()?;
        runfolder::files::write_json(&args.out.join(format!("{}.json", side.name())), &report)?;
        drop(subscription);
        session::close_within(session, session::CLOSE_WITHIN);
        tracing::info!(
            "{side}: {} ticks, {} late, lateness p50 {:.1} us p99 {:.1} us max {:.1} us; accepted {} samples ({} late), rejected {:?}",
            report.timing.ticks,
            report.timing.late_ticks,
            report.timing.lateness_us.p50,
            report.timing.lateness_us.p99,
            report.timing.lateness_us.max,
            report.inbox.accepted,
            report.inbox.late,
            report.inbox.rejected
        );
        if let Some(r) = reason {
            bail!(r);
        }
        Ok(())
    }
}

impl Ran {
    /// A loop that could not start.
    fn failed(sc: &Scenario, side: Side, reason: String) -> Ran {
        Ran {
            arm: ArmLoop::new(sc, side),
            rows: RowWriter::none(),
            lateness_us: crate::stats::TimingSeries::new(),
            late_ticks: 0,
            published: 0,
            send_overflow: 0,
            loop_wall_s: 0.0,
            reason: Some(reason),
        }
    }
}

/// The configuration of the arm's ROS 2 node's own session: the arm's, and in secure mode its
/// ROS 2 rules in place of the arm's.
/// The virtual clock of a lockstep run (`None` in real time); a signal ends its waits.
fn lockstep_clock(args: &NodeArgs, stop: &StopFlag) -> Option<Arc<Lockstep>> {
    let stall = Duration::from_secs_f64(args.stall_timeout_s);
    (args.clock == ClockMode::Lockstep)
        .then(|| Arc::new(Lockstep::new(stall).stopping_on(stop.clone())))
}

fn ros2_session_config(
    args: &NodeArgs,
    sc: &Scenario,
    side: Side,
    ros2: Option<&common::scenario::Ros2Config>,
    mut config: zenoh::Config,
) -> Result<zenoh::Config> {
    if let (Some(_), Some(c)) = (&args.zenoh.tls, ros2) {
        let scope = ros2::secure::Ros2Scope::of(sc, c);
        let acl = ros2::secure::node_acl(side, &scope).to_string();
        config
            .insert_json5("access_control", &acl)
            .map_err(|e| anyhow::anyhow!("ROS 2 access control: {e}"))?;
    }
    Ok(config)
}

/// Say when the outside arm's state is too old (`lost`) or fresh again.
fn log_plant_change(telemetry: &mut Telemetry, sc: &Scenario, side: Side, t: f64, lost: bool) {
    let bound = sc
        .side(side)
        .plant
        .robot()
        .map_or(0.0, |r| r.max_state_age_s);
    let (level, what) = if lost {
        let doing = if sc.link.on_outage == OnOutage::Damp {
            "damping and gravity only"
        } else {
            "holding the newest state"
        };
        (
            LogLevel::Warning,
            format!("no joint state newer than {bound} s: {doing}"),
        )
    } else {
        (LogLevel::Info, "joint states back, tracking again".into())
    };
    telemetry.log(t, level, format!("{side}: plant at t = {t:.3} s: {what}"));
}

/// Say when the arm's input is lost or back.
fn log_link_change(
    telemetry: &mut Telemetry,
    sc: &Scenario,
    side: Side,
    t: f64,
    change: (LinkState, LinkState),
) {
    let damp = sc.link.on_outage == OnOutage::Damp;
    match change {
        (_, LinkState::Lost) => telemetry.log(
            t,
            LogLevel::Warning,
            format!(
                "{side}: input silent for more than {} s at t = {t:.3} s: {}",
                sc.link.timeout_s,
                if damp {
                    "damping and gravity only"
                } else {
                    "holding the last received position"
                }
            ),
        ),
        (LinkState::Lost, LinkState::Up) => telemetry.log(
            t,
            LogLevel::Info,
            format!("{side}: input back at t = {t:.3} s, tracking again"),
        ),
        _ => {}
    }
}
