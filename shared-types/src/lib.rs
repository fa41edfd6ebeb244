//! The contract between the rgbd-teleop processes, and nothing else: every message that crosses
//! a process boundary (plain `#[repr(C)]` data, fixed size, marked `ZeroCopySend` for iceoryx2),
//! the files more than one process reads (the operator-frame calibration), and the choices more
//! than one process names. No I/O beyond reading and writing those files: the transport that
//! carries the messages is the `transport` crate, what every process does at its edge is
//! `stage-runtime`, the tasks' scenes are `task-scenes`.
//!
//! The pipeline is `camera-node -> pose-node -> correspondence-node -> arm-bridge`. Each stage
//! publishes one stream; every message carries the frame it derives from (the camera's session
//! and the frame's number, [`message::FrameId`]), the frame's capture time and the publish time
//! of each stage it passed ([`message::StageStamps`]), so any downstream reader can compute
//! per-stage and end-to-end latency, across camera restarts.
//!
//! # Examples
//!
//! ```
//! use shared_types::frame::FrameFormat;
//! use shared_types::hands::HandPoses;
//!
//! // A 640x480 RGB-D frame's payload: colour, then 16-bit depth.
//! let format = FrameFormat::rgbd(640, 480);
//! assert_eq!(format.color_bytes(), 640 * 480 * 3);
//! // Messages are plain data: a default one holds no hand.
//! let poses = HandPoses::default();
//! assert!(!poses.left.is_present() && !poses.right.is_present());
//! ```
#![warn(missing_docs)]

pub mod arm;
pub mod calibration;
pub mod command;
pub mod config;
pub mod control;
pub mod frame;
pub mod geometry;
pub mod hands;
pub mod message;
pub mod operator;
pub mod scene;
pub mod sequence;
pub mod text;
mod zero_copy;

pub use message::{FrameId, MessageError, MessageHeader, Stage, StageStamps, Tag, MESSAGE_VERSION};
