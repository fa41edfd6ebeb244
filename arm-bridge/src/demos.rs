//! Headless runs of the simulated arm: go to a pose, a scripted pick-and-place, a benchmark.

use crate::backend::ArmBackend;
use crate::bridge::Bridge;
use crate::joint_controller::ControllerConfig;
use crate::robot::Robot;
use crate::sim::model::SimError;
use crate::sim::scene::SceneKind;
use crate::sim::SimArm;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use shared_types::arm::ArmStatus;
use shared_types::command::{ArmCommand, CommandMode};
use task_scenes::{Progress, Task, ARM1_BASE_M, CARRY, DRAWER, INSERTION_DEPTH_M, TABLE_TOP_Z_M};

/// The gripper pointing down, x forward (the default orientation of targets; the same for
/// every arm, whose grasp sites share one convention).
pub fn down() -> UnitQuaternion<f64> {
    crate::robot::XARM7.gripper_down()
}

/// A tracking command for `p` in the base frame.
pub fn track(p: Vector3<f64>, r: UnitQuaternion<f64>, gripper: f64) -> ArmCommand {
    let mut command = ArmCommand {
        mode: CommandMode::Track as u8,
        gripper: gripper as f32,
        ..ArmCommand::HOLD
    };
    command.set_target(&nalgebra::Isometry3::from_parts(p.into(), r));
    command
}

/// What `goto` reports.
#[derive(Debug, Clone, Serialize)]
pub struct GotoResult {
    /// Settled (within 5 mm; a Franka within 2 mm) before the timeout.
    pub reached: bool,
    /// End-effector position, base frame.
    pub ee_pos: [f64; 3],
    /// Distance to the target, metres.
    pub pos_error_m: f64,
    /// Simulated seconds until settled (or the timeout).
    pub time_s: f64,
    /// The controller's status at the end.
    pub status: ArmStatus,
}

/// The simulated arm behind its gates, as the node drives it.
pub fn sim_bridge(
    robot: &'static Robot,
    kind: SceneKind,
    config: ControllerConfig,
) -> Result<Bridge<SimArm>, SimError> {
    Ok(Bridge::new(
        SimArm::with_robot(robot, kind, config)?,
        robot.sim_gate_config(),
    ))
}

/// Drives arm 0 of `arm` to (`p`, `r`) with a command every control period (as a 100 Hz
/// streaming client would) until it has stayed within 5 mm for 0.1 s, or `timeout_s`.
pub fn goto<B: crate::backend::ArmBackend>(
    arm: &mut Bridge<B>,
    p: Vector3<f64>,
    r: UnitQuaternion<f64>,
    gripper: f64,
    timeout_s: f64,
) -> GotoResult {
    goto_within(arm, p, r, gripper, timeout_s, 0.005)
}

/// [`goto`], settled once within `tolerance_m` of the target for 0.1 s.
pub fn goto_within<B: crate::backend::ArmBackend>(
    arm: &mut Bridge<B>,
    p: Vector3<f64>,
    r: UnitQuaternion<f64>,
    gripper: f64,
    timeout_s: f64,
    tolerance_m: f64,
) -> GotoResult {
    let start = arm.backend.time();
    let mut settled_since = None;
    let cmd = track(p, r, gripper);
    loop {
        let _ = arm.command(0, &cmd, 1);
        let _ = arm.step();
        let ee = arm.ee(0).position;
        let err = (ee - p).norm();
        let now = arm.backend.time();
        if err < tolerance_m {
            let since = *settled_since.get_or_insert(now);
            if now - since >= 0.1 {
                return GotoResult {
                    reached: true,
                    ee_pos: ee.into(),
                    pos_error_m: err,
                    time_s: since - start,
                    status: arm.status(0),
                };
            }
        } else {
            settled_since = None;
        }
        if now - start >= timeout_s {
            return GotoResult {
                reached: false,
                ee_pos: ee.into(),
                pos_error_m: err,
                time_s: now - start,
                status: arm.status(0),
            };
        }
    }
}

/// What `pick-demo` reports.
#[derive(Debug, Clone, Serialize)]
pub struct PickResult {
    /// How far the cube was lifted off the table, metres.
    pub lifted_m: f64,
    /// How long it stayed lifted by at least 5 cm, seconds.
    pub held_s: f64,
    /// Lifted at least 5 cm and held for 2 s.
    pub success: bool,
}

