//! Issue 4's acceptance over generated and shipped UR10 scenes.
//!
//! # Problems
//! - 510 feasible scenes from `prophet_safety::generate` (seed [`SEED`]): 170 each of
//!   `table_low`, `table_medium` and `table_high` (the low, medium and high complexity of the
//!   issue), plus [`NARROW_PER_FAMILY`] each of `shelf`, `bin` and `window` (narrow passages;
//!   the set is the table families plus the shipped scenes, which include two each of
//!   shelf, bin and window: the generated narrow scenes get every safety and correctness check
//!   below, but their solve rate is printed, not counted in the 99 %);
//! - every shipped scene in `scenes/ur10/`;
//! - [`INFEASIBLE_PER_FAMILY`] scenes per table family of each infeasible generator variant
//!   (`GoalInCollision`: a sphere around every goal's TCP; `GoalUnreachable`: goals beyond reach).
//!
//! # Feasibility
//! A problem counts as feasible when the generator wrote a witness for every goal (the
//! `Feasible` variant; for shipped scenes their `.meta.json`): a joint configuration reaching the
//! goal pose and a witness path from the start to it whose every sample (joint step at most
//! 0.01 rad) keeps the clearance plus 5 mm. The witness is sampled, not certified, so this test
//! checks each witness configuration again independently (FK within 1e-6 m of the goal, and the
//! independent distance below at least the clearance) before counting the problem feasible.
//! The README's demo scene has no meta file; it counts as feasible because the README promises
//! that it plans. Infeasible problems are the infeasible variants, known by construction.
//!
//! # What is asserted
//! - at least 99 % of the feasible problems are `Solved` within the planner's default 1 s budget,
//!   and no solved plan's total time exceeds the budget (the planner drops a trajectory finished
//!   late, so this is a promise of the planner, not a speed claim: the test compares against no
//!   speed target; under heavy load, hard scenes may run out of budget and count as unsolved);
//! - every returned trajectory passes `prophet check`'s logic (`prophet_safety::certify_trajectory`
//!   on the trajectory as it is written to file) and the independent dense check below, starts at
//!   the start, ends at a configuration whose TCP is at the reached goal, and keeps the joint
//!   position limits, the velocity limits and the planner's acceleration limits at every sample
//!   and between samples (finite differences);
//! - every infeasible problem ends `InvalidGoal` with the right reason for every goal
//!   (`InCollision` or `Unreachable`), and no trajectory.
//!
//! # The independent dense check
//! It never calls `CollisionWorld`'s queries: the robot's collision geometry is rebuilt here from
//! the URDF (link meshes read with `stl_io` and wrapped in their convex hull, which contains the
//! mesh, so distances to it never exceed distances to the real geometry), the gripper attachments
//! and obstacles from the scene's shapes, poses from the ik crate's forward kinematics, and
//! distances computed directly with parry (capsules as segment distance minus radius). The pairs
//! checked are every robot body against every obstacle except the scene's allowed pairs, and the
//! self pairs the world checks (`CollisionWorld::self_pairs`, the definition of which pairs must
//! not touch).
//!
//! Every straight segment between consecutive samples (what a controller executes and what the
//! certifier checks) is walked with a per-pair motion budget: a pair at distance `d` may move
//! `d - clearance` before it is evaluated again, and a point of a body moves at most
//! `sum_k |dq_k| L_k` when the joints move by `dq`, where `L_k` is a configuration-independent
//! bound on the distance from joint k's origin to the body (sum of the joint offsets in between
//! plus the body's radius). Where that proves a pair clear the step is long; where it does not
//! (a pair within a few millimetres) the pair is evaluated every 1e-3 rad of joint motion (the
//! largest joint's step), i.e. sampled densely. Every evaluated distance must be at least the
//! clearance minus 1e-6 m (the certifier is conservative by 1e-6 m; parry's GJK is accurate to
//! well below that).
//!
//! Runs on all cores (about a minute or two on 2 cores with `--release`).

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use nalgebra::Isometry3;
use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::shape::SharedShape;
use prophet_ik::{Chain, Shape};
use prophet_planner::pipeline::GoalFailure;
use prophet_planner::policy_source::PolicySource;
use prophet_planner::timing::TimedTrajectory;
use prophet_planner::{PlanResult, PlanStatus, Planner, PlannerSettings};
use prophet_safety::generate::{generate, Family, GeneratorSettings, Variant};
use prophet_safety::scene::{GoalTarget, Scene};
use prophet_safety::shape::ShapeSpec;
use prophet_safety::{certify_trajectory, CollisionWorld, Trajectory, TrajectoryPoint};

