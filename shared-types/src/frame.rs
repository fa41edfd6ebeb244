//! The RGB-D frame: a typed header (iceoryx2 user header) in front of a byte payload that holds
//! the RGB8 colour image followed, for RGB-D sources, by the u16 depth image. Frames are written
//! in place in shared memory by the transport crate's `FramePublisher`; nothing here copies pixels.

use crate::message::{FrameId, StageStamps, MESSAGE_VERSION};
use crate::zero_copy::zero_copy_send;

/// Largest frame width the streams carry (1280x720, a RealSense D435's largest colour mode).
pub const MAX_WIDTH: u32 = 1280;
/// Largest frame height the streams carry.
pub const MAX_HEIGHT: u32 = 720;
/// Payload bytes of the largest frame: RGB8 plus u16 depth at 1280x720.
pub const MAX_PAYLOAD_BYTES: usize = (MAX_WIDTH * MAX_HEIGHT * 5) as usize;

/// Pinhole intrinsics of the colour image in pixels: u = fx * x / z + cx, v = fy * y / z + cy,
/// with u along image columns (to the right) and v along rows (down). Depth is registered to
/// the colour image (same pixel grid).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[repr(C)]
pub struct Intrinsics {
    /// Focal length along u (columns), pixels.
    pub fx: f64,
    /// Focal length along v (rows), pixels.
    pub fy: f64,
    /// Principal point column, pixels.
    pub cx: f64,
    /// Principal point row, pixels.
    pub cy: f64,
}

zero_copy_send!(Intrinsics { fx, fy, cx, cy });

impl Intrinsics {
    /// Intrinsics like an Intel RealSense D435 colour stream at the given size (about 69 deg
    /// horizontal field of view; principal point at the image centre).
    pub fn d435_like(width: u32, height: u32) -> Self {
        let f = 615.0 * f64::from(width) / 640.0;
        Self {
            fx: f,
            fy: f,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }

    /// The 3D point (camera frame, metres: x right, y down, z forward) seen at pixel column `u`,
    /// row `v` at depth `z_m`.
    pub fn deproject(&self, u: f64, v: f64, z_m: f64) -> [f64; 3] {
        [(u - self.cx) / self.fx * z_m, (v - self.cy) / self.fy * z_m, z_m]
    }

    /// The pixel (column u, row v) where camera-frame point `p` appears; `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 0.0 {
            return None;
        }
        Some([self.fx * p[0] / p[2] + self.cx, self.fy * p[1] / p[2] + self.cy])
    }

    /// Checks the intrinsics against the image they describe: the principal point inside the
    /// image and focal lengths of a real lens (a field of view between about 3 and 170 degrees:
    /// f between 0.05 and 20 image widths), fx and fy within a factor 2 of each other.
    pub fn validate_for(&self, width: u32, height: u32) -> Result<(), FrameError> {
        let (w, h) = (f64::from(width), f64::from(height));
        let bad = |reason: String| {
            Err(FrameError::BadIntrinsics {
                intrinsics: *self,
                reason,
            })
        };
        if ![self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite()) {
            return bad("a value is not a finite number".into());
        }
        for (name, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(0.05 * w..=20.0 * w).contains(&f) {
                return bad(format!(
                    "{name} = {f} px is not a lens's focal length for a {width} px wide image \
                     (expected {:.0}..{:.0} px)",
                    0.05 * w,
                    20.0 * w
                ));
            }
        }
        if !(0.5..=2.0).contains(&(self.fx / self.fy)) {
            return bad("fx and fy differ by more than a factor 2".into());
        }
        if !(0.0..=w).contains(&self.cx) || !(0.0..=h).contains(&self.cy) {
            return bad(format!(
                "the principal point ({}, {}) is outside the {width}x{height} image",
                self.cx, self.cy
            ));
        }
        Ok(())
    }
}

/// Size and content of the frames a camera publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameFormat {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Whether a depth image follows the colour image.
    pub has_depth: bool,
}

