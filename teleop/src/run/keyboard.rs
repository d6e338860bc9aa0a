//! `teleop run --operator keyboard`: a person drives the master's hand from this terminal.
//! The arrow keys move the target by `operator.step_m` a press (holding a key repeats at the
//! terminal's rate: about 30 presses a second, 0.3 m/s at the default 1 cm), space puts it back
//! at the start, `q` ends the session: every program's last tick is announced ahead of time
//! (more than the round trip, so that what the channel decided before is due by then) and the
//! run ends there with a complete folder.
//!
//! The terminal is put in non-canonical, no-echo mode (signals kept: Ctrl-C still stops the
//! run) and given back as it was when the keyboard is dropped, and by a panic hook if
//! anything panics. Written with `termios` directly: a key-reading crate would have to give a
//! read with a timeout, so that the reader notices the run's end; the few escape sequences
//! of the arrow keys are all this needs.

use anyhow::{Context, Result};
use common::hand::HandConfig;
use common::Vec2;
use net::wire::{decode, encode, EndMsg, OperatorInput, OperatorMsg, StartMsg};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use zenoh::Wait;

/// What the keyboard needs to know of the run.
#[derive(Debug, Clone)]
pub struct KeyboardSetup {
    /// The hand's limits (start and step).
    pub hand: HandConfig,
    /// The bound of the channel's round trip, s.
    pub round_trip_s: f64,
    /// The tick, s.
    pub dt_s: f64,
    /// The run's last tick.
    pub steps: u64,
}

/// The terminal as it was, to give back.
static SAVED: OnceLock<Mutex<Option<libc::termios>>> = OnceLock::new();

fn restore_terminal() {
    if let Some(Ok(mut saved)) = SAVED.get().map(|m| m.lock()) {
        if let Some(t) = saved.take() {
            // SAFETY: `t` is a termios read from this descriptor by `tcgetattr`.
            unsafe { libc::tcsetattr(libc::STDIN_FILENO, libc::TCSANOW, &t) };
        }
    }
}

/// Non-canonical, no echo, reads that return after 0.1 s with or without a key.
fn raw_terminal() -> Result<()> {
    // SAFETY: a zeroed termios is a valid buffer for `tcgetattr` to fill.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: standard input is open for the life of the process.
    if unsafe { libc::tcgetattr(libc::STDIN_FILENO, &mut t) } != 0 {
        anyhow::bail!("--operator keyboard: cannot read the terminal's settings");
    }
    *SAVED
        .get_or_init(|| Mutex::new(None))
        .lock()
        .expect("terminal lock") = Some(t);
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore_terminal();
        previous(info);
    }));
    let mut raw = t;
    raw.c_lflag &= !(libc::ICANON | libc::ECHO);
    raw.c_cc[libc::VMIN] = 0;
    raw.c_cc[libc::VTIME] = 1;
    // SAFETY: `raw` is the terminal's own settings with two flags and two fields changed.
    if unsafe { libc::tcsetattr(libc::STDIN_FILENO, libc::TCSANOW, &raw) } != 0 {
        anyhow::bail!("--operator keyboard: cannot set the terminal's mode");
    }
    Ok(())
}

/// A key that does something.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Key {
    Move(Vec2),
    Recenter,
    End,
}

/// The keys in `bytes` (escape sequences of the arrows, space, `q`); others are ignored.
fn parse_keys(bytes: &[u8], step_m: f64) -> Vec<Key> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            0x1b if bytes.get(i + 1) == Some(&b'[') && i + 2 < bytes.len() => {
                let d = match bytes[i + 2] {
                    b'A' => Some(Vec2::new(0.0, step_m)),
                    b'B' => Some(Vec2::new(0.0, -step_m)),
                    b'C' => Some(Vec2::new(step_m, 0.0)),
                    b'D' => Some(Vec2::new(-step_m, 0.0)),
                    _ => None,
                };
                out.extend(d.map(Key::Move));
                i += 3;
                continue;
            }
            b' ' => out.push(Key::Recenter),
            b'q' | b'Q' => out.push(Key::End),
            _ => {}
        }
        i += 1;
    }
    out
}

