//! The MuJoCo simulation of one or two arms of a robot ([`Robot`]), and what the controller needs from it: joint
//! states, the grasp site's pose and Jacobian ([`ArmKinematics`]), gravity and Coriolis
//! torques, motor torques, the task's objects.

use super::scene::{self, ArmPlacement, SceneKind};
use crate::kinematics::{IkWeights, Jacobian, Kinematics, DOF};
use crate::robot::Robot;
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use shared_types::arm::ObjectPose;

/// Physics steps a restored simulation settles for once its objects are let go.
pub const SETTLE_STEPS: usize = 100;

/// The longest a restored gripper takes to close onto the objects held where they were,
/// simulated seconds (it closes fully in about 0.5 s).
pub const GRIP_RESTORE_S: f64 = 1.0;

/// The simulation could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scene could not be built.
    #[error(transparent)]
    Scene(#[from] scene::SceneError),
    /// MuJoCo refused the model.
    #[error("MuJoCo could not load the scene: {0}")]
    Load(String),
    /// A name the controller needs is not in the model.
    #[error("the scene has no {kind} named {name}")]
    MissingName {
        /// Object kind.
        kind: &'static str,
        /// Name.
        name: String,
    },
}

/// Indices of one arm's parts in the model.
#[derive(Debug, Clone)]
pub struct ArmIndex {
    /// Where the arm stands.
    pub placement: ArmPlacement,
    /// Its number of arm joints (the arrays below hold [`DOF`] entries; those past it are
    /// unused, their limits [0, 0]).
    pub joints: usize,
    /// qpos address of each joint.
    pub qpos: [usize; DOF],
    /// dof address of each joint.
    pub dof: [usize; DOF],
    /// Joint limits.
    pub range: [[f64; 2]; DOF],
    /// Motor of each joint.
    pub motor: [usize; DOF],
    /// Torque limit of each motor.
    pub torque: [f64; DOF],
    /// The gripper's motors.
    pub gripper: Vec<usize>,
    /// qpos address of the gripper's drive joint (the robot's `open_pos` .. `closed_pos`).
    pub gripper_qpos: usize,
    /// The grasp site (between the fingers).
    pub site: usize,
}

/// The simulation.
pub struct Sim {
    /// The model and its state.
    pub data: MjData<Box<MjModel>>,
    /// A second state for inverse kinematics (never stepped).
    pub scratch: MjData<Box<MjModel>>,
    /// The arms.
    pub arms: Vec<ArmIndex>,
    /// The task's objects (the cube first), in the scene's order.
    pub objects: Vec<ObjectJoint>,
    /// The scene (a renderer loads its own, coarser copy of it).
    pub kind: SceneKind,
    /// The arms' robot.
    pub robot: &'static Robot,
}

/// How a task's object moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectJoint {
    /// Freely (a free joint): its qpos address.
    Free {
        /// Address of its 7 qpos values.
        qpos: usize,
        /// Address of its 6 dof (velocity) values.
        dof: usize,
    },
    /// Along a slide (a drawer on a prismatic joint, its body not rotated).
    Slide {
        /// Address of its qpos value.
        qpos: usize,
        /// Address of its dof value.
        dof: usize,
        /// Its body.
        body: usize,
        /// The body's world position at the joint's zero.
        origin: Vector3<f64>,
        /// The slide's direction, world frame.
        axis: Vector3<f64>,
    },
}

fn id(model: &MjModel, kind: MjtObjBase, kind_name: &'static str, name: &str) -> Result<usize, SimError> {
    model.name_to_id(kind, name).ok_or_else(|| SimError::MissingName {
        kind: kind_name,
        name: name.to_owned(),
    })
}

