//! Pinch gestures made from an open-hand photo: one finger (or the thumb) is curled, bone by
//! bone, so its tip meets another tip. Each pixel of the hand belongs to its nearest bone; the
//! pixels of the moving chain are lifted off the photo (what they covered shows the scene
//! behind the hand) and drawn back rigidly with their bone, on top of the rest of the hand.
//! The joint angles are solved by least squares so the tip lands a small gap from the target
//! tip; intermediate pinch amounts scale the angles.

use super::sprite::Sprite;
use shared_types::hands::FINGER_BONES as BONES;

/// A finger chain: base joint, two middle joints, tip (MediaPipe indices).
pub type Chain = [usize; 4];
/// The index finger.
pub const INDEX: Chain = [5, 6, 7, 8];
/// The pinky.
pub const PINKY: Chain = [17, 18, 19, 20];
/// The thumb (from its MCP).
pub const THUMB: Chain = [1, 2, 3, 4];

fn seg_dist2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * abx + (p[1] - a[1]) * aby) / (abx * abx + aby * aby).max(1e-9)).clamp(0.0, 1.0);
    let (cx, cy) = (a[0] + t * abx, a[1] + t * aby);
    (p[0] - cx).powi(2) + (p[1] - cy).powi(2)
}

/// The chain's joint positions after rotating bone i by the sum of `curl[..=i]` about its base.
fn pose_chain(kp: &[[f64; 2]; 21], chain: &Chain, curl: &[f64; 3]) -> [[f64; 2]; 4] {
    let mut out = [kp[chain[0]]; 4];
    let mut total = 0.0;
    for i in 0..3 {
        total += curl[i];
        let (a, b) = (kp[chain[i]], kp[chain[i + 1]]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let (s, c) = total.sin_cos();
        out[i + 1] = [out[i][0] + c * dx - s * dy, out[i][1] + s * dx + c * dy];
    }
    out
}

/// Curl angles that put the chain's tip `gap` pixels from `target`, finger-like (later joints
/// curl about as much as earlier ones).
fn solve_curl(kp: &[[f64; 2]; 21], chain: &Chain, target: [f64; 2], gap: f64) -> [f64; 3] {
    let cost = |c: &[f64; 3]| {
        let tip = pose_chain(kp, chain, c)[3];
        let d = ((tip[0] - target[0]).powi(2) + (tip[1] - target[1]).powi(2)).sqrt();
        (d - gap).powi(2)
            + 200.0 * ((c[1] - c[0]).powi(2) + (c[2] - c[1]).powi(2))
            + 20.0 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    };
    let mut best = [0.0; 3];
    let mut best_cost = cost(&best);
    // Both curl directions: the right one is whichever gets the tip there.
    for sign in [-1.0, 1.0] {
        let mut c = [0.3 * sign, 0.3 * sign, 0.3 * sign];
        let mut step = 0.2;
        for _ in 0..400 {
            let mut improved = false;
            for i in 0..3 {
                for d in [step, -step] {
                    let mut t = c;
                    t[i] += d;
                    if cost(&t) < cost(&c) {
                        c = t;
                        improved = true;
                    }
                }
            }
            if !improved {
                step *= 0.5;
                if step < 1e-4 {
                    break;
                }
            }
        }
        if cost(&c) < best_cost {
            best_cost = cost(&c);
            best = c;
        }
    }
    best
}

/// The sprite with `chain` curled by `amount` (0 open .. 1 tips together) towards the tip
/// `target` (a keypoint index); also moves `target`'s own chain a little towards it when given.
pub fn pinch(sprite: &Sprite, chain: &Chain, target: usize, amount: f64) -> Sprite {
    let kp = sprite.keypoints;
    let size = shared_types::hands::hand_size_px(&kp);
    let full = solve_curl(&kp, chain, kp[target], 0.08 * size);
    let curl = full.map(|c| c * amount.clamp(0.0, 1.0));
    let posed = pose_chain(&kp, chain, &curl);
    // Each bone's rigid motion: rotation by the accumulated curl about its posed base.
    let mut angle = [0.0; 3];
    let mut acc = 0.0;
    for i in 0..3 {
        acc += curl[i];
        angle[i] = acc;
    }
    let (w, h) = (sprite.width, sprite.height);
    // Label each hand pixel with its nearest bone.
    let moving: Vec<(usize, usize)> = (0..3).map(|i| (chain[i], chain[i + 1])).collect();
    let mut label = vec![u8::MAX; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if sprite.mask[i] == 0 {
                continue;
            }
            let p = [x as f64, y as f64];
            let (mut best, mut bd) = (0usize, f64::MAX);
            for (b, &(a, c)) in BONES.iter().enumerate() {
                let d = seg_dist2(p, kp[a], kp[c]);
                if d < bd {
                    bd = d;
                    best = b;
                }
            }
            let bone = BONES[best];
            label[i] = moving
                .iter()
                .position(|m| *m == bone)
                .map_or(u8::MAX - 1, |k| k as u8);
        }
    }
    let mut rgb = sprite.rgb.clone();
    let mut mask = sprite.mask.clone();
    let mut rel = sprite.relative_depth.clone();
    // Lift the moving finger off.
    for i in 0..w * h {
        if label[i] < 3 {
            mask[i] = 0;
        }
    }
    // Draw each moving bone back where it goes: inverse-map every pixel of its new place.
    for b in 0..3 {
        let base = kp[chain[b]];
        let new_base = posed[b];
        let (s, c) = angle[b].sin_cos();
        // bounding box of the bone's pixels after the move
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for y in 0..h {
            for x in 0..w {
                if label[y * w + x] == b as u8 {
                    let (dx, dy) = (x as f64 - base[0], y as f64 - base[1]);
                    let (nx, ny) = (new_base[0] + c * dx - s * dy, new_base[1] + s * dx + c * dy);
                    x0 = x0.min(nx);
                    y0 = y0.min(ny);
                    x1 = x1.max(nx);
                    y1 = y1.max(ny);
                }
            }
        }
        if x0 > x1 {
            continue;
        }
        let (xa, xb) = (
            (x0.floor() as i64 - 1).max(0) as usize,
            ((x1.ceil() as i64 + 1).max(0) as usize).min(w - 1),
        );
        let (ya, yb) = (
            (y0.floor() as i64 - 1).max(0) as usize,
            ((y1.ceil() as i64 + 1).max(0) as usize).min(h - 1),
        );
        for y in ya..=yb {
            for x in xa..=xb {
                let (dx, dy) = (x as f64 - new_base[0], y as f64 - new_base[1]);
                let (sx, sy) = (base[0] + c * dx + s * dy, base[1] - s * dx + c * dy);
                let (ix, iy) = (sx.round() as i64, sy.round() as i64);
                if ix < 0 || iy < 0 || ix as usize >= w || iy as usize >= h {
                    continue;
                }
                let src = iy as usize * w + ix as usize;
                // the bone's own pixels, and the neighbouring bone's near the joint (no gaps)
                let l = label[src];
                if l == b as u8
                    || (l < 3
                        && (l as i64 - b as i64).abs() == 1
                        && seg_dist2([sx, sy], kp[chain[b]], kp[chain[b]]) < (0.05 * size).powi(2))
                {
                    let dst = y * w + x;
                    rgb[dst * 3..dst * 3 + 3].copy_from_slice(&sprite.rgb[src * 3..src * 3 + 3]);
                    mask[dst] = 255;
                    rel[dst] = sprite.relative_depth[src] - 0.01; // the curled finger is in front
                }
            }
        }
    }
    let mut keypoints = kp;
    for i in 1..4 {
        keypoints[chain[i]] = posed[i];
    }
    Sprite {
        rgb,
        mask,
        relative_depth: rel,
        keypoints,
        ..sprite.clone()
    }
}
