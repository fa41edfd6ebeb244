//! `teleop record` (and `teleop run --record`, the demo's recording): every stream of the
//! pipeline into one MCAP file through the recording crate, each message at the capture time
//! of the frame it derives from; the operator frame each time a new calibration comes into
//! use; episodes as the operator marks them. Images are compressed on encoder threads of their
//! own ([`recording::encoders`]): the recorder copies a frame out of shared memory and goes on.

use crate::monitor::Trip;
use recording::codec::{DepthCodec, ImageSettings};
use recording::encoders::{Encoders, Outcome, TopicCounts};
use recording::topics::{CAMERA_COLOR, CAMERA_DEPTH, LATENCY, ROBOT_TRIPOD_COLOR, ROBOT_WRIST_COLOR};
use recording::McapWriter;
use shared_types::arm::ArmStates;
use shared_types::calibration::{Calibration, CalibrationStatus};
use shared_types::command::ArmCommands;
use shared_types::hands::HandPoses;
use shared_types::sequence::SequenceTracker;
use stage_runtime::time::monotonic_ns;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use transport::{services, FrameSubscriber, StreamSubscriber, TeleopNode};

/// The task text of an episode started without one, before any had one.
pub const DEFAULT_TASK: &str = "teleoperated manipulation";

/// What the operator asks of the episodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EpisodeCommand {
    /// Start one (with this task text; `None`: the last one's).
    Start(Option<String>),
    /// End the open one and keep it.
    Stop,
    /// Discard the open one, or else the last kept one.
    Discard,
}

/// An episode as the recording holds it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Episode {
    /// Its number in the recording, from 0.
    pub index: u32,
    /// What the operator does in it.
    pub task: String,
    /// Start, capture clock, ns.
    pub start_ns: u64,
    /// End (`None` while open).
    pub end_ns: Option<u64>,
    /// "recording", "kept" or "discarded".
    pub outcome: &'static str,
}

impl Episode {
    fn json(&self, event: &str) -> serde_json::Value {
        serde_json::json!({
            "event": event,
            "episode": self.index,
            "task": self.task,
            "outcome": self.outcome,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
        })
    }
}

/// What the recorder is doing, for the console and the status line.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RecordingStatus {
    /// The file.
    pub path: PathBuf,
    /// Its size on disk, bytes.
    pub bytes: u64,
    /// Bytes a second written over the last status period.
    pub rate_bytes_s: f64,
    /// Episodes kept.
    pub kept: u32,
    /// Episodes discarded.
    pub discarded: u32,
    /// The open episode.
    pub open: Option<Episode>,
    /// Frames the encoders dropped because they were behind, all cameras.
    pub dropped: u64,
    /// Messages written.
    pub messages: u64,
}

