//! Inverse kinematics: damped least squares on the end effector's Jacobian, joint limits
//! enforced, from a starting configuration (the current command, so solutions stay continuous).

#[cfg(doc)]
use crate::kinematics::IkWeights;
use crate::kinematics::{Kinematics, DOF};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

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

/// Solves for the end effector at (`p`, `r`) in the arm's base frame: damped least squares
/// on the position and the orientation weighted as the arm's [`IkWeights`] say (the approach
/// direction's tilt and the roll about it apart, so that an arm of five joints gives up the
/// roll before the approach), joint limits enforced, and in the null space of that task a pull
/// towards the arm's posture and away from its joint limits.
pub fn solve(
    kin: &mut dyn Kinematics,
    start: &[f64; DOF],
    p: &Vector3<f64>,
    r: &UnitQuaternion<f64>,
    iterations: usize,
) -> IkSolution {
    const LAMBDA: f64 = 0.05;
    const MAX_STEP: f64 = 0.25;
    let w = kin.weights();
    let range = kin.joint_limits();
    let weigh = |cr: &UnitQuaternion<f64>| {
        // tilt of the approach axis and roll about it, weighted apart
        let a = cr * Vector3::z();
        let along = a * a.transpose();
        (Matrix3::identity() - along) * w.tilt + along * w.roll
    };
    let score = |ep: &Vector3<f64>, er: &Vector3<f64>, m: &Matrix3<f64>| ep.norm() + (m * er).norm();
    let mut q = *start;
    let mut best = (f64::INFINITY, q);
    for _ in 0..iterations.max(1) {
        let (cp, cr, jac) = kin.forward(&q);
        let ep = p - cp;
        let er = (r * cr.inverse()).scaled_axis();
        let m = weigh(&cr);
        let s = score(&ep, &er, &m);
        if s < best.0 {
            best = (s, q);
        }
        if ep.norm() < 1e-4 && (m * er).norm() < 1e-3 * w.tilt.max(w.roll) {
            break;
        }
        let mut e = SVector::<f64, 6>::zeros();
        e.fixed_rows_mut::<3>(0).copy_from(&ep);
        e.fixed_rows_mut::<3>(3).copy_from(&(m * er));
        let mut j = jac;
        let rot = m * jac.fixed_rows::<3>(3);
        j.fixed_rows_mut::<3>(3).copy_from(&rot);
        let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * (LAMBDA * LAMBDA);
        let Some(inv) = jjt.try_inverse() else { break };
        let pinv = j.transpose() * inv;
        let mut dq = pinv * e;
        // the secondary task, projected into the null space of the first
        let mut secondary = SVector::<f64, DOF>::zeros();
        if let Some((posture, gain)) = w.posture {
            for c in 0..DOF {
                secondary[c] = gain * (posture[c] - q[c]);
            }
        }
        for c in 0..DOF {
            let [lo, hi] = range[c];
            let margin = 0.1 * (hi - lo);
            if hi > lo && margin < 1.0 {
                // within 10 % of a limit: pushed back, harder the closer
                let push = 0.05 * ((lo + margin - q[c]).max(0.0) - (q[c] - (hi - margin)).max(0.0)) / margin;
                secondary[c] += push;
            }
        }
        if secondary.amax() > 0.0 {
            let null = SMatrix::<f64, DOF, DOF>::identity() - pinv * j;
            dq += null * secondary;
        }
        let scale = (MAX_STEP / dq.amax()).min(1.0);
        for c in 0..DOF {
            q[c] = (q[c] + dq[c] * scale).clamp(range[c][0], range[c][1]);
        }
    }
    let result = |q: [f64; DOF], kin: &mut dyn Kinematics| {
        let (cp, cr, _) = kin.forward(&q);
        let er = (r * cr.inverse()).scaled_axis();
        let m = weigh(&cr);
        (
            score(&(p - cp), &er, &m),
            IkSolution {
                q,
                position_error_m: (p - cp).norm(),
                rotation_error_rad: er.norm(),
            },
        )
    };
    let (last_score, last) = result(q, kin);
    if last_score <= best.0 {
        last
    } else {
        result(best.1, kin).1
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
