//! Jitter distributions, as netem defines them, and the normal CDF and quantile they need.
//!
//! netem (Linux `sch_netem`, tables from iproute2's `netem/*.c`) draws a delay as
//! `mu + sigma * Z`, `Z` read from a table of the distribution's inverse CDF at a uniform
//! index. Ours evaluate the same inverse CDFs directly (no 4096-entry table, so no
//! quantisation), clipped where netem's 16-bit tables are (`|Z| <= 4`):
//!
//! - `normal`: `Z = Phi^-1(u)`;
//! - `pareto`: `Z = ((1 - u)^(-1/3) - 1.5) * 4/3` (a Pareto of shape 3 shifted to mean 0, as
//!   iproute2's `pareto.c`), so `Z >= -2/3`;
//! - `paretonormal`: `Z = (Phi^-1(u) + 3 pareto(u)) / 4` at the same `u` (iproute2's
//!   `paretonormal.c`);
//! - `uniform`: ours is `Z = u` in `[0, 1)`: the jitter is an extra delay in `[0, sigma)`
//!   (netem's uniform is `[-sigma, sigma)` around the delay; the netem spelling converts, see
//!   `netem`).

use serde::{Deserialize, Serialize};

/// The jitter distributions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JitterDistribution {
    /// `[0, jitter_s)`, uniform (the default).
    #[default]
    Uniform,
    /// `jitter_s * N(0, 1)`, clipped at 4 standard deviations.
    Normal,
    /// netem's Pareto: mean 0, `jitter_s * [-2/3, 4]`, heavy upper tail.
    Pareto,
    /// netem's mix: a quarter normal, three quarters Pareto.
    Paretonormal,
}

/// netem's tables hold 16-bit values scaled by 8192: `|Z| <= 32767/8192`, about 4.
pub const Z_MAX: f64 = 32767.0 / 8192.0;

impl JitterDistribution {
    /// The name in scenario files and netem lines.
    pub fn name(self) -> &'static str {
        match self {
            JitterDistribution::Uniform => "uniform",
            JitterDistribution::Normal => "normal",
            JitterDistribution::Pareto => "pareto",
            JitterDistribution::Paretonormal => "paretonormal",
        }
    }

    /// `Z` at the uniform variate `u` in `[0, 1)`: the jitter is `jitter_s * Z`.
    pub fn quantile(self, u: f64) -> f64 {
        match self {
            JitterDistribution::Uniform => u,
            JitterDistribution::Normal => normal_quantile(u).clamp(-Z_MAX, Z_MAX),
            JitterDistribution::Pareto => pareto(u),
            JitterDistribution::Paretonormal => {
                ((normal_quantile(u).clamp(-Z_MAX, Z_MAX) + 3.0 * pareto(u)) / 4.0)
                    .clamp(-Z_MAX, Z_MAX)
            }
        }
    }

    /// The smallest and largest `Z`.
    pub fn range(self) -> (f64, f64) {
        (self.quantile(0.0), self.quantile(1.0 - f64::EPSILON))
    }

    /// `P(Z <= z)` (for tests of the realised jitter). The clipping puts atoms at the ends of
    /// the range (1.1 % of the Pareto's mass sits at `Z_MAX`).
    pub fn cdf(self, z: f64) -> f64 {
        self.cdf_with(z, false)
    }

    /// `P(Z < z)`: differs from [`JitterDistribution::cdf`] at the atoms.
    pub fn cdf_left(self, z: f64) -> f64 {
        self.cdf_with(z, true)
    }

    fn cdf_with(self, z: f64, strict: bool) -> f64 {
        let (lo, hi) = self.range();
        if z < lo || (strict && z == lo) {
            return 0.0;
        }
        if z > hi || (!strict && z == hi) {
            return 1.0;
        }
        match self {
            JitterDistribution::Uniform => z,
            JitterDistribution::Normal => normal_cdf(z),
            // The quantile is non-decreasing: invert it by bisection.
            _ => {
                let below = |m: f64| {
                    if strict {
                        self.quantile(m) < z
                    } else {
                        self.quantile(m) <= z
                    }
                };
                let (mut a, mut b) = (0.0f64, 1.0f64);
                for _ in 0..64 {
                    let m = 0.5 * (a + b);
                    if below(m) {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                0.5 * (a + b)
            }
        }
    }
}

fn pareto(u: f64) -> f64 {
    // u in [0, 1): 1 - u in (0, 1].
    (((1.0 - u).powf(-1.0 / 3.0) - 1.5) * (4.0 / 3.0)).min(Z_MAX)
}

/// The standard normal CDF `Phi(z)`.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// The standard normal quantile `Phi^-1(p)`, to about 1e-15: P. J. Acklam's rational
/// approximation (relative error 1.15e-9) refined by one Halley step on `erfc`. Written here
/// because it is twenty lines; `libm` has `erfc` but no inverse.
pub fn normal_quantile(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.383577518672690e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let x = if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    // One Halley step.
    let e = normal_cdf(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_quantile_inverts_the_cdf() {
        for &p in &[
            1e-12,
            1e-6,
            0.001,
            0.02,
            0.3,
            0.5,
            0.7,
            0.98,
            0.999,
            1.0 - 1e-9,
        ] {
            let z = normal_quantile(p);
            assert!(
                (normal_cdf(z) - p).abs() <= 1e-14 * p.max(1e-3),
                "p {p}: z {z}"
            );
        }
        assert!((normal_quantile(0.975) - 1.959963984540054).abs() < 1e-12);
    }

    #[test]
    fn the_distributions_match_iproute2s_tables() {
        // pareto.c: at i = 65536 (u = 0), (1 - 1.5) * 4/3 * 8192 = -5461.
        assert!((JitterDistribution::Pareto.quantile(0.0) * 8192.0 - -5461.33).abs() < 0.01);
        // The clip at Z_MAX holds the top 1.1 % of the mass: (1 - u)^(-1/3) = 4.5.
        let atom = 1.0 - JitterDistribution::Pareto.cdf_left(Z_MAX);
        assert!((atom - 4.5f64.powi(-3)).abs() < 1e-4, "atom {atom}");
        // Its median: u = 0.5, (2^(1/3) - 1.5) * 4/3 = -0.3202.
        assert!((JitterDistribution::Pareto.quantile(0.5) - -0.320_07).abs() < 1e-4);
        assert_eq!(JitterDistribution::Pareto.quantile(0.999_999), Z_MAX);
        // paretonormal.c at the median: (0 + 3 * -0.3201) / 4.
        assert!((JitterDistribution::Paretonormal.quantile(0.5) - -0.240_05).abs() < 1e-4);
        for d in [
            JitterDistribution::Uniform,
            JitterDistribution::Normal,
            JitterDistribution::Pareto,
            JitterDistribution::Paretonormal,
        ] {
            for &u in &[0.01, 0.2, 0.5, 0.9, 0.98] {
                assert!((d.cdf(d.quantile(u)) - u).abs() < 1e-9, "{d:?} at {u}");
            }
        }
    }
}
