//! The real-time loop of one arm, shared by the master and the slave programs: its plant and
//! controller half (from `common`), stepped on absolute deadlines, publishing its state every
//! tick and controlling with the latest delayed state of the other arm.
//!
//! Each tick `i` at `epoch + i dt`: publish the state of `t_i`, read the held remote sample,
//! log, then advance the plant by exactly `dt` (a late tick is counted, never stretched).

use crate::clock::{Clock, SystemClock};
use crate::exit::BadInput;
use crate::inbox::{Inbox, InboxReport};
use crate::node::{NodeArgs, StopFlag};
use crate::secure::Identity;
use crate::session::{self, Keys, DEFAULT_ENDPOINT};
use crate::start;
use crate::stats::{spread, Spread};
use crate::wire::{encode, StateMsg};
use anyhow::{bail, Context, Result};
use common::link::{LinkState, OnOutage};
use common::Side;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

/// States the sender thread may hold, 0.25 s at 1 kHz: longer than any VM stall seen, short
/// enough that what is queued behind a cut link is not much older than the cut.
const SEND_QUEUE: usize = 256;

/// A tick later than this after its deadline counts as late, ns (a tenth of a 1 kHz period).
pub const LATE_THRESHOLD_NS: u64 = 100_000;

/// One logged tick of an arm: the `<side>.csv` row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmRow {
    /// Tick index.
    pub step: u64,
    /// `step * dt`, s.
    pub t_s: f64,
    /// Position, m.
    pub x1_m: f64,
    /// Position, m.
    pub x2_m: f64,
    /// Velocity, m/s.
    pub v1_m_s: f64,
    /// Velocity, m/s.
    pub v2_m_s: f64,
    /// The remote position used, m.
    pub remote_x1_m: f64,
    /// The remote position used, m.
    pub remote_x2_m: f64,
    /// Sequence number of the remote sample used (-1: the remote's initial position).
    pub remote_seq: i64,
    /// The paper's torque (8), N m.
    pub tau1_nm: f64,
    /// The paper's torque (8), N m.
    pub tau2_nm: f64,
    /// Gravity estimate in use, N m.
    pub ahat1: f64,
    /// Gravity estimate in use, N m.
    pub ahat2: f64,
    /// Operator force (master), N.
    pub fh1_n: f64,
    /// Operator force (master), N.
    pub fh2_n: f64,
    /// How late this tick started, us.
    pub lateness_us: f64,
}

/// Tick timing of an arm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Steps taken (`duration / dt` for a complete run).
    pub ticks: u64,
    /// Ticks that started more than [`LATE_THRESHOLD_NS`] after their deadline.
    pub late_ticks: u64,
    /// Tick lateness, us.
    pub lateness_us: Spread,
}

/// What an arm writes to `<side>.json` at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmReport {
    /// `master` or `slave`.
    pub side: String,
    /// All ticks ran.
    pub completed: bool,
    /// Why not, if not.
    pub reason: Option<String>,
    /// t = 0, ns since the Unix epoch.
    pub epoch_unix_ns: u64,
    /// Tick timing.
    pub timing: Timing,
    /// The delayed input.
    pub inbox: InboxReport,
    /// Samples handed to the sender.
    pub published: u64,
    /// Samples dropped because the sender's queue was full (the link was cut or congested
    /// for longer than the queue holds).
    #[serde(default)]
    pub send_overflow: u64,
    /// CPU time of the process, s (user + system).
    pub cpu_time_s: f64,
    /// Outages of the input.
    pub link: common::link::OutageStats,
    /// Ticks at which the law asked for more than `tau_max_nm`.
    pub saturated_ticks: u64,
}