impl FrameFormat {
    /// An RGB-D format.
    pub fn rgbd(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            has_depth: true,
        }
    }

    /// A colour-only format (webcams; the monocular pose variant).
    pub fn rgb(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            has_depth: false,
        }
    }

    /// Pixels per image.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Bytes of the RGB8 colour image (rows packed, no padding).
    pub fn color_bytes(&self) -> usize {
        self.pixels() * 3
    }

    /// Bytes of the u16 depth image, 0 for colour-only formats.
    pub fn depth_bytes(&self) -> usize {
        if self.has_depth {
            self.pixels() * 2
        } else {
            0
        }
    }

    /// Bytes of the whole payload.
    pub fn payload_bytes(&self) -> usize {
        self.color_bytes() + self.depth_bytes()
    }

    /// Checks the size against what the streams carry.
    pub fn validate(&self) -> Result<(), FrameError> {
        if self.width == 0 || self.height == 0 || self.width > MAX_WIDTH || self.height > MAX_HEIGHT {
            return Err(FrameError::UnsupportedSize {
                width: self.width,
                height: self.height,
            });
        }
        Ok(())
    }
}

/// Flag bit in [`FrameHeader::flags`]: the payload holds a depth image after the colour image.
pub const FLAG_HAS_DEPTH: u32 = 1;
/// Flag bit: the colour image is mirrored left-right (a selfie view), as some webcams deliver it.
pub const FLAG_MIRRORED: u32 = 2;
/// Flag bit: [`FrameHeader::base_from_camera`] holds the camera's pose in arm 0's base frame
/// (robot-space cameras).
pub const FLAG_POSE_KNOWN: u32 = 4;

/// The typed header of a frame sample (an iceoryx2 user header).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct FrameHeader {
    /// Must equal [`MESSAGE_VERSION`].
    pub version: u32,
    /// Which camera took the frame (0 for the first).
    pub camera_id: u32,
    /// The camera's session, chosen when it starts (never 0; see [`FrameId`]).
    pub epoch: u64,
    /// Frame counter of the session, from 1, strictly increasing while the camera runs.
    pub sequence: u64,
    /// When the frame was captured, CLOCK_MONOTONIC ns (a recording's original capture time is
    /// mapped onto the replay clock so that latency stays meaningful).
    pub capture_time_ns: u64,
    /// Publish stamps; camera-node sets [`crate::Stage::Camera`].
    pub stamps: StageStamps,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Colour-image intrinsics (depth is registered to it).
    pub intrinsics: Intrinsics,
    /// Metres per depth unit (0.001 for a RealSense in its default mode); 0 without depth.
    pub depth_scale_m: f64,
    /// [`FLAG_HAS_DEPTH`], [`FLAG_MIRRORED`], [`FLAG_POSE_KNOWN`].
    pub flags: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// With [`FLAG_POSE_KNOWN`]: the optical frame's pose (x right, y down, z forward) in arm 0's
    /// base frame, [x, y, z (metres), qw, qx, qy, qz].
    pub base_from_camera: [f64; 7],
}

zero_copy_send!(FrameHeader { version, camera_id, epoch, sequence, capture_time_ns, stamps, width, height, intrinsics, depth_scale_m, flags, reserved, base_from_camera } as "rgbd_teleop::FrameHeader::v2");

impl FrameHeader {
    /// The format this header describes.
    pub fn format(&self) -> FrameFormat {
        FrameFormat {
            width: self.width,
            height: self.height,
            has_depth: self.flags & FLAG_HAS_DEPTH != 0,
        }
    }

    /// Whether the colour image is mirrored left-right.
    pub fn mirrored(&self) -> bool {
        self.flags & FLAG_MIRRORED != 0
    }

