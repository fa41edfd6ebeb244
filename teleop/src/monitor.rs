//! Watches every stream of the pipeline: rates, per-stage latency from the stamps each message
//! carries (capture -> camera published -> poses published -> command published -> command
//! applied by the arm), drops, the arm's command counts and the teleoperation state. Frames are
//! followed by their camera session, so a restarted camera is a new stream, never old data;
//! latency records are kept for a bounded window.

use metrics::stats::Percentiles;
use serde::Serialize;
use shared_types::arm::{ArmStates, CommandCounts};
use shared_types::calibration::CalibrationStatus;
use shared_types::command::ArmCommands;
use shared_types::hands::HandPoses;
use shared_types::operator::OperatorStatus;
use shared_types::sequence::{Progress, SequenceTracker};
use shared_types::{MessageHeader, Stage};
use stage_runtime::time::elapsed_ms;
use std::collections::VecDeque;
use std::time::{Duration, Instant};
use transport::{FrameSubscriber, StreamSubscriber, TeleopNode, TransportError};

/// How long latency records are kept.
pub const TRIP_WINDOW: Duration = Duration::from_secs(60);

/// One command's trip through the pipeline, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trip {
    /// Capture to camera publish.
    pub camera_ms: f64,
    /// Camera publish to poses published.
    pub pose_ms: f64,
    /// Poses to command published.
    pub correspondence_ms: f64,
    /// Command published to applied by the arm.
    pub arm_ms: f64,
    /// Capture to applied.
    pub end_to_end_ms: f64,
}

impl Trip {
    /// The trip of the message with `h` (its stamps from capture to the arm), `None` while a
    /// stage has not stamped it.
    pub fn from_header(h: &MessageHeader) -> Option<Self> {
        let st = &h.stamps;
        Some(Self {
            camera_ms: elapsed_ms(h.capture_time_ns, st.get(Stage::Camera))?,
            pose_ms: elapsed_ms(st.get(Stage::Camera), st.get(Stage::Pose))?,
            correspondence_ms: elapsed_ms(st.get(Stage::Pose), st.get(Stage::Correspondence))?,
            arm_ms: elapsed_ms(st.get(Stage::Correspondence), st.get(Stage::Arm))?,
            end_to_end_ms: elapsed_ms(h.capture_time_ns, st.get(Stage::Arm))?,
        })
    }
}

/// Counters since the monitor started (or was reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Frames seen.
    pub frames: u64,
    /// Hand-pose messages seen.
    pub poses: u64,
    /// Command messages derived from a frame.
    pub commands: u64,
    /// Arm state messages seen.
    pub states: u64,
    /// Frames the pose node skipped (gaps in the poses' frame sequence, within a camera session).
    pub pose_dropped: u64,
    /// Poses without a command.
    pub correspondence_dropped: u64,
    /// Commands the arm never applied.
    pub arm_dropped: u64,
    /// Commands the arm took and replaced by a newer one within the same control tick (an arm
    /// state names only its tick's last command): not lost, never stepped.
    pub arm_superseded: u64,
    /// Applied commands whose trip was measured.
    pub trips: u64,
    /// The arm's counts, summed over arm restarts.
    pub arm: CommandCounts,
    /// Camera sessions seen (1 + camera restarts).
    pub camera_epochs: u64,
    /// Frames of the robot's tripod camera seen (what the render node draws).
    pub robot_frames: u64,
}

/// The commanded target and the end effector of arm 0 over time (kept while
/// [`Monitor::keep_paths`] is on), for the follow lag.
#[derive(Debug, Clone, Default)]
pub struct Paths {
    /// (the frame's capture time ns, target m) of each tracking command.
    pub target: Vec<(u64, [f64; 3])>,
    /// (the controller's time ns, end effector m) of each arm state.
    pub ee: Vec<(u64, [f64; 3])>,
    /// min over the states of (when seen - controller time), ns: maps the controller's clock
    /// onto CLOCK_MONOTONIC (the least-delayed sighting is closest to the publish time).
    pub clock_offset_ns: Option<i128>,
}

impl Paths {
    /// The end effector's path on CLOCK_MONOTONIC.
    pub fn ee_monotonic(&self) -> Vec<(u64, [f64; 3])> {
        let off = self.clock_offset_ns.unwrap_or(0);
        self.ee
            .iter()
            .map(|(t, p)| ((*t as i128 + off).max(0) as u64, *p))
            .collect()
    }
}

