//! `stability` of every `summary.json`: the sweep's empirical verdict on the run, and the
//! analytic conditions that apply to its law.
//!
//! Empirical (the sweep's test, streamed): the run stayed finite, and either the arms are at
//! rest over the last 5 s (peak speed below [`AT_REST_M_S`]) or the peak speed of the last 5 s
//! is not above the peak of the 5 s before and below [`MAX_SPEED_M_S`].
//!
//! Analytic, by law:
//! - `paper`: (11), `2 Bm Bs > Km Ks (Tm_bar^2 + Ts_bar^2)` (and the weaker form step (20) of
//!   the proof needs).
//! - `nuno-pd`: the PD-like law of Nuño, Basañez, Ortega and Spong (IJRR 28(7), 2009) is
//!   stable under variable delays whose rate is bounded, `dT/dt <= delta < 1`, for damping
//!   large enough against the delays. The text of their inequality was not available to this
//!   project to quote, so the check here is the one that follows in the paper's own Lyapunov
//!   framework (the one (11) comes from): the delayed velocity term `d x_j'(t - T_j)` is split
//!   by Young's inequality and paid for by a Lyapunov-Krasovskii term
//!   `d / (2 (1 - delta_j)) integral_{t - T_j}^t |x_j'|^2`, which leaves each side the damping
//!   `B_i = b_i + d/2 - d / (2 (1 - delta_i))` (`delta_i` the rate bound of the delay of the
//!   velocity side `i` receives); the position part is then (11) with those dampings:
//!   `B_m > 0`, `B_s > 0` and `2 B_m B_s > Km Ks (Tm_bar^2 + Ts_bar^2)`. With a constant delay
//!   the velocity term costs nothing (`B_i = b_i`). A channel with jitter or a per-packet
//!   replay has no rate bound: the condition does not apply.
//! - `wave` and `tdpa`: none is needed for their passive part (stated in `note`).

use crate::coupling::CouplingLaw;
use crate::metrics::StabilityCondition;
use crate::scenario::Scenario;
use crate::trajectory::TrajectoryRow;
use serde::{Deserialize, Serialize};

/// Below this peak speed over the last 5 s the arms are at rest, m/s.
pub const AT_REST_M_S: f64 = 1e-3;
/// Above this peak speed over the last 5 s a run is not stable, m/s.
pub const MAX_SPEED_M_S: f64 = 1.0;

/// The empirical verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Empirical {
    /// Every logged state was finite.
    pub finite: bool,
    /// Peak speed (either arm) over the last 5 s, m/s.
    pub peak_speed_last5s_m_s: f64,
    /// That peak over the peak of the 5 s before; null when the arms were at rest before and
    /// move in the last 5 s (growth without bound: JSON has no infinity).
    pub speed_growth: Option<f64>,
    /// The peak is below [`MAX_SPEED_M_S`].
    pub below_speed_bound: bool,
    /// Finite, and at rest or not growing and below the bound.
    pub stable: bool,
}

/// One analytic condition, `lhs > rhs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Condition {
    /// What it is and where it comes from.
    pub name: String,
    /// Left-hand side.
    pub lhs: f64,
    /// Right-hand side.
    pub rhs: f64,
    /// `lhs > rhs`.
    pub holds: bool,
}

/// The analytic side: the conditions of the run's law, or why there are none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analytic {
    /// The law.
    pub law: String,
    /// Its sufficient conditions, evaluated with the run's gains and delay bounds.
    pub conditions: Vec<Condition>,
    /// Why none is needed, or why the ones above do not apply.
    pub note: Option<String>,
}

/// `stability` of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stability {
    /// What the arms do after the last input: at rest, settling, sustained, growing or too
    /// short to tell (`super::motion`). The verdict reports and comparisons use.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<super::motion::Motion>,
    /// The old 5 s envelope test (kept for the record: it cannot tell a slow settle from a
    /// limit cycle).
    pub empirical: Empirical,
    /// The conditions of its law.
    pub analytic: Analytic,
}

/// The peak speed of each window, as the rows come.
#[derive(Debug, Clone, Copy)]
pub struct SpeedEnvelope {
    last_from_s: f64,
    before_from_s: f64,
    last: f64,
    before: f64,
    finite: bool,
}

impl SpeedEnvelope {
    /// The windows of a run of `duration_s`: the last 5 s, and the 5 s before.
    pub fn new(duration_s: f64) -> SpeedEnvelope {
        let w = super::LAST_WINDOW_S;
        SpeedEnvelope {
            last_from_s: duration_s - w,
            before_from_s: duration_s - 2.0 * w,
            last: 0.0,
            before: 0.0,
            finite: true,
        }
    }

    /// A row.
    pub fn push(&mut self, r: &TrajectoryRow) {
        let v = r.v_m.norm().max(r.v_s.norm());
        self.finite &= v.is_finite() && r.x_m.iter().chain(r.x_s.iter()).all(|x| x.is_finite());
        // The windows of `metrics::peak_speed_m_s` (the sweep's): closed, to rounding.
        if r.t_s >= self.last_from_s - 1e-9 {
            self.last = self.last.max(v);
        }
        if r.t_s >= self.before_from_s - 1e-9 && r.t_s <= self.last_from_s + 1e-9 {
            self.before = self.before.max(v);
        }
    }

