//! A hand cut out of a real photo: its pixels, a mask from GrabCut seeded by MediaPipe's own
//! landmarks on that photo, the landmarks themselves, and the hand's metric size.

use crate::source::SourceError;
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual, Point, Rect, Scalar, Vector, CV_8UC1};
use opencv::imgproc;
use shared_types::hands::{hand_size_px, FINGER_BONES as BONES};
use std::path::Path;

/// A hand sprite.
#[derive(Clone, PartialEq)]
pub struct Sprite {
    /// Width of the photo.
    pub width: usize,
    /// Height of the photo.
    pub height: usize,
    /// RGB8 pixels.
    pub rgb: Vec<u8>,
    /// 255 on the hand, 0 elsewhere.
    pub mask: Vec<u8>,
    /// MediaPipe's keypoints on the photo, pixels.
    pub keypoints: [[f64; 2]; 21],
    /// MediaPipe's world landmarks, metres.
    pub world: [[f64; 3]; 21],
    /// Per pixel: the world-landmark depth of the nearest keypoint relative to the wrist, metres.
    pub relative_depth: Vec<f32>,
    /// Palm length in the photo (wrist to each MCP, index to pinky MCP), pixels.
    pub palm_px: f64,
    /// The same in metres (image-plane components of the world landmarks).
    pub palm_m: f64,
    /// Half the wrist's width in the photo, pixels (where the forearm joins).
    pub wrist_half_width_px: f64,
    /// Mean skin colour near the wrist, RGB.
    pub skin: [f64; 3],
}

impl Sprite {
    /// Cuts the hand out of `photo` (RGB8), given MediaPipe's landmarks for it.
    pub fn new(
        rgb: Vec<u8>,
        width: usize,
        height: usize,
        keypoints: [[f64; 2]; 21],
        world: [[f64; 3]; 21],
    ) -> Result<Self, SourceError> {
        let mask = grabcut_mask(&rgb, width, height, &keypoints)?;
        let mut relative_depth = vec![0f32; width * height];
        for y in 0..height {
            for x in 0..width {
                let (mut best, mut bd) = (0, f64::MAX);
                for (k, p) in keypoints.iter().enumerate() {
                    let d = (p[0] - x as f64).powi(2) + (p[1] - y as f64).powi(2);
                    if d < bd {
                        bd = d;
                        best = k;
                    }
                }
                relative_depth[y * width + x] = (world[best][2] - world[0][2]) as f32;
            }
        }
        let palm = shared_types::hands::palm_lengths(&keypoints, &world);
        let (palm_px, palm_m) = (palm.pixels, palm.metric_m);
        // The wrist's width: the mask's extent on the wrist's row, and the skin colour there.
        let (wx, wy) = (
            keypoints[0][0].round() as i64,
            keypoints[0][1].round().clamp(0.0, height as f64 - 1.0) as i64,
        );
        let row = |x: i64| x >= 0 && (x as usize) < width && mask[wy as usize * width + x as usize] != 0;
        let (mut l, mut r) = (wx, wx);
        while row(l - 1) {
            l -= 1;
        }
        while row(r + 1) {
            r += 1;
        }
        let size = hand_size_px(&keypoints);
        let wrist_half_width_px = ((r - l) as f64 / 2.0).clamp(0.25 * size, 0.6 * size);
        let mut skin = [0.0; 3];
        let mut n = 0.0;
        for y in (wy - 30).max(0)..(wy - 5).max(0) {
            for x in l.max(0)..=r.min(width as i64 - 1) {
                let i = y as usize * width + x as usize;
                if mask[i] != 0 {
                    for c in 0..3 {
                        skin[c] += f64::from(rgb[i * 3 + c]);
                    }
                    n += 1.0;
                }
            }
        }
        if n > 0.0 {
            skin = skin.map(|v| v / n);
        } else {
            skin = [200.0, 160.0, 140.0];
        }
        Ok(Self {
            width,
            height,
            rgb,
            mask,
            keypoints,
            world,
            relative_depth,
            palm_px,
            palm_m,
            wrist_half_width_px,
            skin,
        })
    }

    /// The sprite mirrored left-right (a right hand from a left one).
    pub fn mirrored_from(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
        let mut out = vec![0u8; rgb.len()];
        for y in 0..height {
            for x in 0..width {
                let s = (y * width + x) * 3;
                let d = (y * width + width - 1 - x) * 3;
                out[d..d + 3].copy_from_slice(&rgb[s..s + 3]);
            }
        }
        out
    }
}

