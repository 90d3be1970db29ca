//! Numerical IK on 10,000 seeded random reachable poses per robot, default settings.

mod common;

use prophet_ik::pose::pose_error;
use prophet_ik::{IkSolver, NumericIk, NumericIkSettings};

fn solve_rate(name: &str, cases: usize, seed: u64) -> f64 {
    let chain = common::chain(name);
    let ik = NumericIk::new(chain.clone(), NumericIkSettings::default()).unwrap();
    let tol = ik.settings().tolerances;
    let mut rng = common::rng(seed);
    let mut solved = 0;
    for _ in 0..cases {
        let q = common::random_q(&chain, &mut rng);
        let target = chain.tcp_pose(&q);
        // No seed: the solver starts from the middle of the limits, then restarts at random.
        if let Ok(sols) = ik.solve(&target, None) {
            for s in sols.iter() {
                chain
                    .validate_joints(s)
                    .expect("solutions respect the joint limits");
                let (dp, dr) = pose_error(&chain.tcp_pose(s), &target);
                assert!(dp <= tol.position && dr <= tol.rotation, "{dp:e} {dr:e}");
            }
            solved += 1;
        }
    }
    let rate = solved as f64 / cases as f64;
    eprintln!(
        "{name}: numerical IK solved {:.2} % of {cases} random reachable poses",
        100.0 * rate
    );
    rate
}

#[test]
fn ur10_numerical_ik_solves_99_percent_of_10000_reachable_poses() {
    assert!(solve_rate("ur10", 10_000, 7) >= 0.99);
}

#[test]
fn panda_numerical_ik_solves_99_percent_of_10000_reachable_poses() {
    assert!(solve_rate("panda", 10_000, 8) >= 0.99);
}

#[test]
fn numerical_ik_returns_distinct_solutions_when_asked() {
    let chain = common::chain("ur10");
    let settings = NumericIkSettings {
        max_solutions: 4,
        max_attempts: 200,
        ..Default::default()
    };
    let ik = NumericIk::new(chain.clone(), settings).unwrap();
    let q = [0.4, -1.1, 1.3, -1.6, -1.2, 0.5];
    let sols = ik.solve(&chain.tcp_pose(&q), Some(&q)).unwrap();
    assert_eq!(sols.len(), 4);
    for i in 0..sols.len() {
        for j in 0..i {
            let d = sols
                .get(i)
                .iter()
                .zip(sols.get(j))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(d > 1e-3, "solutions {i} and {j} coincide");
        }
    }
    // Seeded at the original, the original comes first.
    assert!(sols
        .get(0)
        .iter()
        .zip(&q)
        .all(|(a, b)| (a - b).abs() < 1e-4));
}

#[test]
fn numerical_ik_reports_the_best_residual_of_an_unreachable_pose() {
    let chain = common::chain("panda");
    let ik = NumericIk::new(
        chain,
        NumericIkSettings {
            max_attempts: 5,
            ..Default::default()
        },
    )
    .unwrap();
    match ik.solve(&nalgebra::Isometry3::translation(2.0, 0.0, 0.5), None) {
        Err(prophet_ik::IkError::Unreachable {
            position_error,
            attempts,
            ..
        }) => {
            // The Panda reaches about 0.86 m from its shoulder; the target is 2 m out.
            assert!(
                position_error > 0.9 && position_error < 2.0,
                "{position_error}"
            );
            assert_eq!(attempts, 5);
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn numerical_ik_is_deterministic_under_its_seed() {
    let chain = common::chain("panda");
    let ik = NumericIk::new(chain.clone(), NumericIkSettings::default()).unwrap();
    let target = chain.tcp_pose(&[0.3, 0.2, -0.4, -2.0, 0.3, 1.9, 0.5]);
    assert_eq!(
        ik.solve(&target, None).unwrap(),
        ik.solve(&target, None).unwrap()
    );
}

/// Three continuous joints (about z, y, y) and a 0.3 m tool, up to 8 solutions asked for: every
/// solution's joints lie within half a turn of the seed, however many turns away from the
/// restarts' range the seed is (the same pose, the least motion).
#[test]
fn continuous_joints_come_back_on_the_turn_nearest_the_seed() {
    let urdf = r#"<robot name="r">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
      <joint name="j1" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
      <joint name="j2" type="continuous"><parent link="b"/><child link="c"/>
        <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/></joint>
      <joint name="j3" type="continuous"><parent link="c"/><child link="d"/>
        <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/></joint>
      <joint name="tool" type="fixed"><parent link="d"/><child link="e"/><origin xyz="0.3 0 0"/></joint>
    </robot>"#;
    let chain = prophet_ik::RobotModel::from_urdf_str(urdf, None)
        .unwrap()
        .chain("a", "e")
        .unwrap();
    let ik = NumericIk::new(
        chain.clone(),
        NumericIkSettings {
            max_solutions: 8,
            ..NumericIkSettings::default()
        },
    )
    .unwrap();
    let tau = std::f64::consts::TAU;
    let mut rng = common::rng(3);
    let mut checked = 0;
    for _ in 0..200 {
        use rand::Rng;
        let q: Vec<f64> = (0..3).map(|_| rng.random_range(-3.0..3.0)).collect();
        let turns: Vec<f64> = (0..3).map(|_| rng.random_range(-3..=3) as f64).collect();
        let seed: Vec<f64> = q
            .iter()
            .zip(&turns)
            .map(|(v, k)| v + k * tau + rng.random_range(-0.2..0.2))
            .collect();
        let target = chain.tcp_pose(&q);
        let sols = ik.solve(&target, Some(&seed)).unwrap();
        // A full pose of this arm has one solution up to whole turns: the restarts' copies of
        // it a turn or more away are the same solution once moved next to the seed.
        assert_eq!(sols.len(), 1, "{:?}", sols.iter().collect::<Vec<_>>());
        for s in sols.iter() {
            let (dp, dr) = pose_error(&chain.tcp_pose(s), &target);
            assert!(dp <= 1e-6 && dr <= 1e-6, "{dp} {dr}");
            for (v, w) in s.iter().zip(&seed) {
                assert!(
                    (v - w).abs() <= std::f64::consts::PI + 1e-9,
                    "{s:?} seed {seed:?}"
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 200);
}
