//! Properties of the operator frame: oblique measure numbers, the SO(3) projection, the
//! closest point, and the paper's repeatability claim.

mod common;

use common::{stroke, Rng};
use correspondence_node::calibration::{calibrate, closest_rotation, StrokeLimits};
use correspondence_node::mapping::OperatorFrame;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use shared_types::command::FrameKind;

fn unit(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v).normalize()
}

/// Three directions at least ~35 degrees from each other's lines.
fn axes() -> impl Strategy<Value = [Vector3<f64>; 3]> {
    let jitter = || prop::array::uniform3(-0.35f64..0.35);
    (jitter(), jitter(), jitter()).prop_map(|(a, b, c)| {
        [
            unit([1.0 + a[0], a[1], a[2]]),
            unit([b[0], 1.0 + b[1], b[2]]),
            unit([c[0], c[1], 1.0 + c[2]]),
        ]
    })
}

fn calibrated(
    dirs: &[Vector3<f64>; 3],
    p: Vector3<f64>,
    noise: f64,
    outliers: f64,
    seed: u64,
) -> correspondence_node::calibration::Calibration {
    let mut rng = Rng::new(seed | 1);
    let s: Vec<Vec<[f64; 3]>> = dirs
        .iter()
        .map(|d| stroke(p, *d, 0.3, 60, noise, outliers, &mut rng))
        .collect();
    calibrate([&s[0], &s[1], &s[2]], &StrokeLimits::default()).expect("calibrates")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn oblique_measure_numbers_reconstruct_the_point(dirs in axes(), p in prop::array::uniform3(-0.5f64..0.5)) {
        let cal = calibrated(&dirs, Vector3::new(0.1, -0.05, 0.7), 0.0, 0.0, 3);
        let frame = OperatorFrame::new(&cal);
        let p_cf = Vector3::from(p);
        let m = frame.measure_numbers(&p_cf);
        let back = frame.oblique_axes[0] * m.x + frame.oblique_axes[1] * m.y + frame.oblique_axes[2] * m.z;
        prop_assert!((back - p_cf).norm() < 1e-9, "{back} vs {p_cf}");
    }

    #[test]
    fn the_so3_projection_is_a_rotation(m in prop::array::uniform9(-1.0f64..1.0)) {
        let m = Matrix3::from_row_slice(&m);
        prop_assume!(m.determinant().abs() > 1e-3);
        let r = closest_rotation(&m);
        prop_assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-9);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn repeating_a_stroke_moves_along_its_axis_in_the_oblique_frame_only(dirs in axes(), axis in 0usize..3, amount in 0.05f64..0.3) {
        let cal = calibrated(&dirs, Vector3::new(0.0, 0.1, 0.8), 0.0, 0.0, 5);
        let frame = OperatorFrame::new(&cal);
        let fitted = cal.axes().column(axis).into_owned();
        let motion = fitted * amount;
        let oblique = frame.map(&motion, FrameKind::Oblique, 1.0);
        let mut expected = Vector3::zeros();
        expected[axis] = amount;
        prop_assert!((oblique - expected).norm() < 1e-9, "oblique {oblique} vs {expected}");
        let cartesian = frame.map(&motion, FrameKind::Cartesian, 1.0);
        // The off-axis part of the Cartesian mapping is the sine of the angle between the
        // stroke and the rotation's axis it stands for (the projection to SO(3) spreads the
        // skew over the axes, so one of them can stay on its line)...
        let off = (cartesian - expected * (cartesian[axis] / amount)).norm() / amount;
        let sin = |i: usize| cal.axes().column(i).cross(&frame.rotation.column(i)).norm();
        prop_assert!((off - sin(axis)).abs() < 1e-9, "off axis {off} vs sin {}", sin(axis));
        // ...and strokes far from orthogonal move some axis off its line.
        let skew = (cal.axes().transpose() * cal.axes() - Matrix3::identity()).norm();
        if skew > 0.2 {
            let most = (0..3).map(sin).fold(0.0, f64::max);
            prop_assert!(most > 0.01, "Cartesian mapping stayed on every axis ({most}) despite skew {skew}");
        }
    }
}

#[test]
fn the_origin_is_recovered_from_noisy_strokes_with_outliers_within_5_mm() {
    let p = Vector3::new(0.05, -0.02, 0.75);
    for seed in 1..=20u64 {
        let mut rng = Rng::new(seed * 7919);
        let dirs = [
            unit([1.0, 0.1, -0.1]),
            unit([0.15, 1.0, 0.2]),
            unit([-0.1, 0.25, 1.0]),
        ];
        // 4 mm noise, 15% gross outliers, strokes that do not pass exactly through p
        let s: Vec<Vec<[f64; 3]>> = dirs
            .iter()
            .map(|d| {
                let offset = Vector3::new(rng.gauss(0.002), rng.gauss(0.002), rng.gauss(0.002));
                stroke(p + offset, *d, 0.3, 80, 0.004, 0.15, &mut rng)
            })
            .collect();
        let cal = calibrate([&s[0], &s[1], &s[2]], &StrokeLimits::default()).unwrap();
        let err = (cal.origin() - p).norm();
        assert!(err < 0.005, "seed {seed}: p off by {:.1} mm", err * 1e3);
        assert!(
            cal.inlier_ratio.iter().all(|r| *r > 0.75 && *r < 0.95),
            "{:?}",
            cal.inlier_ratio
        );
        for (i, d) in dirs.iter().enumerate() {
            assert!(
                cal.axes().column(i).dot(d) > 0.999,
                "axis {i} fitted and oriented by the motion"
            );
        }
    }
}

#[test]
fn degenerate_strokes_are_refused_with_what_to_redo() {
    let mut rng = Rng::new(99);
    let p = Vector3::new(0.0, 0.0, 0.8);
    let good = |d: [f64; 3], rng: &mut Rng| stroke(p, unit(d), 0.3, 40, 0.002, 0.0, rng);
    let limits = StrokeLimits::default();
    let (x, y, z) = (
        good([1.0, 0.0, 0.0], &mut rng),
        good([0.0, 1.0, 0.0], &mut rng),
        good([0.0, 0.0, 1.0], &mut rng),
    );
    let short = stroke(p, unit([0.0, 1.0, 0.0]), 0.03, 40, 0.001, 0.0, &mut rng);
    let err = calibrate([&x, &short, &z], &limits).unwrap_err().to_string();
    assert!(err.contains("y stroke") && err.contains("longer"), "{err}");
    let few = &y[..5];
    let err = calibrate([&x, few, &z], &limits).unwrap_err().to_string();
    assert!(err.contains("5 samples"), "{err}");
    let parallel = good([1.0, 0.15, 0.0], &mut rng);
    let err = calibrate([&x, &parallel, &z], &limits).unwrap_err().to_string();
    assert!(
        err.contains("x and y strokes") && err.contains("redo the y stroke"),
        "{err}"
    );
    let scatter: Vec<[f64; 3]> = (0..40)
        .map(|_| {
            [
                rng.next_f64() * 0.3,
                rng.next_f64() * 0.3,
                0.8 + rng.next_f64() * 0.3,
            ]
        })
        .collect();
    let err = calibrate([&x, &y, &scatter], &limits).unwrap_err().to_string();
    assert!(err.contains("z stroke") && err.contains("straight line"), "{err}");
    let mut nan = z.clone();
    nan[3][1] = f64::NAN;
    assert!(calibrate([&x, &y, &nan], &limits)
        .unwrap_err()
        .to_string()
        .contains("non-finite"));
}
