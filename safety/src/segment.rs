//! Certified continuous check of a straight joint-space segment by conservative advancement.
//!
//! # The bound
//! On the segment `q(t) = qa + t (qb - qa)`, `t` in [0, 1], a point `p` of a robot body moves
//! with speed `|dp/dt| <= sum_k |dq_k| dist(p, axis_k)` (revolute joints `k` upstream of the
//! body; a prismatic joint adds `|dq_k|`). With the body's bounding sphere (centre `c`, radius
//! `r`), `dist(p, axis_k) <= rho_k + r` where `rho_k` is the distance of `c` from joint k's axis.
//! `rho_k` changes along the segment only through joints `m > k`, at a rate of at most
//! `C_k = sum_{m>k} |dq_m| L_m`, where `L_m` bounds the distance of `c` from joint m's origin at
//! every configuration (sum of the fixed link offsets, see `collision_model::joint_reach`). So
//! over `[t, t + tau]` no point of the body moves farther than
//!
//! `D(tau) = min(A tau + B tau^2 / 2, A_s tau)`, with `A = sum_k |dq_k| (rho_k(t) + r)`,
//! `B = sum_k |dq_k| C_k` and the static `A_s = sum_k |dq_k| (L_k + r)`.
//!
//! # Capsule terms
//! The body also lies within its bounding capsule (segment `e_a e_b`, radius `r_c`, `bounds.rs`):
//! `dist(p, axis_k) <= max(dist(e_a, axis_k), dist(e_b, axis_k)) + r_c` (the distance to a line
//! is convex along the segment), and an end point's distance to axis k changes only through
//! joints `m > k`, at a rate of at most `C2_k = sum_{m>k} |dq_m| (L_m + h)` with `h` the larger
//! distance of the two ends from the sphere centre. So `A2 tau + B2 tau^2 / 2` with
//! `A2 = sum_k |dq_k| (max(rho_k(e_a), rho_k(e_b)) + r_c)` and `B2 = sum_k |dq_k| C2_k` bounds the
//! motion too, and `D(tau)` is the smallest of the three. It is the smaller one for a link that
//! turns about an axis along its own length (the sphere counts half the length as lever arm).
//!
//! # Self pairs: motion relative to the upstream body
//! The distance between two robot bodies with frames `f_i <= f_j` is the same measured in body
//! i's moving frame (a rigid motion preserves distances). In that frame body i is fixed and body
//! j moves only through the joints `k` in `[f_i, f_j)` (the upstream joints `k < f_i` move both
//! rigidly): a point of j moves relative to i with speed at most
//! `sum_{k in [f_i, f_j)} |dq_k| dist(p, axis_k)`, the distances to the joint axes being the same
//! in any frame. `rho_k` still changes only through joints `m > k` (all in `[f_i, f_j)` when
//! `k >= f_i`), so the bound of the previous section holds with every sum restricted to
//! `k >= f_i`: `D_ij(tau) = min(A' tau + B' tau^2 / 2, A'_s tau)` with `A'`, `B'`, `A'_s` the
//! sums for body j over `k >= f_i` only, and body i contributing nothing. (Bodies on the same
//! frame never move relative to each other: `D_ij = 0`.) This is much smaller than
//! `D_i + D_j` of the world-frame bounds, which counts the common upstream motion twice.
//!
//! # Near part: the moving body's points close to the other side
//! The bounds above hold for every point of the moving body, so a long link (the upper arm,
//! 1.2 m across its bounding sphere) turning about a joint near its end advances in tiny steps
//! against a body near that joint even when the points close to that body barely move. A
//! second bound counts only the points that can matter. Let the other side (the obstacle, or
//! the upstream body of a self pair, fixed in the frame the motion is measured in) lie in the
//! ball of centre `o` and radius `H` (its bounding sphere), and let `d` bound the pair's
//! distance from below at `t`. For a radius `R`, split the moving body's points at `t`:
//! - a point farther than `R` from `o` is farther than `R - H` from the other side, and moves
//!   at most `D(tau)` (the bound above): it stays at least `margin` away while
//!   `R >= H + margin + D(tau)`;
//! - a point `p` within `R` of `o` has `dist(p, axis_k) <= rho_k(o) + R` at `t` (`rho_k(o)` the
//!   distance of `o` from joint k's axis), growing at most at the rate
//!   `C'_k = sum_{m>k} |dq_m| (L_m + r)` (as `C_k` above, for any point of the body's sphere),
//!   so it moves at most `D_n(tau) = tau sum_k |dq_k| (rho_k(o) + R) + tau^2 / 2 sum_k |dq_k| C'_k`
//!   (a prismatic joint adds `|dq_k| tau`), and stays at least `margin` away while
//!   `D_n(tau) <= d - margin`.
//!
//! With `R = H + margin + D(tau)` both hold when `D_n(tau) <= d - margin`; `D_n` grows with
//! `tau` and `D_n(lambda tau) <= lambda D_n(tau)` for `lambda` in [0, 1] (no constant term), so a
//! trial step shrunk by `(d - margin) / D_n(tau)` is a valid one. The sums run over the joints
//! between the two sides (all upstream joints against an obstacle). A pair advances by the
//! larger of the two steps: each alone is a valid horizon.
//!
//! # Advancement with per-pair horizons
//! `D(tau)`, computed at `t`, bounds the motion over `[t, t + tau]` for every `tau >= 0`. A pair
//! (`D` the world-frame bound of the body for an obstacle, the relative bound `D_ij` for a self
//! pair) with distance `d` at `t` (exact, from the narrow phase) is therefore proven at least
//! `margin` apart up to its horizon `t + tau`, `D(tau) = d - margin`. Each pair keeps its own
//! horizon: the check jumps to the earliest horizon and re-evaluates only the pairs whose
//! horizon it reached (the others stay proven), so a pair far away costs one query per segment
//! instead of one per step of the closest pair. The horizons of a pair follow each other without
//! gaps, so every pair is proven on `[0, t]` at every `t` the check reaches.
//!
//! Candidates: every checked self pair, and the obstacles whose AABB gap to a body at `t = 0` is
//! below `D(1) + margin + tolerance` of that body (the others cannot come within the margin
//! anywhere on the segment, by their AABB gap or bounding-volume bound). A pair whose lower
//! bound (the larger of the AABB gap and the bounding capsule/sphere gap of `bounds.rs`) proves
//! it clear for the rest of the segment, or whose narrow phase finds it beyond its reach over
//! the rest, needs no further query; a pair whose lower bound alone proves it clear for at least
//! a quarter of the rest advances on that bound (a horizon from a lower bound of the distance is
//! as valid as one from the exact distance, only shorter) without a narrow-phase query. A pair
//! re-evaluated after a narrow-phase query first tries the support gap along its last normal
//! (two support points, a lower bound of its distance for any direction, `narrow.rs`) and
//! advances on it while it is at least half the last exact gap; otherwise, and
//! whenever it is within the margin, the narrow phase runs. The segment is [`SegmentCheck::Safe`] when the earliest
//! horizon reaches 1, and [`SegmentCheck::Unsafe`] as soon as a pair comes within `tolerance`
//! (default 1e-6 m) of the margin (every pair is proven on `[0, t_start]`): configurations closer
//! than `margin + tolerance` are reported unsafe, so the check is conservative by at most
//! `tolerance`, and exact otherwise up to the bound and the narrow phase's accuracy (about
//! 1e-9 m), not up to a sampling resolution.
//!
//! `t_end` of the unsafe interval (a report for people, not part of the certificate) is a
//! sampled `t` where the configuration is valid again with the sample before it (at
//! `interval_resolution`) invalid: found by galloping forward from `t_start` (steps of ten times
//! `interval_resolution`, doubling; samples that the motion bound proves still too close are
//! skipped without a query), then bisecting the last step down to `interval_resolution`. A
//! valid window shorter than a step may be stepped over, so the reported interval can be larger
//! than the first unsafe interval, never shorter. A sample is invalid as soon as the last pair
//! found too close still is: its two witness points, carried with their bodies, are points of
//! the two sides, so when they are closer than the margin the pair is too (no narrow phase);
//! otherwise that pair's narrow phase decides. A sample is valid when no pair the advancement
//! has not proven clear there (a pair's horizon lies beyond the sample, an obstacle out of
//! reach on the whole segment) is closer than the margin.

