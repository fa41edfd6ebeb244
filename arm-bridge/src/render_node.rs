//! render-node: the robot's cameras in a process of their own. The simulated arm bridge
//! publishes the scene's joint coordinates (`rgbd-teleop/arm/scene`, [`SceneState`]) at the
//! render rate; this process poses its own copy of the same scene (coarse meshes), renders arm
//! 0's wrist camera and the tripod offscreen and publishes them
//! (`rgbd-teleop/robot/{wrist,tripod}/frames`). A fault in the renderer (Mesa's EGL, llvmpipe,
//! MuJoCo's OpenGL) ends this process only: the arm goes on, and the supervisor starts the
//! render node again.

use crate::sim::render::{limit_rasteriser_threads, CameraRig, RenderConfig};
use crate::sim::scene::SceneKind;
use anyhow::{bail, Result};
use clap::Parser;
use shared_types::config::ArmBackendKind;
use shared_types::scene::SceneState;
use stage_config::ArmConfig;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use transport::{StreamSubscriber, TeleopNode};

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop render node: the simulated robot's wrist and tripod cameras, in a process of their own",
    long_about = "rgbd-teleop render node: the simulated scene's joint coordinates in (rgbd-teleop/arm/scene, \
    which arm-bridge publishes with --render), the robot's wrist and tripod cameras out \
    (rgbd-teleop/robot/{wrist,tripod}/frames), rendered offscreen on the CPU (Mesa's EGL). Give it the \
    arm bridge's scene options (--task, --dual, --render-size, --render-rate, --render-mesh-faces), or \
    the same --stage-config file. A renderer fault ends this process only, never the arm."
)]
pub struct Cli {
    /// The scene and the rendering: arm-bridge's settings (only the simulation's apply).
    #[command(flatten)]
    arm: ArmConfig,
    /// Read the settings from this JSON file instead of the flags (how the supervisor hands
    /// them over).
    #[arg(long, value_name = "FILE")]
    stage_config: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long, allow_hyphen_values = true)]
    seconds: Option<f64>,
}

/// The scene an arm configuration simulates.
pub fn scene_kind(arm: &ArmConfig) -> SceneKind {
    match (arm.dual, arm.task) {
        (true, _) => SceneKind::Dual,
        (false, Some(t)) => SceneKind::for_task(t),
        (false, None) => SceneKind::Single,
    }
}

/// What an arm configuration renders.
pub fn render_config(arm: &ArmConfig) -> Result<RenderConfig> {
    let config = RenderConfig {
        width: arm.render_size.0,
        height: arm.render_size.1,
        rate_hz: arm.render_rate_hz,
        mesh_faces: arm.render_mesh_faces,
    };
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("--render-size/--render-rate: {e}"))?;
    Ok(config)
}

/// Renders until SIGINT/SIGTERM (or `--seconds`).
pub fn run(cli: Cli) -> Result<()> {
    let arm = stage_config::handover::resolve(cli.stage_config.as_deref(), cli.arm)?;
    if arm.backend != ArmBackendKind::Sim {
        bail!("the render node draws the simulation; a real arm's cameras are camera-node --stream wrist|tripod");
    }
    let kind = scene_kind(&arm);
    let config = render_config(&arm)?;
    let robot = crate::robot::Robot::of(arm.robot);
    let scene_id = crate::sim::scene::scene_id(robot, kind);
    limit_rasteriser_threads();
    let node = TeleopNode::new("render-node")?;
    let scene = StreamSubscriber::<SceneState>::new(&node)?;
    let mut rig = CameraRig::new(robot, kind, config, &node).map_err(anyhow::Error::msg)?;
    let start = Instant::now();
    let mut last_cleanup = Instant::now();
    let mut waiting_since = Some(Instant::now());
    loop {
        match scene.wait_latest(Duration::from_millis(200)) {
            Ok(Some(s)) => {
                if s.scene_id != scene_id {
                    bail!(
                        "the arm bridge simulates another scene (id {:016x}, this render node's is {scene_id:016x}): give both the same --task/--dual",
                        s.scene_id
                    );
                }
                rig.render(s.qpos(), s.header.capture_time_ns)
                    .map_err(anyhow::Error::msg)?;
                waiting_since = None;
            }
            Ok(None) => {
                if waiting_since.is_some_and(|t| t.elapsed() > Duration::from_secs(10)) {
                    tracing::warn!("no scene state for 10 s: is arm-bridge running with --render?");
                    waiting_since = Some(Instant::now());
                }
            }
            Err(e) if e.is_rejection() => {
                tracing::warn!(error = %e, "rejected a scene state");
            }
            Err(e) => return Err(e.into()),
        }
        if node.raw().wait(Duration::ZERO).is_err() {
            tracing::info!(rendered = rig.rendered, "render node stopped");
            return Ok(());
        }
        if last_cleanup.elapsed() > Duration::from_secs(5) {
            node.cleanup_dead_nodes();
            last_cleanup = Instant::now();
        }
        if cli.seconds.is_some_and(|m| start.elapsed().as_secs_f64() >= m) {
            return Ok(());
        }
    }
}
