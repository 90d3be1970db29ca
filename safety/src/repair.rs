//! Repair of unsafe joint paths: a TrajOpt-style sequential quadratic program solved with
//! Clarabel.
//!
//! # Behavior
//! [`repair`] checks every segment of the input path with the model's certified
//! [`RepairModel::segment_is_safe`]. Runs of unsafe segments, padded by
//! [`RepairSettings::window_padding`] waypoints on each side and merged where they overlap, form
//! *windows*. The first and last waypoint of a window stay fixed (they are endpoints of certified
//! segments or of the path); its interior waypoints are optimised:
//!
//! 1. Segments whose largest joint motion exceeds [`RepairSettings::waypoint_spacing`] are split evenly
//!    (and the window is split further until it has [`RepairSettings::min_window_segments`]
//!    segments), so there are waypoints to move and every segment starts within the step bound.
//! 2. Each SQP iteration linearises the distance of every pair within the activation distance at
//!    the *collocation points*: every movable waypoint and [`RepairSettings::samples_per_segment`]
//!    evenly spaced interior points of every segment. A point at parameter `t` of the segment
//!    `q_k -> q_k+1` is `(1 - t) q_k + t q_k+1`, linear in both waypoints, so the constraint
//!    `d + grad d . (q(t)' - q(t)) >= margin + buffer` pushes the segment out, not only its ends.
//! 3. The QP (solved by Clarabel) minimises smoothness (squared finite-difference acceleration and
//!    velocity) plus the squared deviation from the input path plus an exact l1 penalty `mu * s` on
//!    a slack `s >= 0` per linearised constraint (TrajOpt's penalty formulation, so every QP is
//!    feasible), subject to joint limits, `|q_k+1 - q_k| <= max_step` per joint and a per-joint
//!    trust region `|q' - q| <= trust radius` around the current iterate.
//! 4. A step is accepted when the true merit (objective + `mu` * total clearance shortfall at the
//!    collocation points, re-evaluated with the model) falls by at least
//!    [`RepairSettings::accept_ratio`] of the reduction the QP predicted; the trust region grows on
//!    acceptance and shrinks on rejection. When the SQP stops making progress while constraints are
//!    still violated, the penalty `mu` grows; past [`RepairSettings::max_penalty`] the window is
//!    reported [`RepairStatus::Infeasible`] (a local infeasibility, as an SQP can only report).
//! 5. Whenever the collocation points all satisfy `d >= margin + buffer`, every segment of the
//!    window is certified with `segment_is_safe(margin)`. The first iterate whose segments are all
//!    certified ends the window (the planner needs a certified path quickly; TrajOpt would keep
//!    polishing the objective). Segments that fail certification between collocation points are
//!    split at their midpoint (new collocation points there) and the SQP continues; once the
//!    window holds [`RepairSettings::max_waypoints_per_window`] waypoints the buffer doubles
//!    instead.
//!
//! # Returns
//! A [`RepairResult`] whose `path` is `Some` only for [`RepairStatus::Repaired`] and
//! [`RepairStatus::AlreadySafe`]; then every segment of it passed `segment_is_safe` with the given
//! margin. Every other status carries no path: the repair never hands back a path it did not
//! certify.
//!
//! # Performance
//! One Clarabel solve per SQP iteration over `(waypoints - 2) * dof` variables plus one slack per
//! active pair and collocation point; see `benches/repair.rs`.

use std::time::{Duration, Instant};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::NonnegativeConeT,
};
use thiserror::Error;

/// What the repair needs from a collision model. `CollisionWorld` implements it;
/// tests implement it for analytic models whose distances are exact.
pub trait RepairModel {
    /// Number of joints.
    fn dof(&self) -> usize;
    /// Lower and upper joint position limits (rad or m), each `dof` long.
    fn joint_limits(&self) -> (Vec<f64>, Vec<f64>);
    /// Replaces the contents of `out` with one `(distance, gradient)` per pair (robot-scene and
    /// non-allowed self pairs) whose signed distance at `q` is below `activation`: the distance
    /// (negative = penetration depth) and its gradient with respect to `q` (`dof` long).
    fn active_constraints(&self, q: &[f64], activation: f64, out: &mut Vec<(f64, Vec<f64>)>);
    /// CERTIFIED: `true` only if no configuration on the straight joint segment `qa -> qb` comes
    /// closer than `margin`. `qa == qb` checks the single configuration.
    fn segment_is_safe(&self, qa: &[f64], qb: &[f64], margin: f64) -> bool;
}

