//! Numerical inverse kinematics for any serial chain: damped least squares (Levenberg-Marquardt)
//! with joint limits and seeded random restarts.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Vector6};
use rand::{Rng, SeedableRng};

use crate::chain::Chain;
use crate::ik_solver::{check_target, seed_or_middle, IkError, IkSolver, IkTolerances, Solutions};
use crate::ur_ik::pose_residual;

/// Settings of [`NumericIk`], with documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct NumericIkSettings {
    pub tolerances: IkTolerances,
    /// Iterations per attempt (default 100).
    pub max_iterations: usize,
    /// Attempts: the seed first, then random configurations within the limits (default 40).
    pub max_attempts: usize,
    /// Stop after this many distinct solutions (default 1).
    pub max_solutions: usize,
    /// Two solutions are distinct when some joint differs by more than this (radians; default 1e-3).
    pub distinct_tolerance: f64,
    /// Largest joint change of one iteration (radians or metres; default 0.4).
    pub max_step: f64,
    /// Damping floor of the Levenberg-Marquardt step (default 1e-6).
    pub damping: f64,
    /// Seed of the restart generator; equal seeds give equal results (default 0).
    pub seed: u64,
}

impl Default for NumericIkSettings {
    fn default() -> Self {
        NumericIkSettings {
            tolerances: IkTolerances::default(),
            max_iterations: 100,
            max_attempts: 40,
            max_solutions: 1,
            distinct_tolerance: 1e-3,
            max_step: 0.4,
            damping: 1e-6,
            seed: 0,
        }
    }
}

impl NumericIkSettings {
    pub fn validate(&self) -> Result<(), IkError> {
        self.tolerances.validate()?;
        let bad = |problem: &str| {
            Err(IkError::InvalidSettings {
                problem: problem.to_string(),
            })
        };
        if self.max_iterations == 0 || self.max_attempts == 0 || self.max_solutions == 0 {
            return bad("max_iterations, max_attempts and max_solutions must be at least 1");
        }
        if !(self.max_step.is_finite() && self.max_step > 0.0) {
            return bad("max_step must be positive");
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return bad("damping must be non-negative");
        }
        if !(self.distinct_tolerance.is_finite() && self.distinct_tolerance > 0.0) {
            return bad("distinct_tolerance must be positive");
        }
        Ok(())
    }
}

/// Damped-least-squares IK for any chain (6-DOF, redundant 7-DOF, or fewer joints when the pose
/// is reachable). See [`NumericIkSettings`].
#[derive(Debug, Clone)]
pub struct NumericIk {
    chain: Chain,
    settings: NumericIkSettings,
}

/// Where one descent ended.
#[derive(Debug, Clone)]
pub struct Descent {
    pub q: Vec<f64>,
    pub position_error: f64,
    pub rotation_error: f64,
    pub converged: bool,
    pub iterations: usize,
}

impl NumericIk {
    pub fn new(chain: Chain, settings: NumericIkSettings) -> Result<Self, IkError> {
        settings.validate()?;
        Ok(NumericIk { chain, settings })
    }

    pub fn settings(&self) -> &NumericIkSettings {
        &self.settings
    }

    /// One Levenberg-Marquardt descent from `q0` (clamped into the limits).
    pub(crate) fn descend(&self, target: &Isometry3<f64>, q0: &[f64]) -> Descent {
        descend(&self.chain, &self.settings, target, q0)
    }
}

/// Iterations without a 10 % error reduction after which a descent is abandoned.
const STALL_ITERATIONS: usize = 12;

