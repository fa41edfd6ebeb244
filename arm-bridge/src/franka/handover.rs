//! What passes between the bridge's thread and the 1 kHz control loop without a lock or an
//! allocation: a sequence-locked slot of numbers (one writer, readers retry while it writes;
//! every word an atomic, so a torn read is detected, never undefined) and a histogram of the
//! loop's periods.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// `N` numbers written by one thread, read by others.
#[derive(Debug)]
pub struct Slot<const N: usize> {
    sequence: AtomicU64,
    words: [AtomicU64; N],
}

impl<const N: usize> Default for Slot<N> {
    fn default() -> Self {
        Self {
            sequence: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl<const N: usize> Slot<N> {
    /// Writes `values` (one writer at a time).
    pub fn write(&self, values: &[f64; N]) {
        let s = self.sequence.load(Ordering::Relaxed);
        self.sequence.store(s.wrapping_add(1), Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        for (w, v) in self.words.iter().zip(values) {
            w.store(v.to_bits(), Ordering::Relaxed);
        }
        self.sequence.store(s.wrapping_add(2), Ordering::Release);
    }

    /// The values last written whole, and how many writes there have been.
    pub fn read(&self) -> ([f64; N], u64) {
        loop {
            let before = self.sequence.load(Ordering::Acquire);
            if before % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let mut out = [0.0; N];
            for (o, w) in out.iter_mut().zip(&self.words) {
                *o = f64::from_bits(w.load(Ordering::Relaxed));
            }
            std::sync::atomic::fence(Ordering::Acquire);
            if self.sequence.load(Ordering::Relaxed) == before {
                return (out, before / 2);
            }
        }
    }
}

/// Bins of [`Periods`] (longer durations go in the last).
const BINS: usize = 2000;

/// Durations of the control loop (the time between two states from the robot, or one
/// cycle's own cost), as a histogram filled without allocating.
#[derive(Debug)]
pub struct Periods {
    bins: Box<[AtomicU32; BINS]>,
    bin_us: f64,
    max_ns: AtomicU64,
    count: AtomicU64,
}

impl Default for Periods {
    /// 10 µs bins, up to 20 ms.
    fn default() -> Self {
        Self::with_bins_of(10.0)
    }
}

/// Percentiles of the periods.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct PeriodStats {
    /// Periods counted.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Longest, ms.
    pub max_ms: f64,
}

impl Periods {
    /// Bins `bin_us` microseconds wide (2000 of them).
    pub fn with_bins_of(bin_us: f64) -> Self {
        Self {
            bins: Box::new(std::array::from_fn(|_| AtomicU32::new(0))),
            bin_us,
            max_ns: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }

    /// Counts one duration.
    pub fn add(&self, ns: u64) {
        let bin = ((ns as f64 / 1e3 / self.bin_us) as usize).min(BINS - 1);
        self.bins[bin].fetch_add(1, Ordering::Relaxed);
        self.max_ns.fetch_max(ns, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }

    /// The percentiles so far (bin centres).
    pub fn stats(&self) -> PeriodStats {
        let counts: Vec<u32> = self.bins.iter().map(|b| b.load(Ordering::Relaxed)).collect();
        let total: u64 = counts.iter().map(|&c| u64::from(c)).sum();
        let at = |q: f64| {
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0u64;
            for (i, &c) in counts.iter().enumerate() {
                seen += u64::from(c);
                if seen >= want {
                    return (i as f64 + 0.5) * self.bin_us / 1e3;
                }
            }
            0.0
        };
        PeriodStats {
            count: total,
            p50_ms: if total > 0 { at(0.5) } else { 0.0 },
            p99_ms: if total > 0 { at(0.99) } else { 0.0 },
            max_ms: self.max_ns.load(Ordering::Relaxed) as f64 / 1e6,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_reader_never_sees_half_a_write() {
        let slot = Arc::new(Slot::<8>::default());
        let writer = {
            let slot = slot.clone();
            std::thread::spawn(move || {
                for i in 0..20_000 {
                    slot.write(&[i as f64; 8]);
                }
            })
        };
        let mut last = 0u64;
        while !writer.is_finished() {
            let (v, n) = slot.read();
            assert!(v.iter().all(|&x| x == v[0]), "torn: {v:?}");
            assert!(n >= last);
            last = n;
        }
        writer.join().unwrap();
        assert_eq!(slot.read(), ([19_999.0; 8], 20_000));
    }

    #[test]
    fn periods_give_their_percentiles() {
        let p = Periods::default();
        for _ in 0..98 {
            p.add(1_000_000);
        }
        p.add(3_000_000);
        p.add(9_000_000);
        let s = p.stats();
        assert_eq!(s.count, 100);
        assert!((s.p50_ms - 1.005).abs() < 1e-9, "{s:?}");
        assert!((s.p99_ms - 3.005).abs() < 1e-9, "{s:?}");
        assert_eq!(s.max_ms, 9.0);
    }
}