/// Settings of [`repair`]. Distances are in the model's units (metres for a
/// `CollisionWorld`), joint quantities in rad (or m for prismatic joints).
#[derive(Debug, Clone, PartialEq)]
pub struct RepairSettings {
    /// Clearance demanded of the linearised constraints above the margin, so that the segments
    /// between collocation points (and the linearisation error) stay above the margin. Default
    /// 0.01.
    pub buffer: f64,
    /// Pairs closer than `margin + buffer + activation_distance` are linearised. Default 0.025
    /// (0.05 gave the same success rates on the repair tests and a 20 % slower UR10
    /// 20-waypoint benchmark).
    pub activation_distance: f64,
    /// Largest motion of any joint between consecutive waypoints of a repaired window (a QP
    /// constraint). Default 0.1 rad.
    pub max_step: f64,
    /// Window segments longer than this (largest joint motion) get waypoints inserted before the
    /// SQP starts. Below `max_step` so that segments can stretch around an obstacle. Default
    /// 0.05 rad.
    pub waypoint_spacing: f64,
    /// Waypoints added on each side of a run of unsafe segments to form its window. Default 2.
    pub window_padding: usize,
    /// A window with fewer segments is split evenly until it has this many. Default 6.
    pub min_window_segments: usize,
    /// A window never grows beyond this many waypoints by insertion. Default 200.
    pub max_waypoints_per_window: usize,
    /// Interior collocation points per segment (besides the movable waypoints). Default 2.
    pub samples_per_segment: usize,
    /// Weight of the squared finite-difference acceleration `q_k-1 - 2 q_k + q_k+1`. Default 1.0.
    pub acceleration_weight: f64,
    /// Weight of the squared finite-difference velocity `q_k+1 - q_k` (keeps waypoints evenly
    /// spaced). Default 0.1.
    pub velocity_weight: f64,
    /// Weight of the squared deviation from the (resampled) input path. Default 0.1.
    pub deviation_weight: f64,
    /// Initial per-joint trust radius of an SQP step. Default 0.1 rad.
    pub initial_trust_radius: f64,
    /// The SQP at one penalty has converged when the trust radius falls below this. Default 1e-4.
    pub min_trust_radius: f64,
    /// The trust radius never grows beyond this. Default 0.5 rad.
    pub max_trust_radius: f64,
    /// A step is accepted when the true merit decrease is at least this fraction of the
    /// predicted decrease. Default 0.1.
    pub accept_ratio: f64,
    /// Trust radius factor after an accepted step (>= 1). Default 1.5.
    pub trust_expand: f64,
    /// Trust radius factor after a rejected step (in (0, 1)). Default 0.25.
    pub trust_shrink: f64,
    /// Initial l1 penalty on clearance shortfall. Default 10.
    pub initial_penalty: f64,
    /// Penalty factor when the SQP converges with constraints still violated. Default 10.
    pub penalty_growth: f64,
    /// Past this penalty the window is declared (locally) infeasible. Default 1e4.
    pub max_penalty: f64,
    /// The SQP at one penalty has converged when the predicted merit decrease falls below this.
    /// Default 1e-7.
    pub convergence_tolerance: f64,
    /// Budget of QP solves over all windows. Default 200.
    pub max_iterations: usize,
    /// Wall-clock budget of the whole repair. Default 1 s.
    pub max_time: Duration,
}

impl Default for RepairSettings {
    fn default() -> Self {
        Self {
            buffer: 0.01,
            activation_distance: 0.025,
            max_step: 0.1,
            waypoint_spacing: 0.05,
            window_padding: 2,
            min_window_segments: 6,
            max_waypoints_per_window: 200,
            samples_per_segment: 2,
            acceleration_weight: 1.0,
            velocity_weight: 0.1,
            deviation_weight: 0.1,
            initial_trust_radius: 0.1,
            min_trust_radius: 1e-4,
            max_trust_radius: 0.5,
            accept_ratio: 0.1,
            trust_expand: 1.5,
            trust_shrink: 0.25,
            initial_penalty: 10.0,
            penalty_growth: 10.0,
            max_penalty: 1e4,
            convergence_tolerance: 1e-7,
            max_iterations: 200,
            max_time: Duration::from_secs(1),
        }
    }
}

impl RepairSettings {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), RepairError> {
        let bad = |field: &'static str, reason: &'static str| {
            Err(RepairError::InvalidSettings { field, reason })
        };
        let positive = [
            ("buffer", self.buffer),
            ("activation_distance", self.activation_distance),
            ("max_step", self.max_step),
            ("waypoint_spacing", self.waypoint_spacing),
            ("initial_trust_radius", self.initial_trust_radius),
            ("min_trust_radius", self.min_trust_radius),
            ("max_trust_radius", self.max_trust_radius),
            ("initial_penalty", self.initial_penalty),
            ("max_penalty", self.max_penalty),
            ("convergence_tolerance", self.convergence_tolerance),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(field, "must be finite and > 0");
            }
        }
        let non_negative = [
            ("acceleration_weight", self.acceleration_weight),
            ("velocity_weight", self.velocity_weight),
            ("deviation_weight", self.deviation_weight),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(field, "must be finite and >= 0");
            }
        }
        if self.acceleration_weight + self.velocity_weight + self.deviation_weight <= 0.0 {
            return bad(
                "acceleration_weight",
                "acceleration, velocity and deviation weights must not all be 0",
            );
        }
        if !(self.accept_ratio > 0.0 && self.accept_ratio < 1.0) {
            return bad("accept_ratio", "must be in (0, 1)");
        }
        if !(self.trust_expand.is_finite() && self.trust_expand >= 1.0) {
            return bad("trust_expand", "must be finite and >= 1");
        }
        if !(self.trust_shrink > 0.0 && self.trust_shrink < 1.0) {
            return bad("trust_shrink", "must be in (0, 1)");
        }
        if !(self.penalty_growth.is_finite() && self.penalty_growth > 1.0) {
            return bad("penalty_growth", "must be finite and > 1");
        }
        if self.min_trust_radius > self.initial_trust_radius
            || self.initial_trust_radius > self.max_trust_radius
        {
            return bad(
                "initial_trust_radius",
                "must satisfy min_trust_radius <= initial_trust_radius <= max_trust_radius",
            );
        }
        if self.initial_penalty > self.max_penalty {
            return bad("initial_penalty", "must be <= max_penalty");
        }
        if self.waypoint_spacing > self.max_step {
            return bad("waypoint_spacing", "must be <= max_step");
        }
        if self.min_window_segments < 2 {
            return bad(
                "min_window_segments",
                "must be >= 2 (a window needs a movable waypoint)",
            );
        }
        if self.max_waypoints_per_window < self.min_window_segments + 1 {
            return bad("max_waypoints_per_window", "must be > min_window_segments");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be >= 1");
        }
        if self.max_time.is_zero() {
            return bad("max_time", "must be > 0");
        }
        Ok(())
    }
}

