//! The pipeline's configuration: one TOML file, every key optional with the documented default
//! (the embedded default: synthetic operator, depth pose variant, simulated arm); a typo in a
//! key is an error, and [`TeleopConfig::validate`] refuses numbers that cannot work before any
//! process starts.

use serde::{Deserialize, Serialize};
use shared_types::config::{
    ArmBackendKind, CameraSource, InferenceBackend, ModelKind, Performance, PoseVariant, Precision, RobotKind,
};
use std::path::{Path, PathBuf};

/// The camera stage's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// `synthetic`, `realsense-bag`, `mcap`, `v4l2` or `realsense` (a live camera).
    pub source: CameraSource,
    /// Input file for `realsense-bag`, `mcap` (and `realsense`, to play a bag through librealsense).
    pub file: Option<PathBuf>,
    /// Frames per second (default: the source's own).
    pub rate_hz: Option<f64>,
    /// Start the source again at its end.
    pub looping: bool,
    /// The camera delivers mirrored (selfie-view) images.
    pub mirrored: bool,
    /// Webcam device for `v4l2` (`/dev/videoN` or N).
    pub device: String,
    /// `realsense`: the device's serial number (default: the first RealSense found).
    pub serial: Option<String>,
    /// How the synthetic operator performs.
    pub performance: Performance,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            source: CameraSource::Synthetic,
            file: None,
            rate_hz: None,
            looping: true,
            mirrored: false,
            device: "0".into(),
            serial: None,
            performance: Performance::FollowWizard,
        }
    }
}

/// pose-node's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// `depth` or `mono`.
    pub variant: PoseVariant,
    /// `full` or `lite`.
    pub model: ModelKind,
    /// Inference threads per model (1..16).
    pub threads: u32,
    /// Inference library: `auto` (the default: OpenVINO where the pose-node has it, as the
    /// default build does, and the set-up installed it; else ONNX Runtime), `ort` or `openvino`.
    pub backend: InferenceBackend,
    /// `auto` (the default: `mixed` on CPUs with AMX or AVX512-BF16, f32 elsewhere), `f32`,
    /// `mixed` (OpenVINO: the landmark model's body in bf16, the rest in f32; within 0.5 px of
    /// MediaPipe), `bf16` (OpenVINO, both models wholly: fastest, keypoints 0.8 px from
    /// MediaPipe's) or `bf16-palm` (the palm detector alone).
    pub precision: Precision,
    /// The monocular variant's hand-size constant C (1 = the model's average hand).
    pub hand_size_c: f64,
    /// How long (ms) a frame may wait behind a slow one and still be posed, in order, while
    /// the pose node keeps up with the camera (the default 50 keeps every frame of a 60 Hz
    /// camera through an occasional slow one); 0: always the newest frame.
    pub max_wait_ms: f64,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            variant: PoseVariant::Depth,
            model: ModelKind::Full,
            threads: 1,
            backend: InferenceBackend::Auto,
            precision: Precision::Auto,
            hand_size_c: 1.0,
            max_wait_ms: stage_config::PoseConfig::default().max_wait_ms,
        }
    }
}

/// correspondence-node's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CorrespondenceConfig {
    /// Operator-frame calibration (CAL.json); none: the arm holds until the wizard makes one.
    pub calibration: Option<PathBuf>,
    /// correspondence-node's own TOML settings.
    pub config: Option<PathBuf>,
    /// Two arms, one per hand.
    pub dual_arm: bool,
    /// Settings the supervisor itself chose (a demo's task): handed over whole, in place of
    /// `config`'s file.
    #[serde(skip)]
    pub settings: Option<stage_config::correspondence_settings::Config>,
}

