//! Closed-form UR IK over 10,000 seeded random configurations within the limits.

mod common;

use prophet_ik::pose::pose_error;
use prophet_ik::{IkSolver, IkTolerances, UrIk};

fn round_trip(name: &str, cases: usize, seed: u64) {
    let chain = common::chain(name);
    let ik = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    let mut rng = common::rng(seed);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let mut missed = Vec::new();
    let mut total_solutions = 0;
    for _ in 0..cases {
        let q = common::random_q(&chain, &mut rng);
        let target = chain.tcp_pose(&q);
        let sols = ik.solve(&target, Some(&q)).unwrap();
        total_solutions += sols.len();
        for s in sols.iter() {
            chain
                .validate_joints(s)
                .expect("solutions respect the joint limits");
            let (dp, dr) = pose_error(&chain.tcp_pose(s), &target);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
        }
        if !sols.contains_near(&q, 1e-6) {
            missed.push(q);
        }
    }
    assert!(
        worst_p < 1e-9 && worst_r < 1e-9,
        "{name}: worst residual {worst_p:e} m, {worst_r:e} rad"
    );
    // The original is missed only near singularities, where the closed form picks one of a
    // continuum (q6 at a wrist singularity) or roots merge; each miss must be such a case.
    for q in &missed {
        let jac = chain.tcp_jacobian(q);
        let sv = jac.fixed_columns::<6>(0).into_owned().singular_values();
        assert!(
            sv.min() < 1e-3,
            "{name}: missed a non-singular configuration {q:?} (smallest singular value {})",
            sv.min()
        );
    }
    let rate = 1.0 - missed.len() as f64 / cases as f64;
    eprintln!("{name}: original found in {:.3} % of {cases}, {} missed (singular), {:.1} solutions per pose, worst residual {worst_p:e} m {worst_r:e} rad, polish {}",
        100.0 * rate, missed.len(), total_solutions as f64 / cases as f64, ik.polishes());
    assert!(
        rate >= 0.999,
        "{name}: original configuration among the solutions in only {rate}"
    );
}

#[test]
fn ur10_analytic_ik_round_trips_10000_random_configurations() {
    round_trip("ur10", 10_000, 42);
}

#[test]
fn ur5_analytic_ik_round_trips_random_configurations() {
    round_trip("ur5", 2_000, 43);
}

#[test]
fn ur_ik_returns_eight_roots_for_a_generic_pose_within_one_turn() {
    let chain = common::chain("ur10");
    let ik = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    let target = chain.tcp_pose(&[0.4, -1.1, 1.3, -1.6, -1.2, 0.5]);
    let mut roots = Vec::new();
    ik.roots(&target, &mut roots);
    assert_eq!(roots.len(), 8);
}

#[test]
fn ur_ik_rejects_a_chain_that_is_not_of_ur_structure() {
    let err = UrIk::new(common::chain("panda"), IkTolerances::default()).unwrap_err();
    assert_eq!(err.kind(), "not_ur_structure");
    // A UR chain cut short is not of UR structure either.
    let short =
        prophet_ik::RobotModel::from_urdf_file(common::repo_path("scenes/robots/ur10/ur10.urdf"))
            .unwrap()
            .chain("base_link", "wrist_2_link")
            .unwrap();
    assert_eq!(
        UrIk::new(short, IkTolerances::default())
            .unwrap_err()
            .kind(),
        "not_ur_structure"
    );
}

#[test]
fn an_unreachable_pose_is_a_typed_error() {
    let chain = common::chain("ur10");
    let ik = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    let far = nalgebra::Isometry3::translation(3.0, 0.0, 0.5);
    match ik.solve(&far, None).unwrap_err() {
        prophet_ik::IkError::Unreachable { position_error, .. } => {
            // The UR10 reaches about 1.3 m from its shoulder; the target is 3 m out.
            assert!(
                position_error > 1.4 && position_error < 3.0,
                "{position_error}"
            );
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn every_branch_mode_returns_a_superset_of_the_nearest_branches() {
    use prophet_ik::Branches;
    let chain = common::chain("ur10");
    let nearest = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    let all = UrIk::new(chain.clone(), IkTolerances::default())
        .unwrap()
        .with_branches(Branches::All);
    let mut rng = common::rng(77);
    for _ in 0..200 {
        let q = common::random_q(&chain, &mut rng);
        let target = chain.tcp_pose(&q);
        let a = nearest.solve(&target, Some(&q)).unwrap();
        let b = all.solve(&target, Some(&q)).unwrap();
        assert!(a.len() <= 8 && b.len() >= a.len());
        for s in a.iter() {
            assert!(b.contains_near(s, 1e-12));
            chain.validate_joints(s).unwrap();
        }
        // Every solution of the full set is one of the roots on some branch: same pose.
        for s in b.iter() {
            let (dp, dr) = pose_error(&chain.tcp_pose(s), &target);
            assert!(dp < 1e-9 && dr < 1e-9);
        }
    }
}
