//! H.264 MP4 videos through Debian's FFmpeg (`ffmpeg`, libx264): raw RGB frames piped in,
//! yuv420p out, a keyframe every 2 frames as LeRobot writes them (exact seeks when a learner
//! samples frames).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// Why a video could not be written.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// ffmpeg is not installed.
    #[error("cannot run ffmpeg ({0}): install it (scripts/setup.sh installs Debian's ffmpeg)")]
    NoFfmpeg(std::io::Error),
    /// A frame of the wrong size.
    #[error("{path}: frame of {got} bytes, {want} expected ({width}x{height} RGB8)")]
    FrameSize {
        /// The video.
        path: PathBuf,
        /// Bytes given.
        got: usize,
        /// Bytes expected.
        want: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// Odd sizes cannot be yuv420p.
    #[error("{0}x{1}: H.264 in yuv420p needs an even width and height")]
    OddSize(u32, u32),
    /// ffmpeg failed.
    #[error("ffmpeg failed on {path}: {message}")]
    Ffmpeg {
        /// The video.
        path: PathBuf,
        /// Its error output.
        message: String,
    },
}

/// One video being encoded (or an H.264 stream being put in its MP4 as it is).
pub struct VideoWriter {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    path: PathBuf,
    width: u32,
    height: u32,
    frames: u64,
    /// Annex B H.264 in, copied: no decoding, no re-encoding.
    copy: bool,
}

impl VideoWriter {
    /// Starts encoding `width` x `height` RGB8 frames at `fps` into `path`.
    pub fn create(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, VideoError> {
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(VideoError::OddSize(width, height));
        }
        let input = [
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            &format!("{width}x{height}"),
            "-r",
            &fps.to_string(),
        ];
        let output = [
            "-c:v", "libx264", "-pix_fmt", "yuv420p", "-g", "2", "-crf", "23", "-preset", "veryfast",
        ];
        Self::spawn(path, &input, &output, (width, height), false)
    }

    /// Starts an MP4 at `fps` of Annex B H.264 frames given as they were recorded (one access
    /// unit each, the first a keyframe): muxed, not re-encoded.
    pub fn copy_h264(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, VideoError> {
        let input = ["-fflags", "+genpts", "-f", "h264", "-framerate", &fps.to_string()];
        Self::spawn(path, &input, &["-c:v", "copy"], (width, height), true)
    }

    /// ffmpeg reading `input` from its standard input, writing `output` to the MP4 `path`.
    fn spawn(
        path: &Path,
        input: &[&str],
        output: &[&str],
        (width, height): (u32, u32),
        copy: bool,
    ) -> Result<Self, VideoError> {
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
            .args(input)
            .args(["-i", "-"])
            .args(output)
            .args(["-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(VideoError::NoFfmpeg)?;
        let stdin = child.stdin.take();
        Ok(Self {
            child: Some(child),
            stdin,
            path: path.to_owned(),
            width,
            height,
            frames: 0,
            copy,
        })
    }

    /// Whether it takes H.264 frames as they are ([`VideoWriter::copy_h264`]).
    pub fn copies(&self) -> bool {
        self.copy
    }

    /// Appends one recorded H.264 frame (a video made by [`VideoWriter::copy_h264`]).
    pub fn push_h264(&mut self, annex_b: &[u8]) -> Result<(), VideoError> {
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(annex_b).is_err() {
            return Err(self.failure());
        }
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Appends one RGB8 frame.
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), VideoError> {
        let want = self.width as usize * self.height as usize * 3;
        if rgb.len() != want {
            return Err(VideoError::FrameSize {
                path: self.path.clone(),
                got: rgb.len(),
                want,
                width: self.width,
                height: self.height,
            });
        }
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(rgb).is_err() {
            // ffmpeg died: its error output says why
            return Err(self.failure());
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes ffmpeg's input and waits for it: its error output when it failed.
    fn close(&mut self) -> Result<(), VideoError> {
        self.stdin = None;
        let Some(child) = self.child.take() else {
            return Ok(());
        };
        let failed = |message: String| VideoError::Ffmpeg {
            path: self.path.clone(),
            message,
        };
        let out = child.wait_with_output().map_err(|e| failed(e.to_string()))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(failed(String::from_utf8_lossy(&out.stderr).trim().to_owned()))
        }
    }

    fn failure(&mut self) -> VideoError {
        match self.close() {
            Err(e) => e,
            Ok(()) => VideoError::Ffmpeg {
                path: self.path.clone(),
                message: "ffmpeg stopped reading frames".into(),
            },
        }
    }

    /// Finishes the file; returns the number of frames.
    pub fn finish(mut self) -> Result<u64, VideoError> {
        self.close()?;
        Ok(self.frames)
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        // an unfinished video (an error elsewhere): stop ffmpeg, leave no process behind
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