/// How a repair ended, the way a solver reports it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum RepairStatus {
    /// Unsafe segments were repaired; the returned path is certified.
    Repaired,
    /// Every segment of the input was already certified; the returned path is the input.
    AlreadySafe,
    /// No certified path was found: a fixed waypoint is unsafe, or the SQP converged at the
    /// largest penalty with clearance still violated (a local infeasibility).
    Infeasible { reason: String },
    /// The budget of QP solves ended first.
    MaxIterations,
    /// The wall-clock budget ended first.
    MaxTime,
}

/// Outcome of [`repair`].
#[derive(Debug, Clone, PartialEq)]
pub struct RepairResult {
    /// How it ended.
    pub status: RepairStatus,
    /// The certified path (`Repaired`, `AlreadySafe`), `None` for every other status.
    pub path: Option<Vec<Vec<f64>>>,
    /// QP solves over all windows.
    pub iterations: usize,
    /// Wall-clock time of the whole repair.
    pub elapsed: Duration,
}

/// Why [`repair`] could not start.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum RepairError {
    /// A settings field is out of range.
    #[error("repair settings field {field} {reason}")]
    InvalidSettings {
        field: &'static str,
        reason: &'static str,
    },
    /// The margin is negative, NaN or infinite.
    #[error("repair margin {margin} must be finite and >= 0")]
    InvalidMargin { margin: f64 },
    /// The path has no waypoint.
    #[error("the path to repair has no waypoint")]
    EmptyPath,
    /// The model's joint limits do not have `dof` entries or are not ordered.
    #[error("the model's joint limits are malformed: {reason}")]
    InvalidLimits { reason: String },
    /// A waypoint has the wrong number of joints.
    #[error("waypoint {waypoint} has {found} joints, the model has {expected}")]
    WrongJointCount {
        waypoint: usize,
        expected: usize,
        found: usize,
    },
    /// A waypoint holds NaN or infinity.
    #[error("waypoint {waypoint} joint {joint} is not finite ({value})")]
    NonFinite {
        waypoint: usize,
        joint: usize,
        value: f64,
    },
    /// A waypoint is outside the joint limits.
    #[error("waypoint {waypoint} joint {joint} = {position} is outside [{lower}, {upper}]")]
    OutOfLimits {
        waypoint: usize,
        joint: usize,
        position: f64,
        lower: f64,
        upper: f64,
    },
}

impl RepairError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            RepairError::InvalidSettings { .. } => "invalid_settings",
            RepairError::InvalidMargin { .. } => "invalid_margin",
            RepairError::EmptyPath => "empty_path",
            RepairError::InvalidLimits { .. } => "invalid_limits",
            RepairError::WrongJointCount { .. } => "wrong_joint_count",
            RepairError::NonFinite { .. } => "non_finite",
            RepairError::OutOfLimits { .. } => "out_of_limits",
        }
    }
}

