//! Reading a recording as a stream: [`RecordingReader`] reads the file front to back in small
//! pieces (memory stays bounded by one chunk, whatever the file's size), checks every chunk's
//! CRC before it yields any of its messages, and, when the file was cut short (a recorder that
//! was killed), yields what the complete chunks before the cut hold and says how much was lost.
//! [`FrameReplay`] turns the camera topics into frames, one at a time.

use crate::topics::{CAMERA_CALIBRATION, CAMERA_COLOR, CAMERA_DEPTH};
use foxglove::messages::CameraCalibration;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use shared_types::frame::{FrameFormat, Intrinsics};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The largest record the reader accepts (a chunk of a few frames): a corrupt length field
/// never makes it allocate gigabytes.
const RECORD_LIMIT: usize = 256 << 20;

/// A recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not an MCAP recording, or is corrupt where it is not merely cut short.
    #[error("{path} is not a valid MCAP recording ({reason})")]
    Corrupt {
        /// The file.
        path: String,
        /// What was wrong.
        reason: String,
    },
    /// The recording lacks what the reader needs.
    #[error("{path} cannot be replayed: {reason}")]
    Unusable {
        /// The file.
        path: String,
        /// What is missing or inconsistent.
        reason: String,
    },
}

/// How much of a cut-short recording was lost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Truncation {
    /// The file.
    pub path: PathBuf,
    /// Bytes of the file the reader could use (the complete records before the cut).
    pub bytes_used: u64,
    /// Bytes of the file.
    pub file_bytes: u64,
    /// Messages recovered.
    pub messages: u64,
    /// Whether only the summary (index) was lost: every message was recovered.
    pub summary_only: bool,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.summary_only {
            write!(
                f,
                "{} was cut short after its last message (its index is missing, as a killed \
                 recorder leaves it): all {} messages recovered",
                self.path.display(),
                self.messages
            )
        } else {
            write!(
                f,
                "{} was cut short: recovered {} messages from the complete chunks before the cut; \
                 the last {} of {} bytes were lost",
                self.path.display(),
                self.messages,
                self.file_bytes - self.bytes_used,
                self.file_bytes
            )
        }
    }
}

/// A channel of the recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Its topic.
    pub topic: String,
    /// Its message encoding ("protobuf", "json").
    pub message_encoding: String,
    /// Its schema's name ("foxglove.CompressedVideo", ...; the topic for JSON).
    pub schema: String,
    /// Its metadata.
    pub metadata: std::collections::BTreeMap<String, String>,
}

/// One message of the recording.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    /// Its topic.
    pub topic: Arc<str>,
    /// Its channel.
    pub channel: Arc<ChannelInfo>,
    /// Log time (the capture time of the frame it derives from), ns.
    pub log_time_ns: u64,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// A streaming reader of one recording.
pub struct RecordingReader {
    file: std::io::BufReader<std::fs::File>,
    path: PathBuf,
    reader: LinearReader,
    channels: HashMap<u16, (Arc<str>, Arc<ChannelInfo>)>,
    schemas: HashMap<u16, String>,
    file_bytes: u64,
    bytes_read: u64,
    complete_bytes: u64,
    messages: u64,
    data_ended: bool,
    finished: bool,
    truncation: Option<Truncation>,
    done: bool,
}

