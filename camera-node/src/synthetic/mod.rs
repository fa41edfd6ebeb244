//! The synthetic source: a scripted operator in front of a virtual RGB-D camera (640x480,
//! RealSense D435-like intrinsics), made of real hand photos (Debian's opencv-doc) over a real
//! background photo, with a consistent depth image and per-frame ground truth.
//!
//! The operator's right hand is opencv-doc's handDst.jpg mirrored, the left hand handSrc.jpg
//! (MediaPipe labels them "Left" and "Right" on these photos; for this non-mirrored camera
//! those are the operator's right and left hands). Both are turned fingers-up.
//!
//! The pinch gestures (right thumb-index for the gripper, left thumb-pinky for the clutch) are
//! made by curling the finger bone by bone ([`gesture`]), at five levels from open to closed.

pub mod cache;
pub mod closed_loop;
pub mod gesture;
pub mod operator;
pub mod render;
pub mod script;
pub mod sprite;

use crate::source::{Feedback, FrameInfo, FrameSource, OperatorTruth, SourceError};
use operator::{Operator, Performance, TaskSpec};
use render::{draw, draw_forearm, place, sense, WALL_M};
use script::Script;
use shared_types::frame::{FrameFormat, Intrinsics};
use sprite::{reference_landmarks, Sprite};

/// Frame size of the virtual camera.
pub const WIDTH: usize = 640;
/// Frame height.
pub const HEIGHT: usize = 480;
/// Frame rate, Hz.
pub const RATE_HZ: f64 = 30.0;
/// Metres per depth unit (a RealSense's default).
pub const DEPTH_SCALE_M: f64 = 0.001;

/// Which way to turn a photo so the fingers point up.
#[derive(Clone, Copy)]
enum Turn {
    Counterclockwise,
    Clockwise,
}

/// Loads a photo, mirrors and turns it, and moves its landmarks with it.
fn load_hand(
    name: &str,
    mirror: bool,
    turn: Turn,
    reference: &serde_json::Value,
) -> Result<Sprite, SourceError> {
    use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
    let path = stage_runtime::paths::require(
        stage_runtime::paths::data_dir().join("photos").join(name),
        "hand photo",
    )?;
    let ref_path = stage_runtime::paths::data_dir().join("reference/mediapipe_hands.json");
    let key = if mirror {
        format!("{name} flipped")
    } else {
        name.to_owned()
    };
    let (kp, world) = reference_landmarks(reference, &key, &ref_path)?;
    let bgr = opencv::imgcodecs::imread(path.to_str().unwrap_or_default(), opencv::imgcodecs::IMREAD_COLOR)?;
    if bgr.empty() {
        return Err(SourceError::Open {
            path: path.display().to_string(),
            reason: "not an image".into(),
        });
    }
    let (w, h) = (f64::from(bgr.cols()), f64::from(bgr.rows()));
    let mut img = bgr;
    if mirror {
        let mut f = Mat::default();
        opencv::core::flip(&img, &mut f, 1)?;
        img = f;
    }
    let mut turned = Mat::default();
    let code = match turn {
        Turn::Counterclockwise => opencv::core::ROTATE_90_COUNTERCLOCKWISE,
        Turn::Clockwise => opencv::core::ROTATE_90_CLOCKWISE,
    };
    opencv::core::rotate(&img, &mut turned, code)?;
    let mut rgb = Mat::default();
    opencv::imgproc::cvt_color(&turned, &mut rgb, opencv::imgproc::COLOR_BGR2RGB, 0)?;
    // The reference keypoints already describe the mirrored photo for the "flipped" key.
    let kp = kp.map(|[x, y]| match turn {
        Turn::Counterclockwise => [y, w - 1.0 - x],
        Turn::Clockwise => [h - 1.0 - y, x],
    });
    let world = world.map(|[x, y, z]| match turn {
        Turn::Counterclockwise => [y, -x, z],
        Turn::Clockwise => [-y, x, z],
    });
    Sprite::new(
        rgb.data_bytes()?.to_vec(),
        rgb.cols() as usize,
        rgb.rows() as usize,
        kp,
        world,
    )
}

