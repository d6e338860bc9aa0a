//! `stability.motion` of `summary.json`: what the arms physically do once the last input has
//! ended, the verdict `teleop compare`, the sweep and every summary use. The sweep's old test
//! (`stability.empirical`: the peak speed of the last 5 s against the 5 s before) cannot tell a
//! slow settle from a limit cycle: a wave law creeping in at 5 mm/s failed it, a TDPA pair
//! swinging at 0.4 m/s passed it.
//!
//! The quiet part of the run (from [`quiet_from_s`] to the end) is cut into windows as long as
//! the link needs (twice its round-trip bound, at least [`MIN_WINDOW_S`]), laid back from the
//! run's end. In each window: the RMS of the arms' speed (the larger of the two at each row),
//! the peak speed, and the evidence in joules, the arms' kinetic energy `q'^T M(q) q' / 2` plus
//! the coupling springs' `Km |x_s(t - Ts) - x_m|^2 / 2 + Ks |x_m(t - Tm) - x_s|^2 / 2` (not for
//! `wave`, whose local controllers hold no spring), its mean and its swing. The envelope's
//! decay rate `sigma` is the least-squares slope of `-ln(RMS speed)` over the windows' centres.
//!
//! - `at-rest`: the last window's peak speed is below [`super::stability::AT_REST_M_S`];
//! - `settling`: `sigma >= MIN_RATE_1_S` (a half-life of two minutes or less), and at that rate
//!   the last window's peak speed reaches rest within [`SETTLE_HORIZON`] times the span of the
//!   windows (an arm whirling at 8 m/s that loses 1 % a second is not settling), with `sigma`;
//! - `growing`: a state that turned non-finite, or `sigma <= -MIN_RATE_1_S`;
//! - `sustained`: neither: a limit cycle, with its amplitude (half the peak-to-peak swing of the
//!   slave's more moving coordinate in the last window) and period (from that coordinate's
//!   velocity sign changes);
//! - `too-short`: fewer than [`MIN_WINDOWS`] windows fit after the input ended and the arms
//!   are not at rest: the run cannot say, and a comparison must not average it in.
//!
//! Streamed with the other figures, rows in time order, memory independent of the run.

use super::stability::AT_REST_M_S;
use crate::arm::ArmParams;
use crate::scenario::Scenario;
use crate::trajectory::TrajectoryRow;
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// The shortest window, s.
pub const MIN_WINDOW_S: f64 = 5.0;
/// Windows needed after the input ends for a verdict.
pub const MIN_WINDOWS: usize = 3;
/// The envelope rate that counts as settling (or, negative, as growing), 1/s: ln 2 / 120 s.
pub const MIN_RATE_1_S: f64 = std::f64::consts::LN_2 / 120.0;
/// A settling run reaches rest (its last peak decayed to [`AT_REST_M_S`] at its rate) within
/// this many times the span of its windows.
pub const SETTLE_HORIZON: f64 = 10.0;

/// What the arms do after the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionClass {
    /// Still.
    AtRest,
    /// Coming to rest at `decay_rate_1_s`.
    Settling,
    /// A limit cycle of `amplitude_m` and `period_s`.
    Sustained,
    /// Moving ever faster, or no longer finite.
    Growing,
    /// Too little of the run after the input to tell.
    TooShort,
}

impl MotionClass {
    /// The name in summaries and tables.
    pub fn name(self) -> &'static str {
        match self {
            MotionClass::AtRest => "at-rest",
            MotionClass::Settling => "settling",
            MotionClass::Sustained => "sustained",
            MotionClass::Growing => "growing",
            MotionClass::TooShort => "too-short",
        }
    }

    /// At rest or settling: what "stable" means in a report.
    pub fn is_stable(self) -> bool {
        matches!(self, MotionClass::AtRest | MotionClass::Settling)
    }
}

/// One window's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Its start, s.
    pub from_s: f64,
    /// RMS of the larger arm speed, m/s.
    pub rms_speed_m_s: f64,
    /// Peak of the larger arm speed, m/s.
    pub peak_speed_m_s: f64,
    /// Mean kinetic plus coupling-spring energy, J.
    pub mean_energy_j: f64,
    /// Largest minus smallest of that energy, J.
    pub energy_swing_j: f64,
}

/// `stability.motion`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// The class.
    pub class: MotionClass,
    /// When the last input ended, s (`None`: it never ends, the class is `too-short`).
    pub quiet_from_s: Option<f64>,
    /// The windows' length, s.
    pub window_s: f64,
    /// The windows, in time order.
    pub windows: Vec<Window>,
    /// `sigma`, 1/s (positive: decaying); `None` with fewer than two moving windows.
    pub decay_rate_1_s: Option<f64>,
    /// A sustained oscillation's amplitude, m.
    pub amplitude_m: Option<f64>,
    /// A sustained oscillation's period, s.
    pub period_s: Option<f64>,
}

