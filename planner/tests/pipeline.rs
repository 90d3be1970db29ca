//! The pipeline end to end on UR10 scenes built here: certified output, limits, typed failures.

use prophet_planner::{PlanStatus, Planner, PlannerSettings};
use prophet_safety::scene::Scene;
use prophet_safety::CollisionWorld;

fn scene(obstacles: &str, goals: &str, start: &str) -> Scene {
    let text = format!(
        r#"{{"format": "prophet.scene/1", "name": "t",
            "robot": {{"urdf": "robots/ur10/ur10.urdf", "base": "base_link", "tip": "tool0"}},
            "start": {start}, "obstacles": [{obstacles}], "goals": [{goals}],
            "settings": {{"clearance": 0.01}}}}"#
    );
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/test.json");
    Scene::from_str(&text, &path).unwrap()
}

const START: &str = "[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]";
const TABLE: &str = r#"{"name": "table", "pose": {"position": [0.0, 0.0, -0.08], "orientation": [0, 0, 0, 1]}, "box": {"size": [2.0, 2.0, 0.1]}}"#;

fn check_solved(s: &Scene) -> prophet_planner::PlanResult {
    let world = CollisionWorld::from_scene(s).unwrap();
    let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert_eq!(r.status, PlanStatus::Solved, "{:?}", r.status);
    let traj = r.trajectory.as_ref().unwrap();
    assert_eq!(traj.points[0].positions, s.start);
    let (vmax, amax) = planner.limits();
    for w in traj.points.windows(2) {
        // Independent dense check of every executed segment, at 1e-3 rad.
        let n = 20;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let q: Vec<f64> = w[0]
                .positions
                .iter()
                .zip(&w[1].positions)
                .map(|(a, b)| a + t * (b - a))
                .collect();
            assert!(world.clearance(&q).distance >= s.clearance - 1e-9);
        }
    }
    for p in &traj.points {
        world.chain().validate_joints(&p.positions).unwrap();
        for j in 0..6 {
            assert!(p.velocities[j].abs() <= vmax[j] * (1.0 + 1e-9));
            assert!(p.accelerations[j].abs() <= amax[j] * (1.0 + 1e-9));
        }
    }
    r
}

#[test]
fn a_joint_goal_in_free_space_is_solved_by_the_straight_line() {
    let s = scene(
        TABLE,
        r#"{"joints": [0.8, -1.2, 1.4, -1.7, -1.57, 0.3]}"#,
        START,
    );
    let r = check_solved(&s);
    assert_eq!(r.source.as_deref(), Some("optimizer"));
    let end = &r
        .trajectory
        .unwrap()
        .points
        .last()
        .unwrap()
        .positions
        .clone();
    assert!(end
        .iter()
        .zip([0.8, -1.2, 1.4, -1.7, -1.57, 0.3])
        .all(|(a, b)| (a - b).abs() < 1e-9));
}

#[test]
fn a_pose_goal_behind_a_post_is_reached_around_it() {
    let goal = r#"{"pose": {"position": [0.0, 0.75, 0.3], "orientation": [1, 0, 0, 0]}}"#;
    let post = r#"{"name": "post", "pose": {"position": [0.55, 0.45, 0.4], "orientation": [0, 0, 0, 1]}, "cylinder": {"radius": 0.08, "length": 0.8}}"#;
    let s = scene(&format!("{TABLE}, {post}"), goal, START);
    let r = check_solved(&s);
    let world = CollisionWorld::from_scene(&s).unwrap();
    let end = r
        .trajectory
        .unwrap()
        .points
        .last()
        .unwrap()
        .positions
        .clone();
    let tcp = world.chain().tcp_pose(&end);
    assert!((tcp.translation.vector - nalgebra::Vector3::new(0.0, 0.75, 0.3)).norm() < 1e-6);
}

#[test]
fn a_start_in_collision_is_invalid_start() {
    let wall = r#"{"name": "wall", "pose": {"position": [0.6, 0.2, 0.5], "orientation": [0, 0, 0, 1]}, "box": {"size": [0.6, 0.6, 0.6]}}"#;
    let s = scene(
        &format!("{TABLE}, {wall}"),
        r#"{"joints": [0.8, -1.2, 1.4, -1.7, -1.57, 0.3]}"#,
        "[0.0, -0.3, 0.0, 0.0, 0.0, 0.0]",
    );
    let world = CollisionWorld::from_scene(&s).unwrap();
    let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert!(
        matches!(r.status, PlanStatus::InvalidStart { .. }),
        "{:?}",
        r.status
    );
    assert!(r.trajectory.is_none());
}