/// A recorder attached to the streams.
pub struct Recorder {
    out: McapWriter,
    path: PathBuf,
    frames: FrameSubscriber,
    robot_views: [(FrameSubscriber, &'static str); 2],
    hands: StreamSubscriber<HandPoses>,
    commands: StreamSubscriber<ArmCommands>,
    states: StreamSubscriber<ArmStates>,
    wizard: StreamSubscriber<CalibrationStatus>,
    applied: SequenceTracker,
    calibration_id: u64,
    images: bool,
    encoders: Encoders,
    rates: BTreeMap<&'static str, RateEstimate>,
    episodes: Vec<Episode>,
    failures_logged: u64,
    size_at: (std::time::Instant, u64),
    rate_bytes_s: f64,
}

/// A camera's frame rate, from its frames' capture times (the H.264 rate control's).
#[derive(Debug, Default, Clone, Copy)]
struct RateEstimate {
    last_ns: Option<u64>,
    hz: Option<f64>,
}

impl RateEstimate {
    fn starting_at(hz: f64) -> Self {
        Self {
            last_ns: None,
            hz: Some(hz.clamp(1.0, 240.0)),
        }
    }

    fn observe(&mut self, t: u64) -> f64 {
        if let Some(last) = self.last_ns {
            let dt = t.saturating_sub(last) as f64 / 1e9;
            if dt > 0.0 {
                let hz = (1.0 / dt).clamp(1.0, 240.0);
                self.hz = Some(self.hz.map_or(hz, |h| 0.9 * h + 0.1 * hz));
            }
        }
        self.last_ns = Some(t);
        self.hz.unwrap_or(30.0)
    }
}

impl Recorder {
    /// Creates `path` and subscribes to the streams; images stored as `settings` say (the
    /// robot cameras render at about `robot_view_hz`), or left out without `images`
    /// (everything else is recorded).
    pub fn new(
        node: &TeleopNode,
        path: &Path,
        images: bool,
        settings: ImageSettings,
        robot_view_hz: f64,
    ) -> anyhow::Result<Self> {
        settings.check().map_err(anyhow::Error::msg)?;
        Ok(Self {
            out: McapWriter::create(path, 0.001)?,
            path: path.to_path_buf(),
            frames: FrameSubscriber::with_buffer(node, 4)?,
            robot_views: [
                (
                    FrameSubscriber::on(node, services::ROBOT_WRIST_FRAMES, 4)?,
                    ROBOT_WRIST_COLOR,
                ),
                (
                    FrameSubscriber::on(node, services::ROBOT_TRIPOD_FRAMES, 4)?,
                    ROBOT_TRIPOD_COLOR,
                ),
            ],
            hands: StreamSubscriber::with_buffer(node, 64)?,
            commands: StreamSubscriber::with_buffer(node, 64)?,
            states: StreamSubscriber::with_buffer(node, 64)?,
            wizard: StreamSubscriber::new(node)?,
            applied: SequenceTracker::new(),
            calibration_id: 0,
            images,
            encoders: Encoders::new(settings),
            rates: [ROBOT_WRIST_COLOR, ROBOT_TRIPOD_COLOR]
                .into_iter()
                .map(|t| (t, RateEstimate::starting_at(robot_view_hz)))
                .collect(),
            episodes: Vec::new(),
            failures_logged: 0,
            size_at: (std::time::Instant::now(), 0),
            rate_bytes_s: 0.0,
        })
    }

    /// Messages written so far.
    pub fn written(&self) -> u64 {
        self.out.written
    }

    fn rate(&mut self, topic: &'static str, t: u64) -> f64 {
        self.rates.entry(topic).or_default().observe(t)
    }

    /// Writes everything waiting on the streams, and what the encoders finished.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        while let Some(sample) = self.frames.next()? {
            if let (true, Ok(view)) = (self.images, sample.view()) {
                let (h, t) = (view.header, view.header.capture_time_ns);
                let hz = self.rate(CAMERA_COLOR, t);
                // the depth channel goes in before the frame's calibration (replay reads
                // the format there), the images when encoded
                let depth = view
                    .depth
                    .filter(|_| self.encoders.settings().depth != DepthCodec::Off);
                if let Some(depth) = depth {
                    self.out
                        .declare(CAMERA_DEPTH, self.encoders.settings().depth.schema())?;
                    self.encoders
                        .submit_depth(CAMERA_DEPTH, depth, h.width, h.height, t);
                }
                self.encoders
                    .submit_color(CAMERA_COLOR, hz, view.color, h.width, h.height, t);
                self.out.write_calibration(h, t)?;
            }
        }
        for i in 0..self.robot_views.len() {
            while let Some(sample) = self.robot_views[i].0.next()? {
                let topic = self.robot_views[i].1;
                if let (true, Ok(view)) = (self.images, sample.view()) {
                    let (h, t) = (view.header, view.header.capture_time_ns);
                    let hz = self.rate(topic, t);
                    self.encoders
                        .submit_color(topic, hz, view.color, h.width, h.height, t);
                }
            }
        }
        while let Some(h) = valid(&self.hands)? {
            self.out.write_hands(&h)?;
        }
        while let Some(c) = valid(&self.commands)? {
            self.out.write_commands(&c, monotonic_ns())?;
        }
        while let Some(s) = valid(&self.states)? {
            self.out.write_arm_states(&s, monotonic_ns())?;
            let h = s.header;
            if self.applied.observe(h.frame()).is_new() {
                if let Some(trip) = Trip::from_header(&h) {
                    self.out
                        .write_json(LATENCY, h.capture_time_ns, &serde_json::to_value(trip)?)?;
                }
            }
        }
        if let Some(w) = self.wizard.latest()? {
            if w.calibration_id != 0 && w.calibration_id != self.calibration_id && !w.path.is_empty() {
                self.calibration_id = w.calibration_id;
                match Calibration::load(Path::new(w.path.as_str())) {
                    Ok(cal) => self.out.write_operator_frame(&cal, monotonic_ns())?,
                    Err(e) => tracing::warn!(error = %e, "cannot record the operator frame"),
                }
            }
        }
        let ready = self.encoders.ready();
        self.write_encoded(ready)
    }

    fn write_encoded(&mut self, outcomes: Vec<Outcome>) -> anyhow::Result<()> {
        for o in outcomes {
            match o {
                Outcome::Done(e) => self.out.write_image(e.topic, e.time_ns, &e.image)?,
                Outcome::Failed { topic, error } => {
                    // once per kind of trouble and then every 100th: a camera of an odd size
                    // fails on every frame
                    if self.failures_logged.is_multiple_of(100) {
                        tracing::warn!(%topic, %error, "a frame could not be encoded; the recording goes on without it");
                    }
                    self.failures_logged += 1;
                }
            }
        }
        Ok(())
    }

