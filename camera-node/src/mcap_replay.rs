//! Replays one of the project's own MCAP recordings (`teleop record`, `camera-node --record`)
//! as a frame source, through the recording crate's streaming reader: frames are decoded one at
//! a time as they are published, and a recording cut short (a killed recorder) plays up to the
//! cut, which is reported once.

use crate::source::{FrameInfo, FrameSource, SourceError};
use recording::FrameReplay;
use shared_types::frame::{FrameFormat, Intrinsics};
use std::path::{Path, PathBuf};

/// A recording as a frame source.
pub struct McapSource {
    path: PathBuf,
    replay: FrameReplay,
    cut_reported: bool,
}

impl McapSource {
    /// Opens `path` and reads its first frames (format, intrinsics, rate).
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        Ok(Self {
            path: path.to_path_buf(),
            replay: FrameReplay::open(path)?,
            cut_reported: false,
        })
    }

    /// Frames replayed so far in this pass.
    pub fn frames_read(&self) -> u64 {
        self.replay.frames_read()
    }
}

impl FrameSource for McapSource {
    fn format(&self) -> FrameFormat {
        self.replay.format()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.replay.intrinsics()
    }

    fn depth_scale_m(&self) -> f64 {
        self.replay.depth_scale_m()
    }

    fn rate_hz(&self) -> f64 {
        self.replay.rate_hz()
    }

    fn next_frame(
        &mut self,
        color: &mut [u8],
        depth: Option<&mut [u16]>,
    ) -> Result<Option<FrameInfo>, SourceError> {
        let Some((t, frame)) = self.replay.next_frame()? else {
            if let (Some(cut), false) = (self.replay.truncation(), self.cut_reported) {
                tracing::warn!("{cut}");
                self.cut_reported = true;
            }
            return Ok(None);
        };
        color.copy_from_slice(&frame.color);
        if let (Some(out), Some(d)) = (depth, &frame.depth) {
            out.copy_from_slice(d);
        }
        Ok(Some(FrameInfo {
            source_time_s: t,
            operator: None,
        }))
    }

    fn rewind(&mut self) -> Result<(), SourceError> {
        self.replay = FrameReplay::open(&self.path)?;
        Ok(())
    }
}