#[test]
fn unreachable_and_colliding_goals_are_invalid_goal_with_a_reason_each() {
    let block = r#"{"name": "block", "pose": {"position": [0.7, 0.2, 0.3], "orientation": [0, 0, 0, 1]}, "box": {"size": [0.3, 0.3, 0.3]}}"#;
    let goals = r#"{"pose": {"position": [3.0, 0.0, 0.3], "orientation": [1, 0, 0, 0]}},
                   {"pose": {"position": [0.7, 0.2, 0.3], "orientation": [1, 0, 0, 0]}}"#;
    let s = scene(&format!("{TABLE}, {block}"), goals, START);
    let world = CollisionWorld::from_scene(&s).unwrap();
    let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    match r.status {
        PlanStatus::InvalidGoal { failures } => {
            assert_eq!(failures.len(), 2);
            assert!(matches!(
                failures[0],
                prophet_planner::pipeline::GoalFailure::Unreachable { .. }
            ));
            assert!(matches!(
                failures[1],
                prophet_planner::pipeline::GoalFailure::InCollision { .. }
            ));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_solved_plan_never_reports_more_time_than_its_budget() {
    // A narrow window: budgets from far too short to enough, each plan either solved within
    // its budget or not solved at all (a trajectory finished late is not returned).
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/ur10/window_0001.json");
    let s = Scene::from_file(&path).unwrap();
    let world = CollisionWorld::from_scene(&s).unwrap();
    let mut solved = 0;
    for (i, ms) in [1u64, 2, 5, 10, 20, 50, 100, 1000].into_iter().enumerate() {
        let settings = PlannerSettings {
            time_limit: std::time::Duration::from_millis(ms),
            seed: i as u64,
            ..Default::default()
        };
        let planner = Planner::new(world.chain(), settings).unwrap();
        let r = planner
            .plan(&world, &s.start, &s.goals, s.clearance)
            .unwrap();
        if r.status == PlanStatus::Solved {
            solved += 1;
            assert!(
                r.timings.total <= planner.settings().time_limit,
                "{ms} ms budget: solved in {:?}",
                r.timings.total
            );
        } else {
            assert!(r.trajectory.is_none());
        }
    }
    assert!(solved > 0, "the 1 s budget solves the shipped window scene");
}

/// The goals of a request as the full pipeline sees them: the same goals with an unreachable
/// pose goal appended (a pose goal keeps the fast path out; its IK solutions, if any, would
/// rank behind a joint goal at distance 0, so the outcome is the same).
fn through_the_full_pipeline(
    goals: &[prophet_safety::scene::Goal],
) -> Vec<prophet_safety::scene::Goal> {
    let far = scene(
        "",
        r#"{"pose": {"position": [3.0, 0.0, 0.3], "orientation": [1, 0, 0, 0]}}"#,
        START,
    );
    let mut g = goals.to_vec();
    g.push(far.goals[0].clone());
    g
}

fn joint_goal(q: &[f64]) -> prophet_safety::scene::Goal {
    prophet_safety::scene::Goal {
        target: prophet_safety::scene::GoalTarget::Joints(q.to_vec()),
        position_tolerance: 1e-3,
        orientation_tolerance: 1e-2,
    }
}

#[test]
fn a_joint_goal_equal_to_the_start_gets_what_the_full_pipeline_returns_at_rest_and_certified() {
    let s = Scene::from_file(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenes/ur10/ur10_table_medium_demo.json"),
    )
    .unwrap();
    let world = CollisionWorld::from_scene(&s).unwrap();
    // A short budget: at the margin itself the full pipeline searches until it runs out.
    let settings = PlannerSettings {
        time_limit: std::time::Duration::from_millis(20),
        ..Default::default()
    };
    let planner = Planner::new(world.chain(), settings).unwrap();
    // For a pair whose outcomes differ in kind: again with a budget the machine's load cannot
    // eat (a 20 ms plan can lose its budget to a descheduled thread).
    let patient = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
    // Seeded configurations within the limits: in collision, near the margin and free; the
    // equal goal first, second (after a goal elsewhere) and twice.
    let (lo, hi) = world.limits();
    let (lo, hi) = (lo.to_vec(), hi.to_vec());
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut solved, mut invalid) = (0, 0);
    for k in 0..150 {
        let start: Vec<f64> = if k % 3 == 0 {
            // Near the scene's start: mostly free.
            s.start
                .iter()
                .map(|v| v + 0.2 * (uniform() - 0.5))
                .collect()
        } else {
            lo.iter()
                .zip(&hi)
                .map(|(l, h)| {
                    let (l, h) = (l.max(-3.2), h.min(3.2));
                    l + (h - l) * uniform()
                })
                .collect()
        };
        let mut elsewhere = start.clone();
        elsewhere[0] += 0.3;
        let goals = match k % 3 {
            0 => vec![joint_goal(&start)],
            1 => vec![joint_goal(&elsewhere), joint_goal(&start)],
            _ => vec![joint_goal(&start), joint_goal(&start)],
        };
        // The scene's clearance, and margins just below, at and above the start's clearance
        // (where the fast path hands over to the full pipeline).
        let c = world.clearance(&start).distance;
        for margin in [s.clearance, c - 2e-6, c - 5e-7, c, c + 1e-9] {
            if !(margin.is_finite() && margin >= 0.0) {
                continue;
            }
            let run = |p: &Planner| {
                let fast = p.plan(&world, &start, &goals, margin).unwrap();
                let full = p
                    .plan(&world, &start, &through_the_full_pipeline(&goals), margin)
                    .unwrap();
                (fast, full)
            };
            let (mut fast, mut full) = run(&planner);
            if fast.status.kind() != full.status.kind() {
                (fast, full) = run(&patient);
            }
            let what = format!("start {start:?}, margin {margin} (clearance {c})");
            assert_eq!(
                fast.status.kind(),
                full.status.kind(),
                "{what}: {:?} vs {:?}",
                fast.status,
                full.status
            );
            if !matches!(fast.status, PlanStatus::NoPath { .. }) {
                assert_eq!(fast.status, full.status, "{what}");
            }
            assert_eq!(fast.trajectory, full.trajectory);
            assert_eq!(fast.path, full.path);
            assert_eq!(fast.goal_index, full.goal_index);
            assert_eq!(fast.source, full.source);
            assert_eq!(fast.candidates, full.candidates);
            match (fast.min_clearance, full.min_clearance) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-12, "{a} vs {b}"),
                (a, b) => assert_eq!(a, b),
            }
            if fast.status == PlanStatus::Solved {
                solved += 1;
                let traj = fast.trajectory.as_ref().unwrap();
                assert_eq!(traj.points.len(), 1);
                let p = &traj.points[0];
                assert_eq!(p.positions, start);
                assert!(p
                    .velocities
                    .iter()
                    .chain(&p.accelerations)
                    .all(|v| *v == 0.0));
                world.chain().validate_joints(&p.positions).unwrap();
                // Independent of the planner: the exact clearance at the one configuration.
                assert!(c >= margin);
                assert!(fast.timings.total <= patient.settings().time_limit);
            } else {
                invalid += 1;
                assert!(fast.trajectory.is_none());
                // Closer than the margin: the start is refused (at the margin itself the
                // segment check may refuse the zero-length line instead: no path).
                if c < margin {
                    assert!(
                        matches!(fast.status, PlanStatus::InvalidStart { .. }),
                        "{:?}",
                        fast.status
                    );
                }
            }
        }
    }
    assert!(
        solved >= 50 && invalid >= 50,
        "{solved} solved, {invalid} invalid starts"
    );
}