/// Loads MediaPipe's reference landmarks for the photos (installed by scripts/setup.sh).
pub fn reference() -> Result<(std::path::PathBuf, serde_json::Value), SourceError> {
    let ref_path = stage_runtime::paths::require(
        stage_runtime::paths::data_dir().join("reference/mediapipe_hands.json"),
        "MediaPipe reference landmarks",
    )?;
    let text = std::fs::read_to_string(&ref_path).map_err(|e| SourceError::Open {
        path: ref_path.display().to_string(),
        reason: e.to_string(),
    })?;
    let reference = serde_json::from_str(&text).map_err(|e| SourceError::Corrupt {
        path: ref_path.display().to_string(),
        format: "JSON",
        reason: e.to_string(),
    })?;
    Ok((ref_path, reference))
}

/// How far the thumb and pinky curl at the full clutch, of the curl that lays their tips on
/// each other: at the full curl the two tips overlap on the palm and MediaPipe's landmark
/// model loses them (measured, tracking mode, held for 1.5 s at five depths 0.75-0.95 m:
/// 62% of frames read as a clutch, 6% without the hand); at 0.8 the pads meet with the tips
/// 0.2 hand sizes apart, as a real thumb-pinky pinch does, and 100% read as one (0.75: 100%,
/// 0.65: 100% but 0.39 apart, above the 0.35 threshold in the sprite itself).
pub const CLUTCH_CURL: f64 = 0.8;

/// The hands at pinch levels 0, 1/4, .. 1, as [`Sprites`].
pub fn build_sprites(reference: &serde_json::Value) -> Result<Sprites, SourceError> {
    // Both photos show the hand horizontally, wrist at the left edge: the unmirrored one
    // turns counter-clockwise to point up, the mirrored one clockwise.
    let right = load_hand("handDst.jpg", true, Turn::Clockwise, reference)?;
    let left = load_hand("handSrc.jpg", false, Turn::Counterclockwise, reference)?;
    // The open hand itself at level 0, the gesture `at` each level above it.
    let levels = |open: &Sprite, at: &dyn Fn(f64) -> Sprite| -> Vec<Sprite> {
        [0.0, 0.25, 0.5, 0.75, 1.0]
            .iter()
            .map(|&a| if a == 0.0 { open.clone() } else { at(a) })
            .collect()
    };
    let thumb_index = |hand: &Sprite, a: f64| gesture::pinch(hand, &gesture::INDEX, 4, a);
    let right = levels(&right, &|a| thumb_index(&right, a));
    let left_grip = levels(&left, &|a| thumb_index(&left, a));
    let left = levels(&left, &|a| {
        gesture::pinch(
            &gesture::pinch(&left, &gesture::THUMB, 18, a * CLUTCH_CURL),
            &gesture::PINKY,
            4,
            a * CLUTCH_CURL,
        )
    });
    Ok(Sprites {
        right,
        left,
        left_grip,
    })
}

/// The hands at pinch levels 0, 1/4, .. 1.
pub struct Sprites {
    /// The right hand, thumb-index (the gripper), from the mirrored handDst.jpg.
    pub right: Vec<Sprite>,
    /// The left hand, thumb-pinky (the clutch), from handSrc.jpg.
    pub left: Vec<Sprite>,
    /// The left hand, thumb-index (arm 1's gripper in dual-arm mode).
    pub left_grip: Vec<Sprite>,
}

/// The room behind the operator: the background photo at the frame's size, RGB8 rows.
pub fn background() -> Result<Vec<u8>, SourceError> {
    let path = stage_runtime::paths::require(
        stage_runtime::paths::data_dir().join("photos/astra_color.jpg"),
        "background photo",
    )?;
    let bg = opencv::imgcodecs::imread(path.to_str().unwrap_or_default(), opencv::imgcodecs::IMREAD_COLOR)?;
    let mut resized = opencv::core::Mat::default();
    opencv::imgproc::resize(
        &bg,
        &mut resized,
        opencv::core::Size::new(WIDTH as i32, HEIGHT as i32),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )?;
    let mut rgb = opencv::core::Mat::default();
    opencv::imgproc::cvt_color(&resized, &mut rgb, opencv::imgproc::COLOR_BGR2RGB, 0)?;
    use opencv::core::MatTraitConstManual;
    Ok(rgb.data_bytes()?.to_vec())
}

/// The scripted operator as a frame source.
pub struct SyntheticSource {
    operator: Operator,
    sprites: Sprites,
    background: Vec<u8>,
    k: Intrinsics,
    frame: u64,
    depth_m: Vec<f32>,
}

