//! The learned-policy path source with policies whose behaviour is known without training: a
//! two-layer network wired to read the observation's joint offset to the nearest IK goal and
//! move each joint towards it (`a_i = tanh((g_i - q_i) / step)`), a network that never moves,
//! and one that drives the arm into the table. The first is checked against an independent
//! rollout of the same control law computed here in f64, its shortcut against the rollout, and
//! through the whole planner: the certified straight lines still come first, the policy runs
//! only when none certifies.

use std::time::{Duration, Instant};

use prophet_ik::{IkSolver, IkTolerances, UrIk};
use prophet_planner::pipeline::{Candidate, Context, PathSource};
use prophet_planner::policy_source::{PolicySource, PolicySourceSettings};
use prophet_planner::{PlanStatus, Planner, PlannerSettings};
use prophet_policy::env::EnvConfig;
use prophet_policy::inference::{Actor, Dense};
use prophet_policy::robot_signature::RobotSignature;
use prophet_safety::generate::{default_urdf, generate, Family, GeneratorSettings};
use prophet_safety::scene::GoalTarget;
use prophet_safety::{CollisionWorld, Scene};

const DOF: usize = 6;
/// UR10 with the generated gripper: 6 joints, 10 feature bodies.
const OBS: usize = 64;
/// Where the joint offset to the nearest IK goal starts in the observation.
const OFFSET: usize = DOF + 6;
const STEP: f64 = 0.05;

/// Generated table scene `index` with its clutter removed (the table only).
fn table_scene(index: u64) -> Scene {
    let dir = default_urdf().parent().unwrap().to_path_buf();
    let mut g = generate(
        Family::TableLow,
        21,
        index,
        &dir,
        &GeneratorSettings::default(),
    )
    .unwrap();
    g.scene.obstacles.truncate(g.meta.fixtures);
    Scene::from_str(&g.scene_json(), &dir.join("t.json")).unwrap()
}

/// The planner's candidates, built here: collision-free IK solutions of every pose goal,
/// nearest to the start first.
fn candidates(scene: &Scene, world: &CollisionWorld) -> Vec<Candidate> {
    let ik = UrIk::new(scene.chain.clone(), IkTolerances::default()).unwrap();
    let mut out = Vec::new();
    for (g, goal) in scene.goals.iter().enumerate() {
        let GoalTarget::Pose(pose) = &goal.target else {
            continue;
        };
        if let Ok(s) = ik.solve(pose, Some(&scene.start)) {
            for q in s.iter().filter(|q| world.is_valid(q, scene.clearance)) {
                out.push(Candidate {
                    goal: g,
                    q: q.to_vec(),
                    approach: Vec::new(),
                });
            }
        }
    }
    let d = |q: &[f64]| {
        q.iter()
            .zip(&scene.start)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
    };
    out.sort_by(|a, b| d(&a.q).total_cmp(&d(&b.q)));
    out
}

/// `a_i = tanh(out_scale * (h_2i - h_2i+1))` with `h_2i = relu(offset_i)`,
/// `h_2i+1 = relu(-offset_i)`: with the offset scaled by 1/pi, `out_scale = pi / STEP` gives
/// `a_i = tanh((g_i - q_i) / STEP)`. `bias` is added to every output.
fn seeking_actor(out_scale: f32, bias: [f32; DOF]) -> Actor {
    let mut w0 = vec![0.0f32; 2 * DOF * OBS];
    for i in 0..DOF {
        w0[(2 * i) * OBS + OFFSET + i] = 1.0;
        w0[(2 * i + 1) * OBS + OFFSET + i] = -1.0;
    }
    let mut w1 = vec![0.0f32; DOF * 2 * DOF];
    for i in 0..DOF {
        w1[i * 2 * DOF + 2 * i] = out_scale;
        w1[i * 2 * DOF + 2 * i + 1] = -out_scale;
    }
    Actor::new(vec![
        Dense::from_rows(OBS, 2 * DOF, &w0, &[0.0; 2 * DOF]),
        Dense::from_rows(2 * DOF, DOF, &w1, &bias),
    ])
}

/// A source of `actor` without goal connect: what the rollout alone reaches (with goal
/// connect, a policy that stays near the start would connect along the straight line, which
/// the planner tries before any source).
fn source(actor: Actor) -> PolicySource {
    let settings = PolicySourceSettings {
        connect_every: 0,
        ..PolicySourceSettings::default()
    };
    PolicySource::new(actor, settings).unwrap()
}

/// The seeking actor's source with goal connect every `connect_every` steps (0: never).
fn seeking_source(connect_every: usize) -> PolicySource {
    seeking_source_with(PolicySourceSettings {
        connect_every,
        ..PolicySourceSettings::default()
    })
}

