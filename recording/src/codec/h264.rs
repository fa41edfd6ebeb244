//! Colour as H.264 (Cisco's OpenH264, built from its bundled source): constrained baseline (no
//! B-frames), Annex B, one frame per message, an IDR frame with its SPS and PPS at a fixed
//! interval and whenever asked (an episode's start), never a skipped frame. What
//! `foxglove.CompressedVideo` (format "h264") and MP4 muxers take as it is.

use super::CodecError;
use openh264::encoder::{
    BitRate, Complexity, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, Profile, QpRange,
    RateControlMode, SpsPpsStrategy, UsageType,
};
use openh264::formats::{YUVBuffer, YUVSource};
use openh264::OpenH264API;

/// The `format` of `foxglove.CompressedVideo` messages of this encoder.
pub const FORMAT: &str = "h264";

/// How to encode one stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct H264Settings {
    /// Target bit rate, bits per second.
    pub bitrate_bps: u32,
    /// Frames from one IDR frame to the next.
    pub keyframe_interval: u32,
    /// The stream's frame rate, Hz (for the rate control).
    pub rate_hz: f32,
    /// The coarsest quantiser the rate control may use (0-51; lower: better pictures, more
    /// bytes). OpenH264's rate control without skipped frames undershoots its bit rate on a
    /// still scene; this bounds how far the quality falls.
    pub max_qp: u8,
}

/// One encoded frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EncodedFrame {
    /// Annex B NAL units (start codes included).
    pub data: Vec<u8>,
    /// Whether it is an IDR frame (decodable on its own; carries SPS and PPS).
    pub keyframe: bool,
}

/// Encodes RGB8 frames of one size.
pub struct H264Encoder {
    encoder: Encoder,
    yuv: YUVBuffer,
    width: u32,
    height: u32,
}

impl std::fmt::Debug for H264Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H264Encoder")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish()
    }
}

fn failed(what: &'static str) -> impl Fn(openh264::Error) -> CodecError {
    move |e| CodecError::Codec {
        what,
        why: e.to_string(),
    }
}

impl H264Encoder {
    /// An encoder of `width` x `height` (even) frames.
    pub fn new(width: u32, height: u32, settings: H264Settings) -> Result<Self, CodecError> {
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(CodecError::OddSize { width, height });
        }
        let config = EncoderConfig::new()
            .usage_type(UsageType::CameraVideoRealTime)
            .profile(Profile::Baseline)
            .complexity(Complexity::Low)
            .rate_control_mode(RateControlMode::Bitrate)
            .bitrate(BitRate::from_bps(settings.bitrate_bps))
            .max_frame_rate(FrameRate::from_hz(settings.rate_hz.max(1.0)))
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(
                settings.keyframe_interval.max(1),
            ))
            .sps_pps_strategy(SpsPpsStrategy::ConstantId)
            .qp(QpRange::new(
                settings.max_qp.min(51).min(10),
                settings.max_qp.min(51),
            ))
            .num_threads(1);
        let encoder =
            Encoder::with_api_config(OpenH264API::from_source(), config).map_err(failed("H.264 encoder"))?;
        Ok(Self {
            encoder,
            yuv: YUVBuffer::new(width as usize, height as usize),
            width,
            height,
        })
    }

    /// Encodes one RGB8 frame; `keyframe` asks for an IDR frame now.
    pub fn encode(&mut self, rgb: &[u8], keyframe: bool) -> Result<EncodedFrame, CodecError> {
        let want = self.width as usize * self.height as usize * 3;
        if rgb.len() != want {
            return Err(CodecError::Size {
                what: "rgb8 frame",
                got: rgb.len(),
                width: self.width,
                height: self.height,
            });
        }
        let mut i420 = Vec::new();
        rgb_to_i420(rgb, self.width as usize, self.height as usize, &mut i420);
        self.yuv = YUVBuffer::from_vec(i420, self.width as usize, self.height as usize);
        if keyframe {
            self.encoder.force_intra_frame();
        }
        let stream = self.encoder.encode(&self.yuv).map_err(failed("H.264 encoder"))?;
        let frame_type = stream.frame_type();
        let data = stream.to_vec();
        let frame = EncodedFrame {
            keyframe: frame_type == FrameType::IDR,
            data,
        };
        if frame.data.is_empty() {
            return Err(CodecError::Codec {
                what: "H.264 encoder",
                why: "it skipped a frame".into(),
            });
        }
        Ok(frame)
    }
}

