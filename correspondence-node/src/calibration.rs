//! Operator-frame definition (the paper's "Constructing the Cartesian operator frame"): for each
//! robot axis the operator moves their right wrist along it; each stroke is fitted with a RANSAC
//! line, oriented by the motion, and the three directions give the Cartesian frame (their
//! closest rotation in SO(3)) and the oblique frame (the directions as they are); the point
//! closest to the three lines, in the least-squares sense, is the frame's origin.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use shared_types::calibration::{check_axes, fingerprint};
pub use shared_types::calibration::{from_rows, rows, Calibration, CalibrationProblem, LineFit};
pub use stage_config::correspondence_settings::StrokeLimits;

/// Why a calibration was refused; each message says what to redo.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few samples in a stroke.
    #[error("the {axis} stroke has {found} samples, at least {needed} are needed: redo the {axis} stroke more slowly")]
    TooFewSamples {
        /// Axis name.
        axis: char,
        /// Samples found.
        found: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A sample is NaN or infinite.
    #[error("the {axis} stroke has a non-finite sample at index {index}: redo the {axis} stroke")]
    NonFinite {
        /// Axis name.
        axis: char,
        /// Sample index.
        index: usize,
    },
    /// Too few samples lie on a line.
    #[error(
        "only {:.0}% of the {axis} stroke lies on a line (at least {:.0}% must): redo the {axis} stroke in a straight line",
        ratio * 100.0, needed * 100.0
    )]
    TooFewInliers {
        /// Axis name.
        axis: char,
        /// Inlier ratio found.
        ratio: f64,
        /// Ratio needed.
        needed: f64,
    },
    /// The stroke is too short.
    #[error("the {axis} stroke is {:.1} cm long, at least {:.1} cm are needed: redo it with a longer motion", length_m * 100.0, needed_m * 100.0)]
    TooShort {
        /// Axis name.
        axis: char,
        /// Length found.
        length_m: f64,
        /// Length needed.
        needed_m: f64,
    },
    /// The three strokes cannot form a usable frame (coplanar, or one made backwards).
    #[error("the strokes cannot define the operator frame: {problem}; redo {redo}")]
    Unusable {
        /// What is wrong.
        problem: CalibrationProblem,
        /// What to redo.
        redo: &'static str,
    },
    /// Two strokes are nearly parallel.
    #[error(
        "the {a} and {b} strokes are only {angle_deg:.0} degrees apart (at least {needed_deg:.0} needed): redo the {b} stroke along its own axis"
    )]
    NearlyParallel {
        /// First axis.
        a: char,
        /// Second axis.
        b: char,
        /// Angle between them.
        angle_deg: f64,
        /// Angle needed.
        needed_deg: f64,
    },
}

fn distance_to_line(p: &Vector3<f64>, c: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    let v = p - c;
    (v - d * v.dot(d)).norm()
}

/// Fits one stroke (samples in time order) with RANSAC and a least-squares refit of the inliers.
pub fn fit_stroke(
    axis: char,
    samples: &[[f64; 3]],
    limits: &StrokeLimits,
) -> Result<LineFit, CalibrationError> {
    if samples.len() < limits.min_samples.max(2) {
        return Err(CalibrationError::TooFewSamples {
            axis,
            found: samples.len(),
            needed: limits.min_samples.max(2),
        });
    }
    if let Some(index) = samples.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(CalibrationError::NonFinite { axis, index });
    }
    let pts: Vec<Vector3<f64>> = samples.iter().map(|p| Vector3::from(*p)).collect();
    // Seeded by the stroke: a calibration from the same samples is always the same.
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5EED ^ samples.len() as u64);
    let mut best: Vec<usize> = Vec::new();
    for _ in 0..limits.ransac_iterations.max(1) {
        let (i, j) = (rng.random_range(0..pts.len()), rng.random_range(0..pts.len()));
        let Some(d) = (pts[j] - pts[i]).try_normalize(1e-6) else {
            continue;
        };
        let inliers: Vec<usize> = (0..pts.len())
            .filter(|&k| distance_to_line(&pts[k], &pts[i], &d) <= limits.inlier_tolerance_m)
            .collect();
        if inliers.len() > best.len() {
            best = inliers;
        }
    }
    let ratio = best.len() as f64 / pts.len() as f64;
    if best.len() < 2 || ratio < limits.min_inlier_ratio {
        return Err(CalibrationError::TooFewInliers {
            axis,
            ratio,
            needed: limits.min_inlier_ratio,
        });
    }
    // Least squares on the inliers: the centroid and the principal direction.
    let centroid = best.iter().map(|&k| pts[k]).sum::<Vector3<f64>>() / best.len() as f64;
    let mut scatter = Matrix3::zeros();
    for &k in &best {
        let v = pts[k] - centroid;
        scatter += v * v.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let (imax, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc });
    let mut d: Vector3<f64> = eig.eigenvectors.column(imax).into_owned().normalize();
    // Orient by the motion: the later inliers lie further along the direction.
    let t: Vec<f64> = best.iter().map(|&k| (pts[k] - centroid).dot(&d)).collect();
    let n = t.len();
    let q = (n / 5).max(1);
    let head = t[..q].iter().sum::<f64>() / q as f64;
    let tail = t[n - q..].iter().sum::<f64>() / q as f64;
    if tail < head {
        d = -d;
    }
    let (lo, hi) = t
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let length = hi - lo;
    if length < limits.min_length_m {
        return Err(CalibrationError::TooShort {
            axis,
            length_m: length,
            needed_m: limits.min_length_m,
        });
    }
    let rms = (best
        .iter()
        .map(|&k| distance_to_line(&pts[k], &centroid, &d).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    Ok(LineFit {
        point: centroid.into(),
        direction: d.into(),
        inlier_ratio: ratio,
        rms_m: rms,
        length_m: length,
        samples: pts.len(),
    })
}

/// The rotation closest to `m` (Frobenius norm): U diag(1, 1, det(U V^T)) V^T from its SVD.
pub fn closest_rotation(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    let d = (u * vt).determinant().signum();
    u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt
}

/// The point closest to the lines (point, unit direction) in the least-squares sense:
/// minimises the sum of squared distances, (sum (I - d d^T)) p = sum (I - d d^T) c.
pub fn closest_point(lines: &[(Vector3<f64>, Vector3<f64>)]) -> Option<Vector3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (c, d) in lines {
        let proj = Matrix3::identity() - d * d.transpose();
        a += proj;
        b += proj * c;
    }
    a.try_inverse().map(|inv| inv * b)
}