/// Repairs the unsafe segments of `path` so that every segment is certified by
/// `model.segment_is_safe(.., margin)`.
///
/// # Arguments
/// - `model`: distances, gradients, joint limits and the certified segment check.
/// - `path`: waypoints, each `model.dof()` long, within the joint limits.
/// - `margin`: required clearance (model distance units, >= 0).
/// - `settings`: see [`RepairSettings`].
///
/// # Returns
/// `Err` when the input cannot be worked on (bad settings, margin, dimensions, NaN, a waypoint
/// outside the joint limits); otherwise a [`RepairResult`] whose path, when present, is certified.
/// Deterministic: the same input gives the same result, unless the time budget ends the repair.
pub fn repair<M: RepairModel + ?Sized>(
    model: &M,
    path: &[Vec<f64>],
    margin: f64,
    settings: &RepairSettings,
) -> Result<RepairResult, RepairError> {
    let started = Instant::now();
    settings.validate()?;
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(RepairError::InvalidMargin { margin });
    }
    if path.is_empty() {
        return Err(RepairError::EmptyPath);
    }
    let dof = model.dof();
    let (lower, upper) = model.joint_limits();
    if lower.len() != dof || upper.len() != dof {
        return Err(RepairError::InvalidLimits {
            reason: format!(
                "{} lower and {} upper limits for {dof} joints",
                lower.len(),
                upper.len()
            ),
        });
    }
    if let Some(j) = (0..dof).find(|&j| lower[j].partial_cmp(&upper[j]).is_none_or(|o| o.is_gt())) {
        return Err(RepairError::InvalidLimits {
            reason: format!("joint {j}: lower {} > upper {}", lower[j], upper[j]),
        });
    }
    for (waypoint, q) in path.iter().enumerate() {
        if q.len() != dof {
            return Err(RepairError::WrongJointCount {
                waypoint,
                expected: dof,
                found: q.len(),
            });
        }
        for (joint, &value) in q.iter().enumerate() {
            if !value.is_finite() {
                return Err(RepairError::NonFinite {
                    waypoint,
                    joint,
                    value,
                });
            }
            if value < lower[joint] || value > upper[joint] {
                return Err(RepairError::OutOfLimits {
                    waypoint,
                    joint,
                    position: value,
                    lower: lower[joint],
                    upper: upper[joint],
                });
            }
        }
    }

    let finish = |status: RepairStatus, path: Option<Vec<Vec<f64>>>, iterations: usize| {
        Ok(RepairResult {
            status,
            path,
            iterations,
            elapsed: started.elapsed(),
        })
    };
    let last = path.len() - 1;
    for (index, name) in [(0, "first"), (last, "last")] {
        if !model.segment_is_safe(&path[index], &path[index], margin) {
            let reason = format!("the {name} waypoint (fixed) is closer than the margin {margin}");
            return finish(RepairStatus::Infeasible { reason }, None, 0);
        }
    }
    let unsafe_segments: Vec<usize> = (0..last)
        .filter(|&k| !model.segment_is_safe(&path[k], &path[k + 1], margin))
        .collect();
    if unsafe_segments.is_empty() {
        return finish(RepairStatus::AlreadySafe, Some(path.to_vec()), 0);
    }

    let windows = merge_windows(&unsafe_segments, settings.window_padding, last);
    let limits = Limits { lower, upper };
    let mut budget = Budget {
        started,
        iterations: 0,
        settings,
    };
    let mut repaired: Vec<Vec<f64>> = Vec::with_capacity(path.len());
    let mut next = 0; // first waypoint of `path` not yet copied
    for &(a, b) in &windows {
        repaired.extend_from_slice(&path[next..a]);
        let mut window = Window::new(model, &limits, &path[a..=b], margin, settings);
        match window.solve(&mut budget) {
            Ok(()) => {
                // Every waypoint of the window but the last; `b` starts the next copy.
                repaired.extend(window.waypoints().take(window.len() - 1));
                next = b;
            }
            Err(status) => return finish(status, None, budget.iterations),
        }
    }
    repaired.extend_from_slice(&path[next..]);
    finish(RepairStatus::Repaired, Some(repaired), budget.iterations)
}

/// Windows `(first waypoint, last waypoint)` around runs of unsafe segments, padded and merged.
fn merge_windows(unsafe_segments: &[usize], padding: usize, last: usize) -> Vec<(usize, usize)> {
    let mut windows: Vec<(usize, usize)> = Vec::new();
    for &k in unsafe_segments {
        let a = k.saturating_sub(padding);
        let b = (k + 1 + padding).min(last);
        match windows.last_mut() {
            // Overlapping or touching windows merge: a shared endpoint would have to be fixed in
            // both, and the segments around it may be unsafe.
            Some(w) if a <= w.1 => w.1 = w.1.max(b),
            _ => windows.push((a, b)),
        }
    }
    windows
}

struct Limits {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// The shared iteration and time budget.
struct Budget<'s> {
    started: Instant,
    iterations: usize,
    settings: &'s RepairSettings,
}

impl Budget<'_> {
    fn exhausted(&self) -> Option<RepairStatus> {
        if self.started.elapsed() >= self.settings.max_time {
            Some(RepairStatus::MaxTime)
        } else if self.iterations >= self.settings.max_iterations {
            Some(RepairStatus::MaxIterations)
        } else {
            None
        }
    }

    fn remaining_seconds(&self) -> f64 {
        self.settings
            .max_time
            .saturating_sub(self.started.elapsed())
            .as_secs_f64()
    }
}

/// One linearised clearance constraint at the collocation point `t` of segment `segment`.
struct Linearisation {
    segment: usize,
    t: f64,
    distance: f64,
    gradient: Vec<f64>,
}

/// One quadratic objective term per joint: `weight * (sum coef_i q[index_i] - reference)^2`.
struct Term {
    weight: f64,
    indices: [usize; 3],
    coefs: [f64; 3],
    len: usize,
    /// Deviation terms subtract the reference waypoint of this index.
    reference: Option<usize>,
}

/// The SQP over the interior waypoints of one window.
struct Window<'a, M: ?Sized> {
    model: &'a M,
    limits: &'a Limits,
    settings: &'a RepairSettings,
    margin: f64,
    dof: usize,
    /// Current waypoints, flat (`len() * dof`); the first and last stay fixed.
    q: Vec<f64>,
    /// Resampled input waypoints, flat, for the deviation term.
    reference: Vec<f64>,
    buffer: f64,
    /// Collocation points (segment, t).
    samples: Vec<(usize, f64)>,
    terms: Vec<Term>,
    scratch: Vec<(f64, Vec<f64>)>,
}