/// RGB8 to I420 (BT.601, limited range, as decoders assume when a stream says nothing),
/// rounded; chroma from each 2x2 block's mean. (OpenH264's own conversion truncates, which
/// costs ~1 dB against any decoder.)
fn rgb_to_i420(rgb: &[u8], width: usize, height: usize, out: &mut Vec<u8>) {
    let (cw, ch) = (width / 2, height / 2);
    out.clear();
    out.resize(width * height + 2 * cw * ch, 0);
    let (y_plane, chroma) = out.split_at_mut(width * height);
    let (u_plane, v_plane) = chroma.split_at_mut(cw * ch);
    for (y, row) in rgb.chunks_exact(width * 3).enumerate() {
        let out_row = &mut y_plane[y * width..(y + 1) * width];
        for (o, px) in out_row.iter_mut().zip(row.chunks_exact(3)) {
            let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
            *o = (((66 * r + 129 * g + 25 * b + 128) >> 8) + 16) as u8;
        }
    }
    for cy in 0..ch {
        let (r0, r1) = (&rgb[2 * cy * width * 3..], &rgb[(2 * cy + 1) * width * 3..]);
        for cx in 0..cw {
            let i = cx * 6;
            let sum = |c: usize| {
                i32::from(r0[i + c])
                    + i32::from(r0[i + 3 + c])
                    + i32::from(r1[i + c])
                    + i32::from(r1[i + 3 + c])
            };
            let (r, g, b) = (sum(0), sum(1), sum(2));
            // the 2x2 sums are 4x the mean: shift 2 more
            u_plane[cy * cw + cx] = (((-38 * r - 74 * g + 112 * b + 512) >> 10) + 128).clamp(0, 255) as u8;
            v_plane[cy * cw + cx] = (((112 * r - 94 * g - 18 * b + 512) >> 10) + 128).clamp(0, 255) as u8;
        }
    }
}

/// Decodes one H.264 stream (its frames in order, from an IDR frame) to RGB8.
pub struct H264Decoder {
    decoder: openh264::decoder::Decoder,
}

impl std::fmt::Debug for H264Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("H264Decoder")
    }
}

impl H264Decoder {
    /// A decoder.
    pub fn new() -> Result<Self, CodecError> {
        let decoder = openh264::decoder::Decoder::with_api_config(
            OpenH264API::from_source(),
            openh264::decoder::DecoderConfig::new(),
        )
        .map_err(failed("H.264 decoder"))?;
        Ok(Self { decoder })
    }

    /// Decodes one message's frame: its (width, height, rgb8), or `None` while the decoder
    /// waits for more (a stream entered between two IDR frames).
    pub fn decode(&mut self, data: &[u8]) -> Result<Option<(u32, u32, Vec<u8>)>, CodecError> {
        let Some(yuv) = self.decoder.decode(data).map_err(failed("H.264 decoder"))? else {
            return Ok(None);
        };
        let (w, h) = yuv.dimensions();
        let mut rgb = vec![0u8; w * h * 3];
        yuv.write_rgb8(&mut rgb);
        Ok(Some((w as u32, h as u32, rgb)))
    }
}

/// Whether an Annex B frame holds an IDR slice (NAL type 5).
pub fn is_keyframe(data: &[u8]) -> bool {
    nal_types(data).any(|t| t == 5)
}

/// The NAL unit types of an Annex B frame, in order.
pub fn nal_types(data: &[u8]) -> impl Iterator<Item = u8> + '_ {
    let mut i = 0;
    std::iter::from_fn(move || {
        while i + 3 < data.len() {
            let three = data[i] == 0 && data[i + 1] == 0 && data[i + 2] == 1;
            i += 1;
            if three {
                i += 2;
                return Some(data[i] & 0x1f);
            }
        }
        None
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn picture(w: u32, h: u32, t: u32) -> Vec<u8> {
        (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [
                    ((x + t * 3) % 256) as u8,
                    ((y * 2) % 256) as u8,
                    (((x + y) / 2 + t) % 256) as u8,
                ]
            })
            .collect()
    }

    #[test]
    fn keyframes_come_at_the_interval_and_on_demand_with_their_parameter_sets() {
        let settings = H264Settings {
            bitrate_bps: 2_000_000,
            keyframe_interval: 10,
            rate_hz: 30.0,
            max_qp: 30,
        };
        let mut enc = H264Encoder::new(64, 48, settings).unwrap();
        let mut dec = H264Decoder::new().unwrap();
        let mut keys = Vec::new();
        for t in 0..25 {
            let f = enc.encode(&picture(64, 48, t), t == 13).unwrap();
            assert_eq!(f.keyframe, is_keyframe(&f.data), "frame {t}");
            let types: Vec<u8> = nal_types(&f.data).collect();
            if f.keyframe {
                keys.push(t);
                assert!(
                    types.contains(&7) && types.contains(&8),
                    "IDR without SPS/PPS: {types:?}"
                );
            }
            let (w, h, rgb) = dec.decode(&f.data).unwrap().expect("every frame decodes at once");
            assert_eq!((w, h, rgb.len()), (64, 48, 64 * 48 * 3));
        }
        assert_eq!(keys[0], 0);
        assert!(keys.contains(&13), "{keys:?}");
        assert!(keys.contains(&10) || keys.contains(&23), "{keys:?}");
    }

    #[test]
    fn odd_sizes_and_wrong_buffers_are_refused() {
        let s = H264Settings {
            bitrate_bps: 1_000_000,
            keyframe_interval: 30,
            rate_hz: 30.0,
            max_qp: 30,
        };
        assert!(H264Encoder::new(63, 48, s).is_err());
        let mut enc = H264Encoder::new(64, 48, s).unwrap();
        assert!(enc.encode(&[0; 10], false).is_err());
        let mut dec = H264Decoder::new().unwrap();
        // garbage is an error or nothing, never a panic
        let _ = dec.decode(&[0, 0, 0, 1, 0x65, 1, 2, 3]);
    }
}
