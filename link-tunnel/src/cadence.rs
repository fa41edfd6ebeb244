//! When the tunnel does what: discovery (listing both machines' services, opening and closing
//! bridges) on a timer, forwarding on every wake-up and, for streams that do not notify, on a
//! slower sweep. Pure: the loop asks [`Cadence::due`] at each wake-up and sleeps at most
//! [`Cadence::until_next`].

use std::time::{Duration, Instant};

/// What is due at a wake-up. Forwarding is always due: a wake-up means something arrived (or a
/// timer that also wants it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Work {
    /// List the services on both machines and reconcile the bridges.
    pub discover: bool,
}

/// The tunnel's timers.
#[derive(Debug, Clone)]
pub struct Cadence {
    discover_every: Duration,
    sweep_every: Option<Duration>,
    next_discovery: Option<Instant>,
    next_sweep: Option<Instant>,
}

impl Cadence {
    /// Discovery every `discover_every` (the first at once); a forwarding sweep every
    /// `sweep_every` when given.
    pub fn new(discover_every: Duration, sweep_every: Option<Duration>) -> Self {
        Self {
            discover_every,
            sweep_every,
            next_discovery: None,
            next_sweep: None,
        }
    }

    /// What is due at `now`, and the timers moved past it. A late wake-up does not make
    /// discoveries pile up: the next one is a whole period after this one.
    pub fn due(&mut self, now: Instant) -> Work {
        let discover = self.next_discovery.is_none_or(|t| now >= t);
        if discover {
            self.next_discovery = Some(now + self.discover_every);
        }
        if let Some(every) = self.sweep_every {
            if self.next_sweep.is_none_or(|t| now >= t) {
                self.next_sweep = Some(now + every);
            }
        }
        Work { discover }
    }

    /// How long the loop may sleep at `now` before a timer is due (zero when one is).
    pub fn until_next(&self, now: Instant) -> Duration {
        [self.next_discovery, self.next_sweep]
            .into_iter()
            .flatten()
            .map(|t| t.saturating_duration_since(now))
            .min()
            .unwrap_or(Duration::ZERO)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn discovery_runs_at_once_then_only_on_its_timer_however_often_samples_wake() {
        let t0 = Instant::now();
        let mut c = Cadence::new(200 * MS, None);
        assert!(c.due(t0).discover);
        // 30 Hz commands and 100 Hz arm states wake the loop ~130 times a second
        let discoveries = (1..=1300)
            .map(|i| c.due(t0 + i * 770 * Duration::from_micros(10)))
            .filter(|w| w.discover)
            .count();
        // 10 s of wake-ups: 50 discoveries, not 1300
        assert_eq!(discoveries, 50);
    }

    #[test]
    fn the_sleep_ends_at_the_nearer_timer() {
        let t0 = Instant::now();
        let mut c = Cadence::new(200 * MS, Some(50 * MS));
        c.due(t0);
        assert_eq!(c.until_next(t0), 50 * MS);
        assert_eq!(c.until_next(t0 + 20 * MS), 30 * MS);
        c.due(t0 + 50 * MS);
        assert_eq!(c.until_next(t0 + 50 * MS), 50 * MS);
        assert_eq!(c.until_next(t0 + 190 * MS), Duration::ZERO);
        let mut quiet = Cadence::new(200 * MS, None);
        quiet.due(t0);
        assert_eq!(quiet.until_next(t0 + 150 * MS), 50 * MS);
    }

    #[test]
    fn a_late_wake_up_does_not_queue_discoveries() {
        let t0 = Instant::now();
        let mut c = Cadence::new(200 * MS, None);
        c.due(t0);
        assert!(c.due(t0 + 1000 * MS).discover, "one, though five periods passed");
        assert!(!c.due(t0 + 1001 * MS).discover);
        assert!(c.due(t0 + 1200 * MS).discover);
    }
}
