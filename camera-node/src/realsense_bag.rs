//! Replays an Intel RealSense `.bag` recording (ROS1 bag v2.0, as librealsense and the
//! RealSense Viewer write it) without librealsense: colour (`rgb8`/`bgr8`) and depth (`mono16`/
//! `16UC1`) images, the colour stream's intrinsics from its camera_info, and the depth units.
//! Colour and depth must be registered (same size; record with alignment on); each colour frame
//! is paired with the latest depth frame.

use crate::source::{FrameInfo, FrameSource, SourceError};
use rosbag::{ChunkRecord, ChunkRecordsIterator, MessageRecord, RosBag};
use shared_types::frame::{FrameFormat, Intrinsics};
use std::collections::HashMap;
use std::path::Path;

const FORMAT: &str = "RealSense ROS bag";

/// A ROS1 message reader (little-endian, length-prefixed strings and arrays).
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.data.len())
            .ok_or_else(|| format!("message truncated at byte {}", self.pos))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn string(&mut self) -> Result<&'a str, String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).map_err(|e| e.to_string())
    }
    fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    fn header(&mut self) -> Result<f64, String> {
        let _seq = self.u32()?;
        let (secs, nsecs) = (self.u32()?, self.u32()?);
        let _frame_id = self.string()?;
        Ok(f64::from(secs) + f64::from(nsecs) * 1e-9)
    }
}

/// A decoded sensor_msgs/Image.
struct Image<'a> {
    stamp_s: f64,
    width: u32,
    height: u32,
    encoding: &'a str,
    step: u32,
    data: &'a [u8],
}

fn parse_image(data: &[u8]) -> Result<Image<'_>, String> {
    let mut r = Reader::new(data);
    let stamp_s = r.header()?;
    let (height, width) = (r.u32()?, r.u32()?);
    let encoding = r.string()?;
    let _big_endian = r.take(1)?;
    let step = r.u32()?;
    let data = r.bytes()?;
    if (step as usize) * (height as usize) > data.len() {
        return Err(format!(
            "image data is {} bytes, {height} rows of {step} need more",
            data.len()
        ));
    }
    Ok(Image {
        stamp_s,
        width,
        height,
        encoding,
        step,
        data,
    })
}

/// sensor_msgs/CameraInfo: (width, height, K).
fn parse_camera_info(data: &[u8]) -> Result<(u32, u32, [f64; 9]), String> {
    let mut r = Reader::new(data);
    r.header()?;
    let (height, width) = (r.u32()?, r.u32()?);
    let _model = r.string()?;
    let n = r.u32()? as usize;
    for _ in 0..n {
        r.f64()?;
    }
    let mut k = [0.0; 9];
    for v in &mut k {
        *v = r.f64()?;
    }
    Ok((width, height, k))
}

/// The recording's streams, found in a first pass.
struct Meta {
    width: u32,
    height: u32,
    intrinsics: Intrinsics,
    depth_scale_m: f64,
    has_depth: bool,
    color_frames: usize,
    rate_hz: f64,
}

/// The `.bag` source.
pub struct RealSenseBag {
    path: String,
    bag: &'static RosBag,
    meta: Meta,
    conns: HashMap<u32, String>,
    chunks: ChunkRecordsIterator<'static>,
    pending: Vec<(u32, Vec<u8>)>,
    latest_depth: Option<Vec<u16>>,
    first_stamp: Option<f64>,
}

fn kind(topic: &str) -> Option<&'static str> {
    if topic.ends_with("/image/data") && topic.contains("Color_") {
        Some("color")
    } else if topic.ends_with("/image/data") && topic.contains("Depth_") {
        Some("depth")
    } else if topic.ends_with("/info/camera_info") && topic.contains("Color_") {
        Some("color_info")
    } else if topic.ends_with("/option/Depth Units/value") {
        Some("depth_units")
    } else {
        None
    }
}

/// Reads the bag header's `index_pos` and checks it lies inside the file: the rosbag crate
/// slices the file by it without checking (a truncated or unfinished recording would panic).
fn check_bag_header(bytes: &[u8], file_len: usize) -> Result<(), String> {
    const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err("it does not start with \"#ROSBAG V2.0\" (ROS2 .db3 recordings and other files are not supported)".into());
    }
    let mut r = Reader::new(&bytes[MAGIC.len()..]);
    let header = r.bytes()?;
    let mut h = Reader::new(header);
    let mut index_pos = None;
    while h.pos < header.len() {
        let field = h.bytes()?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            let v: [u8; 8] = v.try_into().map_err(|_| "index_pos is not 8 bytes".to_string())?;
            index_pos = Some(u64::from_le_bytes(v));
        }
    }
    let data_len = r.u32()? as usize;
    let start = MAGIC.len() + r.pos + data_len;
    let index_pos = index_pos.ok_or("the bag header has no index_pos")? as usize;
    if index_pos < start || index_pos > file_len {
        return Err(format!(
            "its index should start at byte {index_pos} but the file has {file_len} bytes: the recording is truncated or was not closed"
        ));
    }
    Ok(())
}