impl Sim {
    /// Builds and loads a scene of `robot`'s arms, arms at its ready pose.
    pub fn new(robot: &'static Robot, kind: SceneKind) -> Result<Self, SimError> {
        if robot.dof() > DOF {
            return Err(SimError::Load(format!(
                "{} has {} joints; the arm state carries at most {DOF}",
                robot.name,
                robot.dof()
            )));
        }
        let (model, placements) = scene::build(robot, kind)?;
        let model = Box::new(model);
        let mut arms = Vec::new();
        for p in placements {
            let n = &p.prefix;
            let mut qpos = [0; DOF];
            let mut dof = [0; DOF];
            let mut range = [[0.0; 2]; DOF];
            let mut motor = [0; DOF];
            let mut torque = [0.0; DOF];
            for (j, joint) in robot.joints.iter().enumerate() {
                let jid = id(
                    &model,
                    MjtObjBase::mjOBJ_JOINT,
                    "joint",
                    &format!("{n}{}", joint.name),
                )?;
                qpos[j] = model.jnt_qposadr()[jid] as usize;
                dof[j] = model.jnt_dofadr()[jid] as usize;
                range[j] = model.jnt_range()[jid];
                motor[j] = id(
                    &model,
                    MjtObjBase::mjOBJ_ACTUATOR,
                    "motor",
                    &format!("{n}{}", joint.motor),
                )?;
                torque[j] = joint.torque_nm;
            }
            let gripper = robot
                .gripper
                .motors
                .iter()
                .map(|m| {
                    id(
                        &model,
                        MjtObjBase::mjOBJ_ACTUATOR,
                        "motor",
                        &format!("{n}{}", m.name),
                    )
                })
                .collect::<Result<Vec<_>, _>>()?;
            let drive = id(
                &model,
                MjtObjBase::mjOBJ_JOINT,
                "joint",
                &format!("{n}{}", robot.gripper.drive_joint),
            )?;
            let site = id(
                &model,
                MjtObjBase::mjOBJ_SITE,
                "site",
                &format!("{n}{}", robot.ee_site),
            )?;
            arms.push(ArmIndex {
                placement: p,
                joints: robot.dof(),
                qpos,
                dof,
                range,
                motor,
                torque,
                gripper,
                gripper_qpos: model.jnt_qposadr()[drive] as usize,
                site,
            });
        }
        let joints: Vec<usize> = scene::object_joints(kind)
            .iter()
            .filter_map(|name| model.name_to_id(MjtObjBase::mjOBJ_JOINT, name))
            .collect();
        let scratch = MjData::new(Box::new((*model).clone()));
        let mut data = MjData::new(model);
        for arm in &arms {
            for (j, q) in robot.ready_rad.iter().enumerate() {
                data.qpos_mut()[arm.qpos[j]] = *q;
            }
        }
        data.forward();
        let model = data.model();
        let objects = joints
            .iter()
            .map(|&j| {
                let qpos = model.jnt_qposadr()[j] as usize;
                if model.jnt_type()[j] == MjtJoint::mjJNT_SLIDE {
                    let body = model.jnt_bodyid()[j] as usize;
                    ObjectJoint::Slide {
                        qpos,
                        dof: model.jnt_dofadr()[j] as usize,
                        body,
                        origin: Vector3::from(data.xpos()[body]),
                        axis: Vector3::from(model.jnt_axis()[j]),
                    }
                } else {
                    ObjectJoint::Free {
                        qpos,
                        dof: model.jnt_dofadr()[j] as usize,
                    }
                }
            })
            .collect();
        Ok(Self {
            data,
            scratch,
            arms,
            objects,
            kind,
            robot,
        })
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Physics step, seconds.
    pub fn timestep(&self) -> f64 {
        self.data.model().opt().timestep
    }

    /// One arm's joint positions.
    pub fn q(&self, arm: usize) -> [f64; DOF] {
        let a = &self.arms[arm];
        std::array::from_fn(|j| {
            if j < a.joints {
                self.data.qpos()[a.qpos[j]]
            } else {
                0.0
            }
        })
    }

    /// One arm's joint velocities.
    pub fn qd(&self, arm: usize) -> [f64; DOF] {
        let a = &self.arms[arm];
        std::array::from_fn(|j| {
            if j < a.joints {
                self.data.qvel()[a.dof[j]]
            } else {
                0.0
            }
        })
    }

    /// The grasp site's pose in the arm's base frame.
    pub fn ee_pose(&self, arm: usize) -> (Vector3<f64>, UnitQuaternion<f64>) {
        site_pose(&self.data, &self.arms[arm])
    }

    /// Gripper opening, 0 open .. 1 closed.
    pub fn gripper(&self, arm: usize) -> f64 {
        self.robot
            .gripper
            .closure(self.data.qpos()[self.arms[arm].gripper_qpos])
    }

    /// Applies joint torques (clamped to the motors' limits) and the gripper command (its
    /// target opening, 0 open .. 1 closed: the gripper's motors push toward it at full force
    /// until they are within a few percent, as a position-controlled gripper does), then steps.
    pub fn step(&mut self, torques: &[[f64; DOF]], gripper: &[f64]) {
        const GRIPPER_GAIN: f64 = 10.0;
        let measured: Vec<f64> = (0..self.arms.len()).map(|a| self.gripper(a)).collect();
        for (a, arm) in self.arms.iter().enumerate() {
            for (j, torque) in torques[a].iter().enumerate().take(arm.joints) {
                let t = torque.clamp(-arm.torque[j], arm.torque[j]);
                self.data.ctrl_mut()[arm.motor[j]] = if t.is_finite() { t } else { 0.0 };
            }
            let g = (GRIPPER_GAIN * (gripper[a] - measured[a])).clamp(-1.0, 1.0);
            let g = if g.is_finite() { g } else { 0.0 };
            for &motor in &arm.gripper {
                self.data.ctrl_mut()[motor] = g;
            }
        }
        self.data.step();
    }

    /// Gravity, Coriolis and centrifugal torques on an arm's joints (to compensate).
    pub fn bias(&self, arm: usize) -> [f64; DOF] {
        let a = &self.arms[arm];
        std::array::from_fn(|j| {
            if j < a.joints {
                self.data.qfrc_bias()[a.dof[j]]
            } else {
                0.0
            }
        })
    }

    /// The cube's position in the world (single-arm scene).
    pub fn cube(&self) -> Option<Vector3<f64>> {
        self.object_world(0).map(|(p, _)| p)
    }

    /// Object `i`'s pose in the world.
    pub fn object_world(&self, i: usize) -> Option<(Vector3<f64>, [f64; 4])> {
        match *self.objects.get(i)? {
            ObjectJoint::Free { qpos: a, .. } => {
                let q = self.data.qpos();
                Some((
                    Vector3::new(q[a], q[a + 1], q[a + 2]),
                    [q[a + 3], q[a + 4], q[a + 5], q[a + 6]],
                ))
            }
            ObjectJoint::Slide {
                qpos, origin, axis, ..
            } => Some((origin + axis * self.data.qpos()[qpos], [1.0, 0.0, 0.0, 0.0])),
        }
    }

    /// The objects in arm 0's base frame.
    pub fn objects(&self) -> Vec<ObjectPose> {
        let base = Vector3::from(self.arms[0].placement.base);
        let yaw = base_rotation(&self.arms[0]).inverse();
        (0..self.objects.len())
            .filter_map(|i| self.object_world(i))
            .map(|(p, wxyz)| {
                // MuJoCo keeps a free joint's quaternion normalised
                let q = yaw * shared_types::geometry::rotation(wxyz).unwrap_or_default();
                ObjectPose {
                    pos_m: (yaw * (p - base)).into(),
                    quat_wxyz: shared_types::geometry::wxyz(&q),
                }
            })
            .collect()
    }

    /// Puts the arms and objects where a previous run left them (its last published state):
    /// joint positions, the objects' poses, the gripper closed as far as it was.
    ///
    /// The state carries the gripper's drive joint but not its linkage, and a gripper that
    /// holds an object has its linkage bent by it: the closure cannot be set, only redone.
    /// So the gripper starts open, the objects are put where they were and held there while
    /// the gripper closes onto them (for at most [`GRIP_RESTORE_S`], until it stops), then
    /// they are let go and everything settles for [`SETTLE_STEPS`] physics steps. The arms are
    /// held at their joints throughout, velocities zero.
    pub fn restore(&mut self, joints: &[[f64; DOF]], objects: &[ObjectPose], gripper: &[f64]) {
        // the steps below set the scene up: they take no time of the run's
        let t0 = self.data.time();
        let held: Vec<[f64; DOF]> = self
            .arms
            .iter()
            .zip(joints)
            .map(|(arm, q)| std::array::from_fn(|j| q[j].clamp(arm.range[j][0], arm.range[j][1])))
            .collect();
        for arm in &self.arms {
            self.data.qpos_mut()[arm.gripper_qpos] = self.robot.gripper.open_pos;
        }
        self.hold_arms(&held);
        let poses = self.object_qpos(objects);
        self.hold_objects(&poses);
        self.data.forward();
        let no_torque = vec![[0.0; DOF]; self.arms.len()];
        // the gripper closes onto the held objects, as far as it was closed
        let closing_steps = (GRIP_RESTORE_S / self.timestep()).ceil() as usize;
        for i in 0..closing_steps {
            let before: Vec<f64> = (0..self.arms.len()).map(|a| self.gripper(a)).collect();
            self.step(&no_torque, gripper);
            self.hold_arms(&held);
            self.hold_objects(&poses);
            let stopped = (0..self.arms.len()).all(|a| (self.gripper(a) - before[a]).abs() < 1e-5);
            if stopped && i * 10 > closing_steps {
                break;
            }
        }
        for _ in 0..SETTLE_STEPS {
            self.step(&no_torque, gripper);
            self.hold_arms(&held);
        }
        self.data.set_time(t0);
        self.data.forward();
    }

    /// The qpos value(s) of each object at its published pose.
    fn object_qpos(&self, objects: &[ObjectPose]) -> Vec<(ObjectJoint, [f64; 7])> {
        let base = Vector3::from(self.arms[0].placement.base);
        let yaw = base_rotation(&self.arms[0]);
        self.objects
            .iter()
            .zip(objects)
            .map(|(joint, o)| {
                let p = yaw * Vector3::from(o.pos_m) + base;
                let q = match *joint {
                    ObjectJoint::Free { .. } => {
                        let q = yaw * shared_types::geometry::rotation(o.quat_wxyz).unwrap_or_default();
                        let [w, x, y, z] = shared_types::geometry::wxyz(&q);
                        [p.x, p.y, p.z, w, x, y, z]
                    }
                    ObjectJoint::Slide { origin, axis, .. } => {
                        [(p - origin).dot(&axis), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
                    }
                };
                (*joint, q)
            })
            .collect()
    }

    /// Puts the objects at `poses`, at rest.
    fn hold_objects(&mut self, poses: &[(ObjectJoint, [f64; 7])]) {
        for (joint, q) in poses {
            match *joint {
                ObjectJoint::Free { qpos, dof } => {
                    self.data.qpos_mut()[qpos..qpos + 7].copy_from_slice(q);
                    self.data.qvel_mut()[dof..dof + 6]
                        .iter_mut()
                        .for_each(|v| *v = 0.0);
                }
                ObjectJoint::Slide { qpos, dof, .. } => {
                    self.data.qpos_mut()[qpos] = q[0];
                    self.data.qvel_mut()[dof] = 0.0;
                }
            }
        }
    }

    /// Puts each arm's joints at `held`, at rest.
    fn hold_arms(&mut self, held: &[[f64; DOF]]) {
        for (arm, q) in self.arms.iter().zip(held) {
            let n = arm.joints;
            for ((qpos, dof), qj) in arm.qpos[..n].iter().zip(&arm.dof[..n]).zip(q) {
                self.data.qpos_mut()[*qpos] = *qj;
                self.data.qvel_mut()[*dof] = 0.0;
            }
        }
    }

    /// Forward kinematics of an arm at `q` (other joints as they are now): the grasp site's pose
    /// in the base frame and its 6 x 7 Jacobian (linear rows first), in the base frame.
    pub fn kinematics(
        &mut self,
        arm: usize,
        q: &[f64; DOF],
    ) -> (Vector3<f64>, UnitQuaternion<f64>, Jacobian) {
        let a = self.arms[arm].clone();
        let nq = self.data.qpos().len();
        for i in 0..nq {
            let v = self.data.qpos()[i];
            self.scratch.qpos_mut()[i] = v;
        }
        for (adr, qj) in a.qpos[..a.joints].iter().zip(q) {
            self.scratch.qpos_mut()[*adr] = *qj;
        }
        self.scratch.forward_kinematics();
        self.scratch.com_pos();
        let (p, r) = site_pose(&self.scratch, &a);
        let (jp, jr) = self.scratch.jac_site(true, true, a.site);
        let nv = jp.len() / 3;
        let base_r = base_rotation(&a).inverse();
        let mut jac = Jacobian::zeros();
        for j in 0..a.joints {
            let col = a.dof[j];
            let lin = base_r * Vector3::new(jp[col], jp[nv + col], jp[2 * nv + col]);
            let ang = base_r * Vector3::new(jr[col], jr[nv + col], jr[2 * nv + col]);
            for k in 0..3 {
                jac[(k, j)] = lin[k];
                jac[(k + 3, j)] = ang[k];
            }
        }
        (p, r, jac)
    }
}

/// One arm of the simulation as [`Kinematics`] (for inverse kinematics, on a scratch copy of
/// the state that is never stepped).
pub struct ArmKinematics<'a> {
    /// The simulation.
    pub sim: &'a mut Sim,
    /// Which arm.
    pub arm: usize,
}

impl Kinematics for ArmKinematics<'_> {
    fn joint_limits(&self) -> [[f64; 2]; DOF] {
        self.sim.arms[self.arm].range
    }