use std::cell::RefCell;

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector;
use parry3d_f64::partitioning::TraversalAction;
use prophet_ik::Motion;

use crate::clearance::{aabb_gap, prunable, Hit, Scratch, Violation, Witness};
use crate::collision_model::Body;
use crate::gjk::WarmStart;
use crate::narrow;
use crate::shape::point_to_vector;
use crate::world::CollisionWorld;

/// A pair whose bounding-volume lower bound alone proves it clear for at least this fraction of
/// the rest of the segment advances on that bound without a narrow-phase query.
const BOUND_STEP_FRACTION: f64 = 0.25;

/// A pair re-evaluated at a new `t` advances on the support gap along its last normal instead
/// of a narrow-phase query while that gap is at least this fraction of its last exact gap.
const REUSE_FRACTION: f64 = 0.5;

/// The end of an unsafe interval is first searched at this many times `interval_resolution`
/// (see `unsafe_end`).
const COARSE: f64 = 10.0;

/// Settings of the certified segment check.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSettings {
    /// A pair within `margin + tolerance` is unsafe (m, default 1e-6).
    pub tolerance: f64,
    /// Advancement steps before giving up and reporting unsafe (default 100,000).
    pub max_steps: usize,
    /// Sampling resolution in `t` of the end of an unsafe interval (default 1e-3; searched first
    /// with larger steps, see the module doc).
    pub interval_resolution: f64,
}

impl Default for SegmentSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-6,
            max_steps: 100_000,
            interval_resolution: 1e-3,
        }
    }
}

impl SegmentSettings {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(format!(
                "tolerance must be finite and > 0, got {}",
                self.tolerance
            ));
        }
        if self.max_steps == 0 {
            return Err("max_steps must be > 0".into());
        }
        if !(self.interval_resolution > 0.0 && self.interval_resolution <= 1.0) {
            return Err(format!(
                "interval_resolution must be in (0, 1], got {}",
                self.interval_resolution
            ));
        }
        Ok(())
    }
}

/// Result of a certified segment check.
#[derive(Debug, Clone, PartialEq)]
pub enum SegmentCheck {
    /// Proven: every configuration of the segment keeps at least `margin` from everything
    /// checked.
    Safe {
        /// A certified lower bound of the clearance along the segment (>= margin).
        min_clearance_lower_bound: f64,
        /// The smallest exact distance met at the advancement points (an upper bound of the
        /// segment's minimum clearance), with its `t` and witness; infinite when nothing came
        /// into range.
        min_clearance_seen: f64,
        at_t: f64,
        witness: Option<Witness>,
        /// Advancement steps taken.
        steps: usize,
    },
    /// Some configuration in `[t_start, t_end]` may come closer than `margin`; `witness` is the
    /// closest (deepest) pair at `t_start`.
    Unsafe {
        t_start: f64,
        t_end: f64,
        witness: Witness,
    },
}

impl SegmentCheck {
    pub fn is_safe(&self) -> bool {
        matches!(self, SegmentCheck::Safe { .. })
    }
}

/// A checked pair of the advancement and the `t` up to which it is proven clear.
#[derive(Debug, Clone, Copy)]
struct PairHorizon {
    body: usize,
    obstacle: Option<usize>,
    other: Option<usize>,
    horizon: f64,
    /// The pair's last normal in the first body's frame (GJK's start at the next query).
    normal: Option<Vector>,
    /// The pair's distance minus the margin at its last narrow-phase query.
    gap: f64,
    /// The pair's last GJK simplex (the next query's start, `gjk.rs`).
    warm: WarmStart,
}

/// A pair too close at some sample of the unsafe-interval search, with its two witness points
/// in the frames of their sides (the body's parry frame; the world for an obstacle): material
/// points of the two sides, wherever the bodies go.
#[derive(Debug, Clone, Copy)]
struct Witnessed {
    violation: Violation,
    local_a: Vector,
    local_b: Vector,
}

impl Witnessed {
    /// The violation found at the placed configuration, its witness points made local.
    fn of(s: &Scratch, v: Violation) -> Self {
        Witnessed {
            violation: v,
            local_a: s.poses[v.body].inverse_transform_point(v.hit.pa),
            local_b: match v.other_body {
                Some(j) => s.poses[j].inverse_transform_point(v.hit.pb),
                None => v.hit.pb,
            },
        }
    }

    /// The witness points carried to the placed configuration (the pair's bodies placed).
    fn carry(&self, s: &Scratch) -> (Vector, Vector) {
        let v = self.violation;
        let pa = s.poses[v.body].transform_point(self.local_a);
        let pb = match v.other_body {
            Some(j) => s.poses[j].transform_point(self.local_b),
            None => self.local_b,
        };
        (pa, pb)
    }

    /// The pair when its witness points, carried to `pa` and `pb` with their sides
    /// ([`Self::carry`]), are closer than `margin`: the signed distance of two
    /// sets is at most the distance of any point of one to any point of the other, so the pair
    /// is closer than `margin` too. The hit's points are the carried ones, its normal their
    /// direction and its distance `-inf` (a lower bound, `Violation`).
    fn carried(&self, pa: Vector, pb: Vector, margin: f64) -> Option<Self> {
        let v = self.violation;
        let d = (pb - pa).length();
        if !(d < margin) {
            return None;
        }
        let n = if d > 0.0 { (pb - pa) / d } else { Vector::ZERO };
        Some(Witnessed {
            violation: Violation {
                hit: Hit {
                    dist: f64::NEG_INFINITY,
                    pa,
                    pb,
                    n,
                },
                ..v
            },
            ..*self
        })
    }
}

/// What the advancement proved when it stops on an unsafe pair, for the search of the
/// interval's end: every candidate pair with the `t` up to which it is proven at least `margin`
/// apart (the other obstacles are out of reach on the whole segment), and a flag per body for
/// the bodies placed at the current sample.
struct Proven<'a> {
    pairs: &'a [PairHorizon],
    placed: &'a mut [bool],
}

/// What the galloping search of [`CollisionWorld::first_valid`] found: the first valid sample,
/// the (invalid) sample before it, the `t` before which every configuration after the last
/// queried invalid sample is proven invalid, and the last pair found too close.
#[derive(Debug, Clone, Copy)]
struct Gallop {
    invalid: f64,
    valid: f64,
    invalid_before: f64,
    last: Option<Witnessed>,
}

/// Largest `tau` with `min(a tau + b tau^2 / 2, a_s tau) <= gap`.
#[inline]
fn step_for(a: f64, b: f64, a_s: f64, gap: f64) -> f64 {
    let t1 = if b > 0.0 {
        2.0 * gap / (a + (a * a + 2.0 * b * gap).sqrt())
    } else if a > 0.0 {
        gap / a
    } else {
        f64::INFINITY
    };
    let t2 = if a_s > 0.0 { gap / a_s } else { f64::INFINITY };
    t1.max(t2)
}

/// `D(tau)` of a body.
#[inline]
fn reach_in(a: f64, b: f64, a_s: f64, tau: f64) -> f64 {
    if !tau.is_finite() {
        return f64::INFINITY;
    }
    (a * tau + 0.5 * b * tau * tau).min(a_s * tau)
}

/// The motion bound of a body (or of a self pair's downstream body relative to the upstream
/// one): `D(tau) = min(A tau + B tau^2 / 2, A2 tau + B2 tau^2 / 2, A_s tau)`, the second term
/// from the body's bounding capsule (module doc, "Capsule terms").
#[derive(Debug, Clone, Copy)]
struct Speed {
    a: f64,
    b: f64,
    a_s: f64,
    a2: f64,
    b2: f64,
}