/// When the last input of `sc` ends, s: the operator's force window, the last push on the
/// slave, the last target of a recorded session; 0 for a still hand; `None` for a target that
/// keeps moving or a live person (who may move at any time).
pub fn quiet_from_s(sc: &Scenario) -> Option<f64> {
    let model = super::task::last_input_s(sc)?;
    match &sc.hand {
        crate::hand::Hand::Model => Some(model),
        crate::hand::Hand::Live(_) => None,
        crate::hand::Hand::Recorded(targets) => Some(
            targets
                .last()
                .map_or(model, |(tick, _)| model.max(sc.t_s(*tick))),
        ),
    }
}

/// The window length of `sc`'s link, s.
pub fn window_s(sc: &Scenario) -> f64 {
    (2.0 * sc.round_trip_bound_s()).max(MIN_WINDOW_S)
}

/// The shortest run of `sc` that gets a verdict: the last input, then [`MIN_WINDOWS`] windows
/// (and one more, so the windows do not start on the input's tail), s.
pub fn min_duration_s(sc: &Scenario) -> Option<f64> {
    quiet_from_s(sc).map(|t| t + (MIN_WINDOWS + 1) as f64 * window_s(sc))
}

/// One coordinate's swing in the last window.
#[derive(Debug, Clone, Copy)]
struct Swing {
    lo: f64,
    hi: f64,
    changes: usize,
    sign: f64,
    first_s: f64,
    last_s: f64,
}

impl Swing {
    const EMPTY: Swing = Swing {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
        changes: 0,
        sign: 0.0,
        first_s: 0.0,
        last_s: 0.0,
    };
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    sum_v2: f64,
    peak: f64,
    sum_e: f64,
    e_min: f64,
    e_max: f64,
    n: usize,
}

/// [`Motion`] one row at a time.
#[derive(Debug, Clone)]
pub struct MotionStream {
    quiet_from_s: Option<f64>,
    window_s: f64,
    first_s: f64,
    windows: Vec<Acc>,
    finite: bool,
    arms: [ArmParams; 2],
    springs: Option<[f64; 2]>,
    /// In the last window, per coordinate of the slave: min, max, velocity sign changes, last
    /// velocity sign, the first and the last change's time.
    range: [Swing; 2],
}

impl MotionStream {
    /// Empty figures for a run of `sc`.
    pub fn new(sc: &Scenario) -> MotionStream {
        let quiet = quiet_from_s(sc);
        let w = window_s(sc);
        let n = quiet.map_or(0, |t0| {
            let span = sc.duration_s - t0;
            // The windows end at the run's end; rounding must not lose one.
            ((span + 1e-9) / w).floor().max(0.0) as usize
        });
        MotionStream {
            quiet_from_s: quiet,
            window_s: w,
            first_s: sc.duration_s - n as f64 * w,
            windows: vec![
                Acc {
                    e_min: f64::INFINITY,
                    e_max: f64::NEG_INFINITY,
                    ..Acc::default()
                };
                n
            ],
            finite: true,
            arms: [sc.master.arm, sc.slave.arm],
            springs: (!matches!(sc.coupling, crate::coupling::CouplingLaw::Wave { .. }))
                .then_some([sc.master.controller.k, sc.slave.controller.k]),
            range: [Swing::EMPTY; 2],
        }
    }

    /// The next logged row.
    pub fn push(&mut self, r: &TrajectoryRow) {
        let v = r.v_m.norm().max(r.v_s.norm());
        self.finite &= v.is_finite() && r.x_m.iter().chain(r.x_s.iter()).all(|x| x.is_finite());
        let n = self.windows.len();
        if n == 0 || r.t_s < self.first_s - 1e-9 {
            return;
        }
        let k = (((r.t_s - self.first_s) / self.window_s).floor().max(0.0) as usize).min(n - 1);
        let e = self.energy_j(r);
        let a = &mut self.windows[k];
        a.sum_v2 += v * v;
        a.peak = a.peak.max(v);
        if e.is_finite() {
            a.sum_e += e;
            a.e_min = a.e_min.min(e);
            a.e_max = a.e_max.max(e);
        }
        a.n += 1;
        if k == n - 1 {
            for (i, c) in self.range.iter_mut().enumerate() {
                c.lo = c.lo.min(r.x_s[i]);
                c.hi = c.hi.max(r.x_s[i]);
                let s = r.v_s[i].signum();
                if r.v_s[i] != 0.0 && c.sign != 0.0 && s != c.sign {
                    if c.changes == 0 {
                        c.first_s = r.t_s;
                    }
                    c.changes += 1;
                    c.last_s = r.t_s;
                }
                if r.v_s[i] != 0.0 {
                    c.sign = s;
                }
            }
        }
    }

