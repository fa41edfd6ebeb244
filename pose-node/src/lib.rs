//! pose-node: the system's eyes. MediaPipe's hand pipeline (palm detector, landmark model) on
//! ONNX Runtime, followed by the wrist's 3D position from the depth image (or, for RGB-only
//! cameras, from the hand's apparent size) and its orientation.
//!
//! The cores ([`pipeline`], [`wrist`], [`palm`], [`geometry`], [`crop`]) take plain values and
//! do no I/O; [`node`] wires them to the frame and hand-pose streams.
#![warn(missing_docs)]

pub mod bench;
pub mod cli;
pub mod crop;
pub mod estimator;
pub mod geometry;
pub mod image;
pub mod landmark;
pub mod models;
pub mod node;
pub mod offline;
#[cfg(feature = "openvino")]
pub mod openvino_backend;
pub mod output;
pub mod pace;
pub mod palm;
pub mod pipeline;
pub mod wrist;
