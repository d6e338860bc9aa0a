//! The channel emulator: the relay between master and slave that applies the channel as
//! samples pass. It subscribes to both arms' state topics, decides each sample's fate with the
//! scenario's channel model (`common::channel`, the one the offline sampled model runs: delay
//! profile, loss, jitter, reorder rule, outages, counter-based randomness), and relays each
//! delivered sample on the matching `.../delayed` topic as a `DeliveryMsg` stamped with its
//! due time. The receiving arm uses it from its first tick at or after that time.
//!
//! Real time: a sample is published `--relay-lead-s` (default 0.25 s) ahead of its due
//! instant, so it is in the arm's inbox before the tick that uses it; a sample that still
//! arrives after that tick is counted late by the arm and used at the next one. Lockstep: every sample is relayed at once, followed by each arm's
//! grant (how far it may run); see `net::clock`.
//!
//! - `relay`: the shared state, the per-stream models and the checks on arrival;
//! - `session`: one session served, in its phases (recording, start, relay, finish);
//! - `schedule`: the scheduler threads (real time and lockstep);
//! - `report`: `channel.csv` (one row per sample, streamed) and `channel.json`;
//! - `record`: the recording thread, `run.mcap` and the live view (`--live ADDR`), with the
//!   arms' telemetry (their logged rows and log lines) and every sample's fate.
//!
//! It also runs the coordinated start (see `net::start`) and stops when both arms are gone.

pub mod record;
pub mod relay;
pub mod report;
pub mod schedule;
pub mod session;

use anyhow::Result;
use net::clock::SystemClock;
use net::node::{EmulatorArgs, StopFlag};
use net::secure::Identity;
use net::session::DEFAULT_ENDPOINT;
use std::sync::Arc;

