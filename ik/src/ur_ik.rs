//! Closed-form inverse kinematics for arms of Universal Robots structure (UR3/5/10/16, CB and
//! e-series, and any 6R chain of the same shape).
//!
//! The structure, read off the URDF at the zero configuration: joint axes 2, 3 and 4 parallel;
//! axis 1 not parallel to them; axes 5 and 6 intersect, axis 5 not parallel to axis 2. No DH
//! table is assumed: the solver works on the joint axes and points in the base frame (product of
//! exponentials), so URDF joint origins, offsets and axis signs are used as they are. With
//! `R_0i = rot(h1, q1) ... rot(hi, qi)`:
//! - q1 (2 roots): `h2 . rot(h1, -q1) (p_05 - p_1) = h2 . (c56 - p_1)`, where `p_05` is the axis
//!   5/6 intersection point, known from the goal (subproblem 4);
//! - q5 (2 roots): `h2 . rot(h5, q5) h6 = h2 . R_01^T R_06 h6` (subproblem 4);
//! - q6: `rot(h6, -q6) rot(h5, -q5) h2 = R_06^T R_01 h2` (subproblem 1; free at a wrist
//!   singularity, where 0 is chosen);
//! - q2 + q3 + q4 from the remaining rotation about h2 (subproblem 1);
//! - q3 (2 roots) from the planar distance shoulder-to-wrist, q2 from its direction.
//!
//! Each root is then placed on the 2 pi branches of the joints that stay within the limits:
//! the branch nearest the seed ([`Branches::NearestToSeed`], at most 8 solutions) or every one
//! ([`Branches::All`]).

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

use crate::chain::{Chain, Motion};
use crate::ik_solver::{check_target, IkError, IkSolver, IkTolerances, Solutions};
use crate::numeric_ik::{descend, NumericIkSettings};
use crate::pose::pose_error;
use crate::robot::JointLimits;
use crate::subproblems::{
    rot_cs, rotate, sp1_perp, sp1_root_perp, sp4, sp4_phase, wrap, Root, Sp4, Spin,
};

/// How far from parallel, intersecting, etc. the URDF may be and still count as UR structure
/// (radians for directions, metres for the axis 5/6 intersection).
pub const STRUCTURE_TOLERANCE: f64 = 1e-6;

/// Which 2 pi branches of the ±2 pi joints [`UrIk`] returns for each closed-form root.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Branches {
    /// Per root, every joint on the branch nearest the seed within its limits: at most 8
    /// solutions (the default, as IKFast-style solvers do for planners).
    NearestToSeed,
    /// Per root, every combination of branches within the limits (up to 8 x 2^6 solutions).
    All,
}

/// The fixed part of a subproblem 4 whose `h`, `k` and `p` depend on the arm only:
/// `h . rot(k, t) p = d` is `r cos(t - phi) + c = d`. `None` when degenerate (`r` = 0).
#[derive(Debug, Clone, Copy)]
struct Phase {
    phi: f64,
    c_phi: f64,
    s_phi: f64,
    r: f64,
    c: f64,
}

impl Phase {
    /// The same coefficients [`sp4`] computes, once.
    fn of(h: &Vector3<f64>, k: &Vector3<f64>, p: &Vector3<f64>) -> Option<Phase> {
        let kp = k.dot(p);
        let (a, b, c) = (h.dot(&(p - k * kp)), h.dot(&k.cross(p)), h.dot(k) * kp);
        let r = (a * a + b * b).sqrt();
        (r >= 1e-12).then(|| Phase {
            phi: libm::atan2(b, a),
            c_phi: a / r,
            s_phi: b / r,
            r,
            c,
        })
    }
}

