//! The image codecs of a recording, pure and without I/O: colour as H.264 ([`h264`]) or JPEG
//! ([`jpeg`]), depth lossless as RVL ([`rvl`]); which one a recording uses ([`ColorCodec`],
//! [`DepthCodec`], [`ImageSettings`]) and the Foxglove message each makes ([`encode_color`],
//! [`encode_depth`]); and the way back to pixels for replay and export ([`ColorDecoder`],
//! [`decode_depth`]).

pub mod h264;
pub mod jpeg;
pub mod rvl;

use foxglove::messages::{CompressedImage, CompressedVideo, RawImage};
use prost::Message;

/// An image could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// A buffer of the wrong size.
    #[error("{what} of {got} elements does not fit {width}x{height}")]
    Size {
        /// What was given.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The width it should fit.
        width: u32,
        /// The height.
        height: u32,
    },
    /// H.264 in 4:2:0 needs even sizes.
    #[error("{width}x{height}: H.264 needs an even width and height (use color = \"jpeg\" or \"raw\" for this camera)")]
    OddSize {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// The codec library failed.
    #[error("{what} failed: {why}")]
    Codec {
        /// Which.
        what: &'static str,
        /// Its error.
        why: String,
    },
    /// Data that does not decode.
    #[error("{what} does not decode: {why}")]
    Corrupt {
        /// What.
        what: &'static str,
        /// Why.
        why: String,
    },
}

/// How a recording stores colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColorCodec {
    /// `foxglove.CompressedVideo` H.264 (the default: ~1/100 of raw).
    #[default]
    H264,
    /// `foxglove.CompressedImage` JPEG, every frame on its own.
    Jpeg,
    /// `foxglove.RawImage` rgb8, as captured (~28 MB/s for 640x480 at 30 Hz).
    Raw,
}

/// How a recording stores depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthCodec {
    /// `foxglove.CompressedImage` "16UC1; compressedDepth rvl", lossless (the default).
    #[default]
    Rvl,
    /// `foxglove.RawImage` 16UC1 (what Foxglove's image panel shows).
    Raw,
    /// Not recorded (a dataset for learning from colour needs none; the replay is then RGB
    /// only, for the monocular pose node).
    Off,
}

impl ColorCodec {
    /// The Foxglove schema of its messages.
    pub fn schema(self) -> &'static str {
        match self {
            Self::H264 => schemas::COMPRESSED_VIDEO,
            Self::Jpeg => schemas::COMPRESSED_IMAGE,
            Self::Raw => schemas::RAW_IMAGE,
        }
    }
}

impl DepthCodec {
    /// The Foxglove schema of its messages.
    pub fn schema(self) -> &'static str {
        match self {
            Self::Rvl => schemas::COMPRESSED_IMAGE,
            Self::Raw | Self::Off => schemas::RAW_IMAGE,
        }
    }
}

/// The image settings of a recording.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageSettings {
    /// Colour: "h264", "jpeg" or "raw".
    pub color: ColorCodec,
    /// Depth: "rvl" (lossless) or "raw".
    pub depth: DepthCodec,
    /// H.264: bits per second per 640x480 at 30 Hz (scaled by each camera's pixel rate).
    pub h264_bitrate_kbps: u32,
    /// H.264: seconds from one keyframe to the next (every episode starts with one too).
    pub keyframe_interval_s: f64,
    /// H.264: the coarsest quantiser allowed (0-51; lower is better and bigger).
    pub h264_max_qp: u8,
    /// JPEG quality, 1-100.
    pub jpeg_quality: u8,
    /// Frames waiting per camera for its encoder; more are dropped (and counted), never waited
    /// for.
    pub queue: usize,
}

impl Default for ImageSettings {
    fn default() -> Self {
        Self {
            color: ColorCodec::H264,
            depth: DepthCodec::Rvl,
            h264_bitrate_kbps: 8000,
            keyframe_interval_s: 1.0,
            h264_max_qp: 22,
            jpeg_quality: 90,
            queue: 8,
        }
    }
}

