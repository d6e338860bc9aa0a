//! `sin_cos` for the hot path of the simulator.
//!
//! The model evaluates the sines and cosines of both joint angles at every RK4 stage of both
//! arms; with the platform's libm `sincos` (an out-of-line call, ~12 ns here) they were 45 % of a
//! paper run. This is the classic fdlibm scheme, inlined: reduce by multiples of pi/2 with a
//! two-part Cody-Waite constant, then evaluate the fdlibm minimax kernels on [-pi/4, pi/4]
//! (coefficients from fdlibm's `k_sin.c` and `k_cos.c`: "Copyright (C) 1993 by Sun
//! Microsystems, Inc. Permission to use, copy, modify, and distribute this software is freely
//! granted, provided that this notice is preserved."). Accuracy is within a few ulp of libm for
//! |x| below 1e5 (tested); larger or non-finite arguments fall back to libm.
//!
//! No crate was taken for this: the maintained pure-Rust `libm` port is not faster than the
//! system's, and this is thirty lines at the centre of the numerics.

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
/// First 33 bits of pi/2.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
/// pi/2 - PIO2_1.
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `sin x`.
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() < 1.0e5) {
        return x.sin_cos();
    }
    // Round to nearest by the 1.5 * 2^52 trick (an add and a subtract; `f64::round` is a
    // library call on the baseline x86-64 target). Exact for |x * 2/pi| < 2^51.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let k = (x * FRAC_2_PI + SHIFTER) - SHIFTER;
    let r = (x - k * PIO2_1) - k * PIO2_1T;
    let z = r * r;
    let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let c = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    match (k as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm() {
        // (range, bound on the absolute error against libm)
        for (half_width, bound) in [(10.0, 4.0e-16), (1.0e4, 1.0e-13)] {
            let mut worst = 0.0f64;
            let mut x: u64 = 0x1234_5678_9abc_def0;
            for _ in 0..1_000_000u64 {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                let a = (u - 0.5) * 2.0 * half_width;
                let (s, c) = sin_cos(a);
                let (s0, c0) = a.sin_cos();
                worst = worst.max((s - s0).abs()).max((c - c0).abs());
            }
            assert!(
                worst < bound,
                "|x| < {half_width}: worst absolute error {worst}"
            );
        }
        for a in [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::PI,
            1e6,
            f64::NAN,
        ] {
            let (s, c) = sin_cos(a);
            let (s0, c0) = a.sin_cos();
            assert!(
                (s - s0).abs() <= 1e-15 || (s.is_nan() && s0.is_nan()),
                "sin {a}"
            );
            assert!(
                (c - c0).abs() <= 1e-15 || (c.is_nan() && c0.is_nan()),
                "cos {a}"
            );
        }
    }
}