/// A scripted pick: above the cube, down, close, lift 12 cm, hold 2.5 s. Only contact physics
/// holds the cube.
pub fn pick_demo(robot: &'static Robot, config: ControllerConfig) -> Result<PickResult, SimError> {
    let mut arm = sim_bridge(robot, SceneKind::Single, config)?;
    let (cube0, lift_to) = grasp_and_lift(&mut arm, 0.12);
    let r = down();
    let (mut lifted, mut held) = (0.0f64, 0.0);
    let t = arm.backend.time();
    while arm.backend.time() - t < 2.5 {
        let _ = arm.command(0, &track(lift_to, r, 1.0), 1);
        let _ = arm.step();
        let z = arm.backend.sim.cube().expect("cube").z - cube0.z;
        lifted = lifted.max(z);
        if z >= 0.05 {
            held += arm.backend.period();
        }
    }
    Ok(PickResult {
        lifted_m: lifted,
        held_s: held,
        success: lifted >= 0.05 && held >= 2.0,
    })
}

/// In the one-cube scene, lets the cube settle, grasps it from above and lifts the gripper to
/// `lift_m` above where the cube rested. Returns the cube's resting position (world frame)
/// and the lifted gripper target (base frame).
pub fn grasp_and_lift(arm: &mut Bridge<SimArm>, lift_m: f64) -> (Vector3<f64>, Vector3<f64>) {
    let base = Vector3::from(arm.backend.sim.arms[0].placement.base);
    // Let the cube settle on the table first.
    let here = arm.ee(0);
    let t = arm.backend.time();
    while arm.backend.time() - t < 0.3 {
        let _ = arm.command(0, &track(here.position, here.rotation, 0.0), 1);
        let _ = arm.step();
    }
    let cube0 = arm.backend.sim.cube().expect("single scene has a cube");
    let cube = cube0 - base;
    let above = cube + Vector3::new(0.0, 0.0, 0.12);
    let grasp = cube + Vector3::new(0.0, 0.0, -0.01); // finger pads straddle the cube's middle
    let r = down();
    goto(arm, above, r, 0.0, 3.0);
    goto(arm, grasp, r, 0.0, 3.0);
    let t = arm.backend.time();
    while arm.backend.time() - t < 0.8 {
        let _ = arm.command(0, &track(grasp, r, 1.0), 1);
        let _ = arm.step();
    }
    let lift_to = cube + Vector3::new(0.0, 0.0, lift_m);
    goto(arm, lift_to, r, 1.0, 3.0);
    (cube0, lift_to)
}

/// Holds arm 0 at `p` (gripper down), gripper `g`, for `secs` simulated seconds.
fn hold(arm: &mut Bridge<SimArm>, p: Vector3<f64>, g: f64, secs: f64) {
    let t = arm.backend.time();
    let cmd = track(p, down(), g);
    while arm.backend.time() - t < secs {
        let _ = arm.command(0, &cmd, 1);
        let _ = arm.step();
    }
}

/// What `task-demo` reports.
#[derive(Debug, Clone, Serialize)]
pub struct TaskDemoResult {
    /// The task.
    pub task: Task,
    /// Its progress at the end, judged from the simulation's object poses.
    pub progress: Progress,
    /// Simulated seconds the moves took.
    pub time_s: f64,
    /// Dual arm: the highest the container rose above where it started, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lifted_m: Option<f64>,
    /// Dual arm: its largest tilt on the way, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_tilt_deg: Option<f64>,
}

/// Solves `task` with scripted moves: for each object, above it, down, close, up, over its
/// target, down, open, up. Only contact physics carries the objects.
pub fn task_demo(
    robot: &'static Robot,
    task: Task,
    config: ControllerConfig,
) -> Result<TaskDemoResult, SimError> {
    match task {
        Task::DualArm => return dual_arm_demo(robot, config),
        Task::Drawer => return drawer_demo(robot, config),
        _ => {}
    }
    let mut arm = sim_bridge(robot, SceneKind::for_task(task), config)?;
    let r = down();
    let here = arm.ee(0).position;
    hold(&mut arm, here, 0.0, 0.3); // the objects settle
    let start = arm.backend.time();
    let carry_z = TABLE_TOP_Z_M + 0.17;
    for (i, o) in task.objects().iter().enumerate() {
        let now = Vector3::from(arm.backend.sim.objects()[i].pos_m);
        let grasp = now + Vector3::new(0.0, 0.0, o.grasp_offset_m());
        let above = Vector3::new(grasp.x, grasp.y, carry_z);
        goto(&mut arm, above, r, 0.0, 4.0);
        goto(&mut arm, grasp, r, 0.0, 3.0);
        hold(&mut arm, grasp, 1.0, 0.8);
        goto(&mut arm, above, r, 1.0, 3.0);
        // Where the object must end; the grasp point keeps its offset in the gripper.
        let held = Vector3::from(arm.backend.sim.objects()[i].pos_m);
        let offset = arm.ee(0).position - held;
        let end = match task.hole() {
            Some(h) => Vector3::new(
                h.center_xy_m[0],
                h.center_xy_m[1],
                h.top_z_m() - INSERTION_DEPTH_M - 0.005 + o.shape.half_height_m(),
            ),
            None => Vector3::from(o.target_m()) + Vector3::new(0.0, 0.0, 0.003),
        };
        let over = Vector3::new(end.x + offset.x, end.y + offset.y, carry_z);
        goto(&mut arm, over, r, 1.0, 4.0);
        if task.hole().is_some() {
            // Line up just above the socket, then correct for where the peg really hangs.
            let above_hole = end + offset + Vector3::new(0.0, 0.0, o.shape.half_height_m() + 0.01);
            goto(&mut arm, above_hole, r, 1.0, 3.0);
            let peg = Vector3::from(arm.backend.sim.objects()[i].pos_m);
            let fix = Vector3::new(end.x - peg.x, end.y - peg.y, 0.0);
            goto(&mut arm, above_hole + fix, r, 1.0, 2.0);
            goto(&mut arm, end + offset + fix, r, 1.0, 3.0);
        } else {
            goto(&mut arm, end + offset, r, 1.0, 3.0);
        }
        let placed = arm.ee(0).position;
        hold(&mut arm, placed, 0.0, 0.8);
        goto(&mut arm, Vector3::new(placed.x, placed.y, carry_z), r, 0.0, 3.0);
    }
    let end = arm.ee(0).position;
    hold(&mut arm, end, 0.0, 0.5);
    let progress = task.progress(&arm.backend.sim.objects());
    Ok(TaskDemoResult {
        task,
        progress,
        time_s: arm.backend.time() - start,
        lifted_m: None,
        peak_tilt_deg: None,
    })
}

