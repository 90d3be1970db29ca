//! `sin_cos` for forward kinematics, the hottest loop of the planner.
//!
//! std's `sin_cos` calls `sin` and `cos` separately, and libm's `sincos` handles every argument
//! up to 1e308 (Payne-Hanek reduction behind a branch). Joint half-angles are small, so this
//! reduces by multiples of pi/2 with a two-part constant (exact to well below an ulp for
//! |x| < 2^20) and evaluates fdlibm's minimax kernels (k_sin.c, k_cos.c: error below 1 ulp on
//! [-pi/4, pi/4]) once each. Larger or non-finite arguments go to libm.

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
const ROUNDING: f64 = 6_755_399_441_055_744.0;
/// pi/2 split as in fdlibm's `__ieee754_rem_pio2`: PIO2_1 has its low 33 bits zero, so
/// `k * PIO2_1` is exact for |k| < 2^20.
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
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

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() < 1.0e6) {
        return libm::sincos(x);
    }
    // Round to nearest by adding and removing 1.5 * 2^52 (no call: `round` is a libm call
    // without SSE4.1).
    let k = (x * FRAC_2_PI + ROUNDING) - ROUNDING;
    let r = (x - k * PIO2_1) - k * PIO2_1T;
    let z = r * r;
    let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    // fdlibm's cos kernel: 1 - z/2 computed so that the rounding error stays below an ulp.
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c =
        w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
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
    use rand::{Rng, SeedableRng};

    #[test]
    fn sin_cos_agrees_with_std_to_an_ulp_or_two() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut worst: f64 = 0.0;
        for i in 0..2_000_000 {
            let x = match i % 4 {
                0 => rng.random_range(-4.0..4.0),
                1 => rng.random_range(-1e-3..1e-3),
                2 => rng.random_range(-100.0..100.0),
                _ => (i as f64) * std::f64::consts::FRAC_PI_4 * 1e-3, // near quadrant edges
            };
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst <= 4.5e-16, "worst difference {worst:e}");
        for x in [
            0.0,
            -0.0,
            std::f64::consts::PI,
            -std::f64::consts::FRAC_PI_2,
            1e7,
            -3e9,
        ] {
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() <= 1e-15 && (c - x.cos()).abs() <= 1e-15,
                "{x}"
            );
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
    }
}