/// Run the emulator until both arms of every session it serves are gone (or a signal, or the
/// safety deadline).
pub fn run(args: EmulatorArgs) -> Result<()> {
    let loaded = args.node.scenario.load()?;
    args.check()?;
    let sessions = args.session_dirs()?;
    if sessions.len() > 1 && args.live.is_some() {
        return Err(runfolder::exit::BadInput(
            "--live serves one session; it cannot be combined with several --sessions".into(),
        )
        .into());
    }
    let stop = StopFlag::install()?;
    let clock = Arc::new(SystemClock::new(args.node.sleep));
    // The live view first: an address that cannot be bound is bad input, before any waiting.
    let (live, forward) = live_view(&args, &loaded)?;
    let mut config = args
        .node
        .zenoh
        .config(Identity::ChannelEmulator, &[], &[DEFAULT_ENDPOINT])?;
    if let (Some(_), Some(r)) = (&args.node.zenoh.tls, args.node.ros2(&loaded.scenario)?) {
        // The arms' ROS 2 nodes come through here too: their rules join the emulator's.
        let mut acl = net::secure::acl(Identity::ChannelEmulator);
        let scope = net::ros2::secure::Ros2Scope::of(&loaded.scenario, &r);
        net::ros2::secure::add_to_emulator(&mut acl, &scope);
        config
            .insert_json5("access_control", &acl.to_string())
            .map_err(|e| anyhow::anyhow!("ROS 2 access control: {e}"))?;
    }
    let session = net::session::open(config)?;
    let input_counts = live.as_ref().and_then(|l| l.inputs.clone());
    if let (Some(rx), Some((name, _))) = (forward, sessions.first()) {
        forward_inputs(&session, name, rx)?;
    }
    let result = match sessions.as_slice() {
        [(name, out)] => session::serve(
            &session::Served {
                args: &args,
                loaded: &loaded,
                name,
                out,
                zenoh: &session,
                clock: &clock,
                stop: &stop,
            },
            live,
        ),
        _ => {
            tracing::info!(
                "channel-emulator: serving {} sessions: {}",
                sessions.len(),
                sessions
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            // One thread per session; each runs its own start, schedulers and files.
            std::thread::scope(|scope| {
                let handles: Vec<_> = sessions
                    .iter()
                    .map(|(name, out)| {
                        let (args, loaded, session, clock, stop) =
                            (&args, &loaded, &session, &clock, &stop);
                        let h = std::thread::Builder::new()
                            .name(format!("session {name}"))
                            .spawn_scoped(scope, move || {
                                let cx = session::Served {
                                    args,
                                    loaded,
                                    name,
                                    out,
                                    zenoh: session,
                                    clock,
                                    stop,
                                };
                                session::serve(&cx, None)
                            });
                        (name, h)
                    })
                    .collect();
                let mut failed = Vec::new();
                for (name, h) in handles {
                    match h.map_err(anyhow::Error::from).and_then(|h| {
                        h.join()
                            .map_err(|_| anyhow::anyhow!("its thread panicked"))
                            .and_then(|r| r)
                    }) {
                        Ok(()) => {}
                        Err(e) => failed.push(format!("{name}: {e:#}")),
                    }
                }
                if failed.is_empty() {
                    Ok(())
                } else {
                    Err(anyhow::anyhow!(
                        "channel-emulator: {} of {} sessions failed: {}",
                        failed.len(),
                        sessions.len(),
                        failed.join("; ")
                    ))
                }
            })
        }
    };
    net::session::close_within(session, net::session::CLOSE_WITHIN);
    if let (Some(counts), Some((_, out))) = (input_counts, sessions.first()) {
        let counts = counts.lock().map(|c| c.clone()).unwrap_or_default();
        tracing::info!(
            "channel-emulator: operator inputs from the live view: {} taken, refused {:?}",
            counts.accepted,
            counts.refused
        );
        runfolder::files::write_json(&out.join("operator_inputs.json"), &counts)?;
    }
    result
}

/// Publish each input the live view took to the master of session `name`.
fn forward_inputs(
    z: &zenoh::Session,
    name: &str,
    rx: std::sync::mpsc::Receiver<common::hand::HandInput>,
) -> Result<()> {
    use zenoh::Wait;
    let key = net::session::Keys::new(name)?.operator();
    let (z, name) = (z.clone(), name.to_string());
    std::thread::Builder::new()
        .name("operator inputs".into())
        .spawn(move || {
            for (seq, input) in rx.into_iter().enumerate() {
                let msg = net::wire::OperatorMsg {
                    session: name.clone(),
                    seq: seq as u64,
                    send_unix_ns: net::clock::unix_now_ns(),
                    input: net::wire::OperatorInput::of(input),
                };
                if let Err(e) = z.put(&key, net::wire::encode(&msg)).wait() {
                    tracing::warn!("channel-emulator: operator input not sent: {e}");
                }
            }
        })?;
    Ok(())
}

/// The live view, if asked for (an address that cannot be bound is bad input, before any
/// waiting), and, when a person drives the master from it, the queue of their inputs.
#[allow(clippy::type_complexity)]
fn live_view(
    args: &EmulatorArgs,
    loaded: &runfolder::scenario::LoadedScenario,
) -> Result<(
    Option<telemetry::Live>,
    Option<std::sync::mpsc::Receiver<common::hand::HandInput>>,
)> {
    // A person drives the master from the live view: its inputs, parsed there, go straight
    // to the master (never through the delayed channel) from a thread of their own.
    let (inputs, forward) = match (&loaded.scenario.hand, &args.live) {
        (common::hand::Hand::Live(_), Some(_)) => {
            let (tx, rx) = std::sync::mpsc::sync_channel::<common::hand::HandInput>(1024);
            let sink: telemetry::live::InputSink = Arc::new(move |input| {
                // A full queue drops the input (the master's own queue counts floods).
                let _ = tx.try_send(input);
            });
            (Some(sink), Some(rx))
        }
        _ => (None, None),
    };
    let live = match &args.live {
        Some(addr) => {
            let l = telemetry::Live::start_with_inputs(addr, inputs)
                .map_err(|e| runfolder::exit::BadInput(e.to_string()))?;
            tracing::info!(
                "channel-emulator: live view on ws://{} (Foxglove: open a connection to it)",
                l.addr()
            );
            Some(l)
        }
        None => None,
    };
    Ok((live, forward))
}