/// The container's highest rise and largest tilt so far.
#[derive(Default)]
struct Watch {
    start_z: Option<f64>,
    lifted_m: f64,
    tilt_deg: f64,
}

impl Watch {
    fn see(&mut self, arm: &Bridge<SimArm>) {
        let objects = arm.backend.sim.objects();
        let Some(c) = objects.first() else { return };
        let z0 = *self.start_z.get_or_insert(c.pos_m[2]);
        self.lifted_m = self.lifted_m.max(c.pos_m[2] - z0);
        let p = Task::DualArm.progress(&objects);
        self.tilt_deg = self.tilt_deg.max(p.tilt_deg.unwrap_or(0.0));
    }
}

/// Both arms along straight lines from where they are to `to` (each in its own base frame),
/// together, at most `speed` m/s, then held there for `settle_s`; gripper `g`.
fn move_both(
    arm: &mut Bridge<SimArm>,
    watch: &mut Watch,
    to: [Vector3<f64>; 2],
    g: f64,
    speed: f64,
    settle_s: f64,
) {
    let r = down();
    let from = [arm.ee(0).position, arm.ee(1).position];
    let longest = (0..2).map(|i| (to[i] - from[i]).norm()).fold(0.0, f64::max);
    let duration = longest / speed;
    let t0 = arm.backend.time();
    loop {
        let s = ((arm.backend.time() - t0) / duration.max(1e-9)).min(1.0);
        for i in 0..2 {
            let _ = arm.command(i, &track(from[i] + (to[i] - from[i]) * s, r, g), 1);
        }
        let _ = arm.step();
        watch.see(arm);
        if arm.backend.time() - t0 >= duration + settle_s {
            break;
        }
    }
}

/// The dual-arm task with scripted moves: each arm over its handle, down, both close, lift,
/// carry across the gap together, set down on the second table, open, up.
fn dual_arm_demo(robot: &'static Robot, config: ControllerConfig) -> Result<TaskDemoResult, SimError> {
    let mut arm = sim_bridge(robot, SceneKind::Dual, config)?;
    let here = [arm.ee(0).position, arm.ee(1).position];
    let mut w = Watch::default();
    move_both(&mut arm, &mut Watch::default(), here, 0.0, 1.0, 0.3); // the container settles
    let start = arm.backend.time();
    let container = Vector3::from(arm.backend.sim.objects()[0].pos_m);
    // Arm i's handle in its own base frame, and where its end effector grasps it.
    let grasp: [Vector3<f64>; 2] = std::array::from_fn(|i| {
        let base = if i == 0 {
            Vector3::zeros()
        } else {
            Vector3::from(ARM1_BASE_M)
        };
        container + Vector3::from(CARRY.handle_offset_m(i)) - base + Vector3::new(0.0, 0.0, 0.005)
    });
    let up = |p: [Vector3<f64>; 2], dz: f64| p.map(|v| v + Vector3::new(0.0, 0.0, dz));
    move_both(&mut arm, &mut w, up(grasp, 0.08), 0.0, 0.3, 0.3);
    move_both(&mut arm, &mut w, grasp, 0.0, 0.1, 0.3);
    move_both(&mut arm, &mut w, grasp, 1.0, 1.0, 0.8);
    let lift = 0.03 + CARRY.table_b_rise_m + 0.02;
    move_both(&mut arm, &mut w, up(grasp, lift), 1.0, 0.05, 0.3);
    let o = Task::DualArm.objects()[0];
    let dx = Vector3::new(o.target_m()[0] - o.start_m()[0], 0.0, 0.0);
    let over = up(grasp, lift).map(|v| v + dx);
    move_both(&mut arm, &mut w, over, 1.0, 0.08, 0.3);
    let set = up(over, CARRY.table_b_rise_m - lift + 0.003);
    move_both(&mut arm, &mut w, set, 1.0, 0.03, 0.3);
    move_both(&mut arm, &mut w, set, 0.0, 1.0, 0.8);
    move_both(&mut arm, &mut w, up(set, 0.08), 0.0, 0.2, 0.5);
    let progress = Task::DualArm.progress(&arm.backend.sim.objects());
    Ok(TaskDemoResult {
        task: Task::DualArm,
        progress,
        time_s: arm.backend.time() - start,
        lifted_m: Some(w.lifted_m),
        peak_tilt_deg: Some(w.tilt_deg),
    })
}

