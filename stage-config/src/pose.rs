//! pose-node's estimator settings (shared by `run`, `infer` and `bench`).

use clap::Args;
use serde::{Deserialize, Serialize};
use shared_types::config::{InferenceBackend, ModelKind, PoseVariant, Precision};
use std::path::PathBuf;

/// How pose-node finds hands and measures the wrist.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// Wrist depth from the depth image, or from the hand's apparent size (RGB only).
    #[arg(long, value_enum, default_value_t = PoseVariant::Depth)]
    pub variant: PoseVariant,
    /// MediaPipe model pair: full (more accurate) or lite (faster).
    #[arg(long, value_enum, default_value_t = ModelKind::Full)]
    pub model: ModelKind,
    /// Monocular variant: the operator's hand-size constant C (1 = the model's average hand;
    /// calibrate it with `pose-node calibrate-mono`).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub hand_size_c: f64,
    /// Hands to look for.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub max_hands: u8,
    /// Folder with the ONNX models (default: where scripts/setup.sh put them).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Inference threads per model. 1 (the default) leaves the other cores to the other
    /// stages; on a 2-core machine 2 threads make the palm detector ~20% faster when idle.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=16))]
    pub threads: u8,
    /// Inference library: auto (the default: OpenVINO where it is built in, as by default, and
    /// installed, else ONNX Runtime), ort (ONNX Runtime) or openvino.
    #[arg(long, value_enum, default_value_t = InferenceBackend::Auto)]
    pub backend: InferenceBackend,
    /// Arithmetic: auto (the default: mixed on CPUs with AMX or AVX512-BF16, f32 elsewhere;
    /// both within 0.5 px of MediaPipe), f32, mixed (OpenVINO: the landmark model's body in
    /// bf16, its first layers, its head and the palm detector in f32), bf16 (OpenVINO, both
    /// models wholly: fastest, keypoints 0.8 px from MediaPipe's) or bf16-palm (the palm
    /// detector alone); `pose-node bench` measures each.
    #[arg(long, value_enum, default_value_t = Precision::Auto)]
    pub precision: Precision,
    /// `run`: how long (ms) a frame that arrives while another is being posed may wait its
    /// turn. While the node keeps up with the camera on average, frames that waited at most
    /// this long are posed in order: a slow frame delays the next few a little, and none is
    /// lost (a 60 Hz camera keeps every frame). A longer backlog is skipped for the newest
    /// frame, and so is every backlog while the node cannot keep up (a busy machine). 0:
    /// always the newest frame, skipping the rest.
    #[arg(long, default_value_t = 50.0, value_name = "MS")]
    pub max_wait_ms: f64,
}

crate::defaults_from_clap!(PoseConfig);

/// The `max_wait_ms` that make sense, ms: up to a second behind a slow frame.
pub const MAX_WAIT_MS: std::ops::RangeInclusive<f64> = 0.0..=1000.0;

/// A pose configuration out of its range (the flags' own ranges, checked again for a
/// handed-over file, which clap never sees).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseConfigError {
    /// `threads` is not 1..=16.
    #[error("threads = {0}: give 1 to 16 inference threads per model")]
    Threads(u8),
    /// `max_hands` is not 1 or 2.
    #[error("max_hands = {0}: look for 1 or 2 hands")]
    MaxHands(u8),
    /// `max_wait_ms` is not 0..=1000.
    #[error("max_wait_ms = {0}: give 0 to 1000 ms (0: always the newest frame)")]
    MaxWait(f64),
}

impl PoseConfig {
    /// Checks the ranges the flags enforce.
    pub fn validate(&self) -> Result<(), PoseConfigError> {
        if !(1..=16).contains(&self.threads) {
            return Err(PoseConfigError::Threads(self.threads));
        }
        if !(1..=2).contains(&self.max_hands) {
            return Err(PoseConfigError::MaxHands(self.max_hands));
        }
        if !MAX_WAIT_MS.contains(&self.max_wait_ms) {
            return Err(PoseConfigError::MaxWait(self.max_wait_ms));
        }
        Ok(())
    }
}