impl RealSenseBag {
    /// Opens and checks a recording (a first pass reads its streams and intrinsics).
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let name = path.display().to_string();
        let corrupt = |reason: String| SourceError::Corrupt {
            path: name.clone(),
            format: FORMAT,
            reason,
        };
        if !path.is_file() {
            return Err(SourceError::Open {
                path: name,
                reason: "no such file".into(),
            });
        }
        let open_err = |e: std::io::Error| SourceError::Open {
            path: name.clone(),
            reason: e.to_string(),
        };
        let len = std::fs::metadata(path).map_err(open_err)?.len() as usize;
        let mut head = vec![0u8; len.min(64 * 1024)];
        std::io::Read::read_exact(&mut std::fs::File::open(path).map_err(open_err)?, &mut head)
            .map_err(open_err)?;
        check_bag_header(&head, len).map_err(corrupt)?;
        let bag = RosBag::new(path).map_err(|e| corrupt(e.to_string()))?;
        // The index section (connections, chunk infos) must be whole too.
        for record in bag.index_records() {
            record.map_err(|e| corrupt(format!("damaged index section: {e}")))?;
        }
        // The bag is memory-mapped for the life of the process; the chunk iterator borrows it.
        let bag: &'static RosBag = Box::leak(Box::new(bag));
        let mut conns = HashMap::new();
        let (mut info, mut units, mut size, mut depth_seen) = (None, None, None, false);
        let (mut color_frames, mut first, mut last) = (0usize, None, None);
        for record in bag.chunk_records() {
            let ChunkRecord::Chunk(chunk) = record.map_err(|e| corrupt(format!("bad chunk: {e}")))? else {
                continue;
            };
            for msg in chunk.messages() {
                match msg.map_err(|e| corrupt(format!("bad message record: {e}")))? {
                    MessageRecord::Connection(c) => {
                        conns.insert(c.id, c.topic.to_owned());
                    }
                    MessageRecord::MessageData(m) => {
                        let topic = conns.get(&m.conn_id).map(String::as_str).unwrap_or("");
                        match kind(topic) {
                            Some("color") => {
                                let img =
                                    parse_image(m.data).map_err(|e| corrupt(format!("{topic}: {e}")))?;
                                size.get_or_insert((img.width, img.height));
                                color_frames += 1;
                                first.get_or_insert(img.stamp_s);
                                last = Some(img.stamp_s);
                            }
                            Some("depth") => depth_seen = true,
                            Some("color_info") => {
                                info = Some(
                                    parse_camera_info(m.data)
                                        .map_err(|e| corrupt(format!("{topic}: {e}")))?,
                                )
                            }
                            Some("depth_units") if m.data.len() >= 4 => {
                                units = Some(f64::from(f32::from_le_bytes(
                                    m.data[..4].try_into().expect("4 bytes"),
                                )));
                            }
                            _ => {}
                        }
                    }
                }
            }
        }
        let (width, height) =
            size.ok_or_else(|| corrupt("no colour images (topic .../Color_0/image/data)".into()))?;
        let (iw, ih, k) = info.ok_or_else(|| corrupt("no colour camera_info".into()))?;
        if (iw, ih) != (width, height) {
            return Err(corrupt(format!(
                "camera_info is for {iw}x{ih} but the images are {width}x{height}"
            )));
        }
        let intrinsics = Intrinsics {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        };
        FrameFormat::rgb(width, height)
            .validate()
            .map_err(|e| corrupt(e.to_string()))?;
        intrinsics
            .validate_for(width, height)
            .map_err(|e| corrupt(e.to_string()))?;
        let rate_hz = match (first, last) {
            (Some(a), Some(b)) if b > a && color_frames > 1 => (color_frames - 1) as f64 / (b - a),
            _ => 30.0,
        };
        let meta = Meta {
            width,
            height,
            intrinsics,
            depth_scale_m: match units {
                Some(u) if u.is_finite() && u > 0.0 && u < 1.0 => u,
                Some(u) => return Err(corrupt(format!("depth units {u} m are not a depth scale"))),
                None => 0.001,
            },
            has_depth: depth_seen,
            color_frames,
            rate_hz,
        };
        tracing::info!(path = %name, width, height, frames = color_frames, depth = depth_seen, rate_hz, "opened RealSense recording");
        Ok(Self {
            path: name,
            bag,
            meta,
            conns,
            chunks: bag.chunk_records(),
            pending: Vec::new(),
            latest_depth: None,
            first_stamp: None,
        })
    }

    /// Colour frames in the recording.
    pub fn frames(&self) -> usize {
        self.meta.color_frames
    }

    fn corrupt(&self, reason: String) -> SourceError {
        SourceError::Corrupt {
            path: self.path.clone(),
            format: FORMAT,
            reason,
        }
    }

    /// The next colour or depth message, in file order.
    fn next_message(&mut self) -> Result<Option<(u32, Vec<u8>)>, SourceError> {
        loop {
            if !self.pending.is_empty() {
                return Ok(Some(self.pending.remove(0)));
            }
            let Some(record) = self.chunks.next() else {
                return Ok(None);
            };
            let ChunkRecord::Chunk(chunk) = record.map_err(|e| self.corrupt(e.to_string()))? else {
                continue;
            };
            for msg in chunk.messages() {
                if let MessageRecord::MessageData(m) = msg.map_err(|e| self.corrupt(e.to_string()))? {
                    let topic = self.conns.get(&m.conn_id).map(String::as_str).unwrap_or("");
                    if matches!(kind(topic), Some("color" | "depth")) {
                        self.pending.push((m.conn_id, m.data.to_vec()));
                    }
                }
            }
        }
    }
}

