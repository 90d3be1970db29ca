//! The planning pipeline: goals (poses or joint configurations) to a certified, timed trajectory.
//!
//! 1. The start is validated (joint count, limits, collision-free at the scene clearance).
//! 2. Goals become joint-goal candidates: pose goals through IK (the closed-form UR solver when
//!    the chain has UR structure, else damped least squares), keeping collision-free solutions;
//!    all candidates are ranked by joint distance from the start.
//! 3. The straight lines to the candidates are tried (during step 2, nearest first); when none
//!    certifies, path sources are tried in order until one returns a path: the learned policy
//!    (when plugged in), the trajectory optimiser (via-point seeds solved by the safety crate's
//!    SQP), the sampler (RRT-Connect over certified segments, then shortcutting).
//! 4. The path is certified segment by segment; nothing uncertified leaves the planner.
//! 5. It is timed within the joint limits and sampled; the sampled trajectory (its straight
//!    segments between samples, which is what a controller executes) is certified again. When
//!    the blends of the timing fail that check, the path is timed without blends, which keeps
//!    every sample on the certified path.
//!
//! # Work done once
//! Every segment check the planner itself runs during one [`Planner::plan`] (through
//! [`Context::path_is_certified`], the sampler, the approach chains and the final check) goes
//! through a per-plan memo keyed by the exact bits of both ends, the world and the margin. A
//! segment a source certified is therefore not certified again in step 5, and a straight line
//! that failed is not tried twice. The memo only ever holds results of
//! `CollisionWorld::segment_is_safe` on the same world (borrowed, so unchanged, for the whole
//! plan) at the same margin; paths the safety crate's SQP returns, or that a source hands over,
//! are certified in step 4 or 5 like any other.
//!
//! The straight line to each candidate is tried as soon as the candidate is known to be
//! collision-free, nearest first, before farther IK solutions are checked, before any approach
//! chain is computed and before any source runs (a learned policy plugged in first included), so
//! an open scene pays for none of them. Such a path is reported with source "optimizer": the
//! straight lines are the optimiser's first seeds, and it would return the first free one anyway.
//! A policy therefore runs only when no straight line to any candidate certifies.
//!
//! # Budget
//! Sources get the budget minus [`PlannerSettings::final_reserve`]; the certification and timing
//! after them check the full deadline and end in `NoPath` rather than overrun it.

use std::cell::RefCell;
use std::collections::HashMap;
use std::time::{Duration, Instant};

use prophet_ik::{Chain, IkError, IkSolver, Number, NumericIk, UrIk};
use prophet_safety::repair::{repair, RepairSettings, RepairStatus};
use prophet_safety::scene::{Goal, GoalTarget};
use prophet_safety::{CollisionWorld, SegmentCheck};

use crate::rrt::{rrt_connect, shortcut, RrtOutcome, RrtSettings, Space};
use crate::settings::PlannerSettings;
use crate::timing::{parameterize, TimedTrajectory, TimingSettings};

/// Results of the segment checks of the plan running on this thread: `Some(min_clearance_seen)`
/// for a certified segment, `None` for one that is not.
struct Memo {
    /// Address of the world of the running plan.
    world: usize,
    margin: f64,
    entries: HashMap<Box<[u64]>, Option<f64>>,
}

thread_local! {
    static MEMO: RefCell<Option<Memo>> = const { RefCell::new(None) };
}

/// The memo's lifetime: one `plan` call. Restores whatever was there before on drop (also when
/// unwinding), so that a memo never outlives the borrow of its world.
struct MemoScope {
    previous: Option<Memo>,
}

impl MemoScope {
    fn enter(world: &CollisionWorld, margin: f64) -> Self {
        let memo = Memo {
            world: world as *const CollisionWorld as usize,
            margin,
            entries: HashMap::new(),
        };
        MemoScope {
            previous: MEMO.with(|m| m.replace(Some(memo))),
        }
    }
}

impl Drop for MemoScope {
    fn drop(&mut self) {
        let previous = self.previous.take();
        MEMO.with(|m| *m.borrow_mut() = previous);
    }
}

/// The key of the segment `a -> b`: both ends' bits, the smaller end first (a segment and its
/// reverse are the same set of configurations, so they share one certificate).
fn memo_key(a: &[f64], b: &[f64]) -> Box<[u64]> {
    let bits = |q: &[f64]| q.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    let (a, b) = (bits(a), bits(b));
    let (first, second) = if a <= b { (a, b) } else { (b, a) };
    first.into_iter().chain(second).collect()
}

/// CERTIFIED: `Some(smallest exact distance seen)` when the straight segment `a -> b` keeps
/// `margin` throughout (`CollisionWorld::segment_is_safe`), `None` otherwise. Inside a plan on
/// the same world and margin, each segment is checked once.
fn certify_segment(world: &CollisionWorld, a: &[f64], b: &[f64], margin: f64) -> Option<f64> {
    let address = world as *const CollisionWorld as usize;
    let key = MEMO.with(|m| {
        let m = m.borrow();
        m.as_ref()
            .filter(|memo| memo.world == address && memo.margin.to_bits() == margin.to_bits())
            .map(|_| memo_key(a, b))
    });
    if let Some(key) = &key {
        let hit = MEMO.with(|m| {
            m.borrow()
                .as_ref()
                .and_then(|memo| memo.entries.get(key).copied())
        });
        if let Some(result) = hit {
            return result;
        }
    }
    let result = match world.segment_is_safe(a, b, margin) {
        SegmentCheck::Safe {
            min_clearance_seen, ..
        } => Some(min_clearance_seen),
        SegmentCheck::Unsafe { .. } => None,
    };
    if let Some(key) = key {
        MEMO.with(|m| {
            if let Some(memo) = m.borrow_mut().as_mut() {
                memo.entries.insert(key, result);
            }
        });
    }
    result
}

