//! The operator's gestures, read from hand keypoints: pinches (thumb tip to a finger tip, in
//! the image, normalised by the hand's size so they work at any distance) and the left hand's
//! height, each with hysteresis so noise never toggles them.

use shared_types::hands::HandPose;

pub use shared_types::hands::kp;

/// The image distance between two keypoints divided by the hand's size (wrist to middle MCP),
/// `None` for an absent or degenerate hand.
pub fn pinch_ratio(hand: &HandPose, a: usize, b: usize) -> Option<f64> {
    hand.pinch(a, b)
}

/// A two-state switch with hysteresis: it turns on when the value goes below `on_below` and
/// off only when it rises above `off_above`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hysteresis {
    /// Turns on below this.
    pub on_below: f64,
    /// Turns off above this.
    pub off_above: f64,
    /// Current state.
    pub on: bool,
}

impl Hysteresis {
    /// Off, with the given thresholds (`on_below` <= `off_above`).
    pub fn new(on_below: f64, off_above: f64) -> Self {
        Self {
            on_below,
            off_above: off_above.max(on_below),
            on: false,
        }
    }

    /// Feeds a value; returns the state.
    pub fn update(&mut self, value: f64) -> bool {
        self.on = self.wants(value);
        self.on
    }

    /// The state `value` would move it to, without moving it.
    fn wants(&self, value: f64) -> bool {
        if self.on {
            value.is_nan() || value <= self.off_above // NaN changes nothing
        } else {
            value < self.on_below
        }
    }
}

/// A [`Hysteresis`] that changes state only once its readings have stayed past the threshold
/// for a confirmation time: a keypoint flicker of a frame or two (a tracker crop oscillating on
/// a still hand reads a held pinch as open every third frame) is not a gesture. The times to
/// turn on and to turn off may differ: the clutch holds the arm at the first pinched frame and
/// lets it go only once the hand has stayed open.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfirmedSwitch {
    hysteresis: Hysteresis,
    /// How long the readings must want on, then off, before the switch follows, seconds.
    confirm_s: [f64; 2],
    /// When the readings started to want the other state.
    pending_since: Option<f64>,
}

impl ConfirmedSwitch {
    /// Off, with the thresholds of [`Hysteresis::new`] and one confirmation time, seconds.
    pub fn new(on_below: f64, off_above: f64, confirm_s: f64) -> Self {
        Self::asymmetric(on_below, off_above, confirm_s, confirm_s)
    }

    /// Off, with the thresholds of [`Hysteresis::new`] and the confirmation times to turn on
    /// and to turn off, seconds.
    pub fn asymmetric(on_below: f64, off_above: f64, turn_on_s: f64, turn_off_s: f64) -> Self {
        Self {
            hysteresis: Hysteresis::new(on_below, off_above),
            confirm_s: [turn_on_s.max(0.0), turn_off_s.max(0.0)],
            pending_since: None,
        }
    }

    /// The state.
    pub fn on(&self) -> bool {
        self.hysteresis.on
    }

    /// Feeds the reading at `t` (seconds); returns the state. An infinite reading wants off.
    pub fn update(&mut self, value: f64, t: f64) -> bool {
        if self.hysteresis.wants(value) == self.hysteresis.on {
            self.pending_since = None;
        } else {
            let since = *self.pending_since.get_or_insert(t);
            if t - since >= self.confirm_s[usize::from(self.hysteresis.on)] {
                self.hysteresis.update(value);
                self.pending_since = None;
            }
        }
        self.hysteresis.on
    }

    /// Forgets readings not yet confirmed (after a gap in them, the next one starts afresh).
    pub fn forget_pending(&mut self) {
        self.pending_since = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis_ignores_noise_between_its_thresholds() {
        let mut h = Hysteresis::new(0.3, 0.5);
        assert!(!h.update(0.4));
        assert!(h.update(0.29));
        assert!(h.update(0.45), "stays on inside the band");
        assert!(!h.update(0.51));
        assert!(!h.update(0.35), "stays off inside the band");
    }

    #[test]
    fn a_confirmed_switch_ignores_a_flicker_shorter_than_its_confirmation_time() {
        // The thumb-index ratios the pose node gave on a still pinch at 30 Hz (a CI run's
        // recording, where the unconfirmed gripper opened and dropped the peg).
        let flicker = [
            0.27, 0.61, 0.36, 0.34, 0.78, 0.75, 0.26, 0.49, 0.72, 0.69, 0.32, 0.61, 0.85, 0.25,
        ];
        let mut s = ConfirmedSwitch::new(0.35, 0.55, 0.09);
        let mut t = 0.0;
        let mut feed = |s: &mut ConfirmedSwitch, v: f64| {
            t += 1.0 / 30.0;
            s.update(v, t)
        };
        assert!(!feed(&mut s, 0.2), "one pinched frame is not yet a pinch");
        assert!(!feed(&mut s, 0.2) && !feed(&mut s, 0.2));
        assert!(feed(&mut s, 0.2), "pinched for 0.1 s closes");
        for v in flicker {
            assert!(feed(&mut s, v), "{v} opened it");
        }
        for _ in 0..3 {
            assert!(feed(&mut s, 0.9));
        }
        assert!(!feed(&mut s, 0.9), "open for 0.1 s opens");
    }

    #[test]
    fn the_clutch_holds_at_the_first_pinched_frame_and_lets_go_only_once_the_hand_stays_open() {
        // Left thumb-pinky ratios the pose node gave while the scripted operator held the
        // clutch (a pick-and-place demo's recording): single frames above 0.55 released an
        // unconfirmed clutch, 78 engagements for 36 clutches.
        let held = [
            0.2, 0.49, 0.45, 0.7, 0.02, 0.28, 0.52, 0.64, 0.05, 0.09, 0.47, 0.48, 0.64, 0.44, 0.16, 0.61,
            0.1, 0.16,
        ];
        let mut s = ConfirmedSwitch::asymmetric(0.35, 0.55, 0.0, 0.09);
        let mut t = 0.0;
        let mut feed = |s: &mut ConfirmedSwitch, v: f64| {
            t += 1.0 / 30.0;
            s.update(v, t)
        };
        assert!(!feed(&mut s, 0.74), "open");
        assert!(feed(&mut s, 0.3), "one pinched frame holds the arm");
        for v in held {
            assert!(feed(&mut s, v), "{v} let go");
        }
        for _ in 0..3 {
            assert!(feed(&mut s, f64::INFINITY), "a hand lost for a frame or two");
        }
        assert!(!feed(&mut s, f64::INFINITY), "lost or open for 0.1 s lets go");
        assert!(!feed(&mut s, 0.5), "stays off inside the band");
    }

    #[test]
    fn a_confirmed_switch_starts_afresh_after_a_gap() {
        let mut s = ConfirmedSwitch::new(0.35, 0.55, 0.09);
        assert!(!s.update(0.2, 0.0));
        s.forget_pending();
        assert!(
            !s.update(0.2, 1.0),
            "a reading after a gap is the first of a new run"
        );
        assert!(s.update(0.2, 1.1));
        let mut now = ConfirmedSwitch::new(0.35, 0.55, 0.0);
        assert!(now.update(0.2, 0.0), "no confirmation time: at once");
    }
}