impl<'a, M: RepairModel + ?Sized> Window<'a, M> {
    fn new(
        model: &'a M,
        limits: &'a Limits,
        input: &[Vec<f64>],
        margin: f64,
        settings: &'a RepairSettings,
    ) -> Self {
        let dof = model.dof();
        // Pieces per input segment so that each piece moves every joint by at most the spacing.
        let mut pieces: Vec<usize> = input
            .windows(2)
            .map(|w| {
                let motion = max_abs_diff(&w[0], &w[1]);
                // The tolerance keeps a segment of exactly the spacing in one piece.
                ((motion / settings.waypoint_spacing - 1e-9).ceil() as usize).max(1)
            })
            .collect();
        let total: usize = pieces.iter().sum();
        if total < settings.min_window_segments {
            let factor = settings.min_window_segments.div_ceil(total);
            pieces.iter_mut().for_each(|p| *p *= factor);
        }
        let mut q = Vec::new();
        for (w, &n) in input.windows(2).zip(&pieces) {
            for i in 0..n {
                let t = i as f64 / n as f64;
                q.extend(w[0].iter().zip(&w[1]).map(|(a, b)| a + t * (b - a)));
            }
        }
        q.extend_from_slice(input.last().expect("a window has two waypoints"));
        let mut window = Self {
            model,
            limits,
            settings,
            margin,
            dof,
            reference: q.clone(),
            q,
            buffer: settings.buffer,
            samples: Vec::new(),
            terms: Vec::new(),
            scratch: Vec::new(),
        };
        window.rebuild_layout();
        window
    }

    fn len(&self) -> usize {
        self.q.len() / self.dof
    }