/// Whether `a` and `b` both lie (within 1e-12 rad) on one segment of `path`; `hint` is where the
/// search starts (samples come in path order).
fn common_segment(path: &[Vec<f64>], a: &[f64], b: &[f64], hint: &mut usize) -> Option<usize> {
    let on = |i: usize, q: &[f64]| {
        let (p0, p1) = (&path[i], &path[i + 1]);
        let d: Vec<f64> = p1.iter().zip(p0).map(|(x, y)| x - y).collect();
        let dd: f64 = d.iter().map(|x| x * x).sum();
        if dd == 0.0 {
            return false;
        }
        let t = q
            .iter()
            .zip(p0)
            .zip(&d)
            .map(|((x, y), d)| (x - y) * d)
            .sum::<f64>()
            / dd;
        (-1e-12..=1.0 + 1e-12).contains(&t)
            && q.iter()
                .zip(p0)
                .zip(&d)
                .map(|((x, y), d)| (x - y - t * d).powi(2))
                .sum::<f64>()
                <= 1e-24
    };
    for i in *hint..path.len().saturating_sub(1) {
        if on(i, a) && on(i, b) {
            *hint = i;
            return Some(i);
        }
    }
    None
}

/// How much clearer of the margin than required the start must be for [`Planner::plan`]'s fast
/// path (a joint goal equal to the start) to answer; nearer the margin the full pipeline does.
pub const AT_START_SLACK: f64 = 1e-6;

/// Wall-clock time of each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimings {
    pub validate: Duration,
    pub ik: Duration,
    pub path: Duration,
    pub certify: Duration,
    pub timing: Duration,
    pub total: Duration,
}

/// Why one goal could not be used.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum GoalFailure {
    /// No IK solution within the joint limits; the best residual found.
    Unreachable {
        position_error: f64,
        rotation_error: f64,
    },
    /// Every IK solution (or the joint goal) is closer than the clearance to something.
    InCollision {
        solutions: usize,
        pair: (String, String),
        distance: f64,
    },
    /// A joint goal outside the limits or of the wrong length.
    Invalid { message: String },
}

/// How a plan ended.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PlanStatus {
    /// A certified, timed trajectory to goal `goal_index`.
    Solved,
    /// The start is out of limits or closer than the clearance to something.
    InvalidStart { message: String },
    /// No goal is usable; the reason for each, in goal order.
    InvalidGoal { failures: Vec<GoalFailure> },
    /// Usable goals, but no source found a certified path within the budget. `tried` as in
    /// [`PlanResult::tried`] (the sources not run are in [`PlanResult::skipped`]).
    NoPath { tried: Vec<String> },
}

/// "tried a, b" and, for each skipped source, "; skipped name: reason": what a `NoPath`
/// message says about the sources.
pub fn sources_text(tried: &[String], skipped: &[String]) -> String {
    let mut text = format!("tried {}", tried.join(", "));
    for s in skipped {
        text.push_str("; skipped ");
        text.push_str(s);
    }
    text
}

impl PlanStatus {
    /// A short machine-readable name.
    pub fn kind(&self) -> &'static str {
        match self {
            PlanStatus::Solved => "solved",
            PlanStatus::InvalidStart { .. } => "invalid_start",
            PlanStatus::InvalidGoal { .. } => "invalid_goal",
            PlanStatus::NoPath { .. } => "no_path",
        }
    }
}

/// The outcome of [`Planner::plan`].
#[derive(Debug, Clone)]
pub struct PlanResult {
    pub status: PlanStatus,
    /// The certified, timed trajectory (`Solved` only).
    pub trajectory: Option<TimedTrajectory>,
    /// The certified geometric path it was timed from.
    pub path: Option<Vec<Vec<f64>>>,
    /// Which goal was reached.
    pub goal_index: Option<usize>,
    /// What produced the path: "policy", "optimizer" or "sampler", with "+repair" when the QP
    /// repaired it.
    ///
    /// Certification: the final path's every segment and every chord of the sampled trajectory
    /// that leaves the path are checked by `CollisionWorld::segment_is_safe` before a result is
    /// `Solved`.
    pub source: Option<String>,
    /// The smallest exact clearance met along the certified trajectory (metres): at the samples
    /// and at the configurations the segment certification evaluated. The certificate itself
    /// guarantees at least the scene's clearance everywhere in between.
    pub min_clearance: Option<f64>,
    pub timings: StageTimings,
    /// Joint-goal candidates that were tried.
    pub candidates: usize,
    /// The path sources tried, in order ("optimizer" first when the straight lines, tried
    /// before any source, found the path); for a solved plan the last one produced it.
    pub tried: Vec<String>,
    /// The sources that cannot plan for this robot and were not run, each as "name: reason"
    /// (a learned policy trained for another robot). Not in `tried`.
    pub skipped: Vec<String>,
}

impl PlanResult {
    /// Why `source` was skipped, if it was (from [`PlanResult::skipped`]).
    pub fn skip_reason(&self, source: &str) -> Option<&str> {
        self.skipped
            .iter()
            .find_map(|s| s.strip_prefix(source)?.strip_prefix(": "))
    }
}

/// Why planning could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    #[error("invalid planner settings: {0}")]
    InvalidSettings(String),
    #[error("bad input: {0}")]
    BadInput(String),
    /// More clearance asked for than the world certifies between the robot's own links
    /// ([`CollisionWorld::self_clearance_limit`]: link pairs never that close over the
    /// self-collision sample are not checked).
    #[error("clearance {clearance:?} m is more than {limit:?} m, the clearance this world certifies between the robot's own links (link pairs never that close over the self-collision sample are not checked); load the scene with a clearance of at least {clearance:?} m")]
    ClearanceAboveSelfLimit { clearance: f64, limit: f64 },
}

