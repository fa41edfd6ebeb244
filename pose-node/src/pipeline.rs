//! The hand pipeline (MediaPipe's hand_landmark_tracking_cpu graph): palm detection, region of
//! interest, landmark model; between frames each hand is tracked from its previous landmarks
//! and the palm detector runs only when fewer hands than wanted are tracked.

use crate::crop::{crop_to_tensor, pad_to_aspect, Border};
use crate::geometry::{overlap, rect_from_landmarks, NormRect};
use crate::image::RgbImage;
use crate::landmark::{self, Landmarks};
use crate::models::{model_files, output, Chosen, Model, ModelError, ModelKind, ModelOutputs};
use crate::palm;
use std::path::{Path, PathBuf};

const PRESENCE_THRESHOLD: f32 = 0.5;
/// A detected region overlapping a tracked one by more than this is the same hand.
const SAME_HAND_OVERLAP: f32 = 0.5;

/// One hand found in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hand {
    /// What the landmark model said.
    pub landmarks: Landmarks,
    /// Keypoints in pixels, [column, row].
    pub keypoints_px: [[f32; 2]; 21],
    /// Palm detector score of the detection this track started from.
    pub detection_score: f32,
    /// The region the landmarks were computed in.
    pub rect: NormRect,
}

/// What one frame gave.
#[derive(Debug, Clone, Default)]
pub struct FrameHands {
    /// Hands found, best first.
    pub hands: Vec<Hand>,
    /// Whether the palm detector ran on this frame (else every hand was tracked).
    pub detected: bool,
}

/// The pipeline with its two models (one landmark session per hand, so that the hands' landmark
/// runs go in parallel).
pub struct HandPipeline {
    palm: Model,
    /// Per hand: a landmark session and its input tensor.
    landmarks: Vec<(Model, Vec<f32>)>,
    palm_path: PathBuf,
    landmark_path: PathBuf,
    anchors: Vec<[f32; 2]>,
    max_hands: usize,
    tracks: Vec<(NormRect, f32)>,
    palm_input: Vec<f32>,
}

impl HandPipeline {
    /// Loads the `kind` models from `models_dir` (default: where the set-up put them), each
    /// run as `chosen` says.
    pub fn new(
        kind: ModelKind,
        models_dir: Option<&Path>,
        max_hands: usize,
        chosen: &Chosen,
    ) -> Result<Self, ModelError> {
        let dir = models_dir
            .map(Path::to_path_buf)
            .unwrap_or_else(stage_runtime::paths::models_dir);
        let (palm_file, landmark_file) = model_files(kind);
        let (palm_path, landmark_path) = (dir.join(palm_file), dir.join(landmark_file));
        // The sessions are built at the same time (a restarted pose node is back sooner).
        let (palm, landmarks) = std::thread::scope(|s| {
            let landmarks = s.spawn(|| {
                Model::load_many(
                    &landmark_path,
                    "landmark model",
                    4,
                    chosen.landmark,
                    max_hands.max(1),
                )
            });
            let palm = Model::load(&palm_path, "palm detector", 2, chosen.palm);
            let landmarks = landmarks.join().unwrap_or_else(|_| {
                Err(ModelError::Run {
                    model: "landmark model",
                    message: "its loading thread panicked".into(),
                })
            });
            (palm, landmarks)
        });
        let landmarks = landmarks?
            .into_iter()
            .map(|m| (m, vec![0.0; landmark::INPUT * landmark::INPUT * 3]))
            .collect();
        let palm = palm?;
        Ok(Self {
            palm,
            landmarks,
            palm_path,
            landmark_path,
            anchors: palm::anchors(),
            max_hands: max_hands.max(1),
            tracks: Vec::new(),
            palm_input: vec![0.0; palm::INPUT * palm::INPUT * 3],
        })
    }

    /// Forgets the tracked hands: the next frame runs the palm detector.
    pub fn reset(&mut self) {
        self.tracks.clear();
    }

