//! What an episode is made of, resampled to the dataset's rate: the arm's state and the
//! commanded action at each sample time (the latest message at or before it, on the capture
//! clock), and the span the episode covers (while the operator was driving the arm). Pure data,
//! no I/O: the exporter fills it from a recording and the tests drive it directly.

use std::collections::BTreeMap;

/// The arm's state at one instant (a `/robot/state` message, arm 0).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSample {
    /// Capture time of the frame it derives from, ns.
    pub t_ns: u64,
    /// Joint positions (the arm's joints, then the gripper's drive joint), rad.
    pub joints: Vec<f32>,
    /// End effector: x, y, z (m), qw, qx, qy, qz, in the arm's base frame.
    pub ee: [f64; 7],
    /// Gripper opening, 0 open .. 1 closed.
    pub gripper: f32,
}

/// The command at one instant (a `/teleop/state` message, arm 0).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSample {
    /// Capture time of the frame it derives from, ns.
    pub t_ns: u64,
    /// Whether the operator was driving the arm (a Track command), not holding it.
    pub track: bool,
    /// Target: x, y, z (m), qw, qx, qy, qz, in the arm's base frame.
    pub target: [f64; 7],
    /// Gripper command, 0 open .. 1 closed.
    pub gripper: f32,
}

/// Everything but the pictures of one recording, and when each camera's pictures were taken.
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    /// Arm states, by time.
    pub states: Vec<StateSample>,
    /// Commands, by time.
    pub actions: Vec<ActionSample>,
    /// Capture times of each camera's images, by time.
    pub images: BTreeMap<String, Vec<u64>>,
    /// The operator's right-hand grip aperture (thumb tip to index tip, in hand sizes: what
    /// the correspondence thresholds into the gripper command), by time, when the hand was seen.
    pub apertures: Vec<(u64, f32)>,
}

/// One sample of an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `observation.state`: joints, end-effector pose, gripper opening.
    pub state: Vec<f32>,
    /// `action`: target pose, then the operator's grip aperture (continuous).
    pub action: Vec<f32>,
    /// The gripper command the arm got (0 open, 1 closed).
    pub gripper_command: f32,
}

/// Why a recording makes no episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimelineError {
    /// No Track command: nobody drove the arm.
    #[error("no command drove the arm (every command was a hold): nothing to learn from")]
    NeverTracked,
    /// No arm state.
    #[error("no arm state was recorded (/robot/state)")]
    NoState,
    /// A camera has no image in the span.
    #[error("the {0} camera has no image while the arm was driven")]
    NoImage(String),
    /// The span is shorter than one sample.
    #[error("the arm was driven for {0:.3} s, less than one sample")]
    TooShort(f64),
}

/// Index of the latest of `times` (sorted) at or before `t`.
pub fn latest_at(times: &[u64], t: u64) -> Option<usize> {
    times.partition_point(|&x| x <= t).checked_sub(1)
}

impl Timeline {
    /// Sorts every series by time (messages of one topic arrive in order; this makes sure).
    pub fn sort(&mut self) {
        self.states.sort_by_key(|s| s.t_ns);
        self.actions.sort_by_key(|a| a.t_ns);
        self.apertures.sort_by_key(|a| a.0);
        for v in self.images.values_mut() {
            v.sort_unstable();
        }
    }

    /// The span of the episode: from the first Track command (once every camera has an image
    /// and the arm a state) to the last Track command.
    pub fn span(&self, cameras: &[String]) -> Result<(u64, u64), TimelineError> {
        let first_track = self
            .actions
            .iter()
            .find(|a| a.track)
            .ok_or(TimelineError::NeverTracked)?;
        let last_track = self
            .actions
            .iter()
            .rev()
            .find(|a| a.track)
            .ok_or(TimelineError::NeverTracked)?;
        let mut start = first_track.t_ns;
        start = start.max(self.states.first().ok_or(TimelineError::NoState)?.t_ns);
        for c in cameras {
            let first = self
                .images
                .get(c)
                .and_then(|v| v.first())
                .ok_or_else(|| TimelineError::NoImage(c.clone()))?;
            start = start.max(*first);
        }
        if last_track.t_ns <= start {
            return Err(TimelineError::TooShort(0.0));
        }
        Ok((start, last_track.t_ns))
    }

    /// The sample times of `span` at `fps`: start, start + 1/fps, ... up to the end.
    pub fn sample_times((start, end): (u64, u64), fps: u32) -> Vec<u64> {
        let step = 1e9 / f64::from(fps);
        let n = ((end - start) as f64 / step).floor() as u64 + 1;
        (0..n).map(|k| start + (k as f64 * step).round() as u64).collect()
    }

