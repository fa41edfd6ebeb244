//! Whether the arm is there to be driven: its state stream, watched. An arm that went silent
//! (its bridge died or stalled) or restarted (a new bridge run, or its controller clock went
//! back) must not be sent the motion the hands made meanwhile: the node holds while it is
//! silent, and every origin is reset from where the arm really is once it speaks again. The
//! commands name the bridge run they were computed from ([`ArmWatch::session`]), so a
//! restarted bridge holds on those computed before the node saw it.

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
    /// The bridge run of the last state (0: it did not say).
    session: u32,
}

impl ArmWatch {
    /// No arm seen yet; silent once no state has come for `silent_after_s`.
    pub fn new(silent_after_s: f64) -> Self {
        Self {
            silent_after_s,
            last: None,
            session: 0,
        }
    }

    /// A state from bridge run `session` with controller time `controller_ns` came at `t`.
    pub fn observe(&mut self, controller_ns: u64, session: u32, t: f64) -> ArmNews {
        let restarted = session != 0 && self.session != 0 && session != self.session;
        let back = self
            .last
            .is_some_and(|(at, ns)| restarted || controller_ns < ns || t - at > self.silent_after_s);
        self.last = Some((t, controller_ns));
        if session != 0 {
            self.session = session;
        }
        if back {
            ArmNews::Back
        } else {
            ArmNews::Steady
        }
    }

    /// The bridge run the node's commands are computed from: the last state's (0 before any).
    pub fn session(&self) -> u32 {
        self.session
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
            assert_eq!(w.observe(i * 10_000_000, 7, i as f64 * 0.01), ArmNews::Steady);
        }
        assert!(!w.silent(0.35), "0.26 s since the last state");
        assert!(w.silent(0.40));
        // the same arm, after a stall: back, with its clock going on
        assert_eq!(w.observe(100_000_000, 7, 0.9), ArmNews::Back);
        assert!(!w.silent(0.95));
    }

    #[test]
    fn a_restarted_arm_is_back_even_without_a_silence() {
        let mut w = ArmWatch::new(0.3);
        assert_eq!(w.observe(5_000_000_000, 7, 0.0), ArmNews::Steady);
        assert_eq!(
            w.observe(10_000_000, 7, 0.1),
            ArmNews::Back,
            "its clock went back"
        );
        assert_eq!(w.observe(20_000_000, 7, 0.11), ArmNews::Steady);
    }

    /// A bridge restarted in less than the silence, whose clock is already past the old one's
    /// (a real arm's controller clock does not start again): its new run number says it.
    #[test]
    fn a_new_bridge_run_is_back_and_the_commands_follow_it() {
        let mut w = ArmWatch::new(0.3);
        assert_eq!(w.session(), 0, "no bridge seen: commands for any");
        assert_eq!(w.observe(1_000_000, 7, 0.0), ArmNews::Steady);
        assert_eq!(w.session(), 7);
        assert_eq!(w.observe(2_000_000_000, 9, 0.05), ArmNews::Back, "another run");
        assert_eq!(w.session(), 9);
        assert_eq!(w.observe(2_010_000_000, 9, 0.06), ArmNews::Steady);
        // a producer that does not say which run it is changes nothing
        assert_eq!(w.observe(2_020_000_000, 0, 0.07), ArmNews::Steady);
        assert_eq!(w.session(), 9);
    }
}