/// Seed of every generated scene (not the seeds of the shipped scenes or of the benchmarks).
const SEED: u64 = 4;
const TABLE_PER_FAMILY: u64 = 170;
const NARROW_PER_FAMILY: u64 = 10;
const INFEASIBLE_PER_FAMILY: u64 = 10;
/// Largest joint step (rad) between evaluations of a pair the motion bound cannot prove clear.
const DENSE_STEP: f64 = 1e-3;
const DISTANCE_TOLERANCE: f64 = 1e-6;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// A shape for the dense check, in a frame whose pose the caller composes.
#[derive(Clone)]
enum Solid {
    /// A convex parry shape posed by `local` in the owner's frame.
    Convex { shape: SharedShape, local: Pose },
    /// A capsule: its core segment (owner's frame) and radius.
    Capsule { core: SharedShape, radius: f64 },
}

/// URDF / scene conventions (cylinder and capsule axes along local z) to parry, written here
/// independently of the safety crate's conversion.
fn solid(shape: &Shape, origin: &Isometry3<f64>) -> Solid {
    let local = to_pose(origin);
    match shape {
        Shape::Box { size } => Solid::Convex {
            shape: SharedShape::cuboid(0.5 * size[0], 0.5 * size[1], 0.5 * size[2]),
            local,
        },
        Shape::Sphere { radius } => Solid::Convex {
            shape: SharedShape::ball(*radius),
            local,
        },
        Shape::Cylinder { radius, length } => Solid::Convex {
            // parry's cylinder axis is y: turn it onto z (+90 degrees about x takes y to z).
            shape: SharedShape::cylinder(0.5 * length, *radius),
            local: local
                * Pose::from_parts(
                    Vector::ZERO,
                    Rot3::from_rotation_x(std::f64::consts::FRAC_PI_2),
                ),
        },
        Shape::Capsule { radius, length } => {
            let a = origin * nalgebra::Point3::new(0.0, 0.0, -0.5 * length);
            let b = origin * nalgebra::Point3::new(0.0, 0.0, 0.5 * length);
            Solid::Capsule {
                core: SharedShape::segment(Vector::new(a.x, a.y, a.z), Vector::new(b.x, b.y, b.z)),
                radius: *radius,
            }
        }
        Shape::Mesh { path, scale } => {
            let mut file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
            let mesh = stl_io::read_stl(&mut file).unwrap_or_else(|e| panic!("{path:?}: {e}"));
            let points: Vec<Vector> = mesh
                .vertices
                .iter()
                .map(|v| {
                    Vector::new(
                        v[0] as f64 * scale[0],
                        v[1] as f64 * scale[1],
                        v[2] as f64 * scale[2],
                    )
                })
                .collect();
            Solid::Convex {
                shape: SharedShape::convex_hull(&points).expect("mesh hull"),
                local,
            }
        }
        other => panic!("the dense check knows no shape {other:?}"),
    }
}

fn spec_shape(spec: &ShapeSpec) -> Shape {
    match spec {
        ShapeSpec::Box { size } => Shape::Box { size: *size },
        ShapeSpec::Sphere { radius } => Shape::Sphere { radius: *radius },
        ShapeSpec::Cylinder { radius, length } => Shape::Cylinder {
            radius: *radius,
            length: *length,
        },
        ShapeSpec::Capsule { radius, length } => Shape::Capsule {
            radius: *radius,
            length: *length,
        },
        other => panic!("the dense check has no mesh obstacles in these scenes: {other:?}"),
    }
}

/// Radius of `solid` about its owner frame's origin (metres).
fn radius_about_origin(s: &Solid) -> f64 {
    match s {
        Solid::Convex { shape, local } => {
            let aabb = shape.compute_local_aabb();
            let half = (aabb.maxs - aabb.mins) * 0.5;
            let centre = local * ((aabb.maxs + aabb.mins) * 0.5);
            centre.length() + half.length()
        }
        Solid::Capsule { core, radius } => {
            let aabb = core.compute_local_aabb();
            aabb.mins.length().max(aabb.maxs.length()) + radius
        }
    }
}

fn distance(pa: &Pose, a: &Solid, pb: &Pose, b: &Solid) -> f64 {
    let (sa, la, ra) = match a {
        Solid::Convex { shape, local } => (shape, *pa * *local, 0.0),
        Solid::Capsule { core, radius } => (core, *pa, *radius),
    };
    let (sb, lb, rb) = match b {
        Solid::Convex { shape, local } => (shape, *pb * *local, 0.0),
        Solid::Capsule { core, radius } => (core, *pb, *radius),
    };
    parry3d_f64::query::distance(&la, sa.as_ref(), &lb, sb.as_ref())
        .expect("supported pair")
        .distance
        - ra
        - rb
}