/// A first source that hands over a fixed path (uncertified), or the straight line to
/// candidate 0 when the path is empty.
#[derive(Debug)]
struct FixedSource(Vec<Vec<f64>>);

impl prophet_planner::pipeline::PathSource for FixedSource {
    fn name(&self) -> &'static str {
        "fixed"
    }
    fn find(
        &self,
        _ctx: &prophet_planner::pipeline::Context<'_>,
        start: &[f64],
        candidates: &[prophet_planner::pipeline::Candidate],
        _deadline: std::time::Instant,
    ) -> Option<prophet_planner::pipeline::FoundPath> {
        let path = if self.0.is_empty() {
            vec![start.to_vec(), candidates[0].q.clone()]
        } else {
            self.0.clone()
        };
        Some(prophet_planner::pipeline::FoundPath {
            path,
            candidate: 0,
            repaired: false,
            certified: false,
        })
    }
}

/// Generated table_medium scene 4 of seed 777: no straight line from the start to any IK
/// solution of its goals certifies (the tests below fail loudly if that changes).
fn no_straight_line() -> Scene {
    use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
    let dir = default_urdf().parent().unwrap().to_path_buf();
    let g = generate(
        Family::TableMedium,
        777,
        4,
        &dir,
        &GeneratorSettings::default(),
    )
    .unwrap();
    Scene::from_str(&g.scene_json(), &dir.join("t.json")).unwrap()
}