/// Closed-form solver for UR-structured chains. See the module documentation.
#[derive(Debug, Clone)]
pub struct UrIk {
    chain: Chain,
    tolerances: IkTolerances,
    branches: Branches,
    h: [Vector3<f64>; 6],
    p1: Vector3<f64>,
    p12: Vector3<f64>,
    /// From the axis 5/6 intersection to the TCP, at zero configuration (base frame).
    p6t: Vector3<f64>,
    /// Transpose of the TCP orientation at the zero configuration (base frame).
    r6t_t: Matrix3<f64>,
    /// Inverse of the chain's base pose (goals arrive in the world frame).
    base_inverse: Isometry3<f64>,
    /// `h2 . (c56 - p1)`: the offset along the parallel axes.
    d1: f64,
    /// A unit vector perpendicular to h2, to read the q2 + q3 + q4 rotation from.
    x_perp: Vector3<f64>,
    /// `p23` and `p34` projected on the plane of the parallel axes, their squared lengths, and
    /// the elbow subproblem `ap . rot(h2, q3) bp = d` reduced to `cos(q3 - phi) = cos_alpha`:
    /// all fixed by the arm, so each goal needs one acos for both elbow roots.
    ap: Vector3<f64>,
    /// `bp` about h2 (the elbow), and h2, `x_perp` and `p45` about h5 (wrist 2), for rotations
    /// by known cosines and sines.
    bp_about_h2: Spin,
    h2_about_h5: Spin,
    x_perp_about_h5: Spin,
    p45_about_h5: Spin,
    ap2: f64,
    bp2: f64,
    elbow: Option<Phase>,
    /// The same for wrist 2: `h2 . rot(h5, q5) h6 = d` (one acos for both wrist roots).
    wrist: Option<Phase>,
    /// The default seed (middle of the joint ranges, 0 for unbounded joints) and the limits.
    middle: [f64; 6],
    lower: [f64; 6],
    upper: [f64; 6],
    /// Largest closed-form residual (metres plus radians) seen in the construction self-check.
    model_residual: f64,
    /// Refine roots with Newton steps on the full model (set when the URDF deviates from the
    /// ideal structure by more than the tolerances allow).
    polish: bool,
}

impl UrIk {
    /// Builds the solver, or `IkError::NotUrStructure` naming the first structural test that
    /// failed.
    pub fn new(chain: Chain, tolerances: IkTolerances) -> Result<Self, IkError> {
        tolerances.validate()?;
        let fail = |reason: String| Err(IkError::NotUrStructure { reason });
        if chain.dof() != 6 {
            return fail(format!("it has {} actuated joints, not 6", chain.dof()));
        }
        if let Some(j) = chain.joints().iter().find(|j| j.motion != Motion::Rotation) {
            return fail(format!("joint {:?} is not revolute", j.name));
        }
        // Joint axes and points in the base link frame at q = 0.
        let mut t = Isometry3::identity();
        let mut h = [Vector3::zeros(); 6];
        let mut p = [Vector3::zeros(); 6];
        for (i, j) in chain.joints().iter().enumerate() {
            t *= j.local_pose(0.0);
            h[i] = t.rotation * j.axis.into_inner();
            p[i] = t.translation.vector;
        }
        let home = t * chain.tcp_in_frame;
        let parallel = |a: &Vector3<f64>, b: &Vector3<f64>| a.cross(b).norm() < STRUCTURE_TOLERANCE;
        let names = chain.joint_names();
        for i in [2, 3] {
            if !parallel(&h[1], &h[i]) {
                return fail(format!(
                    "axes of {:?} and {:?} are not parallel",
                    names[1], names[i]
                ));
            }
        }
        // Use one direction for the three parallel axes (signs kept).
        let h2 = h[1];
        h[2] = h2 * h2.dot(&h[2]).signum();
        h[3] = h2 * h2.dot(&h[3]).signum();
        for (i, what) in [(0, "shoulder pan"), (4, "wrist 2")] {
            if h[i].cross(&h2).norm() < 1e-3 {
                return fail(format!(
                    "axis of {:?} ({what}) is parallel to the shoulder lift axis",
                    names[i]
                ));
            }
        }
        if h[5].cross(&h[4]).norm() < 1e-3 {
            return fail(format!(
                "axes of {:?} and {:?} are parallel",
                names[4], names[5]
            ));
        }
        // Closest points of axis lines 5 and 6.
        let (c5, c6) = closest_points(&p[4], &h[4], &p[5], &h[5]);
        if (c5 - c6).norm() > STRUCTURE_TOLERANCE {
            return fail(format!(
                "axes of {:?} and {:?} do not intersect (they pass {:.3e} m apart)",
                names[4],
                names[5],
                (c5 - c6).norm()
            ));
        }
        let c56 = 0.5 * (c5 + c6);
        let x_perp = (h[0] - h2 * h2.dot(&h[0])).normalize();
        let perp = |v: Vector3<f64>| v - h2 * h2.dot(&v);
        let (p23, p34) = (p[2] - p[1], p[3] - p[2]);
        let (ap, bp) = (perp(p23), perp(p34));
        let joints = chain.joints();
        let limits = |f: fn(&JointLimits) -> f64| std::array::from_fn(|i| f(&joints[i].limits));
        let middle = std::array::from_fn(|i| {
            let l = &joints[i].limits;
            let m = 0.5 * (l.lower + l.upper);
            if m.is_finite() {
                m
            } else {
                0.0
            }
        });
        let mut solver = UrIk {
            tolerances,
            h,
            p1: p[0],
            p12: p[1] - p[0],
            p6t: home.translation.vector - c56,
            r6t_t: home.rotation.to_rotation_matrix().into_inner().transpose(),
            base_inverse: chain.base_pose().inverse(),
            d1: h2.dot(&(c56 - p[0])),
            x_perp,
            ap,
            bp_about_h2: Spin::new(&h2, &bp),
            h2_about_h5: Spin::new(&h[4], &h2),
            x_perp_about_h5: Spin::new(&h[4], &x_perp),
            p45_about_h5: Spin::new(&h[4], &(c56 - p[3])),
            ap2: ap.norm_squared(),
            bp2: bp.norm_squared(),
            elbow: Phase::of(&ap, &h2, &bp),
            wrist: Phase::of(&h2, &h[4], &h[5]),
            middle,
            lower: limits(|l| l.lower),
            upper: limits(|l| l.upper),
            model_residual: 0.0,
            polish: false,
            branches: Branches::NearestToSeed,
            chain,
        };
        solver.model_residual = solver.self_check();
        solver.polish = solver.model_residual > 1e-3 * tolerances.position.min(tolerances.rotation);
        Ok(solver)
    }