/// The seeking actor's source with `settings`.
fn seeking_source_with(settings: PolicySourceSettings) -> PolicySource {
    PolicySource::new(
        seeking_actor(std::f32::consts::PI / STEP as f32, [0.0; DOF]),
        settings,
    )
    .unwrap()
}

/// Generated table_medium scene `index` (clutter kept).
fn medium_scene(index: u64) -> Scene {
    let dir = default_urdf().parent().unwrap().to_path_buf();
    let g = generate(
        Family::TableMedium,
        33,
        index,
        &dir,
        &GeneratorSettings::default(),
    )
    .unwrap();
    Scene::from_str(&g.scene_json(), &dir.join("t.json")).unwrap()
}

/// Whether every segment of `path` passes the safety crate's segment check at `margin`.
fn every_segment_safe(world: &CollisionWorld, path: &[Vec<f64>], margin: f64) -> bool {
    path.windows(2)
        .all(|w| world.segment_is_safe(&w[0], &w[1], margin).is_safe())
}

/// Where each waypoint of `short` sits in `long` (in order), or `None` when `short` is not a
/// subsequence of `long` (bit-equal waypoints).
fn subsequence_indices(short: &[Vec<f64>], long: &[Vec<f64>]) -> Option<Vec<usize>> {
    let mut out = Vec::new();
    let mut from = 0;
    for q in short {
        let i = (from..long.len()).find(|&i| &long[i] == q)?;
        out.push(i);
        from = i + 1;
    }
    Some(out)
}

/// The control law rolled out here in f64, independently of the observation code: the path,
/// or None on a collision or after 300 steps.
fn reference_rollout(
    world: &CollisionWorld,
    start: &[f64],
    goal_q: &[Vec<f64>],
) -> Option<(Vec<Vec<f64>>, usize)> {
    let chain = world.chain();
    let pose = chain.tcp_pose(&goal_q[0]);
    let (lo, hi) = world.limits();
    let mut q = start.to_vec();
    let mut path = vec![q.clone()];
    for _ in 0..300 {
        let d = |c: &Vec<f64>| c.iter().zip(&q).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        let nearest = (0..goal_q.len())
            .min_by(|&a, &b| d(&goal_q[a]).total_cmp(&d(&goal_q[b])))
            .unwrap();
        let g = &goal_q[nearest];
        for i in 0..DOF {
            q[i] = (q[i] + STEP * ((g[i] - q[i]) / STEP).tanh()).clamp(lo[i], hi[i]);
        }
        if world.clearance(&q).distance < 0.0 {
            return None;
        }
        path.push(q.clone());
        let tcp = chain.tcp_pose(&q);
        let dp = (tcp.translation.vector - pose.translation.vector).norm();
        if dp <= 0.02 && tcp.rotation.angle_to(&pose.rotation) <= 0.1 {
            let d = |c: &Vec<f64>| c.iter().zip(&q).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
            let nearest = (0..goal_q.len())
                .min_by(|&a, &b| d(&goal_q[a]).total_cmp(&d(&goal_q[b])))
                .unwrap();
            path.pop();
            path.push(goal_q[nearest].clone());
            return Some((path, nearest));
        }
    }
    None
}

fn far_deadline() -> Instant {
    Instant::now() + Duration::from_secs(30)
}

/// A scene with its world and the planner's candidates, as the source gets them.
struct Problem {
    scene: Scene,
    world: CollisionWorld,
    cands: Vec<Candidate>,
}

impl Problem {
    fn of(scene: Scene) -> Problem {
        let world = CollisionWorld::from_scene(&scene).unwrap();
        let cands = candidates(&scene, &world);
        Problem {
            scene,
            world,
            cands,
        }
    }

    /// The planner's context for this scene at its clearance.
    fn ctx<'a>(&'a self, settings: &'a PlannerSettings) -> Context<'a> {
        Context {
            world: &self.world,
            margin: self.scene.clearance,
            settings,
        }
    }

    /// What `source` finds here within a far deadline.
    fn find(&self, source: &PolicySource) -> Option<prophet_planner::pipeline::FoundPath> {
        source.find(
            &self.ctx(&PlannerSettings::default()),
            &self.scene.start,
            &self.cands,
            far_deadline(),
        )
    }
}