/// A robot body: which link frame it moves with and its reach bounds.
struct RobotSolid {
    owner: String,
    /// Index into `Chain::links` (its pose is `frames.links[link]`).
    link: usize,
    solid: Solid,
    /// `reach[k]`: bound on the distance from actuated joint k's origin to any point of the
    /// body (infinite-free; 0 for joints that do not move it).
    reach: Vec<f64>,
}

/// The independent model of one scene.
struct DenseModel {
    chain: Chain,
    robot: Vec<RobotSolid>,
    obstacles: Vec<(Pose, Solid)>,
    /// (robot body, obstacle) pairs checked.
    obstacle_pairs: Vec<(usize, usize)>,
    /// (robot body, robot body) pairs checked.
    self_pairs: Vec<(usize, usize)>,
    clearance: f64,
}

/// The robot's link geometry (convex hulls of the meshes), built once for every scene.
fn link_solids(chain: &Chain) -> Vec<(String, usize, Solid)> {
    let mut out = Vec::new();
    for (i, link) in chain.links().iter().enumerate() {
        for g in &link.collision {
            out.push((link.name.clone(), i, solid(&g.shape, &g.origin)));
        }
    }
    out
}

impl DenseModel {
    fn new(scene: &Scene, world: &CollisionWorld, links: &[(String, usize, Solid)]) -> DenseModel {
        let chain = scene.chain.clone();
        let mut robot: Vec<RobotSolid> = links
            .iter()
            .map(|(owner, link, solid)| RobotSolid {
                owner: owner.clone(),
                link: *link,
                solid: solid.clone(),
                reach: Vec::new(),
            })
            .collect();
        for a in &scene.attachments {
            let shape = spec_shape(&a.shape);
            robot.push(RobotSolid {
                owner: a.name.clone(),
                link: a.link_index,
                solid: solid(&shape, &a.pose),
                reach: Vec::new(),
            });
        }
        // Reach: joint k's origin to the link's frame through the joint offsets in between
        // (frame f is after actuated joint f - 1), then the link's offset in its frame and the
        // body's radius about the link origin.
        let joints = chain.joints();
        for body in &mut robot {
            let link = &chain.links()[body.link];
            let frame = link.frame;
            let r = link.offset.translation.vector.norm() + radius_about_origin(&body.solid);
            body.reach = (0..joints.len())
                .map(|k| {
                    if k + 1 > frame {
                        0.0
                    } else {
                        (k + 1..frame)
                            .map(|m| joints[m].origin.translation.vector.norm())
                            .sum::<f64>()
                            + r
                    }
                })
                .collect();
        }
        let obstacles: Vec<(Pose, Solid)> = scene
            .obstacles
            .iter()
            .map(|o| (Pose::IDENTITY, solid(&spec_shape(&o.shape), &o.pose)))
            .collect();
        let allowed: HashSet<(String, String)> = scene
            .allowed_collisions
            .iter()
            .flat_map(|(a, b)| [(a.clone(), b.clone()), (b.clone(), a.clone())])
            .collect();
        let mut obstacle_pairs = Vec::new();
        for (i, b) in robot.iter().enumerate() {
            for (j, o) in scene.obstacles.iter().enumerate() {
                if !allowed.contains(&(b.owner.clone(), o.name.clone())) {
                    obstacle_pairs.push((i, j));
                }
            }
        }
        // The self pairs the world checks, by owner name.
        let checked: HashSet<(String, String)> = world
            .self_pairs()
            .iter()
            .flat_map(|&(a, b)| {
                let na = world.name(world.bodies()[a as usize].owner).to_string();
                let nb = world.name(world.bodies()[b as usize].owner).to_string();
                [(na.clone(), nb.clone()), (nb, na)]
            })
            .collect();
        let mut self_pairs = Vec::new();
        for i in 0..robot.len() {
            for j in i + 1..robot.len() {
                if checked.contains(&(robot[i].owner.clone(), robot[j].owner.clone())) {
                    self_pairs.push((i, j));
                }
            }
        }
        assert!(
            !self_pairs.is_empty() && !obstacle_pairs.is_empty(),
            "the dense check must check something"
        );
        DenseModel {
            chain,
            robot,
            obstacles,
            obstacle_pairs,
            self_pairs,
            clearance: scene.clearance,
        }
    }

