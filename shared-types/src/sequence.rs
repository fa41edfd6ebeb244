//! Following one stream's frames across camera restarts: a reader keeps a [`SequenceTracker`]
//! per stream and asks it what each new message's [`FrameId`] means. A new camera session is a
//! new stream (nothing lost, nothing repeated), never "older data".

use crate::message::FrameId;

/// What a newly seen frame id means for the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// The first frame this reader sees.
    First,
    /// The next frame of the same session, after `skipped` frames this reader never saw.
    Next {
        /// Frames missing between the last one and this one.
        skipped: u64,
    },
    /// A new camera session began (the camera restarted): counting starts again.
    NewEpoch,
    /// Not newer than the last frame of this session (a repeat or an older message).
    Stale,
    /// The message derives from no frame (epoch or sequence 0).
    Unframed,
}

impl Progress {
    /// Whether the message is new data (first, next or a new session).
    pub fn is_new(self) -> bool {
        matches!(self, Progress::First | Progress::Next { .. } | Progress::NewEpoch)
    }

    /// Frames skipped before this one (0 unless [`Progress::Next`]).
    pub fn skipped(self) -> u64 {
        match self {
            Progress::Next { skipped } => skipped,
            _ => 0,
        }
    }
}

/// The last frame id of one stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequenceTracker {
    last: Option<FrameId>,
}

impl SequenceTracker {
    /// A tracker that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The last new frame seen.
    pub fn last(&self) -> Option<FrameId> {
        self.last
    }

    /// Classifies `id` and, when it is new, remembers it.
    pub fn observe(&mut self, id: FrameId) -> Progress {
        if !id.is_frame() {
            return Progress::Unframed;
        }
        let progress = match self.last {
            None => Progress::First,
            Some(last) if last.epoch != id.epoch => Progress::NewEpoch,
            Some(last) if id.sequence > last.sequence => Progress::Next {
                skipped: id.sequence - last.sequence - 1,
            },
            Some(_) => Progress::Stale,
        };
        if progress.is_new() {
            self.last = Some(id);
        }
        progress
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(epoch: u64, sequence: u64) -> FrameId {
        FrameId { epoch, sequence }
    }

    #[test]
    fn a_restarted_camera_is_a_new_stream_not_old_data() {
        let mut t = SequenceTracker::new();
        assert_eq!(t.observe(id(7, 1)), Progress::First);
        assert_eq!(t.observe(id(7, 2)), Progress::Next { skipped: 0 });
        assert_eq!(t.observe(id(7, 500)), Progress::Next { skipped: 497 });
        // the camera restarts: its sequence begins again at 1 in a new epoch
        assert_eq!(t.observe(id(9, 1)), Progress::NewEpoch);
        assert_eq!(t.observe(id(9, 2)), Progress::Next { skipped: 0 });
    }

    #[test]
    fn repeats_and_unframed_messages_are_not_new() {
        let mut t = SequenceTracker::new();
        t.observe(id(3, 10));
        assert_eq!(t.observe(id(3, 10)), Progress::Stale);
        assert_eq!(t.observe(id(3, 4)), Progress::Stale);
        assert_eq!(t.observe(id(0, 0)), Progress::Unframed);
        assert_eq!(t.observe(id(3, 0)), Progress::Unframed);
        assert_eq!(t.last(), Some(id(3, 10)));
    }
}
