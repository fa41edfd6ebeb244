//! `meta/stats.json` as LeRobot computes it: per feature min, max, mean, std, count and the
//! 1/10/50/90/99 % quantiles; vectors per entry, images per channel on values scaled to 0..1
//! (shape [3, 1, 1]).

use serde_json::{json, Value};

/// The quantiles LeRobot stores (`q01` ... `q99`).
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics of vector rows, per entry.
pub fn vector_stats(rows: &[Vec<f32>]) -> Value {
    let dims = rows.first().map_or(0, Vec::len);
    let mut out = serde_json::Map::new();
    let per_dim: Vec<Vec<f64>> = (0..dims)
        .map(|d| {
            let mut v: Vec<f64> = rows.iter().map(|r| f64::from(r[d])).collect();
            v.sort_by(f64::total_cmp);
            v
        })
        .collect();
    let n = rows.len() as f64;
    let col = |f: &dyn Fn(&[f64]) -> f64| -> Vec<f64> { per_dim.iter().map(|v| f(v)).collect() };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / n;
    out.insert("min".into(), json!(col(&|v| v[0])));
    out.insert("max".into(), json!(col(&|v| v[v.len() - 1])));
    out.insert("mean".into(), json!(col(&mean)));
    out.insert(
        "std".into(),
        json!(col(&|v| {
            let m = mean(v);
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt()
        })),
    );
    out.insert("count".into(), json!([rows.len()]));
    for (name, q) in QUANTILES {
        out.insert(
            name.into(),
            json!(col(&|v| {
                let pos = q * (v.len() - 1) as f64;
                let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
                v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
            })),
        );
    }
    Value::Object(out)
}

/// Per-channel histograms of RGB8 images (every `stride`-th pixel), for image statistics.
#[derive(Debug, Clone)]
pub struct ImageStats {
    hist: [[u64; 256]; 3],
    images: u64,
    stride: usize,
}

impl ImageStats {
    /// Sampling every `stride`-th pixel.
    pub fn new(stride: usize) -> Self {
        Self {
            hist: [[0; 256]; 3],
            images: 0,
            stride: stride.max(1),
        }
    }

    /// Adds one RGB8 image.
    pub fn add(&mut self, rgb: &[u8]) {
        for px in rgb.chunks_exact(3).step_by(self.stride) {
            for (hist, &v) in self.hist.iter_mut().zip(px) {
                hist[v as usize] += 1;
            }
        }
        self.images += 1;
    }

    /// The statistics, LeRobot's layout: each value a [3][1][1] array, count the images.
    pub fn to_json(&self) -> Value {
        let wrap = |v: [f64; 3]| json!([[[v[0]]], [[v[1]]], [[v[2]]]]);
        let per = |f: &dyn Fn(&[u64; 256]) -> f64| -> [f64; 3] { std::array::from_fn(|c| f(&self.hist[c])) };
        let total = |h: &[u64; 256]| h.iter().sum::<u64>() as f64;
        let mean = |h: &[u64; 256]| {
            h.iter()
                .enumerate()
                .map(|(v, &n)| v as f64 / 255.0 * n as f64)
                .sum::<f64>()
                / total(h).max(1.0)
        };
        let quantile = |h: &[u64; 256], q: f64| {
            let target = q * total(h);
            let mut acc = 0.0;
            for (v, &n) in h.iter().enumerate() {
                acc += n as f64;
                if acc >= target && n > 0 {
                    return v as f64 / 255.0;
                }
            }
            1.0
        };
        let mut out = serde_json::Map::new();
        out.insert(
            "min".into(),
            wrap(per(&|h| {
                h.iter().position(|&n| n > 0).unwrap_or(0) as f64 / 255.0
            })),
        );
        out.insert(
            "max".into(),
            wrap(per(&|h| {
                h.iter().rposition(|&n| n > 0).unwrap_or(255) as f64 / 255.0
            })),
        );
        out.insert("mean".into(), wrap(per(&mean)));
        out.insert(
            "std".into(),
            wrap(per(&|h| {
                let m = mean(h);
                (h.iter()
                    .enumerate()
                    .map(|(v, &n)| (v as f64 / 255.0 - m).powi(2) * n as f64)
                    .sum::<f64>()
                    / total(h).max(1.0))
                .sqrt()
            })),
        );
        out.insert("count".into(), json!([self.images]));
        for (name, q) in QUANTILES {
            out.insert(name.into(), wrap(per(&|h| quantile(h, q))));
        }
        Value::Object(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_statistics_are_per_entry() {
        let rows: Vec<Vec<f32>> = (0..101).map(|i| vec![i as f32, 2.0]).collect();
        let s = vector_stats(&rows);
        assert_eq!(s["min"], json!([0.0, 2.0]));
        assert_eq!(s["max"], json!([100.0, 2.0]));
        assert_eq!(s["mean"], json!([50.0, 2.0]));
        assert_eq!(s["q10"], json!([10.0, 2.0]));
        assert_eq!(s["count"], json!([101]));
        assert!((s["std"][0].as_f64().unwrap() - 29.15).abs() < 0.01);
    }

    #[test]
    fn image_statistics_are_per_channel_on_zero_to_one() {
        let mut s = ImageStats::new(1);
        s.add(&[0, 255, 51, 255, 255, 51]);
        let j = s.to_json();
        assert_eq!(j["min"], json!([[[0.0]], [[1.0]], [[0.2]]]));
        assert_eq!(j["max"], json!([[[1.0]], [[1.0]], [[0.2]]]));
        assert_eq!(j["mean"][0], json!([[0.5]]));
        assert_eq!(j["count"], json!([1]));
    }
}
