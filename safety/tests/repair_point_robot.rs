//! Repair on an analytic model: a point robot in joint space among balls, where distances,
//! gradients and the segment clearance have closed forms.

mod repair_models;

use prophet_safety::repair::{repair, RepairError, RepairSettings, RepairStatus};
use repair_models::{seeded, solvable_scene, unsafe_straight_path, Ball, PointRobot};

const MARGIN: f64 = 0.02;

/// Checks a returned path independently of the model's certifier: exact segment clearance,
/// joint limits, unchanged endpoints.
fn assert_certified(robot: &PointRobot, input: &[Vec<f64>], output: &[Vec<f64>], label: &str) {
    assert_eq!(output.first(), input.first(), "{label}: start moved");
    assert_eq!(output.last(), input.last(), "{label}: goal moved");
    for (k, q) in output.iter().enumerate() {
        for (j, &x) in q.iter().enumerate() {
            assert!(
                x >= robot.lower[j] && x <= robot.upper[j],
                "{label}: waypoint {k} joint {j} = {x} outside the limits"
            );
        }
    }
    for (k, w) in output.windows(2).enumerate() {
        let d = robot.exact_segment_clearance(&w[0], &w[1]);
        assert!(
            d >= MARGIN,
            "{label}: segment {k} comes within {d} (< margin {MARGIN})"
        );
    }
}

fn acceptance(dim: usize, seed: u64, cases: usize) -> (usize, usize, Vec<usize>) {
    let settings = RepairSettings::default();
    let mut rng = seeded(seed);
    let (mut repaired, mut failed) = (0, 0);
    let mut iterations = Vec::new();
    let mut generated = 0;
    while generated < cases {
        let robot = solvable_scene(&mut rng, dim, 2 + generated % 5);
        let Some(path) = unsafe_straight_path(&mut rng, &robot, 8 + generated % 8) else {
            continue;
        };
        generated += 1;
        let result = repair(&robot, &path, MARGIN, &settings).expect("valid input");
        let label = format!("dim {dim} seed {seed} case {generated}");
        match (&result.status, &result.path) {
            (RepairStatus::Repaired, Some(out)) => {
                assert_certified(&robot, &path, out, &label);
                repaired += 1;
                iterations.push(result.iterations);
            }
            (RepairStatus::AlreadySafe, _) => panic!("{label}: the input cuts through a ball"),
            (
                RepairStatus::Infeasible { .. }
                | RepairStatus::MaxIterations
                | RepairStatus::MaxTime,
                None,
            ) => {
                eprintln!("{label}: {:?}", result.status);
                failed += 1;
            }
            (status, path) => panic!("{label}: status {status:?} with path {path:?}"),
        }
    }
    iterations.sort_unstable();
    (repaired, failed, iterations)
}

fn report(dim: usize, (repaired, failed, iterations): &(usize, usize, Vec<usize>)) {
    let median = iterations.get(iterations.len() / 2).copied().unwrap_or(0);
    let max = iterations.last().copied().unwrap_or(0);
    eprintln!(
        "point robot {dim}-D: repaired {repaired}, failed {failed}; QP solves median {median} max {max}"
    );
}

#[test]
fn at_least_95_percent_of_unsafe_paths_in_solvable_3d_scenes_are_repaired_and_certified() {
    let outcome = acceptance(3, 3, 200);
    report(3, &outcome);
    let (repaired, failed, _) = outcome;
    assert_eq!(repaired + failed, 200);
    assert!(repaired >= 190, "only {repaired} of 200 repaired");
}

#[test]
fn at_least_95_percent_of_unsafe_paths_in_solvable_2d_scenes_are_repaired_and_certified() {
    let outcome = acceptance(2, 2, 200);
    report(2, &outcome);
    let (repaired, failed, _) = outcome;
    assert_eq!(repaired + failed, 200);
    assert!(repaired >= 190, "only {repaired} of 200 repaired");
}

fn straight(a: &[f64], b: &[f64], waypoints: usize) -> Vec<Vec<f64>> {
    (0..waypoints)
        .map(|i| {
            let t = i as f64 / (waypoints - 1) as f64;
            a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect()
        })
        .collect()
}

fn plane(lower: [f64; 2], upper: [f64; 2], balls: &[([f64; 2], f64)]) -> PointRobot {
    PointRobot {
        lower: lower.to_vec(),
        upper: upper.to_vec(),
        balls: balls
            .iter()
            .map(|(c, r)| Ball {
                center: c.to_vec(),
                radius: *r,
            })
            .collect(),
    }
}

#[test]
fn a_safe_path_is_returned_unchanged_as_already_safe() {
    let robot = plane([-4.0, -4.0], [4.0, 4.0], &[([0.0, 2.0], 0.5)]);
    let path = straight(&[-3.0, 0.0], &[3.0, 0.0], 5);
    let result = repair(&robot, &path, MARGIN, &RepairSettings::default()).unwrap();
    assert_eq!(result.status, RepairStatus::AlreadySafe);
    assert_eq!(result.path.as_deref(), Some(&path[..]));
    assert_eq!(result.iterations, 0);
}

