//! camera-node: where frames come from. Sources ([`source::FrameSource`]) write each frame
//! straight into the buffer they are handed; [`publish`] hands them shared memory, [`dump`]
//! files or a recording. [`open`] picks the source a command line or configuration names.
#![warn(missing_docs)]

pub mod cli;
pub mod dump;
pub mod mcap_replay;
pub mod publish;
pub mod realsense_bag;
pub mod source;
pub mod synthetic;
pub mod v4l2;

use shared_types::config::CameraSource;
use source::{FrameSource, SourceError};
use std::path::PathBuf;

/// Everything that chooses and sets up a source.
#[derive(Debug, Clone)]
pub struct SourceSpec {
    /// Which source.
    pub source: CameraSource,
    /// Input file (recordings).
    pub file: Option<PathBuf>,
    /// Webcam device (`/dev/videoN` or N).
    pub device: String,
    /// Webcam frame size.
    pub size: (u32, u32),
    /// How the synthetic operator performs.
    pub performance: synthetic::operator::Performance,
    /// The task the synthetic operator performs closed loop (none: the script's own task).
    pub task: Option<synthetic::operator::TaskSpec>,
}

/// Why a source cannot be opened from a spec.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The spec is inconsistent.
    #[error("{0}")]
    Usage(String),
    /// The source failed to open.
    #[error(transparent)]
    Source(#[from] SourceError),
}

/// Opens the source `spec` names.
pub fn open(spec: &SourceSpec) -> Result<Box<dyn FrameSource>, OpenError> {
    let need_file = |what: &str| {
        spec.file
            .clone()
            .ok_or_else(|| OpenError::Usage(format!("--source {what} needs --file PATH")))
    };
    Ok(match spec.source {
        CameraSource::Synthetic => {
            if spec.file.is_some() {
                return Err(OpenError::Usage(
                    "--file is not used by the synthetic source".into(),
                ));
            }
            Box::new(synthetic::SyntheticSource::new(
                synthetic::script::Script::new(),
                spec.performance,
                spec.task,
            )?)
        }
        CameraSource::RealsenseBag => {
            Box::new(realsense_bag::RealSenseBag::open(&need_file("realsense-bag")?)?)
        }
        CameraSource::Mcap => Box::new(mcap_replay::McapSource::open(&need_file("mcap")?)?),
        CameraSource::V4l2 => Box::new(v4l2::Webcam::open(&spec.device, spec.size.0, spec.size.1, None)?),
        CameraSource::Realsense => {
            return Err(OpenError::Usage(
                "a live RealSense is streamed by scripts/realsense-camera, not camera-node \
                 (teleop run starts it for camera.source = \"realsense\")"
                    .into(),
            ))
        }
    })
}
