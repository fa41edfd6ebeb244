//! The one clock every stage stamps its messages with: CLOCK_MONOTONIC in nanoseconds, which is
//! shared by all processes on a machine and never jumps with wall-clock adjustments.

/// Nanoseconds on CLOCK_MONOTONIC, the clock of every `*_ns` field in the messages.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time the calling thread has used, nanoseconds.
pub fn thread_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// Reads a clock through the C library (its vDSO call, like rustix's, but one that Valgrind
/// understands: rustix's own vDSO lookup faults under Valgrind, which then cannot check a
/// stage for memory errors).
fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: writes the time into `ts`; the clocks named above always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Milliseconds between two monotonic stamps, or `None` when either is 0 (not stamped) or they
/// are out of order.
pub fn elapsed_ms(from_ns: u64, to_ns: u64) -> Option<f64> {
    if from_ns == 0 || to_ns == 0 || to_ns < from_ns {
        return None;
    }
    Some((to_ns - from_ns) as f64 / 1e6)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_back() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
    }

    #[test]
    fn elapsed_is_none_for_unstamped_or_reversed() {
        assert_eq!(elapsed_ms(0, 5), None);
        assert_eq!(elapsed_ms(10, 5), None);
        assert_eq!(elapsed_ms(1_000_000, 3_000_000), Some(2.0));
    }
}