impl RecordingReader {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let io = |source| ReadError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let file_bytes = file.metadata().map_err(io)?.len();
        // A recording its writer finished ends with the magic; one a killed recorder left does
        // not, and whatever fails at its end is the cut, not corruption.
        let finished = {
            use std::io::{Seek, SeekFrom};
            let mut tail = [0u8; 8];
            let ok = file_bytes >= 16
                && file.seek(SeekFrom::End(-8)).is_ok()
                && file.read_exact(&mut tail).is_ok()
                && tail[..] == *mcap::MAGIC;
            file.seek(SeekFrom::Start(0)).map_err(io)?;
            ok
        };
        let options = LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT);
        Ok(Self {
            file: std::io::BufReader::with_capacity(1 << 20, file),
            path: path.to_path_buf(),
            reader: LinearReader::new_with_options(options),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            file_bytes,
            bytes_read: 0,
            complete_bytes: 0,
            messages: 0,
            data_ended: false,
            finished,
            truncation: None,
            done: false,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether a channel of `topic` has been read so far.
    pub fn has_topic(&self, topic: &str) -> bool {
        self.channels.values().any(|(t, _)| &**t == topic)
    }

    /// Set once the reader met the end of a cut-short file.
    pub fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }

    fn corrupt(&self, reason: impl std::fmt::Display) -> ReadError {
        ReadError::Corrupt {
            path: self.path.display().to_string(),
            reason: reason.to_string(),
        }
    }

    /// The next message in file order; `None` at the end (see [`RecordingReader::truncation`]
    /// for a file that was cut short).
    pub fn next_message(&mut self) -> Result<Option<RecordedMessage>, ReadError> {
        if self.done {
            return Ok(None);
        }
        loop {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    if !self.data_ended && self.messages > 0 {
                        // the data section ended without its DataEnd record: cut at a record boundary
                        self.note_truncation();
                    }
                    return Ok(None);
                }
                Some(Err(mcap::McapError::UnexpectedEof)) => {
                    self.done = true;
                    self.note_truncation();
                    return Ok(None);
                }
                Some(Err(e)) if self.finished || self.messages == 0 => {
                    self.done = true;
                    return Err(self.corrupt(e));
                }
                Some(Err(e)) => {
                    // an unfinished file: the record the writer was in the middle of is the cut
                    tracing::debug!(error = %e, "the recording ends inside a record");
                    self.done = true;
                    self.note_truncation();
                    return Ok(None);
                }
                Some(Ok(event)) => event,
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    // Exactly what the reader asks for, so that `bytes_read` is the end of the
                    // last record it has (the buffered file makes the small reads cheap).
                    let buf = self.reader.insert(need);
                    let n = self.file.read(buf).map_err(|source| ReadError::Io {
                        path: self.path.display().to_string(),
                        source,
                    })?;
                    self.reader.notify_read(n);
                    self.bytes_read += n as u64;
                }
                LinearReadEvent::Record { opcode, data } => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(e) if !self.finished && self.messages > 0 => {
                            tracing::debug!(error = %e, "the recording ends inside a record");
                            self.done = true;
                            self.note_truncation();
                            return Ok(None);
                        }
                        Err(e) => {
                            return Err(ReadError::Corrupt {
                                path: self.path.display().to_string(),
                                reason: e.to_string(),
                            })
                        }
                    };
                    match record {
                        mcap::records::Record::Schema { header, .. } => {
                            self.schemas.insert(header.id, header.name.clone());
                        }
                        mcap::records::Record::Channel(c) => {
                            let info = ChannelInfo {
                                topic: c.topic.clone(),
                                message_encoding: c.message_encoding.clone(),
                                schema: self.schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                                metadata: c.metadata.clone(),
                            };
                            self.channels
                                .insert(c.id, (Arc::from(c.topic.as_str()), Arc::new(info)));
                        }
                        mcap::records::Record::Message { header, data } => {
                            let Some((topic, channel)) = self.channels.get(&header.channel_id) else {
                                return Err(self.corrupt(format!(
                                    "a message on channel {} comes before its channel record",
                                    header.channel_id
                                )));
                            };
                            self.messages += 1;
                            self.complete_bytes = self.bytes_read;
                            return Ok(Some(RecordedMessage {
                                topic: topic.clone(),
                                channel: channel.clone(),
                                log_time_ns: header.log_time,
                                data: data.into_owned(),
                            }));
                        }
                        mcap::records::Record::DataEnd(_) => {
                            self.data_ended = true;
                            self.complete_bytes = self.bytes_read;
                        }
                        _ => {}
                    }
                }
            }
        }
    }

    fn note_truncation(&mut self) {
        self.truncation = Some(Truncation {
            path: self.path.clone(),
            bytes_used: self.complete_bytes.min(self.file_bytes),
            file_bytes: self.file_bytes,
            messages: self.messages,
            summary_only: self.data_ended,
        });
        tracing::warn!("{}", self.truncation.as_ref().expect("just set"));
    }
}

/// One frame of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayFrame {
    /// Its capture time in the recording, ns.
    pub time_ns: u64,
    /// RGB8 pixels.
    pub color: Vec<u8>,
    /// Depth, in the recording's units (if recorded).
    pub depth: Option<Vec<u16>>,
}