fn copy_rows(img: &Image, bytes_per_pixel: usize, out: &mut [u8]) {
    let row = img.width as usize * bytes_per_pixel;
    for y in 0..img.height as usize {
        let s = y * img.step as usize;
        out[y * row..(y + 1) * row].copy_from_slice(&img.data[s..s + row]);
    }
}

impl FrameSource for RealSenseBag {
    fn format(&self) -> FrameFormat {
        FrameFormat {
            width: self.meta.width,
            height: self.meta.height,
            has_depth: self.meta.has_depth,
        }
    }

    fn intrinsics(&self) -> Intrinsics {
        self.meta.intrinsics
    }

    fn depth_scale_m(&self) -> f64 {
        self.meta.depth_scale_m
    }

    fn rate_hz(&self) -> f64 {
        self.meta.rate_hz
    }

    fn next_frame(
        &mut self,
        color: &mut [u8],
        depth: Option<&mut [u16]>,
    ) -> Result<Option<FrameInfo>, SourceError> {
        while let Some((conn, data)) = self.next_message()? {
            let topic = self.conns.get(&conn).cloned().unwrap_or_default();
            let img = parse_image(&data).map_err(|e| self.corrupt(format!("{topic}: {e}")))?;
            if (img.width, img.height) != (self.meta.width, self.meta.height) {
                return Err(self.corrupt(format!(
                    "{topic} is {}x{} but colour is {}x{}: depth must be registered to colour (record with alignment)",
                    img.width, img.height, self.meta.width, self.meta.height
                )));
            }
            match kind(&topic) {
                Some("depth") => {
                    if !matches!(img.encoding, "mono16" | "16UC1" | "z16") {
                        return Err(
                            self.corrupt(format!("depth encoding {} is not mono16/16UC1", img.encoding))
                        );
                    }
                    let mut bytes = vec![0u8; img.width as usize * img.height as usize * 2];
                    copy_rows(&img, 2, &mut bytes);
                    self.latest_depth = Some(
                        bytes
                            .chunks_exact(2)
                            .map(|b| u16::from_le_bytes([b[0], b[1]]))
                            .collect(),
                    );
                }
                Some("color") => {
                    match img.encoding {
                        "rgb8" => copy_rows(&img, 3, color),
                        "bgr8" => {
                            copy_rows(&img, 3, color);
                            color.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
                        }
                        other => {
                            return Err(self.corrupt(format!("colour encoding {other} is not rgb8/bgr8")))
                        }
                    }
                    if let Some(out) = depth {
                        match &self.latest_depth {
                            Some(d) => out.copy_from_slice(d),
                            None => out.fill(0),
                        }
                    }
                    let t0 = *self.first_stamp.get_or_insert(img.stamp_s);
                    return Ok(Some(FrameInfo {
                        source_time_s: img.stamp_s - t0,
                        operator: None,
                    }));
                }
                _ => {}
            }
        }
        Ok(None)
    }

    fn rewind(&mut self) -> Result<(), SourceError> {
        self.chunks = self.bag.chunk_records();
        self.pending.clear();
        self.latest_depth = None;
        self.first_stamp = None;
        Ok(())
    }
}
