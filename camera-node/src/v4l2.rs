//! A webcam through OpenCV's V4L2 capture: colour only, for the monocular pose variant.

use crate::source::{FrameInfo, FrameSource, SourceError};
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
use opencv::videoio::{self, VideoCapture, VideoCaptureTrait, VideoCaptureTraitConst};
use shared_types::frame::{FrameFormat, Intrinsics};
use std::time::Instant;

/// A V4L2 webcam.
pub struct Webcam {
    cap: VideoCapture,
    device: String,
    width: u32,
    height: u32,
    rate_hz: f64,
    intrinsics: Intrinsics,
    start: Instant,
    bgr: Mat,
}

impl Webcam {
    /// Opens `device` (`/dev/videoN` or an index) at the requested size; intrinsics default to
    /// a 69-degree horizontal field of view (calibrate for accurate monocular depth).
    pub fn open(
        device: &str,
        width: u32,
        height: u32,
        intrinsics: Option<Intrinsics>,
    ) -> Result<Self, SourceError> {
        let no_device = |reason: String| SourceError::NoDevice {
            device: device.to_owned(),
            reason,
        };
        let path = if device.chars().all(|c| c.is_ascii_digit()) {
            format!("/dev/video{device}")
        } else {
            device.to_owned()
        };
        if !std::path::Path::new(&path).exists() {
            return Err(no_device(format!("{path} does not exist")));
        }
        let mut cap = VideoCapture::from_file(&path, videoio::CAP_V4L2)?;
        if !cap.is_opened()? {
            return Err(no_device(
                "OpenCV could not open it (busy, or not a capture device?)".into(),
            ));
        }
        cap.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(width))?;
        cap.set(videoio::CAP_PROP_FRAME_HEIGHT, f64::from(height))?;
        let w = cap.get(videoio::CAP_PROP_FRAME_WIDTH)? as u32;
        let h = cap.get(videoio::CAP_PROP_FRAME_HEIGHT)? as u32;
        FrameFormat::rgb(w, h)
            .validate()
            .map_err(|e| no_device(e.to_string()))?;
        let fps = cap.get(videoio::CAP_PROP_FPS)?;
        Ok(Self {
            cap,
            device: path,
            width: w,
            height: h,
            rate_hz: if fps > 0.0 { fps } else { 30.0 },
            intrinsics: intrinsics.unwrap_or_else(|| Intrinsics::d435_like(w, h)),
            start: Instant::now(),
            bgr: Mat::default(),
        })
    }
}

impl FrameSource for Webcam {
    fn format(&self) -> FrameFormat {
        FrameFormat::rgb(self.width, self.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn depth_scale_m(&self) -> f64 {
        0.0
    }

    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    fn next_frame(
        &mut self,
        color: &mut [u8],
        _depth: Option<&mut [u16]>,
    ) -> Result<Option<FrameInfo>, SourceError> {
        if !self.cap.read(&mut self.bgr)? || self.bgr.empty() {
            return Err(SourceError::NoDevice {
                device: self.device.clone(),
                reason: "the camera stopped delivering frames".into(),
            });
        }
        if (self.bgr.cols() as u32, self.bgr.rows() as u32) != (self.width, self.height) {
            return Err(SourceError::NoDevice {
                device: self.device.clone(),
                reason: "the camera changed its frame size".into(),
            });
        }
        let mut rgb = Mat::default();
        opencv::imgproc::cvt_color(&self.bgr, &mut rgb, opencv::imgproc::COLOR_BGR2RGB, 0)?;
        color.copy_from_slice(rgb.data_bytes()?);
        Ok(Some(FrameInfo {
            source_time_s: self.start.elapsed().as_secs_f64(),
            operator: None,
        }))
    }

    fn rewind(&mut self) -> Result<(), SourceError> {
        Ok(())
    }
}