/// The drawer task with scripted moves: grasp the handle, pull the drawer open, let go; the
/// cube into the tray; the handle again, push the drawer shut.
fn drawer_demo(robot: &'static Robot, config: ControllerConfig) -> Result<TaskDemoResult, SimError> {
    let mut arm = sim_bridge(robot, SceneKind::Task(Task::Drawer), config)?;
    let r = down();
    let here = arm.ee(0).position;
    hold(&mut arm, here, 0.0, 0.3);
    let start = arm.backend.time();
    let object = |arm: &Bridge<SimArm>, i: usize| Vector3::from(arm.backend.sim.objects()[i].pos_m);
    let up = Vector3::new(0.0, 0.0, 0.08);
    let handle_grasp = Vector3::new(0.0, 0.0, Task::Drawer.objects()[1].grasp_offset_m());
    // Pull it open (a little past open: the slide's friction and damping hold it there).
    let h = object(&arm, 1) + handle_grasp;
    goto(&mut arm, h + up, r, 0.0, 4.0);
    goto(&mut arm, h, r, 0.0, 3.0);
    hold(&mut arm, h, 1.0, 0.8);
    goto(
        &mut arm,
        h - Vector3::new(DRAWER.open_m + 0.015, 0.0, 0.0),
        r,
        1.0,
        4.0,
    );
    let pulled = arm.ee(0).position;
    hold(&mut arm, pulled, 0.0, 0.8);
    goto(&mut arm, pulled + up, r, 0.0, 3.0);
    // The cube into the tray.
    let cube = Task::Drawer.objects()[0];
    let c = object(&arm, 0) + Vector3::new(0.0, 0.0, cube.grasp_offset_m());
    let carry_z = TABLE_TOP_Z_M + 0.17;
    goto(&mut arm, Vector3::new(c.x, c.y, carry_z), r, 0.0, 4.0);
    goto(&mut arm, c, r, 0.0, 3.0);
    hold(&mut arm, c, 1.0, 0.8);
    goto(&mut arm, Vector3::new(c.x, c.y, carry_z), r, 1.0, 3.0);
    let offset = arm.ee(0).position - object(&arm, 0);
    let out = DRAWER.out_m(object(&arm, 1).into());
    let target = Vector3::from(DRAWER.cube_target_m(out, cube.shape.half_height_m())) + offset;
    goto(&mut arm, Vector3::new(target.x, target.y, carry_z), r, 1.0, 4.0);
    goto(&mut arm, target + Vector3::new(0.0, 0.0, 0.004), r, 1.0, 3.0);
    let placed = arm.ee(0).position;
    hold(&mut arm, placed, 0.0, 0.8);
    goto(&mut arm, Vector3::new(placed.x, placed.y, carry_z), r, 0.0, 3.0);
    // Push it shut.
    let h = object(&arm, 1) + handle_grasp;
    goto(&mut arm, h + up, r, 0.0, 4.0);
    goto(&mut arm, h, r, 0.0, 3.0);
    hold(&mut arm, h, 1.0, 0.8);
    let shut = Vector3::from(DRAWER.handle_shut_m()) + handle_grasp + Vector3::new(0.005, 0.0, 0.0);
    goto(&mut arm, shut, r, 1.0, 4.0);
    let pushed = arm.ee(0).position;
    hold(&mut arm, pushed, 0.0, 0.8);
    goto(&mut arm, pushed + up, r, 0.0, 3.0);
    let progress = Task::Drawer.progress(&arm.backend.sim.objects());
    Ok(TaskDemoResult {
        task: Task::Drawer,
        progress,
        time_s: arm.backend.time() - start,
        lifted_m: None,
        peak_tilt_deg: None,
    })
}