/// A joint-goal candidate: which goal it reaches and the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub goal: usize,
    pub q: Vec<f64>,
    /// For pose goals: configurations backed off along the TCP's z axis (the approach axis of a
    /// gripper), farthest first, each straight segment to the next and the last one to `q`
    /// certified. Empty for joint goals, or when the first back-off step is blocked. Narrow
    /// openings (shelves, bins, windows) are entered along this chain.
    pub approach: Vec<Vec<f64>>,
}

/// What [`Planner::candidates`] found.
struct Candidates {
    candidates: Vec<Candidate>,
    failures: Vec<GoalFailure>,
    /// A certified straight line to one of `candidates` (when asked to try them).
    direct: Option<FoundPath>,
    /// Time spent on those straight lines.
    line_time: Duration,
}

/// A found path: waypoints from the start to `candidates[candidate]`.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundPath {
    pub path: Vec<Vec<f64>>,
    pub candidate: usize,
    pub repaired: bool,
    /// The source certified every segment with the safety crate (the straight line, the SQP and
    /// the sampler do; a learned policy does not). The planner certifies the final trajectory
    /// either way.
    pub certified: bool,
}

/// A source of paths, tried in order by the planner.
pub trait PathSource: Send + Sync + std::fmt::Debug {
    /// "policy", "optimizer", "sampler".
    fn name(&self) -> &'static str;
    /// A path (not necessarily certified: the planner certifies and repairs it) from `start` to
    /// one of the candidates, or `None`.
    fn find(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        candidates: &[Candidate],
        deadline: Instant,
    ) -> Option<FoundPath>;
    /// Whether the source reads the candidates' approach chains (default yes). The planner
    /// computes them just before the first source that does, so a source that does not (a
    /// learned policy) and finds a path does not pay for them.
    fn uses_approach_chains(&self) -> bool {
        true
    }
    /// Why the source cannot plan in `world` at all (default: it can). The planner does not
    /// run such a source and reports it in [`PlanResult::skipped`] rather than as tried.
    fn skip_reason(&self, _world: &CollisionWorld) -> Option<String> {
        None
    }
}

/// What a source may use: the world, the clearance and the settings.
#[derive(Debug)]
pub struct Context<'a> {
    pub world: &'a CollisionWorld,
    pub margin: f64,
    pub settings: &'a PlannerSettings,
}

impl Context<'_> {
    /// Whether every segment of `path` is certified at the margin.
    pub fn path_is_certified(&self, path: &[Vec<f64>]) -> bool {
        path.windows(2)
            .all(|s| self.segment_is_certified(&s[0], &s[1]))
    }

    /// Whether the straight joint segment `a -> b` is certified at the margin
    /// (`CollisionWorld::segment_is_safe`, through the per-plan memo).
    pub fn segment_is_certified(&self, a: &[f64], b: &[f64]) -> bool {
        certify_segment(self.world, a, b, self.margin).is_some()
    }

    /// CERTIFIED: a shortcut of `path` through a subsequence of its waypoints (the first and
    /// the last kept) whose every segment is certified at the margin, or `None` when the
    /// deadline passes or a segment between consecutive waypoints of `path` is not certified
    /// and cannot be skipped (a longer certified segment over it is kept whenever one is found).
    ///
    /// Divide and conquer, then one greedy pass: the segment from the first to the last
    /// waypoint is kept when it certifies, else both halves (split at the middle waypoint) are
    /// shortcut the same way; then each kept interior waypoint is dropped when the segment
    /// joining its kept neighbours certifies. A path that bends once costs two segment checks
    /// (the whole line, usually known from the memo, and the two halves); the checks of the
    /// deeper levels are shorter, and so cheaper.
    pub fn shortcut(&self, path: &[Vec<f64>], deadline: Instant) -> Option<Vec<Vec<f64>>> {
        match self.shortcut_partial(path, deadline)? {
            (short, true) => Some(short),
            (_, false) => None,
        }
    }

    /// [`Self::shortcut`] that keeps going past a segment between consecutive waypoints that
    /// is not certified: that segment is kept as it is, and the rest is shortcut around it.
    /// Returns the path and whether every segment of it is certified (`None` only when
    /// `deadline` passes). A path that is not all certified is shorter to repair than `path`.
    pub fn shortcut_partial(
        &self,
        path: &[Vec<f64>],
        deadline: Instant,
    ) -> Option<(Vec<Vec<f64>>, bool)> {
        let n = path.len();
        if n < 2 {
            return Some((path.to_vec(), true));
        }
        // Kept waypoint indices, in order; the stack holds the intervals still to join, the
        // next one (in path order) on top.
        let mut kept = vec![0usize];
        let mut certified = true;
        let mut stack = vec![(0usize, n - 1)];
        while let Some((i, j)) = stack.pop() {
            if Instant::now() >= deadline {
                return None;
            }
            if self.segment_is_certified(&path[i], &path[j]) {
                kept.push(j);
            } else if j == i + 1 {
                kept.push(j);
                certified = false;
            } else {
                let mid = i + (j - i) / 2;
                stack.push((mid, j));
                stack.push((i, mid));
            }
        }
        // Drop interior waypoints whose kept neighbours see each other.
        let mut out: Vec<usize> = vec![kept[0]];
        for &next in &kept[1..] {
            if out.len() >= 2 {
                let before = out[out.len() - 2];
                if Instant::now() >= deadline {
                    return None;
                }
                if self.segment_is_certified(&path[before], &path[next]) {
                    out.pop();
                }
            }
            out.push(next);
        }
        // Uncertified segments may have been dropped over; say so only if one is left.
        if !certified {
            certified = out
                .windows(2)
                .all(|w| self.segment_is_certified(&path[w[0]], &path[w[1]]));
        }
        Some((
            out.into_iter().map(|i| path[i].clone()).collect(),
            certified,
        ))
    }

    /// Repairs `path` with the safety crate's SQP within `deadline`; `Some` only when certified.
    pub fn repair(&self, path: &[Vec<f64>], deadline: Instant) -> Option<Vec<Vec<f64>>> {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return None;
        }
        let settings = RepairSettings {
            max_time: left.min(self.settings.repair.max_time),
            ..self.settings.repair.clone()
        };
        let result = repair(self.world, path, self.margin, &settings).ok()?;
        match result.status {
            RepairStatus::Repaired | RepairStatus::AlreadySafe => result.path,
            _ => None,
        }
    }
}