/// The keyboard, reading until dropped.
pub struct Keyboard {
    done: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Keyboard {
    /// Read this terminal's keys for `session` through the emulator at `endpoint`.
    pub fn start(endpoint: &str, session: &str, setup: KeyboardSetup) -> Result<Keyboard> {
        let args = net::session::ZenohArgs {
            connect: vec![endpoint.to_string()],
            ..Default::default()
        };
        let z = zenoh::open(args.config(net::secure::Identity::Observer, &[], &[])?)
            .wait()
            .map_err(|e| anyhow::anyhow!("--operator keyboard: {e}"))?;
        let keys = net::session::Keys::new(session)?;
        let epoch = Arc::new(AtomicU64::new(0));
        let start_sub = {
            let (epoch, ours) = (epoch.clone(), session.to_string());
            z.declare_subscriber(keys.start())
                .callback(move |s| {
                    if let Ok(m) = decode::<StartMsg>(&s.payload().to_bytes()) {
                        if m.session == ours {
                            epoch.store(m.epoch_unix_ns, Ordering::Release);
                        }
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("--operator keyboard: {e}"))?
        };
        raw_terminal()?;
        let done = Arc::new(AtomicBool::new(false));
        let (stop, session) = (done.clone(), session.to_string());
        let thread = std::thread::Builder::new()
            .name("keyboard".into())
            .spawn(move || {
                let _held = start_sub;
                if let Err(e) = read_keys(&z, &keys, &session, &setup, &epoch, &stop) {
                    eprint!("\r\nkeyboard: {e:#}\r\n");
                }
            })
            .context("starting the keyboard thread")?;
        Ok(Keyboard {
            done,
            thread: Some(thread),
        })
    }
}

impl Drop for Keyboard {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        restore_terminal();
    }
}

fn read_keys(
    z: &zenoh::Session,
    keys: &net::session::Keys,
    session: &str,
    setup: &KeyboardSetup,
    epoch: &AtomicU64,
    done: &AtomicBool,
) -> Result<()> {
    let start = setup.hand.start_m;
    let mut target = start;
    let mut seq = 0u64;
    let mut ended = false;
    let mut buf = [0u8; 64];
    let mut stdin = std::io::stdin();
    let say = |text: String| {
        let mut err = std::io::stderr();
        let _ = write!(err, "\r\x1b[2K{text}");
        let _ = err.flush();
    };
    say(format!(
        "keyboard: target [{:.3}, {:.3}] m; arrows move it {} mm, space re-centres, q ends",
        target[0],
        target[1],
        setup.hand.step_m * 1e3
    ));
    while !done.load(Ordering::Acquire) {
        let n = stdin.read(&mut buf).unwrap_or(0);
        for key in parse_keys(&buf[..n], setup.hand.step_m) {
            let input = match key {
                Key::Move(d) => {
                    target += d;
                    OperatorInput::Target([target[0], target[1]])
                }
                Key::Recenter => {
                    target = start;
                    OperatorInput::Recenter
                }
                Key::End if !ended => {
                    ended = true;
                    let t0 = epoch.load(Ordering::Acquire);
                    let now_s = if t0 == 0 {
                        0.0
                    } else {
                        net::clock::unix_now_ns().saturating_sub(t0) as f64 * 1e-9
                    };
                    let last = (((now_s + setup.round_trip_s + 0.5) / setup.dt_s).ceil() as u64)
                        .min(setup.steps);
                    let end = EndMsg {
                        session: session.to_string(),
                        last_tick: last,
                    };
                    z.put(keys.end(), encode(&end))
                        .wait()
                        .map_err(|e| anyhow::anyhow!("announcing the end: {e}"))?;
                    say(format!(
                        "keyboard: q: the session ends at t = {:.3} s\r\n",
                        last as f64 * setup.dt_s
                    ));
                    continue;
                }
                Key::End => continue,
            };
            seq += 1;
            let msg = OperatorMsg {
                session: session.to_string(),
                seq,
                send_unix_ns: net::clock::unix_now_ns(),
                input,
            };
            z.put(keys.operator(), encode(&msg))
                .wait()
                .map_err(|e| anyhow::anyhow!("publishing an input: {e}"))?;
            if !ended {
                say(format!(
                    "keyboard: target [{:.3}, {:.3}] m",
                    target[0], target[1]
                ));
            }
        }
    }
    say("\r\n".to_string());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrows_space_and_q_are_read_from_their_bytes() {
        let k = parse_keys(b"\x1b[A\x1b[Dx \x1b[Zq", 0.01);
        assert_eq!(
            k,
            vec![
                Key::Move(Vec2::new(0.0, 0.01)),
                Key::Move(Vec2::new(-0.01, 0.0)),
                Key::Recenter,
                Key::End
            ]
        );
        assert_eq!(parse_keys(b"\x1b[", 0.01), vec![]);
    }
}