    fn pairs(&self) -> usize {
        self.obstacle_pairs.len() + self.self_pairs.len()
    }

    /// Distance of pair `p` (obstacle pairs first, then self pairs) at link poses `links`.
    fn pair_distance(&self, p: usize, links: &[Isometry3<f64>]) -> f64 {
        let pose = |b: usize| to_pose(&links[self.robot[b].link]);
        if p < self.obstacle_pairs.len() {
            let (b, o) = self.obstacle_pairs[p];
            let (po, so) = &self.obstacles[o];
            distance(&pose(b), &self.robot[b].solid, po, so)
        } else {
            let (a, b) = self.self_pairs[p - self.obstacle_pairs.len()];
            distance(
                &pose(a),
                &self.robot[a].solid,
                &pose(b),
                &self.robot[b].solid,
            )
        }
    }

    /// How far (m) pair `p` can close when the joints move by `dq`: the sum of both bodies'
    /// largest point displacements (obstacles do not move).
    fn pair_rate(&self, p: usize, dq: &[f64]) -> f64 {
        let motion = |b: usize| {
            self.robot[b]
                .reach
                .iter()
                .zip(dq)
                .map(|(l, d)| l * d.abs())
                .sum::<f64>()
        };
        if p < self.obstacle_pairs.len() {
            motion(self.obstacle_pairs[p].0)
        } else {
            let (a, b) = self.self_pairs[p - self.obstacle_pairs.len()];
            motion(a) + motion(b)
        }
    }

    /// The smallest distance evaluated along the polyline `points` (straight joint segments),
    /// or the first configuration closer than the clearance: `Err((segment, t, pair, distance))`.
    /// Also returns the number of evaluations.
    fn check(&self, points: &[&[f64]]) -> Result<(f64, usize), (usize, f64, usize, f64)> {
        let n = self.pairs();
        let mut slack = vec![0.0; n];
        let mut evaluations = 0;
        let mut min = f64::INFINITY;
        let mut frames = self.chain.frames(points[0]);
        // Evaluates the pairs whose slack is used up, at configuration q.
        let mut evaluate = |q: &[f64], slack: &mut [f64], all: bool, seg: usize, t: f64| {
            self.chain.frames_into(q, &mut frames);
            for (p, s) in slack.iter_mut().enumerate() {
                if all || *s <= 0.0 {
                    let d = self.pair_distance(p, &frames.links);
                    evaluations += 1;
                    min = min.min(d);
                    if d < self.clearance - DISTANCE_TOLERANCE {
                        return Err((seg, t, p, d));
                    }
                    *s = d - self.clearance;
                }
            }
            Ok(())
        };
        evaluate(points[0], &mut slack, true, 0, 0.0)?;
        let mut q = points[0].to_vec();
        for (seg, w) in points.windows(2).enumerate() {
            let dq: Vec<f64> = w[1].iter().zip(w[0]).map(|(b, a)| b - a).collect();
            let largest = dq.iter().fold(0.0_f64, |m, d| m.max(d.abs()));
            if largest == 0.0 {
                continue;
            }
            let rates: Vec<f64> = (0..n).map(|p| self.pair_rate(p, &dq)).collect();
            let dense = DENSE_STEP / largest;
            let mut t = 0.0;
            while t < 1.0 {
                // The next parameter where some pair's slack runs out, but at least a dense
                // step ahead (pairs the bound cannot prove are sampled there instead).
                let proven = slack
                    .iter()
                    .zip(&rates)
                    .map(|(s, r)| if *r > 0.0 { s / r } else { f64::INFINITY })
                    .fold(f64::INFINITY, f64::min);
                let next = (t + proven.max(dense)).min(1.0);
                for (s, r) in slack.iter_mut().zip(&rates) {
                    *s -= r * (next - t);
                }
                for (x, (a, d)) in q.iter_mut().zip(w[0].iter().zip(&dq)) {
                    *x = a + next * d;
                }
                if next == 1.0 {
                    q.copy_from_slice(w[1]);
                }
                evaluate(&q, &mut slack, false, seg, next)?;
                t = next;
            }
        }
        Ok((min, evaluations))
    }
}

enum Expect {
    Feasible,
    GoalInCollision,
    GoalUnreachable,
}

struct Problem {
    name: String,
    scene: Scene,
    expect: Expect,
    /// Witness configurations per goal (feasible generated and shipped scenes).
    witnesses: Vec<Vec<f64>>,
    /// A generated shelf, bin or window scene (solve rate reported, not counted).
    narrow: bool,
}

