//! rgbd-teleop's recordings: one MCAP file per run, every stream of the pipeline in it, with
//! Foxglove's schemas where Foxglove has one (images, calibration, poses, transforms) and JSON
//! elsewhere, each message logged at the capture time of the camera frame it derives from.
//!
//! - [`topics`]: the topic table (names, encodings, what each holds);
//! - [`writer`]: [`writer::McapWriter`], the Foxglove-schema writers, and
//!   [`writer::McapWriter::write_hands`] and its siblings that turn each stream message into
//!   its topic's form;
//! - [`codec`]: colour as H.264 or JPEG, depth lossless as RVL, and back;
//! - [`encoders`]: the encoder threads that keep compression off the recorder's path;
//! - [`reader`]: [`reader::RecordingReader`], a streaming reader (bounded memory, frames decoded
//!   on demand) that recovers what a truncated file holds, and [`reader::FrameReplay`], the
//!   camera frames of a recording in order.
//!
//! # Examples
//!
//! ```no_run
//! use recording::reader::RecordingReader;
//!
//! let mut reader = RecordingReader::open(std::path::Path::new("run.mcap")).unwrap();
//! while let Some(msg) = reader.next_message().unwrap() {
//!     println!("{} at {} ns: {} bytes", msg.topic, msg.log_time_ns, msg.data.len());
//! }
//! if let Some(cut) = reader.truncation() {
//!     eprintln!("{cut}");
//! }
//! ```
#![warn(missing_docs)]

pub mod codec;
pub mod encoders;
pub mod reader;
pub mod reencode;
pub mod topics;
pub mod writer;

pub use reader::{FrameReplay, ReadError, RecordedMessage, RecordingReader, Truncation};
pub use writer::{McapWriter, WriteError};

/// A Foxglove timestamp from nanoseconds.
pub fn stamp(ns: u64) -> foxglove::messages::Timestamp {
    foxglove::messages::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}
