//! The planar 2-link arm of Section 4: point masses at the link ends, eqs. (22)-(26).
//!
//! Conventions (see the paper notes): `x = h(q) = [l1 cos q1 + l2 cos(q1+q2),
//! l1 sin q1 + l2 sin(q1+q2)]`, consistent with the Jacobian (25); gravity acts along `-x2`.

use crate::{Mat2, Vec2};

/// Physical parameters of one arm. All strictly positive except `g_m_s2 >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmParams {
    /// Mass at the end of link 1, kg.
    pub m1_kg: f64,
    /// Mass at the end of link 2, kg.
    pub m2_kg: f64,
    /// Length of link 1, m.
    pub l1_m: f64,
    /// Length of link 2, m.
    pub l2_m: f64,
    /// Gravitational acceleration where the arm stands, m/s^2 (9.81 in the lab).
    pub g_m_s2: f64,
}

/// The geometry a controller is allowed to know: link lengths only, no masses, no g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Length of link 1, m.
    pub l1_m: f64,
    /// Length of link 2, m.
    pub l2_m: f64,
}

/// Inverse kinematics was asked for a point the arm cannot reach on the branch `q2 in (0, pi)`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("unreachable: |x| = {radius_m:.4} m, reachable radii are ({min_m:.4}, {max_m:.4}) m")]
pub struct Unreachable {
    /// Distance of the asked point from the base, m.
    pub radius_m: f64,
    /// Smallest reachable radius `|l1 - l2|` (excluded: folded arm, `q2 = pi`), m.
    pub min_m: f64,
    /// Largest reachable radius `l1 + l2` (excluded: stretched arm, `q2 = 0`), m.
    pub max_m: f64,
}

/// The trigonometry of a joint configuration, computed once (two `sin_cos`) and shared by
/// the kinematics, the dynamics and the regressor: they are evaluated four times per RK4
/// step on each arm, and the sines and cosines are most of their cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// `sin q1`.
    pub s1: f64,
    /// `cos q1`.
    pub c1: f64,
    /// `sin q2`.
    pub s2: f64,
    /// `cos q2`.
    pub c2: f64,
    /// `sin(q1 + q2)`.
    pub s12: f64,
    /// `cos(q1 + q2)`.
    pub c12: f64,
}

impl Pose {
    /// The pose of joint angles `q`, rad.
    #[inline]
    pub fn new(q: Vec2) -> Pose {
        let (s1, c1) = crate::trig::sin_cos(q[0]);
        let (s2, c2) = crate::trig::sin_cos(q[1]);
        Pose {
            s1,
            c1,
            s2,
            c2,
            s12: s1 * c2 + c1 * s2,
            c12: c1 * c2 - s1 * s2,
        }
    }
}

/// What a side evaluates from `(q, q')` once per derivative call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Trigonometry of `q`.
    pub pose: Pose,
    /// End-effector position `h(q)`, m.
    pub x_m: Vec2,
    /// Jacobian `J(q)`, m/rad.
    pub j: Mat2,
    /// End-effector velocity `J q'`, m/s.
    pub xd_m_s: Vec2,
    /// Joint rates `q'`, rad/s.
    pub qd_rad_s: Vec2,
}

impl Kinematics {
    /// Forward kinematics `x = h(q)`, m.
    pub fn forward(&self, q: Vec2) -> Vec2 {
        self.forward_at(&Pose::new(q))
    }

    /// Forward kinematics at a pose, m.
    #[inline]
    pub fn forward_at(&self, p: &Pose) -> Vec2 {
        Vec2::new(
            self.l1_m * p.c1 + self.l2_m * p.c12,
            self.l1_m * p.s1 + self.l2_m * p.s12,
        )
    }

    /// Position of the elbow (the end of link 1), m.
    pub fn elbow_m(&self, q: Vec2) -> Vec2 {
        Vec2::new(self.l1_m * q[0].cos(), self.l1_m * q[0].sin())
    }

    /// Jacobian `J(q) = dh/dq` of (25), m/rad. `det J = l1 l2 sin q2`.
    pub fn jacobian(&self, q: Vec2) -> Mat2 {
        self.jacobian_at(&Pose::new(q))
    }

    /// Jacobian (25) at a pose, m/rad.
    #[inline]
    pub fn jacobian_at(&self, p: &Pose) -> Mat2 {
        let (l1, l2) = (self.l1_m, self.l2_m);
        Mat2::new(
            -l1 * p.s1 - l2 * p.s12,
            -l2 * p.s12,
            l1 * p.c1 + l2 * p.c12,
            l2 * p.c12,
        )
    }

    /// Position, Jacobian and velocity of the state `(q, q')`.
    #[inline]
    pub fn frame(&self, q: Vec2, qd: Vec2) -> Frame {
        let pose = Pose::new(q);
        let j = self.jacobian_at(&pose);
        Frame {
            pose,
            x_m: self.forward_at(&pose),
            j,
            xd_m_s: j * qd,
            qd_rad_s: qd,
        }
    }

