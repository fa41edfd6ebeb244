//! Images as the pose pipeline sees them: borrowed RGB8 and u16 depth buffers (from shared
//! memory or a decoded file), and decoding of image files through OpenCV.

use std::path::Path;

/// An RGB8 image, rows packed.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width * height * 3` bytes, R G B.
    pub data: &'a [u8],
}

/// A depth image registered to the colour image.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Depth in units of `scale_m`, row-major; 0 = no reading.
    pub data: &'a [u16],
    /// Metres per unit.
    pub scale_m: f64,
}

impl DepthImage<'_> {
    /// Depth in metres at column `u`, row `v`; `None` outside or without a reading.
    pub fn at(&self, u: i64, v: i64) -> Option<f64> {
        if u < 0 || v < 0 || u as usize >= self.width || v as usize >= self.height {
            return None;
        }
        let raw = self.data[v as usize * self.width + u as usize];
        (raw != 0).then(|| f64::from(raw) * self.scale_m)
    }
}

/// An image file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ImageLoadError {
    /// The file is missing, unreadable or not an image OpenCV decodes.
    #[error("cannot read image {path}: missing, unreadable or not a PNG/JPEG file")]
    Unreadable {
        /// The path.
        path: String,
    },
    /// An image too large to be a camera frame (a decompression bomb, or the wrong file).
    #[error(
        "image {path} is {width}x{height}: larger than {MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE}, which no \
         camera the pipeline reads delivers; scale it down first"
    )]
    TooLarge {
        /// The path.
        path: String,
        /// Its width.
        width: u64,
        /// Its height.
        height: u64,
    },
    /// A depth image that is not single-channel 16-bit.
    #[error("depth image {path} must be a single-channel 16-bit PNG (got {channels} channels, {bits}-bit)")]
    NotDepth {
        /// The path.
        path: String,
        /// Channels found.
        channels: i32,
        /// Bits per channel found.
        bits: i32,
    },
    /// OpenCV failed.
    #[error("OpenCV failed while decoding {path}")]
    OpenCv {
        /// The path.
        path: String,
        /// OpenCV's error.
        source: opencv::Error,
    },
}

/// An owned decoded colour image.
pub struct OwnedRgb {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// RGB8 bytes.
    pub data: Vec<u8>,
}

