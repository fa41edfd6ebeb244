//! UR's pose convention: `p[x, y, z, rx, ry, rz]`, metres and a rotation vector (axis times
//! angle, radians) of the TCP in the base frame.

use crate::gate::Target;
use nalgebra::{UnitQuaternion, Vector3};

/// A pose as UR writes it.
pub fn to_ur(t: &Target) -> [f64; 6] {
    let r = t.rotation.scaled_axis();
    [t.position.x, t.position.y, t.position.z, r.x, r.y, r.z]
}

/// A UR pose as a target.
pub fn from_ur(p: &[f64]) -> Option<Target> {
    let [x, y, z, rx, ry, rz] = <[f64; 6]>::try_from(p.get(..6)?).ok()?;
    if ![x, y, z, rx, ry, rz].iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Target {
        position: Vector3::new(x, y, z),
        rotation: UnitQuaternion::from_scaled_axis(Vector3::new(rx, ry, rz)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_goes_to_urs_convention_and_back() {
        let t = Target {
            position: Vector3::new(0.4, -0.1, 0.3),
            rotation: UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.2, -0.3),
        };
        let p = to_ur(&t);
        let back = from_ur(&p).unwrap();
        assert!((back.position - t.position).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-9);
        assert!(from_ur(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(from_ur(&[0.0; 5]).is_none());
    }
}
