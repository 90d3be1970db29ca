//! Sine and cosine together for the joint half-angles of forward kinematics.
//!
//! FK evaluates one `sin_cos` per revolute joint, and glibc's general `sincos` (about 115
//! instructions with its rounding-mode guard) was a third of an FK call. Joint angles are small
//! (within a few turns), so a short reduction is exact there: `x - n pi/2` with `pi/2` split in
//! two (the first part has 48 significant bits, so `n * P1` is exact for |n| < 32, and the
//! subtraction is exact by Sterbenz's lemma), then the Taylor series of sin and cos on
//! [-pi/4, pi/4] to degree 17 and 18 (truncation below 1e-19). Larger arguments go to `std`.

use std::f64::consts::FRAC_2_PI;

/// `pi/2` rounded down to 48 significant bits.
const P1: f64 = 1.5707963267948912;
/// `pi/2 - P1` (the rest, 8.5e-32, is below what an f64 reduction keeps).
const P2: f64 = 5.390302858158119e-15;
/// Beyond this the reduction above is not exact: use `std`.
const FAST_LIMIT: f64 = 40.0;

/// `(sin x, cos x)`, within about 2 ulp of the exact values.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    // Written so that NaN takes the std path too.
    if x.abs().partial_cmp(&FAST_LIMIT) != Some(std::cmp::Ordering::Less) {
        return x.sin_cos();
    }
    // Nearest quadrant (ties away from zero; any neighbour would do as well).
    let n = (x * FRAC_2_PI + 0.5f64.copysign(x)) as i64;
    let nf = n as f64;
    let y = (x - nf * P1) - nf * P2;
    let z = y * y;
    let s = y + y
        * z
        * (-1.0 / 6.0
            + z * (1.0 / 120.0
                + z * (-1.0 / 5040.0
                    + z * (1.0 / 362880.0
                        + z * (-1.0 / 39916800.0
                            + z * (1.0 / 6227020800.0
                                + z * (-1.0 / 1307674368000.0
                                    + z * (1.0 / 355687428096000.0))))))));
    let c = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40320.0
                        + z * (-1.0 / 3628800.0
                            + z * (1.0 / 479001600.0
                                + z * (-1.0 / 87178291200.0
                                    + z * (1.0 / 20922789888000.0
                                        + z * (-1.0 / 6402373705728000.0)))))))));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn sin_cos_agrees_with_std_to_a_few_ulp_over_many_turns() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst: f64 = 0.0;
        for i in 0..1_000_000 {
            // Every quadrant boundary region is sampled densely near the small arguments.
            let x: f64 = if i % 2 == 0 {
                rng.random_range(-FAST_LIMIT..FAST_LIMIT)
            } else {
                rng.random_range(-7.0..7.0)
            };
            let (s, c) = sin_cos(x);
            let (rs, rc) = x.sin_cos();
            worst = worst.max((s - rs).abs()).max((c - rc).abs());
        }
        assert!(worst <= 4.5e-16, "worst difference from std {worst:e}");
    }

    #[test]
    fn sin_cos_is_exact_at_the_special_points_and_falls_back_beyond_its_range() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(std::f64::consts::FRAC_PI_2);
        assert!((s - 1.0).abs() <= 1e-16 && c.abs() <= 1e-16);
        for x in [1e3, -1e6, 12345.678] {
            assert_eq!(sin_cos(x), x.sin_cos());
        }
        assert!(sin_cos(f64::NAN).0.is_nan());
        assert!(sin_cos(f64::INFINITY).1.is_nan());
    }
}