    /// Does what the operator asks of the episodes; what happened, for the log and the
    /// console, or why it cannot be done.
    pub fn episode(&mut self, command: EpisodeCommand) -> anyhow::Result<String> {
        let now = monotonic_ns();
        let open = self.episodes.last().filter(|e| e.end_ns.is_none()).is_some();
        match command {
            EpisodeCommand::Start(task) => {
                if open {
                    anyhow::bail!("an episode is being recorded: stop or discard it first");
                }
                let task = task
                    .map(|t| t.trim().to_owned())
                    .filter(|t| !t.is_empty())
                    .or_else(|| self.episodes.last().map(|e| e.task.clone()))
                    .unwrap_or_else(|| DEFAULT_TASK.to_owned());
                let e = Episode {
                    index: self.episodes.len() as u32,
                    task,
                    start_ns: now,
                    end_ns: None,
                    outcome: "recording",
                };
                // the dataset's videos can start on a keyframe of the episode's own
                self.encoders.request_keyframes();
                self.out.write_episode(now, &e.json("start"))?;
                let said = format!("episode {} started: {:?}", e.index, e.task);
                self.episodes.push(e);
                Ok(said)
            }
            EpisodeCommand::Stop => {
                let Some(e) = self.episodes.last_mut().filter(|e| e.end_ns.is_none()) else {
                    anyhow::bail!("no episode is being recorded: start one first");
                };
                e.end_ns = Some(now);
                e.outcome = "kept";
                let (json, said) = (
                    e.json("stop"),
                    format!(
                        "episode {} kept ({:.1} s)",
                        e.index,
                        (now - e.start_ns) as f64 / 1e9
                    ),
                );
                self.out.write_episode(now, &json)?;
                Ok(said)
            }
            EpisodeCommand::Discard => {
                let Some(e) = self.episodes.iter_mut().rev().find(|e| e.outcome != "discarded") else {
                    anyhow::bail!("no episode to discard");
                };
                e.end_ns.get_or_insert(now);
                e.outcome = "discarded";
                let (json, said) = (e.json("discard"), format!("episode {} discarded", e.index));
                self.out.write_episode(now, &json)?;
                Ok(said)
            }
        }
    }

    /// The recording's state (its size read from the disk).
    pub fn status(&mut self) -> RecordingStatus {
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        let dt = self.size_at.0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            self.rate_bytes_s = bytes.saturating_sub(self.size_at.1) as f64 / dt;
            self.size_at = (std::time::Instant::now(), bytes);
        }
        RecordingStatus {
            path: self.path.clone(),
            bytes,
            rate_bytes_s: self.rate_bytes_s,
            kept: self.episodes.iter().filter(|e| e.outcome == "kept").count() as u32,
            discarded: self.episodes.iter().filter(|e| e.outcome == "discarded").count() as u32,
            open: self.episodes.last().filter(|e| e.end_ns.is_none()).cloned(),
            dropped: self.encoders.counts().values().map(|c| c.dropped).sum(),
            messages: self.out.written,
        }
    }

    /// Per camera topic: what its encoder did so far.
    pub fn encoder_counts(&self) -> BTreeMap<&'static str, TopicCounts> {
        self.encoders.counts().clone()
    }

    /// Waits for the encoders, ends an open episode (kept: the operator did not discard it),
    /// closes the file; returns its path, the messages written and the encoders' counts.
    pub fn finish(mut self) -> anyhow::Result<(PathBuf, u64, BTreeMap<&'static str, TopicCounts>)> {
        if self.episodes.last().is_some_and(|e| e.end_ns.is_none()) {
            let said = self.episode(EpisodeCommand::Stop)?;
            tracing::info!("{said} (the recording ended)");
        }
        let encoders = std::mem::replace(&mut self.encoders, Encoders::new(ImageSettings::default()));
        let (rest, counts) = encoders.finish();
        self.write_encoded(rest)?;
        for (topic, c) in &counts {
            if c.dropped > 0 || c.failed > 0 {
                tracing::warn!(%topic, dropped = c.dropped, failed = c.failed, of = c.submitted, "frames missing from the recording");
            }
        }
        let n = self.out.written;
        self.out.finish()?;
        Ok((self.path, n, counts))
    }
}

fn valid<T: transport::Stream>(sub: &StreamSubscriber<T>) -> anyhow::Result<Option<T>> {
    loop {
        match sub.next() {
            Ok(m) => return Ok(m),
            Err(e) if e.is_rejection() => continue,
            Err(e) => return Err(e.into()),
        }
    }
}
