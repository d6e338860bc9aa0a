//! One logged instant of a run: the row of `trajectory.csv`, built the same way from the two
//! sides' own log rows offline and after a distributed run.

use crate::scenario::Scenario;
use crate::tick::{LawSignals, SideRow};
use crate::Vec2;

/// One logged instant of a run. Column contract of `trajectory.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrajectoryRow {
    /// Time, s.
    pub t_s: f64,
    /// Master position, m.
    pub x_m: Vec2,
    /// Slave position, m.
    pub x_s: Vec2,
    /// Master velocity, m/s.
    pub v_m: Vec2,
    /// Slave velocity, m/s.
    pub v_s: Vec2,
    /// Master estimate in use, N m.
    pub a_hat_m: Vec2,
    /// Slave estimate in use, N m.
    pub a_hat_s: Vec2,
    /// `Tm(t)`, s.
    pub tm_s: f64,
    /// `Ts(t)`, s.
    pub ts_s: f64,
    /// Operator force `F_h`, N.
    pub f_h: Vec2,
    /// The slave position the master used, `x_s(t - Ts(t))`, m.
    pub x_s_at_master: Vec2,
    /// The master position the slave used, `x_m(t - Tm(t))`, m.
    pub x_m_at_slave: Vec2,
    /// `tau_m` of (8), N m.
    pub tau_m: Vec2,
    /// `tau_s` of (8), N m.
    pub tau_s: Vec2,
    /// The environment's force on the slave's end effector, `F_e`, N.
    pub f_e: Vec2,
    /// The coupling force the master half of (8) applies to the operator's handle, N: what
    /// the operator feels.
    pub f_m: Vec2,
    /// The master's coupling-law signals (the sampled model and distributed runs; zero in
    /// the continuous model).
    pub law_m: LawSignals,
    /// The slave's.
    pub law_s: LawSignals,
}

impl TrajectoryRow {
    /// The row of one instant from the two sides' own log rows (offline and after a
    /// distributed run alike).
    pub fn from_sides(sc: &Scenario, m: &SideRow, s: &SideRow) -> TrajectoryRow {
        let t_s = m.t_s;
        TrajectoryRow {
            t_s,
            x_m: m.x_m,
            x_s: s.x_m,
            v_m: m.xd_m_s,
            v_s: s.xd_m_s,
            a_hat_m: m.a_hat,
            a_hat_s: s.a_hat,
            tm_s: sc.tm.delay_s(t_s),
            ts_s: sc.ts.delay_s(t_s),
            f_h: m.f_h_n,
            x_s_at_master: m.remote_x_m,
            x_m_at_slave: s.remote_x_m,
            tau_m: m.tau_nm,
            tau_s: s.tau_nm,
            f_e: s.f_env_n,
            f_m: m.f_coupling_n,
            law_m: m.law,
            law_s: s.law,
        }
    }
}
