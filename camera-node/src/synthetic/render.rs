//! Renders the operator: each hand sprite scaled by the pinhole model to its wrist's depth and
//! placed so its wrist lands where the wrist projects, over a real background photo; the depth
//! image puts the hand's pixels at the wrist depth plus the hand's own relief (from the world
//! landmarks), a wall behind, with a depth camera's noise, dropouts and invalid edges.

use super::sprite::Sprite;
use rand::{RngCore, SeedableRng};
use shared_types::frame::Intrinsics;
use shared_types::hands::hand_size_px;

/// Depth of the wall behind the operator, metres.
pub const WALL_M: f64 = 1.8;

/// Where a sprite goes: its scale and the image position of its top-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Scale from photo pixels to frame pixels.
    pub scale: f64,
    /// Frame position of the photo's (0, 0).
    pub origin: [f64; 2],
    /// Wrist depth, metres.
    pub z: f64,
}

/// The placement that shows `sprite` with its wrist at camera-frame `wrist`.
pub fn place(sprite: &Sprite, wrist: [f64; 3], k: &Intrinsics) -> Option<Placement> {
    let uv = k.project(wrist)?;
    let scale = (k.fx * sprite.palm_m / wrist[2]) / sprite.palm_px;
    let w = sprite.keypoints[0];
    Some(Placement {
        scale,
        origin: [uv[0] - w[0] * scale, uv[1] - w[1] * scale],
        z: wrist[2],
    })
}

/// Draws `sprite` into the frame (colour and, if given, depth in millimetres before noise).
pub fn draw(
    sprite: &Sprite,
    p: &Placement,
    width: usize,
    height: usize,
    color: &mut [u8],
    depth_m: Option<&mut [f32]>,
) {
    let inv = 1.0 / p.scale;
    let x0 = p.origin[0].floor().max(0.0) as usize;
    let y0 = p.origin[1].floor().max(0.0) as usize;
    let x1 = ((p.origin[0] + sprite.width as f64 * p.scale).ceil() as usize).min(width);
    let y1 = ((p.origin[1] + sprite.height as f64 * p.scale).ceil() as usize).min(height);
    let mut depth_m = depth_m;
    for y in y0..y1 {
        for x in x0..x1 {
            // sample the photo at the pixel centre, bilinear colour, nearest mask
            let sx = (x as f64 + 0.5 - p.origin[0]) * inv - 0.5;
            let sy = (y as f64 + 0.5 - p.origin[1]) * inv - 0.5;
            if sx < 0.0 || sy < 0.0 || sx >= (sprite.width - 1) as f64 || sy >= (sprite.height - 1) as f64 {
                continue;
            }
            let (ix, iy) = (sx.round() as usize, sy.round() as usize);
            let m = sprite.mask[iy * sprite.width + ix];
            if m == 0 {
                continue;
            }
            let (fx, fy) = (sx - sx.floor(), sy - sy.floor());
            let (bx, by) = (sx.floor() as usize, sy.floor() as usize);
            let o = (y * width + x) * 3;
            for c in 0..3 {
                let px = |xx: usize, yy: usize| f64::from(sprite.rgb[(yy * sprite.width + xx) * 3 + c]);
                let top = px(bx, by) + (px(bx + 1, by) - px(bx, by)) * fx;
                let bottom = px(bx, by + 1) + (px(bx + 1, by + 1) - px(bx, by + 1)) * fx;
                color[o + c] = (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8;
            }
            if let Some(d) = depth_m.as_deref_mut() {
                d[y * width + x] = (p.z + f64::from(sprite.relative_depth[iy * sprite.width + ix])) as f32;
            }
        }
    }
}

/// Draws a forearm from the wrist down to the bottom of the frame, behind the hand: the photos
/// end at the wrist, and a hand cut off there looks nothing like an operator's hand to the
/// palm detector. A shaded band of the hand's skin colour, slightly widening, receding in depth.
pub fn draw_forearm(
    sprite: &Sprite,
    p: &Placement,
    width: usize,
    height: usize,
    color: &mut [u8],
    depth_m: Option<&mut [f32]>,
) {
    let wu = p.origin[0] + sprite.keypoints[0][0] * p.scale;
    let wv = p.origin[1] + sprite.keypoints[0][1] * p.scale;
    let half = sprite.wrist_half_width_px * p.scale;
    let size = hand_size_px(&sprite.keypoints) * p.scale;
    let mut depth_m = depth_m;
    let start = (wv - 0.15 * size).max(0.0) as usize;
    for v in start..height {
        let along = (v as f64 - wv).max(0.0);
        let hw = half * (1.0 + 0.25 * along / size.max(1.0));
        let (u0, u1) = (
            (wu - hw).floor().max(0.0) as usize,
            ((wu + hw).ceil() as usize).min(width),
        );
        for u in u0..u1 {
            let d = (u as f64 + 0.5 - wu) / hw;
            if d.abs() > 1.0 {
                continue;
            }
            let shade = 1.0 - 0.35 * d * d;
            let o = (v * width + u) * 3;
            for c in 0..3 {
                color[o + c] = (sprite.skin[c] * shade).round().clamp(0.0, 255.0) as u8;
            }
            if let Some(dm) = depth_m.as_deref_mut() {
                dm[v * width + u] = (p.z + 0.01 + 0.5 * along / (height as f64)) as f32;
            }
        }
    }
}

/// Turns metric depth into sensor units with noise (about 1 mm + 1.5 mm/m^2 of depth, from a
/// triangular distribution of that standard deviation), 1.5% dropouts, and no reading on depth
/// edges (where a neighbour differs by over 5 cm), as stereo depth cameras do. The noise is
/// seeded with `seed` (the frame number), so a dump is reproducible. One random draw per pixel
/// gives both its dropout and its noise: the whole frame costs a few milliseconds.
pub fn sense(depth_m: &[f32], width: usize, height: usize, scale_m: f64, seed: u64, out: &mut [u16]) {
    const DROPOUT: u64 = (0.015 * 65536.0) as u64;
    const UNIT: f64 = 1.0 / (1u64 << 24) as f64;
    let sqrt6 = 6f64.sqrt();
    let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
    let inv_scale = 1.0 / scale_m;
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let z = depth_m[i];
            let differs = |j: usize| (depth_m[j] - z).abs() > 0.05;
            let edge = (x + 1 < width && differs(i + 1))
                || (x > 0 && differs(i - 1))
                || (y + 1 < height && differs(i + width))
                || (y > 0 && differs(i - width));
            let r = rng.next_u64();
            if edge || (r & 0xFFFF) < DROPOUT {
                out[i] = 0;
                continue;
            }
            let (u1, u2) = (
                ((r >> 16) & 0xFF_FFFF) as f64 * UNIT,
                ((r >> 40) & 0xFF_FFFF) as f64 * UNIT,
            );
            let z = f64::from(z);
            let sigma = 0.001 + 0.0015 * z * z;
            let noisy = z + sigma * sqrt6 * (u1 + u2 - 1.0);
            out[i] = (noisy * inv_scale + 0.5).clamp(0.0, 65535.0) as u16;
        }
    }
}