fn generated(family: Family, index: u64, variant: Variant) -> Problem {
    let dir = repo().join("scenes/ur10");
    let settings = GeneratorSettings {
        variant,
        ..Default::default()
    };
    let g = generate(family, SEED, index, &dir, &settings)
        .unwrap_or_else(|e| panic!("{family:?} {index}: {e}"));
    let path = dir.join(format!("generated_{}", g.meta.scene));
    let scene = Scene::from_str(&g.scene_json(), &path).expect("generated scenes load");
    Problem {
        name: format!("{:?}/{}/{index}", variant, family.name()),
        scene,
        expect: match variant {
            Variant::Feasible => Expect::Feasible,
            Variant::GoalInCollision => Expect::GoalInCollision,
            Variant::GoalUnreachable => Expect::GoalUnreachable,
        },
        witnesses: g.meta.witnesses.iter().map(|w| w.joints.clone()).collect(),
        narrow: matches!(family, Family::Shelf | Family::Bin | Family::Window),
    }
}

fn shipped() -> Vec<Problem> {
    let dir = repo().join("scenes/ur10");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_str().unwrap();
            n.ends_with(".json") && !n.ends_with(".meta.json")
        })
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let scene = Scene::from_file(&f).unwrap();
            let meta = f.with_extension("meta.json");
            let witnesses = if meta.exists() {
                let v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
                v["witnesses"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|w| serde_json::from_value(w["joints"].clone()).unwrap())
                    .collect()
            } else {
                Vec::new()
            };
            Problem {
                name: format!("shipped/{}", f.file_name().unwrap().to_str().unwrap()),
                scene,
                expect: Expect::Feasible,
                witnesses,
                narrow: false,
            }
        })
        .collect()
}

/// The trajectory as `prophet plan` writes it (the pinned file format's structure).
fn as_file(traj: &TimedTrajectory, chain: &Chain, goal: usize) -> Trajectory {
    Trajectory {
        format: "prophet.trajectory/1".into(),
        joint_names: chain.joint_names().iter().map(|n| n.to_string()).collect(),
        points: traj
            .points
            .iter()
            .map(|p| TrajectoryPoint {
                positions: p.positions.clone(),
                velocities: Some(p.velocities.clone()),
                accelerations: Some(p.accelerations.clone()),
                time_from_start: Some(p.time),
            })
            .collect(),
        goal_index: Some(goal),
        report: Default::default(),
    }
}

#[derive(Default)]
struct Tally {
    feasible: usize,
    solved: usize,
    /// Generated narrow-passage problems (shelf, bin, window): not in the 99 % (see above).
    narrow: usize,
    narrow_solved: usize,
    infeasible: usize,
    evaluations: usize,
    unsolved: Vec<String>,
    /// Unsolved plans that ended after the budget.
    late_unsolved: usize,
    failures: Vec<String>,
    /// Solved plans per source (printed).
    sources: std::collections::BTreeMap<String, usize>,
}