impl ImageSettings {
    /// What is wrong with these settings, if anything.
    pub fn check(&self) -> Result<(), String> {
        if !(100..=100_000).contains(&self.h264_bitrate_kbps) {
            return Err(format!(
                "recording.h264_bitrate_kbps must be 100..100000, got {}",
                self.h264_bitrate_kbps
            ));
        }
        if !(self.keyframe_interval_s > 0.0 && self.keyframe_interval_s <= 60.0) {
            return Err(format!(
                "recording.keyframe_interval_s must be in (0, 60] s, got {}",
                self.keyframe_interval_s
            ));
        }
        if self.h264_max_qp > 51 {
            return Err(format!(
                "recording.h264_max_qp must be 0..51, got {}",
                self.h264_max_qp
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(format!(
                "recording.jpeg_quality must be 1..100, got {}",
                self.jpeg_quality
            ));
        }
        if !(1..=1000).contains(&self.queue) {
            return Err(format!(
                "recording.queue must be 1..1000 frames, got {}",
                self.queue
            ));
        }
        Ok(())
    }

    /// The H.264 settings of a `width` x `height` camera at `rate_hz`.
    pub fn h264(&self, width: u32, height: u32, rate_hz: f64) -> h264::H264Settings {
        let rate = rate_hz.clamp(1.0, 240.0);
        let share = (f64::from(width) * f64::from(height) * rate) / (640.0 * 480.0 * 30.0);
        h264::H264Settings {
            bitrate_bps: ((f64::from(self.h264_bitrate_kbps) * 1000.0 * share) as u32).max(64_000),
            keyframe_interval: (self.keyframe_interval_s * rate).round().max(1.0) as u32,
            rate_hz: rate as f32,
            max_qp: self.h264_max_qp,
        }
    }
}

/// The Foxglove schema names of image messages.
pub mod schemas {
    /// Uncompressed.
    pub const RAW_IMAGE: &str = "foxglove.RawImage";
    /// JPEG colour and RVL depth.
    pub const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
    /// H.264 colour.
    pub const COMPRESSED_VIDEO: &str = "foxglove.CompressedVideo";
}

/// One image message, encoded: its schema and its protobuf bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMessage {
    /// The Foxglove schema ([`schemas`]).
    pub schema: &'static str,
    /// The message.
    pub data: Vec<u8>,
    /// An H.264 keyframe (or a frame decodable alone: JPEG, raw, depth).
    pub keyframe: bool,
}

/// A colour camera's encoder: keeps what a stream needs from frame to frame (H.264's
/// references).
#[derive(Debug)]
pub struct ColorEncoder {
    codec: ColorCodec,
    settings: ImageSettings,
    h264: Option<h264::H264Encoder>,
    rate_hz: f64,
    scratch: Vec<u8>,
}

impl ColorEncoder {
    /// An encoder for a camera of about `rate_hz` frames a second.
    pub fn new(settings: ImageSettings, rate_hz: f64) -> Self {
        Self {
            codec: settings.color,
            settings,
            h264: None,
            rate_hz,
            scratch: Vec::new(),
        }
    }

    /// Encodes one rgb8 frame as its message; `keyframe` asks for an H.264 keyframe.
    pub fn encode(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        stamp: foxglove::messages::Timestamp,
        frame_id: &str,
        keyframe: bool,
    ) -> Result<ImageMessage, CodecError> {
        match self.codec {
            ColorCodec::Raw => Ok(ImageMessage {
                schema: schemas::RAW_IMAGE,
                data: RawImage {
                    timestamp: Some(stamp),
                    frame_id: frame_id.into(),
                    width,
                    height,
                    encoding: "rgb8".into(),
                    step: width * 3,
                    data: foxglove::bytes::Bytes::copy_from_slice(rgb),
                }
                .encode_to_vec(),
                keyframe: true,
            }),
            ColorCodec::Jpeg => {
                jpeg::encode_into(rgb, width, height, self.settings.jpeg_quality, &mut self.scratch)?;
                Ok(ImageMessage {
                    schema: schemas::COMPRESSED_IMAGE,
                    data: CompressedImage {
                        timestamp: Some(stamp),
                        frame_id: frame_id.into(),
                        data: foxglove::bytes::Bytes::copy_from_slice(&self.scratch),
                        format: jpeg::FORMAT.into(),
                    }
                    .encode_to_vec(),
                    keyframe: true,
                })
            }
            ColorCodec::H264 => {
                let encoder = match &mut self.h264 {
                    Some(e) => e,
                    None => self.h264.insert(h264::H264Encoder::new(
                        width,
                        height,
                        self.settings.h264(width, height, self.rate_hz),
                    )?),
                };
                let frame = encoder.encode(rgb, keyframe)?;
                Ok(ImageMessage {
                    schema: schemas::COMPRESSED_VIDEO,
                    data: CompressedVideo {
                        timestamp: Some(stamp),
                        frame_id: frame_id.into(),
                        data: foxglove::bytes::Bytes::from(frame.data),
                        format: h264::FORMAT.into(),
                    }
                    .encode_to_vec(),
                    keyframe: frame.keyframe,
                })
            }
        }
    }
}

/// Encodes one depth image (16-bit units of the recording's depth scale) as its message.
pub fn encode_depth(
    codec: DepthCodec,
    depth: &[u16],
    width: u32,
    height: u32,
    stamp: foxglove::messages::Timestamp,
    frame_id: &str,
) -> Result<ImageMessage, CodecError> {
    let data = match codec {
        DepthCodec::Off => {
            return Err(CodecError::Codec {
                what: "depth encoder",
                why: "depth = \"off\" records no depth".into(),
            })
        }
        DepthCodec::Raw => {
            if depth.len() != width as usize * height as usize {
                return Err(CodecError::Size {
                    what: "depth image",
                    got: depth.len(),
                    width,
                    height,
                });
            }
            RawImage {
                timestamp: Some(stamp),
                frame_id: frame_id.into(),
                width,
                height,
                encoding: "16UC1".into(),
                step: width * 2,
                data: foxglove::bytes::Bytes::from(
                    depth.iter().flat_map(|d| d.to_le_bytes()).collect::<Vec<u8>>(),
                ),
            }
            .encode_to_vec()
        }
        DepthCodec::Rvl => CompressedImage {
            timestamp: Some(stamp),
            frame_id: frame_id.into(),
            data: foxglove::bytes::Bytes::from(rvl::encode(depth, width, height)?),
            format: rvl::FORMAT.into(),
        }
        .encode_to_vec(),
    };
    Ok(ImageMessage {
        schema: codec.schema(),
        data,
        keyframe: true,
    })
}

/// A decoded colour picture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Picture {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// rgb8, row-major.
    pub rgb: Vec<u8>,
}

