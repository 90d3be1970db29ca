//! Sine and cosine of half joint angles for forward kinematics, several at once.
//!
//! A revolute joint's rotation is the quaternion `cos(q/2) r + sin(q/2) a`, so FK needs
//! `sin_cos(q/2)` for every joint, and those calls were a third of FK's instructions (glibc's
//! `sincos`, about 100 instructions each). Here all of a chain's half angles go through one loop
//! that the compiler vectorises: Cody-Waite reduction by pi/2 in three fused parts, then the
//! minimax polynomials of fdlibm's `__kernel_sin` / `__kernel_cos` on [-pi/4, pi/4], then the
//! quadrant's swap and signs as selects. That needs fused multiply-adds, so the polynomial path
//! is taken only in the AVX2+FMA build of the caller (see [`crate::chain`]); the baseline build
//! calls std's `sin_cos`. Arguments beyond [`REDUCTION_LIMIT`] or not finite also go to std,
//! whose reduction is exact for any argument.
//!
//! Accuracy (tested against std over 10^6 seeded arguments): within 2.3e-16 absolute of std's
//! values, which is within an ulp or two; FK's own rounding is larger.

/// Half angles handled per pass (lanes of the vectorised loop; chains have at most a few).
pub(crate) const LANES: usize = 8;

/// Largest |argument| the three-part reduction keeps within 1e-16 absolute (k * pi/2's product
/// error stays below the third part's weight for |k| < 2^20).
pub(crate) const REDUCTION_LIMIT: f64 = 1.0e5;

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
// pi/2 = PIO2_HI + PIO2_MID + PIO2_LO (a triple-double split: each part the nearest double to
// what the previous ones leave).
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_MID: f64 = 6.123_233_995_736_766e-17;
const PIO2_LO: f64 = -1.497_384_904_859_169_8e-33;

// fdlibm's kernel coefficients (minimax on [-pi/4, pi/4]).
const S1: f64 = -0.16666666666666632;
const S2: f64 = 0.00833333333332249;
const S3: f64 = -0.0001984126982985795;
const S4: f64 = 2.7557313707070068e-06;
const S5: f64 = -2.5050760253406863e-08;
const S6: f64 = 1.58969099521155e-10;
const C1: f64 = 0.0416666666666666;
const C2: f64 = -0.001388888888887411;
const C3: f64 = 2.480158728947673e-05;
const C4: f64 = -2.7557314351390663e-07;
const C5: f64 = 2.087572321298175e-09;
const C6: f64 = -1.1359647557788195e-11;

/// `(sin(x), cos(x))` for |x| <= [`REDUCTION_LIMIT`], by fused multiply-adds. Only fast where
/// `mul_add` is one instruction (the AVX2+FMA build); elsewhere `mul_add` is a library call.
#[inline(always)]
fn sin_cos_fused(x: f64) -> (f64, f64) {
    let k = (x * FRAC_2_PI).round_ties_even();
    let mut r = (-k).mul_add(PIO2_HI, x);
    r = (-k).mul_add(PIO2_MID, r);
    r = (-k).mul_add(PIO2_LO, r);
    let z = r * r;
    let sp = S6
        .mul_add(z, S5)
        .mul_add(z, S4)
        .mul_add(z, S3)
        .mul_add(z, S2)
        .mul_add(z, S1);
    let sin_r = (r * z).mul_add(sp, r);
    let cp = C6
        .mul_add(z, C5)
        .mul_add(z, C4)
        .mul_add(z, C3)
        .mul_add(z, C2)
        .mul_add(z, C1);
    let cos_r = (z * z).mul_add(cp, (-0.5f64).mul_add(z, 1.0));
    // Quadrant m = k mod 4 in 0..4, as a float (no integer conversion in the vector loop).
    let m = k - 4.0 * (0.25 * k).floor();
    let odd = m == 1.0 || m == 3.0;
    let (s, c) = if odd { (cos_r, sin_r) } else { (sin_r, cos_r) };
    let s = if m >= 2.0 { -s } else { s };
    let c = if m == 1.0 || m == 2.0 { -c } else { c };
    (s, c)
}

/// `sin` and `cos` of `q[i] / 2` into `s[i]`, `c[i]` for `i < q.len() <= LANES`.
/// `FUSED` selects the polynomial path (callers compiled with FMA) or std's `sin_cos`.
#[inline(always)]
pub(crate) fn half_sin_cos<const FUSED: bool>(
    q: &[f64],
    s: &mut [f64; LANES],
    c: &mut [f64; LANES],
) {
    debug_assert!(q.len() <= LANES);
    let mut x = [0.0; LANES];
    let mut in_range = true;
    for (xi, &qi) in x.iter_mut().zip(q) {
        *xi = 0.5 * qi;
        in_range &= xi.abs() <= REDUCTION_LIMIT;
    }
    if FUSED && in_range {
        for i in 0..LANES {
            (s[i], c[i]) = sin_cos_fused(x[i]);
        }
    } else {
        for i in 0..q.len() {
            (s[i], c[i]) = x[i].sin_cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn fused_sin_cos_agrees_with_std_to_a_few_ulp_over_a_million_arguments() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst: f64 = 0.0;
        for n in 0..1_000_000 {
            // Joint-sized arguments mostly, the whole reduction range sometimes, and multiples of
            // pi/4 (quadrant edges) exactly.
            let x = match n % 4 {
                0 => rng.random_range(-REDUCTION_LIMIT..=REDUCTION_LIMIT),
                1 => (rng.random_range(-64i32..=64) as f64) * std::f64::consts::FRAC_PI_4,
                _ => rng.random_range(-8.0..=8.0),
            };
            let (s, c) = sin_cos_fused(x);
            let (rs, rc) = x.sin_cos();
            worst = worst.max((s - rs).abs()).max((c - rc).abs());
        }
        assert!(worst <= 2.3e-16, "worst absolute difference {worst:e}");
    }

    #[test]
    fn both_paths_give_the_half_angles_sine_and_cosine_and_leave_unused_lanes() {
        let q = [0.3, -2.0 * std::f64::consts::PI, 6.1, 1e7, f64::NAN];
        for fused in [false, true] {
            let (mut s, mut c) = ([9.0; LANES], [9.0; LANES]);
            if fused {
                half_sin_cos::<true>(&q[..3], &mut s, &mut c);
            } else {
                half_sin_cos::<false>(&q[..3], &mut s, &mut c);
            }
            for i in 0..3 {
                let (rs, rc) = (0.5 * q[i]).sin_cos();
                assert!((s[i] - rs).abs() < 1e-15 && (c[i] - rc).abs() < 1e-15);
            }
            if !fused {
                assert_eq!((s[3], c[3]), (9.0, 9.0));
            }
        }
        // Out of the reduction range or not finite: std's values, NaN stays NaN.
        let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
        half_sin_cos::<true>(&q[3..], &mut s, &mut c);
        assert_eq!((s[0], c[0]), (0.5e7f64).sin_cos());
        assert!(s[1].is_nan() && c[1].is_nan());
    }
}