/// The subscriptions and what they saw.
pub struct Monitor {
    frames: FrameSubscriber,
    robot_frames: FrameSubscriber,
    hands: StreamSubscriber<HandPoses>,
    commands: StreamSubscriber<ArmCommands>,
    states: StreamSubscriber<ArmStates>,
    wizard: StreamSubscriber<CalibrationStatus>,
    operator: StreamSubscriber<OperatorStatus>,
    frame_seq: SequenceTracker,
    pose_seq: SequenceTracker,
    command_seq: SequenceTracker,
    applied_seq: SequenceTracker,
    arm_counts_last: Option<CommandCounts>,
    superseding: Superseding,
    trips: VecDeque<(Instant, u64, Trip)>,
    /// Counters.
    pub counts: Counts,
    /// The latest command (alpha, clutch, gripper, tracking, calibration).
    pub last_command: Option<ArmCommands>,
    /// The latest arm state.
    pub last_state: Option<ArmStates>,
    /// The latest calibration wizard state.
    pub last_wizard: Option<CalibrationStatus>,
    /// The latest scripted operator status.
    pub last_operator: Option<OperatorStatus>,
    /// The target and end-effector paths, when kept.
    pub paths: Option<Paths>,
}

/// Commands the arm took, one way or another (applied, held or refused).
fn taken(c: CommandCounts) -> u64 {
    c.applied + c.held + c.rejected
}

fn add_counts(a: CommandCounts, b: CommandCounts) -> CommandCounts {
    CommandCounts {
        applied: a.applied + b.applied,
        held: a.held + b.held,
        rejected: a.rejected + b.rejected,
    }
}

/// Tells the commands an arm never took from those it took and replaced within one control
/// tick: each arm state names only the last command of its tick, so a gap in the commands the
/// states name is a loss only where the arm's counters did not take as many.
#[derive(Debug, Default)]
struct Superseding {
    /// Commands taken since the last state that named a new command.
    taken: u64,
}

impl Superseding {
    /// One arm state: `taken` commands since the previous state, and where it names a newer
    /// command than the last, how many it skipped over (`None`: the same command as before).
    /// Returns (dropped, superseded).
    fn observe(&mut self, taken: u64, skipped: Option<u64>) -> (u64, u64) {
        self.taken += taken;
        let Some(skipped) = skipped else {
            return (0, 0);
        };
        // the named command is one of those taken; the others were replaced within its tick
        let superseded = skipped.min(self.taken.saturating_sub(1));
        self.taken = 0;
        (skipped - superseded, superseded)
    }
}

