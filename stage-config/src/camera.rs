//! camera-node's settings for a stream (not its one-off `--dump`, `--record`, `--strokes`).

use clap::Args;
use serde::{Deserialize, Serialize};
use shared_types::config::{CameraSource, Performance};
use std::path::PathBuf;
use task_scenes::Task;

/// What camera-node publishes and how.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Where frames come from.
    #[arg(long, value_enum, default_value_t = CameraSource::Synthetic)]
    pub source: CameraSource,
    /// Input file (recordings).
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Publish at this rate (Hz) instead of the source's own.
    #[arg(long = "rate", allow_negative_numbers = true)]
    pub rate_hz: Option<f64>,
    /// Start again at the end of the source.
    #[arg(long = "loop")]
    pub looping: bool,
    /// The camera delivers mirrored (selfie-view) images: marks every frame so, and pose-node
    /// reads handedness accordingly.
    #[arg(long)]
    pub mirrored: bool,
    /// Webcam device for --source v4l2 (/dev/videoN or N).
    #[arg(long, default_value = "0")]
    pub device: String,
    /// Webcam frame size WxH.
    #[arg(long, default_value = "640x480", value_parser = stage_runtime::cli::parse_size)]
    pub size: (u32, u32),
    /// How the synthetic operator performs: the fixed script, or following the calibration
    /// wizard's prompts (then the task once calibrated).
    #[arg(long, value_enum, default_value_t = Performance::Fixed)]
    pub performance: Performance,
    /// The synthetic operator performs this task closed loop once calibrated (with
    /// --performance follow-wizard): it watches the arm state and moves its hands to do the
    /// task (arm-bridge must run the same task's scene).
    #[arg(long, value_enum, requires = "performance")]
    pub task: Option<Task>,
    /// The correspondence's coarse alpha, as the operator knows it (--task).
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    pub alpha_coarse: f64,
    /// The correspondence's fine alpha, as the operator knows it (--task).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    pub alpha_fine: f64,
    /// The correspondence uses this one alpha (no fine mode, no clutch), as in the paper's
    /// ablation or in dual-arm mode (--task dual-arm needs it); the operator knows it (--task).
    #[arg(long, allow_negative_numbers = true)]
    pub constant_alpha: Option<f64>,
    /// Seed of the operator's tremor and motion errors (--task).
    #[arg(long, default_value_t = 7)]
    pub operator_seed: u64,
    /// The operator gives up the task after this many seconds (--task).
    #[arg(long = "time-limit", default_value_t = 240.0, allow_negative_numbers = true)]
    pub time_limit_s: f64,
}

crate::defaults_from_clap!(CameraConfig);
