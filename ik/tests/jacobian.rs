//! Jacobians against central finite differences of forward kinematics.

mod common;

use nalgebra::{Isometry3, Point3, Vector3};

const H: f64 = 1e-6;

fn rotation_difference(a: &Isometry3<f64>, b: &Isometry3<f64>) -> Vector3<f64> {
    (a.rotation * b.rotation.inverse()).scaled_axis()
}

fn check(name: &str) {
    let chain = common::chain(name);
    let mut rng = common::rng(11);
    let n = chain.dof();
    let mut worst: f64 = 0.0;
    for case in 0..1000 {
        let q = common::random_q(&chain, &mut rng);
        // The TCP.
        let jac = chain.tcp_jacobian(&q);
        // A point on a link, fixed in the link frame.
        let link = case % chain.links().len();
        let local = Point3::new(0.1, -0.05, 0.2);
        let mut frames = vec![Isometry3::identity(); n + 1];
        chain.joint_frames_into(&q, &mut frames);
        let world = chain.frames(&q).links[link] * local;
        let pjac = chain.link_point_jacobian(&frames, link, &world);
        for i in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += H;
            qm[i] -= H;
            let (tp, tm) = (chain.tcp_pose(&qp), chain.tcp_pose(&qm));
            let lin = (tp.translation.vector - tm.translation.vector) / (2.0 * H);
            let ang = rotation_difference(&tp, &tm) / (2.0 * H);
            worst = worst.max((jac.fixed_view::<3, 1>(0, i) - lin).amax());
            worst = worst.max((jac.fixed_view::<3, 1>(3, i) - ang).amax());
            let (lp, lm) = (
                chain.frames(&qp).links[link] * local,
                chain.frames(&qm).links[link] * local,
            );
            let plin = (lp - lm) / (2.0 * H);
            worst = worst.max((pjac.fixed_view::<3, 1>(0, i) - plin).amax());
        }
    }
    assert!(worst < 1e-6, "{name}: worst Jacobian entry error {worst:e}");
}

#[test]
fn ur10_jacobians_match_finite_differences() {
    check("ur10");
}

#[test]
fn ur5_jacobians_match_finite_differences() {
    check("ur5");
}

#[test]
fn panda_jacobians_match_finite_differences() {
    check("panda");
}