impl Speed {
    /// Largest `tau` with `D(tau) <= gap` (each bound alone bounds the motion).
    #[inline]
    fn step(&self, gap: f64) -> f64 {
        step_for(self.a, self.b, self.a_s, gap).max(step_for(self.a2, self.b2, self.a_s, gap))
    }

    /// `D(tau)`.
    #[inline]
    fn reach(&self, tau: f64) -> f64 {
        reach_in(self.a, self.b, self.a_s, tau).min(reach_in(self.a2, self.b2, self.a_s, tau))
    }
}

/// The near-part bound of a pair (module doc, "Near part"): `D_n(tau) = tau (alpha + beta R) +
/// gamma tau^2 / 2` for the moving body's points within `R` of the other side's centre, whose
/// radius is `h`.
#[derive(Debug, Clone, Copy)]
struct Near {
    alpha: f64,
    beta: f64,
    gamma: f64,
    h: f64,
}

impl Near {
    /// `D_n(tau)` with `R = h + margin + D(tau)`.
    #[inline]
    fn reach(&self, far: &Speed, margin: f64, tau: f64) -> f64 {
        let r = self.h + margin + far.reach(tau);
        tau * (self.alpha + self.beta * r) + 0.5 * self.gamma * tau * tau
    }

    /// The larger of `floor` and [`Near::step`]: the latter is at most `gap / p` (`D_n(tau) >=
    /// p tau`, `p` below), and is not computed when that is at most `floor`.
    #[inline]
    fn step_beyond(&self, far: &Speed, margin: f64, gap: f64, floor: f64) -> f64 {
        let p = self.alpha + self.beta * (self.h + margin);
        if !(gap > floor * p) {
            return floor;
        }
        floor.max(self.step(far, margin, gap))
    }

    /// A `tau` with `D_n(tau) <= gap` (`R` as in [`Near::reach`]). With `D(tau) <= a tau + b
    /// tau^2 / 2` (the whole-body bound's sphere form or its capsule form),
    /// `D_n(tau) <= p tau + q tau^2 + c tau^3`. Its root lies below `u`, one Newton step on
    /// that convex cubic from the root of `p tau + q tau^2` (which lies above it), so
    /// `c tau^3 <= c u tau^2` there and the root of `p tau + (q + c u) tau^2 = gap` is a valid
    /// step; so is the root from the static form
    /// `D(tau) <= a_s tau` (no cubic term), and the largest of the three is taken (shrunk by
    /// `gap / D_n(tau)` while rounding leaves it too long: `D_n` has no constant term, so
    /// `D_n(lambda tau) <= lambda D_n(tau)` for `lambda <= 1`; 0 if still too long).
    #[inline]
    fn step(&self, far: &Speed, margin: f64, gap: f64) -> f64 {
        let p = self.alpha + self.beta * (self.h + margin);
        if !(p > 0.0 && gap > 0.0) {
            return 0.0;
        }
        let root = |q: f64| {
            if q > 0.0 {
                2.0 * gap / (p + (p * p + 4.0 * q * gap).sqrt())
            } else {
                gap / p
            }
        };
        // From a quadratic form `D(tau) <= a tau + b tau^2 / 2`.
        let from = |a: f64, b: f64| {
            let (q, c) = (self.beta * a + 0.5 * self.gamma, 0.5 * self.beta * b);
            // One Newton step on the convex cubic from the quadratic root (above the cubic's
            // root) stays above it.
            let t = root(q);
            let g = p * t + q * t * t + c * t * t * t - gap;
            let u = (t - g / (p + 2.0 * q * t + 3.0 * c * t * t)).min(t);
            root(q + c * u)
        };
        // The static form `D(tau) <= a_s tau` gives `p tau + (beta a_s + gamma / 2) tau^2`, no
        // cubic term.
        let tau = from(far.a, far.b)
            .max(from(far.a2, far.b2))
            .max(root(self.beta * far.a_s + 0.5 * self.gamma));
        let mut tau = tau;
        for _ in 0..4 {
            let f = self.reach(far, margin, tau);
            if f <= gap {
                return tau;
            }
            tau *= (gap / f) * (1.0 - 1e-12);
        }
        0.0
    }
}

/// The per-thread buffers of the segment check, reused from call to call (a check allocates
/// nothing once they have grown): the joint steps, the joints' world axes at the placed
/// configuration, each body's motion bounds, the candidate pairs.
///
/// The configuration terms are computed when first asked for at a placement (a new set of
/// joint frames, numbered by `stamp`): an entry is current when its stamp is `stamp`.
#[derive(Debug, Default)]
struct Buffers {
    /// `|qb_k - qa_k|` per joint.
    dq: Vec<f64>,
    /// The current placement's number ([`CollisionWorld::new_placement`]).
    stamp: u64,
    /// Per joint at the placement `axes_stamp[k]`: its axis direction and a point of it in the
    /// world (`None` for a prismatic joint).
    axes: Vec<Option<(Vector, Vector)>>,
    axes_stamp: Vec<u64>,
    /// Per body `bi` and frame `lo` (entry `bi * (dof + 1) + lo`): the body's motion bound
    /// relative to frame `lo` (`lo = 0`: the world). `b`, `b2` and `a_s` depend on the segment
    /// only ([`CollisionWorld::segment_terms`]); `a` and `a2` on the placement too
    /// ([`CollisionWorld::body_speed`]): current at placement `speed_stamp[bi]` for every
    /// `lo >= speed_lo[bi]`.
    speeds: Vec<Speed>,
    speed_stamp: Vec<u64>,
    speed_lo: Vec<usize>,
    /// Per body and frame (as `speeds`): the terms of the near-part bound that depend on the
    /// segment only, `beta`, `gamma` and the prismatic joints' part of `alpha`
    /// ([`CollisionWorld::near_terms`]).
    near: Vec<(f64, f64, f64)>,
    pairs: Vec<PairHorizon>,
    placed: Vec<bool>,
    /// The obstacles within reach of the robot at the start of the segment.
    obstacles: Vec<u32>,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

const NO_SPEED: Speed = Speed {
    a: 0.0,
    b: 0.0,
    a_s: 0.0,
    a2: 0.0,
    b2: 0.0,
};

impl CollisionWorld {
    /// CERTIFIED: whether no configuration on the straight joint segment `qa -> qb` comes closer
    /// than `margin` (m) to an obstacle or to a checked link (default [`SegmentSettings`]).
    ///
    /// # Panics
    /// When `qa` or `qb` has the wrong length.
    pub fn segment_is_safe(&self, qa: &[f64], qb: &[f64], margin: f64) -> SegmentCheck {
        self.segment_is_safe_with(qa, qb, margin, &SegmentSettings::default())
    }

    /// [`CollisionWorld::segment_is_safe`] with explicit settings.
    pub fn segment_is_safe_with(
        &self,
        qa: &[f64],
        qb: &[f64],
        margin: f64,
        settings: &SegmentSettings,
    ) -> SegmentCheck {
        assert_eq!(qa.len(), self.dof(), "qa has the wrong length");
        assert_eq!(qb.len(), self.dof(), "qb has the wrong length");
        self.with_buffers(qa, qb, |s, g| self.advance(s, g, qa, qb, margin, settings))
    }

    /// Runs `f` with the per-thread scratch and segment buffers, the latter holding the terms
    /// of segment `qa -> qb` that do not depend on the configuration.
    fn with_buffers<R>(
        &self,
        qa: &[f64],
        qb: &[f64],
        f: impl FnOnce(&mut Scratch, &mut Buffers) -> R,
    ) -> R {
        self.with_scratch(|s| {
            BUFFERS.with(|g| {
                let g = &mut *g.borrow_mut();
                self.segment_terms(g, qa, qb);
                f(s, g)
            })
        })
    }

