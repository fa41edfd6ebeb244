//! The names and sizes of every stream, in one place.

/// Colour + depth frames from the operator camera (camera-node or the RealSense process).
pub const FRAMES: &str = "rgbd-teleop/camera/frames";
/// The scripted operator's ground truth, one message per frame it renders.
pub const OPERATOR: &str = "rgbd-teleop/camera/operator";
/// Hand poses from pose-node.
pub const HANDS: &str = "rgbd-teleop/pose/hands";
/// End-effector commands from correspondence-node.
pub const COMMANDS: &str = "rgbd-teleop/correspondence/commands";
/// Requests to the calibration wizard in correspondence-node.
pub const CALIBRATION_REQUESTS: &str = "rgbd-teleop/correspondence/calibration/requests";
/// The calibration wizard's state.
pub const CALIBRATION_STATUS: &str = "rgbd-teleop/correspondence/calibration/status";
/// Arm state from arm-bridge.
pub const ARM_STATE: &str = "rgbd-teleop/arm/state";
/// The simulated scene's joint coordinates, for the render node (arm-bridge --render).
pub const SCENE: &str = "rgbd-teleop/arm/scene";
/// The wrist camera's frames (rendered by the simulated arm, or a camera on the real one).
pub const ROBOT_WRIST_FRAMES: &str = "rgbd-teleop/robot/wrist/frames";
/// The tripod camera's frames (over the workspace).
pub const ROBOT_TRIPOD_FRAMES: &str = "rgbd-teleop/robot/tripod/frames";

/// Requests to the supervisor.
pub const SUPERVISOR: &str = "rgbd-teleop/supervisor/requests";

/// Appended to a stream's name to name its event (wake-up) service.
pub const EVENT_SUFFIX: &str = "/notify";

/// Subscribers one stream admits (the next stage, a recorder, a monitor, the console, a
/// benchmark, a Python client, spares).
pub const MAX_SUBSCRIBERS: usize = 8;
/// Publishers one stream admits: two, so a replacement node can come up before the old one is
/// gone during a swap, plus one for a tool (a policy, a test) that takes over.
pub const MAX_PUBLISHERS: usize = 3;
/// Notifiers one stream's event service admits: its publishers, the supervisor's wake-ups and
/// a spare.
pub const MAX_NOTIFIERS: usize = MAX_PUBLISHERS + 2;
/// Largest buffer a subscriber may ask for on the small-message streams (a recorder that must
/// not miss a sample asks for this; a pipeline stage asks for 1).
pub const MAX_BUFFER: usize = 64;
/// Largest buffer a frame subscriber may ask for.
pub const MAX_FRAME_BUFFER: usize = 4;
/// Samples a frame subscriber may hold at once.
pub const MAX_BORROWED_FRAMES: usize = 2;