    /// The rows at `times`, quaternions kept in one hemisphere from row to row (q and -q are
    /// the same rotation; a sign flip would look like a jump to a learner). The aperture before
    /// the hand was first seen is its first value (0 when it never was).
    pub fn rows(&self, times: &[u64]) -> Vec<Row> {
        let st: Vec<u64> = self.states.iter().map(|s| s.t_ns).collect();
        let at: Vec<u64> = self.actions.iter().map(|a| a.t_ns).collect();
        let gt: Vec<u64> = self.apertures.iter().map(|a| a.0).collect();
        let mut prev_ee: Option<[f64; 4]> = None;
        let mut prev_target: Option<[f64; 4]> = None;
        times
            .iter()
            .map(|&t| {
                let s = &self.states[latest_at(&st, t).unwrap_or(0)];
                let a = &self.actions[latest_at(&at, t).unwrap_or(0)];
                let ee_q = same_hemisphere([s.ee[3], s.ee[4], s.ee[5], s.ee[6]], &mut prev_ee);
                let tq = same_hemisphere(
                    [a.target[3], a.target[4], a.target[5], a.target[6]],
                    &mut prev_target,
                );
                let mut state: Vec<f32> = s.joints.clone();
                state.extend(s.ee[..3].iter().map(|&v| v as f32));
                state.extend(ee_q.iter().map(|&v| v as f32));
                state.push(s.gripper);
                let mut action: Vec<f32> = a.target[..3].iter().map(|&v| v as f32).collect();
                action.extend(tq.iter().map(|&v| v as f32));
                let aperture = latest_at(&gt, t)
                    .or((!gt.is_empty()).then_some(0))
                    .map_or(0.0, |i| self.apertures[i].1);
                action.push(aperture);
                Row {
                    state,
                    action,
                    gripper_command: a.gripper,
                }
            })
            .collect()
    }
}

fn same_hemisphere(q: [f64; 4], prev: &mut Option<[f64; 4]>) -> [f64; 4] {
    let q = match prev {
        Some(p) if p.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>() < 0.0 => q.map(|v| -v),
        _ => q,
    };
    *prev = Some(q);
    q
}

/// Names of the state vector's entries for `joints` joints.
pub fn state_names(joints: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..joints)
        .map(|j| {
            if j + 1 == joints {
                "gripper_joint".to_owned()
            } else {
                format!("joint{}", j + 1)
            }
        })
        .collect();
    v.extend(
        [
            "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz", "gripper",
        ]
        .map(String::from),
    );
    v
}

/// Names of the action vector's entries.
pub fn action_names() -> Vec<String> {
    [
        "target_x",
        "target_y",
        "target_z",
        "target_qw",
        "target_qx",
        "target_qy",
        "target_qz",
        "gripper_aperture",
    ]
    .map(String::from)
    .to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn action(t: u64, track: bool, x: f64) -> ActionSample {
        ActionSample {
            t_ns: t,
            track,
            target: [x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            gripper: 0.0,
        }
    }

    fn state(t: u64, x: f64, qw: f64) -> StateSample {
        StateSample {
            t_ns: t,
            joints: vec![0.0; 8],
            ee: [x, 0.0, 0.0, qw, 0.0, 0.0, (1.0 - qw * qw).sqrt()],
            gripper: 0.0,
        }
    }

    #[test]
    fn the_span_runs_from_the_first_to_the_last_track_command_once_every_stream_has_begun() {
        let mut tl = Timeline {
            actions: vec![
                action(0, false, 0.0),
                action(100, true, 0.1),
                action(900, true, 0.2),
                action(950, false, 0.2),
            ],
            ..Default::default()
        };
        tl.states = vec![state(50, 0.0, 1.0)];
        tl.images.insert("operator".into(), vec![10, 200]);
        tl.images.insert("wrist".into(), vec![150]);
        let cams = vec!["operator".to_owned(), "wrist".to_owned()];
        assert_eq!(tl.span(&cams).unwrap(), (150, 900));
        tl.images.insert("tripod".into(), vec![]);
        assert_eq!(
            tl.span(&["tripod".to_owned()]),
            Err(TimelineError::NoImage("tripod".into()))
        );
        tl.actions.retain(|a| !a.track);
        assert_eq!(tl.span(&cams), Err(TimelineError::NeverTracked));
    }

    #[test]
    fn samples_are_one_period_apart_and_take_the_latest_message() {
        let times = Timeline::sample_times((1_000_000_000, 1_100_000_000), 30);
        assert_eq!(times.len(), 4); // 0, 33.3, 66.7, 100 ms
        assert_eq!(times[3], 1_100_000_000);
        assert_eq!(latest_at(&[10, 20, 30], 25), Some(1));
        assert_eq!(latest_at(&[10, 20, 30], 30), Some(2));
        assert_eq!(latest_at(&[10, 20, 30], 5), None);
    }

    #[test]
    fn quaternions_stay_in_one_hemisphere_from_row_to_row() {
        let mut tl = Timeline {
            actions: vec![action(0, true, 0.0)],
            ..Default::default()
        };
        let mut flipped = state(10, 0.0, 0.8);
        flipped.ee[3..].iter_mut().for_each(|v| *v = -*v);
        tl.states = vec![state(0, 0.0, 0.8), flipped];
        tl.apertures = vec![(5, 0.9)];
        let rows = tl.rows(&[0, 10]);
        let qw = |r: &Row| r.state[8 + 3];
        assert!(qw(&rows[0]) > 0.0 && qw(&rows[1]) > 0.0, "{rows:?}");
        assert_eq!(rows[0].state.len(), state_names(8).len());
        assert_eq!(rows[0].action.len(), action_names().len());
        // before the hand is first seen: its first aperture
        assert_eq!((rows[0].action[7], rows[1].action[7]), (0.9, 0.9));
    }
}
