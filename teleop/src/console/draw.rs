//! Drawing on RGB8 images for the console's views: lines, dots, arrows, and the hand skeleton.
//! Plain pixel loops (the images are small and drawn a few times a second).

use shared_types::hands::FINGER_BONES;
/// An RGB8 image being drawn on.
pub struct Canvas<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// RGB8, rows packed.
    pub rgb: &'a mut [u8],
}

impl Canvas<'_> {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let o = (y as usize * self.width + x as usize) * 3;
            self.rgb[o..o + 3].copy_from_slice(&c);
        }
    }

    /// A filled disc of radius `r` at (`x`, `y`).
    pub fn dot(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.put(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }

    /// A line `width` pixels thick from `a` to `b`.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: [u8; 3]) {
        if !a.iter().chain(&b).all(|v| v.is_finite()) {
            return;
        }
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len.ceil() as usize).clamp(1, 4096);
        for i in 0..=steps {
            let f = i as f64 / steps as f64;
            self.dot(a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, width / 2.0, c);
        }
    }

    /// An arrow from `a` to `b` with a head.
    pub fn arrow(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: [u8; 3]) {
        self.line(a, b, width, c);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1.0 {
            return;
        }
        let (ux, uy) = (dx / len, dy / len);
        let head = (len * 0.3).clamp(6.0, 24.0);
        for s in [-1.0, 1.0] {
            let (hx, hy) = (
                -ux * head + s * -uy * head * 0.5,
                -uy * head + s * ux * head * 0.5,
            );
            self.line(b, [b[0] + hx, b[1] + hy], width, c);
        }
    }

    /// The 21 keypoints and the bones between them.
    pub fn skeleton(&mut self, keypoints: &[[f32; 2]; 21], bone: [u8; 3], joint: [u8; 3]) {
        let p = |i: usize| [f64::from(keypoints[i][0]), f64::from(keypoints[i][1])];
        // The fingers, and the palm's outer edge (wrist to pinky base) that closes the hand.
        for (a, b) in FINGER_BONES.into_iter().chain([(0, 17)]) {
            self.line(p(a), p(b), 2.0, bone);
        }
        for i in 0..21 {
            self.dot(p(i)[0], p(i)[1], 3.0, joint);
        }
    }

    /// A rectangle's outline.
    pub fn frame(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3]) {
        self.line([x0, y0], [x1, y0], 2.0, c);
        self.line([x1, y0], [x1, y1], 2.0, c);
        self.line([x1, y1], [x0, y1], 2.0, c);
        self.line([x0, y1], [x0, y0], 2.0, c);
    }
}

/// An RGB8 image as a JPEG.
pub fn jpeg(rgb: &[u8], width: usize, height: usize, quality: u8) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    let encoder = jpeg_encoder::Encoder::new(&mut out, quality);
    encoder
        .encode(
            rgb,
            u16::try_from(width).ok()?,
            u16::try_from(height).ok()?,
            jpeg_encoder::ColorType::Rgb,
        )
        .ok()?;
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_dots_land_where_they_are_drawn_and_off_image_is_ignored() {
        let mut rgb = vec![0u8; 20 * 10 * 3];
        let mut c = Canvas {
            width: 20,
            height: 10,
            rgb: &mut rgb,
        };
        c.line([2.0, 5.0], [17.0, 5.0], 1.0, [255, 0, 0]);
        c.dot(-50.0, 1e9, 3.0, [0, 255, 0]);
        c.line([f64::NAN, 0.0], [3.0, 3.0], 1.0, [0, 0, 255]);
        let at = |x: usize, y: usize| {
            [
                rgb[(y * 20 + x) * 3],
                rgb[(y * 20 + x) * 3 + 1],
                rgb[(y * 20 + x) * 3 + 2],
            ]
        };
        assert_eq!(at(10, 5), [255, 0, 0]);
        assert_eq!(at(10, 0), [0, 0, 0]);
        let j = jpeg(&rgb, 20, 10, 80).unwrap();
        assert_eq!(&j[..2], &[0xFF, 0xD8]);
    }
}
