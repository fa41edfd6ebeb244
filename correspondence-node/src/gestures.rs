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
        if self.on && value > self.off_above {
            self.on = false;
        } else if !self.on && value < self.on_below {
            self.on = true;
        }
        self.on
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
}
