//! The contract between the rgbd-teleop processes: every message that crosses a process
//! boundary, the iceoryx2 transport that carries it, the files more than one process reads
//! (the operator-frame calibration), the choices more than one process names, and where the
//! set-up scripts put the libraries and models the nodes load.
//!
//! The pipeline is `camera-node -> pose-node -> correspondence-node -> arm-bridge`. Each stage
//! publishes one stream; every message carries the frame it derives from (the camera's session
//! and the frame's number, [`message::FrameId`]), the frame's capture time and the publish time
//! of each stage it passed ([`message::StageStamps`]), so any downstream reader can compute
//! per-stage and end-to-end latency, across camera restarts.
//!
//! # Examples
//!
//! ```no_run
//! use shared_types::transport::{TeleopNode, FramePublisher};
//! use shared_types::frame::{FrameFormat, Intrinsics};
//!
//! let node = TeleopNode::new("camera-node").unwrap();
//! let format = FrameFormat::rgbd(640, 480);
//! let mut publisher = FramePublisher::new(&node, format).unwrap();
//! let intrinsics = Intrinsics { fx: 615.0, fy: 615.0, cx: 320.0, cy: 240.0 };
//! publisher
//!     .publish(7, intrinsics, 0.001, |color, depth| {
//!         color.fill(128);
//!         if let Some(depth) = depth {
//!             depth.fill(1000);
//!         }
//!     })
//!     .unwrap();
//! ```
#![warn(missing_docs)]

pub mod arm;
pub mod calibration;
pub mod cli;
pub mod command;
pub mod config;
pub mod control;
pub mod crash;
pub mod frame;
pub mod hands;
pub mod lag;
pub mod message;
pub mod operator;
pub mod paths;
pub mod process;
pub mod sequence;
pub mod stats;
pub mod task;
pub mod text;
pub mod time;
pub mod transport;

pub use message::{FrameId, MessageError, MessageHeader, Stage, StageStamps, MESSAGE_VERSION};