    /// Kinetic energy of both arms and the coupling springs' energy at a row, J (NaN at a
    /// singular pose, where `q'` is not defined by `x'`).
    fn energy_j(&self, r: &TrajectoryRow) -> f64 {
        let ke = |arm: &ArmParams, x: Vec2, v: Vec2| -> f64 {
            let kin = arm.kinematics();
            let Ok(q) = kin.inverse(x) else {
                return f64::NAN;
            };
            let Some(j_inv) = kin.jacobian(q).try_inverse() else {
                return f64::NAN;
            };
            let qd = j_inv * v;
            0.5 * qd.dot(&(arm.mass_matrix(q) * qd))
        };
        let springs = self.springs.map_or(0.0, |[km, ks]| {
            0.5 * km * (r.x_s_at_master - r.x_m).norm_squared()
                + 0.5 * ks * (r.x_m_at_slave - r.x_s).norm_squared()
        });
        ke(&self.arms[0], r.x_m, r.v_m) + ke(&self.arms[1], r.x_s, r.v_s) + springs
    }

    /// The verdict.
    pub fn finish(&self) -> Motion {
        let windows: Vec<Window> = self
            .windows
            .iter()
            .enumerate()
            .map(|(k, a)| {
                let n = a.n.max(1) as f64;
                Window {
                    from_s: self.first_s + k as f64 * self.window_s,
                    rms_speed_m_s: (a.sum_v2 / n).sqrt(),
                    peak_speed_m_s: a.peak,
                    mean_energy_j: a.sum_e / n,
                    energy_swing_j: if a.e_max >= a.e_min {
                        a.e_max - a.e_min
                    } else {
                        0.0
                    },
                }
            })
            .collect();
        let decay = decay_rate(&windows, self.window_s);
        let last_peak = windows.last().map(|w| w.peak_speed_m_s);
        let class = if !self.finite {
            MotionClass::Growing
        } else if last_peak.is_some_and(|p| p < AT_REST_M_S) {
            MotionClass::AtRest
        } else if windows.len() < MIN_WINDOWS {
            MotionClass::TooShort
        } else {
            let span_s = self.window_s * windows.len() as f64;
            match (decay, last_peak) {
                // Decaying, and fast enough to be at rest within ten times the span watched
                // (an arm whirling at 8 m/s that loses 1 % a second is not settling).
                (Some(s), Some(p))
                    if s >= MIN_RATE_1_S
                        && (p / AT_REST_M_S).ln() / s <= SETTLE_HORIZON * span_s =>
                {
                    MotionClass::Settling
                }
                (Some(s), _) if s <= -MIN_RATE_1_S => MotionClass::Growing,
                _ => MotionClass::Sustained,
            }
        };
        let (amplitude_m, period_s) = if class == MotionClass::Sustained {
            self.oscillation()
        } else {
            (None, None)
        };
        Motion {
            class,
            quiet_from_s: self.quiet_from_s,
            window_s: self.window_s,
            windows,
            decay_rate_1_s: decay,
            amplitude_m,
            period_s,
        }
    }

    /// Amplitude and period of the slave's more moving coordinate in the last window.
    fn oscillation(&self) -> (Option<f64>, Option<f64>) {
        let c = self
            .range
            .iter()
            .copied()
            .filter(|c| c.hi >= c.lo)
            .max_by(|a, b| (a.hi - a.lo).total_cmp(&(b.hi - b.lo)));
        let Some(c) = c else {
            return (None, None);
        };
        // Two sign changes of the velocity a period, between the first and the last.
        let period =
            (c.changes >= 3).then(|| 2.0 * (c.last_s - c.first_s) / (c.changes - 1) as f64);
        (Some(0.5 * (c.hi - c.lo)), period)
    }
}