/// arm-bridge's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// Which arm: "sim" (the MuJoCo simulation), "xarm" (a UFACTORY xArm over its TCP
    /// protocol), "so100" (an SO-100/SO-101 over its Feetech servo bus) or "franka" (a Franka
    /// FR3 over the Franka Control Interface).
    pub backend: ArmBackendKind,
    /// Which robot: "xarm7", "ur5e" (with a Robotiq 2F-85), "fr3" (with the Franka Hand) or
    /// "so100" (its scenes and the hand's motion at half size; the lift only).
    pub robot: RobotKind,
    /// xarm: the controller's address (the control box's IP, e.g. "192.168.1.222").
    pub xarm_host: Option<String>,
    /// xarm: added to the vendor's ports (502, 30001-30003); 0 for a real arm, another value
    /// for `arm-bridge serve-xarm --port-offset`.
    pub xarm_port_offset: u16,
    /// ur: the controller's address (PolyScope's network settings; "127.0.0.1" for
    /// `arm-bridge serve-ur`).
    pub ur_host: Option<String>,
    /// ur: power the arm on and release its brakes through the dashboard when it is off.
    pub ur_power_on: bool,
    /// ur: unlock a protective stop through the dashboard once the arm holds (after the 5 s
    /// the controller demands).
    pub ur_unlock_protective_stop: bool,
    /// franka: the robot's FCI address (as in Desk, e.g. "172.16.0.2"; "127.0.0.1" for
    /// franky-sim).
    pub franka_host: Option<String>,
    /// so100: the servo bus's serial device (e.g. "/dev/ttyACM0", a /dev/serial/by-id/ name,
    /// or what `arm-bridge serve-so100` printed).
    pub serial_port: Option<std::path::PathBuf>,
    /// so100: the arm's LeRobot calibration file (what `lerobot-calibrate` wrote, e.g.
    /// ~/.cache/huggingface/lerobot/calibration/robots/so100_follower/<id>.json).
    pub calibration: Option<std::path::PathBuf>,
    /// Model a slow vendor controller, seconds to reach a pose (0 = responsive).
    pub latency_s: f64,
    /// Simulation: start with the end effector here (base frame, metres; gripper down)
    /// instead of the ready pose.
    pub start_ee_m: Option<[f64; 3]>,
    /// Simulation: render the wrist and tripod cameras (for the console and the recording).
    pub render: bool,
    /// Their size, [width, height] pixels.
    pub render_size: [u32; 2],
    /// Their frame rate, Hz.
    pub render_rate_hz: f64,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            backend: ArmBackendKind::Sim,
            robot: RobotKind::Xarm7,
            xarm_host: None,
            xarm_port_offset: 0,
            franka_host: None,
            ur_host: None,
            ur_power_on: false,
            ur_unlock_protective_stop: false,
            serial_port: None,
            calibration: None,
            latency_s: 0.0,
            start_ee_m: None,
            render: true,
            render_size: [320, 240],
            render_rate_hz: 12.0,
        }
    }
}

/// The supervisor's own settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Restart a stage that exits or dies.
    pub restart: bool,
    /// Wait this long before the first restart, seconds; doubled after each failure in a row.
    pub restart_delay_s: f64,
    /// The longest wait between restarts, seconds.
    pub restart_max_delay_s: f64,
    /// A stage that fails this many times in a row is left down (with its last error shown).
    pub max_failures: u32,
    /// A stage that ran this long before dying counts as healthy again, seconds.
    pub healthy_after_s: f64,
    /// Seconds between status lines.
    pub status_every_s: f64,
    /// Transport domain the stages share (RGBD_TELEOP_DOMAIN overrides it).
    pub domain: String,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            restart: true,
            restart_delay_s: 0.2,
            restart_max_delay_s: 5.0,
            max_failures: 5,
            healthy_after_s: 10.0,
            status_every_s: 1.0,
            domain: "rgbd_teleop".into(),
        }
    }
}

/// Which part of the pipeline runs on this machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Every stage here; no link.
    #[default]
    All,
    /// The operator station: camera, pose, correspondence, console and recording here; the arm
    /// on the peer.
    Operator,
    /// The robot computer: arm-bridge (and its cameras) here; the rest on the peer.
    Robot,
}

