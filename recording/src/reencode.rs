//! A recording's images encoded again with other settings, paced at their recorded times
//! through the same encoder threads a live recorder uses: what `teleop bench-recording`
//! measures (size on disk, the encoders' CPU, frames dropped) and checks (depth back bit-exact,
//! every frame present). Every other message is copied as it is.

use crate::codec::{decode_depth, schemas, ColorDecoder, ImageSettings};
use crate::encoders::{Encoders, Outcome, TopicCounts};
use crate::reader::RecordingReader;
use crate::topics::{CAMERA_COLOR, CAMERA_DEPTH, TOPICS};
use crate::writer::McapWriter;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

/// What one re-encoding gave.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Reencoded {
    /// The settings.
    pub settings: ImageSettings,
    /// The recording's span, s.
    pub seconds: f64,
    /// The new file's size, bytes.
    pub bytes: u64,
    /// Per image topic: the encoder's counts.
    pub topics: BTreeMap<&'static str, TopicCounts>,
    /// Depth frames decoded back exactly / compared.
    pub depth_exact: (u64, u64),
    /// Colour frames of the operator camera in the source and decodable in the new file.
    pub color_frames: (u64, u64),
}

impl Reencoded {
    /// Bytes a second on disk.
    pub fn rate_bytes_s(&self) -> f64 {
        self.bytes as f64 / self.seconds.max(1e-9)
    }

    /// The encoders' CPU, as a share of one core.
    pub fn cpu_share(&self) -> f64 {
        self.topics.values().map(|c| c.cpu_ns).sum::<u64>() as f64 / 1e9 / self.seconds.max(1e-9)
    }

    /// Frames the encoders dropped.
    pub fn dropped(&self) -> u64 {
        self.topics.values().map(|c| c.dropped).sum()
    }
}

/// Why a re-encoding failed.
#[derive(Debug, thiserror::Error)]
pub enum ReencodeError {
    /// Reading.
    #[error(transparent)]
    Read(#[from] crate::ReadError),
    /// Writing.
    #[error(transparent)]
    Write(#[from] crate::WriteError),
    /// A source image that does not decode.
    #[error("{0}")]
    Source(String),
}

fn static_topic(name: &str) -> Option<&'static str> {
    TOPICS.iter().map(|t| t.name).find(|t| *t == name)
}

fn fnv(words: &[u16]) -> u64 {
    words.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &w| {
        (h ^ u64::from(w)).wrapping_mul(0x100_0000_01b3)
    })
}

/// Re-encodes the images of `source` (any recording) into `out` with `settings`, submitting
/// each image at its recorded time (real time, as the camera gave them); then reads `out` back
/// and checks its depth and colour against the source's.
pub fn reencode(source: &Path, out: &Path, settings: ImageSettings) -> Result<Reencoded, ReencodeError> {
    let mut reader = RecordingReader::open(source)?;
    let mut writer = McapWriter::create(out, 0.001)?;
    let mut encoders = Encoders::new(settings);
    let mut decoders: HashMap<&'static str, ColorDecoder> = HashMap::new();
    let mut depth_hashes: HashMap<u64, u64> = HashMap::new();
    let mut rates: HashMap<&'static str, (u64, f64)> = HashMap::new();
    let (mut first, mut last) = (None::<u64>, 0u64);
    let started = Instant::now();
    let mut color_in = 0u64;
    while let Some(m) = reader.next_message()? {
        let t = m.log_time_ns;
        let t0 = *first.get_or_insert(t);
        last = last.max(t);
        let Some(topic) = static_topic(&m.topic) else {
            continue;
        };
        let image = matches!(
            m.channel.schema.as_str(),
            schemas::RAW_IMAGE | schemas::COMPRESSED_IMAGE | schemas::COMPRESSED_VIDEO
        );
        if !image {
            // everything else as it was (JSON and Foxglove messages alike)
            writer.copy_message(topic, &m.channel.schema, &m.data, t)?;
            continue;
        }
        // real time: each image when the camera gave it
        let due = Duration::from_nanos(t - t0);
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
        if topic == CAMERA_DEPTH && settings.depth == crate::codec::DepthCodec::Off {
            continue;
        }
        if topic == CAMERA_DEPTH {
            let (w, h, d) =
                decode_depth(&m.channel.schema, &m.data).map_err(|e| ReencodeError::Source(e.to_string()))?;
            depth_hashes.insert(t, fnv(&d));
            writer.declare(CAMERA_DEPTH, settings.depth.schema())?;
            encoders.submit_depth(CAMERA_DEPTH, &d, w, h, t);
        } else {
            let Some(p) = decoders
                .entry(topic)
                .or_default()
                .decode(&m.channel.schema, &m.data)
                .map_err(|e| ReencodeError::Source(e.to_string()))?
            else {
                continue;
            };
            color_in += u64::from(topic == CAMERA_COLOR);
            let r = rates.entry(topic).or_insert((t, 30.0));
            if t > r.0 {
                r.1 = 0.9 * r.1 + 0.1 * (1e9 / (t - r.0) as f64).clamp(1.0, 240.0);
                r.0 = t;
            }
            encoders.submit_color(topic, r.1, &p.rgb, p.width, p.height, t);
        }
        for o in encoders.ready() {
            if let Outcome::Done(e) = o {
                writer.write_image(e.topic, e.time_ns, &e.image)?;
            }
        }
    }
    let (rest, topics) = encoders.finish();
    for o in rest {
        if let Outcome::Done(e) = o {
            writer.write_image(e.topic, e.time_ns, &e.image)?;
        }
    }
    writer.finish()?;
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    // back: depth bit for bit, every colour frame decodable
    let mut back = RecordingReader::open(out)?;
    let (mut exact, mut compared, mut color_out) = (0u64, 0u64, 0u64);
    let mut decoder = ColorDecoder::new();
    while let Some(m) = back.next_message()? {
        match &*m.topic {
            CAMERA_DEPTH => {
                let (_, _, d) = decode_depth(&m.channel.schema, &m.data)
                    .map_err(|e| ReencodeError::Source(e.to_string()))?;
                compared += 1;
                exact += u64::from(depth_hashes.get(&m.log_time_ns) == Some(&fnv(&d)));
            }
            CAMERA_COLOR => {
                if let Ok(Some(_)) = decoder.decode(&m.channel.schema, &m.data) {
                    color_out += 1;
                }
            }
            _ => {}
        }
    }
    Ok(Reencoded {
        settings,
        seconds: first.map_or(0.0, |f| (last - f) as f64 / 1e9),
        bytes,
        topics,
        depth_exact: (exact, compared),
        color_frames: (color_in, color_out),
    })
}