#[test]
fn a_first_source_runs_only_after_the_straight_lines_and_its_path_is_labelled_with_its_name() {
    // In the open, the straight line wins and the first source never runs.
    let open = scene(
        TABLE,
        r#"{"joints": [0.8, -1.2, 1.4, -1.7, -1.57, 0.3]}"#,
        START,
    );
    let world = CollisionWorld::from_scene(&open).unwrap();
    let never = FixedSource(vec![vec![f64::NAN; 6]]);
    let planner = Planner::new(world.chain(), PlannerSettings::default())
        .unwrap()
        .with_first_source(Box::new(never));
    let r = planner
        .plan(&world, &open.start, &open.goals, open.clearance)
        .unwrap();
    assert_eq!(r.status, PlanStatus::Solved);
    assert_eq!(r.source.as_deref(), Some("optimizer"));
    assert_eq!(r.tried, vec!["optimizer".to_string()]);
    assert_eq!(r.path.as_ref().unwrap().len(), 2);

    // Where no straight line certifies: the planner's own detour, handed over by the first source, is taken
    // and labelled with that source's name.
    let s = no_straight_line();
    let world = CollisionWorld::from_scene(&s).unwrap();
    let own = Planner::new(world.chain(), PlannerSettings::default())
        .unwrap()
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert_eq!(own.status, PlanStatus::Solved);
    let detour = own.path.clone().unwrap();
    let planner = Planner::new(world.chain(), PlannerSettings::default())
        .unwrap()
        .with_first_source(Box::new(FixedSource(detour.clone())));
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert_eq!(r.status, PlanStatus::Solved);
    assert_eq!(r.tried, vec!["fixed".to_string()]);
    assert_eq!(r.source.as_deref(), Some("fixed"));
    assert_eq!(r.path.unwrap(), detour);
}

#[test]
fn when_the_repair_of_a_first_sources_path_fails_the_optimiser_and_sampler_still_run() {
    let s = no_straight_line();
    let world = CollisionWorld::from_scene(&s).unwrap();
    // No time for any SQP: the repair of the (blocked) straight line fails; the optimiser
    // (its approach-chain seeds need no SQP) and the sampler must still get their turn.
    let settings = PlannerSettings {
        repair: prophet_safety::repair::RepairSettings {
            max_time: std::time::Duration::from_nanos(1),
            ..PlannerSettings::default().repair
        },
        ..Default::default()
    };
    let planner = Planner::new(world.chain(), settings)
        .unwrap()
        .with_first_source(Box::new(FixedSource(Vec::new())));
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert_eq!(r.status, PlanStatus::Solved, "{:?}", r.status);
    assert_eq!(
        &r.tried[..2],
        &["fixed".to_string(), "fixed+repair".to_string()]
    );
    let source = r.source.clone().unwrap();
    assert!(
        source == "optimizer" || source == "sampler",
        "{:?}",
        r.tried
    );
    assert_eq!(r.tried.last(), Some(&source));
    let path = r.path.unwrap();
    assert!(path
        .windows(2)
        .all(|w| world.segment_is_safe(&w[0], &w[1], s.clearance).is_safe()));
}