/// The link between an operator station and a robot computer (iceoryx2's Zenoh tunnel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// "all" (one machine), "operator" or "robot".
    pub role: Role,
    /// The other machine's tunnel, "HOST:PORT" (the operator station names the robot computer).
    pub peer: Option<String>,
    /// Where this machine's tunnel listens, "ADDR:PORT" (default: the robot computer on
    /// 0.0.0.0:7447, the operator station nowhere).
    pub listen: Option<String>,
    /// Carry the robot cameras' frames to the operator station (the console shows them, the
    /// recording keeps them); each costs about width x height x 5 bytes per frame.
    pub robot_cameras: bool,
    /// The tunnel program (default: `link-tunnel` next to `teleop`; another must take its
    /// arguments).
    pub tunnel: Option<PathBuf>,
    /// The folder `teleop link keys` wrote (the lab's CA and each machine's certificate): the
    /// link then runs over TLS, and each side refuses a peer without a certificate of that CA.
    pub keys: Option<PathBuf>,
    /// This machine's name in `keys` (default: the role, `operator` or `robot`).
    pub machine: Option<String>,
    /// Plain TCP beyond loopback, unauthenticated: whoever reaches the port can command the
    /// arm and read the frames. Without it, a link beyond loopback needs `keys`.
    pub insecure: bool,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            role: Role::All,
            peer: None,
            listen: None,
            robot_cameras: true,
            tunnel: None,
            keys: None,
            machine: None,
            insecure: false,
        }
    }
}

/// Who may reach the console (it is served on loopback unless `--console ADDR` says otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ConsoleConfig {
    /// More names the console answers to in `Host` (beyond loopback, the bound address, and for
    /// 0.0.0.0 the host name and the interfaces' addresses), e.g. "teleop.lab".
    pub hosts: Vec<String>,
    /// Beyond loopback: the certificate (PEM) to serve HTTPS with (default: a self-signed one,
    /// made on first use under the cache; its fingerprint is printed).
    pub tls_cert: Option<PathBuf>,
    /// The key (PEM) of `tls_cert`.
    pub tls_key: Option<PathBuf>,
    /// Beyond loopback, plain HTTP (`--console-insecure`): anyone on the network path can read
    /// the token, the camera and the state, and with the token drive the arm.
    pub insecure: bool,
}

/// Everything.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TeleopConfig {
    /// The camera stage.
    pub camera: CameraConfig,
    /// pose-node.
    pub pose: PoseConfig,
    /// correspondence-node.
    pub correspondence: CorrespondenceConfig,
    /// arm-bridge.
    pub arm: ArmConfig,
    /// The supervisor.
    pub supervisor: SupervisorConfig,
    /// The link to another machine.
    pub link: LinkConfig,
    /// The console's hosts and HTTPS.
    pub console: ConsoleConfig,
    /// How recordings store images (`teleop run --record`, `teleop record`, the demo's).
    pub recording: recording::codec::ImageSettings,
    /// A simulated task the scripted operator performs closed loop (`teleop demo --task`);
    /// not a file setting.
    #[serde(skip)]
    pub task: Option<TaskRun>,
}

/// A simulated task, performed by the closed-loop scripted operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskRun {
    /// The task (the arm's scene and the operator's plan).
    pub task: task_scenes::Task,
    /// One alpha whatever the left hand does (the ablation); `None`: dynamic scaling.
    pub constant_alpha: Option<f64>,
    /// Seed of the operator's tremor and motion errors.
    pub seed: u64,
    /// The operator gives up after this many seconds of task.
    pub time_limit_s: f64,
}

impl TaskRun {
    /// The correspondence's alphas for this task: the paper's 0.3 / 0.02, except pick-and-place,
    /// whose long carries (0.6 m) the demo does at a coarse 0.6 (the paper: simple pick and place
    /// works at a high constant alpha).
    pub fn alphas(&self) -> (f64, f64) {
        match self.task {
            task_scenes::Task::PickAndPlace | task_scenes::Task::Drawer => (0.6, 0.02),
            _ => (0.3, 0.02),
        }
    }

    /// The one alpha of both arms in the dual-arm task: dual-arm mode has no clutch and no
    /// fine mode, so each hand must cover its arm's whole path (over the handle, down, up,
    /// 0.22 m of carry) within its reach; at 1.5 it does, with room for its errors.
    pub const DUAL_ARM_ALPHA: f64 = 1.5;