    /// The terms of every body's motion bounds that depend on the segment only (see
    /// [`Buffers`]): suffix sums over the joints `k >= lo` from the body's frame down, as the
    /// module doc's `B`, `B2`, `A_s`, and the near part's `beta`, `gamma`.
    fn segment_terms(&self, g: &mut Buffers, qa: &[f64], qb: &[f64]) {
        let joints = self.chain.joints();
        let dof = self.dof();
        let stride = dof + 1;
        g.dq.clear();
        g.dq.extend(qa.iter().zip(qb).map(|(a, b)| (b - a).abs()));
        g.axes.resize(dof, None);
        g.axes_stamp.resize(dof, 0);
        g.speed_stamp.resize(self.bodies.len(), 0);
        g.speed_lo.resize(self.bodies.len(), 0);
        g.speeds.clear();
        g.speeds.resize(self.bodies.len() * stride, NO_SPEED);
        g.near.clear();
        g.near.resize(self.bodies.len() * stride, (0.0, 0.0, 0.0));
        g.placed.resize(self.bodies.len(), false);
        for (bi, body) in self.bodies.iter().enumerate() {
            let base = bi * stride;
            let r = body.sphere_radius;
            // How far the bounding capsule's ends are from the sphere centre (their reach is
            // the centre's plus that): both fixed in the body.
            let h = {
                let (a, b) = (body.capsule.a, body.capsule.b);
                let c = body.local.inverse() * body.sphere_center;
                let c = point_to_vector(&c);
                (a - c).length().max((b - c).length())
            };
            // Suffix sums of |dq_m| L_m (C_k), |dq_m| (L_m + h) (C2_k) and |dq_m| (L_m + r)
            // (the near part's C'_k) over m > k, from the last joint down.
            let (mut b, mut a_s, mut b2) = (0.0, 0.0, 0.0);
            let (mut c_k, mut c2_k, mut cn_k) = (0.0, 0.0, 0.0);
            let (mut beta, mut gamma, mut alpha_p) = (0.0, 0.0, 0.0);
            for k in (0..body.frame).rev() {
                let dqk = g.dq[k];
                match joints[k].motion {
                    Motion::Rotation => {
                        a_s += dqk * (body.reach[k] + r);
                        b += dqk * c_k;
                        b2 += dqk * c2_k;
                        c_k += dqk * body.reach[k];
                        c2_k += dqk * (body.reach[k] + h);
                        beta += dqk;
                        gamma += dqk * cn_k;
                        cn_k += dqk * (body.reach[k] + r);
                    }
                    Motion::Translation => {
                        a_s += dqk;
                        c_k += dqk;
                        c2_k += dqk;
                        alpha_p += dqk;
                        cn_k += dqk;
                    }
                }
                g.speeds[base + k] = Speed {
                    a: 0.0,
                    b,
                    a_s,
                    a2: 0.0,
                    b2,
                };
                g.near[base + k] = (beta, gamma, alpha_p);
            }
        }
    }

    /// Starts a new placement: the joint frames in the scratch have changed, so every
    /// configuration term in the buffers is out of date.
    fn new_placement(&self, g: &mut Buffers) {
        g.stamp += 1;
    }

    /// Joint `k`'s world axis at the placement (joint frames in the scratch): its direction
    /// and a point of it, `None` for a prismatic joint.
    #[inline]
    fn axis(&self, s: &Scratch, g: &mut Buffers, k: usize) -> Option<(Vector, Vector)> {
        if g.axes_stamp[k] != g.stamp {
            let joint = &self.chain.joints()[k];
            g.axes[k] = match joint.motion {
                Motion::Rotation => {
                    let f = &s.joints[k + 1];
                    let axis = f.rotation * joint.axis.into_inner();
                    let o = f.translation.vector;
                    Some((
                        Vector::new(axis.x, axis.y, axis.z),
                        Vector::new(o.x, o.y, o.z),
                    ))
                }
                Motion::Translation => None,
            };
            g.axes_stamp[k] = g.stamp;
        }
        g.axes[k]
    }

    /// Per body at the placement (bodies placed): the configuration terms `A`, `A2` of the
    /// motion bounds (module doc) for every `lo` in `0..=dof` (entry `lo`: the bound of the
    /// body's motion relative to frame `lo`).
    #[cfg(test)]
    fn body_speeds(&self, s: &Scratch, g: &mut Buffers) {
        for bi in 0..self.bodies.len() {
            self.body_speed(s, g, bi, 0);
        }
    }

    /// The configuration terms `A`, `A2` of body `bi`'s motion bounds relative to every frame
    /// from `lo` up, at the placement (the body must be placed: its capsule is read). They are
    /// suffix sums over the joints `k >= lo` from the body's frame down: the sums already
    /// current at this placement are continued, not recomputed, and the axes of the joints
    /// below `lo` are not needed.
    fn body_speed(&self, s: &Scratch, g: &mut Buffers, bi: usize, lo: usize) {
        let body = &self.bodies[bi];
        if lo >= body.frame {
            // No joint between: the entries are zero.
            return;
        }
        let base = bi * (self.dof() + 1);
        let top = if g.speed_stamp[bi] == g.stamp {
            g.speed_lo[bi]
        } else {
            body.frame
        };
        if top <= lo {
            return;
        }
        let (mut a, mut a2) = match g.speeds.get(base + top) {
            Some(e) if top < body.frame => (e.a, e.a2),
            _ => (0.0, 0.0),
        };
        let c = point_to_vector(&(s.joints[body.frame] * body.sphere_center));
        let (r, rc) = (body.sphere_radius, body.capsule.radius);
        // The bounding capsule's end points in the world.
        let (ea, eb) = s.caps[bi];
        for k in (lo..top).rev() {
            let dqk = g.dq[k];
            match self.axis(s, g, k) {
                Some((axis, o)) => {
                    let rho2 = |p: Vector| (p - o).cross(axis).length_squared();
                    a += dqk * (rho2(c).sqrt() + r);
                    // max(sqrt(x), sqrt(y)) = sqrt(max(x, y)): one root.
                    a2 += dqk * (rho2(ea).max(rho2(eb)).sqrt() + rc);
                }
                None => {
                    a += dqk;
                    a2 += dqk;
                }
            }
            let e = &mut g.speeds[base + k];
            e.a = a;
            e.a2 = a2;
        }
        g.speed_stamp[bi] = g.stamp;
        g.speed_lo[bi] = lo;
    }

    /// The motion bound of body `bi` relative to chain frame `lo` (`lo = 0`: the world), as
    /// last computed ([`Self::body_speed`]).
    #[inline]
    fn speed(&self, g: &Buffers, bi: usize, lo: usize) -> Speed {
        g.speeds[bi * (self.dof() + 1) + lo]
    }

    /// The moving body of a checked pair and the frame its motion is measured in: the body
    /// and the world against an obstacle, the downstream body and the upstream body's frame
    /// for a self pair.
    #[inline]
    fn moving_side(&self, body: usize, other: Option<usize>) -> (usize, usize) {
        match other {
            None => (body, 0),
            Some(j) => {
                let (fi, fj) = (self.bodies[body].frame, self.bodies[j].frame);
                if fi <= fj {
                    (j, fi)
                } else {
                    (body, fj)
                }
            }
        }
    }

    /// The motion bound of a checked pair at the placement (its bodies placed): the body's
    /// world-frame bound against an obstacle, the downstream body's bound relative to the
    /// upstream body's frame for a self pair. The axes of the joints between the two sides are
    /// then current ([`Self::near_terms`] reads them).
    #[inline]
    fn pair_speed(&self, s: &Scratch, g: &mut Buffers, body: usize, other: Option<usize>) -> Speed {
        let (moving, lo) = self.moving_side(body, other);
        self.body_speed(s, g, moving, lo);
        self.speed(g, moving, lo)
    }