#[test]
fn the_policy_rollout_follows_the_policy_and_ends_exactly_on_a_candidate() {
    let source = seeking_source(0);
    let settings = PlannerSettings::default();
    let mut found = 0;
    for index in 0..6 {
        let p = Problem::of(table_scene(index));
        let (scene, world, cands) = (&p.scene, &p.world, &p.cands);
        assert!(!cands.is_empty());
        let ctx = p.ctx(&settings);
        // The source tries the first-ranked goal first: the reference does the same.
        let first_goal = cands[0].goal;
        let goal_indices: Vec<usize> = (0..cands.len())
            .filter(|&i| cands[i].goal == first_goal)
            .collect();
        let goal_q: Vec<Vec<f64>> = goal_indices.iter().map(|&i| cands[i].q.clone()).collect();
        let reference = reference_rollout(world, &scene.start, &goal_q);
        let got = source
            .rollout_path(&ctx, &scene.start, cands, far_deadline())
            .map(|(path, candidate)| prophet_planner::pipeline::FoundPath {
                path,
                candidate,
                repaired: false,
                certified: false,
            });
        match (&reference, &got) {
            (Some((path, nearest)), Some(f)) => {
                found += 1;
                assert_eq!(f.candidate, goal_indices[*nearest], "scene {index}");
                assert_eq!(f.path.len(), path.len(), "scene {index}");
                assert_eq!(f.path[0], scene.start);
                assert_eq!(
                    f.path.last().unwrap(),
                    &cands[f.candidate].q,
                    "ends exactly on the candidate"
                );
                for (a, b) in f.path.iter().zip(path) {
                    for (x, y) in a.iter().zip(b) {
                        assert!((x - y).abs() < 1e-4, "scene {index}: {x} vs {y}");
                    }
                }
                // Every step but the snap is a bounded increment; the snap is short.
                for (k, w) in f.path.windows(2).enumerate() {
                    let m = w[0]
                        .iter()
                        .zip(&w[1])
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    if k + 2 < f.path.len() {
                        assert!(m <= STEP + 1e-9, "step {k}: {m}");
                    } else {
                        assert!(m <= 0.2, "snap {m}");
                    }
                }
            }
            // The first goal fails in both; the source may still find another goal's path.
            (None, Some(f)) => assert_ne!(cands[f.candidate].goal, first_goal, "scene {index}"),
            (None, None) => {}
            (Some(_), None) => panic!("scene {index}: the reference reached, the source did not"),
        }
    }
    assert!(found >= 3, "only {found} of 6 table scenes reached");
}

#[test]
fn a_policy_that_never_moves_finds_nothing() {
    let source = source(seeking_actor(0.0, [0.0; DOF]));
    assert_eq!(Problem::of(table_scene(0)).find(&source), None);
}

#[test]
fn a_policy_that_drives_into_the_table_finds_nothing() {
    // Shoulder lift and elbow pushed down at full speed whatever the observation.
    let source = source(seeking_actor(0.0, [0.0, 10.0, 10.0, 0.0, 0.0, 0.0]));
    assert_eq!(Problem::of(table_scene(1)).find(&source), None);
}

#[test]
fn an_actor_of_another_robot_is_skipped() {
    let w = vec![0.0f32; 10 * 6];
    let source = source(Actor::new(vec![Dense::from_rows(10, 6, &w, &[0.0; 6])]));
    assert_eq!(Problem::of(table_scene(0)).find(&source), None);
}

#[test]
fn an_actor_of_the_right_size_trained_on_another_robot_is_skipped() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let signature = |urdf: &str| {
        let model = prophet_ik::RobotModel::from_urdf_file(repo.join(urdf)).unwrap();
        RobotSignature::of(&model.chain("base_link", "tool0").unwrap())
    };
    let settings = PlannerSettings::default();
    let (mut own, mut other) = (0, 0);
    for index in 0..6 {
        let p = Problem::of(table_scene(index));
        let ctx = p.ctx(&settings);
        // The seeking actor fits the UR10's observation either way; only the record differs.
        for (urdf, count) in [
            ("scenes/robots/ur10/ur10.urdf", &mut own),
            ("scenes/robots/ur5/ur5.urdf", &mut other),
        ] {
            let source = seeking_source_with(PolicySourceSettings {
                connect_every: 0,
                robot: Some(signature(urdf)),
                ..PolicySourceSettings::default()
            });
            *count += usize::from(
                source
                    .rollout_path(&ctx, &p.scene.start, &p.cands, far_deadline())
                    .is_some(),
            );
        }
    }
    assert!(own >= 3, "recorded as a UR10, the actor reaches {own} of 6");
    assert_eq!(
        other, 0,
        "recorded as a UR5, the actor never runs on the UR10"
    );
}