    /// Finds the hands in `image`. With `track`, hands found in the previous frame are followed
    /// from their landmarks and the palm detector only runs when hands are missing; without,
    /// every frame is a fresh detection (MediaPipe's static image mode).
    pub fn process(&mut self, image: &RgbImage, track: bool) -> Result<FrameHands, ModelError> {
        let (w, h) = (image.width as f32, image.height as f32);
        let mut regions: Vec<(NormRect, f32)> = if track {
            std::mem::take(&mut self.tracks)
        } else {
            Vec::new()
        };
        self.tracks.clear();
        regions.truncate(self.max_hands);
        let tracked = regions.len();
        let detected = tracked < self.max_hands;
        // The tracked hands' landmarks run while the palm detector looks for the missing ones
        // (on a detection frame that is most of the time saved); the new hands' landmarks after.
        let (palms, mut outputs) = {
            let Self {
                palm,
                palm_input,
                anchors,
                palm_path,
                landmarks,
                ..
            } = self;
            let (tracked_sessions, _) = landmarks.split_at_mut(tracked);
            let tracked_regions = &regions[..];
            if detected {
                std::thread::scope(|s| {
                    let others = (tracked > 0)
                        .then(|| s.spawn(move || run_landmarks(tracked_sessions, image, tracked_regions)));
                    let palms = detect_palms(palm, palm_input, anchors, palm_path, image);
                    let outputs = others.map_or_else(Vec::new, |h| {
                        h.join()
                            .unwrap_or_else(|_| (0..tracked).map(|_| Err(thread_panicked())).collect())
                    });
                    (palms, outputs)
                })
            } else {
                (
                    Ok(Vec::new()),
                    run_landmarks(tracked_sessions, image, tracked_regions),
                )
            }
        };
        for palm in palms?.into_iter().take(self.max_hands) {
            let rect = palm::hand_rect(&palm, w, h);
            // A tracked hand takes precedence over a new detection of the same hand.
            if regions.len() < self.max_hands
                && regions
                    .iter()
                    .all(|(r, _)| overlap(r, &rect) <= SAME_HAND_OVERLAP)
            {
                regions.push((rect, palm.score));
            }
        }
        if regions.len() > tracked {
            let sessions = &mut self.landmarks[tracked..regions.len()];
            outputs.extend(run_landmarks(sessions, image, &regions[tracked..]));
        }
        let mut hands = Vec::with_capacity(regions.len());
        for ((rect, detection_score), outputs) in regions.into_iter().zip(outputs) {
            let Some(lm) = self.decode_landmarks(&outputs?, &rect)? else {
                continue;
            };
            let keypoints_px = lm.norm.map(|[x, y]| [x * w, y * h]);
            let next = rect_from_landmarks(&lm.norm, w, h).transformed(w, h, 2.0, 0.0, -0.1, true);
            self.tracks.push((next, detection_score));
            hands.push(Hand {
                landmarks: lm,
                keypoints_px,
                detection_score,
                rect,
            });
        }
        Ok(FrameHands { hands, detected })
    }

    fn decode_landmarks(
        &self,
        outputs: &ModelOutputs,
        rect: &NormRect,
    ) -> Result<Option<Landmarks>, ModelError> {
        let p = &self.landmark_path;
        let presence = output(outputs, "Identity_1", 1, p)?[0];
        if presence < PRESENCE_THRESHOLD {
            return Ok(None);
        }
        let handedness = output(outputs, "Identity_2", 1, p)?[0];
        let lms = output(outputs, "Identity", 63, p)?;
        let world = output(outputs, "Identity_3", 63, p)?;
        Ok(Some(landmark::decode(lms, presence, handedness, world, rect)))
    }
}

fn thread_panicked() -> ModelError {
    ModelError::Run {
        model: "landmark model",
        message: "its inference thread panicked".into(),
    }
}

fn crop_failed(model: &'static str, e: &opencv::Error) -> ModelError {
    ModelError::Run {
        model,
        message: format!("cannot crop its input from the frame (OpenCV: {e})"),
    }
}

/// The palm detector on the whole image (letterboxed to its square input).
fn detect_palms(
    model: &mut Model,
    input: &mut [f32],
    anchors: &[[f32; 2]],
    path: &Path,
    image: &RgbImage,
) -> Result<Vec<palm::Palm>, ModelError> {
    let mut rect = NormRect::WHOLE;
    let pad = pad_to_aspect(&mut rect, image, palm::INPUT, palm::INPUT);
    crop_to_tensor(image, &rect, palm::INPUT, palm::INPUT, Border::Zero, input)
        .map_err(|e| crop_failed("palm detector", &e))?;
    let outputs = model.run(input, palm::INPUT)?;
    let boxes = output(&outputs, "Identity", palm::ANCHORS * palm::COORDS, path)?;
    let scores = output(&outputs, "Identity_1", palm::ANCHORS, path)?;
    let palms = palm::weighted_nms(palm::decode(boxes, scores, anchors));
    Ok(palms
        .into_iter()
        .map(|p| palm::remove_letterbox(p, pad))
        .collect())
}

/// The landmark model's outputs for each region, one session each: the first on this thread,
/// the others each on a thread of its own at the same time (each hand's crop with it).
fn run_landmarks(
    sessions: &mut [(Model, Vec<f32>)],
    image: &RgbImage,
    regions: &[(NormRect, f32)],
) -> Vec<Result<ModelOutputs, ModelError>> {
    let one = |(model, input): &mut (Model, Vec<f32>), rect: &NormRect| {
        // Regions are square in pixels, so the crop needs no letterbox.
        crop_to_tensor(
            image,
            rect,
            landmark::INPUT,
            landmark::INPUT,
            Border::Replicate,
            input,
        )
        .map_err(|e| crop_failed("landmark model", &e))?;
        model.run(input, landmark::INPUT)
    };
    let n = regions.len().min(sessions.len());
    let Some((first, rest)) = sessions[..n].split_first_mut() else {
        return Vec::new();
    };
    std::thread::scope(|s| {
        let others: Vec<_> = rest
            .iter_mut()
            .zip(&regions[1..])
            .map(|(session, (rect, _))| s.spawn(move || one(session, rect)))
            .collect();
        let mut out = vec![one(first, &regions[0].0)];
        out.extend(
            others
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(thread_panicked()))),
        );
        out
    })
}