/// The operator camera's frames of a recording, decoded one at a time.
pub struct FrameReplay {
    reader: RecordingReader,
    format: FrameFormat,
    intrinsics: Intrinsics,
    depth_scale_m: f64,
    rate_hz: f64,
    pending: std::collections::VecDeque<ReplayFrame>,
    colors: std::collections::VecDeque<(u64, Vec<u8>)>,
    depths: std::collections::VecDeque<(u64, Vec<u16>)>,
    decoder: crate::codec::ColorDecoder,
    first_time_ns: Option<u64>,
    frames: u64,
    unpaired: u64,
    /// Whether the format is known (the first calibration read): frames pair from then on.
    known: bool,
}

fn decode<T: prost::Message + Default>(msg: &RecordedMessage, path: &Path) -> Result<T, ReadError> {
    T::decode(&msg.data[..]).map_err(|e| ReadError::Corrupt {
        path: path.display().to_string(),
        reason: format!("{} at {} ns: {e}", msg.topic, msg.log_time_ns),
    })
}

impl FrameReplay {
    /// Opens `path` and reads up to its second frame (the format, the intrinsics and the rate).
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let mut replay = Self {
            reader: RecordingReader::open(path)?,
            format: FrameFormat::rgb(0, 0),
            intrinsics: Intrinsics::default(),
            depth_scale_m: 0.001,
            rate_hz: 30.0,
            pending: Default::default(),
            colors: Default::default(),
            depths: Default::default(),
            decoder: crate::codec::ColorDecoder::new(),
            first_time_ns: None,
            frames: 0,
            unpaired: 0,
            known: false,
        };
        let mut calibration: Option<CameraCalibration> = None;
        let mut has_depth = false;
        // Read until the first calibration and two frames (or the end).
        while calibration.is_none() || replay.pending.len() < 2 {
            let Some(msg) = replay.reader.next_message()? else {
                break;
            };
            match &*msg.topic {
                CAMERA_CALIBRATION if calibration.is_none() => {
                    calibration = Some(decode(&msg, path)?);
                    // the writers add the depth channel before the frame's calibration
                    // (the encoders' messages may come later than it)
                    replay.format.has_depth = replay.reader.has_topic(CAMERA_DEPTH);
                    replay.known = true;
                    replay.pair();
                }
                CAMERA_DEPTH => {
                    has_depth = true;
                    if let Some(s) = msg.channel.metadata.get("depth_scale_m") {
                        replay.depth_scale_m = s
                            .parse()
                            .map_err(|_| replay.unusable(format!("depth_scale_m {s:?} is not a number")))?;
                    }
                    replay.take(msg)?;
                }
                CAMERA_COLOR => replay.take(msg)?,
                _ => {}
            }
        }
        let cal =
            calibration.ok_or_else(|| replay.unusable(format!("it has no {CAMERA_CALIBRATION} message")))?;
        if cal.k.len() != 9 {
            return Err(replay.unusable("the calibration's K is not 3x3".into()));
        }
        replay.intrinsics = Intrinsics {
            fx: cal.k[0],
            fy: cal.k[4],
            cx: cal.k[2],
            cy: cal.k[5],
        };
        replay.format = FrameFormat {
            width: cal.width,
            height: cal.height,
            has_depth: has_depth || replay.format.has_depth,
        };
        replay
            .format
            .validate()
            .map_err(|e| replay.unusable(e.to_string()))?;
        replay
            .intrinsics
            .validate_for(cal.width, cal.height)
            .map_err(|e| replay.unusable(e.to_string()))?;
        if !(replay.depth_scale_m.is_finite() && replay.depth_scale_m > 0.0) {
            return Err(replay.unusable(format!("depth scale {} m is invalid", replay.depth_scale_m)));
        }
        // Frames read before the format was known are checked now.
        let pending: Vec<ReplayFrame> = replay.pending.drain(..).collect();
        for f in pending {
            replay.check(&f)?;
            replay.pending.push_back(f);
        }
        if replay.pending.is_empty() {
            return Err(replay.unusable(format!("it has no {CAMERA_COLOR} messages")));
        }
        if replay.pending.len() >= 2 {
            let dt = (replay.pending[1]
                .time_ns
                .saturating_sub(replay.pending[0].time_ns)) as f64
                / 1e9;
            if dt > 0.0 {
                replay.rate_hz = (1.0 / dt).clamp(0.1, 1000.0);
            }
        }
        Ok(replay)
    }

    fn unusable(&self, reason: String) -> ReadError {
        ReadError::Unusable {
            path: self.reader.path.display().to_string(),
            reason,
        }
    }

    fn check(&self, f: &ReplayFrame) -> Result<(), ReadError> {
        if f.color.len() != self.format.color_bytes() {
            return Err(self.unusable(format!(
                "the colour image at {} ns is not {}x{} rgb8",
                f.time_ns, self.format.width, self.format.height
            )));
        }
        match &f.depth {
            Some(d) if d.len() != self.format.pixels() => Err(self.unusable(format!(
                "the depth image at {} ns is not {}x{}",
                f.time_ns, self.format.width, self.format.height
            ))),
            None if self.format.has_depth => {
                Err(self.unusable(format!("the colour image at {} ns has no depth image", f.time_ns)))
            }
            _ => Ok(()),
        }
    }

    /// Decodes a colour or depth message and pairs it with its partner (same log time) into
    /// a frame. Each topic's messages come in order; the two topics' may interleave (they are
    /// encoded on threads of their own), and a frame whose partner the recorder dropped is
    /// skipped (counted: [`FrameReplay::unpaired`]).
    fn take(&mut self, msg: RecordedMessage) -> Result<(), ReadError> {
        let t = msg.log_time_ns;
        let what = |e: crate::codec::CodecError| format!("{} at {t} ns: {e}", msg.topic);
        if &*msg.topic == CAMERA_COLOR {
            match self.decoder.decode(&msg.channel.schema, &msg.data) {
                Ok(Some(p)) => self.colors.push_back((t, p.rgb)),
                // an H.264 stream entered before its first keyframe: nothing to show yet
                Ok(None) => {}
                Err(e) => return Err(self.unusable(what(e))),
            }
        } else {
            let (_, _, d) = crate::codec::decode_depth(&msg.channel.schema, &msg.data)
                .map_err(|e| self.unusable(what(e)))?;
            self.depths.push_back((t, d));
        }
        self.pair();
        Ok(())
    }

    fn pair(&mut self) {
        if !self.known {
            return;
        }
        if !self.format.has_depth {
            while let Some((t, c)) = self.colors.pop_front() {
                self.emit(t, c, None);
            }
            return;
        }
        while let (Some((tc, _)), Some((td, _))) = (self.colors.front(), self.depths.front()) {
            let (tc, td) = (*tc, *td);
            if tc == td {
                let (_, c) = self.colors.pop_front().expect("checked");
                let (_, d) = self.depths.pop_front().expect("checked");
                self.emit(tc, c, Some(d));
            } else if tc < td {
                self.colors.pop_front();
                self.unpaired += 1;
            } else {
                self.depths.pop_front();
                self.unpaired += 1;
            }
        }
    }

    /// Colour or depth images skipped because their partner was not recorded (the recorder's
    /// encoder was behind).
    pub fn unpaired(&self) -> u64 {
        self.unpaired
    }

    fn emit(&mut self, time_ns: u64, color: Vec<u8>, depth: Option<Vec<u16>>) {
        self.pending.push_back(ReplayFrame {
            time_ns,
            color,
            depth,
        });
    }

    /// The frames' size and whether they have depth.
    pub fn format(&self) -> FrameFormat {
        self.format
    }

    /// The recorded intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    /// Metres per depth unit.
    pub fn depth_scale_m(&self) -> f64 {
        self.depth_scale_m
    }

    /// The recorded frame rate (from the first two frames).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Frames returned so far.
    pub fn frames_read(&self) -> u64 {
        self.frames
    }

    /// Where a cut-short file ended, once the replay got there.
    pub fn truncation(&self) -> Option<&Truncation> {
        self.reader.truncation()
    }

    /// The next frame, with its time since the first frame in seconds; `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<(f64, ReplayFrame)>, ReadError> {
        while self.pending.is_empty() {
            let Some(msg) = self.reader.next_message()? else {
                self.unpaired += (self.colors.len() + self.depths.len()) as u64;
                self.colors.clear();
                self.depths.clear();
                return Ok(None);
            };
            if matches!(&*msg.topic, CAMERA_COLOR | CAMERA_DEPTH) {
                self.take(msg)?;
            }
        }
        let f = self.pending.pop_front().expect("not empty");
        self.check(&f)?;
        let first = *self.first_time_ns.get_or_insert(f.time_ns);
        self.frames += 1;
        Ok(Some((f.time_ns.saturating_sub(first) as f64 / 1e9, f)))
    }
}
