//! Paden-Kahan style geometric subproblems (after Elias & Wen, "IK-Geo", 2022), the building
//! blocks of the analytic UR solver. `k` is always a unit rotation axis; `rot(k, t)` rotates by
//! `t` radians about it.

use nalgebra::{Matrix3, Vector3};

/// Below this a projected vector is treated as zero (the subproblem is degenerate).
const DEGENERATE: f64 = 1e-12;
/// How far outside [-1, 1] a cosine may be before a subproblem has no solution.
pub(crate) const COS_SLACK: f64 = 1e-9;

/// Rodrigues' rotation matrix about unit axis `k` (one shared sin/cos evaluation).
#[cfg(test)]
pub(crate) fn rot(k: &Vector3<f64>, t: f64) -> nalgebra::Rotation3<f64> {
    let (s, c) = libm::sincos(t);
    nalgebra::Rotation3::from_matrix_unchecked(rot_cs(k, c, s))
}

/// Rodrigues' rotation matrix about unit axis `k` by the angle with cosine `c` and sine `s`.
#[inline]
pub(crate) fn rot_cs(k: &Vector3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let v = 1.0 - c;
    let (x, y, z) = (k.x, k.y, k.z);
    Matrix3::new(
        c + x * x * v,
        x * y * v - z * s,
        x * z * v + y * s,
        y * x * v + z * s,
        c + y * y * v,
        y * z * v - x * s,
        z * x * v - y * s,
        z * y * v + x * s,
        c + z * z * v,
    )
}

/// `p` rotated about unit axis `k` by the angle with cosine `c` and sine `s` (Rodrigues'
/// formula on the vector: cheaper than building the matrix for one product).
#[inline]
pub(crate) fn rotate(k: &Vector3<f64>, c: f64, s: f64, p: &Vector3<f64>) -> Vector3<f64> {
    p * c + k.cross(p) * s + k * (k.dot(p) * (1.0 - c))
}

/// A fixed vector `p` about a fixed unit axis `k`, split so that rotating it by an angle with
/// cosine `c` and sine `s` costs six multiplications: `along + c perp + s cross`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spin {
    along: Vector3<f64>,
    perp: Vector3<f64>,
    cross: Vector3<f64>,
}

impl Spin {
    pub(crate) fn new(k: &Vector3<f64>, p: &Vector3<f64>) -> Self {
        let along = k * k.dot(p);
        Spin {
            along,
            perp: p - along,
            cross: k.cross(p),
        }
    }

    /// `rot(k, t) p` for the angle `t` with cosine `c` and sine `s`.
    #[inline]
    pub(crate) fn at(&self, c: f64, s: f64) -> Vector3<f64> {
        self.along + self.perp * c + self.cross * s
    }
}

/// Subproblem 1: the angle `t` with `rot(k, t) p = q` (least squares when the components of `p`
/// and `q` along `k` differ). `None` when `p` or `q` lies on the axis (any angle fits).
#[cfg(test)]
pub(crate) fn sp1(k: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> Option<f64> {
    sp1_perp(k, &(p - k * k.dot(p)), &(q - k * k.dot(q)))
}

/// [`sp1`] for `pp` and `qp` already perpendicular to `k`.
#[inline]
pub(crate) fn sp1_perp(k: &Vector3<f64>, pp: &Vector3<f64>, qp: &Vector3<f64>) -> Option<f64> {
    if pp.norm_squared() < DEGENERATE * DEGENERATE || qp.norm_squared() < DEGENERATE * DEGENERATE {
        return None;
    }
    Some(atan2(k.dot(&pp.cross(qp)), pp.dot(qp)))
}

/// [`sp1`] with the cosine and sine of the angle as well.
#[cfg(test)]
pub(crate) fn sp1_root(k: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> Option<Root> {
    sp1_root_perp(k, &(p - k * k.dot(p)), &(q - k * k.dot(q)))
}

/// [`sp1_perp`] with the cosine and sine of the angle as well.
#[inline]
pub(crate) fn sp1_root_perp(
    k: &Vector3<f64>,
    pp: &Vector3<f64>,
    qp: &Vector3<f64>,
) -> Option<Root> {
    if pp.norm_squared() < DEGENERATE * DEGENERATE || qp.norm_squared() < DEGENERATE * DEGENERATE {
        return None;
    }
    let (y, x) = (k.dot(&pp.cross(qp)), pp.dot(qp));
    let r = (x * x + y * y).sqrt();
    Some(Root {
        t: atan2(y, x),
        c: x / r,
        s: y / r,
    })
}

/// An angle `t` (not wrapped) with its cosine `c` and sine `s`, so that rotations by it need no
/// further trigonometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Root {
    pub t: f64,
    pub c: f64,
    pub s: f64,
}

/// The solutions of subproblem 4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Sp4 {
    /// Two angles `phi + alpha` and `phi - alpha`, and how many of them are distinct (1 when the
    /// root is double: `2 alpha` within 1e-12 of a multiple of 2 pi).
    Two([Root; 2], usize),
    /// No angle satisfies the equation.
    None,
    /// Every angle does (the left side does not depend on `t`).
    Degenerate,
}

