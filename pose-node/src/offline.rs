//! pose-node on image files: `infer` (one image to JSON) and `calibrate-mono` (the monocular
//! constant C from an image with a known wrist depth).

use crate::estimator::{Estimator, EstimatorConfig, Variant};
use crate::image::{load_depth, load_rgb, DepthImage, OwnedRgb};
use crate::models::ModelKind;
use crate::output::{HandJson, ImageSize, InferOutput};
use anyhow::{bail, Context, Result};
use shared_types::frame::Intrinsics;
use std::path::Path;

/// A depth image file registered to a colour image of `rgb`'s size.
fn registered_depth(path: &Path, rgb: &OwnedRgb) -> Result<Vec<u16>> {
    let (w, h, data) = load_depth(path)?;
    if (w, h) != (rgb.width, rgb.height) {
        bail!(
            "depth image {} is {w}x{h} but the colour image is {}x{}: they must be registered",
            path.display(),
            rgb.width,
            rgb.height
        );
    }
    Ok(data)
}

/// The intrinsics given (checked against the image) or a RealSense D435-like camera's.
fn intrinsics_for(given: Option<Intrinsics>, rgb: &OwnedRgb) -> Result<Intrinsics> {
    let (w, h) = (rgb.width as u32, rgb.height as u32);
    let k = given.unwrap_or_else(|| Intrinsics::d435_like(w, h));
    k.validate_for(w, h)?;
    Ok(k)
}

fn check_depth_scale(depth_scale: f64) -> Result<()> {
    if !(depth_scale > 0.0 && depth_scale.is_finite() && depth_scale < 1.0) {
        bail!("--depth-scale must be a positive number of metres per unit below 1 (0.001 for a RealSense), got {depth_scale}");
    }
    Ok(())
}

/// The hands in one image file (and its registered depth image), as the CLI prints them.
pub fn infer(
    config: EstimatorConfig,
    models: Option<&Path>,
    image: &Path,
    depth: Option<&Path>,
    intrinsics: Option<Intrinsics>,
    depth_scale: f64,
) -> Result<InferOutput> {
    check_depth_scale(depth_scale)?;
    let rgb = load_rgb(image)?;
    let k = intrinsics_for(intrinsics, &rgb)?;
    let depth_data = depth.map(|p| registered_depth(p, &rgb)).transpose()?;
    let depth_img = depth_data.as_deref().map(|d| DepthImage {
        width: rgb.width,
        height: rgb.height,
        data: d,
        scale_m: depth_scale,
    });
    let mut est = Estimator::new(
        EstimatorConfig {
            track: false,
            ..config
        },
        models,
    )?;
    let (hands, _) = est.estimate(&rgb.view(), depth_img.as_ref(), &k)?;
    Ok(InferOutput {
        image: ImageSize {
            width: rgb.width,
            height: rgb.height,
        },
        hands: hands.iter().map(HandJson::from_estimate).collect(),
    })
}

/// The monocular constant C for the hand in `image`, whose wrist is at `distance` metres or at
/// the depth the registered `depth` image gives.
pub fn calibrate_mono(
    image: &Path,
    depth: Option<&Path>,
    distance: Option<f64>,
    intrinsics: Option<Intrinsics>,
    depth_scale: f64,
) -> Result<serde_json::Value> {
    check_depth_scale(depth_scale)?;
    if let Some(d) = distance {
        if !(d > 0.05 && d < 10.0) {
            bail!("--distance must be the wrist's distance from the camera in metres (0.05..10), got {d}");
        }
    }
    let rgb = load_rgb(image)?;
    let k = intrinsics_for(intrinsics, &rgb)?;
    let config = EstimatorConfig {
        model: ModelKind::Full,
        variant: Variant::Depth,
        max_hands: 1,
        track: false,
        ..Default::default()
    };
    let mut est = Estimator::new(config, None)?;
    let depth_data = depth.map(|p| registered_depth(p, &rgb)).transpose()?;
    let depth_img = depth_data.as_deref().map(|d| DepthImage {
        width: rgb.width,
        height: rgb.height,
        data: d,
        scale_m: depth_scale,
    });
    let (hands, _) = est.estimate(&rgb.view(), depth_img.as_ref(), &k)?;
    let hand = hands.first().context("no hand found in the image")?;
    let z = match (distance, hand.wrist) {
        (Some(d), _) => d,
        (None, Some(w)) => w.position[2],
        (None, None) => bail!("give --distance, or a --depth image with valid depth at the hand"),
    };
    let c = crate::wrist::calibrate_hand_size(&hand.hand.keypoints_px, &hand.hand.landmarks.world_m, &k, z)
        .context("the hand is too small in the image to calibrate")?;
    Ok(serde_json::json!({ "hand_size_c": c, "wrist_depth_m": z }))
}
