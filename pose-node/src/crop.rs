//! MediaPipe's ImageToTensorCalculator (OpenCV back end): the rotated region is warped onto the
//! model's input grid by cv::warpPerspective (bilinear, 8-bit), pixel values scaled to [0, 1],
//! NHWC float RGB. Destination pixel (x, y) samples the source where the region's corners map
//! to the grid's corners (0, 0) .. (W, H), as MediaPipe's matrix from cv::boxPoints does.

use crate::geometry::NormRect;
use crate::image::RgbImage;

/// What a sample outside the image reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Zero (black): the palm detector's letterbox.
    Zero,
    /// The nearest edge pixel: the landmark model's crops.
    Replicate,
}

/// Letterbox padding of a crop, as fractions of the output (left, top, right, bottom).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Padding {
    /// Left.
    pub left: f32,
    /// Top.
    pub top: f32,
    /// Right.
    pub right: f32,
    /// Bottom.
    pub bottom: f32,
}

/// Grows `rect` so its pixel aspect matches the output's (MediaPipe's PadRoi with
/// keep_aspect_ratio) and returns the padding that adds.
pub fn pad_to_aspect(rect: &mut NormRect, image: &RgbImage, out_w: usize, out_h: usize) -> Padding {
    let tensor_aspect = out_h as f32 / out_w as f32;
    let roi_w = rect.width * image.width as f32;
    let roi_h = rect.height * image.height as f32;
    let roi_aspect = roi_h / roi_w;
    if tensor_aspect > roi_aspect {
        let v = (1.0 - roi_aspect / tensor_aspect) / 2.0;
        rect.height = roi_w * tensor_aspect / image.height as f32;
        Padding {
            left: 0.0,
            top: v,
            right: 0.0,
            bottom: v,
        }
    } else {
        let h = (1.0 - tensor_aspect / roi_aspect) / 2.0;
        rect.width = roi_h / tensor_aspect / image.width as f32;
        Padding {
            left: h,
            top: 0.0,
            right: h,
            bottom: 0.0,
        }
    }
}

/// Writes the region `rect` of `image` into `out` (out_h x out_w x 3 floats in [0, 1]) as
/// MediaPipe does: cv::warpPerspective, bilinear, onto 8-bit pixels, then scaled by 1/255.
/// Its fixed-point interpolation and rounding to 8 bits included, the models see MediaPipe's
/// own input: the keypoints came within 0.01 px of MediaPipe's, against 0.19 px with the
/// float bilinear loop this replaces, and a tracking frame took 6.1 ms against 7.8 ms with it
/// (`pose-node bench`, one run each; this warp takes 0.35 ms).
pub fn crop_to_tensor(
    image: &RgbImage,
    rect: &NormRect,
    out_w: usize,
    out_h: usize,
    border: Border,
    out: &mut [f32],
) -> Result<(), opencv::Error> {
    use opencv::core::{
        Mat, MatTraitConst, MatTraitConstManual, Scalar, Size, BORDER_CONSTANT, BORDER_REPLICATE,
    };
    use opencv::imgproc;
    if out.len() != out_w * out_h * 3 || image.data.len() != image.width * image.height * 3 {
        return Err(opencv::Error::new(
            opencv::core::StsBadSize,
            format!(
                "a {}x{} RGB image of {} bytes into a {out_w}x{out_h} RGB tensor of {} floats",
                image.width,
                image.height,
                image.data.len(),
                out.len()
            ),
        ));
    }
    let [ox, oy, ax, ay, bx, by] = source_of_grid(image, rect, out_w, out_h);
    // destination grid (u, v) -> source pixel: the map warpPerspective inverts, given as is
    let m = Mat::from_slice_2d(&[[ax, bx, ox], [ay, by, oy], [0.0, 0.0, 1.0]])?;
    let src = Mat::from_slice(image.data)?;
    let src = src.reshape(3, image.height as i32)?;
    let mut warped = Mat::default();
    imgproc::warp_perspective(
        &src,
        &mut warped,
        &m,
        Size::new(out_w as i32, out_h as i32),
        imgproc::INTER_LINEAR | imgproc::WARP_INVERSE_MAP,
        match border {
            Border::Zero => BORDER_CONSTANT,
            Border::Replicate => BORDER_REPLICATE,
        },
        Scalar::all(0.0),
    )?;
    let bytes = warped.data_bytes()?;
    for (o, &b) in out.iter_mut().zip(bytes) {
        *o = f32::from(b) * (1.0 / 255.0);
    }
    Ok(())
}

