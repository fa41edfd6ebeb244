//! Whether the arm is there to be driven: its state stream, watched. An arm that went silent
//! (its bridge died or stalled) or restarted (its controller clock went back) must not be
//! sent the motion the hands made meanwhile: the node holds while it is silent, and every
//! origin is reset from where the arm really is once it speaks again.

/// What a state (or its absence) says about the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmNews {
    /// It goes on as before.
    Steady,
    /// It is back after a silence or a restart: continue from where it is.
    Back,
}

/// The arm's state stream as the correspondence sees it. Times are the node's, in seconds.
#[derive(Debug, Clone)]
pub struct ArmWatch {
    silent_after_s: f64,
    /// When the last state came and its controller clock.
    last: Option<(f64, u64)>,
}

impl ArmWatch {
    /// No arm seen yet; silent once no state has come for `silent_after_s`.
    pub fn new(silent_after_s: f64) -> Self {
        Self {
            silent_after_s,
            last: None,
        }
    }

    /// A state with controller time `controller_ns` came at `t`.
    pub fn observe(&mut self, controller_ns: u64, t: f64) -> ArmNews {
        let back = self
            .last
            .is_some_and(|(at, ns)| controller_ns < ns || t - at > self.silent_after_s);
        self.last = Some((t, controller_ns));
        if back {
            ArmNews::Back
        } else {
            ArmNews::Steady
        }
    }

    /// Whether an arm that was seen has said nothing for longer than `silent_after_s` at `t`
    /// (an arm never seen is not silent: the node waits for it as it starts).
    pub fn silent(&self, t: f64) -> bool {
        self.last.is_some_and(|(at, _)| t - at > self.silent_after_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_arm_that_stops_talking_is_silent_and_is_back_when_it_talks_again() {
        let mut w = ArmWatch::new(0.3);
        assert!(!w.silent(10.0), "never seen: waited for, not silent");
        for i in 0..10 {
            assert_eq!(w.observe(i * 10_000_000, i as f64 * 0.01), ArmNews::Steady);
        }
        assert!(!w.silent(0.35), "0.26 s since the last state");
        assert!(w.silent(0.40));
        // the same arm, after a stall: back, with its clock going on
        assert_eq!(w.observe(100_000_000, 0.9), ArmNews::Back);
        assert!(!w.silent(0.95));
    }

    #[test]
    fn a_restarted_arm_is_back_even_without_a_silence() {
        let mut w = ArmWatch::new(0.3);
        assert_eq!(w.observe(5_000_000_000, 0.0), ArmNews::Steady);
        assert_eq!(w.observe(10_000_000, 0.1), ArmNews::Back, "its clock went back");
        assert_eq!(w.observe(20_000_000, 0.11), ArmNews::Steady);
    }
}
