//! Classical fixed-step fourth-order Runge-Kutta.
//!
//! Written by hand rather than taken from an ODE crate: it is ten lines, it is the centre of
//! the numerics, and the simulator needs control over what is held over a step (the delayed
//! remote sample) and what is re-read at each stage (the continuous-delay history), which an
//! adaptive-step solver API would hide.

use nalgebra::SVector;

/// One RK4 step of `y' = f(t, y)` from `t` to `t + dt`.
///
/// The stage times are `t`, `t + dt/2`, `t + dt/2`, `t + dt`; `f` is called once per stage in
/// that order, so a caller may read time-dependent inputs (delayed signals) at the stage time.
#[inline]
pub fn step<const N: usize>(
    mut f: impl FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
    t: f64,
    y: &SVector<f64, N>,
    dt: f64,
) -> SVector<f64, N> {
    step_indexed(|_, t, y| f(t, y), t, y, dt)
}

/// The three distinct stage times of a step, `[t, t + dt/2, t + dt]`, exactly as
/// [`step_indexed`] computes them.
#[inline]
pub fn stage_times(t: f64, dt: f64) -> [f64; 3] {
    [t, t + 0.5 * dt, t + dt]
}

/// [`step`], telling `f` which of the three distinct stage times it is called at
/// (`0, 1, 1, 2`), so that time-only inputs can be evaluated three times per step, not four.
#[inline]
pub fn step_indexed<const N: usize>(
    mut f: impl FnMut(usize, f64, &SVector<f64, N>) -> SVector<f64, N>,
    t: f64,
    y: &SVector<f64, N>,
    dt: f64,
) -> SVector<f64, N> {
    let half = 0.5 * dt;
    let ts = stage_times(t, dt);
    let k1 = f(0, ts[0], y);
    let k2 = f(1, ts[1], &(y + k1 * half));
    let k3 = f(1, ts[1], &(y + k2 * half));
    let k4 = f(2, ts[2], &(y + k3 * dt));
    y + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Global error of the harmonic oscillator `y'' = -y` over `[0, 2]`, closed form `cos t`.
    fn oscillator_error(dt: f64) -> f64 {
        let n = (2.0 / dt).round() as usize;
        let mut y = Vector2::new(1.0, 0.0);
        for i in 0..n {
            y = step(|_, y| Vector2::new(y[1], -y[0]), i as f64 * dt, &y, dt);
        }
        let t = n as f64 * dt;
        ((y[0] - t.cos()).powi(2) + (y[1] + t.sin()).powi(2)).sqrt()
    }

    #[test]
    fn converges_with_order_four_on_a_closed_form_case() {
        let dts = [0.1, 0.05, 0.025, 0.0125];
        let errs: Vec<f64> = dts.iter().map(|&dt| oscillator_error(dt)).collect();
        for w in errs.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(
                (order - 4.0).abs() < 0.15,
                "observed order {order}, errors {errs:?}"
            );
        }
    }

    #[test]
    fn stage_times_are_t_half_half_full() {
        let mut seen = Vec::new();
        let y = Vector2::new(0.0, 0.0);
        step(
            |t, _| {
                seen.push(t);
                Vector2::zeros()
            },
            1.0,
            &y,
            0.5,
        );
        assert_eq!(seen, vec![1.0, 1.25, 1.25, 1.5]);
    }
}
