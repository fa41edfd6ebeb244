//! `teleop record` (and the demo's recording): every stream of the pipeline into one MCAP file
//! through the recording crate, each message at the capture time of the frame it derives from;
//! the operator frame each time a new calibration comes into use.

use crate::monitor::Trip;
use recording::topics::{LATENCY, ROBOT_TRIPOD_COLOR, ROBOT_WRIST_COLOR};
use recording::McapWriter;
use shared_types::arm::ArmStates;
use shared_types::calibration::{Calibration, CalibrationStatus};
use shared_types::command::ArmCommands;
use shared_types::hands::HandPoses;
use shared_types::sequence::SequenceTracker;
use stage_runtime::time::monotonic_ns;
use std::path::{Path, PathBuf};
use transport::{services, FrameSubscriber, StreamSubscriber, TeleopNode};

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
}

impl Recorder {
    /// Creates `path` and subscribes to the streams.
    pub fn new(node: &TeleopNode, path: &Path) -> anyhow::Result<Self> {
        Self::with_images(node, path, true)
    }

    /// As [`Recorder::new`]; without `images`, the camera images are left out (everything
    /// else is recorded): they are ~46 MB/s uncompressed.
    pub fn with_images(node: &TeleopNode, path: &Path, images: bool) -> anyhow::Result<Self> {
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
        })
    }

    /// Messages written so far.
    pub fn written(&self) -> u64 {
        self.out.written
    }

    /// Writes everything waiting on the streams.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        while let Some(sample) = self.frames.next()? {
            if let (true, Ok(view)) = (self.images, sample.view()) {
                self.out.write_frame(&view, view.header.capture_time_ns)?;
            }
        }
        for (sub, topic) in &self.robot_views {
            while let Some(sample) = sub.next()? {
                if let (true, Ok(view)) = (self.images, sample.view()) {
                    self.out.write_color(topic, &view, view.header.capture_time_ns)?;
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
        Ok(())
    }

    /// Closes the file; returns its path and the messages written.
    pub fn finish(self) -> anyhow::Result<(PathBuf, u64)> {
        let n = self.out.written;
        self.out.finish()?;
        Ok((self.path, n))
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