impl Monitor {
    /// Subscribes to every stream.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        Ok(Self {
            frames: FrameSubscriber::with_buffer(node, 4)?,
            robot_frames: FrameSubscriber::on(node, transport::services::ROBOT_TRIPOD_FRAMES, 4)?,
            hands: StreamSubscriber::with_buffer(node, 64)?,
            commands: StreamSubscriber::with_buffer(node, 64)?,
            states: StreamSubscriber::with_buffer(node, 64)?,
            wizard: StreamSubscriber::new(node)?,
            operator: StreamSubscriber::new(node)?,
            frame_seq: SequenceTracker::new(),
            pose_seq: SequenceTracker::new(),
            command_seq: SequenceTracker::new(),
            applied_seq: SequenceTracker::new(),
            arm_counts_last: None,
            superseding: Superseding::default(),
            trips: VecDeque::new(),
            counts: Counts::default(),
            last_command: None,
            last_state: None,
            last_wizard: None,
            last_operator: None,
            paths: None,
        })
    }

    /// Starts (or stops) keeping the target and end-effector paths, from now on.
    pub fn keep_paths(&mut self, on: bool) {
        self.paths = on.then(Paths::default);
    }

    /// Forgets the counters and latency records (after a warm-up).
    pub fn reset(&mut self) {
        self.counts = Counts::default();
        self.trips.clear();
        self.superseding = Superseding::default();
        self.arm_counts_last = self.last_state.map(|s| s.counts);
    }

    /// Reads everything waiting.
    pub fn poll(&mut self) {
        while let Ok(Some(_)) = self.robot_frames.next() {
            self.counts.robot_frames += 1;
        }
        while let Ok(Some(f)) = self.frames.next() {
            self.counts.frames += 1;
            if matches!(
                self.frame_seq.observe(f.header().frame_id()),
                Progress::First | Progress::NewEpoch
            ) {
                self.counts.camera_epochs += 1;
            }
        }
        while let Some(h) = next_valid(&self.hands) {
            self.counts.poses += 1;
            self.counts.pose_dropped += self.pose_seq.observe(h.header.frame()).skipped();
        }
        while let Some(c) = next_valid(&self.commands) {
            if let Some(paths) = &mut self.paths {
                let a = c.arms[0];
                if c.header.frame().is_frame() && a.mode() == Ok(shared_types::command::CommandMode::Track) {
                    paths.target.push((c.header.capture_time_ns, a.target_pos_m));
                }
            }
            if c.header.frame().is_frame() {
                self.counts.commands += 1;
                self.counts.correspondence_dropped += self.command_seq.observe(c.header.frame()).skipped();
            }
            self.last_command = Some(c);
        }
        while let Some(s) = next_valid(&self.states) {
            self.counts.states += 1;
            if let Some(paths) = &mut self.paths {
                let seen = stage_runtime::time::monotonic_ns() as i128 - s.controller_time_ns as i128;
                paths.clock_offset_ns = Some(paths.clock_offset_ns.map_or(seen, |o| o.min(seen)));
                paths.ee.push((s.controller_time_ns, s.arms[0].ee_pos_m));
            }
            // The arm's counters restart with the arm: add what is new.
            let delta = match self.arm_counts_last {
                Some(last)
                    if s.counts.applied >= last.applied
                        && s.counts.held >= last.held
                        && s.counts.rejected >= last.rejected =>
                {
                    CommandCounts {
                        applied: s.counts.applied - last.applied,
                        held: s.counts.held - last.held,
                        rejected: s.counts.rejected - last.rejected,
                    }
                }
                Some(_) => s.counts,
                None => CommandCounts::default(),
            };
            let h = s.header;
            let progress = self.applied_seq.observe(h.frame());
            let (dropped, superseded) = self
                .superseding
                .observe(taken(delta), progress.is_new().then(|| progress.skipped()));
            self.counts.arm_dropped += dropped;
            self.counts.arm_superseded += superseded;
            if progress.is_new() {
                if let Some(trip) = Trip::from_header(&h) {
                    self.counts.trips += 1;
                    self.trips.push_back((Instant::now(), self.counts.trips, trip));
                }
            }
            self.counts.arm = add_counts(self.counts.arm, delta);
            self.arm_counts_last = Some(s.counts);
            self.last_state = Some(s);
        }
        if let Ok(Some(w)) = self.wizard.latest() {
            self.last_wizard = Some(w);
        }
        if let Ok(Some(o)) = self.operator.latest() {
            self.last_operator = Some(o);
        }
        let cutoff = Instant::now().checked_sub(TRIP_WINDOW);
        while self
            .trips
            .front()
            .is_some_and(|(t, _, _)| cutoff.is_some_and(|c| *t < c))
        {
            self.trips.pop_front();
        }
    }

    /// The trips recorded after trip number `after` (within the window), oldest first.
    pub fn trips_since(&self, after: u64) -> Vec<Trip> {
        self.trips
            .iter()
            .filter(|(_, n, _)| *n > after)
            .map(|(_, _, t)| *t)
            .collect()
    }

    /// Every trip in the window.
    pub fn trips(&self) -> Vec<Trip> {
        self.trips_since(0)
    }
}

fn next_valid<T: transport::Stream>(sub: &StreamSubscriber<T>) -> Option<T> {
    loop {
        match sub.next() {
            Ok(m) => return m,
            Err(e) if e.is_rejection() => continue,
            Err(_) => return None,
        }
    }
}

/// Percentiles of one field of the trips.
pub fn percentiles(trips: &[Trip], f: impl Fn(&Trip) -> f64) -> Option<Percentiles> {
    Percentiles::of(&trips.iter().map(f).collect::<Vec<_>>())
}

#[cfg(test)]
mod tests {
    use super::Superseding;

    #[test]
    fn a_command_replaced_within_its_tick_is_superseded_not_dropped() {
        let mut s = Superseding::default();
        // frame 1 named, one taken
        assert_eq!(s.observe(1, Some(0)), (0, 0));
        // ticks with no new command
        assert_eq!(s.observe(0, None), (0, 0));
        // frames 2 and 3 both taken in one tick: the state names 3, skipping 2
        assert_eq!(s.observe(2, Some(1)), (0, 1));
    }

    #[test]
    fn a_command_the_arm_never_took_is_dropped() {
        let mut s = Superseding::default();
        assert_eq!(s.observe(1, Some(0)), (0, 0));
        // frame 3 named, 2 never arrived: one taken, one skipped over
        assert_eq!(s.observe(1, Some(1)), (1, 0));
        // 5 named after 4 was taken in the tick before with no state naming it (the arm's
        // counters say two), and 6..8 never arrived: 4 superseded, 3 dropped
        assert_eq!(s.observe(1, None), (0, 0));
        assert_eq!(s.observe(1, Some(4)), (3, 1));
    }
}