    /// The constant alpha the operator is told of: the ablation's, or dual-arm mode's.
    pub fn constant_alpha(&self) -> Option<f64> {
        if self.task == task_scenes::Task::DualArm {
            return Some(Self::DUAL_ARM_ALPHA);
        }
        self.constant_alpha
    }

    /// The correspondence settings of this run.
    pub fn correspondence_settings(&self) -> stage_config::correspondence_settings::Config {
        use stage_config::correspondence_settings::Config;
        let (coarse, fine) = self.alphas();
        // Position only: the operator never turns its hand, and the pose node reads the
        // synthetic pinch as a palm turned by 14-24 degrees, which would twist a held object
        // out of the gripper.
        let mut c = Config {
            lock_orientation: true,
            ..Config::default()
        };
        c.scaling.alpha_coarse = coarse;
        c.scaling.alpha_fine = fine;
        c.scaling.constant_alpha = self.constant_alpha;
        if self.task == task_scenes::Task::DualArm {
            c.dual_arm.enabled = true;
            c.dual_arm.alpha = Self::DUAL_ARM_ALPHA;
        }
        c
    }
}

/// A configuration that cannot work.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read the configuration {path}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this configuration (a typo in a key included).
    #[error("invalid configuration {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (it names the key).
        message: String,
    },
    /// A value is out of range.
    #[error("`{key}` = {value} is invalid: {expected}")]
    Value {
        /// The key.
        key: &'static str,
        /// The value.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// A section's values do not fit together or are out of range (the message says which).
    #[error("{0}")]
    Invalid(String),
}

fn value(key: &'static str, v: impl std::fmt::Debug, expected: &'static str) -> ConfigError {
    ConfigError::Value {
        key,
        value: format!("{v:?}"),
        expected,
    }
}

fn positive(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(value(key, v, "a positive finite number in range"))
    }
}