impl OwnedRgb {
    /// A borrowed view.
    pub fn view(&self) -> RgbImage<'_> {
        RgbImage {
            width: self.width,
            height: self.height,
            data: &self.data,
        }
    }

    /// The image mirrored left-right.
    pub fn flipped(&self) -> OwnedRgb {
        let mut data = vec![0u8; self.data.len()];
        for y in 0..self.height {
            for x in 0..self.width {
                let s = (y * self.width + x) * 3;
                let d = (y * self.width + (self.width - 1 - x)) * 3;
                data[d..d + 3].copy_from_slice(&self.data[s..s + 3]);
            }
        }
        OwnedRgb {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

/// The largest side of an image file the CLI decodes (a 4K camera frame is 3840 wide).
pub const MAX_IMAGE_SIDE: u64 = 4096;

/// The size a PNG or JPEG file declares in its header, read without decoding the pixels;
/// `None` for other or unreadable files (OpenCV then says what is wrong).
pub fn declared_size(path: &Path) -> Option<(u64, u64)> {
    use std::io::Read;
    let mut head = Vec::with_capacity(64 << 10);
    std::fs::File::open(path)
        .ok()?
        .take(1 << 20)
        .read_to_end(&mut head)
        .ok()?;
    if head.starts_with(b"\x89PNG\r\n\x1a\n") && head.len() >= 24 && &head[12..16] == b"IHDR" {
        let be = |b: &[u8]| u64::from(u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
        return Some((be(&head[16..20]), be(&head[20..24])));
    }
    if head.starts_with(&[0xFF, 0xD8]) {
        // JPEG: walk the markers to the first start-of-frame (SOF0..SOF15 but DHT, JPG, DAC).
        let mut i = 2;
        while i + 9 < head.len() {
            if head[i] != 0xFF {
                return None;
            }
            let marker = head[i + 1];
            let len = usize::from(u16::from_be_bytes([head[i + 2], head[i + 3]]));
            if (0xC0..=0xCF).contains(&marker) && ![0xC4, 0xC8, 0xCC].contains(&marker) {
                let h = u64::from(u16::from_be_bytes([head[i + 5], head[i + 6]]));
                let w = u64::from(u16::from_be_bytes([head[i + 7], head[i + 8]]));
                return Some((w, h));
            }
            i += 2 + len;
        }
    }
    None
}

/// Refuses files that declare a size over [`MAX_IMAGE_SIDE`] before OpenCV decodes them.
fn check_size(path: &Path) -> Result<(), ImageLoadError> {
    match declared_size(path) {
        Some((width, height)) if width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE => {
            Err(ImageLoadError::TooLarge {
                path: path.display().to_string(),
                width,
                height,
            })
        }
        _ => Ok(()),
    }
}

fn cv_err(path: &Path) -> impl Fn(opencv::Error) -> ImageLoadError + '_ {
    move |source| ImageLoadError::OpenCv {
        path: path.display().to_string(),
        source,
    }
}

/// Decodes a colour image file (PNG, JPEG) to RGB8.
pub fn load_rgb(path: &Path) -> Result<OwnedRgb, ImageLoadError> {
    use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
    use opencv::{imgcodecs, imgproc};
    let unreadable = || ImageLoadError::Unreadable {
        path: path.display().to_string(),
    };
    let name = path.to_str().ok_or_else(unreadable)?;
    if !path.is_file() {
        return Err(unreadable());
    }
    check_size(path)?;
    let bgr = imgcodecs::imread(name, imgcodecs::IMREAD_COLOR).map_err(cv_err(path))?;
    if bgr.empty() {
        return Err(unreadable());
    }
    let mut rgb = Mat::default();
    imgproc::cvt_color(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB, 0).map_err(cv_err(path))?;
    let data = rgb.data_bytes().map_err(cv_err(path))?.to_vec();
    Ok(OwnedRgb {
        width: rgb.cols() as usize,
        height: rgb.rows() as usize,
        data,
    })
}

/// Decodes a 16-bit single-channel depth PNG; returns (width, height, values).
pub fn load_depth(path: &Path) -> Result<(usize, usize, Vec<u16>), ImageLoadError> {
    use opencv::core::{MatTraitConst, MatTraitConstManual, CV_16U};
    use opencv::imgcodecs;
    let unreadable = || ImageLoadError::Unreadable {
        path: path.display().to_string(),
    };
    let name = path.to_str().ok_or_else(unreadable)?;
    if !path.is_file() {
        return Err(unreadable());
    }
    check_size(path)?;
    let m = imgcodecs::imread(name, imgcodecs::IMREAD_UNCHANGED).map_err(cv_err(path))?;
    if m.empty() {
        return Err(unreadable());
    }
    if m.channels() != 1 || m.depth() != CV_16U {
        let bits = if m.depth() == CV_16U { 16 } else { 8 };
        return Err(ImageLoadError::NotDepth {
            path: path.display().to_string(),
            channels: m.channels(),
            bits,
        });
    }
    let values: Vec<u16> = m.data_typed::<u16>().map_err(cv_err(path))?.to_vec();
    Ok((m.cols() as usize, m.rows() as usize, values))
}

/// `image` scaled by `scale` (OpenCV's area or bilinear resampling) and pasted with its centre
/// at (`cx`, `cy`) on a `width` x `height` canvas of colour `fill`; parts outside are cut off.
/// Returns the canvas and the pasted image's top-left corner (which may be negative).
pub fn scaled_on_canvas(
    image: &OwnedRgb,
    scale: f64,
    width: usize,
    height: usize,
    cx: f64,
    cy: f64,
    fill: [u8; 3],
) -> Result<(OwnedRgb, [f64; 2]), opencv::Error> {
    use opencv::core::{Mat, MatTraitConst, MatTraitConstManual, Size};
    use opencv::imgproc;
    let flat = Mat::from_slice(&image.data)?;
    let src = flat.reshape(3, image.height as i32)?;
    let (sw, sh) = (
        ((image.width as f64) * scale).round().max(1.0) as i32,
        ((image.height as f64) * scale).round().max(1.0) as i32,
    );
    let mut scaled = Mat::default();
    let interp = if scale < 1.0 {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    };
    imgproc::resize(&src, &mut scaled, Size::new(sw, sh), 0.0, 0.0, interp)?;
    let bytes = scaled.data_bytes()?;
    let mut data: Vec<u8> = (0..width * height).flat_map(|_| fill).collect();
    let x0 = (cx - f64::from(sw) / 2.0).round() as i64;
    let y0 = (cy - f64::from(sh) / 2.0).round() as i64;
    for y in 0..i64::from(sh) {
        let ty = y0 + y;
        if ty < 0 || ty >= height as i64 {
            continue;
        }
        for x in 0..i64::from(sw) {
            let tx = x0 + x;
            if tx < 0 || tx >= width as i64 {
                continue;
            }
            let s = ((y * i64::from(sw) + x) * 3) as usize;
            let d = ((ty * width as i64 + tx) * 3) as usize;
            data[d..d + 3].copy_from_slice(&bytes[s..s + 3]);
        }
    }
    Ok((OwnedRgb { width, height, data }, [x0 as f64, y0 as f64]))
}