    /// The verdict.
    pub fn verdict(&self) -> Empirical {
        let growth = match (self.before > 0.0, self.last > 0.0) {
            (true, _) => self.last / self.before,
            (false, true) => f64::INFINITY,
            (false, false) => 0.0,
        };
        let below = self.last <= MAX_SPEED_M_S;
        Empirical {
            finite: self.finite,
            peak_speed_last5s_m_s: self.last,
            speed_growth: growth.is_finite().then_some(growth),
            below_speed_bound: below,
            stable: self.finite && (self.last < AT_REST_M_S || (growth <= 1.0 && below)),
        }
    }
}

/// The analytic conditions of `sc`'s law.
pub fn analytic(sc: &Scenario) -> Analytic {
    let c = StabilityCondition::of(sc);
    let law = sc.coupling;
    let paper = |name: &str, c: &StabilityCondition| {
        vec![
            Condition {
                name: format!("{name}: 2 Bm Bs > Km Ks (Tm_bar^2 + Ts_bar^2)"),
                lhs: c.lhs,
                rhs: c.rhs,
                holds: c.holds,
            },
            Condition {
                name: format!("{name}, the weaker form step (20) of the proof needs: 4 Bm Bs > Km Ks (Tm_bar + Ts_bar)^2"),
                lhs: c.weak_lhs,
                rhs: c.weak_rhs,
                holds: c.weak_holds,
            },
        ]
    };
    let (conditions, note) = match law {
        CouplingLaw::Paper => (paper("(11)", &c), None),
        CouplingLaw::NunoPd {
            velocity_gain_n_s_m: d,
        } => nuno(sc, &c, d),
        CouplingLaw::Wave { .. } => (
            Vec::new(),
            Some("the wave channel is passive for any delay, loss or jitter (each receiver lets out no more wave energy than it received: the discrete form of Lozano, Chopra and Spong's sqrt(1 - dT/dt)), and the wave transform keeps each port lossless, so the channel needs no condition; the drift correction rides in the waves as the slave's port flow r = x_s' + lambda e, so the slave's mechanical power F . x_s' differs from the wave port's F . r by lambda F . e, which no condition here covers: judged empirically (and the port observers, which count F . x', may go negative)".into()),
        ),
        CouplingLaw::Tdpa { .. } => (
            Vec::new(),
            Some("none needed: the passivity controller keeps each port's observed energy (the other port's input energy, delayed, minus its own output) non-negative at every tick, so the network of controllers and channel is passive for any delay (Ryu and Hannaford; Ryu, Artigas and Preusche for a delayed channel)".into()),
        ),
    };
    Analytic {
        law: law.name().to_string(),
        conditions,
        note,
    }
}

/// Nuño et al.'s PD-like law: the dampings left once the delayed velocity term is paid for,
/// then (11) with them (see the module docs).
fn nuno(sc: &Scenario, c: &StabilityCondition, d: f64) -> (Vec<Condition>, Option<String>) {
    let jitter = [&sc.channel.master_to_slave, &sc.channel.slave_to_master]
        .iter()
        .any(|dir| dir.jitter_s > 0.0);
    // The master uses the slave's velocity through Ts, the slave the master's through Tm.
    let (Some(rate_m), Some(rate_s)) = (sc.tm.rate_bound(), sc.ts.rate_bound()) else {
        return (
            Vec::new(),
            Some("a per-packet delay replay has no bound on dT/dt: Nuño et al.'s condition does not apply".into()),
        );
    };
    if jitter {
        return (
            Vec::new(),
            Some("jitter gives dT/dt no bound (successive samples may swap): Nuño et al.'s condition does not apply".into()),
        );
    }
    if rate_m >= 1.0 || rate_s >= 1.0 {
        return (
            Vec::new(),
            Some(format!(
                "dTm/dt up to {rate_m}, dTs/dt up to {rate_s}: the condition needs both below 1"
            )),
        );
    }
    // Side i's damping pays for the velocity term of the side that receives i's velocity:
    // the master's velocity reaches the slave through Tm.
    let b_m = c.bm + d / 2.0 - d / (2.0 * (1.0 - rate_m));
    let b_s = c.bs + d / 2.0 - d / (2.0 * (1.0 - rate_s));
    let rhs = c.km * c.ks * (c.tm_bar_s.powi(2) + c.ts_bar_s.powi(2));
    let conditions = vec![
        Condition {
            name: format!("nuno-pd: the master's damping left, Bm + d/2 - d/(2 (1 - dTm/dt_max)) > 0 (dTm/dt <= {rate_m})"),
            lhs: b_m,
            rhs: 0.0,
            holds: b_m > 0.0,
        },
        Condition {
            name: format!("nuno-pd: the slave's damping left, Bs + d/2 - d/(2 (1 - dTs/dt_max)) > 0 (dTs/dt <= {rate_s})"),
            lhs: b_s,
            rhs: 0.0,
            holds: b_s > 0.0,
        },
        Condition {
            name: "nuno-pd: (11) with those dampings, 2 Bm' Bs' > Km Ks (Tm_bar^2 + Ts_bar^2)".into(),
            lhs: 2.0 * b_m * b_s,
            rhs,
            holds: b_m > 0.0 && b_s > 0.0 && 2.0 * b_m * b_s > rhs,
        },
    ];
    (conditions, None)
}

/// The verdict of a run whose rows are all in memory (the sweep's).
pub fn empirical_of(rows: &[TrajectoryRow], duration_s: f64) -> Empirical {
    let mut e = SpeedEnvelope::new(duration_s);
    for r in rows {
        e.push(r);
    }
    e.verdict()
}
