//! The simulated arm: the MuJoCo scene of a robot's arms ([`scene`], [`model`]) and one vendor-like joint
//! controller per arm ([`crate::joint_controller`]), behind [`ArmBackend`]. [`SimArm::step`] is
//! one control period, read top to bottom: each arm's controller turns its setpoint into joint
//! commands (interpolation, inverse kinematics, speed and acceleration limits), then the physics
//! runs its fixed steps with the PD torques and the gripper motors.

pub mod decimate;
pub mod model;
pub mod render;
pub mod scene;

use crate::backend::{ArmBackend, BackendError, BackendState};
use crate::gate::{Setpoint, Target};
use crate::joint_controller::{ControllerConfig, JointController, Motion};
use crate::kinematics::DOF;
use crate::robot::Robot;
use model::{ArmKinematics, Sim, SimError};
use scene::SceneKind;
use shared_types::arm::{ArmStates, ObjectPose, MAX_JOINTS};

/// The simulation with its controllers.
pub struct SimArm {
    /// The physics.
    pub sim: Sim,
    /// One controller per arm.
    pub controllers: Vec<JointController>,
    gripper: Vec<f64>,
    steps_per_control: usize,
    renderer: Option<render::Renderer>,
    /// The scene's id, as its published states carry it ([`scene::scene_id`]).
    scene_id: u64,
}

impl SimArm {
    /// Loads `kind` with xArm7s ([`crate::robot::XARM7`]), controllers holding the ready pose.
    pub fn new(kind: SceneKind, config: ControllerConfig) -> Result<Self, SimError> {
        Self::with_robot(&crate::robot::XARM7, kind, config)
    }

    /// Loads `kind` with `robot`'s arms, controllers holding its ready pose.
    pub fn with_robot(
        robot: &'static Robot,
        kind: SceneKind,
        config: ControllerConfig,
    ) -> Result<Self, SimError> {
        // the joint gains scale with the joints' inertia
        let config = ControllerConfig {
            kp: config.kp * robot.gain_scale,
            kd: config.kd * robot.gain_scale,
            ..config
        };
        let sim = Sim::new(robot, kind)?;
        let controllers = (0..sim.arms.len())
            .map(|a| {
                let (position, rotation) = sim.ee_pose(a);
                JointController::new(config, sim.q(a), Target { position, rotation })
            })
            .collect();
        let steps = ((1.0 / config.control_hz) / sim.timestep()).round().max(1.0) as usize;
        let mut arm = Self {
            scene_id: scene::scene_id(robot, kind),
            gripper: vec![0.0; sim.arms.len()],
            sim,
            controllers,
            steps_per_control: steps,
            renderer: None,
        };
        if let Some(home) = robot.home_ee_m {
            // the end effector where the xArm7's ready pose has it (at the arm's scale)
            for a in 0..arm.sim.arms.len() {
                let p = if a == 0 {
                    home
                } else {
                    task_scenes::mirror_for_arm1(home)
                };
                let miss = arm.start_at(a, p.into());
                if miss > 0.005 {
                    return Err(SimError::Load(format!(
                        "{}: inverse kinematics left its home pose {:.0} mm away; its ready_rad needs mending",
                        robot.name,
                        miss * 1e3
                    )));
                }
            }
        }
        Ok(arm)
    }

    /// Snapshots the cameras rendered so far (0 without rendering).
    pub fn frames_rendered(&self) -> u64 {
        self.renderer.as_ref().map_or(0, |r| r.rendered())
    }

    /// CPU time spent rendering so far, seconds (0 without rendering).
    pub fn render_cpu_s(&self) -> f64 {
        self.renderer.as_ref().map_or(0.0, |r| r.cpu_s())
    }

    /// Renders the wrist and tripod cameras on a thread of this process and publishes them
    /// (the benchmarks; the pipeline renders in the render node).
    pub fn render_cameras(&mut self, config: render::RenderConfig) {
        render::limit_rasteriser_threads();
        self.renderer = Some(render::Renderer::spawn(self.sim.robot, self.sim.kind, config));
    }

    /// Puts arm `arm`'s end effector at `position` (base frame, gripper down) before anything
    /// runs: inverse kinematics from the ready pose, then the controller holds there. Returns
    /// how far from `position` the arm could be put, metres.
    pub fn start_at(&mut self, arm: usize, position: nalgebra::Vector3<f64>) -> f64 {
        let down = self.sim.robot.gripper_down();
        let q0 = self.sim.q(arm);
        let sol = crate::ik::solve(
            &mut ArmKinematics {
                sim: &mut self.sim,
                arm,
            },
            &q0,
            &position,
            &down,
            200,
        );
        let joints: Vec<[f64; DOF]> = (0..self.sim.arms.len())
            .map(|a| if a == arm { sol.q } else { self.sim.q(a) })
            .collect();
        let objects = self.sim.objects();
        // the grippers as they were commanded (open before anything ran)
        let gripper = self.gripper.clone();
        self.sim.restore(&joints, &objects, &gripper);
        let config = *self.controllers[arm].config();
        let (p, r) = self.sim.ee_pose(arm);
        self.controllers[arm] = JointController::new(
            config,
            self.sim.q(arm),
            Target {
                position: p,
                rotation: r,
            },
        );
        sol.position_error_m
    }

