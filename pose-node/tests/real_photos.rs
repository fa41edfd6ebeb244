//! The real models on real hand photos (Debian's opencv-doc), against MediaPipe's own output on
//! the same images (scripts/setup.sh runs mp.solutions.hands 0.10.21 to make the reference).

use pose_node::estimator::{Estimator, EstimatorConfig, HandEstimate, Side, Variant};
use pose_node::image::{load_rgb, scaled_on_canvas, DepthImage, OwnedRgb};
use pose_node::models::{Inference, ModelKind};
use shared_types::config::Precision;
use shared_types::frame::Intrinsics;
use stage_runtime::paths;
use std::path::PathBuf;

fn photo(name: &str) -> OwnedRgb {
    let path: PathBuf = paths::data_dir().join("photos").join(name);
    load_rgb(&path).unwrap_or_else(|e| panic!("{e} (run scripts/setup.sh)"))
}

fn reference() -> serde_json::Value {
    let path = paths::data_dir().join("reference/mediapipe_hands.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/setup.sh)", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn estimator(model: ModelKind, variant: Variant, track: bool) -> Estimator {
    estimator_on(model, variant, track, Inference::default())
}

fn estimator_on(model: ModelKind, variant: Variant, track: bool, inference: Inference) -> Estimator {
    Estimator::new(
        EstimatorConfig {
            model,
            variant,
            track,
            inference,
            ..Default::default()
        },
        None,
    )
    .unwrap_or_else(|e| panic!("models load on {}: {e}", inference.label()))
}

fn run(est: &mut Estimator, img: &OwnedRgb) -> Vec<HandEstimate> {
    let k = Intrinsics::d435_like(img.width as u32, img.height as u32);
    est.estimate(&img.view(), None, &k).unwrap().0
}

fn mean_px_error(hand: &HandEstimate, reference: &serde_json::Value) -> f64 {
    let mut total = 0.0;
    for (i, kp) in hand.hand.keypoints_px.iter().enumerate() {
        let r = &reference["keypoints_px"][i];
        let (rx, ry) = (r[0].as_f64().unwrap(), r[1].as_f64().unwrap());
        total += ((f64::from(kp[0]) - rx).powi(2) + (f64::from(kp[1]) - ry).powi(2)).sqrt();
    }
    total / 21.0
}

#[test]
fn each_photo_has_one_hand_within_two_pixels_of_mediapipe_with_its_label() {
    let reference = reference();
    // every backend and precision this build has (ONNX Runtime; OpenVINO f32, bf16, bf16-palm
    // and mixed with the `openvino` feature)
    for (inference, model) in Inference::built_in()
        .into_iter()
        .flat_map(|i| [(i, ModelKind::Full), (i, ModelKind::Lite)])
    {
        let key = if model == ModelKind::Full { "full" } else { "lite" };
        let mut est = estimator_on(model, Variant::Depth, false, inference);
        let on = est.chosen().label();
        for name in ["handSrc.jpg", "handDst.jpg"] {
            for flipped in [false, true] {
                let img = if flipped {
                    photo(name).flipped()
                } else {
                    photo(name)
                };
                let ref_key = if flipped {
                    format!("{name} flipped")
                } else {
                    name.to_owned()
                };
                let expected = &reference[&ref_key][key]["hands"];
                assert_eq!(
                    expected.as_array().unwrap().len(),
                    1,
                    "MediaPipe sees one hand in {ref_key}"
                );
                let hands = run(&mut est, &img);
                assert_eq!(hands.len(), 1, "{ref_key} ({key}, {on}): exactly one hand");
                let hand = &hands[0];
                assert_eq!(
                    hand.hand.landmarks.label.as_str(),
                    expected[0]["label"].as_str().unwrap(),
                    "{ref_key} ({key}, {on})"
                );
                let err = mean_px_error(hand, &expected[0]);
                assert!(
                    err < 2.0,
                    "{ref_key} ({key}, {on}): mean keypoint error {err:.2} px"
                );
                // In f32 the models see MediaPipe's own input (its warp, to 8 bits), so only the
                // kernels' rounding is left between us: 0.00-0.01 px measured, 0.19 px (full)
                // and 0.56 px (lite) with a crop that interpolated in floating point.
                if [est.chosen().palm, est.chosen().landmark]
                    .iter()
                    .all(|i| i.precision == Precision::F32)
                {
                    assert!(
                        err < 0.1,
                        "{ref_key} ({key}, {on}): {err:.3} px from MediaPipe in f32: the crop is not MediaPipe's"
                    );
                }
                assert!(hand.hand.landmarks.presence > 0.5);
            }
        }
    }
}

/// What runs by default here (`auto`, decided on this machine: OpenVINO where it is installed,
/// else ONNX Runtime; `mixed` where the CPU has bf16, else f32) finds the keypoints MediaPipe
/// finds within half a pixel on average over the photos and their mirrors (and within a pixel
/// on each; f32 is 0.00-0.01 px off, mixed 0.16-0.34 px, bf16 throughout 0.6-0.8 px).
#[test]
fn the_default_inference_is_within_half_a_pixel_of_mediapipe() {
    let reference = reference();
    let mut est = estimator_on(ModelKind::Full, Variant::Depth, false, Inference::threads(1));
    let on = format!("{} ({})", est.chosen().label(), est.chosen().why);
    let mut errors = Vec::new();
    for name in ["handSrc.jpg", "handDst.jpg"] {
        for flipped in [false, true] {
            let (img, key) = if flipped {
                (photo(name).flipped(), format!("{name} flipped"))
            } else {
                (photo(name), name.to_owned())
            };
            let hands = run(&mut est, &img);
            assert_eq!(hands.len(), 1, "{key} on {on}");
            let err = mean_px_error(&hands[0], &reference[&key]["full"]["hands"][0]);
            assert!(err <= 1.0, "{key} on {on}: mean keypoint error {err:.3} px");
            eprintln!("{key} on {on}: {err:.3} px from MediaPipe");
            errors.push(err);
        }
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    assert!(
        mean <= 0.5,
        "on {on}: {mean:.3} px from MediaPipe on average ({errors:.3?})"
    );
}

#[test]
fn flipping_a_photo_flips_the_label_and_the_physical_hand() {
    let mut est = estimator(ModelKind::Full, Variant::Depth, false);
    for name in ["handSrc.jpg", "handDst.jpg"] {
        let a = run(&mut est, &photo(name));
        let b = run(&mut est, &photo(name).flipped());
        assert_eq!(
            a[0].hand.landmarks.label.opposite(),
            b[0].hand.landmarks.label,
            "{name}"
        );
        assert_ne!(a[0].side, b[0].side, "{name}");
        // an ordinary (non-mirrored) camera: MediaPipe's "Right" is the operator's left hand
        let expected = if a[0].hand.landmarks.label.as_str() == "Right" {
            Side::Left
        } else {
            Side::Right
        };
        assert_eq!(a[0].side, expected);
    }
}

#[test]
fn a_photo_without_a_hand_gives_no_hand() {
    for (inference, model) in Inference::built_in()
        .into_iter()
        .flat_map(|i| [(i, ModelKind::Full), (i, ModelKind::Lite)])
    {
        let mut est = estimator_on(model, Variant::Depth, false, inference);
        assert!(run(&mut est, &photo("astra_color.jpg")).is_empty());
        assert!(run(&mut est, &photo("astra_color.jpg").flipped()).is_empty());
    }
}

#[test]
fn tracking_a_still_image_follows_mediapipes_video_mode_frame_by_frame() {
    let reference = reference();
    let k = Intrinsics::d435_like(640, 480);
    for name in ["handSrc.jpg", "handDst.jpg"] {
        let img = photo(name);
        let frames = reference[name]["video_full"].as_array().expect("video reference");
        let mut est = estimator(ModelKind::Full, Variant::Depth, true);
        for (i, expected) in frames.iter().enumerate() {
            let (hands, detected) = est.estimate(&img.view(), None, &k).unwrap();
            assert_eq!(
                hands.len(),
                1,
                "{name} frame {i}: the tracked hand and its new detection are one hand"
            );
            // with max_hands 2 and one hand tracked, the palm detector still looks for a second
            assert!(detected);
            let err = mean_px_error(&hands[0], &expected["hands"][0]);
            assert!(
                err < 2.0,
                "{name} frame {i}: {err:.2} px from MediaPipe's video mode"
            );
        }
    }
}

#[test]
fn with_every_wanted_hand_tracked_the_palm_detector_does_not_run() {
    let img = photo("handDst.jpg");
    let k = Intrinsics::d435_like(640, 480);
    let mut one = Estimator::new(
        EstimatorConfig {
            max_hands: 1,
            track: true,
            ..Default::default()
        },
        None,
    )
    .unwrap();
    let (_, detected) = one.estimate(&img.view(), None, &k).unwrap();
    assert!(detected);
    for _ in 0..3 {
        let (hands, detected) = one.estimate(&img.view(), None, &k).unwrap();
        assert!(!detected);
        assert_eq!(hands.len(), 1);
    }
    let blank = OwnedRgb {
        width: 640,
        height: 480,
        data: vec![90; 640 * 480 * 3],
    };
    let (hands, _) = one.estimate(&blank.view(), None, &k).unwrap();
    assert!(hands.is_empty(), "a lost hand is dropped");
    let (_, detected) = one.estimate(&img.view(), None, &k).unwrap();
    assert!(detected, "after a loss the palm detector runs again");
}

/// The distance at which the reference hand of `name`, at its size in the photo, would be for a
/// camera of focal length `f`: f * (metric palm) / (pixel palm), from MediaPipe's own output.
fn photo_distance(reference: &serde_json::Value, name: &str, f: f64) -> f64 {
    let hand = &reference[name]["full"]["hands"][0];
    let kp = |i: usize| {
        [
            hand["keypoints_px"][i][0].as_f64().unwrap(),
            hand["keypoints_px"][i][1].as_f64().unwrap(),
        ]
    };
    let w = |i: usize| {
        [
            hand["world_m"][i][0].as_f64().unwrap(),
            hand["world_m"][i][1].as_f64().unwrap(),
        ]
    };
    let (mut metric, mut pixels) = (0.0, 0.0);
    for (a, b) in [(0, 5), (0, 9), (0, 13), (0, 17), (5, 17)] {
        metric += ((w(a)[0] - w(b)[0]).powi(2) + (w(a)[1] - w(b)[1]).powi(2)).sqrt();
        pixels += ((kp(a)[0] - kp(b)[0]).powi(2) + (kp(a)[1] - kp(b)[1]).powi(2)).sqrt();
    }
    f * metric / pixels
}

/// The photo scaled to show its hand at `z` metres, on a 640x480 canvas; the camera has the
/// D435-like intrinsics. Returns the image and MediaPipe's wrist pixel mapped into it.
fn at_distance(name: &str, z: f64, reference: &serde_json::Value) -> (OwnedRgb, [f64; 2]) {
    let k = Intrinsics::d435_like(640, 480);
    let scale = photo_distance(reference, name, k.fx) / z;
    let (img, origin) =
        scaled_on_canvas(&photo(name), scale, 640, 480, 320.0, 240.0, [120, 120, 120]).unwrap();
    let wrist = &reference[name]["full"]["hands"][0]["keypoints_px"][0];
    let (u, v) = (
        wrist[0].as_f64().unwrap() * scale + origin[0],
        wrist[1].as_f64().unwrap() * scale + origin[1],
    );
    (img, [u, v])
}

/// A depth image of the hand's palm plane at the wrist depth `z` over the pasted photo (the palm
/// tilts as the hand's own keypoints say), a wall at 1.6 m elsewhere, with sensor-like noise.
fn palm_depth(est: &HandEstimate, z: f64, k: &Intrinsics, seed: u64) -> Vec<u16> {
    // plane z(u, v) = z + a (u - u0) + b (v - v0) fitted to the palm keypoints' relative depths
    let kp = est.hand.keypoints_px;
    let wm = est.hand.landmarks.world_m;
    let (u0, v0) = (f64::from(kp[0][0]), f64::from(kp[0][1]));
    let (mut suu, mut suv, mut svv, mut suz, mut svz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in [5usize, 9, 13, 17] {
        let (du, dv) = (f64::from(kp[i][0]) - u0, f64::from(kp[i][1]) - v0);
        let dz = f64::from(wm[i][2] - wm[0][2]);
        suu += du * du;
        suv += du * dv;
        svv += dv * dv;
        suz += du * dz;
        svz += dv * dz;
    }
    let det = suu * svv - suv * suv;
    let (a, b) = ((suz * svv - svz * suv) / det, (svz * suu - suz * suv) / det);
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let mut noise = || rand::Rng::random_range(&mut rng, -0.5..0.5);
    let _ = k;
    let mut depth = vec![1600u16; 640 * 480];
    for v in 0..480 {
        for u in 0..640 {
            let zz = z + a * (u as f64 - u0) + b * (v as f64 - v0);
            // the hand and its photo lie within 25 cm of the wrist: a generous hand region
            let near = ((u as f64 - u0).powi(2) + (v as f64 - v0).powi(2)).sqrt() < 4.0 * 0.09 * k.fx / z;
            if near {
                let sigma = 0.001 + 0.002 * zz * zz; // ~1 mm + 2 mm/m^2, like a D435
                depth[v * 640 + u] = ((zz + sigma * noise()) * 1000.0).round() as u16;
            }
        }
    }
    depth
}

/// The wrist's 3D position from depth, for a hand placed at a known distance. The truth is the
/// known distance along the ray of the wrist pixel the landmark model reports: this checks the
/// lifting to 3D; the pixel itself is checked against MediaPipe (within 2 px on the photos, and
/// here within 12 px of MediaPipe's wrist mapped into the rescaled image).
#[test]
fn the_wrist_is_recovered_within_a_centimetre_from_depth() {
    let reference = reference();
    let k = Intrinsics::d435_like(640, 480);
    let mut est = estimator(ModelKind::Full, Variant::Depth, false);
    for name in ["handSrc.jpg", "handDst.jpg"] {
        for z in [0.4, 0.55, 0.7, 0.85, 1.0] {
            let (img, [u, v]) = at_distance(name, z, &reference);
            let hands = est.estimate(&img.view(), None, &k).unwrap().0;
            assert_eq!(hands.len(), 1, "{name} at {z} m");
            let depth = palm_depth(&hands[0], z, &k, 7);
            let d = DepthImage {
                width: 640,
                height: 480,
                data: &depth,
                scale_m: 0.001,
            };
            let hands = est.estimate(&img.view(), Some(&d), &k).unwrap().0;
            let w = hands[0]
                .wrist
                .unwrap_or_else(|| panic!("{name} at {z} m: no wrist position"));
            let px = hands[0].hand.keypoints_px[0];
            let (pu, pv) = (f64::from(px[0]), f64::from(px[1]));
            assert!(
                ((pu - u).powi(2) + (pv - v).powi(2)).sqrt() < 12.0,
                "{name} at {z} m: wrist pixel ({pu}, {pv}) vs ({u}, {v})"
            );
            let truth = k.deproject(pu, pv, z);
            let err = ((w.position[0] - truth[0]).powi(2)
                + (w.position[1] - truth[1]).powi(2)
                + (w.position[2] - truth[2]).powi(2))
            .sqrt();
            assert!(
                err < 0.01,
                "{name} at {z} m: wrist off by {:.1} mm ({:?} vs {truth:?})",
                err * 1e3,
                w.position
            );
        }
    }
}

#[test]
fn holes_around_the_wrist_give_a_close_position_or_none() {
    let reference = reference();
    let k = Intrinsics::d435_like(640, 480);
    let mut est = estimator(ModelKind::Full, Variant::Depth, false);
    let mut reported = 0;
    for name in ["handSrc.jpg", "handDst.jpg"] {
        for z in [0.5, 0.8] {
            let (img, [u, v]) = at_distance(name, z, &reference);
            let hands = est.estimate(&img.view(), None, &k).unwrap().0;
            let mut depth = palm_depth(&hands[0], z, &k, 11);
            // a hole of 25 px radius around the wrist, and every 7th pixel dropped elsewhere
            for (i, d) in depth.iter_mut().enumerate() {
                let (pu, pv) = ((i % 640) as f64, (i / 640) as f64);
                if ((pu - u).powi(2) + (pv - v).powi(2)).sqrt() < 25.0 || i % 7 == 0 {
                    *d = 0;
                }
            }
            let d = DepthImage {
                width: 640,
                height: 480,
                data: &depth,
                scale_m: 0.001,
            };
            let hands = est.estimate(&img.view(), Some(&d), &k).unwrap().0;
            if let Some(w) = hands[0].wrist {
                let px = hands[0].hand.keypoints_px[0];
                let truth = k.deproject(f64::from(px[0]), f64::from(px[1]), z);
                let err = ((w.position[0] - truth[0]).powi(2)
                    + (w.position[1] - truth[1]).powi(2)
                    + (w.position[2] - truth[2]).powi(2))
                .sqrt();
                assert!(err < 0.02, "{name} at {z} m: wrist off by {:.1} mm", err * 1e3);
                reported += 1;
            }
        }
    }
    assert!(
        reported > 0,
        "the other palm keypoints still have depth: some position is expected"
    );
}

#[test]
fn the_monocular_variant_is_within_ten_percent_of_the_true_depth() {
    let reference = reference();
    let k = Intrinsics::d435_like(640, 480);
    let mut est = estimator(ModelKind::Full, Variant::Mono, false);
    for name in ["handSrc.jpg", "handDst.jpg"] {
        for z in [0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
            let (img, _) = at_distance(name, z, &reference);
            let hands = est.estimate(&img.view(), None, &k).unwrap().0;
            assert_eq!(hands.len(), 1, "{name} at {z} m");
            let w = hands[0].wrist.expect("mono always gives a position");
            assert_eq!(hands[0].depth_source, shared_types::hands::DepthSource::Mono);
            let rel = (w.position[2] - z).abs() / z;
            assert!(
                rel < 0.10,
                "{name} at {z} m: mono depth {:.3} m ({:.1}% off)",
                w.position[2],
                rel * 100.0
            );
        }
    }
}
