//! The robot-space cameras the paper's operator watches: a wrist camera on the gripper and a
//! tripod camera over the workspace, rendered offscreen by MuJoCo (headless OpenGL through
//! Mesa's EGL) and published as frame streams (RGB and depth, the same contract as the
//! operator camera). [`CameraRig`] draws them from a joint state; in the pipeline it runs in
//! the render node, a process of its own fed by the arm bridge's scene stream
//! ([`crate::render_node`]), so a renderer fault never takes the arm down. [`Renderer`] runs a
//! rig on a thread of this process (the benchmarks): the control loop only offers a copy of
//! the joint state now and then, and a render that is not done yet makes it skip the offer.

use super::scene::SceneKind;
use crate::robot::Robot;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use mujoco_rs::wrappers::mj_visualization::MjvCamera;
use shared_types::frame::{FrameFormat, Intrinsics};
use stage_runtime::time::{monotonic_ns, thread_cpu_ns};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};
use transport::{services, FramePublisher, TeleopNode};

/// What to render.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames per second of each camera.
    pub rate_hz: f64,
    /// Triangles per mesh, at most, in the rendered copy of the scene (0: the full meshes).
    pub mesh_faces: usize,
}

impl Default for RenderConfig {
    fn default() -> Self {
        // small and slow enough to leave the pipeline its budget on two cores
        Self {
            width: 320,
            height: 240,
            rate_hz: 12.0,
            mesh_faces: RENDER_MAX_FACES,
        }
    }
}

impl RenderConfig {
    /// Checks the size and the rate.
    pub fn validate(&self) -> Result<(), String> {
        FrameFormat::rgbd(self.width, self.height)
            .validate()
            .map_err(|e| e.to_string())?;
        if !(self.rate_hz > 0.0 && self.rate_hz <= 60.0) {
            return Err(format!(
                "the render rate must be in (0, 60] Hz, got {}",
                self.rate_hz
            ));
        }
        Ok(())
    }
}

/// A camera of the scene and the stream it is published on.
#[derive(Debug, Clone)]
pub struct RobotCamera {
    /// The camera's name in the MJCF.
    pub name: String,
    /// The frame stream.
    pub service: &'static str,
}

/// The cameras of a scene: arm 0's wrist camera and the tripod.
pub fn cameras(robot: &Robot, arm0_prefix: &str) -> Vec<RobotCamera> {
    vec![
        RobotCamera {
            name: format!("{arm0_prefix}{}", robot.wrist_camera.name),
            service: services::ROBOT_WRIST_FRAMES,
        },
        RobotCamera {
            name: "tripod".into(),
            service: services::ROBOT_TRIPOD_FRAMES,
        },
    ]
}

struct Snapshot {
    qpos: Vec<f64>,
    capture_ns: u64,
}