    fn waypoints(&self) -> impl Iterator<Item = Vec<f64>> + '_ {
        self.q.chunks(self.dof).map(<[f64]>::to_vec)
    }

    fn waypoint(q: &[f64], dof: usize, k: usize) -> &[f64] {
        &q[k * dof..(k + 1) * dof]
    }

    /// Collocation points and objective terms for the current number of waypoints.
    fn rebuild_layout(&mut self) {
        let n = self.len();
        let s = self.settings;
        self.samples.clear();
        for k in 0..n - 1 {
            if k > 0 {
                self.samples.push((k, 0.0));
            }
            for i in 1..=s.samples_per_segment {
                self.samples
                    .push((k, i as f64 / (s.samples_per_segment + 1) as f64));
            }
        }
        self.terms.clear();
        for k in 1..n - 1 {
            if s.acceleration_weight > 0.0 {
                self.terms.push(Term {
                    weight: s.acceleration_weight,
                    indices: [k - 1, k, k + 1],
                    coefs: [1.0, -2.0, 1.0],
                    len: 3,
                    reference: None,
                });
            }
            if s.deviation_weight > 0.0 {
                self.terms.push(Term {
                    weight: s.deviation_weight,
                    indices: [k, 0, 0],
                    coefs: [1.0, 0.0, 0.0],
                    len: 1,
                    reference: Some(k),
                });
            }
        }
        if s.velocity_weight > 0.0 {
            for k in 0..n - 1 {
                self.terms.push(Term {
                    weight: s.velocity_weight,
                    indices: [k, k + 1, 0],
                    coefs: [-1.0, 1.0, 0.0],
                    len: 2,
                    reference: None,
                });
            }
        }
    }

    /// Variable index of joint `j` of waypoint `k`, `None` for the fixed endpoints.
    fn var(&self, k: usize, j: usize) -> Option<usize> {
        (k > 0 && k + 1 < self.len()).then(|| (k - 1) * self.dof + j)
    }

    fn objective(&self, q: &[f64]) -> f64 {
        let mut f = 0.0;
        for term in &self.terms {
            for j in 0..self.dof {
                let mut r = 0.0;
                for i in 0..term.len {
                    r += term.coefs[i] * q[term.indices[i] * self.dof + j];
                }
                if let Some(k) = term.reference {
                    r -= self.reference[k * self.dof + j];
                }
                f += term.weight * r * r;
            }
        }
        f
    }

    fn sample_point(&self, q: &[f64], (k, t): (usize, f64), out: &mut Vec<f64>) {
        let a = Self::waypoint(q, self.dof, k);
        let b = Self::waypoint(q, self.dof, k + 1);
        out.clear();
        out.extend(a.iter().zip(b).map(|(a, b)| (1.0 - t) * a + t * b));
    }

    fn required(&self) -> f64 {
        self.margin + self.buffer
    }

    /// Linearisations at every collocation point of `q`; the total clearance shortfall below
    /// margin + buffer and the smallest distance (infinite when no pair is active).
    fn linearise(&mut self, q: &[f64], out: &mut Vec<Linearisation>) -> (f64, f64) {
        out.clear();
        let activation = self.required() + self.settings.activation_distance;
        let required = self.required();
        let mut point = Vec::with_capacity(self.dof);
        let mut shortfall = 0.0;
        let mut closest = f64::INFINITY;
        for si in 0..self.samples.len() {
            let sample = self.samples[si];
            self.sample_point(q, sample, &mut point);
            self.scratch.clear();
            self.model
                .active_constraints(&point, activation, &mut self.scratch);
            for (distance, gradient) in self.scratch.drain(..) {
                shortfall += (required - distance).max(0.0);
                closest = closest.min(distance);
                out.push(Linearisation {
                    segment: sample.0,
                    t: sample.1,
                    distance,
                    gradient,
                });
            }
        }
        (shortfall, closest)
    }

    /// The SQP loop. `Ok` when every segment of the window is certified.
    fn solve(&mut self, budget: &mut Budget<'_>) -> Result<(), RepairStatus> {
        let s = self.settings;
        let mut mu = s.initial_penalty;
        let mut trust = s.initial_trust_radius;
        let mut lins = Vec::new();
        let mut candidate_lins = Vec::new();
        let q = self.q.clone();
        let (mut shortfall, mut closest) = self.linearise(&q, &mut lins);
        let mut objective = self.objective(&self.q);
        // The iterate whose certification last failed without a refinement of the window.
        let mut refused: Option<Vec<f64>> = None;
        loop {
            // Certify once every collocation point is at least margin + buffer / 2 away: the
            // QP's solution meets its linearised constraints only up to solver tolerance and
            // linearisation error, so exact satisfaction of margin + buffer is not a usable test.
            let ready = closest >= self.margin + 0.5 * self.buffer;
            if ready && refused.as_deref() != Some(&self.q[..]) {
                let failing = self.uncertified_segments();
                if failing.is_empty() {
                    return Ok(());
                }
                if self.len() + failing.len() <= s.max_waypoints_per_window {
                    // Denser collocation where certification failed.
                    self.split_segments(&failing);
                } else if self.buffer < 64.0 * s.buffer {
                    self.buffer *= 2.0;
                    refused = Some(self.q.clone());
                } else {
                    return Err(self.refused_certification(failing.len()));
                }
                let q = self.q.clone();
                (shortfall, closest) = self.linearise(&q, &mut lins);
                objective = self.objective(&self.q);
                trust = trust.max(s.initial_trust_radius);
                continue;
            }
            if let Some(status) = budget.exhausted() {
                return Err(status);
            }
            budget.iterations += 1;
            let merit = objective + mu * shortfall;
            let mut converged = false;
            match self.solve_qp(&lins, mu, trust, budget.remaining_seconds()) {
                Some(candidate) => {
                    let predicted = merit - self.model_merit(&candidate, &lins, mu);
                    if predicted <= s.convergence_tolerance * (1.0 + merit.abs()) {
                        converged = true;
                    } else {
                        let (cand_shortfall, cand_closest) =
                            self.linearise(&candidate, &mut candidate_lins);
                        let cand_objective = self.objective(&candidate);
                        let actual = merit - (cand_objective + mu * cand_shortfall);
                        if actual >= s.accept_ratio * predicted {
                            self.q = candidate;
                            std::mem::swap(&mut lins, &mut candidate_lins);
                            (shortfall, closest) = (cand_shortfall, cand_closest);
                            objective = cand_objective;
                            trust = (trust * s.trust_expand).min(s.max_trust_radius);
                        } else {
                            trust *= s.trust_shrink;
                        }
                    }
                }
                None => trust *= s.trust_shrink,
            }
            if trust < s.min_trust_radius {
                converged = true;
            }
            if converged {
                if shortfall <= SHORTFALL_TOLERANCE {
                    // Collocation satisfied, certification refused, nothing left to refine.
                    return Err(self.refused_certification(self.uncertified_segments().len()));
                }
                mu *= s.penalty_growth;
                if mu > s.max_penalty {
                    return Err(RepairStatus::Infeasible {
                        reason: format!(
                            "the SQP converged at penalty {} with a total clearance shortfall of \
                             {shortfall:.3e} below {} at the collocation points",
                            mu / s.penalty_growth,
                            self.required()
                        ),
                    });
                }
                trust = s.initial_trust_radius;
            }
        }
    }

    fn refused_certification(&self, failing: usize) -> RepairStatus {
        RepairStatus::Infeasible {
            reason: format!(
                "the window keeps clearance {} at its {} collocation points but {failing} of its \
                 segments fail certification at margin {}",
                self.margin + 0.5 * self.buffer,
                self.samples.len(),
                self.margin
            ),
        }
    }

    /// Indices of the window's segments that `segment_is_safe` does not certify.
    fn uncertified_segments(&self) -> Vec<usize> {
        (0..self.len() - 1)
            .filter(|&k| {
                let a = Self::waypoint(&self.q, self.dof, k);
                let b = Self::waypoint(&self.q, self.dof, k + 1);
                !self.model.segment_is_safe(a, b, self.margin)
            })
            .collect()
    }

    /// Inserts the midpoint of each listed segment (ascending indices).
    fn split_segments(&mut self, segments: &[usize]) {
        let dof = self.dof;
        let mut q = Vec::with_capacity(self.q.len() + segments.len() * dof);
        let mut reference = Vec::with_capacity(q.capacity());
        let mut next = segments.iter().peekable();
        for k in 0..self.len() {
            q.extend_from_slice(Self::waypoint(&self.q, dof, k));
            reference.extend_from_slice(Self::waypoint(&self.reference, dof, k));
            if next.peek() == Some(&&k) {
                next.next();
                for (src, dst) in [(&self.q, &mut q), (&self.reference, &mut reference)] {
                    let a = Self::waypoint(src, dof, k);
                    let b = Self::waypoint(src, dof, k + 1);
                    dst.extend(a.iter().zip(b).map(|(a, b)| 0.5 * (a + b)));
                }
            }
        }
        self.q = q;
        self.reference = reference;
        self.rebuild_layout();
    }

    /// Objective plus penalty of the linearised model at `candidate`.
    fn model_merit(&self, candidate: &[f64], lins: &[Linearisation], mu: f64) -> f64 {
        let required = self.required();
        let mut shortfall = 0.0;
        for lin in lins {
            let mut change = 0.0;
            for (k, w) in [(lin.segment, 1.0 - lin.t), (lin.segment + 1, lin.t)] {
                for j in 0..self.dof {
                    let i = k * self.dof + j;
                    change += lin.gradient[j] * w * (candidate[i] - self.q[i]);
                }
            }
            shortfall += (required - lin.distance - change).max(0.0);
        }
        self.objective(candidate) + mu * shortfall
    }

    /// Solves the QP around the current iterate; the new waypoints (flat, all of them) or `None`
    /// when Clarabel did not solve it.
    fn solve_qp(
        &self,
        lins: &[Linearisation],
        mu: f64,
        trust: f64,
        seconds: f64,
    ) -> Option<Vec<f64>> {
        let dof = self.dof;
        let n = self.len();
        let nx = (n - 2) * dof;
        let nt = lins.len();
        let nvar = nx + nt;

        // Objective: 0.5 z'Pz + c'z, from the terms (upper triangle of P only).
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        let mut c = vec![0.0; nvar];
        for term in &self.terms {
            for j in 0..dof {
                let mut constant = 0.0;
                let mut vars = [(0usize, 0.0f64); 3];
                let mut nv = 0;
                for i in 0..term.len {
                    let k = term.indices[i];
                    match self.var(k, j) {
                        Some(v) => {
                            vars[nv] = (v, term.coefs[i]);
                            nv += 1;
                        }
                        None => constant += term.coefs[i] * self.q[k * dof + j],
                    }
                }
                if let Some(k) = term.reference {
                    constant -= self.reference[k * dof + j];
                }
                for a in 0..nv {
                    let (va, ca) = vars[a];
                    c[va] += 2.0 * term.weight * constant * ca;
                    for &(vb, cb) in &vars[..nv] {
                        // Hessian entries 2 w ca cb; only the upper triangle is stored.
                        if va <= vb {
                            pi.push(va);
                            pj.push(vb);
                            pv.push(2.0 * term.weight * ca * cb);
                        }
                    }
                }
            }
        }
        for ct in &mut c[nx..] {
            *ct = mu;
        }
        let p = csc_from_triplets(nvar, nvar, &pi, &pj, &pv);

        // Constraints A z <= b (nonnegative cone on b - A z).
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::new();
        let required = self.required();
        for (l, lin) in lins.iter().enumerate() {
            let row = b.len();
            let mut rhs = lin.distance - required;
            for (k, w) in [(lin.segment, 1.0 - lin.t), (lin.segment + 1, lin.t)] {
                for j in 0..dof {
                    let g = lin.gradient[j] * w;
                    // Fixed waypoints move neither q(t)' nor q(t): their terms cancel.
                    if let Some(v) = self.var(k, j) {
                        rhs -= g * self.q[k * dof + j];
                        if g != 0.0 {
                            ai.push(row);
                            aj.push(v);
                            av.push(-g);
                        }
                    }
                }
            }
            ai.push(row);
            aj.push(nx + l);
            av.push(-1.0);
            b.push(rhs);
            ai.push(row + 1);
            aj.push(nx + l);
            av.push(-1.0);
            b.push(0.0);
        }
        for k in 1..n - 1 {
            for j in 0..dof {
                let v = (k - 1) * dof + j;
                let x = self.q[k * dof + j];
                let row = b.len();
                ai.push(row);
                aj.push(v);
                av.push(1.0);
                b.push(self.limits.upper[j].min(x + trust));
                ai.push(row + 1);
                aj.push(v);
                av.push(-1.0);
                b.push(-(self.limits.lower[j].max(x - trust)));
            }
        }
        let step = self.settings.max_step;
        for k in 0..n - 1 {
            for j in 0..dof {
                // q[k+1] - q[k] <= step and q[k] - q[k+1] <= step.
                let row = b.len();
                let mut offset = 0.0;
                for (kk, sign) in [(k + 1, 1.0), (k, -1.0)] {
                    match self.var(kk, j) {
                        Some(v) => {
                            ai.extend([row, row + 1]);
                            aj.extend([v, v]);
                            av.extend([sign, -sign]);
                        }
                        None => offset += sign * self.q[kk * dof + j],
                    }
                }
                b.push(step - offset);
                b.push(step + offset);
            }
        }
        let m = b.len();
        let a = csc_from_triplets(m, nvar, &ai, &aj, &av);
        let cones = [NonnegativeConeT(m)];
        let settings = DefaultSettings {
            verbose: false,
            time_limit: seconds.max(1e-3),
            // Moderate accuracy suffices: the merit test accepts or rejects every step against
            // the model and certification guards the result. Iterative refinement roughly
            // doubled the solve time on 20-waypoint windows and the tighter default
            // tolerances added iterations, with no change in outcome.
            iterative_refinement_enable: false,
            tol_gap_abs: 1e-6,
            tol_gap_rel: 1e-6,
            tol_feas: 1e-6,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &c, &a, &b, &cones, settings).ok()?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            _ => return None,
        }
        let x = &solver.solution.x;
        let mut candidate = self.q.clone();
        for k in 1..n - 1 {
            for j in 0..dof {
                let i = k * dof + j;
                // Interior-point solutions sit a hair inside or outside the box: clamp to the
                // joint limits so they hold exactly.
                candidate[i] =
                    x[(k - 1) * dof + j].clamp(self.limits.lower[j], self.limits.upper[j]);
            }
        }
        if candidate.iter().all(|v| v.is_finite()) {
            Some(candidate)
        } else {
            None
        }
    }
}

