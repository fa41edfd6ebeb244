//! arm-bridge's settings for a stream: which arm, which scene, how it starts and renders.

use clap::Args;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use shared_types::config::{ArmBackendKind, RobotKind};
use std::path::PathBuf;
use task_scenes::Task;

/// The triangles per mesh, at most, of the rendered copy of the scene by default (gym-xarm's
/// meshes have up to 40 000).
pub const RENDER_MAX_FACES: usize = 1500;

/// Which arm arm-bridge drives and how.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// Which arm: the MuJoCo simulation, a UFACTORY xArm over its controller's TCP protocol
    /// (servo mode), an SO-100/SO-101 over its Feetech bus, or a Franka FR3 over the Franka
    /// Control Interface; the same command gate for all.
    #[arg(long, value_enum, default_value = "sim")]
    pub backend: ArmBackendKind,
    /// Which robot: its simulated model (xarm7, ur5e with a Robotiq 2F-85, fr3 with the Franka
    /// Hand, so100), its limits, its inverse kinematics.
    #[arg(long, value_enum, default_value = "xarm7")]
    pub robot: RobotKind,
    /// xArm: the controller's address (its IP in UFACTORY Studio); Franka: the robot's FCI
    /// address (as in Desk; 127.0.0.1 for franky-sim); UR: the controller's address.
    #[arg(long, required_if_eq_any([("backend", "xarm"), ("backend", "franka"), ("backend", "ur")]))]
    pub host: Option<String>,
    /// xArm: added to the vendor's ports (502, 30001-30003); 0 for a real arm.
    #[arg(long, default_value_t = 0)]
    pub port_offset: u16,
    /// SO-100: the servo bus's serial device (/dev/ttyACM0, a /dev/serial/by-id/ name, or
    /// what `serve-so100` printed).
    #[arg(long = "port", value_name = "DEVICE", required_if_eq("backend", "so100"))]
    pub serial_port: Option<PathBuf>,
    /// SO-100: the arm's LeRobot calibration file (what `lerobot-calibrate` wrote).
    #[arg(long, value_name = "FILE", required_if_eq("backend", "so100"))]
    pub calibration: Option<PathBuf>,
    /// UR: power the arm on and release its brakes through the dashboard server when it is
    /// off (otherwise the bridge waits for PolyScope).
    #[arg(long)]
    pub power_on: bool,
    /// UR: unlock a protective stop through the dashboard server (after the 5 s the
    /// controller demands) once the arm holds, instead of waiting for PolyScope.
    #[arg(long)]
    pub unlock_protective_stop: bool,
    /// Two arms and a large container (the paper's two-arm task; simulation only): the
    /// scene of `--task dual-arm`.
    #[arg(long, conflicts_with = "task")]
    pub dual: bool,
    /// The scene of a task: its objects, target zones and fixtures (simulation only; the
    /// default is the one-cube lift scene).
    #[arg(long, value_enum)]
    pub task: Option<Task>,
    /// Model a vendor controller's latency: seconds to reach a new pose (the paper's
    /// controller took 2-3 s); 0 = responsive.
    #[arg(long = "latency", default_value_t = 0.0, allow_hyphen_values = true)]
    pub latency_s: f64,
    /// Continue from this arm state (JSON of the last published state, as the supervisor
    /// saves it on a restart): joints, gripper, objects.
    #[arg(long)]
    pub restore: Option<PathBuf>,
    /// Start with arm 0's end effector at x,y,z (base frame, metres; gripper down) instead
    /// of the ready pose: where the task begins. With two arms, arm 1 starts at its mirror
    /// image across the line midway between them (x, -y, z in its own base frame).
    #[arg(long = "start-ee", allow_hyphen_values = true, value_parser = parse_point, conflicts_with = "restore")]
    pub start_ee_m: Option<Vector3<f64>>,
    /// Have the wrist and tripod cameras rendered: publish the scene (rgbd-teleop/arm/scene)
    /// for the render node, which draws them in a process of its own and publishes
    /// rgbd-teleop/robot/{wrist,tripod}/frames (`teleop run` starts it).
    #[arg(long)]
    pub render: bool,
    /// Size of the rendered images, WxH.
    #[arg(long, default_value = "320x240", value_parser = stage_runtime::cli::parse_size)]
    pub render_size: (u32, u32),
    /// Frames per second of each rendered camera.
    #[arg(long = "render-rate", default_value_t = 12.0, allow_hyphen_values = true)]
    pub render_rate_hz: f64,
    /// Triangles per mesh, at most, in the rendered copy of the scene (0: gym-xarm's full
    /// meshes, ~40 ms a frame on the CPU).
    #[arg(long, default_value_t = RENDER_MAX_FACES)]
    pub render_mesh_faces: usize,
}

crate::defaults_from_clap!(ArmConfig);

/// Parses a point given as `x,y,z` (metres).
pub fn parse_point(s: &str) -> Result<Vector3<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vector3::new(x, y, z)),
        _ => Err(format!("expected x,y,z (3 finite numbers, metres), got {s:?}")),
    }
}