    fn weights(&self) -> IkWeights {
        ik_weights(self.sim.robot)
    }

    fn forward(&mut self, q: &[f64; DOF]) -> (Vector3<f64>, UnitQuaternion<f64>, Jacobian) {
        self.sim.kinematics(self.arm, q)
    }
}

/// How inverse kinematics weighs `robot`'s pose: a 7-joint arm keeps its ready pose in its
/// null space; a 6-joint arm solves the full pose; an arm of fewer joints solves the position,
/// then the approach direction, and gives up the roll first.
pub fn ik_weights(robot: &Robot) -> IkWeights {
    let full = IkWeights::default();
    match robot.dof() {
        7.. => IkWeights {
            posture: Some((robot.ready_q(), 0.01)),
            ..full
        },
        6 => full,
        // the position first: what orientation five joints cannot have must not pull it
        _ => IkWeights {
            tilt: 0.1,
            roll: 0.02,
            posture: None,
        },
    }
}

fn base_rotation(a: &ArmIndex) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a.placement.yaw_deg.to_radians())
}

fn site_pose(data: &MjData<Box<MjModel>>, a: &ArmIndex) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let p = data.site_xpos()[a.site];
    let m = data.site_xmat()[a.site];
    let base = Vector3::from(a.placement.base);
    let base_r = base_rotation(a).inverse();
    let rot = Matrix3::new(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
    let world = UnitQuaternion::from_matrix(&rot);
    (base_r * (Vector3::from(p) - base), base_r * world)
}