impl TeleopConfig {
    /// Reads a TOML file (or the defaults without one) and validates it; `RGBD_TELEOP_DOMAIN`
    /// overrides the domain.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let mut c = match path {
            None => Self::default(),
            Some(path) => {
                let name = path.display().to_string();
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    path: name.clone(),
                    source,
                })?;
                toml::from_str(&text).map_err(|e| ConfigError::Parse {
                    path: name,
                    message: e.to_string(),
                })?
            }
        };
        if let Ok(domain) = std::env::var(transport::DOMAIN_ENV) {
            c.supervisor.domain = domain;
        }
        c.validate()?;
        Ok(c)
    }

    /// Checks every value serde cannot: numbers, the domain, what each source needs.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.recording.check().map_err(ConfigError::Invalid)?;
        let cam = &self.camera;
        if let Some(r) = cam.rate_hz {
            positive("camera.rate_hz", r, 1000.0)?;
        }
        let needs_file = matches!(cam.source, CameraSource::RealsenseBag | CameraSource::Mcap);
        if needs_file && cam.file.is_none() {
            return Err(value(
                "camera.file",
                &cam.file,
                "a recording for this camera.source",
            ));
        }
        if cam.source == CameraSource::Synthetic && cam.file.is_some() {
            return Err(value(
                "camera.file",
                &cam.file,
                "no file for the synthetic source",
            ));
        }
        if !(1..=16).contains(&self.pose.threads) {
            return Err(value("pose.threads", self.pose.threads, "1..16"));
        }
        if !(self.pose.hand_size_c > 0.1 && self.pose.hand_size_c < 10.0) {
            return Err(value(
                "pose.hand_size_c",
                self.pose.hand_size_c,
                "a factor near 1 (0.1..10)",
            ));
        }
        if !stage_config::MAX_WAIT_MS.contains(&self.pose.max_wait_ms) {
            return Err(value(
                "pose.max_wait_ms",
                self.pose.max_wait_ms,
                "0..1000 ms (0: always the newest frame)",
            ));
        }
        if let Some(p) = self.arm.start_ee_m {
            if !p.iter().all(|v| v.is_finite() && v.abs() < 2.0) {
                return Err(value("arm.start_ee_m", p, "a point within 2 m of the base"));
            }
        }
        let [w, h] = self.arm.render_size;
        if !((16..=1280).contains(&w) && (16..=720).contains(&h)) {
            return Err(value(
                "arm.render_size",
                self.arm.render_size,
                "16..1280 x 16..720 pixels",
            ));
        }
        positive("arm.render_rate_hz", self.arm.render_rate_hz, 60.0)?;
        if self.arm.robot.task_scale() != 1.0
            && (self.correspondence.dual_arm
                || self
                    .task
                    .as_ref()
                    .is_some_and(|t| t.task != task_scenes::Task::Lift))
        {
            return Err(value(
                "arm.robot",
                self.arm.robot,
                "xarm7, ur5e or fr3 for a task or two arms (the SO-100's scenes are the lift only so far: the scripted operator and the scoring plan at the large arms' scale)",
            ));
        }
        // the real arms reached over the network: their robot, their address, one arm each
        let networked = match self.arm.backend {
            ArmBackendKind::Xarm => Some((
                RobotKind::Xarm7,
                "xarm7 with arm.backend = \"xarm\"",
                "arm.xarm_host",
                &self.arm.xarm_host,
                "the xArm controller's address, e.g. \"192.168.1.222\"",
                "false with arm.backend = \"xarm\" (one xArm per arm-bridge)",
            )),
            ArmBackendKind::Ur => Some((
                RobotKind::Ur5e,
                "ur5e with arm.backend = \"ur\"",
                "arm.ur_host",
                &self.arm.ur_host,
                "the controller's address, e.g. \"192.168.1.100\" (127.0.0.1 for serve-ur)",
                "false with arm.backend = \"ur\" (one robot per arm-bridge)",
            )),
            ArmBackendKind::Franka => Some((
                RobotKind::Fr3,
                "fr3 with arm.backend = \"franka\"",
                "arm.franka_host",
                &self.arm.franka_host,
                "the robot's FCI address, e.g. \"172.16.0.2\" (127.0.0.1 for franky-sim)",
                "false with arm.backend = \"franka\" (one robot per arm-bridge)",
            )),
            ArmBackendKind::Sim | ArmBackendKind::So100 => None,
        };
        if let Some((robot, robot_expected, host_key, host, host_expected, dual_expected)) = networked {
            if self.arm.robot != robot {
                return Err(value("arm.robot", self.arm.robot, robot_expected));
            }
            if host.as_deref().is_none_or(|h| h.trim().is_empty()) {
                return Err(value(host_key, "(none)", host_expected));
            }
            if self.correspondence.dual_arm {
                return Err(value("correspondence.dual_arm", true, dual_expected));
            }
        }
        if self.arm.backend == ArmBackendKind::So100 {
            if self.arm.robot != RobotKind::So100 {
                return Err(value(
                    "arm.robot",
                    self.arm.robot,
                    "so100 with arm.backend = \"so100\"",
                ));
            }
            if self.arm.serial_port.is_none() {
                return Err(value(
                    "arm.serial_port",
                    "(none)",
                    "the servo bus's device, e.g. \"/dev/ttyACM0\"",
                ));
            }
            if self.arm.calibration.is_none() {
                return Err(value(
                    "arm.calibration",
                    "(none)",
                    "the arm's LeRobot calibration file (`lerobot-calibrate` writes it)",
                ));
            }
        }
        let a = self.arm.latency_s;
        if !(a.is_finite() && (0.0..=10.0).contains(&a)) {
            return Err(value("arm.latency_s", a, "0..10 seconds"));
        }
        self.validate_link()?;
        let s = &self.supervisor;
        positive("supervisor.restart_delay_s", s.restart_delay_s, 60.0)?;
        positive("supervisor.restart_max_delay_s", s.restart_max_delay_s, 600.0)?;
        positive("supervisor.status_every_s", s.status_every_s, 3600.0)?;
        positive("supervisor.healthy_after_s", s.healthy_after_s, 3600.0)?;
        if s.max_failures == 0 {
            return Err(value("supervisor.max_failures", s.max_failures, "at least 1"));
        }
        if s.domain.is_empty() || !s.domain.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
            return Err(value(
                "supervisor.domain",
                &s.domain,
                "letters, digits and _ only",
            ));
        }
        Ok(())
    }

    fn validate_link(&self) -> Result<(), ConfigError> {
        let l = &self.link;
        for (key, a) in [("link.peer", &l.peer), ("link.listen", &l.listen)] {
            if let Some(a) = a {
                crate::link::endpoint(a)
                    .map_err(|_| value(key, a, "HOST:PORT, e.g. \"192.168.1.20:7447\""))?;
            }
        }
        match l.role {
            Role::All if l.peer.is_some() || l.listen.is_some() => Err(value(
                "link.role",
                "all",
                "\"operator\" or \"robot\" when link.peer or link.listen is set",
            )),
            Role::Operator if l.peer.is_none() && l.listen.is_none() => Err(value(
                "link.peer",
                "(none)",
                "the robot computer's tunnel, HOST:PORT (--peer)",
            )),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_readme_config_is_the_default() {
        let readme = include_str!("../README.md");
        let start = readme.find("```toml\n").expect("a TOML block") + 8;
        let end = start + readme[start..].find("```").unwrap();
        let parsed: TeleopConfig = toml::from_str(&readme[start..end]).unwrap();
        assert_eq!(parsed, TeleopConfig::default());
    }

    #[test]
    fn a_misspelt_key_is_an_error() {
        let err = toml::from_str::<TeleopConfig>("[pose]\nvarient = \"mono\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("varient"), "{err}");
        let err = toml::from_str::<TeleopConfig>("[pose]\nvariant = \"stereo\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("stereo"), "{err}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]

        /// The configuration reader takes any mutation of the documented configuration: a
        /// configuration that validates, or a clear error; never a panic.
        #[test]
        fn any_mutation_of_the_readme_config_is_read_or_refused(
            edits in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<char>()), 1..6),
        ) {
            let readme = include_str!("../README.md");
            let start = readme.find("```toml\n").unwrap() + 8;
            let end = start + readme[start..].find("```").unwrap();
            let mut text: Vec<char> = readme[start..end].chars().collect();
            for (at, c) in &edits {
                let i = ((*at * text.len() as f64) as usize).min(text.len() - 1);
                text[i] = *c;
            }
            let text: String = text.into_iter().collect();
            let outcome = std::panic::catch_unwind(|| {
                toml::from_str::<TeleopConfig>(&text).map_err(|e| e.to_string()).and_then(|c| c.validate().map_err(|e| e.to_string()))
            });
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(e)) => proptest::prop_assert!(!e.is_empty()),
                Err(_) => proptest::prop_assert!(false, "the config reader panicked on {text:?}"),
            }
        }
    }

    #[test]
    fn numbers_that_cannot_work_are_refused_before_anything_starts() {
        for (toml, key) in [
            ("[camera]\nrate_hz = -30.0", "camera.rate_hz"),
            ("[camera]\nrate_hz = nan", "camera.rate_hz"),
            ("[camera]\nrate_hz = 0.0", "camera.rate_hz"),
            ("[arm]\nlatency_s = -1.0", "arm.latency_s"),
            ("[pose]\nthreads = 0", "pose.threads"),
            ("[pose]\nthreads = 1000", "pose.threads"),
            ("[supervisor]\nstatus_every_s = 0.0", "supervisor.status_every_s"),
            ("[supervisor]\ndomain = \"a-b\"", "supervisor.domain"),
            ("[camera]\nsource = \"mcap\"", "camera.file"),
            ("[link]\nrole = \"operator\"", "link.peer"),
            ("[link]\npeer = \"10.0.0.2:7447\"", "link.role"),
            ("[link]\nrole = \"robot\"\nlisten = \"0.0.0.0\"", "link.listen"),
        ] {
            let c: TeleopConfig = toml::from_str(toml).unwrap();
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(key), "{toml}: {err}");
        }
    }
}