/// The first candidate, in order, whose straight joint line from `start` is certified.
fn straight_line(
    ctx: &Context<'_>,
    start: &[f64],
    candidates: &[Candidate],
    deadline: Instant,
) -> Option<FoundPath> {
    for (i, c) in candidates.iter().enumerate() {
        if Instant::now() >= deadline {
            return None;
        }
        let path = vec![start.to_vec(), c.q.clone()];
        if ctx.path_is_certified(&path) {
            return Some(FoundPath {
                path,
                candidate: i,
                repaired: false,
                certified: true,
            });
        }
    }
    None
}

/// The trajectory optimiser: straight joint-space lines to the candidates, then via-point seeds,
/// each solved by the SQP of the safety crate.
#[derive(Debug, Clone, Default)]
pub struct OptimizerSource;

impl PathSource for OptimizerSource {
    fn name(&self) -> &'static str {
        "optimizer"
    }

    fn find(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        candidates: &[Candidate],
        deadline: Instant,
    ) -> Option<FoundPath> {
        // The optimiser keeps at most `optimizer_share` of what is left for itself, so that the
        // sampler always gets its turn.
        let left = deadline.saturating_duration_since(Instant::now());
        let deadline = Instant::now() + left.mul_f64(ctx.settings.optimizer_share);
        // Straight lines first: often the answer in open cells, and cheap to certify (and
        // already checked, in the plan's memo, when the planner tried them before the chains).
        if let Some(found) = straight_line(ctx, start, candidates, deadline) {
            return Some(found);
        }
        if Instant::now() >= deadline {
            return None;
        }
        // The SQP from the straight line, then from via points lifted in the first joints (the
        // shoulder usually clears an obstacle by going over or around it).
        let (lo, hi) = ctx.world.limits();
        for (i, c) in candidates.iter().enumerate().take(3) {
            let mut seeds = vec![vec![start.to_vec(), c.q.clone()]];
            if !c.approach.is_empty() {
                // Into the opening along the approach chain: only the free-space part moves.
                let mut via = vec![start.to_vec()];
                via.extend(c.approach.iter().cloned());
                via.push(c.q.clone());
                if ctx.path_is_certified(&via) {
                    return Some(FoundPath {
                        path: via,
                        candidate: i,
                        repaired: false,
                        certified: true,
                    });
                }
                seeds.insert(0, via);
            }
            let mid: Vec<f64> = start.iter().zip(&c.q).map(|(a, b)| 0.5 * (a + b)).collect();
            for (joint, offset) in [(1usize, -0.6), (1, 0.6), (0, 0.8), (0, -0.8)] {
                if joint < mid.len() {
                    let mut via = mid.clone();
                    via[joint] = (via[joint] + offset).clamp(lo[joint], hi[joint]);
                    seeds.push(vec![start.to_vec(), via, c.q.clone()]);
                }
            }
            for seed in seeds {
                if Instant::now() >= deadline {
                    return None;
                }
                if let Some(path) = ctx.repair(&seed, deadline) {
                    return Some(FoundPath {
                        path,
                        candidate: i,
                        repaired: false,
                        certified: true,
                    });
                }
            }
        }
        None
    }
}

/// The sampler: RRT-Connect over certified segments to all candidates at once, shortcut.
#[derive(Debug, Clone, Default)]
pub struct SamplerSource;

/// The world as the sampler sees it: limits as bounds, validity at the margin.
struct WorldSpace<'a> {
    world: &'a CollisionWorld,
    margin: f64,
}

impl Space for WorldSpace<'_> {
    fn dof(&self) -> usize {
        self.world.dof()
    }
    fn bounds(&self) -> (&[f64], &[f64]) {
        self.world.limits()
    }
    fn is_valid(&self, q: &[f64]) -> bool {
        self.world.is_valid(q, self.margin)
    }
    fn segment_is_valid(&self, a: &[f64], b: &[f64]) -> bool {
        certify_segment(self.world, a, b, self.margin).is_some()
    }
}

impl PathSource for SamplerSource {
    fn name(&self) -> &'static str {
        "sampler"
    }

    fn find(
        &self,
        ctx: &Context<'_>,
        start: &[f64],
        candidates: &[Candidate],
        deadline: Instant,
    ) -> Option<FoundPath> {
        let space = WorldSpace {
            world: ctx.world,
            margin: ctx.margin,
        };
        let goals: Vec<Vec<f64>> = candidates.iter().map(|c| c.q.clone()).collect();
        let branches: Vec<Vec<Vec<f64>>> = candidates.iter().map(|c| c.approach.clone()).collect();
        let settings = RrtSettings {
            seed: ctx.settings.seed,
            ..ctx.settings.rrt.clone()
        };
        match rrt_connect(&space, start, &goals, &branches, &settings, deadline) {
            RrtOutcome::Found { mut path, goal, .. } => {
                shortcut(
                    &space,
                    &mut path,
                    settings.shortcut_attempts,
                    settings.seed,
                    deadline,
                );
                Some(FoundPath {
                    path,
                    candidate: goal,
                    repaired: false,
                    certified: true,
                })
            }
            _ => None,
        }
    }
}

