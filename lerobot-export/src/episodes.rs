//! Which parts of a recording become dataset episodes, and whether a camera's H.264 frames can
//! go into the dataset's video as they are. Pure data, no I/O.
//!
//! A recording with episode marks ([`recording::topics::EPISODE`]) gives one dataset episode
//! per kept one (its last mark decides: a kept take discarded later is out), over its own time
//! range and with its own task text. A recording without marks is one episode, from the first
//! to the last Track command, with the export's task.

use serde_json::Value;

/// An episode as its marks in the recording say.
#[derive(Debug, Clone, PartialEq)]
pub struct Marked {
    /// Its number in the recording.
    pub index: u64,
    /// Its task text.
    pub task: String,
    /// Start, capture clock, ns.
    pub start_ns: u64,
    /// End, ns (`None`: the recorder died while it was open).
    pub end_ns: Option<u64>,
    /// Its last mark's outcome: "recording", "kept" or "discarded".
    pub outcome: String,
}

/// The episodes of a recording from its marks (in order; `Err` names a malformed mark).
pub fn from_marks(marks: &[(u64, Value)]) -> Result<Vec<Marked>, String> {
    let mut out: Vec<Marked> = Vec::new();
    for (t, v) in marks {
        let index = v["episode"]
            .as_u64()
            .ok_or_else(|| format!("an episode mark at {t} ns has no episode number"))?;
        let outcome = v["outcome"].as_str().unwrap_or("recording").to_owned();
        let task = v["task"].as_str().unwrap_or_default().to_owned();
        let start_ns = v["start_ns"].as_u64().unwrap_or(*t);
        let end_ns = v["end_ns"].as_u64();
        match out.iter_mut().find(|e| e.index == index) {
            Some(e) => {
                e.outcome = outcome;
                e.end_ns = end_ns.or(e.end_ns);
                if !task.is_empty() {
                    e.task = task;
                }
            }
            None => out.push(Marked {
                index,
                task,
                start_ns,
                end_ns,
                outcome,
            }),
        }
    }
    out.sort_by_key(|e| e.index);
    Ok(out)
}

/// The kept episodes, as (start, end, task).
pub fn kept(episodes: &[Marked]) -> Vec<(u64, u64, String)> {
    episodes
        .iter()
        .filter(|e| e.outcome == "kept")
        .filter_map(|e| e.end_ns.map(|end| (e.start_ns, end, e.task.clone())))
        .filter(|(s, e, _)| e > s)
        .collect()
}

/// One recorded frame of a camera: when, and whether it is decodable alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameMeta {
    /// Capture time, ns.
    pub t_ns: u64,
    /// A keyframe (or not H.264).
    pub keyframe: bool,
}

/// Whether a camera's recorded frames can stand in for the samples at `times` (1/`fps`
/// apart) as they are: the frame nearest the first sample is a keyframe and each sample has
/// its own frame, in order, within half a period. The first frame's index, if so.
pub fn aligned(frames: &[FrameMeta], times: &[u64], fps: u32) -> Option<usize> {
    let half = 0.5e9 / f64::from(fps);
    let first = *times.first()?;
    let j0 = frames.partition_point(|f| f.t_ns < first);
    // the nearer of the frames either side of the first sample
    let j0 = match (j0.checked_sub(1), frames.get(j0)) {
        (Some(before), Some(after)) if first - frames[before].t_ns < after.t_ns - first => before,
        (Some(before), None) => before,
        _ => j0,
    };
    if !frames.get(j0)?.keyframe {
        return None;
    }
    let period = 2.0 * half;
    let fits = times.iter().enumerate().all(|(k, &t)| {
        let Some(f) = frames.get(j0 + k) else {
            return false;
        };
        // near its sample, and one camera period after the previous frame (a camera at
        // another rate would have frames skipped or doubled)
        let gap_fits = k == 0 || {
            let gap = (f.t_ns - frames[j0 + k - 1].t_ns) as f64;
            gap > 0.6 * period && gap < 1.4 * period
        };
        gap_fits && (f.t_ns as f64 - t as f64).abs() <= half
    });
    fits.then_some(j0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_last_mark_decides_and_open_or_discarded_takes_are_out() {
        let marks = vec![
            (
                10,
                json!({"event": "start", "episode": 0, "task": "pick", "start_ns": 10, "outcome": "recording"}),
            ),
            (
                20,
                json!({"event": "stop", "episode": 0, "task": "pick", "start_ns": 10, "end_ns": 20, "outcome": "kept"}),
            ),
            (
                30,
                json!({"event": "start", "episode": 1, "task": "place", "start_ns": 30, "outcome": "recording"}),
            ),
            (
                40,
                json!({"event": "discard", "episode": 1, "task": "place", "start_ns": 30, "end_ns": 40, "outcome": "discarded"}),
            ),
            (
                50,
                json!({"event": "start", "episode": 2, "task": "place", "start_ns": 50, "outcome": "recording"}),
            ),
            (
                60,
                json!({"event": "stop", "episode": 2, "task": "place", "start_ns": 50, "end_ns": 60, "outcome": "kept"}),
            ),
            (
                70,
                json!({"event": "discard", "episode": 2, "task": "place", "start_ns": 50, "end_ns": 60, "outcome": "discarded"}),
            ),
            (
                80,
                json!({"event": "start", "episode": 3, "task": "stack", "start_ns": 80, "outcome": "recording"}),
            ),
        ];
        let eps = from_marks(&marks).unwrap();
        assert_eq!(eps.len(), 4);
        assert_eq!(kept(&eps), vec![(10, 20, "pick".to_owned())]);
        assert!(from_marks(&[(1, json!({"event": "start"}))]).is_err());
    }

    #[test]
    fn frames_pass_through_only_when_each_sample_has_its_own_from_a_keyframe() {
        let period = 33_333_333u64;
        let frames: Vec<FrameMeta> = (0..30)
            .map(|i| FrameMeta {
                t_ns: 1_000_000 + i * period + (i % 3) * 2_000_000,
                keyframe: i % 10 == 0,
            })
            .collect();
        let times = |start: u64, n: u64| (0..n).map(|k| start + k * period).collect::<Vec<u64>>();
        assert_eq!(aligned(&frames, &times(1_000_000, 20), 30), Some(0));
        assert_eq!(
            aligned(&frames, &times(1_000_000 + 10 * period + 5_000_000, 15), 30),
            Some(10)
        );
        // not from a keyframe
        assert_eq!(aligned(&frames, &times(1_000_000 + 3 * period, 5), 30), None);
        // more samples than frames
        assert_eq!(aligned(&frames, &times(1_000_000, 40), 30), None);
        // a 15 Hz dataset of a 30 Hz camera: frames would be skipped
        let slow: Vec<u64> = (0..10).map(|k| 1_000_000 + k * 2 * period).collect();
        assert_eq!(aligned(&frames, &slow, 15), None);
    }
}