    /// Chooses which 2 pi branches are returned (default [`Branches::NearestToSeed`]).
    pub fn with_branches(mut self, branches: Branches) -> Self {
        self.branches = branches;
        self
    }

    /// The largest closed-form residual found over seeded random configurations when the solver
    /// was built (position error in metres plus rotation error in radians).
    pub fn model_residual(&self) -> f64 {
        self.model_residual
    }

    /// Whether roots are refined on the full model (see [`UrIk::model_residual`]).
    pub fn polishes(&self) -> bool {
        self.polish
    }

    fn self_check(&self) -> f64 {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
        let mut worst: f64 = 0.0;
        let mut roots = Vec::new();
        for _ in 0..64 {
            let q: Vec<f64> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
            let target = self.chain.tcp_pose(&q);
            roots.clear();
            self.roots(&target, &mut roots);
            for r in &roots {
                let (dp, dr) = pose_error(&self.chain.tcp_pose(r), &target);
                worst = worst.max(dp + dr);
            }
        }
        worst
    }

    /// The closed-form roots for `target` (world frame), each joint in (-pi, pi], no limits
    /// applied. Returns how many roots hit a singular subproblem (an arbitrary choice was made).
    pub fn roots(&self, target: &Isometry3<f64>, out: &mut Vec<[f64; 6]>) -> usize {
        let mut roots = [[0.0; 6]; 8];
        let (n, singular) = self.roots_into(target, &mut roots);
        out.extend_from_slice(&roots[..n]);
        singular
    }