    /// Inverse kinematics on the elbow branch `q2 in (0, pi)`, rad.
    ///
    /// The boundary radii (`q2 = 0` or `pi`, where `J` is singular) are refused too: the branch
    /// is open, and a start there would violate Assumption 1 from the first instant.
    pub fn inverse(&self, x: Vec2) -> Result<Vec2, Unreachable> {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let r2 = x.norm_squared();
        let c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !c2.is_finite() || c2 <= -1.0 || c2 >= 1.0 {
            return Err(Unreachable {
                radius_m: r2.sqrt(),
                min_m: (l1 - l2).abs(),
                max_m: l1 + l2,
            });
        }
        let q2 = c2.acos();
        let q1 = x[1].atan2(x[0]) - (l2 * q2.sin()).atan2(l1 + l2 * q2.cos());
        Ok(Vec2::new(q1, q2))
    }
}

impl ArmParams {
    /// The link lengths, which is all a controller may know of the arm besides `a` in
    /// the `known` gravity mode.
    pub fn kinematics(&self) -> Kinematics {
        Kinematics {
            l1_m: self.l1_m,
            l2_m: self.l2_m,
        }
    }

    /// Inertia matrix `M(q)` of (23), kg m^2. Symmetric positive definite for positive masses:
    /// `det M = l1^2 l2^2 m2 (m1 + m2 sin^2 q2) > 0`.
    pub fn mass_matrix(&self, q: Vec2) -> Mat2 {
        self.mass_matrix_at(&Pose::new(q))
    }

    /// `M` at a pose.
    #[inline]
    pub fn mass_matrix_at(&self, p: &Pose) -> Mat2 {
        let (m1, m2, l1, l2) = (self.m1_kg, self.m2_kg, self.l1_m, self.l2_m);
        let c2 = p.c2;
        let m11 = (2.0 * l1 * c2 + l2) * l2 * m2 + l1 * l1 * (m1 + m2);
        let m12 = l2 * l2 * m2 + l1 * l2 * m2 * c2;
        let m22 = l2 * l2 * m2;
        Mat2::new(m11, m12, m12, m22)
    }

    /// Centripetal and Coriolis matrix `C(q, q')` of (23), kg m^2 / s. `M' - 2C` is skew.
    pub fn coriolis(&self, q: Vec2, qd: Vec2) -> Mat2 {
        self.coriolis_at(&Pose::new(q), qd)
    }

    /// `C` at a pose.
    #[inline]
    pub fn coriolis_at(&self, p: &Pose, qd: Vec2) -> Mat2 {
        let h = self.l1_m * self.l2_m * self.m2_kg * p.s2;
        Mat2::new(-h * qd[1], -h * (qd[0] + qd[1]), h * qd[0], 0.0)
    }

    /// Gravity torque `G(q)` of (23), N m.
    pub fn gravity(&self, q: Vec2) -> Vec2 {
        regressor(q) * self.gravity_params()
    }

    /// True gravity parameters `a = [g m2 l2, g l1 (m1 + m2)]` of (26), N m.
    pub fn gravity_params(&self) -> Vec2 {
        Vec2::new(
            self.g_m_s2 * self.m2_kg * self.l2_m,
            self.g_m_s2 * self.l1_m * (self.m1_kg + self.m2_kg),
        )
    }
}

/// Joint-space gravity regressor `R(q) = [[cos(q1+q2), cos q1], [cos(q1+q2), 0]]` of (26), so
/// that `G(q) = R(q) a` exactly and the paper's task-space regressor is `Y = J^{-T} R`.
pub fn regressor(q: Vec2) -> Mat2 {
    regressor_at(&Pose::new(q))
}

/// `R` at a pose.
#[inline]
pub fn regressor_at(p: &Pose) -> Mat2 {
    Mat2::new(p.c12, p.c1, p.c12, 0.0)
}

/// `phi(q) = [sin(q1+q2), sin q1]`, whose time derivative is `R(q)^T q'`. The paper's law (10)
/// therefore integrates to `a_hat(t) = a_hat(0) - Gamma (phi(q(t)) - phi(q(0)))`.
pub fn regressor_potential(q: Vec2) -> Vec2 {
    Vec2::new((q[0] + q[1]).sin(), q[0].sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn paper_slave() -> ArmParams {
        ArmParams {
            m1_kg: 7.0,
            m2_kg: 5.0,
            l1_m: 0.5,
            l2_m: 0.4,
            g_m_s2: 5.0,
        }
    }

    #[test]
    fn inverse_kinematics_round_trips_on_the_elbow_branch() {
        let k = paper_slave().kinematics();
        let x = Vec2::new(0.7794, 0.25);
        let q = k.inverse(x).unwrap();
        assert!(q[1] > 0.0 && q[1] < std::f64::consts::PI);
        assert!((k.forward(q) - x).norm() < 1e-12);
    }

    #[test]
    fn inverse_kinematics_refuses_points_out_of_reach() {
        let k = paper_slave().kinematics();
        // The master's start is 1.160 m from the base: beyond the slave's 0.9 m reach.
        let err = k.inverse(Vec2::new(0.7830, 0.8562)).unwrap_err();
        assert!((err.max_m - 0.9).abs() < 1e-12);
        assert!(k.inverse(Vec2::new(0.05, 0.0)).is_err());
        assert!(k.inverse(Vec2::new(f64::NAN, 0.0)).is_err());
    }

    #[test]
    fn paper_slave_parameters_match_the_notes() {
        let a = paper_slave().gravity_params();
        assert!((a - Vec2::new(10.0, 30.0)).norm() < 1e-12);
    }
}