    /// The camera's pose in arm 0's base frame, when known: ([x, y, z], [qw, qx, qy, qz]).
    pub fn camera_pose(&self) -> Option<([f64; 3], [f64; 4])> {
        let p = self.base_from_camera;
        (self.flags & FLAG_POSE_KNOWN != 0 && p.iter().all(|v| v.is_finite()))
            .then_some(([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]))
    }

    /// The frame's identity.
    pub fn frame_id(&self) -> FrameId {
        FrameId {
            epoch: self.epoch,
            sequence: self.sequence,
        }
    }
}

/// A received (or about to be sent) frame, borrowed from shared memory.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    /// The frame's header.
    pub header: &'a FrameHeader,
    /// RGB8, row-major, `width * 3` bytes per row.
    pub color: &'a [u8],
    /// Depth in units of `header.depth_scale_m`, row-major, 0 = no reading.
    pub depth: Option<&'a [u16]>,
}

impl<'a> FrameView<'a> {
    /// Checks a header and its payload against each other and splits the payload.
    pub fn parse(header: &'a FrameHeader, payload: &'a [u8]) -> Result<Self, FrameError> {
        if header.version != MESSAGE_VERSION {
            return Err(FrameError::UnknownVersion {
                found: header.version,
                expected: MESSAGE_VERSION,
            });
        }
        let format = header.format();
        format.validate()?;
        if payload.len() != format.payload_bytes() {
            return Err(FrameError::WrongPayloadSize {
                width: format.width,
                height: format.height,
                has_depth: format.has_depth,
                expected: format.payload_bytes(),
                found: payload.len(),
            });
        }
        header.intrinsics.validate_for(format.width, format.height)?;
        if format.has_depth && !(header.depth_scale_m.is_finite() && header.depth_scale_m > 0.0) {
            return Err(FrameError::BadDepthScale(header.depth_scale_m));
        }
        let (color, depth_bytes) = payload.split_at(format.color_bytes());
        let depth = if format.has_depth {
            Some(bytemuck::try_cast_slice::<u8, u16>(depth_bytes).map_err(|_| FrameError::Misaligned)?)
        } else {
            None
        };
        Ok(Self { header, color, depth })
    }

    /// Depth in metres at pixel column `u`, row `v`; `None` outside the image, without depth, or
    /// where the sensor gave no reading.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f64> {
        let depth = self.depth?;
        if u >= self.header.width || v >= self.header.height {
            return None;
        }
        let raw = depth[v as usize * self.header.width as usize + u as usize];
        (raw != 0).then(|| f64::from(raw) * self.header.depth_scale_m)
    }
}