    /// The near-part bound of a pair at the placed configuration (module doc, "Near part"):
    /// the other side's bounding sphere (the obstacle's, or the upstream body's for a self
    /// pair) and the joints between the two sides; `None` for bodies on one frame.
    fn pair_near(
        &self,
        s: &Scratch,
        g: &Buffers,
        body: usize,
        obstacle: Option<usize>,
        other: Option<usize>,
    ) -> Option<Near> {
        let (centre, h, moving, lo) = match (obstacle, other) {
            (Some(o), _) => {
                let (c, r) = self.obstacles[o].sphere;
                (c, r, body, 0)
            }
            (None, Some(j)) => {
                let (fi, fj) = (self.bodies[body].frame, self.bodies[j].frame);
                let (fixed, moving) = if fi <= fj { (body, j) } else { (j, body) };
                let b = &self.bodies[fixed];
                (
                    point_to_vector(&(s.joints[b.frame] * b.sphere_center)),
                    b.sphere_radius,
                    moving,
                    b.frame,
                )
            }
            (None, None) => return None,
        };
        self.near_terms(g, centre, h, moving, lo)
    }

    /// The terms of [`Near`] for the points of body `moving` near `centre` (world, at the
    /// placed configuration: the axes must be placed), with the motion measured relative to
    /// frame `lo`: `alpha` and `gamma` alone bound the motion of the material point at `centre`
    /// when it is a point of `moving` (`R = 0`).
    fn near_terms(
        &self,
        g: &Buffers,
        centre: Vector,
        h: f64,
        moving: usize,
        lo: usize,
    ) -> Option<Near> {
        let body = &self.bodies[moving];
        if lo >= body.frame {
            return None;
        }
        let (beta, gamma, mut alpha) = g.near[moving * (self.dof() + 1) + lo];
        let span = lo..body.frame;
        debug_assert!(
            g.axes_stamp[span.clone()].iter().all(|&k| k == g.stamp),
            "the axes are placed"
        );
        for (axis, dqk) in g.axes[span.clone()].iter().zip(&g.dq[span]).rev() {
            if let Some((axis, o)) = axis {
                alpha += dqk * (centre - *o).cross(*axis).length();
            }
        }
        Some(Near {
            alpha,
            beta,
            gamma,
            h,
        })
    }

    fn advance(
        &self,
        s: &mut Scratch,
        g: &mut Buffers,
        qa: &[f64],
        qb: &[f64],
        margin: f64,
        settings: &SegmentSettings,
    ) -> SegmentCheck {
        let tol = settings.tolerance;
        self.place_at(s, qa, qb, 0.0);
        self.new_placement(g);
        for bi in 0..self.bodies.len() {
            self.body_speed(s, g, bi, 0);
        }
        // Candidate pairs (module doc, "Per-pair horizons"): every self pair, and the obstacles
        // whose AABB gap to a body is below the body's reach over the whole segment.
        let mut near = std::mem::take(&mut g.obstacles);
        near.clear();
        let mut pairs = std::mem::take(&mut g.pairs);
        pairs.clear();
        let whole = |bi: usize| self.speed(g, bi, 0).reach(1.0) + margin + tol;
        // The obstacles whose AABB meets the box around every body's AABB grown by its reach
        // (one traversal of the BVH; an obstacle whose AABB gap to a body is below the body's
        // reach meets that body's grown AABB), in the BVH's order.
        let (mut lo, mut hi) = (Vector::INFINITY, Vector::NEG_INFINITY);
        for (bi, aabb) in s.aabbs.iter().enumerate() {
            let grow = Vector::splat(whole(bi));
            lo = lo.min(aabb.mins - grow);
            hi = hi.max(aabb.maxs + grow);
        }
        let reach = Aabb::new(lo, hi);
        self.bvh.traverse(|node| {
            if aabb_gap(&node.aabb(), &reach) > 0.0 {
                return TraversalAction::Prune;
            }
            near.extend(node.leaf_data());
            TraversalAction::Continue
        });
        for bi in 0..self.bodies.len() {
            let whole = whole(bi);
            for &o in &near {
                let obstacle = &self.obstacles[o as usize];
                if self.excluded[bi].contains(&o)
                    || prunable(aabb_gap(&obstacle.aabb, &s.aabbs[bi]), whole)
                    || self.obstacle_bound(s, bi, o as usize) >= whole
                {
                    continue;
                }
                pairs.push(PairHorizon {
                    body: bi,
                    obstacle: Some(o as usize),
                    other: None,
                    horizon: 0.0,
                    normal: None,
                    gap: 0.0,
                    warm: WarmStart::default(),
                });
            }
        }
        g.obstacles = near;
        for &(i, j) in &self.self_pairs {
            pairs.push(PairHorizon {
                body: i as usize,
                obstacle: None,
                other: Some(j as usize),
                horizon: 0.0,
                normal: None,
                gap: 0.0,
                warm: WarmStart::default(),
            });
        }
        // Bodies placed (pose, AABB, motion bound) at the current `t`: only those of the pairs
        // re-evaluated there.
        let mut placed = std::mem::take(&mut g.placed);
        placed.fill(true);
        let check = self.advance_pairs(s, g, &mut pairs, &mut placed, qa, qb, margin, settings);
        g.pairs = pairs;
        g.placed = placed;
        check
    }

