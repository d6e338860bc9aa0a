//! `task` of `summary.json`: the figures `teleop compare` ranks laws by that the rest of the
//! summary does not already hold. After Rodriguez-Seda, Lee and Spong (IEEE T-RO 25(6), 2009):
//! position tracking (`tracking`), force tracking in contact (`contact`); and what their setup
//! could not measure: the position drift, the stiffness the operator feels, the time to rest.
//! A figure that does not apply to the run is `None` (empty in `compare.csv`), never 0.
//!
//! Streamed row by row with the rest of the figures ([`super::MetricsStream`]): memory does not
//! grow with the run.

use crate::environment::Wall;
use crate::operator::Operator;
use crate::scenario::Scenario;
use crate::trajectory::TrajectoryRow;
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// Both arms slower than this count as at rest, m/s.
pub const REST_SPEED_M_S: f64 = 0.01;

/// The closing window over which the drift is averaged, s.
pub const DRIFT_WINDOW_S: f64 = 1.0;

/// The figures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TaskFigures {
    /// `|mean of e = x_m - x_s|` over the last second, m: the steady offset between the arms
    /// (what wave variables are known for), with the oscillation averaged out. Free space only
    /// (against a wall the offset is what pushes).
    pub drift_m: Option<f64>,
    /// The stiffness the operator feels, N/m: the least-squares slope through the wall's
    /// surface of `F_h . n` (the handle pushing the hand back out of the wall) against the
    /// master's depth past the wall's plane, `(p - x_m) . n`, over the rows where the slave is
    /// in the wall and the master past its plane. Compare with the wall's stiffness: a
    /// transparent link displays the wall. Walls only, and only if there was such a row.
    pub displayed_stiffness_n_m: Option<f64>,
    /// When the last input ended: the operator's force window, a push on the slave (0 for a
    /// still target), s. `None` if the input never ends (a target that keeps moving).
    pub last_input_s: Option<f64>,
    /// The time from `last_input_s` until both arms stay slower than 1 cm/s to the end of the
    /// run, s. `None` if they do not come to rest (or the input never ends).
    pub settle_s: Option<f64>,
    /// The master's RMS speed over the input (`t < last_input_s`), m/s: how freely the
    /// operator moves the handle. A coupling stiff or damped enough to hold the master still
    /// tracks its slave perfectly while the hand pushes in vain; `teleop compare --tune`
    /// refuses gains that leave the hand less than `common::compare::MIN_INPUT_SPEED_M_S`.
    #[serde(default)]
    pub input_speed_rms_m_s: Option<f64>,
}

/// [`TaskFigures`] one row at a time.
#[derive(Debug, Clone)]
pub struct TaskStream {
    wall: Option<Wall>,
    last_input_s: Option<f64>,
    drift_from_s: f64,
    drift_sum: Vec2,
    drift_n: usize,
    fd_sum: f64,
    dd_sum: f64,
    v_m_sq_sum: f64,
    input_rows: usize,
    /// The last row at or after `last_input_s` at which an arm was moving.
    moving_at_s: Option<f64>,
    last_t_s: f64,
    rows: usize,
}

impl TaskStream {
    /// Empty figures for a run of `sc`.
    pub fn new(sc: &Scenario) -> TaskStream {
        TaskStream {
            wall: sc.environment.walls().first().copied(),
            last_input_s: last_input_s(sc),
            drift_from_s: sc.duration_s - DRIFT_WINDOW_S,
            drift_sum: Vec2::zeros(),
            drift_n: 0,
            fd_sum: 0.0,
            dd_sum: 0.0,
            v_m_sq_sum: 0.0,
            input_rows: 0,
            moving_at_s: None,
            last_t_s: 0.0,
            rows: 0,
        }
    }

    /// The next logged row.
    pub fn push(&mut self, r: &TrajectoryRow) {
        self.rows += 1;
        self.last_t_s = r.t_s;
        if self.last_input_s.is_none_or(|t0| r.t_s < t0) {
            self.v_m_sq_sum += r.v_m.norm_squared();
            self.input_rows += 1;
        }
        // The row at exactly duration - 1 s is in the window (as the 5 s window's rule).
        if r.t_s >= self.drift_from_s - 1e-9 {
            self.drift_sum += r.x_m - r.x_s;
            self.drift_n += 1;
        }
        if let Some(w) = &self.wall {
            let d_master = w.penetration_m(r.x_m);
            if w.penetration_m(r.x_s) > 0.0 && d_master > 0.0 {
                self.fd_sum += r.f_h.dot(&w.normal) * d_master;
                self.dd_sum += d_master * d_master;
            }
        }
        if let Some(t0) = self.last_input_s {
            let moving = r.v_m.norm() >= REST_SPEED_M_S || r.v_s.norm() >= REST_SPEED_M_S;
            if moving && r.t_s >= t0 {
                self.moving_at_s = Some(r.t_s);
            }
        }
    }

    /// The figures.
    pub fn finish(&self) -> TaskFigures {
        if self.rows == 0 {
            return TaskFigures::default();
        }
        let in_free_space = self.wall.is_none();
        TaskFigures {
            drift_m: (in_free_space && self.drift_n > 0)
                .then(|| (self.drift_sum / self.drift_n as f64).norm()),
            displayed_stiffness_n_m: (self.dd_sum > 0.0).then(|| self.fd_sum / self.dd_sum),
            input_speed_rms_m_s: (self.input_rows > 0)
                .then(|| (self.v_m_sq_sum / self.input_rows as f64).sqrt()),
            last_input_s: self.last_input_s,
            settle_s: self.last_input_s.and_then(|t0| match self.moving_at_s {
                None => Some(0.0),
                // Still moving at the last row: it never came to rest.
                Some(t) if t >= self.last_t_s => None,
                Some(t) => Some(t - t0),
            }),
        }
    }
}

/// When the run's last input ends, s: the operator's force window, the end of the last push
/// on the slave; 0 for a hand holding a still target; `None` for a target that keeps moving.
pub fn last_input_s(sc: &Scenario) -> Option<f64> {
    let operator_s = match sc.operator {
        Operator::None => Some(0.0),
        Operator::Rotating { active_s, .. } | Operator::Constant { active_s, .. } => Some(active_s),
        Operator::Impedance {
            radius_m,
            omega_rad_s,
            ..
        } => (radius_m == 0.0 || omega_rad_s == 0.0).then_some(0.0),
    }?;
    Some(
        sc.environment
            .pushes()
            .iter()
            .map(|p| p.end_s())
            .fold(operator_s, f64::max),
    )
}
