//! One arm's rigid-body dynamics, `M(q) q'' + C(q, q') q' + G(q) = u + J^T(q) f_ext`.
//!
//! `u` is the joint torque applied by the actuators: `tau_m` on the master, `-tau_s` on the
//! slave (the paper's sign in (1)). `f_ext` is the task-space force the outside world applies
//! to the end effector: `-F_h` on the master (the paper writes `-J^T F_h`), `F_e` on the slave.

use crate::arm::{regressor_at, ArmParams, Frame};
use crate::{rk4, Vec2};
use nalgebra::Vector4;

/// Joint state of one arm: angles `q` (rad) and rates `q'` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Joint angles, rad.
    pub q_rad: Vec2,
    /// Joint rates, rad/s.
    pub qd_rad_s: Vec2,
}

impl ArmParams {
    /// Joint acceleration `q'' = M^{-1} (u + J^T f_ext - C q' - G)`, rad/s^2.
    ///
    /// `M` is always invertible for positive masses (see [`ArmParams::mass_matrix`]), so this
    /// is finite for every finite input, singular poses of `J` included.
    pub fn acceleration(&self, q: Vec2, qd: Vec2, u_nm: Vec2, f_ext_n: Vec2) -> Vec2 {
        self.acceleration_at(&self.kinematics().frame(q, qd), u_nm, f_ext_n)
    }

    /// [`ArmParams::acceleration`] at a precomputed frame.
    #[inline]
    pub fn acceleration_at(&self, f: &Frame, u_nm: Vec2, f_ext_n: Vec2) -> Vec2 {
        let qd = f.qd_rad_s;
        let m = self.mass_matrix_at(&f.pose);
        let rhs = u_nm + f.j.transpose() * f_ext_n
            - self.coriolis_at(&f.pose, qd) * qd
            - regressor_at(&f.pose) * self.gravity_params();
        // Closed-form 2x2 solve: M is SPD, det > 0.
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        Vec2::new(
            (m[(1, 1)] * rhs[0] - m[(0, 1)] * rhs[1]) / det,
            (m[(0, 0)] * rhs[1] - m[(1, 0)] * rhs[0]) / det,
        )
    }

    /// Kinetic energy `1/2 q'^T M q'`, J. Equals `1/2 x'^T M_t x'` of (12) wherever `J` is
    /// invertible.
    pub fn kinetic_energy(&self, s: &JointState) -> f64 {
        0.5 * s.qd_rad_s.dot(&(self.mass_matrix(s.q_rad) * s.qd_rad_s))
    }
}

/// An arm whose actuator torque and external force are held over each step: the open-loop
/// plant a digital controller sees. The closed loop in [`crate::side`] instead re-evaluates
/// its continuous-time feedback law at every RK4 stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// The arm's true physical parameters.
    pub arm: ArmParams,
    /// Its current joint state.
    pub state: JointState,
}

impl Plant {
    /// Advance by `dt_s` with RK4, holding `u_nm` and `f_ext_n` over the step.
    pub fn step(&mut self, dt_s: f64, u_nm: Vec2, f_ext_n: Vec2) {
        let arm = self.arm;
        let y = Vector4::new(
            self.state.q_rad[0],
            self.state.q_rad[1],
            self.state.qd_rad_s[0],
            self.state.qd_rad_s[1],
        );
        let y = rk4::step(
            |_, y| {
                let q = Vec2::new(y[0], y[1]);
                let qd = Vec2::new(y[2], y[3]);
                let qdd = arm.acceleration(q, qd, u_nm, f_ext_n);
                Vector4::new(qd[0], qd[1], qdd[0], qdd[1])
            },
            0.0,
            &y,
            dt_s,
        );
        self.state = JointState {
            q_rad: Vec2::new(y[0], y[1]),
            qd_rad_s: Vec2::new(y[2], y[3]),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_free_arm_without_gravity_conserves_kinetic_energy() {
        let mut p = Plant {
            arm: ArmParams {
                m1_kg: 7.0,
                m2_kg: 5.0,
                l1_m: 0.5,
                l2_m: 0.4,
                g_m_s2: 0.0,
            },
            state: JointState {
                q_rad: Vec2::new(0.3, 1.0),
                qd_rad_s: Vec2::new(1.0, -2.0),
            },
        };
        let e0 = p.arm.kinetic_energy(&p.state);
        for _ in 0..2000 {
            p.step(0.001, Vec2::zeros(), Vec2::zeros());
        }
        let e1 = p.arm.kinetic_energy(&p.state);
        assert!((e1 - e0).abs() < 1e-9 * e0, "{e0} -> {e1}");
    }

    #[test]
    fn gravity_torque_balances_the_arm() {
        let arm = ArmParams {
            m1_kg: 10.0,
            m2_kg: 7.0,
            l1_m: 0.7,
            l2_m: 0.5,
            g_m_s2: 9.81,
        };
        let q = Vec2::new(0.4, 1.1);
        let mut p = Plant {
            arm,
            state: JointState {
                q_rad: q,
                qd_rad_s: Vec2::zeros(),
            },
        };
        for _ in 0..1000 {
            let u = p.arm.gravity(p.state.q_rad);
            p.step(0.001, u, Vec2::zeros());
        }
        assert!((p.state.q_rad - q).norm() < 1e-12);
    }
}
