//! A bootstrap interval of the median (Efron's percentile bootstrap): how far the median of a
//! figure over `n` seeds could move with other seeds. `teleop compare --seeds N` puts it beside
//! each cell's median and says where two laws' intervals overlap (no winner). Reproducible: the
//! resamples are drawn from ChaCha12 keyed by a seed the caller derives from the cell.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha12Rng;

/// Resamples drawn for an interval.
pub const RESAMPLES: usize = 2000;

/// The median of `v` (sorted in place).
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The 95 % percentile-bootstrap interval of the median of `values`: [`RESAMPLES`] resamples
/// with replacement, drawn from `seed`, their medians' 2.5th and 97.5th percentiles. `None`
/// for fewer than two values.
pub fn median_interval(values: &[f64], seed: u64) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mut rng = ChaCha12Rng::seed_from_u64(seed);
    let mut sample = vec![0.0; n];
    let mut medians: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            for s in sample.iter_mut() {
                // Lemire's multiply-shift: an index in 0..n without modulo bias worth naming
                // at n <= 2^32 (the bias is below n / 2^64).
                let i = ((rng.next_u64() as u128 * n as u128) >> 64) as usize;
                *s = values[i];
            }
            median(&mut sample)
        })
        .collect();
    medians.sort_by(f64::total_cmp);
    let at = |q: f64| medians[((q * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    Some((at(0.025), at(0.975)))
}

/// A seed for the interval of one cell's figure, from its names (FNV-1a of the text).
pub fn seed_of(parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0u8)) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_is_reproducible_from_its_seed_and_covers_the_median() {
        // 30 values of a known spread: 0.00, 0.01, ..., 0.29 (median 0.145).
        let v: Vec<f64> = (0..30).map(|i| i as f64 * 0.01).collect();
        let a = median_interval(&v, 7).unwrap();
        assert_eq!(
            a,
            median_interval(&v, 7).unwrap(),
            "the same seed, the same interval"
        );
        let b = median_interval(&v, 8).unwrap();
        assert_ne!(a, b, "another seed, other resamples");
        assert!(a.0 < 0.145 && 0.145 < a.1, "{a:?}");
        // The median's standard error for a uniform spread of 30 is about 0.045 here: the
        // interval is about four of them wide, and within the data.
        assert!(a.1 - a.0 > 0.05 && a.1 - a.0 < 0.2, "{a:?}");
        assert!(a.0 >= 0.0 && a.1 <= 0.29);
        // One value has no interval; equal values have a point.
        assert_eq!(median_interval(&[1.0], 1), None);
        assert_eq!(median_interval(&[2.0, 2.0, 2.0], 1), Some((2.0, 2.0)));
        assert_ne!(
            seed_of(&["free", "wave", "lab"]),
            seed_of(&["free", "wave", "lab2"])
        );
        assert_ne!(seed_of(&["ab", "c"]), seed_of(&["a", "bc"]));
    }
}
