//! Order statistics for timing figures.

/// Percentiles of a sample, in the sample's unit.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Spread {
    /// First percentile.
    #[serde(default)]
    pub p01: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest value.
    pub max: f64,
    /// Smallest value.
    #[serde(default, skip_serializing)]
    pub min_value: f64,
}

/// Median, p99 and max of `values` (nearest-rank), zeros when empty.
pub fn spread(values: &mut [f64]) -> Spread {
    if values.is_empty() {
        return Spread::default();
    }
    values.sort_by(f64::total_cmp);
    let rank = |p: f64| {
        values[(((p * values.len() as f64).ceil() as usize).max(1) - 1).min(values.len() - 1)]
    };
    Spread {
        p01: rank(0.01),
        p50: rank(0.50),
        p99: rank(0.99),
        max: values[values.len() - 1],
        min_value: values[0],
    }
}

/// CPU time of this process so far (user + system), s.
pub fn cpu_time_s() -> f64 {
    // SAFETY: getrusage fills the struct we pass and nothing else.
    unsafe {
        let mut ru: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_SELF, &mut ru) != 0 {
            return 0.0;
        }
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(ru.ru_utime) + tv(ru.ru_stime)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<f64> = (1..=100).map(|i| i as f64).collect();
        let s = spread(&mut v);
        assert_eq!((s.p50, s.p99, s.max), (50.0, 99.0, 100.0));
        assert_eq!(spread(&mut []), Spread::default());
    }
}