/// Where the output grid samples the source: pixel (u, v) of the output reads source pixel
/// (ox + ax u + bx v, oy + ay u + by v), the region's corners on the grid's corners.
fn source_of_grid(image: &RgbImage, rect: &NormRect, out_w: usize, out_h: usize) -> [f64; 6] {
    let (iw, ih) = (image.width as f64, image.height as f64);
    let (cx, cy) = (f64::from(rect.x_center) * iw, f64::from(rect.y_center) * ih);
    let (w, h) = (f64::from(rect.width) * iw, f64::from(rect.height) * ih);
    let (s, c) = f64::from(rect.rotation).sin_cos();
    let (ax, ay) = (c * w / out_w as f64, s * w / out_w as f64); // d src / d u
    let (bx, by) = (-s * h / out_h as f64, c * h / out_h as f64); // d src / d v
    let ox = cx - 0.5 * (c * w) + 0.5 * (s * h);
    let oy = cy - 0.5 * (s * w) - 0.5 * (c * h);
    [ox, oy, ax, ay, bx, by]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rgb(width: usize, height: usize, data: &[u8]) -> RgbImage<'_> {
        RgbImage { width, height, data }
    }

    #[test]
    fn an_unrotated_full_image_crop_samples_the_pixel_grid() {
        // 4x2 image, crop it whole to 4x2: pixel (x, y) of the output samples (x, y).
        let data: Vec<u8> = (0..8).flat_map(|i| [i * 10, 0, 255]).collect();
        let image = rgb(4, 2, &data);
        let rect = NormRect::WHOLE;
        let mut out = vec![0.0; 4 * 2 * 3];
        crop_to_tensor(&image, &rect, 4, 2, Border::Zero, &mut out).unwrap();
        for i in 0..8 {
            assert!((out[i * 3] - (i as f32 * 10.0) / 255.0).abs() < 1e-6, "pixel {i}");
            assert!((out[i * 3 + 2] - 1.0).abs() < 1e-6);
        }
    }

    /// Bilinear sampling in floating point, pixel by pixel: what the warp approximates (OpenCV
    /// interpolates at 1/32 px in fixed point and rounds to 8 bits).
    fn bilinear(image: &RgbImage, x: f64, y: f64, border: Border) -> [f64; 3] {
        let (w, h) = (image.width as i64, image.height as i64);
        let at = |xi: i64, yi: i64| -> [f64; 3] {
            let (xi, yi) = match border {
                Border::Zero if xi < 0 || yi < 0 || xi >= w || yi >= h => return [0.0; 3],
                Border::Zero => (xi, yi),
                Border::Replicate => (xi.clamp(0, w - 1), yi.clamp(0, h - 1)),
            };
            let i = (yi * w + xi) as usize * 3;
            [0, 1, 2].map(|k| f64::from(image.data[i + k]))
        };
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (p00, p10, p01, p11) = (at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1));
        [0, 1, 2].map(|k| {
            let top = p00[k] + (p10[k] - p00[k]) * fx;
            let bottom = p01[k] + (p11[k] - p01[k]) * fx;
            top + (bottom - top) * fy
        })
    }

    #[test]
    fn a_rotated_scaled_crop_is_the_bilinear_sample_of_its_region_to_8_bits() {
        // a smooth 64x48 image (a sharp one would magnify the 1/32 px step) and a region
        // rotated by 0.6 rad that reaches past the image's corner
        let (w, h) = (64usize, 48usize);
        let data: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                [
                    (120.0 + 100.0 * (x / 9.0).sin()) as u8,
                    (3.0 * y) as u8,
                    (x + 2.0 * y) as u8,
                ]
            })
            .collect();
        let image = rgb(w, h, &data);
        let rect = NormRect {
            x_center: 0.7,
            y_center: 0.6,
            width: 0.6,
            height: 0.8,
            rotation: 0.6,
        };
        let (ow, oh) = (24usize, 24usize);
        for border in [Border::Zero, Border::Replicate] {
            let mut out = vec![0.0; ow * oh * 3];
            crop_to_tensor(&image, &rect, ow, oh, border, &mut out).unwrap();
            let [ox, oy, ax, ay, bx, by] = source_of_grid(&image, &rect, ow, oh);
            let mut outside = 0;
            for v in 0..oh {
                for u in 0..ow {
                    let (x, y) = (
                        ox + ax * u as f64 + bx * v as f64,
                        oy + ay * u as f64 + by * v as f64,
                    );
                    outside += usize::from(x < 0.0 || y < 0.0 || x > (w - 1) as f64 || y > (h - 1) as f64);
                    let want = bilinear(&image, x, y, border);
                    for k in 0..3 {
                        let got = f64::from(out[(v * ow + u) * 3 + k]) * 255.0;
                        // 1/32 px on the zero border's step (up to 220 levels a pixel): 3.4
                        assert!(
                            (got - want[k]).abs() <= 4.0,
                            "{border:?} ({u}, {v}) channel {k}: {got} vs {}",
                            want[k]
                        );
                    }
                }
            }
            assert!(
                outside > 20,
                "the region reaches past the image: {outside} samples"
            );
        }
    }

    #[test]
    fn a_degenerate_region_reads_the_border_and_never_crashes() {
        let data: Vec<u8> = (0..64 * 48 * 3).map(|i| (i % 251) as u8).collect();
        let image = rgb(64, 48, &data);
        let r = |x_center, width, rotation| NormRect {
            x_center,
            y_center: 0.5,
            width,
            height: 0.5,
            rotation,
        };
        for rect in [
            r(f32::NAN, 0.5, 0.0),
            r(0.5, f32::INFINITY, 0.0),
            r(0.5, 0.5, f32::NAN),
            r(1e30, 1e30, 1.0),
            r(0.5, 0.0, 0.0),
        ] {
            for border in [Border::Zero, Border::Replicate] {
                let mut out = vec![-1.0; 16 * 16 * 3];
                crop_to_tensor(&image, &rect, 16, 16, border, &mut out).unwrap();
                assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{rect:?} {border:?}");
            }
        }
    }

    #[test]
    fn a_tensor_of_the_wrong_size_is_an_error_not_a_panic() {
        let data = vec![0u8; 4 * 2 * 3];
        let image = rgb(4, 2, &data);
        let mut out = vec![0.0; 10];
        let e = crop_to_tensor(&image, &NormRect::WHOLE, 4, 2, Border::Zero, &mut out).unwrap_err();
        assert!(e.message.contains("4x2 RGB tensor of 10 floats"), "{e}");
    }

    #[test]
    fn letterboxing_a_landscape_image_pads_top_and_bottom() {
        let data = vec![0u8; 640 * 480 * 3];
        let image = rgb(640, 480, &data);
        let mut rect = NormRect::WHOLE;
        let pad = pad_to_aspect(&mut rect, &image, 192, 192);
        assert!((pad.top - 0.125).abs() < 1e-6 && pad.left == 0.0);
        assert!((rect.height * 480.0 - 640.0).abs() < 1e-3);
    }
}