    /// [`UrIk::roots`] into a fixed array: (number of roots, number of singular choices).
    ///
    /// Every angle travels with its cosine and sine: subproblem 4 gives both from one atan2 and
    /// one acos (the elbow's phase is fixed by the arm, so one acos there), rotations are
    /// applied to vectors by Rodrigues' formula without trigonometry, and each output angle
    /// costs at most one atan2.
    fn roots_into(&self, target: &Isometry3<f64>, out: &mut [[f64; 6]; 8]) -> (usize, usize) {
        let h = &self.h;
        let k = &h[1];
        let tb = self.base_inverse * target;
        let r06 = tb.rotation.to_rotation_matrix().into_inner() * self.r6t_t;
        let p05 = tb.translation.vector - r06 * self.p6t;
        let x = p05 - self.p1;
        let (mut n, mut singular) = (0, 0);
        let Sp4::Two(t1s, n1) = sp4(k, &h[0], &x, self.d1) else {
            return (0, 0);
        };
        let (Some(elbow), Some(wrist)) = (self.elbow, self.wrist) else {
            return (0, 0);
        };
        for t1 in &t1s[..n1] {
            // q1 = -t1; R_01^T = rot(h1, t1).
            let q1 = wrap(-t1.t);
            let r01t = rot_cs(&h[0], t1.c, t1.s);
            let w = r01t * r06;
            // W^T h2, so that h2 . W h6 = h6 . W^T h2.
            let target_v = w.transpose() * k;
            let Sp4::Two(q5s, n5) = sp4_phase(
                wrist.phi,
                wrist.c_phi,
                wrist.s_phi,
                (h[5].dot(&target_v) - wrist.c) / wrist.r,
            ) else {
                continue;
            };
            let x1 = r01t * x;
            let h6 = &h[5];
            let target_vp = target_v - h6 * h6.dot(&target_v);
            for q5 in &q5s[..n5] {
                // R_45^T h2 = rot(h5, -q5) h2.
                let v = self.h2_about_h5.at(q5.c, -q5.s);
                let q6 = match sp1_root_perp(h6, &(v - h6 * h6.dot(&v)), &target_vp) {
                    Some(t) => Root {
                        t: -t.t,
                        c: t.c,
                        s: -t.s,
                    },
                    None => {
                        singular += 1;
                        Root {
                            t: 0.0,
                            c: 1.0,
                            s: 0.0,
                        }
                    }
                };
                let (q5_out, q6_out) = (wrap(q5.t), wrap(q6.t));
                // R_14 y = W R_56^T R_45^T y.
                let to_14 = |y: &Spin| w * rotate(&h[5], q6.c, -q6.s, &y.at(q5.c, -q5.s));
                let x14 = to_14(&self.x_perp_about_h5);
                let q234 = sp1_perp(k, &self.x_perp, &(x14 - k * k.dot(&x14))).unwrap_or(0.0);
                let delta = x1 - self.p12 - to_14(&self.p45_about_h5);
                let dp = delta - k * k.dot(&delta);
                let d = 0.5 * (dp.norm_squared() - self.ap2 - self.bp2);
                let Sp4::Two(q3s, n3) =
                    sp4_phase(elbow.phi, elbow.c_phi, elbow.s_phi, (d - elbow.c) / elbow.r)
                else {
                    continue;
                };
                for q3 in &q3s[..n3] {
                    // The projection of p23 + rot(h2, q3) p34 on the plane of the parallel axes.
                    let up = self.ap + self.bp_about_h2.at(q3.c, q3.s);
                    let q2 = match sp1_perp(k, &up, &dp) {
                        Some(t) => t,
                        None => {
                            singular += 1;
                            0.0
                        }
                    };
                    let q4 = q234 - q2 - q3.t;
                    out[n] = [q1, wrap(q2), wrap(q3.t), wrap(q4), q5_out, q6_out];
                    n += 1;
                }
            }
        }
        (n, singular)
    }

    /// Newton steps on the full model from `q` towards `target`.
    fn refine(&self, q: &mut [f64; 6], target: &Isometry3<f64>) {
        for _ in 0..3 {
            let pose = self.chain.tcp_pose(q);
            let e = pose_residual(&pose, target);
            if e.norm() < 1e-14 {
                return;
            }
            let j = self.chain.tcp_jacobian(q);
            let j6: Matrix6<f64> = j.fixed_columns::<6>(0).into_owned();
            if let Some(dq) = j6.lu().solve(&e) {
                for (qi, d) in q.iter_mut().zip(dq.iter()) {
                    *qi += d;
                }
            }
        }
    }
}