#[test]
fn the_shipped_policy_records_the_robot_of_its_training_scenes() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (_, manifest) = Actor::load(&repo.join("scenes/policies/ur10")).unwrap();
    let recorded = manifest
        .robot
        .expect("the shipped manifest names its robot");
    let env = prophet_policy::env::Env::new(manifest.env.expect("and its environment"), 0).unwrap();
    assert_eq!(
        recorded.difference(&RobotSignature::of(env.scene().world.chain())),
        None
    );
}

#[test]
fn the_policy_source_hands_over_a_certified_shortcut_of_its_rollout_ending_on_the_same_candidate() {
    let source = seeking_source(0);
    let settings = PlannerSettings::default();
    let (mut shortened, mut handed_raw) = (0, 0);
    for index in 0..12 {
        let p = Problem::of(if index < 6 {
            table_scene(index)
        } else {
            medium_scene(index)
        });
        let (scene, world, cands) = (&p.scene, &p.world, &p.cands);
        let ctx = p.ctx(&settings);
        let raw = source.rollout_path(&ctx, &scene.start, cands, far_deadline());
        let found = source.find(&ctx, &scene.start, cands, far_deadline());
        let (Some((raw, candidate)), Some(f)) = (raw, found) else {
            continue;
        };
        assert_eq!(f.candidate, candidate, "scene {index}: the same candidate");
        assert!(!f.repaired);
        if every_segment_safe(world, &raw, scene.clearance) {
            assert!(
                f.certified,
                "scene {index}: a safe rollout is always shortcut"
            );
        }
        // The shortcut: a subsequence of the rollout with both ends kept.
        let at = subsequence_indices(&f.path, &raw).expect("a subsequence of the rollout");
        assert_eq!(at[0], 0);
        assert_eq!(*at.last().unwrap(), raw.len() - 1);
        assert_eq!(f.path.last().unwrap(), &cands[candidate].q);
        if f.certified {
            // Every segment safe (it may skip steps of the rollout that are not).
            assert!(every_segment_safe(world, &f.path, scene.clearance));
            if f.path.len() < raw.len() {
                shortened += 1;
            }
        } else {
            // Some step of the rollout that the shortcut could not skip is not certified: it
            // is kept as it is (for the repair), and every other segment is safe.
            assert!(!every_segment_safe(world, &raw, scene.clearance));
            let mut unsafe_steps = 0;
            for (k, w) in f.path.windows(2).enumerate() {
                if !world
                    .segment_is_safe(&w[0], &w[1], scene.clearance)
                    .is_safe()
                {
                    assert_eq!(at[k + 1], at[k] + 1, "scene {index}: only raw steps fail");
                    unsafe_steps += 1;
                }
            }
            assert!(unsafe_steps >= 1);
            handed_raw += 1;
        }
    }
    assert!(
        shortened >= 3,
        "only {shortened} rollouts shortened ({handed_raw} handed over for repair)"
    );
}

#[test]
fn goal_connect_ends_the_rollout_on_a_certified_segment_to_a_candidate() {
    let settings = PlannerSettings::default();
    let mut connected = 0;
    for index in 0..6 {
        let p = Problem::of(table_scene(index));
        let (scene, world, cands) = (&p.scene, &p.world, &p.cands);
        let ctx = p.ctx(&settings);
        let plain = seeking_source(0).rollout_path(&ctx, &scene.start, cands, far_deadline());
        let with = seeking_source(3).rollout_path(&ctx, &scene.start, cands, far_deadline());
        let (Some((plain, _)), Some((with, candidate))) = (plain, with) else {
            continue;
        };
        // The same steps as without goal connect, then a candidate.
        let steps = with.len() - 1;
        assert_eq!(&with[..steps], &plain[..steps], "scene {index}");
        assert_eq!(with[steps], cands[candidate].q);
        let last = &with[steps - 1];
        assert!(world
            .segment_is_safe(last, &with[steps], scene.clearance)
            .is_safe());
        if with.len() < plain.len() {
            connected += 1;
            // Connected at a step that is a multiple of 3.
            assert_eq!(
                (with.len() - 2) % 3,
                0,
                "scene {index}: {} waypoints",
                with.len()
            );
        }
    }
    assert!(connected >= 3, "only {connected} rollouts connected early");
}