/// Total shortfall below which a converged SQP counts as meeting its collocation constraints.
const SHORTFALL_TOLERANCE: f64 = 1e-9;

/// The `m x n` CSC matrix of the triplets `(rows[k], cols[k], vals[k])`, repeated entries added
/// in the order given: the same matrix, bit for bit, as clarabel's
/// `CscMatrix::new_from_triplets` (a stable sort by column then row, then a sum of repeats in
/// that order), built by a counting sort over the columns instead of a comparison sort of every
/// entry (which was about 4 % of a UR10 repair's instructions).
fn csc_from_triplets(
    m: usize,
    n: usize,
    rows: &[usize],
    cols: &[usize],
    vals: &[f64],
) -> CscMatrix<f64> {
    assert!(rows.len() == cols.len() && cols.len() == vals.len());
    // Counting sort by column, stable.
    let mut start = vec![0usize; n + 1];
    for &c in cols {
        start[c + 1] += 1;
    }
    for c in 0..n {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut order = vec![0usize; vals.len()];
    for (k, &c) in cols.iter().enumerate() {
        order[next[c]] = k;
        next[c] += 1;
    }
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(vals.len());
    let mut nzval = Vec::with_capacity(vals.len());
    colptr.push(0);
    for c in 0..n {
        let col = &mut order[start[c]..start[c + 1]];
        // Stable by row within the column (insertion sort: the entries usually come in order).
        for i in 1..col.len() {
            let mut j = i;
            while j > 0 && rows[col[j - 1]] > rows[col[j]] {
                col.swap(j - 1, j);
                j -= 1;
            }
        }
        let first = rowval.len();
        for &k in col.iter() {
            if rowval.len() > first && rowval.last() == Some(&rows[k]) {
                let last = nzval.len() - 1;
                nzval[last] += vals[k];
            } else {
                rowval.push(rows[k]);
                nzval.push(vals[k]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

impl RepairModel for crate::world::CollisionWorld {
    fn dof(&self) -> usize {
        crate::world::CollisionWorld::dof(self)
    }

    fn joint_limits(&self) -> (Vec<f64>, Vec<f64>) {
        let (lower, upper) = self.limits();
        (lower.to_vec(), upper.to_vec())
    }

    fn active_constraints(&self, q: &[f64], activation: f64, out: &mut Vec<(f64, Vec<f64>)>) {
        let mut pairs = Vec::new();
        self.active_pairs(q, activation, &mut pairs);
        out.clear();
        out.extend(
            pairs
                .into_iter()
                .map(|pair| (pair.witness.distance, pair.gradient)),
        );
    }

    /// The certified check without the search for the end of an unsafe interval, which the
    /// repair does not use (`interval_resolution` 1).
    fn segment_is_safe(&self, qa: &[f64], qb: &[f64], margin: f64) -> bool {
        let settings = crate::segment::SegmentSettings {
            interval_resolution: 1.0,
            ..Default::default()
        };
        self.segment_is_safe_with(qa, qb, margin, &settings)
            .is_safe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_counting_sort_csc_is_clarabels_triplet_matrix_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for _ in 0..500 {
            let (m, n) = (rng.random_range(1..40), rng.random_range(1..40));
            let nnz = rng.random_range(0..400);
            // Few distinct positions so that repeats are common, in any order.
            let rows: Vec<usize> = (0..nnz).map(|_| rng.random_range(0..m)).collect();
            let cols: Vec<usize> = (0..nnz).map(|_| rng.random_range(0..n)).collect();
            let vals: Vec<f64> = (0..nnz).map(|_| rng.random_range(-1.0..1.0)).collect();
            let ours = csc_from_triplets(m, n, &rows, &cols, &vals);
            let theirs = CscMatrix::new_from_triplets(m, n, rows, cols, vals);
            assert_eq!((ours.m, ours.n), (theirs.m, theirs.n));
            assert_eq!(ours.colptr, theirs.colptr);
            assert_eq!(ours.rowval, theirs.rowval);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ours.nzval), bits(&theirs.nzval));
        }
    }
}