/// The control loop's side of the render thread.
pub struct Renderer {
    tx: SyncSender<Snapshot>,
    period: Duration,
    last_offer: Option<Instant>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Snapshots skipped because the previous render was not done.
    pub skipped: u64,
    rendered: std::sync::Arc<std::sync::atomic::AtomicU64>,
    cpu_ns: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl Renderer {
    /// Starts the render thread for the scene `kind` (in this process: the benchmarks; the
    /// pipeline renders in the render node, [`crate::render_node`]).
    pub fn spawn(robot: &'static Robot, kind: SceneKind, config: RenderConfig) -> Self {
        let (tx, rx) = sync_channel::<Snapshot>(1);
        let rendered = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let cpu_ns = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (count, cpu) = (rendered.clone(), cpu_ns.clone());
        let thread = std::thread::Builder::new()
            .name("render".into())
            .spawn(move || {
                if let Err(e) = render_loop(robot, kind, config, rx, &count, &cpu) {
                    tracing::error!(error = %e, "robot cameras off: rendering failed (Mesa's EGL installed? scripts/setup.sh installs it)");
                }
            })
            .ok();
        Self {
            tx,
            period: Duration::from_secs_f64(1.0 / config.rate_hz),
            last_offer: None,
            thread,
            skipped: 0,
            rendered,
            cpu_ns,
        }
    }

    /// Snapshots rendered so far (each camera once).
    pub fn rendered(&self) -> u64 {
        self.rendered.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// CPU time the render thread spent on the snapshots rendered so far, seconds.
    pub fn cpu_s(&self) -> f64 {
        self.cpu_ns.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
    }

    /// Offers the simulation's joint state when a frame is due; never blocks.
    pub fn offer(&mut self, qpos: &[f64]) {
        if self.last_offer.is_some_and(|t| t.elapsed() < self.period) {
            return;
        }
        self.last_offer = Some(Instant::now());
        let snapshot = Snapshot {
            qpos: qpos.to_vec(),
            capture_ns: monotonic_ns(),
        };
        match self.tx.try_send(snapshot) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => self.skipped += 1,
        }
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // closing the channel ends the thread
        let (dead, _) = sync_channel(1);
        self.tx = dead;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The pinhole intrinsics of a MuJoCo camera of vertical field of view `fovy_deg`.
pub fn intrinsics(fovy_deg: f64, width: u32, height: u32) -> Intrinsics {
    let fy = f64::from(height) / 2.0 / (fovy_deg.to_radians() / 2.0).tan();
    Intrinsics {
        fx: fy,
        fy,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
    }
}

/// Where arm 0's base stands in the world, for the cameras' poses in its frame.
#[derive(Debug, Clone, Copy)]
pub struct BaseFrame {
    /// Position in the world, metres.
    pub position: [f64; 3],
    /// Yaw about the world z axis, radians.
    pub yaw: f64,
}

/// The optical frame's pose (x right, y down, z forward) in the base frame, from MuJoCo's camera
/// pose in the world (which looks along its -z with y up).
pub fn optical_pose(base: BaseFrame, cam_pos: [f64; 3], cam_mat: [f64; 9]) -> [f64; 7] {
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
    let world_from_cam = Matrix3::from_row_slice(&cam_mat);
    let cam_from_optical = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let base_from_world = Rotation3::from_axis_angle(&Vector3::z_axis(), -base.yaw);
    let r = base_from_world.matrix() * world_from_cam * cam_from_optical;
    let p = base_from_world * (Vector3::from(cam_pos) - Vector3::from(base.position));
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    [p.x, p.y, p.z, q.w, q.i, q.j, q.k]
}

/// Mesa's software rasteriser uses a thread per core unless told otherwise: one is enough for
/// a few small frames a second and leaves the other core to the pipeline. Called before the
/// render thread starts (the GL driver reads it when it loads).
pub fn limit_rasteriser_threads() {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        std::env::set_var("LP_NUM_THREADS", "1");
    }
}

/// Triangles per mesh in the rendered scene by default (gym-xarm's have up to 40 000).
pub use stage_config::RENDER_MAX_FACES;

/// The robot's cameras over a copy of the scene: poses it as a qpos says, renders each camera
/// and publishes its frame. The render thread of [`Renderer`] and the render node drive one.
pub struct CameraRig {
    data: MjData<Box<MjModel>>,
    renderer: MjRenderer,
    ids: Vec<(usize, Intrinsics)>,
    publishers: Vec<FramePublisher>,
    base: BaseFrame,
    /// Snapshots rendered so far (each camera once).
    pub rendered: u64,
}

impl CameraRig {
    /// The scene `kind` (coarse meshes as `config` says) with arm 0's wrist camera and the
    /// tripod, publishing on `node`.
    pub fn new(
        robot: &Robot,
        kind: SceneKind,
        config: RenderConfig,
        node: &TeleopNode,
    ) -> Result<Self, String> {
        // the same scene with coarse meshes: the same joints, so the physics' qpos applies as is
        let detail = match config.mesh_faces {
            0 => super::scene::MeshDetail::Full,
            max_faces => super::scene::MeshDetail::Coarse { max_faces },
        };
        let (model, placements) =
            super::scene::build_with(robot, kind, detail).map_err(|e| format!("the scene: {e}"))?;
        let arm0 = placements.first().ok_or("the scene has no arm")?;
        let base = BaseFrame {
            position: arm0.base,
            yaw: arm0.yaw_deg.to_radians(),
        };
        let cameras = cameras(robot, &arm0.prefix);
        tracing::debug!(triangles = model.ffi().nmeshface, "rendered scene");
        let mut ids = Vec::new();
        for c in &cameras {
            let id = model
                .name_to_id(MjtObjBase::mjOBJ_CAMERA, &c.name)
                .ok_or_else(|| format!("the scene has no camera {}", c.name))?;
            ids.push((id, intrinsics(model.cam_fovy()[id], config.width, config.height)));
        }
        let renderer = MjRenderer::builder()
            .width(config.width)
            .height(config.height)
            .rgb(true)
            .depth(true)
            .build(&model)
            .map_err(|e| format!("{e:?}"))?;
        let data = MjData::new(Box::new(model));
        let format = FrameFormat::rgbd(config.width, config.height);
        let mut publishers = Vec::new();
        for c in &cameras {
            publishers.push(FramePublisher::on(node, c.service, format).map_err(|e| format!("{e:#}"))?);
        }
        tracing::info!(
            width = config.width,
            height = config.height,
            rate_hz = config.rate_hz,
            "robot cameras rendering"
        );
        Ok(Self {
            data,
            renderer,
            ids,
            publishers,
            base,
            rendered: 0,
        })
    }

    /// The number of joint coordinates the scene has.
    pub fn nq(&self) -> usize {
        self.data.qpos().len()
    }

    /// Poses the scene as `qpos` says and publishes each camera's frame, stamped `capture_ns`.
    pub fn render(&mut self, qpos: &[f64], capture_ns: u64) -> Result<(), String> {
        if qpos.len() != self.nq() {
            return Err(format!(
                "the rendered scene has {} joint coordinates, the physics {}",
                self.nq(),
                qpos.len()
            ));
        }
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.forward();
        for ((id, k), publisher) in self.ids.iter().zip(&mut self.publishers) {
            publisher.set_pose(Some(optical_pose(
                self.base,
                self.data.cam_xpos()[*id],
                self.data.cam_xmat()[*id],
            )));
            self.renderer.set_camera(MjvCamera::new_fixed(*id));
            self.renderer
                .sync_data(&mut self.data)
                .map_err(|e| format!("{e:?}"))?;
            self.renderer.render().map_err(|e| format!("{e:?}"))?;
            let (Some(rgb), Some(depth)) = (self.renderer.rgb_flat(), self.renderer.depth_flat()) else {
                return Err("the renderer gave no image".into());
            };
            publisher
                .publish(capture_ns, *k, 0.001, |color, out| {
                    color.copy_from_slice(rgb);
                    if let Some(out) = out {
                        for (o, d) in out.iter_mut().zip(depth) {
                            *o = (d * 1000.0).round().clamp(0.0, 65535.0) as u16;
                        }
                    }
                })
                .map_err(|e| format!("{e:#}"))?;
        }
        self.rendered += 1;
        Ok(())
    }
}

fn render_loop(
    robot: &Robot,
    kind: SceneKind,
    config: RenderConfig,
    rx: Receiver<Snapshot>,
    rendered: &std::sync::atomic::AtomicU64,
    cpu_ns: &std::sync::atomic::AtomicU64,
) -> Result<(), String> {
    let node = TeleopNode::new("arm-bridge-cameras").map_err(|e| format!("{e:#}"))?;
    let mut rig = CameraRig::new(robot, kind, config, &node)?;
    while let Ok(mut s) = rx.recv() {
        // only the newest state is worth rendering
        while let Ok(newer) = rx.try_recv() {
            s = newer;
        }
        let cpu0 = thread_cpu_ns();
        rig.render(&s.qpos, s.capture_ns)?;
        rendered.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        cpu_ns.fetch_add(
            thread_cpu_ns().saturating_sub(cpu0),
            std::sync::atomic::Ordering::Relaxed,
        );
        node.cleanup_dead_nodes();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cameras_intrinsics_follow_its_field_of_view() {
        let k = intrinsics(90.0, 320, 240);
        assert!((k.fy - 120.0).abs() < 1e-9 && k.fx == k.fy && k.cx == 160.0 && k.cy == 120.0);
        k.validate_for(320, 240).unwrap();
    }

    #[test]
    fn the_optical_frame_looks_where_the_mujoco_camera_looks() {
        // a MuJoCo camera with the world's axes looks along -z (down), image up = +y
        let base = BaseFrame {
            position: [1.0, 0.0, 0.5],
            yaw: 0.0,
        };
        let [x, y, z, qw, qx, qy, qz] = optical_pose(
            base,
            [1.2, 0.1, 1.5],
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        );
        assert!((x - 0.2).abs() < 1e-12 && (y - 0.1).abs() < 1e-12 && (z - 1.0).abs() < 1e-12);
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        let forward = q * nalgebra::Vector3::z();
        let down = q * nalgebra::Vector3::y();
        assert!(
            (forward - nalgebra::Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
            "{forward}"
        );
        assert!(
            (down - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9,
            "{down}"
        );
    }
}