/// The planner for one robot chain: IK solver, limits and path sources built once.
#[derive(Debug)]
pub struct Planner {
    settings: PlannerSettings,
    ik: IkKind,
    vmax: Vec<f64>,
    amax: Vec<f64>,
    sources: Vec<Box<dyn PathSource>>,
}

#[derive(Debug)]
enum IkKind {
    Ur(Box<UrIk>),
    Numeric(Box<NumericIk>),
}

impl IkKind {
    fn solver(&self) -> &dyn IkSolver {
        match self {
            IkKind::Ur(s) => s.as_ref(),
            IkKind::Numeric(s) => s.as_ref(),
        }
    }
}

impl Planner {
    /// A planner for `chain` (which must be the chain of the worlds it will plan in) with the
    /// default sources: optimiser, then sampler.
    pub fn new(chain: &Chain, settings: PlannerSettings) -> Result<Self, PlanError> {
        settings.validate().map_err(PlanError::InvalidSettings)?;
        let ik = match UrIk::new(chain.clone(), settings.ik_tolerances) {
            Ok(ur) => IkKind::Ur(Box::new(ur)),
            Err(IkError::NotUrStructure { .. }) => {
                let s = prophet_ik::NumericIkSettings {
                    tolerances: settings.ik_tolerances,
                    seed: settings.seed,
                    ..settings.numeric_ik.clone()
                };
                IkKind::Numeric(Box::new(
                    NumericIk::new(chain.clone(), s)
                        .map_err(|e| PlanError::InvalidSettings(e.to_string()))?,
                ))
            }
            Err(e) => return Err(PlanError::InvalidSettings(e.to_string())),
        };
        let vmax = chain
            .joints()
            .iter()
            .map(|j| if j.limits.velocity.is_finite() { j.limits.velocity } else { 1.0 } * settings.velocity_scaling)
            .collect();
        let amax = chain
            .joints()
            .iter()
            .map(|j| {
                let a = j.limits.acceleration;
                (if a.is_finite() {
                    a
                } else {
                    settings.default_acceleration_limit
                }) * settings.acceleration_scaling
            })
            .collect();
        Ok(Planner {
            settings,
            ik,
            vmax,
            amax,
            sources: vec![Box::new(OptimizerSource), Box::new(SamplerSource)],
        })
    }

    /// Puts `source` first among the sources (the learned policy plugs in here). The straight
    /// lines to the candidates are still tried before any source.
    pub fn with_first_source(mut self, source: Box<dyn PathSource>) -> Self {
        self.sources.insert(0, source);
        self
    }

    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// The velocity and acceleration limits the trajectory keeps (after scaling).
    pub fn limits(&self) -> (&[f64], &[f64]) {
        (&self.vmax, &self.amax)
    }

    /// Plans from `start` to any of `goals` in `world`, keeping `margin` metres of clearance.
    ///
    /// Errors only when planning cannot start (wrong joint count, non-finite values, a negative
    /// margin); every other outcome is a [`PlanStatus`] in the result.
    pub fn plan(
        &self,
        world: &CollisionWorld,
        start: &[f64],
        goals: &[Goal],
        margin: f64,
    ) -> Result<PlanResult, PlanError> {
        let t0 = Instant::now();
        let deadline = t0 + self.settings.time_limit;
        // The sources stop early enough to leave the final certification and timing its share.
        let source_deadline = t0
            + self
                .settings
                .time_limit
                .mul_f64(1.0 - self.settings.final_reserve);
        let chain = world.chain();
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(PlanError::BadInput(format!(
                "clearance {margin} must be finite and non-negative"
            )));
        }
        if margin > world.self_clearance_limit() {
            return Err(PlanError::ClearanceAboveSelfLimit {
                clearance: margin,
                limit: world.self_clearance_limit(),
            });
        }
        chain
            .validate_finite(start)
            .map_err(|e| PlanError::BadInput(format!("start: {e}")))?;
        if goals.is_empty() {
            return Err(PlanError::BadInput("no goals".into()));
        }
        let mut timings = StageTimings::default();
        let mut result = PlanResult {
            status: PlanStatus::Solved,
            trajectory: None,
            path: None,
            goal_index: None,
            source: None,
            min_clearance: None,
            timings,
            candidates: 0,
            tried: Vec::new(),
            skipped: Vec::new(),
        };
        let finish = |mut r: PlanResult, mut timings: StageTimings, status: PlanStatus| {
            timings.total = t0.elapsed();
            r.timings = timings;
            r.status = status;
            Ok(r)
        };

        if let Some(r) = self.at_start(world, start, goals, margin, t0) {
            return Ok(r);
        }

        let _memo = MemoScope::enter(world, margin);

        // 1. The start.
        if let Err(e) = chain.validate_joints(start) {
            timings.validate = t0.elapsed();
            return finish(
                result,
                timings,
                PlanStatus::InvalidStart {
                    message: e.to_string(),
                },
            );
        }
        if !world.is_valid(start, margin) {
            let w = world.clearance(start);
            let message = format!(
                "start is {:.4} m from {} to {} (clearance {} m required)",
                Number(w.distance),
                world.name(w.a),
                world.name(w.b),
                Number(margin)
            );
            timings.validate = t0.elapsed();
            return finish(result, timings, PlanStatus::InvalidStart { message });
        }
        timings.validate = t0.elapsed();