#[test]
fn with_a_policy_the_certified_straight_line_to_the_nearest_candidate_still_comes_first() {
    let actor = seeking_actor(std::f32::consts::PI / STEP as f32, [0.0; DOF]);
    // Through a checkpoint directory, as `prophet plan` will load it.
    let dir = std::env::temp_dir().join(format!("prophet-policy-source-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    write_checkpoint(&dir, &actor);
    let loaded = PolicySource::load(&dir).unwrap();
    assert_eq!(loaded.actor(), &actor);
    std::fs::remove_dir_all(&dir).unwrap();

    let (mut straight, mut policy_ran, mut by_policy) = (0, 0, 0);
    for index in 0..80 {
        let scene = if index < 6 {
            table_scene(index)
        } else {
            medium_scene(index)
        };
        let world = CollisionWorld::from_scene(&scene).unwrap();
        let cands = candidates(&scene, &world);
        // Independent reference: the nearest candidate whose straight segment is safe.
        let line = cands.iter().find(|c| {
            world
                .segment_is_safe(&scene.start, &c.q, scene.clearance)
                .is_safe()
        });
        let planner = Planner::new(&scene.chain, PlannerSettings::default())
            .unwrap()
            .with_first_source(Box::new(loaded.clone()));
        let result = planner
            .plan(&world, &scene.start, &scene.goals, scene.clearance)
            .unwrap();
        match line {
            Some(c) => {
                assert_eq!(result.status, PlanStatus::Solved, "scene {index}");
                assert_eq!(result.source.as_deref(), Some("optimizer"), "scene {index}");
                assert_eq!(result.tried, vec!["optimizer".to_string()], "scene {index}");
                assert_eq!(
                    result.path.as_ref().unwrap(),
                    &vec![scene.start.clone(), c.q.clone()],
                    "scene {index}"
                );
                assert_eq!(result.goal_index, Some(c.goal));
                straight += 1;
            }
            None => {
                // No straight line: the policy is the first source tried.
                assert_eq!(result.tried.first().map(String::as_str), Some("policy"));
                policy_ran += 1;
                let source = result.source.clone().unwrap_or_default();
                if result.status == PlanStatus::Solved && source.starts_with("policy") {
                    let path = result.path.as_ref().unwrap();
                    assert!(every_segment_safe(&world, path, scene.clearance));
                    let goal = result.goal_index.unwrap();
                    assert!(cands
                        .iter()
                        .any(|c| c.goal == goal && path.last() == Some(&c.q)));
                    by_policy += 1;
                }
            }
        }
    }
    assert!(straight >= 6, "only {straight} straight lines");
    assert!(policy_ran >= 1, "no scene without a straight line");
    eprintln!("{straight} straight lines, policy ran {policy_ran} times, produced {by_policy}");
}

/// A checkpoint in the agreed layout, written with the safetensors crate directly.
fn write_checkpoint(dir: &std::path::Path, actor: &Actor) {
    use safetensors::tensor::TensorView;
    // Rebuild PyTorch-layout arrays from the known wiring (the Actor keeps its own layout).
    let rebuilt = seeking_arrays(std::f32::consts::PI / STEP as f32);
    let bytes: Vec<Vec<u8>> = rebuilt
        .iter()
        .map(|(_, _, d)| d.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let views: Vec<(String, TensorView<'_>)> = rebuilt
        .iter()
        .zip(&bytes)
        .map(|((n, s, _), b)| {
            (
                n.clone(),
                TensorView::new(safetensors::Dtype::F32, s.clone(), b).unwrap(),
            )
        })
        .collect();
    std::fs::write(
        dir.join("policy.safetensors"),
        safetensors::serialize(views, None::<std::collections::HashMap<String, String>>).unwrap(),
    )
    .unwrap();
    let manifest = serde_json::json!({
        "observation_dim": actor.observation_dim(), "action_dim": actor.action_dim(),
        "hidden": actor.hidden(), "env": EnvConfig::default(), "algo": "hand-wired",
        "seed": 0, "steps": 0
    });
    std::fs::write(dir.join("policy.json"), manifest.to_string()).unwrap();
}

fn seeking_arrays(out_scale: f32) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let mut w0 = vec![0.0f32; 2 * DOF * OBS];
    for i in 0..DOF {
        w0[(2 * i) * OBS + OFFSET + i] = 1.0;
        w0[(2 * i + 1) * OBS + OFFSET + i] = -1.0;
    }
    let mut w1 = vec![0.0f32; DOF * 2 * DOF];
    for i in 0..DOF {
        w1[i * 2 * DOF + 2 * i] = out_scale;
        w1[i * 2 * DOF + 2 * i + 1] = -out_scale;
    }
    vec![
        ("actor.0.weight".into(), vec![2 * DOF, OBS], w0),
        ("actor.0.bias".into(), vec![2 * DOF], vec![0.0; 2 * DOF]),
        ("actor.1.weight".into(), vec![DOF, 2 * DOF], w1),
        ("actor.1.bias".into(), vec![DOF], vec![0.0; DOF]),
    ]
}