    /// The advancement of [`Self::advance`] over its candidate pairs (bodies placed at `t = 0`).
    #[allow(clippy::too_many_arguments)]
    fn advance_pairs(
        &self,
        s: &mut Scratch,
        g: &mut Buffers,
        pairs: &mut [PairHorizon],
        placed: &mut [bool],
        qa: &[f64],
        qb: &[f64],
        margin: f64,
        settings: &SegmentSettings,
    ) -> SegmentCheck {
        let tol = settings.tolerance;
        let mut t = 0.0f64;
        let mut seen = f64::INFINITY;
        let mut seen_t = 0.0;
        let mut seen_w: Option<Witness> = None;
        for step in 0..settings.max_steps {
            if step > 0 {
                for k in 0..qa.len() {
                    s.q[k] = qa[k] + t * (qb[k] - qa[k]);
                }
                self.chain.joint_frames_into(&s.q, &mut s.joints);
                self.new_placement(g);
                placed.fill(false);
            }
            let mut unsafe_hit: Option<(Witness, Witnessed)> = None;
            let mut next = 1.0f64;
            for p in pairs.iter_mut() {
                if p.horizon > t {
                    next = next.min(p.horizon);
                    continue;
                }
                for bi in std::iter::once(p.body).chain(p.other) {
                    if !placed[bi] {
                        self.place_body(bi, s);
                        placed[bi] = true;
                    }
                }
                let speed = self.pair_speed(s, g, p.body, p.other);
                let rest = 1.0 - t;
                // The larger of the whole-body step and the near-part step (module doc, "Near
                // part"), the latter computed only when the former ends before the segment.
                let (pb, po, pj) = (p.body, p.obstacle, p.other);
                let mut near: Option<Option<Near>> = None;
                let mut step_of = |gap: f64| -> f64 {
                    let whole = speed.step(gap);
                    if whole >= rest {
                        return whole;
                    }
                    near.get_or_insert_with(|| self.pair_near(s, g, pb, po, pj))
                        .map_or(whole, |n| n.step_beyond(&speed, margin, gap, whole))
                };
                // The bounding volumes bound the distance from below (`bounds.rs`): when the
                // bound keeps the pair clear for the rest of the segment, or for a good part of
                // it, no exact distance is needed now.
                let g = match (p.obstacle, p.other) {
                    (Some(o), _) => self.obstacle_bound(s, p.body, o),
                    (None, Some(j)) => self.self_bound(s, p.body, j),
                    (None, None) => unreachable!("a pair has an obstacle or a second body"),
                };
                if g > 0.0 && g - margin > tol {
                    let step = step_of(g - margin);
                    if step >= rest {
                        p.horizon = f64::INFINITY;
                        continue;
                    }
                    if step >= BOUND_STEP_FRACTION * rest {
                        p.horizon = t + step;
                        next = next.min(p.horizon);
                        continue;
                    }
                }
                let pose = s.poses[p.body];
                // The support gap along the pair's last normal bounds the distance from below
                // (`narrow.rs`) at the cost of two support points: while it keeps at least
                // REUSE_FRACTION of the gap of the last narrow-phase query, the pair advances
                // on it.
                if let Some(n) = p.normal {
                    let n = pose.rotation * n;
                    let lb = match (p.obstacle, p.other) {
                        (Some(o), _) => {
                            self.obstacles[o]
                                .core
                                .as_ref()
                                .map_or(f64::NEG_INFINITY, |core| {
                                    narrow::gap_along(
                                        &pose,
                                        &self.bodies[p.body].convex,
                                        &self.obstacles[o].world,
                                        core,
                                        n,
                                    )
                                })
                        }
                        (None, Some(j)) => narrow::gap_along(
                            &pose,
                            &self.bodies[p.body].convex,
                            &s.poses[j],
                            &self.bodies[j].convex,
                            n,
                        ),
                        (None, None) => unreachable!("a pair has an obstacle or a second body"),
                    };
                    if lb - margin > tol && lb - margin >= REUSE_FRACTION * p.gap {
                        let step = step_of(lb - margin);
                        p.horizon = if step >= rest {
                            f64::INFINITY
                        } else {
                            t + step
                        };
                        next = next.min(p.horizon);
                        continue;
                    }
                }
                let cutoff = speed.reach(rest) + margin + tol;
                let guess = p.normal.map(|n| pose.rotation * n);
                let (hit, owner) = match (p.obstacle, p.other) {
                    (Some(o), _) => (
                        self.body_obstacle_from(p.body, &pose, o, cutoff, guess, Some(&mut p.warm)),
                        Body::Obstacle(o),
                    ),
                    (None, Some(j)) => (
                        self.body_body_from(p.body, j, s, cutoff, guess, Some(&mut p.warm)),
                        self.bodies[j].owner,
                    ),
                    (None, None) => unreachable!("a pair has an obstacle or a second body"),
                };
                let Some(h) = hit else {
                    // Farther than its reach over the rest of the segment.
                    p.horizon = f64::INFINITY;
                    continue;
                };
                p.normal = Some(pose.rotation.inverse() * h.n);
                if h.dist < seen {
                    seen = h.dist;
                    seen_t = t;
                    seen_w = Some(self.witness(p.body, owner, &h));
                }
                let gap = h.dist - margin;
                if gap <= tol {
                    // The witness is the deepest pair at `t`: the pairs not re-evaluated here
                    // are proven at least `margin` apart, so only the others can be deeper.
                    if unsafe_hit.is_none_or(|(w, _)| h.dist < w.distance) {
                        let v = Violation {
                            body: p.body,
                            other: owner,
                            other_body: p.other,
                            hit: h,
                        };
                        unsafe_hit = Some((self.witness(p.body, owner, &h), Witnessed::of(s, v)));
                    }
                    continue;
                }
                p.gap = gap;
                p.horizon = t + step_of(gap);
                next = next.min(p.horizon);
            }
            if let Some((w, v)) = unsafe_hit {
                let proven = &mut Proven { pairs, placed };
                let t_end = self.unsafe_end(s, g, proven, qa, qb, t, margin, settings, Some(v));
                return SegmentCheck::Unsafe {
                    t_start: t,
                    t_end,
                    witness: w,
                };
            }
            // Every pair keeps at least margin up to its horizon, and `next` is the earliest.
            if next >= 1.0 {
                return SegmentCheck::Safe {
                    min_clearance_lower_bound: margin,
                    min_clearance_seen: seen,
                    at_t: seen_t,
                    witness: seen_w,
                    steps: step + 1,
                };
            }
            t = next;
        }
        // Out of steps: conservative.
        let w = seen_w.unwrap_or_else(Witness::none);
        SegmentCheck::Unsafe {
            t_start: t,
            t_end: self.unsafe_end(
                s,
                g,
                &mut Proven { pairs, placed },
                qa,
                qb,
                t,
                margin,
                settings,
                None,
            ),
            witness: w,
        }
    }

    /// Places every body at `q(t)` of the segment.
    fn place_at(&self, s: &mut Scratch, qa: &[f64], qb: &[f64], t: f64) {
        for k in 0..qa.len() {
            s.q[k] = qa[k] + t * (qb[k] - qa[k]);
        }
        let q = std::mem::take(&mut s.q);
        self.place_bodies(&q, s);
        s.q = q;
    }

    /// The end of the unsafe interval that starts at `t0`: a sampled `t > t0` where the
    /// configuration is valid again, a sample less than `interval_resolution` before it being
    /// invalid; 1 if no sample is valid. Samples gallop forward from `t0` with steps of
    /// `COARSE * interval_resolution` doubling after each invalid sample, up to the first valid
    /// one; the last galloping step (invalid start, valid end) is then bisected down to
    /// `interval_resolution`, keeping an invalid sample below and a valid one above. A valid
    /// window shorter than a step can be stepped over, and the bisection may end at a later
    /// invalid-to-valid change than the first within its step (the reported interval then
    /// covers the valid window: larger, never shorter). `seed` is a pair too close at `t0`: it
    /// is tried first at the first sample (see [`Self::violation_at`]).
    #[allow(clippy::too_many_arguments)]
    fn unsafe_end(
        &self,
        s: &mut Scratch,
        g: &mut Buffers,
        proven: &mut Proven<'_>,
        qa: &[f64],
        qb: &[f64],
        t0: f64,
        margin: f64,
        settings: &SegmentSettings,
        seed: Option<Witnessed>,
    ) -> f64 {
        let fine = settings.interval_resolution;
        let coarse = (fine * COARSE).min(1.0);
        if coarse <= fine {
            return self
                .first_valid(s, g, proven, qa, qb, t0, 1.0, fine, false, margin, seed)
                .map_or(1.0, |found| found.valid);
        }
        let gallop = self.first_valid(s, g, proven, qa, qb, t0, 1.0, coarse, true, margin, seed);
        let Some(found) = gallop else {
            return 1.0;
        };
        let (mut lo, mut hi) = (found.invalid, found.valid);
        let mut prev = found.last;
        while hi - lo > fine {
            let mid = 0.5 * (lo + hi);
            // Samples before the last invalid one's proven horizon are invalid (`first_valid`).
            if mid < found.invalid_before {
                lo = mid;
                continue;
            }
            match self.violation_at(s, proven, qa, qb, mid, margin, prev) {
                Some(v) => {
                    lo = mid;
                    prev = Some(v);
                }
                None => hi = mid,
            }
        }
        hi
    }