#[test]
fn a_first_sources_path_that_leaves_the_joint_limits_or_misses_its_candidate_is_not_used() {
    let s = no_straight_line();
    let world = CollisionWorld::from_scene(&s).unwrap();
    let mut beyond = s.start.clone();
    beyond[0] = 100.0;
    for path in [
        vec![s.start.clone(), beyond.clone()],
        vec![beyond.clone(), s.start.clone()],
    ] {
        let planner = Planner::new(world.chain(), PlannerSettings::default())
            .unwrap()
            .with_first_source(Box::new(FixedSource(path)));
        let r = planner
            .plan(&world, &s.start, &s.goals, s.clearance)
            .unwrap();
        assert_eq!(r.status, PlanStatus::Solved, "{:?}", r.status);
        assert_eq!(r.tried[0], "fixed");
        assert_ne!(r.source.as_deref(), Some("fixed"));
        for q in r.path.unwrap() {
            world.chain().validate_joints(&q).unwrap();
        }
    }
}

/// A source that says it cannot plan for the robot; running it would fail the test.
#[derive(Debug)]
struct UnfitSource;

impl prophet_planner::pipeline::PathSource for UnfitSource {
    fn name(&self) -> &'static str {
        "unfit"
    }
    fn skip_reason(&self, world: &CollisionWorld) -> Option<String> {
        Some(format!("made for 5 joints, this robot has {}", world.dof()))
    }
    fn find(
        &self,
        _ctx: &prophet_planner::pipeline::Context<'_>,
        _start: &[f64],
        _candidates: &[prophet_planner::pipeline::Candidate],
        _deadline: std::time::Instant,
    ) -> Option<prophet_planner::pipeline::FoundPath> {
        panic!("a skipped source was run")
    }
}

#[test]
fn a_source_that_cannot_plan_for_the_robot_is_skipped_and_reported_not_tried() {
    let s = no_straight_line();
    let world = CollisionWorld::from_scene(&s).unwrap();
    let planner = Planner::new(world.chain(), PlannerSettings::default())
        .unwrap()
        .with_first_source(Box::new(UnfitSource));
    let r = planner
        .plan(&world, &s.start, &s.goals, s.clearance)
        .unwrap();
    assert_eq!(r.status, PlanStatus::Solved, "{:?}", r.status);
    assert_eq!(
        r.skipped,
        vec!["unfit: made for 5 joints, this robot has 6".to_string()]
    );
    assert!(
        !r.tried.iter().any(|t| t.starts_with("unfit")),
        "{:?}",
        r.tried
    );
    assert_eq!(r.tried.last(), r.source.as_ref());

    // A no-path answer says both.
    let text = prophet_planner::pipeline::sources_text(&r.tried, &r.skipped);
    assert_eq!(
        text,
        format!(
            "tried {}; skipped unfit: made for 5 joints, this robot has 6",
            r.tried.join(", ")
        )
    );
}