        // 2. Goals to candidates.
        // (The straight lines to the candidates are tried while they are found: what the
        // optimiser tries first, before paying for approach chains, for checking farther IK
        // solutions or for any source, a policy included.)
        let ctx = Context {
            world,
            margin,
            settings: &self.settings,
        };
        let t_ik = Instant::now();
        let Candidates {
            mut candidates,
            failures,
            direct,
            line_time,
        } = self.candidates(world, start, goals, margin, (&ctx, source_deadline))?;
        timings.ik = t_ik.elapsed().saturating_sub(line_time);
        timings.path = line_time;
        result.candidates = candidates.len();
        if candidates.is_empty() {
            return finish(result, timings, PlanStatus::InvalidGoal { failures });
        }

        // 3. Path sources, and 4. certification (with repair of what a source handed over
        // uncertified; when the repair fails, the next source is tried).
        let t_path = Instant::now();
        let mut tried = Vec::new();
        let mut found = direct.map(|f| (OptimizerSource.name(), f));
        if found.is_some() {
            tried.push(OptimizerSource.name().to_string());
        }
        // Time of the approach chains (IK) and of the certification inside the source loop.
        let (mut chain_time, mut certify_time) = (Duration::ZERO, Duration::ZERO);
        if found.is_none() {
            let mut chains = false;
            for source in &self.sources {
                if Instant::now() >= source_deadline {
                    break;
                }
                if let Some(reason) = source.skip_reason(world) {
                    tracing::debug!(source = source.name(), %reason, "source skipped");
                    result.skipped.push(format!("{}: {reason}", source.name()));
                    continue;
                }
                if source.uses_approach_chains() && !chains {
                    let t_chains = Instant::now();
                    self.add_approach_chains(
                        world,
                        goals,
                        &mut candidates,
                        margin,
                        source_deadline,
                    );
                    chain_time = t_chains.elapsed();
                    chains = true;
                }
                tried.push(source.name().to_string());
                let Some(mut f) = source.find(&ctx, start, &candidates, source_deadline) else {
                    continue;
                };
                // A path must run from the start to the candidate it names, within the joint
                // limits; anything else is not a path to repair.
                let well_formed = f.candidate < candidates.len()
                    && f.path.len() >= 2
                    && f.path[0] == start
                    && f.path.last() == Some(&candidates[f.candidate].q)
                    && f.path.iter().all(|q| chain.validate_joints(q).is_ok());
                if !well_formed {
                    tracing::warn!(source = source.name(), "a source's path does not run from the start to its candidate within the limits");
                    continue;
                }
                let t_cert = Instant::now();
                let certified = f.certified || ctx.path_is_certified(&f.path);
                let repaired = if certified {
                    None
                } else {
                    ctx.repair(&f.path, source_deadline)
                };
                if let Some(p) = repaired {
                    // The repaired path is certified segment by segment; its shortcut keeps
                    // that (and, for a policy's rollout, leaves few waypoints to time).
                    f.path = ctx.shortcut(&p, source_deadline).unwrap_or(p);
                    f.repaired = true;
                } else if !certified {
                    tried.push(format!("{}+repair", source.name()));
                    certify_time += t_cert.elapsed();
                    continue;
                }
                certify_time += t_cert.elapsed();
                found = Some((source.name(), f));
                break;
            }
        }
        timings.ik += chain_time;
        timings.path += t_path.elapsed().saturating_sub(certify_time + chain_time);
        timings.certify = certify_time;
        let Some((name, f)) = found else {
            return finish(result, timings, PlanStatus::NoPath { tried });
        };

