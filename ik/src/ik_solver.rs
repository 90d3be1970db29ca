//! The inverse-kinematics seam: one trait, its settings, its result and its errors.

use nalgebra::Isometry3;

use crate::chain::Chain;
use crate::error::JointsError;
use crate::number::Number;

/// Tolerances shared by every solver: a solution's TCP must lie within `position` metres and
/// `rotation` radians (rotation angle) of the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTolerances {
    pub position: f64,
    pub rotation: f64,
}

impl Default for IkTolerances {
    fn default() -> Self {
        IkTolerances {
            position: 1e-6,
            rotation: 1e-6,
        }
    }
}

impl IkTolerances {
    /// Rejects non-positive or non-finite tolerances.
    pub fn validate(&self) -> Result<(), IkError> {
        for (name, v) in [("position", self.position), ("rotation", self.rotation)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(IkError::InvalidSettings {
                    problem: format!("{name} tolerance {} must be positive", Number(v)),
                });
            }
        }
        Ok(())
    }
}

/// Why inverse kinematics failed or could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    /// No configuration within the joint limits reaches the pose; the best residual found is given.
    #[error("pose unreachable: best position error {position_error:.3e} m, rotation error {rotation_error:.3e} rad after {attempts} attempt(s)")]
    Unreachable {
        position_error: f64,
        rotation_error: f64,
        attempts: usize,
    },
    /// The chain does not have the structure an analytic solver needs.
    #[error("chain is not of UR structure: {reason}")]
    NotUrStructure { reason: String },
    /// The seed configuration is malformed.
    #[error("invalid seed: {0}")]
    InvalidSeed(JointsError),
    /// The target pose has non-finite values.
    #[error("target pose is not finite")]
    InvalidTarget,
    /// Settings out of range.
    #[error("invalid IK settings: {problem}")]
    InvalidSettings { problem: String },
}

impl IkError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            IkError::Unreachable { .. } => "unreachable",
            IkError::NotUrStructure { .. } => "not_ur_structure",
            IkError::InvalidSeed(_) => "invalid_seed",
            IkError::InvalidTarget => "invalid_target",
            IkError::InvalidSettings { .. } => "invalid_settings",
        }
    }
}

/// Joint configurations that reach one target, stored flat (`dof` values each).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Solutions {
    dof: usize,
    values: Vec<f64>,
}

impl Solutions {
    pub fn new(dof: usize) -> Self {
        Solutions {
            dof,
            values: Vec::new(),
        }
    }
    pub fn dof(&self) -> usize {
        self.dof
    }
    pub fn len(&self) -> usize {
        self.values.len().checked_div(self.dof).unwrap_or(0)
    }
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
    pub fn get(&self, i: usize) -> &[f64] {
        &self.values[i * self.dof..(i + 1) * self.dof]
    }
    pub fn iter(&self) -> impl Iterator<Item = &[f64]> + '_ {
        self.values.chunks_exact(self.dof.max(1))
    }
    pub fn push(&mut self, q: &[f64]) {
        assert_eq!(q.len(), self.dof);
        self.values.extend_from_slice(q);
    }
    /// Whether a stored solution lies within `tolerance` (max-norm, radians) of `q`.
    pub fn contains_near(&self, q: &[f64], tolerance: f64) -> bool {
        self.iter()
            .any(|s| s.iter().zip(q).all(|(a, b)| (a - b).abs() <= tolerance))
    }
    /// Sorts the solutions by Euclidean joint-space distance from `seed`, nearest first (in
    /// place: a selection sort, for the handful of solutions IK returns).
    pub fn sort_by_distance(&mut self, seed: &[f64]) {
        let n = self.len();
        let dof = self.dof;
        let d = |s: &[f64]| {
            s.iter()
                .zip(seed)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        };
        let mut keys: Vec<f64> = self.iter().map(d).collect();
        for i in 0..n {
            let mut best = i;
            for j in i + 1..n {
                if keys[j] < keys[best] {
                    best = j;
                }
            }
            if best != i {
                keys.swap(i, best);
                for k in 0..dof {
                    self.values.swap(i * dof + k, best * dof + k);
                }
            }
        }
    }
    /// Empties the set and sets its joint count, keeping the allocation (for reuse with
    /// [`IkSolver::solve_into`]).
    pub fn reset(&mut self, dof: usize) {
        self.dof = dof;
        self.values.clear();
    }
    /// An empty set with room for `n` solutions.
    pub fn with_capacity(dof: usize, n: usize) -> Self {
        Solutions {
            dof,
            values: Vec::with_capacity(dof * n),
        }
    }
    pub fn to_vecs(&self) -> Vec<Vec<f64>> {
        self.iter().map(<[f64]>::to_vec).collect()
    }
}

/// Inverse kinematics of a chain's TCP.
pub trait IkSolver {
    /// The chain this solver works on.
    fn chain(&self) -> &Chain;

    /// Joint configurations within the joint limits whose TCP reaches `target` (world frame)
    /// within the solver's tolerances, nearest to `seed` first. Without a seed, nearest to the
    /// middle of the joint ranges (0 for unbounded joints).
    ///
    /// Errors: [`IkError::Unreachable`] with the best residual when there is none; a malformed
    /// seed or a non-finite target.
    fn solve(&self, target: &Isometry3<f64>, seed: Option<&[f64]>) -> Result<Solutions, IkError>;

    /// [`IkSolver::solve`] into a reused set (emptied first; empty on error), so that callers
    /// solving many goals need not allocate per goal. Solvers that can avoid allocating
    /// override it; the default copies the result of `solve`.
    fn solve_into(
        &self,
        target: &Isometry3<f64>,
        seed: Option<&[f64]>,
        out: &mut Solutions,
    ) -> Result<(), IkError> {
        out.reset(self.chain().dof());
        let solutions = self.solve(target, seed)?;
        for q in solutions.iter() {
            out.push(q);
        }
        Ok(())
    }
}

/// The seed to sort by: the given one (validated) or the middle of the joint ranges.
pub(crate) fn seed_or_middle(chain: &Chain, seed: Option<&[f64]>) -> Result<Vec<f64>, IkError> {
    match seed {
        Some(s) => {
            chain.validate_finite(s).map_err(IkError::InvalidSeed)?;
            Ok(s.to_vec())
        }
        None => Ok(chain
            .joints()
            .iter()
            .map(|j| {
                let m = 0.5 * (j.limits.lower + j.limits.upper);
                if m.is_finite() {
                    m
                } else {
                    0.0
                }
            })
            .collect()),
    }
}

pub(crate) fn check_target(target: &Isometry3<f64>) -> Result<(), IkError> {
    let t = target.translation.vector;
    let r = target.rotation.coords;
    if t.iter().chain(r.iter()).all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(IkError::InvalidTarget)
    }
}