/// Checks one problem; returns a description of every broken promise.
fn run(
    problem: &Problem,
    links: &[(String, usize, Solid)],
    tally: &Mutex<Tally>,
    policy: Option<&PolicySource>,
) {
    let s = &problem.scene;
    let world = CollisionWorld::from_scene(s).expect("world");
    let settings = PlannerSettings::default();
    let budget = settings.time_limit;
    let mut planner = Planner::new(world.chain(), settings).expect("planner");
    if let Some(p) = policy {
        planner = planner.with_first_source(Box::new(p.clone()));
    }
    let result: PlanResult = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .expect("plans start");
    if let (PlanStatus::Solved, Some(source)) = (&result.status, &result.source) {
        *tally
            .lock()
            .unwrap()
            .sources
            .entry(source.clone())
            .or_default() += 1;
    }
    let mut failures = Vec::new();
    let mut fail = |m: String| failures.push(format!("{}: {m}", problem.name));
    // Solved plans must keep the budget (the planner drops a trajectory finished late); an
    // unsolved plan may end a little late under load (a running SQP iteration or segment check
    // is not interrupted) and is only counted.
    if result.timings.total > budget {
        if result.status == PlanStatus::Solved {
            fail(format!(
                "solved in {:?}, over the budget",
                result.timings.total
            ));
        } else {
            let mut t = tally.lock().unwrap();
            t.late_unsolved += 1;
        }
    }
    let mut evaluations = 0;
    match problem.expect {
        Expect::Feasible => {
            let model = DenseModel::new(s, &world, links);
            // The witnesses, checked independently.
            for (g, w) in problem.witnesses.iter().enumerate() {
                if let GoalTarget::Pose(goal) = &s.goals[g].target {
                    let tcp = s.chain.tcp_pose(w);
                    let err = (tcp.translation.vector - goal.translation.vector).norm();
                    if err > 1e-6 {
                        fail(format!("witness {g} is {err} m from its goal"));
                    }
                }
                if let Err(e) = model.check(&[w.as_slice()]) {
                    fail(format!("witness {g} is closer than the clearance: {e:?}"));
                }
            }
            let Some(traj) = &result.trajectory else {
                if result.status == PlanStatus::Solved {
                    fail("solved without a trajectory".into());
                }
                let mut t = tally.lock().unwrap();
                if problem.narrow {
                    t.narrow += 1;
                } else {
                    t.feasible += 1;
                }
                t.unsolved
                    .push(format!("{}: {:?}", problem.name, result.status));
                t.failures.extend(failures);
                return;
            };
            if result.status != PlanStatus::Solved {
                fail(format!("a trajectory with status {:?}", result.status));
            }
            let goal = result.goal_index.expect("solved plans name their goal");
            // prophet check's logic on the trajectory as written.
            if let Err(v) = certify_trajectory(&world, &as_file(traj, &s.chain, goal), s.clearance)
            {
                fail(format!("prophet check rejects it: {v:?}"));
            }
            // The independent dense check of every executed segment.
            let points: Vec<&[f64]> = traj.points.iter().map(|p| p.positions.as_slice()).collect();
            match model.check(&points) {
                Ok((_, n)) => evaluations = n,
                Err((seg, t, p, d)) => fail(format!(
                    "dense check: segment {seg} t {t:.4} pair {p} at {d} m (clearance {})",
                    s.clearance
                )),
            }
            // Ends.
            if traj.points[0].positions != s.start {
                fail("does not start at the start".into());
            }
            let end = &traj.points.last().unwrap().positions;
            match &s.goals[goal].target {
                GoalTarget::Pose(pose) => {
                    let tcp = s.chain.tcp_pose(end);
                    let dp = (tcp.translation.vector - pose.translation.vector).norm();
                    let dr = tcp.rotation.angle_to(&pose.rotation);
                    if dp > s.goals[goal].position_tolerance
                        || dr > s.goals[goal].orientation_tolerance
                    {
                        fail(format!("ends {dp} m / {dr} rad from goal {goal}"));
                    }
                }
                GoalTarget::Joints(q) => {
                    if q.iter().zip(end).any(|(a, b)| (a - b).abs() > 1e-9) {
                        fail(format!("ends away from joint goal {goal}"));
                    }
                }
            }
            // Limits at every sample and between samples.
            let (vmax, amax) = planner.limits();
            let joints = s.chain.joints();
            for (i, p) in traj.points.iter().enumerate() {
                for j in 0..joints.len() {
                    let l = &joints[j].limits;
                    if p.positions[j] < l.lower || p.positions[j] > l.upper {
                        fail(format!(
                            "sample {i} joint {j} position {} out of limits",
                            p.positions[j]
                        ));
                    }
                    if p.velocities[j].abs() > vmax[j].min(l.velocity) * (1.0 + 1e-9) {
                        fail(format!("sample {i} joint {j} velocity {}", p.velocities[j]));
                    }
                    if p.accelerations[j].abs() > amax[j] * (1.0 + 1e-9) {
                        fail(format!(
                            "sample {i} joint {j} acceleration {}",
                            p.accelerations[j]
                        ));
                    }
                }
                if let Some(n) = traj.points.get(i + 1) {
                    let h = n.time - p.time;
                    if h <= 0.0 {
                        fail(format!("sample {i}: time does not increase"));
                        continue;
                    }
                    for j in 0..joints.len() {
                        let v = (n.positions[j] - p.positions[j]) / h;
                        let a = (n.velocities[j] - p.velocities[j]) / h;
                        if v.abs() > vmax[j] * (1.0 + 1e-9) || a.abs() > amax[j] * (1.0 + 1e-9) {
                            fail(format!(
                                "samples {i}-{}: joint {j} moves at {v} rad/s, {a} rad/s^2",
                                i + 1
                            ));
                        }
                    }
                }
            }
            let mut t = tally.lock().unwrap();
            if problem.narrow {
                t.narrow += 1;
                t.narrow_solved += 1;
            } else {
                t.feasible += 1;
                t.solved += 1;
            }
            t.evaluations += evaluations;
            t.failures.extend(failures);
        }
        Expect::GoalInCollision | Expect::GoalUnreachable => {
            match &result.status {
                PlanStatus::InvalidGoal { failures: reasons } => {
                    if reasons.len() != s.goals.len() {
                        fail(format!(
                            "{} reasons for {} goals",
                            reasons.len(),
                            s.goals.len()
                        ));
                    }
                    for (g, r) in reasons.iter().enumerate() {
                        let right = match problem.expect {
                            Expect::GoalInCollision => matches!(r, GoalFailure::InCollision { .. }),
                            _ => matches!(r, GoalFailure::Unreachable { .. }),
                        };
                        if !right {
                            fail(format!("goal {g}: wrong reason {r:?}"));
                        }
                    }
                }
                other => fail(format!("expected InvalidGoal, got {other:?}")),
            }
            if result.trajectory.is_some() {
                fail("an infeasible problem got a trajectory".into());
            }
            let mut t = tally.lock().unwrap();
            t.infeasible += 1;
            t.failures.extend(failures);
        }
    }
}

