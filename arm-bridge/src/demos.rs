//! Headless runs of the simulated arm: go to a pose, a scripted pick-and-place, a benchmark.

use crate::backend::ArmBackend;
use crate::bridge::Bridge;
use crate::gate::GateConfig;
use crate::joint_controller::ControllerConfig;
use crate::sim::model::SimError;
use crate::sim::scene::SceneKind;
use crate::sim::SimArm;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;
use shared_types::arm::ArmStatus;
use shared_types::command::{ArmCommand, CommandMode};

/// The gripper pointing down (the default orientation of targets).
pub fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}

/// A tracking command for `p` in the base frame.
pub fn track(p: Vector3<f64>, r: UnitQuaternion<f64>, gripper: f64) -> ArmCommand {
    let q = r.into_inner();
    ArmCommand {
        mode: CommandMode::Track as u8,
        target_pos_m: p.into(),
        target_quat_wxyz: [q.w, q.i, q.j, q.k],
        gripper: gripper as f32,
        ..ArmCommand::HOLD
    }
}

/// What `goto` reports.
#[derive(Debug, Clone, Serialize)]
pub struct GotoResult {
    /// Settled within 5 mm before the timeout.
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
    kind: SceneKind,
    config: ControllerConfig,
    gate: GateConfig,
) -> Result<Bridge<SimArm>, SimError> {
    Ok(Bridge::new(SimArm::new(kind, config)?, gate))
}

/// Drives arm 0 of `arm` to (`p`, `r`) with a command every control period (as a 100 Hz
/// streaming client would) until it has stayed within 5 mm for 0.1 s, or `timeout_s`.
pub fn goto(
    arm: &mut Bridge<SimArm>,
    p: Vector3<f64>,
    r: UnitQuaternion<f64>,
    gripper: f64,
    timeout_s: f64,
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
        if err < 0.005 {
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
pub fn pick_demo(config: ControllerConfig) -> Result<PickResult, SimError> {
    let mut arm = sim_bridge(SceneKind::Single, config, GateConfig::default())?;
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
    goto(&mut arm, above, r, 0.0, 3.0);
    goto(&mut arm, grasp, r, 0.0, 3.0);
    let t = arm.backend.time();
    while arm.backend.time() - t < 0.8 {
        let _ = arm.command(0, &track(grasp, r, 1.0), 1);
        let _ = arm.step();
    }
    goto(&mut arm, cube + Vector3::new(0.0, 0.0, 0.12), r, 1.0, 3.0);
    let (mut lifted, mut held) = (0.0f64, 0.0);
    let t = arm.backend.time();
    while arm.backend.time() - t < 2.5 {
        let _ = arm.command(0, &track(cube + Vector3::new(0.0, 0.0, 0.12), r, 1.0), 1);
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