/// GrabCut seeded from the landmarks: bones are sure hand, the landmarks' hull grown by a margin
/// is probable hand, beyond it probable background, far beyond sure background. OpenCV's random
/// generator is seeded so the mask is the same on every run.
fn grabcut_mask(
    rgb: &[u8],
    width: usize,
    height: usize,
    kp: &[[f64; 2]; 21],
) -> Result<Vec<u8>, SourceError> {
    opencv::core::set_rng_seed(12345)?;
    let flat = Mat::from_slice(rgb)?;
    let src = flat.reshape(3, height as i32)?;
    debug_assert_eq!(src.cols() as usize, width);
    let mut bgr = Mat::default();
    imgproc::cvt_color(&src, &mut bgr, imgproc::COLOR_RGB2BGR, 0)?;
    let size = hand_size_px(kp);
    let mut mask = Mat::new_rows_cols_with_default(
        height as i32,
        width as i32,
        CV_8UC1,
        Scalar::all(f64::from(imgproc::GC_BGD)),
    )?;
    let pts: Vector<Point> = kp.iter().map(|p| Point::new(p[0] as i32, p[1] as i32)).collect();
    let mut hull = Vector::<Point>::new();
    imgproc::convex_hull(&pts, &mut hull, false, true)?;
    let hulls = Vector::<Vector<Point>>::from_iter([hull]);
    // probable background: the hull grown by 0.6 hand sizes
    imgproc::polylines(
        &mut mask,
        &hulls,
        true,
        Scalar::all(f64::from(imgproc::GC_PR_BGD)),
        (size * 1.2) as i32,
        imgproc::LINE_8,
        0,
    )?;
    imgproc::fill_poly_def(&mut mask, &hulls, Scalar::all(f64::from(imgproc::GC_PR_FGD)))?;
    for (a, b) in BONES {
        let (pa, pb) = (
            Point::new(kp[a][0] as i32, kp[a][1] as i32),
            Point::new(kp[b][0] as i32, kp[b][1] as i32),
        );
        imgproc::line(
            &mut mask,
            pa,
            pb,
            Scalar::all(f64::from(imgproc::GC_FGD)),
            (size * 0.12).max(2.0) as i32,
            imgproc::LINE_8,
            0,
        )?;
    }
    let (mut bgd, mut fgd) = (Mat::default(), Mat::default());
    imgproc::grab_cut(
        &bgr,
        &mut mask,
        Rect::default(),
        &mut bgd,
        &mut fgd,
        5,
        imgproc::GC_INIT_WITH_MASK,
    )?;
    let data = mask.data_bytes()?;
    Ok(data
        .iter()
        .map(|&v| {
            if i32::from(v) == imgproc::GC_FGD || i32::from(v) == imgproc::GC_PR_FGD {
                255
            } else {
                0
            }
        })
        .collect())
}

/// 21 keypoints in a photo, pixels.
pub type Keypoints = [[f64; 2]; 21];
/// 21 world landmarks, metres.
pub type WorldLandmarks = [[f64; 3]; 21];

/// The landmarks of a photo from MediaPipe's reference output (scripts/setup.sh).
pub fn reference_landmarks(
    reference: &serde_json::Value,
    key: &str,
    path: &Path,
) -> Result<(Keypoints, WorldLandmarks), SourceError> {
    let corrupt = |reason: String| SourceError::Corrupt {
        path: path.display().to_string(),
        format: "MediaPipe reference",
        reason,
    };
    let hand = reference[key]["full"]["hands"]
        .get(0)
        .ok_or_else(|| corrupt(format!("no hand for {key}")))?;
    let mut kp = [[0.0; 2]; 21];
    let mut world = [[0.0; 3]; 21];
    for i in 0..21 {
        for c in 0..2 {
            kp[i][c] = hand["keypoints_px"][i][c]
                .as_f64()
                .ok_or_else(|| corrupt("keypoints_px".into()))?;
        }
        for c in 0..3 {
            world[i][c] = hand["world_m"][i][c]
                .as_f64()
                .ok_or_else(|| corrupt("world_m".into()))?;
        }
    }
    Ok((kp, world))
}
