//! Colour as JPEG (`foxglove.CompressedImage`, format "jpeg"): each frame on its own, for
//! whoever wants every frame decodable alone at the cost of ~3x the size of H.264.

use super::CodecError;
use zune_core::bytestream::ZCursor;
use zune_core::colorspace::ColorSpace;
use zune_core::options::DecoderOptions;

/// The `format` of `foxglove.CompressedImage` messages of this encoder.
pub const FORMAT: &str = "jpeg";

/// Encodes one `width` x `height` RGB8 frame at `quality` (1-100) into `out` (cleared first).
pub fn encode_into(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
    out: &mut Vec<u8>,
) -> Result<(), CodecError> {
    if rgb.len() != width as usize * height as usize * 3 || width > 65_535 || height > 65_535 {
        return Err(CodecError::Size {
            what: "rgb8 frame",
            got: rgb.len(),
            width,
            height,
        });
    }
    out.clear();
    let encoder = jpeg_encoder::Encoder::new(&mut *out, quality.clamp(1, 100));
    encoder
        .encode(rgb, width as u16, height as u16, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| CodecError::Codec {
            what: "JPEG encoder",
            why: e.to_string(),
        })
}

/// Decodes a JPEG to (width, height, rgb8).
pub fn decode(data: &[u8]) -> Result<(u32, u32, Vec<u8>), CodecError> {
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), options);
    let rgb = decoder.decode().map_err(|e| CodecError::Corrupt {
        what: "JPEG image",
        why: format!("{e:?}"),
    })?;
    let (w, h) = decoder.dimensions().ok_or_else(|| CodecError::Corrupt {
        what: "JPEG image",
        why: "no frame header".into(),
    })?;
    if rgb.len() != w * h * 3 {
        return Err(CodecError::Corrupt {
            what: "JPEG image",
            why: format!("{} bytes for {w}x{h} RGB", rgb.len()),
        });
    }
    Ok((w as u32, h as u32, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_comes_back_close_and_garbage_is_an_error() {
        let (w, h) = (48u32, 32u32);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| [(i % 200) as u8, 90, (i / w * 5) as u8])
            .collect();
        let mut out = Vec::new();
        encode_into(&rgb, w, h, 95, &mut out).unwrap();
        let (dw, dh, back) = decode(&out).unwrap();
        assert_eq!((dw, dh), (w, h));
        let err: f64 = rgb
            .iter()
            .zip(&back)
            .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
            .sum::<f64>()
            / rgb.len() as f64;
        assert!(err < 4.0, "mean error {err}");
        // a cut file: whatever it gives, no panic
        let _ = decode(&out[..out.len() / 2]);
        assert!(decode(b"not a jpeg").is_err());
        assert!(encode_into(&rgb[1..], w, h, 90, &mut out).is_err());
    }
}