/// The 6-vector (position error; rotation vector error) taking `pose` to `target`, world frame.
pub(crate) fn pose_residual(pose: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - pose.translation.vector;
    let dr = (target.rotation * pose.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Closest points of the lines `p + s u` and `q + t v` (unit, non-parallel directions).
fn closest_points(
    p: &Vector3<f64>,
    u: &Vector3<f64>,
    q: &Vector3<f64>,
    v: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let w = p - q;
    let (b, d, e) = (u.dot(v), u.dot(&w), v.dot(&w));
    let den = 1.0 - b * b;
    let s = (b * e - d) / den;
    let t = (e - b * d) / den;
    (p + u * s, q + v * t)
}

impl IkSolver for UrIk {
    fn chain(&self) -> &Chain {
        &self.chain
    }

    fn solve(&self, target: &Isometry3<f64>, seed: Option<&[f64]>) -> Result<Solutions, IkError> {
        let mut out = Solutions::with_capacity(6, 8);
        self.solve_into(target, seed, &mut out)?;
        Ok(out)
    }

    /// Allocation-free for [`Branches::NearestToSeed`] once `out` has room for 8 solutions.
    fn solve_into(
        &self,
        target: &Isometry3<f64>,
        seed: Option<&[f64]>,
        out: &mut Solutions,
    ) -> Result<(), IkError> {
        out.reset(6);
        check_target(target)?;
        let seed: [f64; 6] = match seed {
            Some(s) => {
                self.chain
                    .validate_finite(s)
                    .map_err(IkError::InvalidSeed)?;
                std::array::from_fn(|i| s[i])
            }
            None => self.middle,
        };
        let mut roots = [[0.0; 6]; 8];
        let (n, _) = self.roots_into(target, &mut roots);
        // Roots that coincide (a double root of a subproblem) are kept once; the 2 pi branches of
        // distinct roots are then distinct, so they need no further comparison.
        let mut kept = 0;
        for i in 0..n {
            // Roots lie in (-pi, pi], so equal angles differ by about 0 or 2 pi.
            let same = |a: &[f64; 6], b: &[f64; 6]| {
                a.iter().zip(b).all(|(x, y)| {
                    let d = (x - y).abs();
                    d <= 1e-9 || (d - TAU).abs() <= 1e-9
                })
            };
            if !roots[..kept].iter().any(|r| same(r, &roots[i])) {
                roots[kept] = roots[i];
                kept += 1;
            }
        }
        // Nearest-branch solutions with their squared distance from the seed, sorted below
        // (at most 8: the roots are de-duplicated).
        let mut nearest = [(0.0, [0.0; 6]); 8];
        let mut n_nearest = 0;
        let (mut best_p, mut best_r) = (f64::INFINITY, f64::INFINITY);
        for root in &mut roots[..kept] {
            if self.polish {
                self.refine(root, target);
                let (dp, dr) = pose_error(&self.chain.tcp_pose(root), target);
                if dp + dr < best_p + best_r {
                    (best_p, best_r) = (dp, dr);
                }
                if dp > self.tolerances.position || dr > self.tolerances.rotation {
                    continue;
                }
            }
            let mut q = [0.0; 6];
            if self.branches == Branches::NearestToSeed {
                // Per joint, the branch q + 2 pi k (k in -1, 0, 1) within the limits nearest
                // the seed.
                let mut ok = true;
                for i in 0..6 {
                    let (r, s) = (root[i], seed[i]);
                    // The nearest of the three, taken when within the limits (the usual case)...
                    let e = s - r;
                    let v = if e > PI {
                        r + TAU
                    } else if e < -PI {
                        r - TAU
                    } else {
                        r
                    };
                    if v >= self.lower[i] && v <= self.upper[i] {
                        q[i] = v;
                        continue;
                    }
                    // ...else the nearest of those within.
                    let (mut best, mut gap) = (f64::NAN, f64::INFINITY);
                    for k in [-TAU, 0.0, TAU] {
                        let v = r + k;
                        let d = (v - s).abs();
                        if v >= self.lower[i] && v <= self.upper[i] && d < gap {
                            (best, gap) = (v, d);
                        }
                    }
                    ok &= gap.is_finite();
                    q[i] = best;
                }
                if ok {
                    let d = q
                        .iter()
                        .zip(&seed)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>();
                    // Insertion into the sorted prefix (stable: ties keep root order).
                    let mut j = n_nearest;
                    while j > 0 && nearest[j - 1].0 > d {
                        nearest[j] = nearest[j - 1];
                        j -= 1;
                    }
                    nearest[j] = (d, q);
                    n_nearest += 1;
                }
                continue;
            }
            // Every branch q + 2 pi k (k in -1, 0, 1) of every joint within its limits.
            let mut branches: [[f64; 3]; 6] = [[0.0; 3]; 6];
            let mut counts = [0usize; 6];
            for i in 0..6 {
                for k in [-1.0, 0.0, 1.0] {
                    let v = root[i] + k * TAU;
                    if v >= self.lower[i] && v <= self.upper[i] {
                        branches[i][counts[i]] = v;
                        counts[i] += 1;
                    }
                }
            }
            if counts.contains(&0) {
                continue;
            }
            let total: usize = counts.iter().product();
            for mut n in 0..total {
                for i in 0..6 {
                    q[i] = branches[i][n % counts[i]];
                    n /= counts[i];
                }
                out.push(&q);
            }
        }
        for (_, q) in &nearest[..n_nearest] {
            out.push(q);
        }
        if out.is_empty() {
            // No root within the limits: the best residual a limit-respecting descent from the
            // seed reaches says how far off the pose is.
            let settings = NumericIkSettings {
                tolerances: self.tolerances,
                ..Default::default()
            };
            let d = descend(&self.chain, &settings, target, &seed);
            if d.position_error + d.rotation_error < best_p + best_r {
                (best_p, best_r) = (d.position_error, d.rotation_error);
            }
            return Err(IkError::Unreachable {
                position_error: best_p,
                rotation_error: best_r,
                attempts: 1,
            });
        }
        if self.branches == Branches::All {
            out.sort_by_distance(&seed);
        }
        Ok(())
    }
}