impl SyntheticSource {
    /// Loads the photos and MediaPipe's landmarks for them (installed by scripts/setup.sh); the
    /// operator performs `script` as `performance` says.
    pub fn new(
        script: Script,
        performance: Performance,
        task: Option<TaskSpec>,
    ) -> Result<Self, SourceError> {
        let (ref_path, reference) = reference()?;
        let photos = stage_runtime::paths::data_dir().join("photos");
        let key = cache::key(&[
            &photos.join("handDst.jpg"),
            &photos.join("handSrc.jpg"),
            &ref_path,
        ]);
        let cached = cache::path(key);
        let sprites = match cache::load(&cached) {
            Ok(mut sets) if sets.len() == 3 && sets.iter().all(|s| s.len() == 5) => {
                let left_grip = sets.pop().expect("three sets");
                let left = sets.pop().expect("three sets");
                Sprites {
                    right: sets.pop().expect("three sets"),
                    left,
                    left_grip,
                }
            }
            _ => {
                let s = build_sprites(&reference)?;
                if let Err(e) = cache::store(&cached, &[&s.right, &s.left, &s.left_grip]) {
                    tracing::warn!(path = %cached.display(), error = %e, "could not cache the hand sprites");
                }
                s
            }
        };
        Ok(Self {
            operator: match task {
                Some(spec) => Operator::new(script, performance).with_task(spec),
                None => Operator::new(script, performance),
            },
            sprites,
            background: background()?,
            k: Intrinsics::d435_like(WIDTH as u32, HEIGHT as u32),
            frame: 0,
            depth_m: vec![0.0; WIDTH * HEIGHT],
        })
    }

    /// Frames in one pass of the fixed performance.
    pub fn frames(&self) -> u64 {
        (self.operator.fixed_duration() * RATE_HZ).floor() as u64 + 1
    }
}

impl FrameSource for SyntheticSource {
    fn format(&self) -> FrameFormat {
        FrameFormat::rgbd(WIDTH as u32, HEIGHT as u32)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.k
    }

    fn depth_scale_m(&self) -> f64 {
        DEPTH_SCALE_M
    }

    fn rate_hz(&self) -> f64 {
        RATE_HZ
    }

    fn next_frame(
        &mut self,
        color: &mut [u8],
        depth: Option<&mut [u16]>,
    ) -> Result<Option<FrameInfo>, SourceError> {
        let t = self.frame as f64 / RATE_HZ;
        let Some((pose, phase)) = self.operator.at(t) else {
            return Ok(None);
        };
        color.copy_from_slice(&self.background);
        // The wall: slightly tilted, like a real room.
        for (i, d) in self.depth_m.iter_mut().enumerate() {
            *d = (WALL_M + 0.1 * (i % WIDTH) as f64 / WIDTH as f64) as f32;
        }
        let level = |p: f64| ((p.clamp(0.0, 1.0) * 4.0).round() as usize).min(4);
        let left = if pose.left_grip > 0.0 {
            &self.sprites.left_grip[level(pose.left_grip)]
        } else {
            &self.sprites.left[level(pose.left_pinch)]
        };
        let mut hands = [
            (left, pose.left, false),
            (&self.sprites.right[level(pose.right_pinch)], pose.right, true),
        ];
        hands.sort_by(|a, b| b.1[2].total_cmp(&a.1[2])); // far hand first
        let mut truth = OperatorTruth {
            phase,
            right_wrist: None,
            left_wrist: None,
            right_pinch: pose.right_pinch,
            left_pinch: pose.left_pinch,
        };
        for (sprite, wrist, is_right) in hands {
            let Some(p) = place(sprite, wrist, &self.k) else {
                continue;
            };
            draw_forearm(sprite, &p, WIDTH, HEIGHT, color, Some(&mut self.depth_m));
            draw(sprite, &p, WIDTH, HEIGHT, color, Some(&mut self.depth_m));
            if is_right {
                truth.right_wrist = Some(wrist);
            } else {
                truth.left_wrist = Some(wrist);
            }
        }
        if let Some(depth) = depth {
            sense(&self.depth_m, WIDTH, HEIGHT, DEPTH_SCALE_M, self.frame + 1, depth);
        }
        self.frame += 1;
        Ok(Some(FrameInfo {
            source_time_s: t,
            operator: Some(truth),
        }))
    }

    fn rewind(&mut self) -> Result<(), SourceError> {
        self.frame = 0;
        self.operator.rewind();
        Ok(())
    }

    fn wants_feedback(&self) -> bool {
        true
    }

    fn feedback(&mut self, feedback: Feedback<'_>) {
        match feedback {
            Feedback::Wizard(status) => self.operator.observe(status),
            Feedback::Arm(state) => self.operator.observe_arm(state),
        }
    }
}