    /// The first checked pair closer than `margin` at `t` of the segment, `None` when the
    /// configuration there is valid. `prev` (a pair that was too close at a nearby sample,
    /// usually still is) is checked first with only its two bodies placed: its two witness
    /// points, carried with their bodies to `t`, are points of the two sides, so when they are
    /// closer than `margin` so is the pair (no narrow phase needed); otherwise the pair's
    /// narrow phase decides. Every body is placed and every pair checked when `prev` is not
    /// (or no longer) too close. Which pair is returned does not change whether one is.
    #[allow(clippy::too_many_arguments)]
    fn violation_at(
        &self,
        s: &mut Scratch,
        proven: &mut Proven<'_>,
        qa: &[f64],
        qb: &[f64],
        t: f64,
        margin: f64,
        prev: Option<Witnessed>,
    ) -> Option<Witnessed> {
        for k in 0..qa.len() {
            s.q[k] = qa[k] + t * (qb[k] - qa[k]);
        }
        self.chain.joint_frames_into(&s.q, &mut s.joints);
        proven.placed.fill(false);
        if let Some(w) = prev {
            let v = w.violation;
            for bi in std::iter::once(v.body).chain(v.other_body) {
                self.place_body(bi, s);
                proven.placed[bi] = true;
            }
            // A non-convex mesh's distance is to its surface, with its own inside test: its
            // narrow phase decides.
            let mesh = matches!(v.other, Body::Obstacle(o) if !self.obstacles[o].convex);
            let (pa, pb) = w.carry(s);
            if let Some(carried) = w.carried(pa, pb, margin).filter(|_| !mesh) {
                return Some(carried);
            }
            if let Some(hit) = self.pair_within(s, v.body, v.other, v.other_body, margin) {
                return Some(Witnessed::of(s, Violation { hit, ..v }));
            }
        }
        // The other pairs: only those the advancement has not proven clear at `t`.
        for p in proven.pairs {
            if t < p.horizon {
                continue;
            }
            for bi in std::iter::once(p.body).chain(p.other) {
                if !proven.placed[bi] {
                    self.place_body(bi, s);
                    proven.placed[bi] = true;
                }
            }
            let (other, bound) = match (p.obstacle, p.other) {
                (Some(o), _) => (Body::Obstacle(o), self.obstacle_bound(s, p.body, o)),
                (None, Some(j)) => (self.bodies[j].owner, self.self_bound(s, p.body, j)),
                (None, None) => unreachable!("a pair has an obstacle or a second body"),
            };
            if prunable(bound, margin) {
                continue;
            }
            if let Some(hit) = self.pair_within(s, p.body, other, p.other, margin) {
                let v = Violation {
                    body: p.body,
                    other,
                    other_body: p.other,
                    hit,
                };
                return Some(Witnessed::of(s, v));
            }
        }
        None
    }

    /// The narrow-phase decision of whether a pair (its bodies placed) is closer than
    /// `margin` (`body_obstacle_within`, `body_body_within` of `clearance.rs`).
    fn pair_within(
        &self,
        s: &Scratch,
        body: usize,
        other: Body,
        other_body: Option<usize>,
        margin: f64,
    ) -> Option<Hit> {
        match (other_body, other) {
            (Some(j), _) => self.body_body_within(body, j, s, margin),
            (None, Body::Obstacle(o)) => self.body_obstacle_within(body, &s.poses[body], o, margin),
            _ => None,
        }
    }

    /// The motion bound of a violation's witness point on its moving side (the robot body
    /// against an obstacle, the downstream body of a self pair, relative to the other's frame):
    /// `alpha tau + gamma tau^2 / 2` ([`Self::near_terms`] at the point); `None` when the two
    /// sides do not move relative to each other.
    fn witness_motion(&self, g: &Buffers, v: &Violation) -> Option<Near> {
        let (point, moving, lo) = match v.other_body {
            None => (v.hit.pa, v.body, 0),
            Some(j) => {
                let (fi, fj) = (self.bodies[v.body].frame, self.bodies[j].frame);
                if fi <= fj {
                    (v.hit.pb, j, fi)
                } else {
                    (v.hit.pa, v.body, fj)
                }
            }
        };
        self.near_terms(g, point, 0.0, moving, lo)
    }

