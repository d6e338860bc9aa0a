//! The slave's environment: the force `F_e` of the paper's model (1),
//! `M q'' + C q' + G = J^T F_e - tau_s`, from walls the end effector can press into.
//!
//! A wall is a half-plane: a point on its surface and the unit normal pointing out of it, into
//! free space. With penetration `d = (point - x) . n` and its rate `d' = -x' . n`, the wall's
//! force on the end effector while `d > 0` is
//!
//! ```text
//! Kelvin-Voigt (default):  F_e = n max(0, k d + b d')
//! Hunt-Crossley:           F_e = n max(0, k d^p (1 + alpha d'))
//! ```
//!
//! and zero otherwise: the damper is limited, so the wall pushes and never pulls (the
//! Kelvin-Voigt law without the limit pulls the end effector back as it leaves). The total is the
//! sum over walls. It is a function of the slave's own state, evaluated inside the dynamics at
//! every RK4 stage like gravity, in the offline models and in the slave process alike; the
//! master knows nothing of it and nothing about it crosses the network.
//!
//! Assumption 4 of the paper takes the environment to be passive: a wall never gives back more
//! energy than it took. The limited Kelvin-Voigt and Hunt-Crossley laws are (the work of the
//! wall on the arm over a contact that starts and ends at `d = 0` is `-(dissipated) <= 0`); the
//! discrete contact is checked by measuring that work (`ContactStats::wall_work_j`).

use crate::Vec2;
use std::sync::Arc;

/// How a wall answers penetration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactLaw {
    /// `f = k d + b d'`: spring `k` (N/m) and damper `b` (N s/m).
    KelvinVoigt {
        /// Stiffness `k`, N/m.
        stiffness_n_m: f64,
        /// Damping `b`, N s/m.
        damping_n_s_m: f64,
    },
    /// `f = k d^p (1 + alpha d')` (Hunt and Crossley 1975, in Marhefka and Orin's form): the
    /// damping grows with penetration, so the force starts at zero on impact.
    HuntCrossley {
        /// Stiffness `k`, N/m^p.
        stiffness: f64,
        /// Exponent `p` (1.5 for Hertzian contact of a sphere).
        exponent: f64,
        /// `alpha`, s/m.
        alpha_s_m: f64,
    },
}

/// One wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// A point on the surface, m.
    pub point_m: Vec2,
    /// Unit normal, out of the wall into free space.
    pub normal: Vec2,
    /// The contact law.
    pub law: ContactLaw,
}

impl Wall {
    /// Penetration `d = (point - x) . n` of a point `x_m`, m (positive inside).
    #[inline]
    pub fn penetration_m(&self, x_m: Vec2) -> f64 {
        (self.point_m - x_m).dot(&self.normal)
    }

    /// The magnitude of the wall's push at `x_m` moving at `xd_m_s` (along the normal), N:
    /// zero outside the wall and never negative.
    #[inline]
    pub fn push_n(&self, x_m: Vec2, xd_m_s: Vec2) -> f64 {
        let d = self.penetration_m(x_m);
        if d <= 0.0 {
            return 0.0;
        }
        let d_rate = -xd_m_s.dot(&self.normal);
        let f = match self.law {
            ContactLaw::KelvinVoigt {
                stiffness_n_m,
                damping_n_s_m,
            } => stiffness_n_m * d + damping_n_s_m * d_rate,
            ContactLaw::HuntCrossley {
                stiffness,
                exponent,
                alpha_s_m,
            } => stiffness * d.powf(exponent) * (1.0 + alpha_s_m * d_rate),
        };
        f.max(0.0)
    }
}

/// A force on the end effector over a window of time, whatever the arm's state (a tool that
/// snags, a tether, a crew member's hand): `F_d(t) = force_n w(t - start_s)`, with the
/// operator's raised-cosine window `w` of length `duration_s` and ramps of `ramp_s`
/// ([`crate::operator::envelope`]). `[[environment.push]]`; the `hold` task of `teleop compare`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// The force at full strength, N.
    pub force_n: Vec2,
    /// When it starts, s.
    pub start_s: f64,
    /// How long it lasts, ramps included, s.
    pub duration_s: f64,
    /// Each raised-cosine ramp, s.
    pub ramp_s: f64,
}

impl Push {
    /// `F_d(t)`, N.
    #[inline]
    pub fn force_at(&self, t_s: f64) -> Vec2 {
        self.force_n * crate::operator::envelope(t_s - self.start_s, self.duration_s, self.ramp_s)
    }

    /// When it is over, s.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }
}

/// The walls around one arm (none: free space) and the pushes on it. Cheap to clone.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    walls: Arc<[Wall]>,
    pushes: Arc<[Push]>,
}

