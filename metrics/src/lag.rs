//! Follow lag: the delay at which the end effector's path best matches the commanded target
//! path. Both paths are timed on one clock (the target by its frame's capture time, the end
//! effector by when its state was seen); the delay is the shift that minimises the spread of
//! their difference over the motion phases (where the target moves), so a constant offset
//! between the two (a clamp, a TCP difference) does not bias it.

/// A path: (CLOCK_MONOTONIC ns, position m), in time order.
pub type Path = [(u64, [f64; 3])];

/// The fit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LagFit {
    /// The best delay, ms.
    pub lag_ms: f64,
    /// The RMS distance between the shifted paths at that delay (after their mean offset), mm.
    pub rms_mm: f64,
    /// Seconds of motion the fit used.
    pub motion_s: f64,
}

/// Grid step of the comparison, ns.
const STEP_NS: u64 = 5_000_000;
/// The target moves when faster than this, m/s.
const MOVING_M_S: f64 = 0.01;

fn at(path: &Path, t: u64) -> Option<[f64; 3]> {
    let i = path.partition_point(|(pt, _)| *pt <= t);
    if i == 0 || i == path.len() {
        return None;
    }
    let (t0, p0) = path[i - 1];
    let (t1, p1) = path[i];
    let f = if t1 > t0 {
        (t - t0) as f64 / (t1 - t0) as f64
    } else {
        0.0
    };
    Some(std::array::from_fn(|k| p0[k] + (p1[k] - p0[k]) * f))
}

/// The delay (0..=`max_lag_ms`, 5 ms steps) at which `actual` best follows `target`; `None`
/// with less than a second of motion.
pub fn follow_lag(target: &Path, actual: &Path, max_lag_ms: f64) -> Option<LagFit> {
    let (first, last) = (target.first()?.0, target.last()?.0);
    // the motion phases: grid times where the target moves
    let half = 4 * STEP_NS;
    let moving: Vec<(u64, [f64; 3])> = (first / STEP_NS + 8..=(last / STEP_NS).saturating_sub(8))
        .map(|k| k * STEP_NS)
        .filter_map(|t| {
            let (a, b) = (at(target, t - half)?, at(target, t + half)?);
            let d = (0..3).map(|k| (b[k] - a[k]).powi(2)).sum::<f64>().sqrt();
            (d / (2 * half) as f64 * 1e9 > MOVING_M_S).then_some((t, at(target, t)?))
        })
        .collect();
    if (moving.len() as u64 * STEP_NS) < 1_000_000_000 {
        return None;
    }
    let steps = (max_lag_ms * 1e6 / STEP_NS as f64).floor() as u64;
    let mut best: Option<(f64, u64)> = None;
    for s in 0..=steps {
        let shift = s * STEP_NS;
        let diffs: Vec<[f64; 3]> = moving
            .iter()
            .filter_map(|(t, p)| at(actual, t + shift).map(|e| std::array::from_fn(|k| e[k] - p[k])))
            .collect();
        if diffs.len() < moving.len() / 2 {
            continue;
        }
        let n = diffs.len() as f64;
        let mean: [f64; 3] = std::array::from_fn(|k| diffs.iter().map(|d| d[k]).sum::<f64>() / n);
        let var = diffs
            .iter()
            .map(|d| (0..3).map(|k| (d[k] - mean[k]).powi(2)).sum::<f64>())
            .sum::<f64>()
            / n;
        if best.is_none_or(|(b, _)| var < b) {
            best = Some((var, shift));
        }
    }
    best.map(|(var, shift)| LagFit {
        lag_ms: shift as f64 / 1e6,
        rms_mm: var.sqrt() * 1e3,
        motion_s: moving.len() as f64 * STEP_NS as f64 / 1e9,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A target that moves and rests in turn, sampled at 30 Hz.
    fn target(t_s: f64) -> [f64; 3] {
        let phase = (t_s / 2.0).floor() as i64;
        let f = t_s / 2.0 - phase as f64;
        let x = if phase % 2 == 0 {
            0.05 * (f * std::f64::consts::PI).sin()
        } else {
            0.0
        };
        [0.3 + x, 0.1 * (t_s * 0.7).sin(), 0.2]
    }

    fn sampled(rate: f64, secs: f64, f: impl Fn(f64) -> [f64; 3]) -> Vec<(u64, [f64; 3])> {
        (0..(secs * rate) as u64)
            .map(|i| {
                let t = i as f64 / rate;
                (((1.0 + t) * 1e9) as u64, f(t))
            })
            .collect()
    }

    #[test]
    fn a_known_delay_and_offset_are_recovered() {
        let cmd = sampled(30.0, 12.0, target);
        for delay_s in [0.0, 0.04, 0.085, 0.2] {
            // the arm at 100 Hz, late by delay_s, 3 mm off in z
            let arm = sampled(100.0, 12.0, |t| {
                let mut p = target(t - delay_s);
                p[2] += 0.003;
                p
            });
            let fit = follow_lag(&cmd, &arm, 500.0).unwrap();
            assert!((fit.lag_ms - delay_s * 1e3).abs() <= 5.0, "{delay_s}: {fit:?}");
            assert!(fit.rms_mm < 1.0, "{fit:?}");
        }
    }

    #[test]
    fn a_resting_target_has_no_lag_to_measure() {
        let still = sampled(30.0, 5.0, |_| [0.3, 0.0, 0.2]);
        assert_eq!(follow_lag(&still, &still, 500.0), None);
        assert_eq!(follow_lag(&[], &still, 500.0), None);
    }
}
