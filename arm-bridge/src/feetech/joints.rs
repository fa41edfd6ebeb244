//! LeRobot's joint angles and the model's: LeRobot's degree mode reads 0 at the middle of the
//! range recorded at calibration, so a joint's 0 degrees is taken as the middle of the model's
//! joint range (the jaw: midway between the model's open and closed positions), and degrees
//! turn the joint the model's way ([`SIGNS`]).
//!
//! Checked here only against the simulated arm (`serve-so100`, which is built on the same
//! map): a first run on a real arm must check each joint's direction and its middle pose
//! against the simulated arm's (`arm-bridge goto --backend so100` to a pose near the middle).

use crate::kinematics::DOF;
use crate::robot::Gripper;

/// Degrees turn each joint (shoulder_pan .. gripper) the model's way (+1) or against it (-1).
pub const SIGNS: [f64; 6] = [1.0; 6];

/// The map between a calibrated arm's degrees and the model's radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMap {
    /// Each joint's model angle at 0 degrees, radians.
    pub mid_rad: [f64; 6],
    /// [`SIGNS`].
    pub sign: [f64; 6],
}

impl JointMap {
    /// The SO-100's map from its model's five arm joints' `limits` and its jaw.
    pub fn new(limits: &[[f64; 2]; DOF], jaw: &Gripper) -> Self {
        let mut mid_rad = [0.0; 6];
        for (m, [lo, hi]) in mid_rad.iter_mut().zip(limits.iter()).take(5) {
            *m = (lo + hi) / 2.0;
        }
        mid_rad[5] = (jaw.open_pos + jaw.closed_pos) / 2.0;
        Self { mid_rad, sign: SIGNS }
    }

    /// Joint `j`'s model angle (radians) at LeRobot's `degrees`.
    pub fn to_model(&self, j: usize, degrees: f64) -> f64 {
        self.mid_rad[j] + self.sign[j] * degrees.to_radians()
    }

    /// LeRobot's degrees of joint `j` at model angle `rad`.
    pub fn to_degrees(&self, j: usize, rad: f64) -> f64 {
        self.sign[j] * (rad - self.mid_rad[j]).to_degrees()
    }
}
