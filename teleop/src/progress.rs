//! A live view of a distributed run on a terminal: sim time against duration, the current
//! `|x_m - x_s|` and the state of the link, read from the run's own Zenoh topics by a fourth,
//! passive session. When stdout is not a terminal nothing is drawn and logs stay plain.

use common::Vec2;
use indicatif::{ProgressBar, ProgressStyle};
use net::session::Keys;
use net::wire::{decode, StateMsg};
use std::io::IsTerminal;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Default)]
struct Live {
    x_m: Option<Vec2>,
    x_s: Option<Vec2>,
    t_s: f64,
    last_delayed: Option<Instant>,
}

/// The live view; dropping it clears the bar.
pub struct Progress {
    bar: ProgressBar,
    live: Arc<Mutex<Live>>,
    /// The link in a line, shown beside its state.
    link: String,
    _session: zenoh::Session,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Progress {
    /// Start watching `session` on `endpoint` (in secure mode as the `observer`), if stdout
    /// is a terminal.
    pub fn start(
        endpoint: &str,
        tls: Option<&std::path::Path>,
        session: &str,
        duration_s: f64,
        link: &str,
    ) -> Option<Progress> {
        if !std::io::stdout().is_terminal() {
            return None;
        }
        let args = net::session::ZenohArgs {
            connect: vec![endpoint.to_string()],
            tls: tls.map(|p| p.to_path_buf()),
            ..Default::default()
        };
        let config = args
            .config(net::secure::Identity::Observer, &[], &[])
            .ok()?;
        let z = zenoh::open(config).wait().ok()?;
        let keys = Keys::new(session).ok()?;
        let live = Arc::new(Mutex::new(Live::default()));
        let mut subs = Vec::new();
        for (key, which) in [
            (keys.state(common::Side::Master), 0),
            (keys.state(common::Side::Slave), 1),
            (keys.delayed(common::Side::Master), 2),
            (keys.delayed(common::Side::Slave), 2),
        ] {
            let live = live.clone();
            let sub = z
                .declare_subscriber(key)
                .callback(move |sample| {
                    let Ok(mut l) = live.lock() else { return };
                    if which == 2 {
                        l.last_delayed = Some(Instant::now());
                        return;
                    }
                    let Ok(m) = decode::<StateMsg>(&sample.payload().to_bytes()) else {
                        return;
                    };
                    let x = Vec2::new(m.x_m[0], m.x_m[1]);
                    if which == 0 {
                        l.x_m = Some(x);
                        l.t_s = m.t_send_s;
                    } else {
                        l.x_s = Some(x);
                    }
                })
                .wait()
                .ok()?;
            subs.push(sub);
        }
        let bar = ProgressBar::new((duration_s * 1000.0).round() as u64);
        bar.set_style(
            ProgressStyle::with_template("{bar:40.cyan/blue} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Some(Progress {
            bar,
            live,
            link: link.to_string(),
            _session: z,
            _subs: subs,
        })
    }

    /// Redraw from the latest samples.
    pub fn tick(&self, duration_s: f64) {
        let Ok(l) = self.live.lock() else { return };
        let e = match (l.x_m, l.x_s) {
            (Some(m), Some(s)) => format!("|e| {:6.1} mm", (m - s).norm() * 1e3),
            _ => "|e|    ... ".to_string(),
        };
        let link = match l.last_delayed {
            None => "link: waiting for the first delayed sample",
            Some(t) if t.elapsed() > Duration::from_millis(200) => "link: SILENT",
            Some(_) => "link: up",
        };
        self.bar.set_position((l.t_s * 1000.0) as u64);
        self.bar.set_message(format!(
            "t {:5.1} / {:.1} s  {e}  {link} ({})",
            l.t_s, duration_s, self.link
        ));
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
