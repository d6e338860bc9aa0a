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

impl Kinematics {
    /// Forward kinematics `x = h(q)`, m.
    pub fn forward(&self, q: Vec2) -> Vec2 {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let q12 = q[0] + q[1];
        Vec2::new(
            l1 * q[0].cos() + l2 * q12.cos(),
            l1 * q[0].sin() + l2 * q12.sin(),
        )
    }

    /// Jacobian `J(q) = dh/dq` of (25), m/rad. `det J = l1 l2 sin q2`.
    pub fn jacobian(&self, q: Vec2) -> Mat2 {
        let (l1, l2) = (self.l1_m, self.l2_m);
        let q12 = q[0] + q[1];
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = q12.sin_cos();
        Mat2::new(-l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12)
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
        let (m1, m2, l1, l2) = (self.m1_kg, self.m2_kg, self.l1_m, self.l2_m);
        let c2 = q[1].cos();
        let m11 = (2.0 * l1 * c2 + l2) * l2 * m2 + l1 * l1 * (m1 + m2);
        let m12 = l2 * l2 * m2 + l1 * l2 * m2 * c2;
        let m22 = l2 * l2 * m2;
        Mat2::new(m11, m12, m12, m22)
    }

    /// Centripetal and Coriolis matrix `C(q, q')` of (23), kg m^2 / s. `M' - 2C` is skew.
    pub fn coriolis(&self, q: Vec2, qd: Vec2) -> Mat2 {
        let h = self.l1_m * self.l2_m * self.m2_kg * q[1].sin();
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
    let c12 = (q[0] + q[1]).cos();
    Mat2::new(c12, q[0].cos(), c12, 0.0)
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