/// Why a frame was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The frame was written by another message layout.
    #[error(
        "frame version {found} is not the version this build reads ({expected}); \
         rebuild every node from the same checkout"
    )]
    UnknownVersion {
        /// Version in the frame.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The image size is not one the streams carry.
    #[error(
        "a {width}x{height} frame is not supported: frames must be at most {MAX_WIDTH}x{MAX_HEIGHT} \
         (e.g. 640x480 or 1280x720)"
    )]
    UnsupportedSize {
        /// Width in the header.
        width: u32,
        /// Height in the header.
        height: u32,
    },
    /// The payload does not hold exactly the images the header describes.
    #[error(
        "frame payload is {found} bytes, but a {width}x{height} {} frame needs {expected}",
        if *has_depth { "RGB-D" } else { "RGB" }
    )]
    WrongPayloadSize {
        /// Width in the header.
        width: u32,
        /// Height in the header.
        height: u32,
        /// Whether the header announces depth.
        has_depth: bool,
        /// Bytes the header implies.
        expected: usize,
        /// Bytes received.
        found: usize,
    },
    /// The depth part does not start at an even address.
    #[error("frame depth image is not 2-byte aligned in shared memory")]
    Misaligned,
    /// Intrinsics that cannot describe the image.
    #[error(
        "intrinsics fx {} fy {} cx {} cy {} are invalid: {reason}",
        intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    )]
    BadIntrinsics {
        /// The intrinsics.
        intrinsics: Intrinsics,
        /// What is wrong with them.
        reason: String,
    },
    /// A depth frame without a usable scale.
    #[error("depth scale {0} m/unit is invalid: it must be positive (0.001 for a RealSense)")]
    BadDepthScale(f64),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(width: u32, height: u32, has_depth: bool) -> FrameHeader {
        FrameHeader {
            version: MESSAGE_VERSION,
            width,
            height,
            intrinsics: Intrinsics::d435_like(width, height),
            depth_scale_m: 0.001,
            flags: if has_depth { FLAG_HAS_DEPTH } else { 0 },
            ..Default::default()
        }
    }

    #[test]
    fn a_payload_of_the_wrong_size_is_rejected_with_both_sizes() {
        let h = header(640, 480, true);
        let payload = vec![0u8; 640 * 480 * 3];
        let err = FrameView::parse(&h, &payload).unwrap_err();
        assert_eq!(
            err,
            FrameError::WrongPayloadSize {
                width: 640,
                height: 480,
                has_depth: true,
                expected: 640 * 480 * 5,
                found: 640 * 480 * 3
            }
        );
        assert!(err.to_string().contains("needs 1536000"));
    }

    #[test]
    fn an_unknown_version_is_rejected() {
        let mut h = header(640, 480, false);
        h.version = 99;
        let payload = vec![0u8; 640 * 480 * 3];
        assert!(matches!(
            FrameView::parse(&h, &payload),
            Err(FrameError::UnknownVersion { found: 99, .. })
        ));
    }

    #[test]
    fn oversized_frames_are_rejected() {
        let h = header(1920, 1080, false);
        assert!(matches!(
            FrameView::parse(&h, &[]),
            Err(FrameError::UnsupportedSize { width: 1920, .. })
        ));
    }

    #[test]
    fn depth_is_read_at_column_u_row_v() {
        let h = header(4, 2, true);
        let mut payload = vec![0u8; 4 * 2 * 5];
        // depth pixel at column 3, row 1 = index 7
        let off = 4 * 2 * 3 + 7 * 2;
        payload[off..off + 2].copy_from_slice(&1234u16.to_ne_bytes());
        let view = FrameView::parse(&h, &payload).unwrap();
        assert_eq!(view.depth_m(3, 1), Some(1.234));
        assert_eq!(view.depth_m(1, 3), None);
        assert_eq!(view.depth_m(0, 0), None, "0 is no reading");
    }

    #[test]
    fn intrinsics_that_cannot_describe_the_image_are_refused() {
        let ok = Intrinsics::d435_like(640, 480);
        assert!(ok.validate_for(640, 480).is_ok());
        for (bad, needle) in [
            (Intrinsics { cx: 900.0, ..ok }, "outside the 640x480 image"),
            (Intrinsics { cy: -3.0, ..ok }, "outside"),
            (
                Intrinsics {
                    fx: 1e30,
                    fy: 1e30,
                    ..ok
                },
                "not a lens's focal length",
            ),
            (Intrinsics { fx: 0.0, ..ok }, "focal length"),
            (Intrinsics { fy: f64::NAN, ..ok }, "finite"),
            (
                Intrinsics {
                    fx: 600.0,
                    fy: 100.0,
                    ..ok
                },
                "factor 2",
            ),
        ] {
            let err = bad.validate_for(640, 480).unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
    }

    #[test]
    fn deprojection_inverts_projection() {
        let k = Intrinsics {
            fx: 600.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
        };
        let p = k.deproject(400.0, 100.0, 0.8);
        assert!((p[0] - 80.0 / 600.0 * 0.8).abs() < 1e-12);
        assert!((p[1] + 140.0 / 500.0 * 0.8).abs() < 1e-12);
        let uv = k.project(p).unwrap();
        assert!((uv[0] - 400.0).abs() < 1e-9 && (uv[1] - 100.0).abs() < 1e-9);
    }
}
