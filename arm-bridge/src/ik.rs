//! Inverse kinematics: damped least squares on the end effector's Jacobian, joint limits
//! enforced, from a starting configuration (the current command, so solutions stay continuous).

use crate::kinematics::{Kinematics, DOF};
use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3};

/// The result of one solve.
#[derive(Debug, Clone, Copy)]
pub struct IkSolution {
    /// Joint positions.
    pub q: [f64; DOF],
    /// Remaining position error, metres.
    pub position_error_m: f64,
    /// Remaining orientation error, radians.
    pub rotation_error_rad: f64,
}

/// Solves for the end effector at (`p`, `r`) in the arm's base frame.
pub fn solve(
    kin: &mut dyn Kinematics,
    start: &[f64; DOF],
    p: &Vector3<f64>,
    r: &UnitQuaternion<f64>,
    iterations: usize,
) -> IkSolution {
    const LAMBDA: f64 = 0.05;
    const ROTATION_WEIGHT: f64 = 0.3;
    const MAX_STEP: f64 = 0.25;
    let range = kin.joint_limits();
    let mut q = *start;
    let mut best = IkSolution {
        q,
        position_error_m: f64::INFINITY,
        rotation_error_rad: f64::INFINITY,
    };
    for _ in 0..iterations.max(1) {
        let (cp, cr, jac) = kin.forward(&q);
        let ep = p - cp;
        let er = (r * cr.inverse()).scaled_axis();
        let score = ep.norm() + ROTATION_WEIGHT * er.norm();
        if score < best.position_error_m + ROTATION_WEIGHT * best.rotation_error_rad {
            best = IkSolution {
                q,
                position_error_m: ep.norm(),
                rotation_error_rad: er.norm(),
            };
        }
        if ep.norm() < 1e-4 && er.norm() < 1e-3 {
            break;
        }
        let mut e = SVector::<f64, 6>::zeros();
        e.fixed_rows_mut::<3>(0).copy_from(&ep);
        e.fixed_rows_mut::<3>(3).copy_from(&(er * ROTATION_WEIGHT));
        let mut j = jac;
        for c in 0..DOF {
            for k in 3..6 {
                j[(k, c)] *= ROTATION_WEIGHT;
            }
        }
        let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * (LAMBDA * LAMBDA);
        let Some(inv) = jjt.try_inverse() else { break };
        let dq = j.transpose() * (inv * e);
        let scale = (MAX_STEP / dq.amax()).min(1.0);
        for c in 0..DOF {
            q[c] = (q[c] + dq[c] * scale).clamp(range[c][0], range[c][1]);
        }
    }
    let (cp, cr, _) = kin.forward(&q);
    let last = IkSolution {
        q,
        position_error_m: (p - cp).norm(),
        rotation_error_rad: (r * cr.inverse()).angle(),
    };
    if last.position_error_m + ROTATION_WEIGHT * last.rotation_error_rad
        <= best.position_error_m + ROTATION_WEIGHT * best.rotation_error_rad
    {
        last
    } else {
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Jacobian;

    /// A planar arm of three revolute joints about z (links 0.3, 0.25, 0.1 m) in arrays sized
    /// for [`DOF`]: the joints past its third do not exist (limits [0, 0], zero columns).
    struct Planar3;

    const LINKS: [f64; 3] = [0.3, 0.25, 0.1];

    impl Kinematics for Planar3 {
        fn joint_limits(&self) -> [[f64; 2]; DOF] {
            std::array::from_fn(|j| if j < 3 { [-2.5, 2.5] } else { [0.0, 0.0] })
        }

        fn forward(&mut self, q: &[f64; DOF]) -> (Vector3<f64>, UnitQuaternion<f64>, Jacobian) {
            let mut angle = 0.0;
            let mut joints = [Vector3::zeros(); 3];
            let mut p = Vector3::zeros();
            for j in 0..3 {
                joints[j] = p;
                angle += q[j];
                p += LINKS[j] * Vector3::new(angle.cos(), angle.sin(), 0.0);
            }
            let mut jac = Jacobian::zeros();
            for j in 0..3 {
                // a revolute joint about z at joints[j]: v = z x (p - joint), w = z
                let r = p - joints[j];
                jac[(0, j)] = -r.y;
                jac[(1, j)] = r.x;
                jac[(5, j)] = 1.0;
            }
            (p, UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle), jac)
        }
    }

    #[test]
    fn an_arm_with_fewer_joints_than_the_arrays_hold_is_solved_and_its_missing_joints_stay_still() {
        let mut arm = Planar3;
        let truth = {
            let mut q = [0.0; DOF];
            q[..3].copy_from_slice(&[0.4, -0.9, 0.6]);
            q
        };
        let (p, r, _) = arm.forward(&truth);
        let sol = solve(&mut arm, &[0.0; DOF], &p, &r, 200);
        assert!(sol.position_error_m < 1e-3, "{sol:?}");
        assert!(sol.rotation_error_rad < 1e-2, "{sol:?}");
        assert!(sol.q[3..].iter().all(|&v| v == 0.0), "{sol:?}");
    }
}