impl Environment {
    /// Free space.
    pub fn none() -> Environment {
        Environment::default()
    }

    /// These walls.
    pub fn new(walls: Vec<Wall>) -> Environment {
        Environment {
            walls: walls.into(),
            pushes: Arc::from([]),
        }
    }

    /// These walls and these pushes.
    pub fn with_pushes(walls: Vec<Wall>, pushes: Vec<Push>) -> Environment {
        Environment {
            walls: walls.into(),
            pushes: pushes.into(),
        }
    }

    /// The pushes.
    pub fn pushes(&self) -> &[Push] {
        &self.pushes
    }

    /// Some push acts at some time.
    #[inline]
    pub fn has_pushes(&self) -> bool {
        !self.pushes.is_empty()
    }

    /// `F_d(t)`, the pushes' total force at `t_s`, N: a function of time only.
    #[inline]
    pub fn push_n(&self, t_s: f64) -> Vec2 {
        let mut f = Vec2::zeros();
        for p in self.pushes.iter() {
            f += p.force_at(t_s);
        }
        f
    }

    /// The walls.
    pub fn walls(&self) -> &[Wall] {
        &self.walls
    }

    /// No walls at all (pushes aside: they are a function of time, see [`Environment::push_n`]).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.walls.is_empty()
    }

    /// `F_e`, the walls' total force on an end effector at `x_m` moving at `xd_m_s`, N.
    #[inline]
    pub fn force_n(&self, x_m: Vec2, xd_m_s: Vec2) -> Vec2 {
        let mut f = Vec2::zeros();
        for w in self.walls.iter() {
            f += w.normal * w.push_n(x_m, xd_m_s);
        }
        f
    }

    /// The deepest penetration into any wall, m (0 outside all of them).
    pub fn penetration_m(&self, x_m: Vec2) -> f64 {
        self.walls
            .iter()
            .map(|w| w.penetration_m(x_m))
            .fold(0.0, f64::max)
    }
}

/// Contact figures of one arm's run, part of `summary.json` (`contact`).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ContactStats {
    /// When the end effector first touched a wall, s (`None`: never).
    pub first_contact_s: Option<f64>,
    /// Ticks in contact times `dt`, s.
    pub time_in_contact_s: f64,
    /// Largest `|F_e|` at a tick, N.
    pub peak_force_n: f64,
    /// Deepest penetration at a tick, m.
    pub max_penetration_m: f64,
    /// Work of the walls on the arm, `integral F_e . x' dt` (trapezoid over the ticks), J.
    /// Negative or zero for a passive environment (Assumption 4); a positive value is energy
    /// the discrete contact created.
    pub wall_work_j: f64,
}

/// Accumulates [`ContactStats`] tick by tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactMeter {
    stats: ContactStats,
    last_power_w: Option<f64>,
}

impl ContactMeter {
    /// The arm at `x_m` moving at `xd_m_s` at tick time `t_s` feels `f_e_n` from the walls of
    /// `env`; `dt_s` is the tick.
    pub fn tick(
        &mut self,
        env: &Environment,
        t_s: f64,
        dt_s: f64,
        x_m: Vec2,
        xd_m_s: Vec2,
        f_e_n: Vec2,
    ) {
        let power_w = f_e_n.dot(&xd_m_s);
        if let Some(p0) = self.last_power_w {
            self.stats.wall_work_j += 0.5 * (p0 + power_w) * dt_s;
        }
        self.last_power_w = Some(power_w);
        let d = env.penetration_m(x_m);
        if d > 0.0 {
            self.stats.first_contact_s.get_or_insert(t_s);
            self.stats.time_in_contact_s += dt_s;
        }
        self.stats.max_penetration_m = self.stats.max_penetration_m.max(d);
        self.stats.peak_force_n = self.stats.peak_force_n.max(f_e_n.norm());
    }

    /// The figures so far.
    pub fn stats(&self) -> ContactStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ceiling(law: ContactLaw) -> Wall {
        Wall {
            point_m: Vec2::new(0.0, 0.5),
            normal: Vec2::new(0.0, -1.0),
            law,
        }
    }

    const KV: ContactLaw = ContactLaw::KelvinVoigt {
        stiffness_n_m: 1e4,
        damping_n_s_m: 50.0,
    };
    const HC: ContactLaw = ContactLaw::HuntCrossley {
        stiffness: 1e5,
        exponent: 1.5,
        alpha_s_m: 0.5,
    };