#[test]
fn a_shortcut_keeps_the_ends_and_a_subsequence_of_waypoints_and_certifies_every_segment() {
    use prophet_planner::pipeline::Context;
    let settings = PlannerSettings::default();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let post = r#"{"name": "post", "pose": {"position": [0.55, 0.45, 0.4], "orientation": [0, 0, 0, 1]}, "cylinder": {"radius": 0.08, "length": 0.8}}"#;
    let s = scene(
        &format!("{TABLE}, {post}"),
        r#"{"joints": [0.8, -1.2, 1.4, -1.7, -1.57, 0.3]}"#,
        START,
    );
    let world = CollisionWorld::from_scene(&s).unwrap();
    let ctx = Context {
        world: &world,
        margin: s.clearance,
        settings: &settings,
    };
    let safe = |a: &[f64], b: &[f64]| world.segment_is_safe(a, b, s.clearance).is_safe();
    let (lo, hi) = world.limits();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut shortened, mut refused) = (0, 0);
    for case in 0..40 {
        // A polyline through a few random via points near the start, walked in steps of at
        // most 0.05 rad (nearly collinear waypoints, as a policy's rollout).
        let vias: Vec<Vec<f64>> = (0..1 + case % 3)
            .map(|_| {
                s.start
                    .iter()
                    .enumerate()
                    .map(|(j, x)| (x + 1.2 * (uniform() - 0.5)).clamp(lo[j], hi[j]))
                    .collect()
            })
            .collect();
        let mut corners = vec![s.start.clone()];
        corners.extend(vias);
        let mut path = vec![s.start.clone()];
        for w in corners.windows(2) {
            let len = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let n = (len / 0.05).ceil().max(1.0) as usize;
            for k in 1..=n {
                let t = k as f64 / n as f64;
                path.push(
                    w[0].iter()
                        .zip(&w[1])
                        .map(|(a, b)| a + t * (b - a))
                        .collect(),
                );
            }
        }
        if !world.is_valid(path.last().unwrap(), s.clearance) {
            continue;
        }
        let all_safe = path.windows(2).all(|w| safe(&w[0], &w[1]));
        match ctx.shortcut(&path, deadline) {
            Some(short) => {
                assert_eq!(short.first(), path.first(), "case {case}");
                assert_eq!(short.last(), path.last(), "case {case}");
                // A subsequence of the waypoints.
                let mut from = 0;
                for q in &short {
                    from = (from..path.len())
                        .find(|&i| &path[i] == q)
                        .unwrap_or_else(|| panic!("case {case}: not a subsequence"))
                        + 1;
                }
                assert!(short.windows(2).all(|w| safe(&w[0], &w[1])), "case {case}");
                if short.len() < path.len() {
                    shortened += 1;
                }
                // A single straight line through collinear steps shortens to its ends.
                if case % 3 == 0 && all_safe {
                    assert_eq!(short.len(), 2, "case {case}");
                }
            }
            None => {
                // Refused only when some step of the path is not certified.
                assert!(!all_safe, "case {case}: a certified path was refused");
                refused += 1;
            }
        }
        // The partial shortcut: the same when it certifies; otherwise every segment it keeps
        // is certified or a step of the path.
        let (partial, certified) = ctx.shortcut_partial(&path, deadline).unwrap();
        assert_eq!(partial.first(), path.first(), "case {case}");
        assert_eq!(partial.last(), path.last(), "case {case}");
        let at: Vec<usize> = partial
            .iter()
            .map(|q| path.iter().position(|p| p == q).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "case {case}: in order");
        let safe_segments: Vec<bool> = partial.windows(2).map(|w| safe(&w[0], &w[1])).collect();
        assert_eq!(certified, safe_segments.iter().all(|&ok| ok), "case {case}");
        if all_safe {
            assert!(certified, "case {case}");
        }
        for (k, ok) in safe_segments.iter().enumerate() {
            if !ok {
                assert_eq!(
                    at[k + 1],
                    at[k] + 1,
                    "case {case}: only steps of the path fail"
                );
            }
        }
        if certified {
            assert_eq!(Some(partial), ctx.shortcut(&path, deadline), "case {case}");
        }
    }
    assert!(
        shortened >= 10,
        "only {shortened} shortened ({refused} refused)"
    );
}

#[test]
fn a_clearance_above_what_the_world_certifies_between_the_links_is_refused_naming_both() {
    let s = scene(TABLE, &format!(r#"{{"joints": {START}}}"#), START);
    let world = CollisionWorld::from_scene(&s).unwrap();
    // The scene asks for 1 cm; link pairs are sampled to 2 cm.
    assert_eq!(world.self_clearance_limit(), 0.02);
    let planner = Planner::new(world.chain(), PlannerSettings::default()).unwrap();
    match planner.plan(&world, &s.start, &s.goals, 0.05) {
        Err(e @ prophet_planner::PlanError::ClearanceAboveSelfLimit { .. }) => {
            let m = e.to_string();
            assert!(m.starts_with("clearance 0.05 m is more than 0.02 m"), "{m}")
        }
        other => panic!("{other:?}"),
    }
    // At the limit it plans (this start is 1.8 cm from itself: invalid at 2 cm, not refused).
    let r = planner.plan(&world, &s.start, &s.goals, 0.02).unwrap();
    assert!(
        matches!(r.status, PlanStatus::InvalidStart { .. }),
        "{:?}",
        r.status
    );
    // A scene that asks for more gets a world sampled to its clearance.
    let mut wide = s.clone();
    wide.clearance = 0.05;
    let world = CollisionWorld::from_scene(&wide).unwrap();
    assert_eq!(world.self_clearance_limit(), 0.05);
    assert!(planner.plan(&world, &s.start, &s.goals, 0.05).is_ok());
}
