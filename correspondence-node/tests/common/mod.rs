//! Synthetic operators for the tests: calibration strokes along chosen directions, with noise
//! and outliers, in the camera frame.
#![allow(dead_code)]

use nalgebra::Vector3;

/// A seeded generator, so every test run sees the same strokes.
pub struct Rng(rand::rngs::StdRng);

impl Rng {
    /// Seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(<rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed))
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        rand::Rng::random(&mut self.0)
    }

    /// Roughly normal (Irwin-Hall: twelve uniforms), standard deviation `sigma`, bounded at six
    /// sigma like a real sensor's noise.
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        ((0..12).map(|_| self.next_f64()).sum::<f64>() - 6.0) * sigma
    }
}

/// A stroke through `through` along `dir` (unit), `length` long, `n` samples in time order,
/// with Gaussian noise and a fraction of gross outliers.
pub fn stroke(
    through: Vector3<f64>,
    dir: Vector3<f64>,
    length: f64,
    n: usize,
    noise: f64,
    outliers: f64,
    rng: &mut Rng,
) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let s = -length / 2.0 + length * i as f64 / (n - 1) as f64;
            let mut p =
                through + dir * s + Vector3::new(rng.gauss(noise), rng.gauss(noise), rng.gauss(noise));
            if rng.next_f64() < outliers {
                p += Vector3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, rng.next_f64() - 0.5) * 0.4;
            }
            p.into()
        })
        .collect()
}
