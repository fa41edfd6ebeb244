//! The wrist in 3D: its position in the camera frame from the depth image (robust to holes,
//! outliers and edges) or, in the monocular variant, from the hand's apparent size; and its
//! orientation from the keypoints.
//!
//! Camera frame: x right, y down, z forward (out of the lens), metres; pixels are (u = column,
//! v = row), u = fx * x / z + cx, v = fy * y / z + cy.
//!
//! Hand frame (the rotation's columns, in the camera frame):
//! - y: from the wrist (0) towards the middle-finger MCP (9), along the hand;
//! - x: across the palm, from the pinky MCP (17) towards the index MCP (5), made orthogonal to y;
//! - z = x cross y: the palm normal. For a right hand it points out of the palm, for a left hand
//!   out of the back of the hand (the frame stays right-handed for both).

use crate::image::DepthImage;
use nalgebra::{Matrix3, Vector3};
use shared_types::frame::Intrinsics;

/// Palm keypoints whose depth is sampled: wrist, index, middle, ring and pinky MCPs.
const PALM: [usize; 5] = [0, 5, 9, 13, 17];
/// Half size of the square window sampled around each keypoint, pixels.
const WINDOW: i64 = 3;
/// Depth readings further than this from a keypoint's median are outliers, metres.
const OUTLIER_M: f64 = 0.03;
/// The palm measured in the depth image may differ from the model's metric palm by this factor.
const SIZE_TOLERANCE: f64 = 1.5;

/// A wrist position and how much to trust it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristPosition {
    /// Camera frame, metres.
    pub position: [f64; 3],
    /// 0..1.
    pub confidence: f32,
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    })
}

/// Median depth of the valid readings in a window around (u, v), after dropping outliers;
/// `None` with fewer than a third of the window valid.
fn window_depth(depth: &DepthImage, u: f32, v: f32) -> Option<f64> {
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let mut values = Vec::with_capacity(((2 * WINDOW + 1) * (2 * WINDOW + 1)) as usize);
    for dv in -WINDOW..=WINDOW {
        for du in -WINDOW..=WINDOW {
            if let Some(z) = depth.at(cu + du, cv + dv) {
                values.push(z);
            }
        }
    }
    let needed = ((2 * WINDOW + 1) * (2 * WINDOW + 1) / 3) as usize;
    if values.len() < needed {
        return None;
    }
    let m = median(&mut values)?;
    let mut inliers: Vec<f64> = values
        .into_iter()
        .filter(|z| (z - m).abs() <= OUTLIER_M)
        .collect();
    median(&mut inliers)
}

/// The palm's lengths (metres in the image plane, pixels), as every stage measures them.
fn palm_lengths(keypoints_px: &[[f32; 2]; 21], world_m: &[[f32; 3]; 21]) -> (f64, f64) {
    let l = shared_types::hands::palm_lengths(keypoints_px, world_m);
    (l.metric_m, l.pixels)
}

/// The wrist from the depth image. Each palm keypoint's depth is the median of the valid
/// readings around it; each gives an estimate of the wrist's depth through the world landmarks'
/// relative depths; their median is the wrist's depth. The result is refused (`None`) when too
/// few keypoints have depth, when the estimates disagree, or when the palm's size at that depth
/// does not match the model's metric palm (depth from the background, a hole filled by an edge).
pub fn from_depth(
    keypoints_px: &[[f32; 2]; 21],
    world_m: &[[f32; 3]; 21],
    depth: &DepthImage,
    k: &Intrinsics,
) -> Option<WristPosition> {
    let mut estimates = Vec::with_capacity(PALM.len());
    for &i in &PALM {
        if let Some(z) = window_depth(depth, keypoints_px[i][0], keypoints_px[i][1]) {
            // world z grows away from the camera, as camera z does
            estimates.push(z - f64::from(world_m[i][2] - world_m[0][2]));
        }
    }
    if estimates.len() < 2 {
        return None;
    }
    let z = median(&mut estimates.clone())?;
    let agreeing = estimates.iter().filter(|e| (*e - z).abs() <= OUTLIER_M).count();
    if agreeing * 2 <= estimates.len() {
        return None;
    }
    let (metric, pixels) = palm_lengths(keypoints_px, world_m);
    let f = (k.fx + k.fy) / 2.0;
    let measured = pixels * z / f;
    if metric <= 0.0 || !(measured / metric).is_finite() {
        return None;
    }
    let ratio = measured / metric;
    if !(1.0 / SIZE_TOLERANCE..=SIZE_TOLERANCE).contains(&ratio) {
        return None;
    }
    let (u, v) = (f64::from(keypoints_px[0][0]), f64::from(keypoints_px[0][1]));
    let confidence = (agreeing as f32 / PALM.len() as f32)
        * (1.0 - ((ratio.ln().abs() / SIZE_TOLERANCE.ln()) as f32)).max(0.1);
    Some(WristPosition {
        position: k.deproject(u, v, z),
        confidence: confidence.clamp(0.0, 1.0),
    })
}

/// The monocular estimate (the paper's C * f / s_h): z = C * f * (metric palm length) / (pixel
/// palm length), with C a per-operator constant (1 for a hand the model's size).
pub fn from_hand_size(
    keypoints_px: &[[f32; 2]; 21],
    world_m: &[[f32; 3]; 21],
    k: &Intrinsics,
    c: f64,
) -> Option<WristPosition> {
    let (metric, pixels) = palm_lengths(keypoints_px, world_m);
    if pixels < 1.0 || metric <= 0.0 || c.is_nan() || c <= 0.0 {
        return None;
    }
    let f = (k.fx + k.fy) / 2.0;
    let z = c * f * metric / pixels;
    let (u, v) = (f64::from(keypoints_px[0][0]), f64::from(keypoints_px[0][1]));
    // Small hands in the image give uncertain sizes.
    let confidence = (pixels / 200.0).clamp(0.1, 1.0) as f32;
    Some(WristPosition {
        position: k.deproject(u, v, z),
        confidence,
    })
}

