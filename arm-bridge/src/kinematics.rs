//! What inverse kinematics and the joint controller need of an arm model: its joints' limits,
//! and the end effector's pose and Jacobian at a joint configuration. The MuJoCo simulation
//! provides it; so could a URDF model of a real arm.

use nalgebra::{SMatrix, UnitQuaternion, Vector3};

/// Arm joints, at most ([`crate::robot::MAX_DOF`]): joint arrays hold this many, and an arm
/// with fewer leaves the rest at 0 with zero Jacobian columns and limits [0, 0], which inverse
/// kinematics and the controller then never move.
pub const DOF: usize = crate::robot::MAX_DOF;

/// The end effector's 6 x [`DOF`] Jacobian in the base frame, linear rows first.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// How inverse kinematics weighs what it cannot all have.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkWeights {
    /// Weight of tilting the approach direction (the end effector's z axis) against a metre
    /// of position.
    pub tilt: f64,
    /// Weight of the roll about the approach direction.
    pub roll: f64,
    /// A posture the redundant joints are drawn to (a 7-joint arm's null space), with this
    /// gain per iteration; `None`: no posture.
    pub posture: Option<([f64; DOF], f64)>,
}

impl Default for IkWeights {
    /// The full pose at the weight the tasks were tuned with, no posture.
    fn default() -> Self {
        Self {
            tilt: 0.3,
            roll: 0.3,
            posture: None,
        }
    }
}

/// Forward kinematics of one arm.
pub trait Kinematics {
    /// Each joint's [lower, upper] limit, radians.
    fn joint_limits(&self) -> [[f64; 2]; DOF];
    /// The end effector's pose in the base frame and its Jacobian at joint positions `q`.
    fn forward(&mut self, q: &[f64; DOF]) -> (Vector3<f64>, UnitQuaternion<f64>, Jacobian);
    /// How inverse kinematics weighs this arm's orientation and posture.
    fn weights(&self) -> IkWeights {
        IkWeights::default()
    }
}
