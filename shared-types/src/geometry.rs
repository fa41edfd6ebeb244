//! The messages' geometry as nalgebra types: one conversion between a message's `[w, x, y, z]`
//! quaternion and `UnitQuaternion`, one check that a stored quaternion is a rotation, and
//! poses as `Isometry3` (the accessors on the messages use these).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// How far from 1 a stored quaternion's norm may be and still be taken as a rotation (it is
/// then normalised): float round-off and f32 storage stay far inside it, garbage does not.
pub const UNIT_NORM_TOLERANCE: f64 = 0.05;

/// A message's `[w, x, y, z]` as a rotation, if it is one: finite, with a norm within
/// [`UNIT_NORM_TOLERANCE`] of 1 (normalised).
pub fn rotation(wxyz: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = wxyz;
    let q = Quaternion::new(w, x, y, z);
    (wxyz.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() <= UNIT_NORM_TOLERANCE)
        .then(|| UnitQuaternion::from_quaternion(q))
}

/// A rotation as a message stores it, `[w, x, y, z]`.
pub fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// A pose from a message's position and `[w, x, y, z]`, if both are valid (finite; a rotation).
pub fn pose(pos_m: [f64; 3], quat_wxyz: [f64; 4]) -> Option<Isometry3<f64>> {
    let p = Vector3::from(pos_m);
    let r = rotation(quat_wxyz)?;
    p.iter()
        .all(|v| v.is_finite())
        .then(|| Isometry3::from_parts(Translation3::from(p), r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotation_survives_the_message_and_garbage_is_refused() {
        let q = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
        let back = rotation(wxyz(&q)).unwrap();
        assert!(back.angle_to(&q) < 1e-12);
        // slightly off (f32 storage) is normalised; far off, or NaN, is not a rotation
        let [w, x, y, z] = wxyz(&q);
        assert!(rotation([w * 1.01, x * 1.01, y * 1.01, z * 1.01]).is_some());
        assert_eq!(rotation([2.0, 0.0, 0.0, 0.0]), None);
        assert_eq!(rotation([f64::NAN, 0.0, 0.0, 1.0]), None);
        assert_eq!(pose([0.0, f64::INFINITY, 0.0], [1.0, 0.0, 0.0, 0.0]), None);
        let p = pose([0.1, 0.2, 0.3], wxyz(&q)).unwrap();
        assert_eq!(p.translation.vector, Vector3::new(0.1, 0.2, 0.3));
    }
}