    /// Continues from a previous run's last published state: joints, gripper, objects; the
    /// controllers hold there and the grippers keep their state.
    pub fn restore(&mut self, state: &ArmStates) {
        let n = self.sim.robot.dof();
        let joints: Vec<[f64; DOF]> = state
            .active()
            .iter()
            .map(|a| std::array::from_fn(|j| if j < n { a.joint_pos_rad[j] } else { 0.0 }))
            .collect();
        let gripper: Vec<f64> = state.active().iter().map(|a| f64::from(a.gripper)).collect();
        self.sim.restore(&joints, state.objects(), &gripper);
        let config = *self.controllers[0].config();
        for (a, c) in self.controllers.iter_mut().enumerate() {
            let (position, rotation) = self.sim.ee_pose(a);
            *c = JointController::new(config, self.sim.q(a), Target { position, rotation });
        }
        for (g, a) in self.gripper.iter_mut().zip(state.active()) {
            *g = f64::from(a.gripper).clamp(0.0, 1.0);
        }
    }
}

impl SimArm {
    /// Sends arm `arm`'s joints to `q` (radians, joint order) and its gripper to `gripper`
    /// (0 open .. 1 closed): what position servos are told (`serve-so100`).
    pub fn set_joint_goal(&mut self, arm: usize, q: &[f64], gripper: f64) {
        let mut goal = self.sim.q(arm);
        for (g, v) in goal.iter_mut().zip(q) {
            *g = *v;
        }
        let (position, rotation) = self.sim.ee_pose(arm);
        self.controllers[arm].set_joint_goal(goal, Target { position, rotation });
        self.gripper[arm] = gripper.clamp(0.0, 1.0);
    }

    /// Sends arm `arm`'s gripper to `gripper` (0 open .. 1 closed), its motion unchanged.
    pub fn set_gripper(&mut self, arm: usize, gripper: f64) {
        self.gripper[arm] = gripper.clamp(0.0, 1.0);
    }

    /// Arm `arm`'s joint limits, radians (joint order).
    pub fn joint_limits(&self, arm: usize) -> [[f64; 2]; DOF] {
        self.sim.arms[arm].range
    }
}

impl ArmBackend for SimArm {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn arm_count(&self) -> usize {
        self.controllers.len()
    }

    fn set(&mut self, arm: usize, setpoint: Setpoint, gripper: f64) {
        let now = self.sim.time();
        self.controllers[arm].set(setpoint, now);
        self.gripper[arm] = gripper;
    }

    /// One control period.
    fn step(&mut self) -> Result<(), BackendError> {
        let now = self.sim.time();
        // 1. Each controller: interpolated setpoint -> inverse kinematics -> limited joint command.
        for (arm, c) in self.controllers.iter_mut().enumerate() {
            let (ee, _) = self.sim.ee_pose(arm);
            c.control(
                &mut ArmKinematics {
                    sim: &mut self.sim,
                    arm,
                },
                &ee,
                now,
            );
        }
        // 2. The physics at its fixed step, PD torques recomputed at every step.
        for _ in 0..self.steps_per_control {
            let torques: Vec<[f64; DOF]> = self
                .controllers
                .iter()
                .enumerate()
                .map(|(a, c)| c.torques(&self.sim.q(a), &self.sim.qd(a), &self.sim.bias(a)))
                .collect();
            self.sim.step(&torques, &self.gripper);
        }
        // 3. The robot-space cameras, now and then, off this thread.
        if let Some(r) = &mut self.renderer {
            r.offer(self.sim.data.qpos());
        }
        Ok(())
    }

    fn state(&self, arm: usize) -> BackendState {
        let (position, rotation) = self.sim.ee_pose(arm);
        // the arm's joints, then the gripper's drive joint
        let n = self.sim.robot.dof();
        let mut joints = [0.0; MAX_JOINTS];
        joints[..n].copy_from_slice(&self.sim.q(arm)[..n]);
        joints[n] = self.sim.robot.gripper.drive_position(self.sim.gripper(arm));
        let c = &self.controllers[arm];
        BackendState {
            ee: Target { position, rotation },
            joints,
            joint_count: n + 1,
            gripper: self.sim.gripper(arm),
            unreachable: c.motion() == Motion::Unreachable,
            tracking_error_m: c.tracking_error_m(),
            error_code: 0,
            warning_code: 0,
        }
    }

    fn time(&self) -> f64 {
        self.sim.time()
    }

    fn period(&self) -> f64 {
        self.steps_per_control as f64 * self.sim.timestep()
    }

    fn objects(&self) -> Vec<ObjectPose> {
        self.sim.objects()
    }

    fn scene(&self) -> Option<(u64, &[f64])> {
        Some((self.scene_id, self.sim.data.qpos()))
    }
}
