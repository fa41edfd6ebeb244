//! Whether the pose node keeps up with its camera, which decides what it does with frames that
//! arrived while it was busy: while it keeps up, a backlog left by one slow frame is posed in
//! order (it drains within a few frames and nothing is lost); when it cannot keep up (a busy
//! machine, a camera faster than the models), waiting frames only grow older, so the newest is
//! taken and the others skipped, as a latest-wins node would.

use shared_types::message::FrameId;
use std::collections::VecDeque;
use std::time::Duration;

/// The share of the camera's period the node may take per frame and still be said to keep up:
/// the rest of each period drains a backlog.
pub const KEEP_UP_SHARE: f64 = 0.9;

/// Frames the pace is taken over: a second at 30 Hz. The busy time is their median, not a
/// mean: the stall that leaves a backlog must not itself make the node look too slow to drain it.
pub const WINDOW: usize = 32;

/// The time the last frames took, and when the camera captured them.
#[derive(Debug, Clone, Default)]
pub struct Pace {
    busy_s: VecDeque<f64>,
    /// (frame id, capture time) of the last frames posed, of one camera session
    captured: VecDeque<(FrameId, u64)>,
}

impl Pace {
    /// A pace that has seen nothing (it keeps up until measured otherwise).
    pub fn new() -> Self {
        Self::default()
    }

    /// One frame posed: its id, capture time and how long it took.
    pub fn posed(&mut self, id: FrameId, capture_ns: u64, busy: Duration) {
        push(&mut self.busy_s, busy.as_secs_f64());
        let same_session = self.captured.back().is_none_or(|(last, last_ns)| {
            last.epoch == id.epoch && id.sequence > last.sequence && capture_ns >= *last_ns
        });
        if !same_session {
            self.captured.clear();
        }
        push(&mut self.captured, (id, capture_ns));
    }

    /// Whether the node poses a frame (the median of the last [`WINDOW`]) in at most
    /// [`KEEP_UP_SHARE`] of the camera's period (its mean over them: a camera that delivers
    /// in bursts has the period of its rate); true until half a window is measured (the
    /// first frames, slow while the models warm up, say nothing of the pace to come).
    pub fn keeps_up(&self) -> bool {
        if self.busy_s.len() < WINDOW / 2 {
            return true;
        }
        match (self.busy_median_s(), self.period_s()) {
            (Some(busy), Some(period)) => busy <= KEEP_UP_SHARE * period,
            _ => true,
        }
    }

    /// The median busy time and the camera's period, ms, for the log.
    pub fn busy_and_period_ms(&self) -> (Option<f64>, Option<f64>) {
        (
            self.busy_median_s().map(|s| s * 1e3),
            self.period_s().map(|s| s * 1e3),
        )
    }

