//! The One Euro filter (Casiez et al. 2012): a low-pass whose cut-off rises with speed, so slow
//! motion is steady and fast motion does not lag. Tune with beta = 0 and lower `min_cutoff_hz`
//! until slow motion is still, then raise `beta` until fast motion stops lagging.

use nalgebra::{UnitQuaternion, Vector3, Vector4};
pub use stage_config::correspondence_settings::OneEuroConfig;
use std::f64::consts::PI;

fn smoothing(dt: f64, cutoff: f64) -> f64 {
    let tau = 1.0 / (2.0 * PI * cutoff);
    1.0 / (1.0 + tau / dt)
}

/// A One Euro filter over a fixed-size vector.
#[derive(Debug, Clone)]
pub struct OneEuro<const N: usize> {
    config: OneEuroConfig,
    state: Option<([f64; N], [f64; N], f64)>,
}

impl<const N: usize> OneEuro<N> {
    /// A filter with no history.
    pub fn new(config: OneEuroConfig) -> Self {
        Self { config, state: None }
    }

    /// Forgets the history (after a tracking loss).
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Filters `x` observed at time `t` (seconds).
    pub fn filter(&mut self, x: [f64; N], t: f64) -> [f64; N] {
        if !self.config.enabled {
            return x;
        }
        let Some((prev, dprev, tprev)) = self.state else {
            self.state = Some((x, [0.0; N], t));
            return x;
        };
        let dt = (t - tprev).max(1e-4);
        let ad = smoothing(dt, self.config.d_cutoff_hz);
        let mut dx = [0.0; N];
        for i in 0..N {
            dx[i] = ad * ((x[i] - prev[i]) / dt) + (1.0 - ad) * dprev[i];
        }
        let speed = dx.iter().map(|v| v * v).sum::<f64>().sqrt();
        let a = smoothing(dt, self.config.min_cutoff_hz + self.config.beta * speed);
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = a * x[i] + (1.0 - a) * prev[i];
        }
        self.state = Some((out, dx, t));
        out
    }
}

/// A One Euro filter on positions.
pub type PositionFilter = OneEuro<3>;

/// A One Euro filter on orientations: the quaternion's components, kept in one hemisphere and
/// renormalised (accurate for the small steps between frames).
#[derive(Debug, Clone)]
pub struct RotationFilter {
    inner: OneEuro<4>,
    last: Option<Vector4<f64>>,
}

impl RotationFilter {
    /// A filter with no history.
    pub fn new(config: OneEuroConfig) -> Self {
        Self {
            inner: OneEuro::new(config),
            last: None,
        }
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        self.inner.reset();
        self.last = None;
    }

    /// Filters `q` observed at `t`.
    pub fn filter(&mut self, q: UnitQuaternion<f64>, t: f64) -> UnitQuaternion<f64> {
        let mut v = q.into_inner().coords;
        if let Some(last) = self.last {
            if last.dot(&v) < 0.0 {
                v = -v;
            }
        }
        self.last = Some(v);
        let f = self.inner.filter([v[0], v[1], v[2], v[3]], t);
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(f[3], f[0], f[1], f[2]))
    }
}

/// Norm helper for tests and clamps.
pub fn vec3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slow_noise_is_smoothed_and_a_fast_step_is_followed() {
        let mut f = OneEuro::<1>::new(OneEuroConfig {
            enabled: true,
            min_cutoff_hz: 1.0,
            beta: 5.0,
            d_cutoff_hz: 1.0,
        });
        let mut out = 0.0;
        for i in 0..60 {
            let noise = if i % 2 == 0 { 0.002 } else { -0.002 };
            out = f.filter([noise], i as f64 / 30.0)[0];
        }
        assert!(out.abs() < 0.001, "jitter of +-2 mm is damped: {out}");
        let mut last = 0.0;
        for i in 60..75 {
            last = f.filter([0.2], i as f64 / 30.0)[0];
        }
        assert!(
            last > 0.19,
            "a 20 cm move is followed within half a second: {last}"
        );
    }

    #[test]
    fn disabled_filters_pass_values_through() {
        let mut f = OneEuro::<3>::new(OneEuroConfig {
            enabled: false,
            ..Default::default()
        });
        assert_eq!(f.filter([1.0, 2.0, 3.0], 0.0), [1.0, 2.0, 3.0]);
        assert_eq!(f.filter([4.0, 5.0, 6.0], 0.01), [4.0, 5.0, 6.0]);
    }
}