/// The least-squares slope of `-ln(RMS speed)` over the windows' centres, 1/s, over the
/// windows that move at all; `None` with fewer than two.
fn decay_rate(windows: &[Window], window_s: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = windows
        .iter()
        .filter(|w| w.rms_speed_m_s > 0.0 && w.rms_speed_m_s.is_finite())
        .map(|w| (w.from_s + 0.5 * window_s, -w.rms_speed_m_s.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mt, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mt) * (p.0 - mt)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run of `duration_s` on a 5 ms link whose operator lets go at 10 s.
    fn scenario(duration_s: f64) -> Scenario {
        let sets = [
            format!("run.duration_s={duration_s:?}"),
            "delay.master_to_slave={kind=\"constant\", delay_s=0.005}".into(),
            "delay.slave_to_master={kind=\"constant\", delay_s=0.005}".into(),
        ];
        Scenario::from_toml_str(crate::scenario::PAPER_TOML, &sets).unwrap()
    }

    /// Rows every 10 ms in which the slave's first coordinate moves as `x(t)` about 0.6 m
    /// (velocity its derivative), the master still.
    fn run(sc: &Scenario, x: impl Fn(f64) -> f64, v: impl Fn(f64) -> f64) -> Motion {
        let mut m = MotionStream::new(sc);
        let n = (sc.duration_s / 0.01).round() as u64;
        for i in 0..=n {
            let t = i as f64 * 0.01;
            let r = TrajectoryRow {
                t_s: t,
                x_m: Vec2::new(0.6, 0.3),
                x_s: Vec2::new(0.6 + x(t), 0.3),
                v_s: Vec2::new(v(t), 0.0),
                x_s_at_master: Vec2::new(0.6, 0.3),
                x_m_at_slave: Vec2::new(0.6, 0.3),
                ..TrajectoryRow::default()
            };
            m.push(&r);
        }
        m.finish()
    }

    const W: f64 = 2.0 * std::f64::consts::PI / 1.5; // a 1.5 s period

    #[test]
    fn each_class_is_told_apart_with_its_figures() {
        let sc = scenario(60.0);
        assert_eq!(quiet_from_s(&sc), Some(10.0));
        // Still.
        let m = run(&sc, |_| 0.0, |_| 0.0);
        assert_eq!(m.class, MotionClass::AtRest);
        // A decaying oscillation, e^(-0.05 t): settling, its rate within 5 %.
        let m = run(
            &sc,
            |t| 0.02 * (-0.05 * t).exp() * (W * t).sin(),
            |t| 0.02 * W * (-0.05 * t).exp() * (W * t).cos(),
        );
        assert_eq!(m.class, MotionClass::Settling, "{m:?}");
        let s = m.decay_rate_1_s.unwrap();
        assert!((s - 0.05).abs() < 0.0025, "{s}");
        // A limit cycle of 2 cm at 1.5 s: sustained, amplitude and period within 2 %.
        let m = run(&sc, |t| 0.02 * (W * t).sin(), |t| 0.02 * W * (W * t).cos());
        assert_eq!(m.class, MotionClass::Sustained, "{m:?}");
        assert!((m.amplitude_m.unwrap() - 0.02).abs() < 4e-4, "{m:?}");
        assert!((m.period_s.unwrap() - 1.5).abs() < 0.03, "{m:?}");
        // Growing at e^(0.02 t).
        let m = run(
            &sc,
            |t| 0.01 * (0.02 * t).exp() * (W * t).sin(),
            |t| 0.01 * W * (0.02 * t).exp() * (W * t).cos(),
        );
        assert_eq!(m.class, MotionClass::Growing, "{m:?}");
        // A slow settle, a half-life of 40 s: still settling, not a limit cycle.
        let rate = std::f64::consts::LN_2 / 40.0;
        let m = run(
            &sc,
            |t| 0.02 * (-rate * t).exp() * (W * t).sin(),
            |t| 0.02 * W * (-rate * t).exp() * (W * t).cos(),
        );
        assert_eq!(m.class, MotionClass::Settling, "{m:?}");
        // A fast whirl that decays slowly (0.8 m/s, 1 % a second): not settling, sustained.
        let m = run(
            &sc,
            |t| 0.2 * (-0.01 * t).exp() * (W * t).sin(),
            |t| 0.2 * W * (-0.01 * t).exp() * (W * t).cos(),
        );
        assert_eq!(m.class, MotionClass::Sustained, "{m:?}");
        // Not finite.
        let m = run(&sc, |t| if t > 30.0 { f64::NAN } else { 0.0 }, |_| 0.0);
        assert_eq!(m.class, MotionClass::Growing);
    }

    #[test]
    fn a_run_too_short_for_its_link_says_so() {
        // 20 s with the input ending at 10 s: two 5 s windows fit, three are needed.
        let sc = scenario(20.0);
        let m = run(&sc, |t| 0.02 * (W * t).sin(), |t| 0.02 * W * (W * t).cos());
        assert_eq!(m.class, MotionClass::TooShort);
        assert_eq!(min_duration_s(&sc), Some(10.0 + 4.0 * 5.0));
        // ... unless the arms are at rest.
        assert_eq!(run(&sc, |_| 0.0, |_| 0.0).class, MotionClass::AtRest);
    }
}