    fn busy_median_s(&self) -> Option<f64> {
        if self.busy_s.is_empty() {
            return None;
        }
        let mut v: Vec<f64> = self.busy_s.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// The mean period over the window; frames skipped in between still count as periods.
    fn period_s(&self) -> Option<f64> {
        let ((first, t0), (last, t1)) = (self.captured.front()?, self.captured.back()?);
        let frames = last.sequence.checked_sub(first.sequence).filter(|&n| n > 0)?;
        Some((t1 - t0) as f64 * 1e-9 / frames as f64)
    }
}

fn push<T>(window: &mut VecDeque<T>, value: T) {
    if window.len() == WINDOW {
        window.pop_front();
    }
    window.push_back(value);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(sequence: u64) -> FrameId {
        FrameId { epoch: 1, sequence }
    }

    /// Frames of a `period_ms` camera, each taking `busy_ms`, from sequence `from`.
    fn feed(pace: &mut Pace, from: u64, n: u64, period_ms: f64, busy_ms: f64) {
        for s in from..from + n {
            let t = (s as f64 * period_ms * 1e6) as u64;
            pace.posed(id(s), t, Duration::from_secs_f64(busy_ms / 1e3));
        }
    }

    #[test]
    fn a_node_faster_than_its_camera_keeps_up_and_one_slow_frame_does_not_change_that() {
        let mut pace = Pace::new();
        assert!(pace.keeps_up());
        // 60 Hz, 8 ms per frame
        feed(&mut pace, 1, 30, 1e3 / 60.0, 8.0);
        assert!(pace.keeps_up());
        // one detection frame stalled for 45 ms
        pace.posed(
            id(31),
            (31.0 * 1e3 / 60.0 * 1e6) as u64,
            Duration::from_millis(45),
        );
        assert!(pace.keeps_up(), "{:?}", pace.busy_and_period_ms());
        let (busy, period) = pace.busy_and_period_ms();
        assert!((period.unwrap() - 16.67).abs() < 0.1, "{period:?}");
        assert!(busy.unwrap() < 15.0, "{busy:?}");
    }

    #[test]
    fn a_node_slower_than_its_camera_does_not_keep_up_and_skipped_frames_still_count_as_periods() {
        let mut pace = Pace::new();
        // 60 Hz, 20 ms per frame: every other frame or so is skipped
        for k in 0..40u64 {
            let s = 1 + k * 2;
            pace.posed(
                id(s),
                (s as f64 * 1e3 / 60.0 * 1e6) as u64,
                Duration::from_millis(20),
            );
        }
        assert!(!pace.keeps_up());
        let (_, period) = pace.busy_and_period_ms();
        assert!((period.unwrap() - 16.67).abs() < 0.1, "{period:?}");
        // the machine frees up: it keeps up again once most of the window is fast
        feed(&mut pace, 100, WINDOW as u64 / 2 - 1, 1e3 / 60.0, 6.0);
        assert!(!pace.keeps_up());
        feed(&mut pace, 200, 2, 1e3 / 60.0, 6.0);
        assert!(pace.keeps_up(), "{:?}", pace.busy_and_period_ms());
    }

    #[test]
    fn the_slow_first_frames_of_a_warming_up_node_are_no_verdict() {
        let mut pace = Pace::new();
        // the first detection frames take 40 ms at 60 Hz
        feed(&mut pace, 1, WINDOW as u64 / 2 - 1, 1e3 / 60.0, 40.0);
        assert!(pace.keeps_up());
        feed(&mut pace, WINDOW as u64 / 2, 1, 1e3 / 60.0, 40.0);
        assert!(!pace.keeps_up(), "a window's half of slow frames is a verdict");
    }

    #[test]
    fn a_camera_that_delivers_in_bursts_has_the_period_of_its_rate() {
        let mut pace = Pace::new();
        // bursts of three frames 0.3 ms apart every 100 ms (30 Hz on average), 8 ms each
        for burst in 0..12u64 {
            for i in 0..3 {
                let t = burst * 100_000_000 + i * 300_000;
                pace.posed(id(1 + burst * 3 + i), t, Duration::from_millis(8));
            }
        }
        let (_, period) = pace.busy_and_period_ms();
        // (over a window that starts and ends mid-burst: within a burst's share of it)
        assert!((period.unwrap() - 33.3).abs() < 2.0, "{period:?}");
        assert!(pace.keeps_up());
    }

    #[test]
    fn a_new_camera_session_is_measured_afresh() {
        let mut pace = Pace::new();
        feed(&mut pace, 1, 10, 1e3 / 30.0, 5.0);
        // a restarted camera: sequence from 1 again, its clock where it is
        let restarted = |sequence| FrameId { epoch: 2, sequence };
        pace.posed(restarted(1), 10, Duration::from_millis(5));
        assert_eq!(pace.busy_and_period_ms().1, None);
        assert!(pace.keeps_up());
        pace.posed(restarted(2), 10 + 16_666_667, Duration::from_millis(5));
        let (_, period) = pace.busy_and_period_ms();
        assert!((period.unwrap() - 16.67).abs() < 0.1, "{period:?}");
    }
}