/// Run one arm until the scenario ends (or a signal stops it), writing `<side>.csv` and
/// `<side>.json` into `args.out`.
pub fn run(side: Side, args: NodeArgs) -> Result<()> {
    let loaded = args.scenario.load()?;
    let sc = loaded.scenario.clone();
    let keys = Keys::new(&args.session)?;
    if !(args.start_timeout_s.is_finite() && args.start_timeout_s > 0.0) {
        return Err(BadInput(format!(
            "--start-timeout-s: must be > 0, got {}",
            args.start_timeout_s
        ))
        .into());
    }
    let stop = StopFlag::install()?;
    let clock = Arc::new(SystemClock::new(args.sleep));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;

    let session = session::open(args.zenoh.config(
        Identity::of_side(side),
        &[DEFAULT_ENDPOINT],
        &[],
    )?)?;
    // The loop hands each state to a sender thread and never waits on the network: a put
    // that blocks on a cut link would freeze the control loop (with the put inline, a 2 s
    // partition froze the slave's loop for 2 s). The sender blocks instead (`Block`: no sample
    // is lost to a VM stall of the Zenoh threads); when its queue is full the loop drops the
    // sample and counts it.
    let publisher = session
        .declare_publisher(keys.state(side))
        .express(true)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring publisher {}: {e}", keys.state(side)))?;
    let (outbox, outgoing) = std::sync::mpsc::sync_channel::<Vec<u8>>(SEND_QUEUE);
    let state_key = keys.state(side);
    std::thread::Builder::new()
        .name(format!("{side}-send"))
        .spawn(move || {
            for payload in outgoing {
                if let Err(e) = publisher.put(payload).wait() {
                    tracing::warn!("publishing on {state_key}: {e}");
                }
            }
        })
        .context("starting the sender thread")?;
    let remote = side.other();
    let inbox = Arc::new(Mutex::new(Inbox::new(
        &args.session,
        sc.dt_s,
        sc.delay_from(remote).clone(),
        sc.side(remote).x0_m,
    )));
    let _sub = {
        let inbox = inbox.clone();
        let clock = clock.clone();
        session
            .declare_subscriber(keys.delayed(remote))
            .callback(move |sample| {
                let now = clock.now_unix_ns();
                let bytes = sample.payload().to_bytes();
                if let Ok(mut inbox) = inbox.lock() {
                    inbox.accept(&bytes, now);
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.delayed(remote)))?
    };

    let sha: [u8; 32] = loaded.fingerprint_bytes();
    let (epoch, _token) = start::arm_wait_for_start(
        &session,
        &keys,
        &args.session,
        side,
        sha,
        Duration::from_secs_f64(args.start_timeout_s),
        &stop,
    )?;
    inbox.lock().expect("inbox lock").set_epoch(epoch);
    tracing::info!(
        "{side}: t = 0 at unix {epoch} ns; running {} steps of {} s",
        sc.steps,
        sc.dt_s
    );

    let arm = sc.arm_side(side);
    let kin = sc.side(side).controller.kinematics;
    let mut state = sc.side(side).initial_state();
    let dt_ns = (sc.dt_s * 1e9).round() as u64;
    let mut rows = Vec::with_capacity((sc.steps / sc.log_every + 2) as usize);
    let mut lateness_us = Vec::with_capacity(sc.steps as usize);
    let mut late_ticks = 0u64;
    let mut published = 0u64;
    let mut send_overflow = 0u64;
    let mut saturated_ticks = 0u64;
    let mut reason = None;
    let mut monitor = common::sim::link_monitor(&sc, remote);
    let mut link_was = LinkState::Waiting;
    let damp = sc.link.on_outage == OnOutage::Damp;
    clock.prepare_thread();

    for i in 0..=sc.steps {
        if stop.raised() {
            reason = Some(format!("stopped by a signal at step {i}"));
            break;
        }
        let deadline = epoch + i * dt_ns;
        clock.sleep_until(deadline);
        let lateness_ns = clock.now_unix_ns().saturating_sub(deadline);
        let t = sc.t_s(i);
        if !state.is_finite() {
            reason = Some(format!(
                "the {side} state became non-finite at t = {t:.6} s (step {i}): {:?}",
                state.0.as_slice()
            ));
            break;
        }
        let x = kin.forward(state.q_rad());
        let xd = kin.jacobian(state.q_rad()) * state.qd_rad_s();
        let msg = StateMsg {
            session: args.session.clone(),
            seq: i,
            t_send_s: t,
            send_unix_ns: clock.now_unix_ns(),
            x_m: [x[0], x[1]],
            xd_m_s: [xd[0], xd[1]],
        };
        match outbox.try_send(encode(&msg)) {
            Ok(()) => published += 1,
            Err(std::sync::mpsc::TrySendError::Full(_)) => send_overflow += 1,
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                bail!("{side}: the sender thread ended")
            }
        }
        let ((x_remote, remote_seq), fresh) = {
            let mut inbox = inbox.lock().expect("inbox lock");
            (inbox.held(), inbox.take_fresh())
        };
        if fresh {
            monitor.on_sample(t);
        }
        let link = monitor.check(t);
        if link != link_was {
            match link {
                LinkState::Lost => tracing::warn!(
                    "{side}: input silent for more than {} s at t = {t:.3} s: {}",
                    sc.link.timeout_s,
                    if damp {
                        "damping and gravity only"
                    } else {
                        "holding the last received position"
                    }
                ),
                LinkState::Up if link_was == LinkState::Lost => {
                    tracing::info!("{side}: input back at t = {t:.3} s, tracking again")
                }
                _ => {}
            }
            link_was = link;
        }
        if i % sc.log_every == 0 || i == sc.steps {
            let out = arm.outputs(t, &state, x_remote);
            rows.push(ArmRow {
                step: i,
                t_s: t,
                x1_m: out.x_m[0],
                x2_m: out.x_m[1],
                v1_m_s: out.xd_m_s[0],
                v2_m_s: out.xd_m_s[1],
                remote_x1_m: x_remote[0],
                remote_x2_m: x_remote[1],
                remote_seq: remote_seq.map_or(-1, |s| s as i64),
                tau1_nm: out.tau_nm[0],
                tau2_nm: out.tau_nm[1],
                ahat1: state.a_hat()[0],
                ahat2: state.a_hat()[1],
                fh1_n: out.f_h_n[0],
                fh2_n: out.f_h_n[1],
                lateness_us: lateness_ns as f64 * 1e-3,
            });
        }
        if i == sc.steps {
            break;
        }
        lateness_us.push(lateness_ns as f64 * 1e-3);
        if lateness_ns > LATE_THRESHOLD_NS {
            late_ticks += 1;
        }
        saturated_ticks += arm.saturates(&state, x_remote) as u64;
        state = if damp && link == LinkState::Lost {
            arm.step_decoupled(t, &state, sc.dt_s)
        } else {
            arm.step(t, &state, sc.dt_s, |_| x_remote)
        };
    }

    let ticks = lateness_us.len() as u64;
    let report = ArmReport {
        side: side.name().to_string(),
        completed: reason.is_none(),
        reason: reason.clone(),
        epoch_unix_ns: epoch,
        timing: Timing {
            ticks,
            late_ticks,
            lateness_us: spread(&mut lateness_us),
        },
        inbox: inbox.lock().expect("inbox lock").report(),
        published,
        send_overflow,
        cpu_time_s: crate::stats::cpu_time_s(),
        link: monitor.stats(sc.duration_s.min(ticks as f64 * sc.dt_s)),
        saturated_ticks,
    };
    write_rows(&args.out.join(format!("{}.csv", side.name())), &rows)?;
    write_report(&args.out.join(format!("{}.json", side.name())), &report)?;
    tracing::info!(
        "{side}: {} ticks, {} late, lateness p50 {:.1} us p99 {:.1} us max {:.1} us; accepted {} samples, rejected {:?}",
        report.timing.ticks,
        report.timing.late_ticks,
        report.timing.lateness_us.p50,
        report.timing.lateness_us.p99,
        report.timing.lateness_us.max,
        report.inbox.accepted,
        report.inbox.rejected
    );
    if let Some(r) = reason {
        bail!(r);
    }
    Ok(())
}

/// Write an arm's rows.
pub fn write_rows(path: &Path, rows: &[ArmRow]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Read an arm's rows back.
pub fn read_rows(path: &Path) -> Result<Vec<ArmRow>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("opening {}", path.display()))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| row.with_context(|| format!("{}: row {}", path.display(), i + 2)))
        .collect()
}

/// Write a JSON report atomically.
pub fn write_report(path: &Path, value: &impl Serialize) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Read a JSON report.
pub fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}