/// The planner's budget is wall-clock time: the tests that plan against it take the machine one
/// at a time (each uses every core itself), so that none of them is judged on a machine the
/// others are loading.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static MACHINE: Mutex<()> = Mutex::new(());
    MACHINE.lock().unwrap_or_else(|e| e.into_inner())
}

#[test]
fn at_least_99_percent_of_feasible_problems_are_solved_and_every_answer_is_safe_and_right() {
    let _machine = one_at_a_time();
    acceptance(None);
}

/// The same problems and promises with the shipped UR10 policy as the planner's first source
/// after the straight lines (issue 6: "with repair and fallback the planner issue's bar still
/// holds").
#[test]
fn with_the_shipped_policy_the_same_bar_holds() {
    let _machine = one_at_a_time();
    let policy = PolicySource::load(&repo().join("scenes/policies/ur10")).expect("shipped policy");
    acceptance(Some(&policy));
}

/// Scenes of robots the policy was not trained on (scenes/panda, scenes/ur5, scenes/lift_arm,
/// scenes/fetch; a 7-joint arm, a 6-joint arm with the UR10's joints but other lengths, a
/// synthetic 7-joint arm on a prismatic lift whose collision geometry is URDF boxes, cylinders
/// and spheres, and Fetch's 8-joint torso and arm, with its meshes and as 112 spheres),
/// planned with the shipped UR10 policy plugged in: every one solved, and every promise above
/// checked by the same independent dense check, built from each robot's own URDF.
#[test]
fn scenes_of_other_robots_are_solved_safely_with_the_ur10_policy_plugged_in() {
    let _machine = one_at_a_time();
    let policy = PolicySource::load(&repo().join("scenes/policies/ur10")).expect("shipped policy");
    let mut problems = Vec::new();
    for dir in [
        "scenes/panda",
        "scenes/ur5",
        "scenes/lift_arm",
        "scenes/fetch",
    ] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        for f in files {
            problems.push(Problem {
                name: format!("{dir}/{}", f.file_name().unwrap().to_str().unwrap()),
                scene: Scene::from_file(&f).unwrap(),
                expect: Expect::Feasible,
                witnesses: Vec::new(),
                narrow: false,
            });
        }
    }
    assert!(
        problems.len() >= 14,
        "the shipped Panda, UR5, lift-arm and Fetch scenes are there"
    );
    let tally = Mutex::new(Tally::default());
    for problem in &problems {
        run(
            problem,
            &link_solids(&problem.scene.chain),
            &tally,
            Some(&policy),
        );
    }
    let t = tally.into_inner().unwrap();
    println!(
        "other robots: {} / {} solved, sources {:?}",
        t.solved, t.feasible, t.sources
    );
    assert!(t.failures.is_empty(), "{:#?}", t.failures);
    assert_eq!(
        (t.solved, t.feasible),
        (problems.len(), problems.len()),
        "{:?}",
        t.unsolved
    );
}