/// Subproblem 4: the angles `t` with `h . rot(k, t) p = d` (`h` need not be unit).
#[inline]
pub(crate) fn sp4(h: &Vector3<f64>, k: &Vector3<f64>, p: &Vector3<f64>, d: f64) -> Sp4 {
    let kp = k.dot(p);
    let a = h.dot(&(p - k * kp));
    let b = h.dot(&k.cross(p));
    let c = h.dot(k) * kp;
    let r = (a * a + b * b).sqrt();
    if r < DEGENERATE {
        return Sp4::Degenerate;
    }
    sp4_phase(atan2(b, a), a / r, b / r, (d - c) / r)
}

/// Subproblem 4 written `cos(t - phi) = cos_alpha`, for `phi` with cosine `c_phi` and sine
/// `s_phi` (callers whose `h`, `k` and `p` are fixed precompute them).
#[inline]
pub(crate) fn sp4_phase(phi: f64, c_phi: f64, s_phi: f64, cos_alpha: f64) -> Sp4 {
    if cos_alpha.abs() > 1.0 + COS_SLACK {
        return Sp4::None;
    }
    let ca = cos_alpha.clamp(-1.0, 1.0);
    // (1 - c)(1 + c) keeps its precision where c is near +-1.
    let sa = ((1.0 - ca) * (1.0 + ca)).sqrt();
    let alpha = libm::acos(ca);
    let (cc, ss, sc, cs) = (c_phi * ca, s_phi * sa, s_phi * ca, c_phi * sa);
    let plus = Root {
        t: phi + alpha,
        c: cc - ss,
        s: sc + cs,
    };
    let minus = Root {
        t: phi - alpha,
        c: cc + ss,
        s: sc - cs,
    };
    let distinct = if wrap(2.0 * alpha).abs() < 1e-12 {
        1
    } else {
        2
    };
    Sp4::Two([plus, minus], distinct)
}

/// `atan2(y, x)` in [-pi, pi], within about 2 ulp of libm's: the ratio of the smaller to the
/// larger magnitude `t` in [0, 1] is reduced by the nearest breakpoint `b = k / 8`
/// (`atan t = atan b + atan u`, `u = (t - b) / (1 + t b)`, `|u| <= 1/16`, `t - b` exact by
/// Sterbenz's lemma), and `atan u` is its Taylor series to `u^15` (truncation below 2^-68
/// relative). Fewer and more predictable branches than libm's five-way range split (the
/// goals' angles are random). Non-finite or all-zero arguments go to libm.
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if !(ax < f64::INFINITY && ay < f64::INFINITY) || (ax == 0.0 && ay == 0.0) {
        return libm::atan2(y, x);
    }
    let swap = ay > ax;
    let t = ax.min(ay) / ax.max(ay);
    let k = (t * 8.0 + 0.5) as usize;
    let b = k as f64 * 0.125;
    let u = (t - b) / (1.0 + t * b);
    let z = u * u;
    let z2 = z * z;
    let z4 = z2 * z2;
    let poly = (-1.0 / 3.0 + z * (1.0 / 5.0))
        + z2 * (-1.0 / 7.0 + z * (1.0 / 9.0))
        + z4 * ((-1.0 / 11.0 + z * (1.0 / 13.0)) + z2 * (-1.0 / 15.0));
    let mut a = ATAN_EIGHTHS[k] + (u + (u * z * poly + ATAN_EIGHTHS_LO[k]));
    // pi/2 -+ a for |y| > |x| (pi - (pi/2 - a) = pi/2 + a when x < 0), else a or pi - a; each
    // with the rest of the constant below an f64 added last.
    let negative_x = x.is_sign_negative();
    if swap {
        let a_signed = if negative_x { a } else { -a };
        a = (FRAC_PI_2 + a_signed) + 6.123233995736766e-17;
    } else if negative_x {
        a = (PI - a) + 1.2246467991473532e-16;
    }
    a.copysign(y)
}