#[test]
fn a_goal_inside_an_obstacle_is_infeasible_and_returns_no_path() {
    let robot = plane([-4.0, -4.0], [4.0, 4.0], &[([3.0, 0.0], 0.5)]);
    let path = straight(&[-3.0, 0.0], &[3.0, 0.0], 6);
    let result = repair(&robot, &path, MARGIN, &RepairSettings::default()).unwrap();
    assert!(
        matches!(result.status, RepairStatus::Infeasible { .. }),
        "{:?}",
        result.status
    );
    assert_eq!(result.path, None);
}

#[test]
fn a_wall_spanning_the_joint_range_gives_a_failure_status_and_no_path() {
    // The ball covers the whole range of joint 1 at joint 0 = 0: no path exists.
    let robot = plane([-4.0, -1.0], [4.0, 1.0], &[([0.0, 0.0], 1.5)]);
    let path = straight(&[-3.0, 0.2], &[3.0, -0.3], 10);
    let result = repair(&robot, &path, MARGIN, &RepairSettings::default()).unwrap();
    assert!(
        matches!(
            result.status,
            RepairStatus::Infeasible { .. } | RepairStatus::MaxIterations
        ),
        "{:?}",
        result.status
    );
    assert_eq!(result.path, None);
}

#[test]
fn a_one_joint_robot_cannot_pass_an_obstacle_and_gets_no_path() {
    let robot = PointRobot {
        lower: vec![-4.0],
        upper: vec![4.0],
        balls: vec![Ball {
            center: vec![0.0],
            radius: 0.5,
        }],
    };
    let path = straight(&[-2.0], &[2.0], 7);
    let result = repair(&robot, &path, MARGIN, &RepairSettings::default()).unwrap();
    assert!(
        matches!(
            result.status,
            RepairStatus::Infeasible { .. } | RepairStatus::MaxIterations
        ),
        "{:?}",
        result.status
    );
    assert_eq!(result.path, None);
}

#[test]
fn a_detour_pressed_against_a_joint_limit_stays_within_it() {
    // The obstacle's centre lies above the path, so its gradient pushes the path down, towards
    // the lower limit of joint 1 at -0.7; clearing the ball below needs joint 1 <= -0.63.
    let robot = plane([-4.0, -0.7], [4.0, 3.0], &[([0.0, 0.2], 0.8)]);
    let path = straight(&[-3.0, 0.0], &[3.0, 0.0], 12);
    let result = repair(&robot, &path, MARGIN, &RepairSettings::default()).unwrap();
    assert_eq!(result.status, RepairStatus::Repaired, "{:?}", result.status);
    let out = result.path.unwrap();
    assert_certified(&robot, &path, &out, "limit");
    let lowest = out.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min);
    assert!(lowest >= -0.7, "joint 1 reached {lowest}");
}

#[test]
fn waypoints_outside_the_unsafe_window_are_unchanged() {
    let robot = plane([-6.0, -4.0], [6.0, 4.0], &[([0.0, 0.1], 0.5)]);
    let path = straight(&[-5.0, 0.0], &[5.0, 0.0], 21); // 0.5 rad per segment
    let settings = RepairSettings::default();
    let unsafe_segments: Vec<usize> = (0..20)
        .filter(|&k| robot.exact_segment_clearance(&path[k], &path[k + 1]) < MARGIN)
        .collect();
    let (first, last) = (unsafe_segments[0], *unsafe_segments.last().unwrap());
    let result = repair(&robot, &path, MARGIN, &settings).unwrap();
    assert_eq!(result.status, RepairStatus::Repaired, "{:?}", result.status);
    let out = result.path.unwrap();
    assert_certified(&robot, &path, &out, "window");
    let before = first - settings.window_padding; // the window's fixed first waypoint
    let after = last + 1 + settings.window_padding; // the window's fixed last waypoint
    assert_eq!(out[..=before], path[..=before]);
    assert_eq!(out[out.len() - (path.len() - after)..], path[after..]);
    assert!(out.len() > path.len(), "long window segments get waypoints");
}

#[test]
fn repair_is_deterministic() {
    let mut rng = seeded(11);
    let robot = solvable_scene(&mut rng, 3, 5);
    let path = unsafe_straight_path(&mut rng, &robot, 10).unwrap();
    let settings = RepairSettings::default();
    let a = repair(&robot, &path, MARGIN, &settings).unwrap();
    let b = repair(&robot, &path, MARGIN, &settings).unwrap();
    assert_eq!(a.status, RepairStatus::Repaired);
    assert_eq!(
        (a.status, a.path, a.iterations),
        (b.status, b.path, b.iterations)
    );
}

