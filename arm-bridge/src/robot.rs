//! An arm as data: everything arm-bridge knows of a robot model in one description, so that
//! the scene builder, the simulation's indices, inverse kinematics, the joint controller, the
//! command gate and the renderer take any arm of up to [`MAX_DOF`] joints. The limits that the
//! model itself holds (each joint's range) are read from the compiled model, not repeated here.
//!
//! Only the xArm7 ([`XARM7`]) is described today; another arm is another constant of this type
//! and its vendor files under the set-up's assets.

use crate::gate::GateConfig;
use nalgebra::UnitQuaternion;
use shared_types::arm::MAX_JOINTS;

/// The most arm joints a robot may have: what the arm state carries beside the gripper.
pub const MAX_DOF: usize = MAX_JOINTS - 1;

/// One arm joint and the torque motor that drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// The joint's name in the vendor model.
    pub name: &'static str,
    /// The name our torque motor gets (with the arm's prefix in the scene).
    pub motor: &'static str,
    /// The motor's torque limit, N m.
    pub torque_nm: f64,
}

/// Two bodies of the gripper's linkage held together at a point (an MJCF `connect`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Connect {
    /// The body the anchor is given in.
    pub body1: &'static str,
    /// The body held to it.
    pub body2: &'static str,
    /// The anchor in `body1`'s frame, metres.
    pub anchor_m: [f64; 3],
}

/// A motor of the gripper on one of its joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperMotor {
    /// The motor's name.
    pub name: &'static str,
    /// The joint it drives.
    pub joint: &'static str,
    /// Its gear (torque per unit of control, N m).
    pub gear: f64,
}

/// The gripper: how its linkage closes, what drives it, and how its opening maps to a joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gripper {
    /// Closed loops of its linkage (the model leaves them open).
    pub connects: &'static [Connect],
    /// Joints that move as one (`joint1` follows `joint2`).
    pub coupled: &'static [(&'static str, &'static str)],
    /// Its motors; a command of 1 closes it, -1 opens it.
    pub motors: &'static [GripperMotor],
    /// The joint whose position says how closed it is.
    pub drive_joint: &'static str,
    /// That joint's position when closed (0 = open), radians.
    pub closed_rad: f64,
}

/// A camera fixed to a body of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristCamera {
    /// Its name in the model (prefixed like the arm's other names).
    pub name: &'static str,
    /// The body it is fixed to.
    pub body: &'static str,
    /// Its position in that body's frame, metres.
    pub pos_m: [f64; 3],
    /// Its x and y axes in that body's frame (MJCF's `xyaxes`).
    pub xyaxes: [f64; 6],
    /// Vertical field of view, degrees.
    pub fovy_deg: f64,
}

/// Where a robot's MuJoCo model is and how it is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelFiles {
    /// Its folder under the set-up's install root ([`stage_runtime::paths::home`]).
    pub dir: &'static str,
    /// Files included at the top of the model (assets, defaults), relative to `dir`.
    pub top: &'static [&'static str],
    /// Files included in the world body (the arm's body tree), relative to `dir`.
    pub world: &'static [&'static str],
    /// The meshes' folder, relative to `dir`.
    pub mesh_dir: &'static str,
    /// The arm's root body: it and everything below it is the arm.
    pub root_body: &'static str,
    /// Whether to delete the model's equality constraints (a mocap weld that drives the arm in
    /// the vendor's own scenes; our joint controller drives it).
    pub drop_equalities: bool,
}

/// A robot arm as arm-bridge simulates and drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    /// Its name (`--robot`).
    pub name: &'static str,
    /// Its MuJoCo model.
    pub model: ModelFiles,
    /// Its arm joints, base to wrist.
    pub joints: &'static [Joint],
    /// The site the end-effector pose is of (between the fingers).
    pub ee_site: &'static str,
    /// Its gripper.
    pub gripper: Gripper,
    /// Joint positions of its ready pose, radians.
    pub ready_rad: &'static [f64],
    /// The end effector's orientation with the gripper pointing down, base frame (the default
    /// orientation of targets).
    pub gripper_down_rpy: [f64; 3],
    /// How far from its base it reaches, metres (the vendor's figure).
    pub reach_m: f64,
    /// The box targets are clamped to, base frame: [min, max] corners, metres.
    pub workspace_m: [[f64; 3]; 2],
    /// How fast a target may move, m/s.
    pub max_target_speed_m_s: f64,
    /// Its camera on the wrist.
    pub wrist_camera: WristCamera,
}