/// Turns one colour topic's messages (in order) back into pictures, whatever its schema.
#[derive(Debug, Default)]
pub struct ColorDecoder {
    h264: Option<h264::H264Decoder>,
}

impl ColorDecoder {
    /// A decoder for one topic.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes one message of `schema`: `None` for an H.264 frame before the stream's first
    /// keyframe (nothing to show yet).
    pub fn decode(&mut self, schema: &str, data: &[u8]) -> Result<Option<Picture>, CodecError> {
        let corrupt = |e: prost::DecodeError| CodecError::Corrupt {
            what: "image message",
            why: e.to_string(),
        };
        let (width, height, rgb) = match schema {
            schemas::RAW_IMAGE => {
                let img = RawImage::decode(data).map_err(corrupt)?;
                if img.encoding != "rgb8" || img.data.len() != img.width as usize * img.height as usize * 3 {
                    return Err(CodecError::Corrupt {
                        what: "colour image",
                        why: format!(
                            "{} {}x{} of {} bytes, rgb8 expected",
                            img.encoding,
                            img.width,
                            img.height,
                            img.data.len()
                        ),
                    });
                }
                (img.width, img.height, img.data.to_vec())
            }
            schemas::COMPRESSED_IMAGE => {
                let img = CompressedImage::decode(data).map_err(corrupt)?;
                if img.format != jpeg::FORMAT {
                    return Err(CodecError::Corrupt {
                        what: "colour image",
                        why: format!("format {:?}, jpeg expected", img.format),
                    });
                }
                jpeg::decode(&img.data)?
            }
            schemas::COMPRESSED_VIDEO => {
                let v = CompressedVideo::decode(data).map_err(corrupt)?;
                if v.format != h264::FORMAT {
                    return Err(CodecError::Corrupt {
                        what: "colour video",
                        why: format!("format {:?}, h264 expected", v.format),
                    });
                }
                let decoder = match &mut self.h264 {
                    Some(d) => d,
                    None => self.h264.insert(h264::H264Decoder::new()?),
                };
                match decoder.decode(&v.data)? {
                    Some(p) => p,
                    None => return Ok(None),
                }
            }
            other => {
                return Err(CodecError::Corrupt {
                    what: "colour image",
                    why: format!("schema {other} is not an image"),
                })
            }
        };
        Ok(Some(Picture { width, height, rgb }))
    }
}

/// Decodes a depth message of `schema`: (width, height, 16-bit depth).
pub fn decode_depth(schema: &str, data: &[u8]) -> Result<(u32, u32, Vec<u16>), CodecError> {
    let corrupt = |e: prost::DecodeError| CodecError::Corrupt {
        what: "depth message",
        why: e.to_string(),
    };
    match schema {
        schemas::RAW_IMAGE => {
            let img = RawImage::decode(data).map_err(corrupt)?;
            if img.encoding != "16UC1" || img.data.len() != img.width as usize * img.height as usize * 2 {
                return Err(CodecError::Corrupt {
                    what: "depth image",
                    why: format!(
                        "{} {}x{} of {} bytes, 16UC1 expected",
                        img.encoding,
                        img.width,
                        img.height,
                        img.data.len()
                    ),
                });
            }
            let depth = img
                .data
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect();
            Ok((img.width, img.height, depth))
        }
        schemas::COMPRESSED_IMAGE => {
            let img = CompressedImage::decode(data).map_err(corrupt)?;
            if img.format != rvl::FORMAT {
                return Err(CodecError::Corrupt {
                    what: "depth image",
                    why: format!("format {:?}, {:?} expected", img.format, rvl::FORMAT),
                });
            }
            rvl::decode(&img.data)
        }
        other => Err(CodecError::Corrupt {
            what: "depth image",
            why: format!("schema {other} is not an image"),
        }),
    }
}
