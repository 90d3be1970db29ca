//! Poses at interface boundaries: `[x, y, z, qx, qy, qz, qw]`, quaternion in ROS order (w last).
//!
//! nalgebra's `Quaternion::new` takes w first; every conversion between the two orders lives here.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::PoseError;

/// Quaternions must be unit length within this tolerance; they are never silently normalised.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

/// A unit quaternion from `[x, y, z, w]`, rejecting non-finite values and non-unit length.
pub fn quaternion_from_xyzw(q: [f64; 4]) -> Result<UnitQuaternion<f64>, PoseError> {
    if let Some((i, &v)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PoseError::NotFinite {
            index: 3 + i,
            value: v,
        });
    }
    let [x, y, z, w] = q;
    let quat = Quaternion::new(w, x, y, z);
    let norm = quat.norm();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(PoseError::NotUnitQuaternion {
            quaternion: q,
            norm,
        });
    }
    // Within tolerance: renormalise to full precision so that downstream products stay unit.
    Ok(UnitQuaternion::from_quaternion(quat))
}

/// `[x, y, z, w]` of a unit quaternion.
pub fn quaternion_to_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// A pose from `[x, y, z, qx, qy, qz, qw]`.
pub fn pose_from_slice(v: &[f64]) -> Result<Isometry3<f64>, PoseError> {
    if v.len() != 7 {
        return Err(PoseError::WrongLength { got: v.len() });
    }
    if let Some((i, &x)) = v[..3].iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(PoseError::NotFinite { index: i, value: x });
    }
    let rotation = quaternion_from_xyzw([v[3], v[4], v[5], v[6]])?;
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        rotation,
    ))
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose.
pub fn pose_to_array(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let [qx, qy, qz, qw] = quaternion_to_xyzw(&p.rotation);
    [t.x, t.y, t.z, qx, qy, qz, qw]
}

/// Position error (metres) and rotation angle error (radians) between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    (dp, dr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_order_is_xyzw_at_the_boundary() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // +90 degrees about z is (0, 0, s, s) in [x, y, z, w].
        let q = quaternion_from_xyzw([0.0, 0.0, s, s]).unwrap();
        let v = q * nalgebra::Vector3::x();
        assert!((v - nalgebra::Vector3::y()).norm() < 1e-12);
        assert_eq!(
            quaternion_to_xyzw(&q).map(|x| (x * 1e9).round()),
            [0.0, 0.0, s, s].map(|x| (x * 1e9).round())
        );
    }

    #[test]
    fn non_unit_and_non_finite_quaternions_are_rejected() {
        assert_eq!(
            quaternion_from_xyzw([0.0, 0.0, 0.0, 1.1])
                .unwrap_err()
                .kind(),
            "not_unit_quaternion"
        );
        assert_eq!(
            quaternion_from_xyzw([0.0, f64::NAN, 0.0, 1.0])
                .unwrap_err()
                .kind(),
            "not_finite"
        );
        assert_eq!(
            pose_from_slice(&[0.0; 6]).unwrap_err().kind(),
            "wrong_length"
        );
        assert_eq!(
            pose_from_slice(&[f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
                .unwrap_err()
                .kind(),
            "not_finite"
        );
    }
}