    proptest! {
        /// Off the wall there is no force; on it the force is along the normal and pushes out,
        /// whatever the velocity (the damper never pulls).
        #[test]
        fn no_force_off_the_wall_along_the_normal_never_pulling(
            x in -1.0f64..1.0, y in -1.0f64..1.0, vx in -5.0f64..5.0, vy in -5.0f64..5.0,
            angle in 0.0f64..std::f64::consts::TAU, hc in any::<bool>(),
        ) {
            let n = Vec2::new(angle.cos(), angle.sin());
            let w = Wall { point_m: Vec2::new(0.1, 0.2), normal: n, law: if hc { HC } else { KV } };
            let env = Environment::new(vec![w]);
            let (p, v) = (Vec2::new(x, y), Vec2::new(vx, vy));
            let f = env.force_n(p, v);
            if w.penetration_m(p) <= 0.0 {
                prop_assert_eq!(f, Vec2::zeros());
            }
            prop_assert!(f.dot(&n) >= 0.0, "pulls: {f:?}");
            prop_assert!((f.x * n.y - f.y * n.x).abs() <= 1e-9 * (1.0 + f.norm()), "not along the normal: {f:?}");
        }
    }

    #[test]
    fn kelvin_voigt_is_a_spring_and_a_limited_damper() {
        let w = ceiling(KV);
        // 1 mm in, at rest: k d = 10 N, pushing down (-x2).
        let f = Environment::new(vec![w]).force_n(Vec2::new(0.3, 0.501), Vec2::zeros());
        assert!((f - Vec2::new(0.0, -10.0)).norm() < 1e-9, "{f:?}");
        // Leaving fast: k d + b d' < 0, so no force rather than a pull.
        assert_eq!(w.push_n(Vec2::new(0.3, 0.501), Vec2::new(0.0, -1.0)), 0.0);
        // Two walls add.
        let floor = Wall {
            point_m: Vec2::new(0.0, 0.0),
            normal: Vec2::new(0.0, 1.0),
            law: KV,
        };
        let env = Environment::new(vec![w, floor]);
        assert_eq!(
            env.force_n(Vec2::new(0.0, 0.25), Vec2::zeros()),
            Vec2::zeros()
        );
        assert!(
            (env.force_n(Vec2::new(0.0, -0.002), Vec2::zeros()) - Vec2::new(0.0, 20.0)).norm()
                < 1e-9
        );
    }

    /// A 1 kg point mass thrown at the wall at 0.5 m/s and integrated with RK4 at several steps:
    /// the bounce loses energy (the wall is passive), and the wall's work as the meter measures
    /// it converges to that loss as dt shrinks.
    #[test]
    fn the_work_of_a_bounce_is_dissipative_and_converges_as_dt_shrinks() {
        let bounce = |law, dt: f64| -> (f64, f64) {
            let env = Environment::new(vec![ceiling(law)]);
            // State: x2 and its rate; the mass starts 1 cm below the ceiling, moving up.
            let mut y = nalgebra::Vector2::new(0.49, 0.5);
            let mut meter = ContactMeter::default();
            let f = |y: &nalgebra::Vector2<f64>| {
                env.force_n(Vec2::new(0.0, y[0]), Vec2::new(0.0, y[1]))
            };
            let steps = (0.2 / dt).round() as u64;
            for i in 0..=steps {
                let t = i as f64 * dt;
                meter.tick(
                    &env,
                    t,
                    dt,
                    Vec2::new(0.0, y[0]),
                    Vec2::new(0.0, y[1]),
                    f(&y),
                );
                y = crate::rk4::step(|_, y| nalgebra::Vector2::new(y[1], f(y)[1]), t, &y, dt);
            }
            (meter.stats().wall_work_j, 0.5 * y[1] * y[1] - 0.5 * 0.25)
        };
        for law in [KV, HC] {
            let works: Vec<(f64, f64)> = [1e-3, 5e-4, 2.5e-4]
                .iter()
                .map(|dt| bounce(law, *dt))
                .collect();
            for (w, de) in &works {
                // Passive: the wall took energy (the bounce is slower than the throw).
                assert!(*de < 0.0, "{law:?}: the bounce gained {de} J");
                // The measured work is the energy change, within 5 % at 1 ms (measured: 4.7 %
                // for Kelvin-Voigt, whose damper makes the force jump at impact, 0.1 % for
                // Hunt-Crossley).
                assert!(
                    (w - de).abs() <= 0.05 * de.abs(),
                    "{law:?}: work {w} J vs energy change {de} J"
                );
            }
            // And converges to it: each halving of dt shrinks the gap to at most 0.6 of itself
            // (measured 0.49 and 0.50 for Kelvin-Voigt: first order, from the jump).
            let gap = |a: &(f64, f64)| (a.0 - a.1).abs();
            assert!(gap(&works[1]) <= 0.6 * gap(&works[0]), "{law:?}: {works:?}");
            assert!(gap(&works[2]) <= 0.6 * gap(&works[1]), "{law:?}: {works:?}");
        }
    }
}
