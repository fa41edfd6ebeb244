//! Lossless depth: RVL (Wilson, "Fast Lossless Depth Image Compression", ISS 2017) in the
//! layout of ROS's `compressed_depth_image_transport` ("16UC1; compressedDepth rvl"): a 12-byte
//! configuration header (format, two depth quantisation parameters, zero for 16UC1), the width
//! and height as little-endian u32, then the RVL words. Readers: ROS's image_transport plugin,
//! rerun (`re_rvl`, which [`decode`] uses), this crate.
//!
//! Why RVL and not PNG16: it is lossless too, and costs a few nanoseconds a pixel where PNG16
//! took 14 ms a 640x480 frame here (40% of a core at 30 Hz).

use super::CodecError;

/// The `format` of a depth image in this layout (`foxglove.CompressedImage.format`).
pub const FORMAT: &str = "16UC1; compressedDepth rvl";

/// Bytes before the RVL words: ROS's `ConfigHeader` (i32 format, f32 depthParam[2]) and the
/// resolution.
const HEADER: usize = 12 + 8;

/// ROS's `compressionFormat::INV_DEPTH`, which its RVL encoder writes for every format.
const ROS_FORMAT_INV_DEPTH: i32 = 0;

/// Packs 4-bit nibbles into little-endian u32 words, the first nibble in the top bits.
struct Nibbles<'a> {
    out: &'a mut Vec<u8>,
    word: u32,
    count: u32,
}

impl Nibbles<'_> {
    #[inline]
    fn push(&mut self, nibble: u32) {
        self.word = (self.word << 4) | nibble;
        self.count += 1;
        if self.count == 8 {
            self.out.extend_from_slice(&self.word.to_le_bytes());
            self.word = 0;
            self.count = 0;
        }
    }

    /// A value in 3-bit groups, low first, the top bit of each nibble saying "more follows".
    #[inline]
    fn value(&mut self, mut v: u32) {
        loop {
            let nibble = v & 0x7;
            v >>= 3;
            if v == 0 {
                self.push(nibble);
                return;
            }
            self.push(nibble | 0x8);
        }
    }

    fn flush(self) {
        if self.count > 0 {
            let word = self.word << (4 * (8 - self.count));
            self.out.extend_from_slice(&word.to_le_bytes());
        }
    }
}

/// Encodes a `width` x `height` depth image (row-major, 0 = no depth) into `out` (cleared
/// first).
pub fn encode_into(depth: &[u16], width: u32, height: u32, out: &mut Vec<u8>) -> Result<(), CodecError> {
    if depth.len() != width as usize * height as usize || depth.is_empty() {
        return Err(CodecError::Size {
            what: "depth image",
            got: depth.len(),
            width,
            height,
        });
    }
    out.clear();
    out.reserve(HEADER + depth.len());
    out.extend_from_slice(&ROS_FORMAT_INV_DEPTH.to_le_bytes());
    out.extend_from_slice(&0f32.to_le_bytes());
    out.extend_from_slice(&0f32.to_le_bytes());
    out.extend_from_slice(&width.to_le_bytes());
    out.extend_from_slice(&height.to_le_bytes());
    let mut bits = Nibbles {
        out,
        word: 0,
        count: 0,
    };
    let mut previous = 0i32;
    let mut rest = depth;
    while !rest.is_empty() {
        let zeros = rest.iter().take_while(|&&d| d == 0).count();
        bits.value(zeros as u32);
        rest = &rest[zeros..];
        let nonzeros = rest.iter().take_while(|&&d| d != 0).count();
        bits.value(nonzeros as u32);
        for &d in &rest[..nonzeros] {
            let delta = i32::from(d) - previous;
            // zigzag: small magnitudes of either sign in few nibbles
            bits.value(((delta << 1) ^ (delta >> 31)) as u32);
            previous = i32::from(d);
        }
        rest = &rest[nonzeros..];
    }
    bits.flush();
    Ok(())
}

/// [`encode_into`] into a new buffer.
pub fn encode(depth: &[u16], width: u32, height: u32) -> Result<Vec<u8>, CodecError> {
    let mut out = Vec::new();
    encode_into(depth, width, height, &mut out)?;
    Ok(out)
}

/// Decodes a depth image of this layout: (width, height, pixels).
pub fn decode(data: &[u8]) -> Result<(u32, u32, Vec<u16>), CodecError> {
    let bad = |e: re_rvl::RvlDecodeError| CodecError::Corrupt {
        what: "RVL depth",
        why: e.to_string(),
    };
    let meta = re_rvl::RosRvlMetadata::parse(data).map_err(bad)?;
    if meta.has_quantization() {
        return Err(CodecError::Corrupt {
            what: "RVL depth",
            why: "quantised (32FC1) depth, 16UC1 expected".into(),
        });
    }
    let values = re_rvl::decode_rvl_with_quantization(data, &meta).map_err(bad)?;
    // without quantisation the decoder hands back the u16 values as f32, exactly
    Ok((
        meta.width,
        meta.height,
        values.into_iter().map(|v| v as u16).collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_comes_back_bit_exact_through_an_independent_decoder() {
        let (w, h) = (37u32, 11u32);
        // holes, edges, the full u16 range and long runs
        let depth: Vec<u16> = (0..w * h)
            .map(|i| match i % 53 {
                0..=4 => 0,
                5 => u16::MAX,
                6 => 1,
                _ => 800 + ((i * 7919) % 97) as u16,
            })
            .collect();
        let data = encode(&depth, w, h).unwrap();
        assert_eq!(decode(&data).unwrap(), (w, h, depth.clone()));
        let zeros = vec![0u16; (w * h) as usize];
        let small = encode(&zeros, w, h).unwrap();
        assert!(
            small.len() <= HEADER + 8,
            "{} bytes for an empty image",
            small.len()
        );
        assert_eq!(decode(&small).unwrap().2, zeros);
    }

    #[test]
    fn a_wrong_size_or_a_cut_payload_is_an_error_not_a_panic() {
        assert!(encode(&[1, 2, 3], 2, 2).is_err());
        let data = encode(&[500u16; 64], 8, 8).unwrap();
        for cut in 0..data.len() {
            let _ = decode(&data[..cut]);
        }
        assert!(decode(&data[..HEADER]).is_err());
    }
}
