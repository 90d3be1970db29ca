//! [`RobotSignature`]: the kinematics a policy was trained on, kept in its `policy.json`, so that
//! a planner does not roll out a policy on another robot whose observation merely has the same
//! size (a UR5 and a UR10 have the same joints, links and names, and different lengths).
//!
//! What is compared is geometry only: per actuated joint its kind, its origin in the previous
//! joint's frame and its axis, to [`SIGNATURE_TOLERANCE`]. Names are kept for the reader and for
//! the message, not compared (the same arm from another URDF may prefix them). The tool point is
//! not part of it: it belongs to the scene (a gripper), and the observation is relative to it.

use prophet_ik::{Chain, JointKind};
use serde::{Deserialize, Serialize};

/// Largest difference of an origin coordinate (m), an axis component or a rotation angle (rad)
/// still taken as the same robot.
pub const SIGNATURE_TOLERANCE: f64 = 1e-6;

/// The kinematic chain of a trained policy's robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSignature {
    pub base: String,
    pub tip: String,
    pub joints: Vec<JointSignature>,
}

/// One actuated joint of a [`RobotSignature`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSignature {
    pub name: String,
    /// "revolute", "continuous" or "prismatic" (a chain's joints are the actuated ones).
    pub kind: String,
    /// Origin in the previous joint's frame at zero position: translation (m).
    pub xyz: [f64; 3],
    /// ... and rotation as a unit quaternion [x, y, z, w].
    pub quaternion: [f64; 4],
    /// Unit axis in the joint's own frame.
    pub axis: [f64; 3],
}

fn kind_name(kind: JointKind) -> &'static str {
    match kind {
        JointKind::Revolute => "revolute",
        JointKind::Continuous => "continuous",
        JointKind::Prismatic => "prismatic",
        JointKind::Fixed => "fixed",
        _ => "other",
    }
}

impl RobotSignature {
    pub fn of(chain: &Chain) -> RobotSignature {
        RobotSignature {
            base: chain.base().to_string(),
            tip: chain.tip().to_string(),
            joints: chain
                .joints()
                .iter()
                .map(|j| {
                    let t = j.origin.translation.vector;
                    let q = j.origin.rotation.coords;
                    JointSignature {
                        name: j.name.clone(),
                        kind: kind_name(j.kind).to_string(),
                        xyz: [t.x, t.y, t.z],
                        quaternion: [q.x, q.y, q.z, q.w],
                        axis: [j.axis.x, j.axis.y, j.axis.z],
                    }
                })
                .collect(),
        }
    }

    /// `None` when `other` has the same kinematics (to [`SIGNATURE_TOLERANCE`]), else the first
    /// difference, in words.
    pub fn difference(&self, other: &RobotSignature) -> Option<String> {
        if self.joints.len() != other.joints.len() {
            return Some(format!(
                "{} joints, not {}",
                other.joints.len(),
                self.joints.len()
            ));
        }
        for (i, (a, b)) in self.joints.iter().zip(&other.joints).enumerate() {
            let what = format!("joint {i} ({} / {})", a.name, b.name);
            if a.kind != b.kind {
                return Some(format!("{what}: {} instead of {}", b.kind, a.kind));
            }
            let far = |x: &[f64], y: &[f64]| {
                x.iter()
                    .zip(y)
                    .map(|(u, v)| (u - v).abs())
                    .fold(0.0, f64::max)
            };
            let shift = far(&a.xyz, &b.xyz);
            if shift > SIGNATURE_TOLERANCE {
                return Some(format!("{what}: origin {:?} instead of {:?}", b.xyz, a.xyz));
            }
            // q and -q are the same rotation: the angle between them is 2 acos |<qa, qb>|.
            let dot: f64 = a
                .quaternion
                .iter()
                .zip(&b.quaternion)
                .map(|(u, v)| u * v)
                .sum();
            let angle = 2.0 * dot.abs().min(1.0).acos();
            if angle > SIGNATURE_TOLERANCE {
                return Some(format!("{what}: origin rotated by {angle:.3e} rad"));
            }
            if far(&a.axis, &b.axis) > SIGNATURE_TOLERANCE {
                return Some(format!("{what}: axis {:?} instead of {:?}", b.axis, a.axis));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prophet_ik::RobotModel;

    fn chain(urdf: &str, base: &str, tip: &str) -> Chain {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenes/robots")
            .join(urdf);
        RobotModel::from_urdf_file(path)
            .unwrap()
            .chain(base, tip)
            .unwrap()
    }

    #[test]
    fn a_robot_matches_itself_and_not_another_with_the_same_joints() {
        let ur10 = RobotSignature::of(&chain("ur10/ur10.urdf", "base_link", "tool0"));
        let ur5 = RobotSignature::of(&chain("ur5/ur5.urdf", "base_link", "tool0"));
        let panda = RobotSignature::of(&chain("panda/panda.urdf", "panda_link0", "panda_hand_tcp"));
        assert_eq!(ur10.difference(&ur10), None);
        // Same joint names and count, other link lengths.
        let names =
            |s: &RobotSignature| s.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&ur10), names(&ur5));
        let d = ur10.difference(&ur5).expect("UR5 differs from UR10");
        assert!(d.contains("origin"), "{d}");
        assert!(ur10.difference(&panda).unwrap().contains("7 joints, not 6"));
        // Through JSON and back, and with the same kinematics under other names.
        let back: RobotSignature =
            serde_json::from_str(&serde_json::to_string(&ur10).unwrap()).unwrap();
        assert_eq!(ur10.difference(&back), None);
        let mut renamed = ur10.clone();
        for j in &mut renamed.joints {
            j.name = format!("left_{}", j.name);
            j.quaternion = j.quaternion.map(|c| -c);
        }
        assert_eq!(ur10.difference(&renamed), None);
        // A shift just above the tolerance is another robot.
        let mut moved = ur10.clone();
        moved.joints[3].xyz[0] += 2.0 * SIGNATURE_TOLERANCE;
        assert!(ur10.difference(&moved).unwrap().starts_with("joint 3"));
    }
}
