//! Requests to the supervisor from other processes (`teleop swap pose mono` in another
//! terminal, the console's buttons), over the same transport.

use crate::message::Tag;
use crate::message::{MessageError, MessageHeader, Stage};
use crate::text::Text;
use crate::zero_copy::zero_copy_send;

/// What is asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum RequestKind {
    /// Replace the running pose node with the depth variant.
    SwapPoseDepth = 1,
    /// Replace the running pose node with the monocular variant.
    SwapPoseMono = 2,
    /// Stop the whole pipeline.
    Shutdown = 3,
    /// Restart one stage (the `stage` field says which); the others keep running.
    RestartStage = 4,
    /// An external program (a policy) takes the arm: the correspondence is stopped and kept
    /// stopped, so that the program's commands are the only ones the arm gets.
    HandOver = 5,
    /// The operator takes the arm back: the correspondence starts again (from where the arm is).
    TakeBack = 6,
    /// The recorder starts an episode (the `task` field: its task text, empty for the last
    /// one's).
    EpisodeStart = 7,
    /// The recorder ends the open episode and keeps it.
    EpisodeStop = 8,
    /// The recorder discards the open episode, or else the last kept one (to redo a take).
    EpisodeDiscard = 9,
}

/// A request to the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct SupervisorRequest {
    /// Header (sequence = request number).
    pub header: MessageHeader,
    /// [`RequestKind`] tag.
    pub kind: u8,
    /// [`Stage`] tag, for [`RequestKind::RestartStage`].
    pub stage: u8,
    /// Reserved, 0.
    pub reserved: [u8; 6],
    /// Identifies the request (so a request sent several times is handled once).
    pub request_id: u64,
    /// [`RequestKind::EpisodeStart`]: the episode's task text (UTF-8, NUL-padded).
    pub task: Text<TASK_BYTES>,
}

/// The longest task text a request carries, bytes.
pub const TASK_BYTES: usize = 192;

zero_copy_send!(SupervisorRequest { header, kind, stage, reserved, request_id, task } as "rgbd_teleop::SupervisorRequest::v3");

impl SupervisorRequest {
    /// A request of `kind` (with `stage` for restarts), identified by `request_id`.
    pub fn new(kind: RequestKind, stage: Option<Stage>, request_id: u64) -> Self {
        Self {
            header: MessageHeader::unframed(),
            kind: kind as u8,
            stage: stage.map_or(0, |s| s as u8),
            reserved: [0; 6],
            request_id,
            task: Text::default(),
        }
    }

    /// An episode start with `task` (cut at a character boundary to [`TASK_BYTES`]).
    pub fn episode_start(task: &str, request_id: u64) -> Self {
        let mut r = Self::new(RequestKind::EpisodeStart, None, request_id);
        r.task = Text::new(task);
        r
    }

    /// The decoded kind.
    pub fn kind(&self) -> Result<RequestKind, MessageError> {
        match self.kind {
            1 => Ok(RequestKind::SwapPoseDepth),
            2 => Ok(RequestKind::SwapPoseMono),
            3 => Ok(RequestKind::Shutdown),
            4 => Ok(RequestKind::RestartStage),
            5 => Ok(RequestKind::HandOver),
            6 => Ok(RequestKind::TakeBack),
            7 => Ok(RequestKind::EpisodeStart),
            8 => Ok(RequestKind::EpisodeStop),
            9 => Ok(RequestKind::EpisodeDiscard),
            v => Err(MessageError::InvalidField {
                field: "kind",
                value: u64::from(v),
            }),
        }
    }

    /// The stage a restart concerns.
    pub fn stage(&self) -> Result<Stage, MessageError> {
        Stage::from_u8(self.stage)
    }

    /// Checks version, kind and stage.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        if self.kind()? == RequestKind::RestartStage {
            self.stage()?;
        }
        Ok(())
    }
}