pub fn descend(
    chain: &Chain,
    s: &NumericIkSettings,
    target: &Isometry3<f64>,
    q0: &[f64],
) -> Descent {
    let n = chain.dof();
    let joints = chain.joints();
    let mut q: Vec<f64> = q0
        .iter()
        .zip(joints)
        .map(|(&v, j)| v.clamp(j.limits.lower, j.limits.upper))
        .collect();
    let mut frames = vec![Isometry3::identity(); n + 1];
    let mut jac = Matrix6xX::zeros(n);
    let mut dq = vec![0.0; n];
    let (mut progress, mut stalled) = (f64::INFINITY, 0);
    let (mut best_p, mut best_r) = (f64::INFINITY, f64::INFINITY);
    for it in 0..=s.max_iterations {
        chain.joint_frames_into(&q, &mut frames);
        let tcp = frames[n] * chain.tcp_in_frame;
        let e: Vector6<f64> = pose_residual(&tcp, target);
        let (ep, er) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        (best_p, best_r) = (ep, er);
        // Give up on a descent that has stopped making progress (a local minimum or a limit):
        // a restart elsewhere is cheaper.
        if ep + er < 0.9 * progress {
            (progress, stalled) = (ep + er, 0);
        } else {
            stalled += 1;
            if stalled >= STALL_ITERATIONS {
                break;
            }
        }
        if ep <= s.tolerances.position && er <= s.tolerances.rotation {
            return Descent {
                q,
                position_error: ep,
                rotation_error: er,
                converged: true,
                iterations: it,
            };
        }
        chain.point_jacobian_into(&frames, n, &tcp.translation.vector.into(), &mut jac);
        // dq = J^T (J J^T + lambda I)^-1 e, lambda following the error (Sugihara 2011).
        let lambda = 0.5 * e.norm_squared() + s.damping;
        let mut a = Matrix6::identity() * lambda;
        for c in jac.column_iter() {
            a.ger(1.0, &c, &c, 1.0);
        }
        let Some(chol) = a.cholesky() else { break };
        let y = chol.solve(&e);
        let mut largest: f64 = 0.0;
        for (d, c) in dq.iter_mut().zip(jac.column_iter()) {
            *d = c.dot(&y);
            largest = largest.max(d.abs());
        }
        let scale = if largest > s.max_step {
            s.max_step / largest
        } else {
            1.0
        };
        for ((qi, d), j) in q.iter_mut().zip(&dq).zip(joints) {
            *qi = (*qi + scale * d).clamp(j.limits.lower, j.limits.upper);
        }
    }
    Descent {
        q,
        position_error: best_p,
        rotation_error: best_r,
        converged: false,
        iterations: s.max_iterations,
    }
}

/// `q` with each rotating joint moved by whole turns (the same pose) to the value nearest
/// `seed` within its limits: a continuous joint, or a revolute one with more than a turn of
/// range, may converge a turn or more away from where the arm is.
fn nearest_turns(chain: &Chain, q: &[f64], seed: &[f64]) -> Vec<f64> {
    use std::f64::consts::TAU;
    q.iter()
        .zip(seed)
        .zip(chain.joints())
        .map(|((&v, &s), j)| {
            if j.motion != crate::chain::Motion::Rotation {
                return v;
            }
            let k = ((s - v) / TAU).round();
            [k - 1.0, k, k + 1.0]
                .into_iter()
                .map(|k| v + k * TAU)
                .filter(|w| *w >= j.limits.lower && *w <= j.limits.upper)
                .min_by(|a, b| (a - s).abs().total_cmp(&(b - s).abs()))
                .unwrap_or(v)
        })
        .collect()
}

impl IkSolver for NumericIk {
    fn chain(&self) -> &Chain {
        &self.chain
    }

    fn solve(&self, target: &Isometry3<f64>, seed: Option<&[f64]>) -> Result<Solutions, IkError> {
        check_target(target)?;
        let seed = seed_or_middle(&self.chain, seed)?;
        let s = &self.settings;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
        let mut out = Solutions::new(self.chain.dof());
        let (mut best_p, mut best_r) = (f64::INFINITY, f64::INFINITY);
        let mut start = seed.clone();
        for attempt in 0..s.max_attempts {
            if attempt > 0 {
                for (v, j) in start.iter_mut().zip(self.chain.joints()) {
                    // Sample within the limits, at most one turn wide (2 pi branches are equivalent).
                    let lo = j.limits.lower.max(-std::f64::consts::PI);
                    let hi = j.limits.upper.min(std::f64::consts::PI);
                    *v = if lo < hi {
                        rng.random_range(lo..hi)
                    } else {
                        j.limits.lower.max(j.limits.upper.min(0.0))
                    };
                }
            }
            let d = self.descend(target, &start);
            if d.position_error + d.rotation_error < best_p + best_r {
                (best_p, best_r) = (d.position_error, d.rotation_error);
            }
            if !d.converged {
                continue;
            }
            let q = nearest_turns(&self.chain, &d.q, &seed);
            if !out.contains_near(&q, s.distinct_tolerance) {
                out.push(&q);
                if out.len() >= s.max_solutions {
                    break;
                }
            }
        }
        if out.is_empty() {
            return Err(IkError::Unreachable {
                position_error: best_p,
                rotation_error: best_r,
                attempts: s.max_attempts,
            });
        }
        out.sort_by_distance(&seed);
        Ok(out)
    }
}