    /// The first sample `t` in `(from, to]` where the configuration is valid (with the sample
    /// before it, `from` for the first, and what is known of the invalid ones: see [`Gallop`]),
    /// `None` if none is. Samples are `step` apart (the step doubles after each sample when
    /// `grow`), and `to` is always the last. Samples that the motion bound proves invalid are
    /// skipped without a query: a pair at signed distance `d < margin` at `t` (`d` from above:
    /// see below) stays closer than `margin` while its reach `D(tau) < margin - d` (signed
    /// distances change by at most how far the points move), so the result is the same as
    /// testing every sample. `seed` is a pair too close at `from`.
    #[allow(clippy::too_many_arguments)]
    fn first_valid(
        &self,
        s: &mut Scratch,
        g: &mut Buffers,
        proven: &mut Proven<'_>,
        qa: &[f64],
        qb: &[f64],
        from: f64,
        to: f64,
        step: f64,
        grow: bool,
        margin: f64,
        seed: Option<Witnessed>,
    ) -> Option<Gallop> {
        let mut step = step;
        let mut before = from;
        let mut t = from;
        let mut invalid_before = from;
        let mut prev = seed;
        while t < to {
            if t > from {
                before = t;
                if grow {
                    step *= 2.0;
                }
            }
            t = (t + step).min(to);
            if t < invalid_before {
                continue;
            }
            let Some(w) = self.violation_at(s, proven, qa, qb, t, margin, prev) else {
                return Some(Gallop {
                    invalid: before,
                    valid: t,
                    invalid_before,
                    last: prev,
                });
            };
            prev = Some(w);
            let v = w.violation;
            // A body inside a non-convex mesh has a negative distance that is not the gap to
            // the surface: no skip.
            let inside_mesh = matches!(v.other, Body::Obstacle(o) if !self.obstacles[o].convex)
                && v.hit.dist < 0.0;
            if inside_mesh || v.hit.dist.is_nan() {
                continue;
            }
            // The sample's joint frames are new (`violation_at`).
            self.new_placement(g);
            let speed = self.pair_speed(s, g, v.body, v.other_body);
            // An upper bound of the signed distance keeps the pair closer than the margin: the
            // distance between the two witness points (points of the two bodies) when apart,
            // EPA's depth along the normal when penetrating (EPA's polytope lies inside the
            // configuration-space obstacle, so its depth is at most the true one), and for
            // GJK's witnesses of cores closer than the two radii (`narrow::contact_within`)
            // the overlap of the radii's balls around them, `(pb - pa) . n < 0`.
            let along = (v.hit.pb - v.hit.pa).dot(v.hit.n);
            let upper = if along > 0.0 {
                (v.hit.pb - v.hit.pa).length()
            } else {
                along
            }
            .max(v.hit.dist);
            let gap = margin - upper;
            if gap > 0.0 {
                // Apart, the distance stays below that of the two witness points, which grows
                // at most by the motion of the moving side's one (its own motion bound:
                // `near_terms` at that point with `R = 0`).
                let point = if along > 0.0 {
                    self.witness_motion(g, &v)
                } else {
                    None
                };
                let step = point.map_or(0.0, |n| {
                    let (a, c) = (n.alpha, n.gamma);
                    if c > 0.0 {
                        2.0 * gap / (a + (a * a + 2.0 * c * gap).sqrt())
                    } else if a > 0.0 {
                        gap / a
                    } else {
                        f64::INFINITY
                    }
                });
                invalid_before = t + speed.step(gap).max(step);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::shape::{to_isometry, to_point};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The UR10 of `scenes/safety/clear.json`.
    fn clear_world() -> CollisionWorld {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/safety");
        CollisionWorld::from_scene(&Scene::from_file(dir.join("clear.json")).unwrap()).unwrap()
    }

    /// A random segment within the limits (each joint in [-3, 3] rad at `qa`, moving by up to
    /// 0.05-1 rad) and a time on it in [0, 0.9).
    fn random_segment(world: &CollisionWorld, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>, f64) {
        let (lo_q, hi_q) = world.limits();
        let qa: Vec<f64> = (0..world.dof())
            .map(|k| rng.random_range(lo_q[k].max(-3.0)..hi_q[k].min(3.0)))
            .collect();
        let len = rng.random_range(0.05..1.0);
        let qb: Vec<f64> = qa.iter().map(|a| a + rng.random_range(-len..len)).collect();
        let t0 = rng.random_range(0.0..0.9);
        (qa, qb, t0)
    }

    #[test]
    fn no_hull_vertex_moves_farther_than_the_motion_bound_in_any_frame() {
        let world = clear_world();
        let dof = world.dof();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut checked = 0;
        for _ in 0..200 {
            let (qa, qb, t0) = random_segment(&world, &mut rng);
            let at =
                |t: f64| -> Vec<f64> { qa.iter().zip(&qb).map(|(a, b)| a + t * (b - a)).collect() };
            // Vertex positions of every body in every chain frame at t0 and the bound there.
            let (frames0, poses0, speeds): (Vec<_>, Vec<_>, Vec<Vec<Speed>>) =
                world.with_buffers(&qa, &qb, |s, g| {
                    world.place_bodies(&at(t0), s);
                    world.new_placement(g);
                    world.body_speeds(s, g);
                    let speeds = (0..world.bodies.len())
                        .map(|bi| (0..=dof).map(|lo| world.speed(g, bi, lo)).collect())
                        .collect();
                    (s.joints.clone(), s.poses.clone(), speeds)
                });
            for _ in 0..5 {
                let tau = rng.random_range(0.0..(1.0 - t0));
                let (frames1, poses1) = world.with_scratch(|s| {
                    world.place_bodies(&at(t0 + tau), s);
                    (s.joints.clone(), s.poses.clone())
                });
                for (bi, body) in world.bodies.iter().enumerate() {
                    let Some(poly) = body.shape.as_convex_polyhedron() else {
                        continue;
                    };
                    for lo in 0..=body.frame.min(dof) {
                        let bound = speeds[bi][lo].reach(tau);
                        let (f0, f1) = (frames0[lo].inverse(), frames1[lo].inverse());
                        for v in poly.points() {
                            let p0 = f0 * to_isometry(&poses0[bi]) * to_point(*v);
                            let p1 = f1 * to_isometry(&poses1[bi]) * to_point(*v);
                            let moved = (p1 - p0).norm();
                            assert!(
                                moved <= bound * (1.0 + 1e-9) + 1e-12,
                                "body {bi} frame {lo}: moved {moved} > bound {bound}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 100_000, "{checked}");
    }

    #[test]
    fn motion_bounds_continued_from_a_higher_frame_equal_the_bounds_computed_at_once() {
        // `body_speed` computes the configuration terms lazily, from the body's frame down to
        // the lowest frame asked for at a placement; a later request for a lower frame
        // continues the sums. The result must not depend on the order of the requests.
        let world = clear_world();
        let dof = world.dof();
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let mut compared = 0;
        for _ in 0..50 {
            let (qa, qb, t0) = random_segment(&world, &mut rng);
            let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + t0 * (b - a)).collect();
            world.with_buffers(&qa, &qb, |s, g| {
                world.place_bodies(&q, s);
                for bi in 0..world.bodies.len() {
                    let frame = world.bodies[bi].frame.min(dof);
                    for high in 0..=frame {
                        for low in 0..=high {
                            world.new_placement(g);
                            world.body_speed(s, g, bi, high);
                            world.body_speed(s, g, bi, low);
                            let continued: Vec<_> =
                                (low..=dof).map(|lo| world.speed(g, bi, lo)).collect();
                            world.new_placement(g);
                            world.body_speed(s, g, bi, low);
                            for (lo, c) in (low..=dof).zip(&continued) {
                                let once = world.speed(g, bi, lo);
                                assert_eq!(
                                    (c.a, c.a2, c.b, c.b2, c.a_s),
                                    (once.a, once.a2, once.b, once.b2, once.a_s),
                                    "body {bi} from {high} to {low}, frame {lo}"
                                );
                                compared += 1;
                            }
                        }
                    }
                }
            });
        }
        assert!(compared > 1_000, "{compared}");
    }

    #[test]
    fn the_near_part_step_keeps_its_reach_within_the_gap_and_close_to_the_root() {
        let mut rng = ChaCha8Rng::seed_from_u64(14);
        for _ in 0..10_000 {
            let mut r = |hi: f64| rng.random_range(0.0..hi);
            let far = Speed {
                a: r(2.0),
                b: r(2.0),
                a_s: r(3.0),
                a2: r(2.0),
                b2: r(2.0),
            };
            let near = Near {
                alpha: r(0.5),
                beta: r(1.0),
                gamma: r(1.0),
                h: r(0.3),
            };
            let (margin, gap) = (r(0.05), r(0.1));
            let tau = near.step(&far, margin, gap);
            assert!(near.reach(&far, margin, tau) <= gap, "{near:?} {far:?}");
            // The root by bisection (the reach grows with tau).
            let (mut lo, mut hi) = (0.0, 1e6);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if near.reach(&far, margin, mid) <= gap {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            assert!(
                tau <= lo * (1.0 + 1e-9) && tau >= 0.5 * lo,
                "{tau} vs root {lo}"
            );
        }
    }

    #[test]
    fn no_hull_vertex_near_the_other_side_moves_farther_than_the_near_part_bound() {
        // The near-part bound (module doc): a vertex `p` of the moving body at distance
        // `|p - o|` from the other side's centre `o` moves at most
        // `tau (alpha + beta |p - o|) + gamma tau^2 / 2`, in the frame of the other side.
        let world = clear_world();
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut checked = 0;
        for _ in 0..200 {
            let (qa, qb, t0) = random_segment(&world, &mut rng);
            let at =
                |t: f64| -> Vec<f64> { qa.iter().zip(&qb).map(|(a, b)| a + t * (b - a)).collect() };
            let pairs = world.self_pairs().to_vec();
            // Per self pair: the near-part terms, the fixed body's centre and frame at t0.
            let (frames0, poses0, nears) = world.with_buffers(&qa, &qb, |s, g| {
                world.place_bodies(&at(t0), s);
                world.new_placement(g);
                world.body_speeds(s, g);
                let nears: Vec<_> = pairs
                    .iter()
                    .map(|&(i, j)| {
                        let (i, j) = (i as usize, j as usize);
                        world.pair_near(s, g, i, None, Some(j))
                    })
                    .collect();
                (s.joints.clone(), s.poses.clone(), nears)
            });
            for _ in 0..5 {
                let tau = rng.random_range(0.0..(1.0 - t0));
                let (frames1, poses1) = world.with_scratch(|s| {
                    world.place_bodies(&at(t0 + tau), s);
                    (s.joints.clone(), s.poses.clone())
                });
                for (&(i, j), near) in pairs.iter().zip(&nears) {
                    let Some(near) = near else { continue };
                    let (i, j) = (i as usize, j as usize);
                    let (fixed, moving) = if world.bodies[i].frame <= world.bodies[j].frame {
                        (i, j)
                    } else {
                        (j, i)
                    };
                    let fb = &world.bodies[fixed];
                    let o = frames0[fb.frame] * fb.sphere_center;
                    let Some(poly) = world.bodies[moving].shape.as_convex_polyhedron() else {
                        continue;
                    };
                    let (f0, f1) = (frames0[fb.frame].inverse(), frames1[fb.frame].inverse());
                    // The bound of each vertex as a point of its own (`R = 0` at the vertex:
                    // the witness-point bound of the unsafe-interval search).
                    let own: Vec<Near> = world.with_buffers(&qa, &qb, |s, g| {
                        world.place_bodies(&at(t0), s);
                        world.new_placement(g);
                        world.body_speeds(s, g);
                        poly.points()
                            .iter()
                            .map(|v| {
                                let w0 = to_isometry(&poses0[moving]) * to_point(*v);
                                world
                                    .near_terms(g, point_to_vector(&w0), 0.0, moving, fb.frame)
                                    .expect("bodies on different frames")
                            })
                            .collect()
                    });
                    for (v, own) in poly.points().iter().zip(&own) {
                        let w0 = to_isometry(&poses0[moving]) * to_point(*v);
                        let r = (w0 - o).norm();
                        let bound =
                            tau * (near.alpha + near.beta * r) + 0.5 * near.gamma * tau * tau;
                        let p0 = f0 * w0;
                        let p1 = f1 * to_isometry(&poses1[moving]) * to_point(*v);
                        let moved = (p1 - p0).norm();
                        assert!(
                            moved <= bound * (1.0 + 1e-9) + 1e-12,
                            "pair {i}-{j}: moved {moved} > near bound {bound}"
                        );
                        let point = tau * own.alpha + 0.5 * own.gamma * tau * tau;
                        assert!(
                            moved <= point * (1.0 + 1e-9) + 1e-12,
                            "pair {i}-{j}: moved {moved} > point bound {point}"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 100_000, "{checked}");
    }
}
