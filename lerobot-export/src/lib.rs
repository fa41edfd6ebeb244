//! lerobot-export: rgbd-teleop's MCAP recordings as LeRobot v3 datasets (`teleop export
//! lerobot`). Each recording is one episode: the span while the operator drove the arm,
//! resampled to the dataset's rate on the capture clock ([`timeline`]); `observation.state`
//! (joints, end-effector pose, gripper), `action` (the commanded target pose and gripper) and
//! the indices in parquet ([`tables`]); each recorded camera as an H.264 video ([`video`]);
//! `meta/info.json`, `meta/tasks.parquet`, `meta/episodes/`, `meta/stats.json` ([`stats`]).
#![warn(missing_docs)]

pub mod episodes;
pub mod export;
pub mod stats;
pub mod tables;
pub mod timeline;
pub mod video;

pub use export::{export, ExportError, ExportOptions, ExportSummary};