/// `atan(k / 8)` for k = 0..8, and the rest of each below an f64 (computed to 60 digits).
const ATAN_EIGHTHS: [f64; 9] = [
    0.0,
    0.12435499454676144,
    0.24497866312686414,
    0.35877067027057225,
    0.4636476090008061,
    0.5585993153435624,
    0.6435011087932844,
    0.7188299996216245,
    std::f64::consts::FRAC_PI_4,
];
const ATAN_EIGHTHS_LO: [f64; 9] = [
    0.0,
    -3.1253241424539383e-18,
    1.0698755618734451e-17,
    -2.4623815582638635e-17,
    2.2698777452961687e-17,
    -5.4556305485916264e-18,
    1.5834785051444286e-17,
    -2.1478388444456983e-17,
    3.061616997868383e-17,
];

/// Wraps an angle into (-pi, pi]. Subproblem angles are sums of a few atan2 values, so a loop
/// of subtractions is exact and cheaper than `rem_euclid` (an fmod call).
#[inline]
pub(crate) fn wrap(mut t: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if !t.is_finite() {
        return t;
    }
    while t > PI {
        t -= TAU;
    }
    while t <= -PI {
        t += TAU;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn unit(rng: &mut impl Rng) -> Vector3<f64> {
        Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize()
    }

    #[test]
    fn subproblem_1_recovers_the_rotation_angle() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for _ in 0..1000 {
            let k = unit(&mut rng);
            let p = unit(&mut rng) * 0.7;
            let t = rng.random_range(-3.1..3.1);
            let q = rot(&k, t) * p;
            let got = sp1(&k, &p, &q).unwrap();
            assert!((wrap(got - t)).abs() < 1e-9, "{got} vs {t}");
            let root = sp1_root(&k, &p, &q).unwrap();
            assert_eq!(root.t, got);
            assert!((root.c - t.cos()).abs() < 1e-9 && (root.s - t.sin()).abs() < 1e-9);
        }
    }

    #[test]
    fn subproblem_4_solutions_satisfy_the_equation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        for _ in 0..1000 {
            let (h, k, p) = (unit(&mut rng), unit(&mut rng), unit(&mut rng));
            let t = rng.random_range(-3.1..3.1);
            let d = h.dot(&(rot(&k, t) * p));
            match sp4(&h, &k, &p, d) {
                Sp4::Two([a, b], _) => {
                    for r in [a, b] {
                        assert!((h.dot(&(rot(&k, r.t) * p)) - d).abs() < 1e-9);
                        assert!((r.c - r.t.cos()).abs() < 1e-12, "{r:?}");
                        assert!((r.s - r.t.sin()).abs() < 1e-12, "{r:?}");
                    }
                    assert!(wrap(a.t - t).abs() < 1e-6 || wrap(b.t - t).abs() < 1e-6);
                }
                other => panic!("expected two solutions, got {other:?}"),
            }
        }
        let z = Vector3::z();
        assert_eq!(sp4(&z, &z, &Vector3::x(), 0.5), Sp4::Degenerate);
        assert_eq!(sp4(&Vector3::x(), &z, &Vector3::x(), 2.0), Sp4::None);
    }

    #[test]
    fn rot_is_the_axis_angle_rotation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let k = unit(&mut rng);
            let t = rng.random_range(-7.0..7.0);
            let reference =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(k), t);
            assert!((rot(&k, t).matrix() - reference.matrix()).amax() < 1e-14);
            let p = unit(&mut rng);
            assert!((rotate(&k, t.cos(), t.sin(), &p) - reference * p).amax() < 1e-14);
            assert!((Spin::new(&k, &p).at(t.cos(), t.sin()) - reference * p).amax() < 1e-14);
        }
    }

    #[test]
    fn atan2_agrees_with_libm_to_a_few_ulp_in_every_quadrant() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut worst: f64 = 0.0;
        for i in 0..1_000_000 {
            let scale = [1.0, 1e-9, 1e6][i % 3];
            let (y, x): (f64, f64) = (
                rng.random_range(-1.0..1.0) * scale,
                rng.random_range(-1.0..1.0) * scale,
            );
            let (got, want) = (atan2(y, x), libm::atan2(y, x));
            worst = worst.max((got - want).abs() / want.abs().max(1e-300));
        }
        assert!(
            worst < 5e-16,
            "worst relative difference from libm {worst:e}"
        );
        for (y, x) in [
            (0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, -0.0),
            (1.0, 1.0),
            (-1.0, -1.0),
            (0.0, 0.0),
            (f64::NAN, 1.0),
            (f64::INFINITY, 1.0),
        ] {
            let (got, want) = (atan2(y, x), libm::atan2(y, x));
            assert!(
                got == want || (got.is_nan() && want.is_nan()) || (got - want).abs() <= 2.3e-16,
                "atan2({y}, {x}) = {got}, libm {want}"
            );
        }
    }

    #[test]
    fn wrap_lands_in_minus_pi_to_pi() {
        use std::f64::consts::PI;
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
    }
}