#[test]
fn a_budget_of_one_qp_solve_ends_with_max_iterations_and_no_path() {
    let robot = plane([-4.0, -4.0], [4.0, 4.0], &[([0.0, 0.0], 1.0)]);
    let path = straight(&[-3.0, 0.01], &[3.0, 0.0], 8);
    let settings = RepairSettings {
        max_iterations: 1,
        ..RepairSettings::default()
    };
    let result = repair(&robot, &path, MARGIN, &settings).unwrap();
    assert_eq!(result.status, RepairStatus::MaxIterations);
    assert_eq!(result.path, None);
    assert_eq!(result.iterations, 1);
}

#[test]
fn bad_inputs_are_errors_naming_the_problem() {
    let robot = plane([-4.0, -4.0], [4.0, 4.0], &[([0.0, 0.0], 1.0)]);
    let s = RepairSettings::default();
    let kind = |r: Result<_, RepairError>| r.unwrap_err().kind();
    assert_eq!(kind(repair(&robot, &[], MARGIN, &s)), "empty_path");
    assert_eq!(
        kind(repair(&robot, &[vec![0.0]], MARGIN, &s)),
        "wrong_joint_count"
    );
    let nan = vec![vec![-3.0, 0.0], vec![f64::NAN, 0.0]];
    assert!(matches!(
        repair(&robot, &nan, MARGIN, &s),
        Err(RepairError::NonFinite {
            waypoint: 1,
            joint: 0,
            ..
        })
    ));
    let outside = vec![vec![-3.0, 0.0], vec![3.0, 4.5]];
    assert!(matches!(
        repair(&robot, &outside, MARGIN, &s),
        Err(RepairError::OutOfLimits {
            waypoint: 1,
            joint: 1,
            ..
        })
    ));
    let path = vec![vec![-3.0, 0.0], vec![3.0, 0.0]];
    assert_eq!(kind(repair(&robot, &path, -0.1, &s)), "invalid_margin");
    assert_eq!(kind(repair(&robot, &path, f64::NAN, &s)), "invalid_margin");
}

#[test]
fn every_out_of_range_setting_is_rejected_by_name() {
    assert_eq!(RepairSettings::default().validate(), Ok(()));
    let cases: Vec<(&str, RepairSettings)> = vec![
        (
            "buffer",
            RepairSettings {
                buffer: 0.0,
                ..Default::default()
            },
        ),
        (
            "activation_distance",
            RepairSettings {
                activation_distance: f64::NAN,
                ..Default::default()
            },
        ),
        (
            "max_step",
            RepairSettings {
                max_step: -1.0,
                ..Default::default()
            },
        ),
        (
            "min_trust_radius",
            RepairSettings {
                min_trust_radius: 0.0,
                ..Default::default()
            },
        ),
        (
            "max_trust_radius",
            RepairSettings {
                max_trust_radius: f64::INFINITY,
                ..Default::default()
            },
        ),
        (
            "initial_trust_radius",
            RepairSettings {
                initial_trust_radius: 1.0,
                ..Default::default()
            },
        ),
        (
            "initial_penalty",
            RepairSettings {
                initial_penalty: 1e5,
                ..Default::default()
            },
        ),
        (
            "convergence_tolerance",
            RepairSettings {
                convergence_tolerance: 0.0,
                ..Default::default()
            },
        ),
        (
            "velocity_weight",
            RepairSettings {
                velocity_weight: -1.0,
                ..Default::default()
            },
        ),
        (
            "acceleration_weight",
            RepairSettings {
                acceleration_weight: 0.0,
                velocity_weight: 0.0,
                deviation_weight: 0.0,
                ..Default::default()
            },
        ),
        (
            "accept_ratio",
            RepairSettings {
                accept_ratio: 1.0,
                ..Default::default()
            },
        ),
        (
            "trust_expand",
            RepairSettings {
                trust_expand: 0.5,
                ..Default::default()
            },
        ),
        (
            "trust_shrink",
            RepairSettings {
                trust_shrink: 1.0,
                ..Default::default()
            },
        ),
        (
            "penalty_growth",
            RepairSettings {
                penalty_growth: 1.0,
                ..Default::default()
            },
        ),
        (
            "min_window_segments",
            RepairSettings {
                min_window_segments: 1,
                ..Default::default()
            },
        ),
        (
            "max_waypoints_per_window",
            RepairSettings {
                max_waypoints_per_window: 3,
                ..Default::default()
            },
        ),
        (
            "max_iterations",
            RepairSettings {
                max_iterations: 0,
                ..Default::default()
            },
        ),
        (
            "max_time",
            RepairSettings {
                max_time: std::time::Duration::ZERO,
                ..Default::default()
            },
        ),
    ];
    for (field, settings) in cases {
        match settings.validate() {
            Err(RepairError::InvalidSettings { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