fn acceptance(policy: Option<&PolicySource>) {
    let mut jobs: Vec<(Family, u64, Variant)> = Vec::new();
    for family in [Family::TableLow, Family::TableMedium, Family::TableHigh] {
        jobs.extend((0..TABLE_PER_FAMILY).map(|i| (family, i, Variant::Feasible)));
        for variant in [Variant::GoalInCollision, Variant::GoalUnreachable] {
            jobs.extend((0..INFEASIBLE_PER_FAMILY).map(|i| (family, i, variant)));
        }
    }
    for family in [Family::Shelf, Family::Bin, Family::Window] {
        jobs.extend((0..NARROW_PER_FAMILY).map(|i| (family, i, Variant::Feasible)));
    }
    let shipped = shipped();
    assert!(shipped.len() >= 13, "the shipped UR10 scenes are there");
    let chain = shipped[0].scene.chain.clone();
    let links = link_solids(&chain);
    let tally = Mutex::new(Tally::default());
    let next = AtomicUsize::new(0);
    let total = jobs.len() + shipped.len();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= total {
                    break;
                }
                if i < shipped.len() {
                    run(&shipped[i], &links, &tally, policy);
                } else {
                    let (family, index, variant) = jobs[i - shipped.len()];
                    run(&generated(family, index, variant), &links, &tally, policy);
                }
            });
        }
    });
    let t = tally.into_inner().unwrap();
    eprintln!(
        "acceptance ({}): {} feasible, {} solved; narrow {} of {} solved; {} infeasible; {} dense-check distance evaluations; {} unsolved plans ended after the budget; solved per source: {:?}; unsolved: {:?}; broken promises: {:?}",
        if policy.is_some() { "shipped policy" } else { "no policy" },
        t.feasible, t.solved, t.narrow_solved, t.narrow, t.infeasible, t.evaluations, t.late_unsolved, t.sources, t.unsolved, t.failures
    );
    assert!(
        t.failures.is_empty(),
        "{} broken promises:\n{}",
        t.failures.len(),
        t.failures.join("\n")
    );
    assert_eq!(t.feasible, shipped.len() + 3 * TABLE_PER_FAMILY as usize);
    assert_eq!(t.narrow, 3 * NARROW_PER_FAMILY as usize);
    assert_eq!(t.infeasible, 3 * 2 * INFEASIBLE_PER_FAMILY as usize);
    assert!(
        t.solved as f64 >= 0.99 * t.feasible as f64,
        "{} of {} feasible problems solved: {:?}",
        t.solved,
        t.feasible,
        t.unsolved
    );
}

/// The dense check itself must see a collision: a trajectory straight through an obstacle.
#[test]
fn the_dense_check_rejects_a_segment_through_an_obstacle() {
    let problem = generated(Family::TableMedium, 0, Variant::Feasible);
    let s = &problem.scene;
    let world = CollisionWorld::from_scene(s).unwrap();
    let links = link_solids(&s.chain);
    let model = DenseModel::new(s, &world, &links);
    // From the start, down through the table: shoulder lift towards the table surface.
    let mut down = s.start.clone();
    down[1] += 2.0;
    let clipped: Vec<f64> = down
        .iter()
        .zip(s.chain.joints())
        .map(|(x, j)| x.clamp(j.limits.lower, j.limits.upper))
        .collect();
    assert!(!world
        .segment_is_safe(&s.start, &clipped, s.clearance)
        .is_safe());
    assert!(model.check(&[&s.start, &clipped]).is_err());
    // And accepts the witness path's start and the start itself.
    assert!(model.check(&[&s.start]).is_ok());
}

/// The two geometry models agree: at seeded random configurations of a scene, the smallest
/// distance over the checked pairs computed here equals the safety crate's exact clearance
/// (within 1e-6 m) wherever neither model reports contact.
#[test]
fn the_dense_check_and_the_safety_crate_agree_on_the_clearance() {
    use rand::{Rng, SeedableRng};
    let problem = generated(Family::TableHigh, 1, Variant::Feasible);
    let s = &problem.scene;
    let world = CollisionWorld::from_scene(s).unwrap();
    let links = link_solids(&s.chain);
    let model = DenseModel::new(s, &world, &links);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (lo, hi) = world.limits();
    let mut compared = 0;
    for _ in 0..1000 {
        let q: Vec<f64> = lo
            .iter()
            .zip(hi)
            .map(|(l, h)| rng.random_range(*l..*h))
            .collect();
        let frames = s.chain.frames(&q);
        let ours = (0..model.pairs())
            .map(|p| model.pair_distance(p, &frames.links))
            .fold(f64::INFINITY, f64::min);
        let theirs = world.clearance(&q).distance;
        if ours > 1e-9 && theirs > 1e-9 {
            assert!(
                (ours - theirs).abs() <= 1e-6,
                "at {q:?}: dense model {ours} m, safety crate {theirs} m"
            );
            compared += 1;
        } else {
            assert!(
                ours <= 1e-6 && theirs <= 1e-6,
                "contact in one model only: {ours} vs {theirs}"
            );
        }
    }
    assert!(compared > 200, "only {compared} separated configurations");
}
