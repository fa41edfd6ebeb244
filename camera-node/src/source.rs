//! What every frame source provides: a fixed format and intrinsics, and frames written straight
//! into the buffers it is given (shared memory when streaming, a scratch buffer when dumping).
//! A scripted source also says what its operator did in each frame ([`OperatorTruth`]) and may
//! react to what the pipeline shows the operator ([`Feedback`]).

use shared_types::arm::ArmStates;
use shared_types::calibration::CalibrationStatus;
use shared_types::frame::{FrameFormat, Intrinsics};
use shared_types::operator::Phase;

/// The scripted operator in one frame: the ground truth tests and the supervisor compare with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorTruth {
    /// What the operator is doing.
    pub phase: Phase,
    /// Right wrist, camera frame, metres (`None` when not drawn: out of the frame).
    pub right_wrist: Option<[f64; 3]>,
    /// Left wrist (`None` when not drawn).
    pub left_wrist: Option<[f64; 3]>,
    /// Right thumb-index pinch, 0 open .. 1 closed.
    pub right_pinch: f64,
    /// Left thumb-pinky pinch, 0 open .. 1 closed.
    pub left_pinch: f64,
}

/// One produced frame's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInfo {
    /// Time of the frame within its source (recording time, script time), seconds from the start.
    pub source_time_s: f64,
    /// What the scripted operator did (scripted sources only).
    pub operator: Option<OperatorTruth>,
}

/// What the pipeline shows the operator, for a scripted operator that reacts like a person
/// watching the display.
#[derive(Debug, Clone, Copy)]
pub enum Feedback<'a> {
    /// The calibration wizard's prompt and state.
    Wizard(&'a CalibrationStatus),
    /// The arm's state.
    Arm(&'a ArmStates),
}

/// A frame source could not produce a frame.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The input file is missing or unreadable.
    #[error("cannot open {path}: {reason}")]
    Open {
        /// The file or device.
        path: String,
        /// Why.
        reason: String,
    },
    /// The input is truncated or corrupt.
    #[error("{path} is not a valid {format} ({reason})")]
    Corrupt {
        /// The file.
        path: String,
        /// Expected format.
        format: &'static str,
        /// What was wrong.
        reason: String,
    },
    /// No camera device.
    #[error("no camera at {device}: {reason} (list cameras with `v4l2-ctl --list-devices`)")]
    NoDevice {
        /// Device path or index.
        device: String,
        /// Why.
        reason: String,
    },
    /// A recording could not be replayed.
    #[error(transparent)]
    Recording(#[from] recording::ReadError),
    /// Assets the synthetic operator needs are missing.
    #[error(transparent)]
    Missing(#[from] stage_runtime::paths::MissingInstall),
    /// OpenCV failed.
    #[error("OpenCV failed: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// A source of RGB(-D) frames.
pub trait FrameSource {
    /// The frame size and whether depth is delivered.
    fn format(&self) -> FrameFormat;
    /// Colour intrinsics.
    fn intrinsics(&self) -> Intrinsics;
    /// Metres per depth unit.
    fn depth_scale_m(&self) -> f64;
    /// The source's own frame rate, Hz (recordings: the recorded rate).
    fn rate_hz(&self) -> f64;
    /// Whether the colour image is mirrored left-right (a selfie-view webcam).
    fn mirrored(&self) -> bool {
        false
    }
    /// Writes the next frame; `None` at the end of a finite source.
    fn next_frame(
        &mut self,
        color: &mut [u8],
        depth: Option<&mut [u16]>,
    ) -> Result<Option<FrameInfo>, SourceError>;
    /// Starts again from the first frame (for `--loop`).
    fn rewind(&mut self) -> Result<(), SourceError>;
    /// Whether the source reacts to [`Feedback`] (a scripted operator following the wizard).
    fn wants_feedback(&self) -> bool {
        false
    }
    /// Shows the source what the pipeline shows the operator.
    fn feedback(&mut self, _feedback: Feedback<'_>) {}
}
