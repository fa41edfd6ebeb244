//! From an image (and depth) to hand poses: the pipeline's hands, each given its physical side,
//! its wrist position (depth or monocular variant) and orientation.

use crate::image::{DepthImage, RgbImage};
use crate::landmark::Label;
use crate::models::{
    openvino_available, Chosen, CpuInfo, Inference, InferenceBackend, ModelError, ModelKind,
};
use crate::pipeline::{Hand, HandPipeline};
use crate::wrist::{self, WristPosition};
use nalgebra::Matrix3;
use shared_types::frame::Intrinsics;
use shared_types::hands::DepthSource;
use std::path::Path;

pub use shared_types::config::PoseVariant as Variant;

/// The operator's physical hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Left hand.
    Left,
    /// Right hand.
    Right,
}

/// Settings of the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// Model pair.
    pub model: ModelKind,
    /// Depth or monocular.
    pub variant: Variant,
    /// Whether the camera delivers a mirrored (selfie) image. MediaPipe's labels are right for a
    /// mirrored image; for an ordinary camera facing the operator (a RealSense, the default)
    /// MediaPipe's "Left" is the operator's right hand.
    pub mirrored: bool,
    /// The monocular variant's per-operator constant C.
    pub hand_size_c: f64,
    /// Hands to look for (1 or 2).
    pub max_hands: usize,
    /// Follow hands between frames (video) instead of detecting in every frame (photos).
    pub track: bool,
    /// Backend, precision and threads per model (1 thread: the other cores stay free for the
    /// other stages); `auto` is decided when the models load ([`Estimator::chosen`]).
    pub inference: Inference,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            model: ModelKind::Full,
            variant: Variant::Depth,
            mirrored: false,
            hand_size_c: 1.0,
            max_hands: 2,
            track: true,
            inference: Inference::threads(1),
        }
    }
}

impl EstimatorConfig {
    /// The defaults for images that are not a video: each one detected on its own, no track
    /// carried from the last.
    pub fn still_images() -> Self {
        Self {
            track: false,
            ..Self::default()
        }
    }
}

/// One estimated hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEstimate {
    /// The pipeline's output.
    pub hand: Hand,
    /// The physical hand.
    pub side: Side,
    /// Wrist position, when measured.
    pub wrist: Option<WristPosition>,
    /// Which measurement gave `wrist`.
    pub depth_source: DepthSource,
    /// Wrist orientation in the camera frame.
    pub rotation: Option<Matrix3<f64>>,
}

/// The estimator: pipeline plus 3D.
pub struct Estimator {
    pipeline: HandPipeline,
    config: EstimatorConfig,
    chosen: Chosen,
}

impl Estimator {
    /// Loads the models, on what [`Inference::choose`] decides for this machine. With the
    /// backend left to `auto`, an OpenVINO that will not load is logged and ONNX Runtime runs.
    pub fn new(config: EstimatorConfig, models_dir: Option<&Path>) -> Result<Self, ModelError> {
        let cpu = CpuInfo::this_machine();
        let mut chosen = config.inference.choose(&cpu, openvino_available())?;
        let load = |chosen: &Chosen| HandPipeline::new(config.model, models_dir, config.max_hands, chosen);
        let pipeline = match load(&chosen) {
            Err(e @ ModelError::OpenvinoRuntime { .. })
                if config.inference.backend == InferenceBackend::Auto =>
            {
                tracing::warn!("{e}: the hand models run on ONNX Runtime instead");
                chosen = config
                    .inference
                    .choose(&cpu, Err(format!("would not load ({e})")))?;
                load(&chosen)?
            }
            loaded => loaded?,
        };
        Ok(Self {
            pipeline,
            config,
            chosen,
        })
    }

    /// What runs the models, and why.
    pub fn chosen(&self) -> &Chosen {
        &self.chosen
    }

    /// The settings.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Switches the variant (the monocular constant stays).
    pub fn set_variant(&mut self, variant: Variant) {
        self.config.variant = variant;
    }

    /// Says whether the frames are mirrored (a selfie view): the frame header's flag, frame by
    /// frame, decides which physical hand MediaPipe's labels mean.
    pub fn set_mirrored(&mut self, mirrored: bool) {
        self.config.mirrored = mirrored;
    }

    /// The physical side of a MediaPipe label for this camera.
    pub fn side_of(&self, label: Label) -> Side {
        let label = if self.config.mirrored {
            label
        } else {
            label.opposite()
        };
        match label {
            Label::Left => Side::Left,
            Label::Right => Side::Right,
        }
    }

    /// Estimates the hands in one frame; the second value says whether the palm detector ran.
    pub fn estimate(
        &mut self,
        image: &RgbImage,
        depth: Option<&DepthImage>,
        k: &Intrinsics,
    ) -> Result<(Vec<HandEstimate>, bool), ModelError> {
        let frame = self.pipeline.process(image, self.config.track)?;
        let mut out: Vec<HandEstimate> = frame
            .hands
            .into_iter()
            .map(|hand| {
                let lm = &hand.landmarks;
                let (wrist, source) = match (self.config.variant, depth) {
                    (Variant::Depth, Some(depth)) => {
                        match wrist::from_depth(&hand.keypoints_px, &lm.world_m, depth, k) {
                            Some(w) => (Some(w), DepthSource::Depth),
                            None => (None, DepthSource::None),
                        }
                    }
                    (Variant::Depth, None) => (None, DepthSource::None),
                    (Variant::Mono, _) => {
                        match wrist::from_hand_size(
                            &hand.keypoints_px,
                            &lm.world_m,
                            k,
                            self.config.hand_size_c,
                        ) {
                            Some(w) => (Some(w), DepthSource::Mono),
                            None => (None, DepthSource::None),
                        }
                    }
                };
                HandEstimate {
                    side: self.side_of(lm.label),
                    wrist,
                    depth_source: source,
                    rotation: wrist::orientation(&lm.world_m),
                    hand,
                }
            })
            .collect();
        resolve_sides(&mut out, self.config.mirrored);
        Ok((out, frame.detected))
    }
}

/// Two hands with the same side: the more confident keeps it, the other takes the other side
/// when the image position agrees (for a camera facing the operator, their right hand appears
/// on the image's left unless mirrored); otherwise the less confident one is dropped.
fn resolve_sides(hands: &mut Vec<HandEstimate>, mirrored: bool) {
    if hands.len() != 2 || hands[0].side != hands[1].side {
        return;
    }
    let (a, b) = if hands[0].hand.landmarks.label_score >= hands[1].hand.landmarks.label_score {
        (0, 1)
    } else {
        (1, 0)
    };
    let x = |i: usize| hands[i].hand.keypoints_px[0][0];
    let other = match hands[a].side {
        Side::Left => Side::Right,
        Side::Right => Side::Left,
    };
    // Operator's right hand: image left (smaller x) for a non-mirrored camera.
    let b_is_left_in_image = x(b) < x(a);
    let fits = match (other, mirrored) {
        (Side::Right, false) | (Side::Left, true) => b_is_left_in_image,
        (Side::Left, false) | (Side::Right, true) => !b_is_left_in_image,
    };
    if fits {
        hands[b].side = other;
    } else {
        hands.remove(b);
    }
}
