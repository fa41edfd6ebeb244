//! Tries H.264 settings on a raw recording's operator colour: bytes a second and PSNR through
//! OpenH264's own decoder. `cargo run --release -p recording --example h264_tune -- RAW.mcap`
use recording::codec::h264::{H264Decoder, H264Encoder, H264Settings};
use recording::codec::{schemas, ColorDecoder};

fn main() {
    let path = std::env::args().nth(1).expect("RAW.mcap");
    let mut frames = Vec::new();
    let mut r = recording::RecordingReader::open(std::path::Path::new(&path)).unwrap();
    let mut d = ColorDecoder::new();
    while let Some(m) = r.next_message().unwrap() {
        if &*m.topic == recording::topics::CAMERA_COLOR && m.channel.schema == schemas::RAW_IMAGE {
            if let Some(p) = d.decode(&m.channel.schema, &m.data).unwrap() {
                frames.push(p);
            }
        }
        if frames.len() >= 900 {
            break;
        }
    }
    for (kbps, max_qp) in [(6000u32, 28u8), (6000, 24), (8000, 24), (8000, 22)] {
        let s = H264Settings {
            bitrate_bps: kbps * 1000,
            keyframe_interval: 30,
            rate_hz: 30.0,
            max_qp,
        };
        let mut e = H264Encoder::new(frames[0].width, frames[0].height, s).unwrap();
        let mut dec = H264Decoder::new().unwrap();
        let (mut bytes, mut psnr, mut n, mut worst) = (0usize, 0.0, 0, f64::MAX);
        let t = std::time::Instant::now();
        for f in &frames {
            let out = e.encode(&f.rgb, false).unwrap();
            bytes += out.data.len();
            if let Some((_, _, back)) = dec.decode(&out.data).unwrap() {
                let mse: f64 = f
                    .rgb
                    .iter()
                    .zip(&back)
                    .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
                    .sum::<f64>()
                    / back.len() as f64;
                let p = 10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10();
                psnr += p;
                worst = worst.min(p);
                n += 1;
            }
        }
        println!(
            "{kbps} kbps, max qp {max_qp}: {:.3} MB/s at 30 Hz, PSNR {:.2} dB, {:.2} ms/frame",
            bytes as f64 / frames.len() as f64 * 30.0 / 1e6,
            psnr / n as f64,
            t.elapsed().as_secs_f64() * 1e3 / frames.len() as f64
        );
    }
}