/// The constant C that makes the monocular estimate match a known wrist depth (calibration once
/// per operator, from a depth camera or a measured distance).
pub fn calibrate_hand_size(
    keypoints_px: &[[f32; 2]; 21],
    world_m: &[[f32; 3]; 21],
    k: &Intrinsics,
    true_z_m: f64,
) -> Option<f64> {
    let estimate = from_hand_size(keypoints_px, world_m, k, 1.0)?;
    Some(true_z_m / estimate.position[2])
}

/// The wrist's orientation in the camera frame (see the module's hand frame), from the world
/// landmarks, whose axes are the camera's (x right, y down, z away). `None` for a degenerate hand.
pub fn orientation(world_m: &[[f32; 3]; 21]) -> Option<Matrix3<f64>> {
    let p = |i: usize| {
        Vector3::new(
            f64::from(world_m[i][0]),
            f64::from(world_m[i][1]),
            f64::from(world_m[i][2]),
        )
    };
    let y = (p(9) - p(0)).try_normalize(1e-6)?;
    let across = p(5) - p(17);
    let x = (across - y * across.dot(&y)).try_normalize(1e-6)?;
    let z = x.cross(&y);
    Some(Matrix3::from_columns(&[x, y, z]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat hand facing the camera: palm keypoints on a plane, world landmarks to match.
    fn flat_hand(z: f64, k: &Intrinsics) -> ([[f32; 2]; 21], [[f32; 3]; 21]) {
        let mut world = [[0.0f32; 3]; 21];
        let offsets: [(usize, f32, f32); 5] = [
            (0, 0.0, 0.0),
            (5, 0.03, -0.08),
            (9, 0.0, -0.085),
            (13, -0.02, -0.08),
            (17, -0.04, -0.07),
        ];
        for (i, x, y) in offsets {
            world[i] = [x, y, 0.0];
        }
        let wrist_cam = [0.05, 0.02, z];
        let mut px = [[0.0f32; 2]; 21];
        for i in 0..21 {
            let p = [
                wrist_cam[0] + f64::from(world[i][0]),
                wrist_cam[1] + f64::from(world[i][1]),
                z,
            ];
            let uv = k.project(p).unwrap();
            px[i] = [uv[0] as f32, uv[1] as f32];
        }
        (px, world)
    }

    fn depth_plane(z: f64, w: usize, h: usize) -> Vec<u16> {
        vec![(z * 1000.0).round() as u16; w * h]
    }

    #[test]
    fn a_flat_hand_at_known_depth_is_recovered() {
        let k = Intrinsics {
            fx: 615.0,
            fy: 610.0,
            cx: 320.0,
            cy: 240.0,
        };
        for z in [0.4, 0.7, 1.0] {
            let (px, world) = flat_hand(z, &k);
            let data = depth_plane(z, 640, 480);
            let depth = DepthImage {
                width: 640,
                height: 480,
                data: &data,
                scale_m: 0.001,
            };
            let w = from_depth(&px, &world, &depth, &k).expect("position");
            assert!((w.position[2] - z).abs() < 0.002, "{w:?}");
            assert!(
                (w.position[0] - 0.05).abs() < 0.002 && (w.position[1] - 0.02).abs() < 0.002,
                "{w:?}"
            );
        }
    }

    #[test]
    fn depth_of_the_background_is_refused_by_the_size_check() {
        let k = Intrinsics::d435_like(640, 480);
        let (px, world) = flat_hand(0.5, &k);
        let data = depth_plane(1.5, 640, 480); // the hand is at 0.5 m but depth says 1.5 m
        let depth = DepthImage {
            width: 640,
            height: 480,
            data: &data,
            scale_m: 0.001,
        };
        assert_eq!(from_depth(&px, &world, &depth, &k), None);
    }

    #[test]
    fn a_hand_over_a_hole_has_no_position() {
        let k = Intrinsics::d435_like(640, 480);
        let (px, world) = flat_hand(0.6, &k);
        let data = vec![0u16; 640 * 480];
        let depth = DepthImage {
            width: 640,
            height: 480,
            data: &data,
            scale_m: 0.001,
        };
        assert_eq!(from_depth(&px, &world, &depth, &k), None);
    }

    #[test]
    fn monocular_depth_follows_the_pinhole_model() {
        let k = Intrinsics::d435_like(640, 480);
        for z in [0.4, 0.8] {
            let (px, world) = flat_hand(z, &k);
            let w = from_hand_size(&px, &world, &k, 1.0).unwrap();
            assert!((w.position[2] - z).abs() / z < 0.01, "{w:?}");
            let c = calibrate_hand_size(&px, &world, &k, z * 1.1).unwrap();
            assert!((c - 1.1).abs() < 0.01);
        }
    }

    #[test]
    fn the_hand_frame_is_a_rotation_with_y_along_the_hand() {
        let k = Intrinsics::d435_like(640, 480);
        let (_, world) = flat_hand(0.5, &k);
        let r = orientation(&world).unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-9);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-9);
        // wrist to middle MCP points up the image (-y), index is on +x: palm normal is -z
        assert!((r.column(1) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
        assert!(r.column(2)[2] < -0.99);
    }
}
