//! Models of the human operator's force `F_h` on the master handle.
//!
//! Sign: the paper's master is `M q'' + C q' + G = tau_m - J^T F_h` (1), so `F_h` is the force the
//! handle exerts on the hand; the force the hand exerts on the arm is `-F_h`.

use crate::Vec2;
use std::f64::consts::PI;

/// An operator model. All forces in N, times in s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Operator {
    /// No hand on the handle.
    None,
    /// The default of the notes (Figure 2 is not in the text):
    /// `F_h(t) = A w(t) [sin(omega t), cos(omega t)]` with a raised-cosine envelope `w` that
    /// ramps up over `ramp_s`, holds, and ramps down to zero at `active_s`.
    Rotating {
        /// `A`, N.
        amplitude_n: f64,
        /// `omega`, rad/s.
        omega_rad_s: f64,
        /// End of the active window, s.
        active_s: f64,
        /// Length of each raised-cosine ramp, s.
        ramp_s: f64,
    },
    /// A constant `F_h` over `[0, active_s]` with the same raised-cosine ramps.
    Constant {
        /// `F_h`, N.
        force_n: Vec2,
        /// End of the active window, s.
        active_s: f64,
        /// Length of each ramp, s.
        ramp_s: f64,
    },
    /// A hand that holds the handle through a spring-damper and pulls it toward a target moving
    /// on a circle (radius 0: a fixed point): the hand's force on the arm is
    /// `K_h (x_target(t) - x_m) - B_h x_m'`, so `F_h = -(K_h (x_target - x_m) - B_h x_m')`.
    Impedance {
        /// Centre of the target circle, m.
        center_m: Vec2,
        /// Radius of the target circle, m.
        radius_m: f64,
        /// Angular rate of the target on the circle, rad/s.
        omega_rad_s: f64,
        /// Hand stiffness `K_h`, N/m.
        stiffness_n_m: f64,
        /// Hand damping `B_h`, N s/m.
        damping_n_s_m: f64,
    },
}

/// The raised-cosine window of the notes: 0 -> 1 over `[0, ramp]`, 1 until `active - ramp`,
/// 1 -> 0 until `active`, then 0.
pub fn envelope(t_s: f64, active_s: f64, ramp_s: f64) -> f64 {
    if t_s < 0.0 || t_s > active_s {
        0.0
    } else if ramp_s <= 0.0 {
        1.0
    } else if t_s < ramp_s {
        0.5 - 0.5 * (PI * t_s / ramp_s).cos()
    } else if t_s > active_s - ramp_s {
        0.5 - 0.5 * (PI * (active_s - t_s) / ramp_s).cos()
    } else {
        1.0
    }
}

impl Operator {
    /// `F_h` at time `t_s` with the master at `x_m` moving at `xd_m_s`, N (paper's sign).
    ///
    /// Every model is affine in the state: `F_h = f0(t) + K_h x_m + B_h x_m'`, with the
    /// time-only part [`Operator::feedforward_n`] and the gains [`Operator::gains`].
    #[inline]
    pub fn force_n(&self, t_s: f64, x_m: Vec2, xd_m_s: Vec2) -> Vec2 {
        self.force_with(self.feedforward_n(t_s), x_m, xd_m_s)
    }

    /// `F_h` from a precomputed feedforward `f0(t)`, N.
    #[inline]
    pub fn force_with(&self, feedforward_n: Vec2, x_m: Vec2, xd_m_s: Vec2) -> Vec2 {
        let (k, b) = self.gains();
        if k == 0.0 && b == 0.0 {
            feedforward_n
        } else {
            feedforward_n + k * x_m + b * xd_m_s
        }
    }

    /// `(K_h, B_h)` of the affine form, N/m and N s/m (zero for pure force profiles).
    #[inline]
    pub fn gains(&self) -> (f64, f64) {
        match *self {
            Operator::Impedance {
                stiffness_n_m,
                damping_n_s_m,
                ..
            } => (stiffness_n_m, damping_n_s_m),
            _ => (0.0, 0.0),
        }
    }

    /// The time-only part `f0(t)` of `F_h`, N.
    #[inline]
    pub fn feedforward_n(&self, t_s: f64) -> Vec2 {
        match *self {
            Operator::None => Vec2::zeros(),
            Operator::Rotating {
                amplitude_n,
                omega_rad_s,
                active_s,
                ramp_s,
            } => {
                let (s, c) = crate::trig::sin_cos(omega_rad_s * t_s);
                amplitude_n * envelope(t_s, active_s, ramp_s) * Vec2::new(s, c)
            }
            Operator::Constant {
                force_n,
                active_s,
                ramp_s,
            } => force_n * envelope(t_s, active_s, ramp_s),
            // F_h = -(K_h (x_target - x_m) - B_h x_m') = -K_h x_target + K_h x_m + B_h x_m'.
            Operator::Impedance {
                center_m,
                radius_m,
                omega_rad_s,
                stiffness_n_m,
                ..
            } => -stiffness_n_m * self::target(center_m, radius_m, omega_rad_s, t_s),
        }
    }

    /// Where an impedance operator wants the handle, if it wants it anywhere.
    pub fn target_m(&self, t_s: f64) -> Option<Vec2> {
        match *self {
            Operator::Impedance {
                center_m,
                radius_m,
                omega_rad_s,
                ..
            } => Some(target(center_m, radius_m, omega_rad_s, t_s)),
            _ => None,
        }
    }
}

fn target(center_m: Vec2, radius_m: f64, omega_rad_s: f64, t_s: f64) -> Vec2 {
    let (s, c) = crate::trig::sin_cos(omega_rad_s * t_s);
    center_m + radius_m * Vec2::new(c, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_matches_the_notes() {
        assert_eq!(envelope(0.0, 10.0, 0.5), 0.0);
        assert!((envelope(0.25, 10.0, 0.5) - 0.5).abs() < 1e-12);
        assert_eq!(envelope(5.0, 10.0, 0.5), 1.0);
        assert!((envelope(9.75, 10.0, 0.5) - 0.5).abs() < 1e-12);
        assert!(envelope(10.0, 10.0, 0.5).abs() < 1e-12);
        assert_eq!(envelope(12.0, 10.0, 0.5), 0.0);
    }

    #[test]
    fn impedance_pulls_the_arm_toward_the_target() {
        let op = Operator::Impedance {
            center_m: Vec2::new(1.0, 0.0),
            radius_m: 0.0,
            omega_rad_s: 0.0,
            stiffness_n_m: 100.0,
            damping_n_s_m: 0.0,
        };
        // The arm is left of the target; the hand pushes it right, i.e. -F_h points right.
        let f_h = op.force_n(0.0, Vec2::new(0.5, 0.0), Vec2::zeros());
        assert!(-f_h[0] > 0.0);
    }
}