/// Calibrates from the three strokes (camera-frame wrist positions, in time order).
pub fn calibrate(strokes: [&[[f64; 3]]; 3], limits: &StrokeLimits) -> Result<Calibration, CalibrationError> {
    let names = ['x', 'y', 'z'];
    let fx = fit_stroke('x', strokes[0], limits)?;
    let fy = fit_stroke('y', strokes[1], limits)?;
    let fz = fit_stroke('z', strokes[2], limits)?;
    let fits = [fx, fy, fz];
    let dirs: Vec<Vector3<f64>> = fits.iter().map(|f| Vector3::from(f.direction)).collect();
    let mut angles = [0.0; 3];
    for (k, (a, b)) in [(0usize, 1usize), (0, 2), (1, 2)].into_iter().enumerate() {
        // The angle between lines (direction sign aside).
        let angle = dirs[a].dot(&dirs[b]).abs().clamp(0.0, 1.0).acos().to_degrees();
        if angle < limits.min_axis_angle_deg {
            return Err(CalibrationError::NearlyParallel {
                a: names[a],
                b: names[b],
                angle_deg: angle,
                needed_deg: limits.min_axis_angle_deg,
            });
        }
        angles[k] = dirs[a].dot(&dirs[b]).clamp(-1.0, 1.0).acos().to_degrees();
    }
    let n = Matrix3::from_columns(&[dirs[0], dirs[1], dirs[2]]);
    check_axes(&n).map_err(|problem| CalibrationError::Unusable {
        redo: match problem {
            CalibrationProblem::LeftHanded => {
                "the stroke that went against its axis's direction (each along +x, +y, +z)"
            }
            _ => "the strokes, each along its own axis, well apart from the other two",
        },
        problem,
    })?;
    let r = closest_rotation(&n);
    let lines: Vec<(Vector3<f64>, Vector3<f64>)> = fits
        .iter()
        .map(|f| (Vector3::from(f.point), Vector3::from(f.direction)))
        .collect();
    let p = closest_point(&lines).ok_or(CalibrationError::Unusable {
        problem: CalibrationProblem::NearlySingular {
            condition: f64::INFINITY,
        },
        redo: "the strokes, each along its own axis",
    })?;
    let origin_rms = (lines
        .iter()
        .map(|(c, d)| distance_to_line(&p, c, d).powi(2))
        .sum::<f64>()
        / 3.0)
        .sqrt();
    let origin_cam: [f64; 3] = p.into();
    let axes_cam = rows(&n);
    let cal = Calibration {
        id: fingerprint(&origin_cam, &axes_cam),
        origin_cam,
        rotation_cam_cf: rows(&r),
        axes_cam,
        inlier_ratio: [fx.inlier_ratio, fy.inlier_ratio, fz.inlier_ratio],
        strokes: fits,
        axis_angles_deg: angles,
        origin_rms_m: origin_rms,
    };
    Ok(cal)
}