impl Robot {
    /// Its number of arm joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The gripper pointing down.
    pub fn gripper_down(&self) -> UnitQuaternion<f64> {
        let [r, p, y] = self.gripper_down_rpy;
        UnitQuaternion::from_euler_angles(r, p, y)
    }

    /// The command gate's limits for this arm: its workspace box and target speed, absurd
    /// beyond well past its reach.
    pub fn gate_config(&self) -> GateConfig {
        let [min, max] = self.workspace_m;
        GateConfig {
            workspace_min_m: min,
            workspace_max_m: max,
            max_target_speed_m_s: self.max_target_speed_m_s,
            ..GateConfig::default()
        }
    }

    /// The robot named `name`, if arm-bridge knows it.
    pub fn named(name: &str) -> Option<&'static Robot> {
        ROBOTS.iter().copied().find(|r| r.name == name)
    }
}

/// Every robot arm-bridge knows.
pub const ROBOTS: &[&Robot] = &[&XARM7];

/// UFACTORY's xArm7 with its gripper, from gym-xarm's MuJoCo model (Apache-2.0; installed by
/// scripts/setup.sh): seven revolute joints, a parallel gripper on a four-bar linkage.
pub const XARM7: Robot = Robot {
    name: "xarm7",
    model: ModelFiles {
        dir: "assets/gym-xarm",
        top: &["shared.xml"],
        world: &["xarm.xml"],
        mesh_dir: "mesh",
        root_body: "link0",
        drop_equalities: true,
    },
    // Peak torques from the xArm7's datasheet, rounded, times 4: the model's armature (1 kg m^2
    // per joint) needs more than the real arm.
    joints: &[
        Joint {
            name: "joint1",
            motor: "motor1",
            torque_nm: 200.0,
        },
        Joint {
            name: "joint2",
            motor: "motor2",
            torque_nm: 200.0,
        },
        Joint {
            name: "joint3",
            motor: "motor3",
            torque_nm: 128.0,
        },
        Joint {
            name: "joint4",
            motor: "motor4",
            torque_nm: 128.0,
        },
        Joint {
            name: "joint5",
            motor: "motor5",
            torque_nm: 128.0,
        },
        Joint {
            name: "joint6",
            motor: "motor6",
            torque_nm: 80.0,
        },
        Joint {
            name: "joint7",
            motor: "motor7",
            torque_nm: 80.0,
        },
    ],
    ee_site: "grasp",
    gripper: Gripper {
        // as gym-xarm's own scenes close the four-bar linkage
        connects: &[
            Connect {
                body1: "left_inner_knuckle",
                body2: "left_finger",
                anchor_m: [0.0, 0.035, 0.042],
            },
            Connect {
                body1: "right_inner_knuckle",
                body2: "right_finger",
                anchor_m: [0.0, -0.035, 0.042],
            },
        ],
        coupled: &[("left_inner_knuckle_joint", "right_inner_knuckle_joint")],
        motors: &[
            GripperMotor {
                name: "gripper_left",
                joint: "left_inner_knuckle_joint",
                gear: 200.0,
            },
            GripperMotor {
                name: "gripper_right",
                joint: "right_inner_knuckle_joint",
                gear: 200.0,
            },
        ],
        drive_joint: "drive_joint",
        closed_rad: 0.85,
    },
    ready_rad: &[0.0, -0.2, 0.0, 0.9, 0.0, 1.1, 0.0],
    gripper_down_rpy: [std::f64::consts::PI, 0.0, 0.0],
    reach_m: 0.70,
    workspace_m: [[0.10, -0.60, -0.20], [0.75, 0.60, 0.60]],
    max_target_speed_m_s: 0.30,
    // on the gripper's side, looking along the fingers at the grasp point (a camera looks along
    // its -z; link7's +z points out of the gripper)
    wrist_camera: WristCamera {
        name: "wrist",
        body: "link7",
        pos_m: [0.075, 0.0, 0.02],
        xyaxes: [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        fovy_deg: 80.0,
    },
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_robot_fits_the_contract_and_its_ready_pose_names_every_joint() {
        for r in ROBOTS {
            assert!(r.dof() <= MAX_DOF, "{} has {} joints", r.name, r.dof());
            assert_eq!(r.ready_rad.len(), r.dof(), "{}", r.name);
            assert_eq!(Robot::named(r.name), Some(*r));
            let [min, max] = r.workspace_m;
            assert!((0..3).all(|i| min[i] < max[i]), "{}", r.name);
            assert!(r.gripper.closed_rad > 0.0 && !r.gripper.motors.is_empty());
        }
        assert_eq!(Robot::named("no-such-arm"), None);
    }
}