        // 5. Time, sample, certify the samples.
        let t_time = Instant::now();
        let timed = self.time_and_certify(world, &f.path, margin, deadline);
        // The budget is a promise: a trajectory finished after it is not returned. The check
        // and the reported total use the same instant (what follows only moves values).
        let done = Instant::now();
        let timed = timed.filter(|_| done <= deadline);
        timings.timing = done - t_time;
        let Some((trajectory, min_clearance)) = timed else {
            tried.push(if Instant::now() >= deadline {
                "timing (budget spent)".into()
            } else {
                "timing".into()
            });
            return finish(result, timings, PlanStatus::NoPath { tried });
        };
        result.trajectory = Some(trajectory);
        result.tried = tried;
        result.path = Some(f.path);
        result.goal_index = Some(candidates[f.candidate].goal);
        result.source = Some(if f.repaired {
            format!("{name}+repair")
        } else {
            name.to_string()
        });
        result.min_clearance = Some(min_clearance);
        timings.total = done - t0;
        result.timings = timings;
        Ok(result)
    }

    /// The fast path for a request that asks for no motion: every goal a joint goal and one of
    /// them bit for bit the start. Returns what the full pipeline returns for it (the first such
    /// goal, path `[start, goal]`, a one-point trajectory at rest, source "optimizer": the
    /// zero-length straight line is the optimiser's first seed), certified by the same safety
    /// predicates: the joint limits, and the start's clearance, a certified lower bound of the
    /// distance of every checked pair, at least the margin. `None` (the full pipeline decides)
    /// for anything else: a pose goal among the goals (its IK could fail with an error), a goal
    /// near but not equal to the start, a start out of limits or within [`AT_START_SLACK`] of
    /// the margin (so that both paths agree on the boundary), or a spent budget.
    fn at_start(
        &self,
        world: &CollisionWorld,
        start: &[f64],
        goals: &[Goal],
        margin: f64,
        t0: Instant,
    ) -> Option<PlanResult> {
        // The goal the full pipeline ranks first: the first at squared joint distance 0.
        let mut goal = None;
        for (g, target) in goals.iter().enumerate() {
            let GoalTarget::Joints(q) = &target.target else {
                return None;
            };
            let d: f64 = q.iter().zip(start).map(|(a, b)| (a - b) * (a - b)).sum();
            if goal.is_none() && q.len() == start.len() && d == 0.0 {
                if q.as_slice() != start {
                    return None;
                }
                goal = Some((g, q));
            }
        }
        let (goal, q) = goal?;
        // The goal is the start, so one check of the limits covers both.
        world.chain().validate_joints(start).ok()?;
        let clearance = world.clearance(start).distance;
        if !(clearance >= margin + AT_START_SLACK) {
            return None;
        }
        let dof = start.len();
        let trajectory = TimedTrajectory {
            points: vec![crate::timing::TimedPoint {
                time: 0.0,
                positions: start.to_vec(),
                velocities: vec![0.0; dof],
                accelerations: vec![0.0; dof],
            }],
        };
        let done = Instant::now();
        if done - t0 > self.settings.time_limit {
            return None;
        }
        Some(PlanResult {
            status: PlanStatus::Solved,
            trajectory: Some(trajectory),
            path: Some(vec![start.to_vec(), q.clone()]),
            goal_index: Some(goal),
            source: Some(OptimizerSource.name().to_string()),
            min_clearance: Some(clearance),
            timings: StageTimings {
                validate: done - t0,
                total: done - t0,
                ..StageTimings::default()
            },
            candidates: 1,
            tried: vec![OptimizerSource.name().to_string()],
            skipped: Vec::new(),
        })
    }

    /// Collision-free joint-goal candidates of every goal, nearest to the start first, and the
    /// reason each unusable goal failed.
    ///
    /// IK solutions of all goals are ranked by joint distance from the start first and checked
    /// for collision in that order, at most `max_candidates_per_goal` valid ones per goal. The
    /// straight line to each valid candidate is tried (until `line_deadline`) as soon as it
    /// is found, and the first certified one ends the search: the farther solutions are then
    /// never checked. That is the path the optimiser would return first anyway (its first
    /// seeds are these straight lines, in this order); the time spent on the lines is returned
    /// separately (it is path search, not IK).
    fn candidates(
        &self,
        world: &CollisionWorld,
        start: &[f64],
        goals: &[Goal],
        margin: f64,
        (ctx, line_deadline): (&Context<'_>, Instant),
    ) -> Result<Candidates, PlanError> {
        let chain = world.chain();
        // Every solution of every goal (goal, configuration), and the failures known before any
        // collision check.
        let mut raw: Vec<(usize, Vec<f64>)> = Vec::new();
        let mut solutions = vec![0usize; goals.len()];
        let mut known: Vec<Option<GoalFailure>> = vec![None; goals.len()];
        for (g, goal) in goals.iter().enumerate() {
            match &goal.target {
                GoalTarget::Joints(q) => match chain.validate_joints(q) {
                    Err(e) => {
                        known[g] = Some(GoalFailure::Invalid {
                            message: e.to_string(),
                        })
                    }
                    Ok(()) => {
                        raw.push((g, q.clone()));
                        solutions[g] = 1;
                    }
                },
                GoalTarget::Pose(pose) => match self.ik.solver().solve(pose, Some(start)) {
                    Ok(found) => {
                        solutions[g] = found.len();
                        raw.extend(found.iter().map(|s| (g, s.to_vec())));
                    }
                    Err(IkError::Unreachable {
                        position_error,
                        rotation_error,
                        ..
                    }) => {
                        known[g] = Some(GoalFailure::Unreachable {
                            position_error,
                            rotation_error,
                        })
                    }
                    Err(e) => return Err(PlanError::BadInput(format!("goal {g}: {e}"))),
                },
            }
        }
        let d = |q: &[f64]| {
            q.iter()
                .zip(start)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        };
        raw.sort_by(|a, b| d(&a.1).total_cmp(&d(&b.1)));
        let mut out = Candidates {
            candidates: Vec::new(),
            failures: Vec::new(),
            direct: None,
            line_time: Duration::ZERO,
        };
        let mut valid = vec![0usize; goals.len()];
        let mut first_bad: Vec<Option<Vec<f64>>> = vec![None; goals.len()];
        for (g, q) in raw {
            if valid[g] >= self.settings.max_candidates_per_goal {
                continue;
            }
            if !world.is_valid(&q, margin) {
                first_bad[g].get_or_insert(q);
                continue;
            }
            valid[g] += 1;
            out.candidates.push(Candidate {
                goal: g,
                q,
                approach: Vec::new(),
            });
            if Instant::now() < line_deadline {
                let t = Instant::now();
                let i = out.candidates.len() - 1;
                let path = vec![start.to_vec(), out.candidates[i].q.clone()];
                let free = ctx.path_is_certified(&path);
                out.line_time += t.elapsed();
                if free {
                    out.direct = Some(FoundPath {
                        path,
                        candidate: i,
                        repaired: false,
                        certified: true,
                    });
                    return Ok(out);
                }
            }
        }
        for g in 0..goals.len() {
            if let Some(f) = known[g].take() {
                out.failures.push(f);
            } else if valid[g] == 0 {
                let q = first_bad[g]
                    .as_deref()
                    .expect("a goal without failure has solutions");
                let w = world.clearance(q);
                out.failures.push(GoalFailure::InCollision {
                    solutions: solutions[g],
                    pair: (world.name(w.a).to_string(), world.name(w.b).to_string()),
                    distance: w.distance,
                });
            }
        }
        Ok(out)
    }

    /// Approach chains for the `approach_candidates` nearest candidates of pose goals (until
    /// `deadline`).
    fn add_approach_chains(
        &self,
        world: &CollisionWorld,
        goals: &[Goal],
        candidates: &mut [Candidate],
        margin: f64,
        deadline: Instant,
    ) {
        let mut with_chain = 0;
        for c in candidates.iter_mut() {
            if with_chain >= self.settings.approach_candidates || Instant::now() >= deadline {
                break;
            }
            if let GoalTarget::Pose(pose) = &goals[c.goal].target {
                c.approach = self.approach_chain(world, pose, &c.q, margin);
                with_chain += 1;
            }
        }
    }

    /// Configurations reaching `pose` backed off by `approach_step`, `2 approach_step`, ... up
    /// to `approach_distance` along the TCP z axis, each the IK solution nearest the previous
    /// one, as long as every segment is certified. Farthest first.
    fn approach_chain(
        &self,
        world: &CollisionWorld,
        pose: &nalgebra::Isometry3<f64>,
        goal: &[f64],
        margin: f64,
    ) -> Vec<Vec<f64>> {
        let step = self.settings.approach_step;
        let n = (self.settings.approach_distance / step).round() as usize;
        let axis = pose.rotation * nalgebra::Vector3::z();
        let mut chain: Vec<Vec<f64>> = Vec::new();
        let mut prev = goal.to_vec();
        for k in 1..=n {
            let mut back = *pose;
            back.translation.vector -= axis * (step * k as f64);
            let Ok(solutions) = self.ik.solver().solve(&back, Some(&prev)) else {
                break;
            };
            let q = solutions.get(0).to_vec();
            // The nearest solution must be a small continuation, not a jump to another branch.
            let jump = q
                .iter()
                .zip(&prev)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            if jump > 0.5 || certify_segment(world, &q, &prev, margin).is_none() {
                break;
            }
            chain.push(q.clone());
            prev = q;
        }
        chain.reverse();
        chain
    }

    /// Times the certified `path`, certifies the sampled trajectory's segments, and returns it
    /// with its certified minimum clearance. Falls back to unblended timing. `None` when a check
    /// fails or `deadline` passes first.
    fn time_and_certify(
        &self,
        world: &CollisionWorld,
        path: &[Vec<f64>],
        margin: f64,
        deadline: Instant,
    ) -> Option<(TimedTrajectory, f64)> {
        // The smallest exact distance met while certifying each path segment (from the memo
        // for the segments a source certified in this plan).
        let mut certified = Vec::with_capacity(path.len().saturating_sub(1));
        for s in path.windows(2) {
            if Instant::now() >= deadline {
                return None;
            }
            certified.push(certify_segment(world, &s[0], &s[1], margin)?);
        }
        let blended = self.settings.timing.clone();
        let unblended = TimingSettings {
            blend_tolerance: 0.0,
            ..blended.clone()
        };
        for timing in [blended, unblended] {
            if Instant::now() >= deadline {
                return None;
            }
            let Ok(traj) = parameterize(path, &self.vmax, &self.amax, &timing) else {
                continue;
            };
            let mut min_clearance = f64::INFINITY;
            let mut ok = true;
            let mut segment_hint = 0;
            for w in traj.points.windows(2) {
                // A chord whose ends lie on one certified segment of the path is part of that
                // segment, so it is certified already; only chords across blends need a check.
                if let Some(i) =
                    common_segment(path, &w[0].positions, &w[1].positions, &mut segment_hint)
                {
                    min_clearance = min_clearance.min(certified[i]);
                    continue;
                }
                if Instant::now() >= deadline {
                    return None;
                }
                match world.segment_is_safe(&w[0].positions, &w[1].positions, margin) {
                    SegmentCheck::Safe {
                        min_clearance_seen, ..
                    } => min_clearance = min_clearance.min(min_clearance_seen),
                    SegmentCheck::Unsafe { .. } => {
                        ok = false;
                        break;
                    }
                }
            }
            if ok {
                // Exact distances at the path's waypoints complete the picture (a segment far
                // from everything reports no distance at all).
                for q in path {
                    min_clearance = min_clearance.min(world.clearance(q).distance);
                }
                return Some((traj, min_clearance));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prophet_safety::scene::Scene;

    fn world(obstacles: &str) -> CollisionWorld {
        let text = format!(
            r#"{{"format": "prophet.scene/1", "name": "t",
                "robot": {{"urdf": "robots/ur10/ur10.urdf", "base": "base_link", "tip": "tool0"}},
                "start": [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0], "obstacles": [{obstacles}],
                "goals": [{{"joints": [0.8, -1.2, 1.4, -1.7, -1.57, 0.3]}}],
                "settings": {{"clearance": 0.01}}}}"#
        );
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/test.json");
        CollisionWorld::from_scene(&Scene::from_str(&text, &path).unwrap()).unwrap()
    }

    /// A memo entry is only ever used for its own world and margin, in either direction of
    /// the segment, and never after its plan.
    #[test]
    fn a_memo_entry_serves_only_its_world_and_margin_and_only_during_its_plan() {
        let open = world("");
        let wall = world(
            r#"{"name": "wall", "pose": {"position": [0.5, 0.5, 0.5], "orientation": [0, 0, 0, 1]}, "box": {"size": [0.1, 0.1, 1.5]}}"#,
        );
        let a = vec![0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0];
        let b = vec![1.4, -1.2, 1.4, -1.7, -1.57, 0.3];
        let truth_open = certify_segment(&open, &a, &b, 0.01);
        assert!(truth_open.is_some());
        assert_eq!(certify_segment(&wall, &a, &b, 0.01), None);
        {
            let _scope = MemoScope::enter(&open, 0.01);
            // A planted entry shows when the memo answers.
            MEMO.with(|m| {
                m.borrow_mut()
                    .as_mut()
                    .unwrap()
                    .entries
                    .insert(memo_key(&a, &b), Some(123.0))
            });
            assert_eq!(certify_segment(&open, &a, &b, 0.01), Some(123.0));
            assert_eq!(certify_segment(&open, &b, &a, 0.01), Some(123.0));
            assert_eq!(certify_segment(&wall, &a, &b, 0.01), None);
            assert_ne!(certify_segment(&open, &a, &b, 0.02), Some(123.0));
        }
        assert_eq!(certify_segment(&open, &a, &b, 0.01), truth_open);
    }
}
