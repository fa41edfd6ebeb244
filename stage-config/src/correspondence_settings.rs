//! correspondence-node's settings: one TOML table (or the same as JSON in the supervisor's
//! hand-over), every key documented, a typo an error. Here, in a crate every side may depend on,
//! so the supervisor can hand them over whole instead of writing a file of text.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use shared_types::command::FrameKind;

/// The wrist-camera frame {wcf} in the robot base frame: where the end effector starts and
/// how the operator's axes map onto the robot's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WcfPose {
    /// Origin of {wcf} in the base frame, metres (the end effector's home).
    pub translation_m: [f64; 3],
    /// Orientation of {wcf} in the base frame as roll, pitch, yaw (degrees, about x, y, z).
    pub rpy_deg: [f64; 3],
    /// End-effector orientation at home, roll, pitch, yaw in the base frame (degrees).
    pub home_rpy_deg: [f64; 3],
}

impl Default for WcfPose {
    fn default() -> Self {
        // In front of the arm at table height plus 25 cm; {wcf} axes = base axes; gripper down.
        Self {
            translation_m: [0.40, 0.0, 0.25],
            rpy_deg: [0.0, 0.0, 0.0],
            home_rpy_deg: [180.0, 0.0, 0.0],
        }
    }
}

fn rpy(d: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(d[0].to_radians(), d[1].to_radians(), d[2].to_radians())
}

impl WcfPose {
    /// wT_wcf.
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation_m), rpy(self.rpy_deg))
    }

    /// The end effector's home orientation.
    pub fn home_rotation(&self) -> UnitQuaternion<f64> {
        rpy(self.home_rpy_deg)
    }
}

/// Dynamic motion scaling (the paper's left-hand alpha switch and clutch).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScalingConfig {
    /// Alpha while the left hand is high (coarse, fast motion).
    pub alpha_coarse: f64,
    /// Alpha while the left hand is low (fine motion).
    pub alpha_fine: f64,
    /// The left wrist is "low" when its camera-frame y (pointing down) exceeds this, metres.
    pub low_y_m: f64,
    /// Hysteresis band around `low_y_m`, metres (half on each side).
    pub low_band_m: f64,
    /// Clutch (alpha 0): left thumb-tip to pinky-tip image distance, over hand size, below this.
    pub clutch_on_below: f64,
    /// The clutch releases above this.
    pub clutch_off_above: f64,
    /// The clutch holds at the first frame below `clutch_on_below` but releases only once the
    /// ratio has stayed above `clutch_off_above` (or the left hand out of sight) this long,
    /// seconds: a flicker of the pinched fingertips neither moves the arm nor resets its
    /// origin. 0 releases at the first such frame.
    pub clutch_release_s: f64,
    /// Alpha when no left hand is seen.
    pub alpha_without_left_hand: f64,
    /// One alpha whatever the left hand does: no fine mode and no clutch (the paper's
    /// ablation of dynamic scaling). Unset: dynamic scaling.
    pub constant_alpha: Option<f64>,
}

impl Default for ScalingConfig {
    fn default() -> Self {
        Self {
            alpha_coarse: 0.3,
            alpha_fine: 0.02,
            low_y_m: 0.10,
            low_band_m: 0.04,
            clutch_on_below: 0.35,
            clutch_off_above: 0.55,
            // a pick-and-place demo: 39 engagements for 36 clutches, against 78 without
            clutch_release_s: 0.09,
            alpha_without_left_hand: 0.3,
            constant_alpha: None,
        }
    }
}

/// The gripper from the right thumb-tip to index-tip distance over hand size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Closes below this ratio.
    pub close_below: f64,
    /// Opens above this ratio.
    pub open_above: f64,
    /// The ratio must stay past a threshold this long before the gripper follows, seconds
    /// (four frames at 30 Hz): a keypoint flicker of a frame or two neither drops what the
    /// gripper holds nor closes it early. 0 follows every frame.
    pub confirm_s: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        // Measured on warped photos: pinched <= 0.23, open >= 0.88.
        Self {
            close_below: 0.35,
            open_above: 0.55,
            confirm_s: 0.09,
        }
    }
}

/// Limits applied to every target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Workspace box minimum corner in the base frame, metres.
    pub workspace_min_m: [f64; 3],
    /// Workspace box maximum corner, metres.
    pub workspace_max_m: [f64; 3],
    /// Largest target step between two updates, metres.
    pub max_step_m: f64,
    /// A right wrist jumping more than this between frames is a handedness flip or a tracking
    /// error, metres; such frames are ignored.
    pub max_wrist_jump_m: f64,
    /// After this many ignored frames in a row, the new position is accepted (with a reset).
    pub max_ignored_frames: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            workspace_min_m: [0.15, -0.45, -0.10],
            workspace_max_m: [0.75, 0.45, 0.60],
            max_step_m: 0.03,
            max_wrist_jump_m: 0.15,
            max_ignored_frames: 5,
        }
    }
}

/// Second arm, driven by the left hand (the paper's two-arm task).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DualArmConfig {
    /// On: the left hand drives arm 1, without dynamic scaling.
    pub enabled: bool,
    /// The fixed alpha of both arms in dual-arm mode.
    pub alpha: f64,
    /// {wcf} of the second arm in its own base frame.
    pub wcf: WcfPose,
}

impl Default for DualArmConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            alpha: 0.3,
            wcf: WcfPose::default(),
        }
    }
}

/// Every setting of the correspondence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Cartesian or oblique operator frame (the paper prefers oblique: repeatable motion).
    pub frame: FrameKind,
    /// Keep the end effector's orientation fixed (position-only teleoperation).
    pub lock_orientation: bool,
    /// {wcf} of the (first) arm.
    pub wcf: WcfPose,
    /// Dynamic motion scaling.
    pub scaling: ScalingConfig,
    /// Gripper gesture.
    pub gripper: GripperConfig,
    /// Safety limits.
    pub safety: SafetyConfig,
    /// Smoothing of wrist positions.
    pub position_filter: OneEuroConfig,
    /// Smoothing of wrist orientations.
    pub rotation_filter: OneEuroConfig,
    /// Dual-arm mode.
    pub dual_arm: DualArmConfig,
    /// Calibration stroke limits.
    pub strokes: StrokeLimits,
    /// The calibration wizard's countdown and recording lengths.
    pub wizard: WizardTiming,
    /// Seconds without hand poses after which the command says Hold.
    pub stale_after_s: f64,
    /// A hand (re)acquired drives its arm only once it has been tracked this long, seconds;
    /// the arm holds meanwhile. The origin and the filters start from a settled hand, not from
    /// the tracker's first frames (landmarks from a detection crop: a wrist orientation ~17°
    /// off was seen, which the arm then swung through as the filter caught up).
    pub settle_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            frame: FrameKind::Oblique,
            lock_orientation: false,
            wcf: WcfPose::default(),
            scaling: ScalingConfig::default(),
            gripper: GripperConfig::default(),
            safety: SafetyConfig::default(),
            position_filter: OneEuroConfig::default(),
            rotation_filter: OneEuroConfig::default(),
            dual_arm: DualArmConfig::default(),
            strokes: StrokeLimits::default(),
            wizard: WizardTiming::default(),
            stale_after_s: 0.3,
            settle_s: 0.1,
        }
    }
}

/// A setting holds a value that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value} is invalid: {expected}")]
pub struct ConfigError {
    /// The key, as in the TOML file.
    pub key: &'static str,
    /// The value found.
    pub value: String,
    /// What it must be.
    pub expected: &'static str,
}

fn check(
    ok: bool,
    key: &'static str,
    value: impl std::fmt::Debug,
    expected: &'static str,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError {
            key,
            value: format!("{value:?}"),
            expected,
        })
    }
}

fn in_range(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

impl Config {
    /// Parses a TOML document; unknown keys are errors.
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// Checks every number: finite, in range, thresholds in order, a workspace box that is one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            in_range(self.stale_after_s, 0.01, 10.0),
            "stale_after_s",
            self.stale_after_s,
            "0.01..10 seconds",
        )?;
        check(
            in_range(self.settle_s, 0.0, 1.0),
            "settle_s",
            self.settle_s,
            "seconds, 0..1",
        )?;
        let s = &self.scaling;
        for (key, v) in [
            ("scaling.alpha_coarse", s.alpha_coarse),
            ("scaling.alpha_fine", s.alpha_fine),
            ("scaling.alpha_without_left_hand", s.alpha_without_left_hand),
            ("dual_arm.alpha", self.dual_arm.alpha),
            ("scaling.constant_alpha", s.constant_alpha.unwrap_or(0.3)),
        ] {
            check(in_range(v, 0.0, 10.0), key, v, "an alpha in 0..10")?;
        }
        check(
            in_range(s.low_y_m, -2.0, 2.0),
            "scaling.low_y_m",
            s.low_y_m,
            "a camera-frame height in -2..2 m",
        )?;
        check(
            in_range(s.low_band_m, 0.0, 1.0),
            "scaling.low_band_m",
            s.low_band_m,
            "0..1 m",
        )?;
        check(
            in_range(s.clutch_on_below, 0.0, 5.0) && in_range(s.clutch_off_above, s.clutch_on_below, 5.0),
            "scaling.clutch_on_below/clutch_off_above",
            (s.clutch_on_below, s.clutch_off_above),
            "hand-size ratios with on_below <= off_above",
        )?;
        check(
            in_range(s.clutch_release_s, 0.0, 1.0),
            "scaling.clutch_release_s",
            s.clutch_release_s,
            "seconds, 0..1",
        )?;
        let g = &self.gripper;
        check(
            in_range(g.close_below, 0.0, 5.0) && in_range(g.open_above, g.close_below, 5.0),
            "gripper.close_below/open_above",
            (g.close_below, g.open_above),
            "hand-size ratios with close_below <= open_above",
        )?;
        check(
            in_range(g.confirm_s, 0.0, 1.0),
            "gripper.confirm_s",
            g.confirm_s,
            "seconds, 0..1",
        )?;
        let f = &self.safety;
        let boxed = (0..3).all(|i| {
            f.workspace_min_m[i].is_finite()
                && f.workspace_max_m[i].is_finite()
                && f.workspace_min_m[i] < f.workspace_max_m[i]
        });
        check(
            boxed,
            "safety.workspace_min_m/workspace_max_m",
            (f.workspace_min_m, f.workspace_max_m),
            "finite corners with min < max on every axis",
        )?;
        check(
            in_range(f.max_step_m, 1e-4, 0.5),
            "safety.max_step_m",
            f.max_step_m,
            "0.0001..0.5 m",
        )?;
        check(
            in_range(f.max_wrist_jump_m, 0.01, 2.0),
            "safety.max_wrist_jump_m",
            f.max_wrist_jump_m,
            "0.01..2 m",
        )?;
        for (key, c) in [
            ("position_filter", &self.position_filter),
            ("rotation_filter", &self.rotation_filter),
        ] {
            let ok = in_range(c.min_cutoff_hz, 1e-3, 1e3)
                && in_range(c.beta, 0.0, 1e3)
                && in_range(c.d_cutoff_hz, 1e-3, 1e3);
            check(ok, key, c, "cut-offs in 0.001..1000 Hz and beta in 0..1000")?;
        }
        let k = &self.strokes;
        check(
            k.min_samples >= 2,
            "strokes.min_samples",
            k.min_samples,
            "at least 2",
        )?;
        check(
            in_range(k.min_length_m, 0.0, 2.0),
            "strokes.min_length_m",
            k.min_length_m,
            "0..2 m",
        )?;
        check(
            in_range(k.min_inlier_ratio, 0.0, 1.0),
            "strokes.min_inlier_ratio",
            k.min_inlier_ratio,
            "0..1",
        )?;
        check(
            in_range(k.inlier_tolerance_m, 1e-4, 0.5),
            "strokes.inlier_tolerance_m",
            k.inlier_tolerance_m,
            "0.0001..0.5 m",
        )?;
        check(
            in_range(k.min_axis_angle_deg, 0.0, 89.0),
            "strokes.min_axis_angle_deg",
            k.min_axis_angle_deg,
            "0..89 degrees",
        )?;
        check(
            (1..=100_000).contains(&k.ransac_iterations),
            "strokes.ransac_iterations",
            k.ransac_iterations,
            "1..100000",
        )?;
        check(
            in_range(self.wizard.countdown_s, 0.0, 30.0),
            "wizard.countdown_s",
            self.wizard.countdown_s,
            "0..30 s",
        )?;
        check(
            in_range(self.wizard.stroke_s, 0.5, 30.0),
            "wizard.stroke_s",
            self.wizard.stroke_s,
            "0.5..30 s",
        )?;
        Ok(())
    }
}

/// Limits a stroke must meet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrokeLimits {
    /// Fewest samples in a stroke.
    pub min_samples: usize,
    /// Shortest stroke (extent of its inliers along the line), metres.
    pub min_length_m: f64,
    /// Smallest fraction of samples within `inlier_tolerance_m` of the line.
    pub min_inlier_ratio: f64,
    /// Distance from the line within which a sample is an inlier, metres.
    pub inlier_tolerance_m: f64,
    /// Smallest angle between two fitted axes, degrees.
    pub min_axis_angle_deg: f64,
    /// RANSAC iterations per stroke.
    pub ransac_iterations: usize,
}

impl Default for StrokeLimits {
    fn default() -> Self {
        Self {
            min_samples: 15,
            min_length_m: 0.10,
            min_inlier_ratio: 0.6,
            inlier_tolerance_m: 0.015,
            min_axis_angle_deg: 30.0,
            ransac_iterations: 300,
        }
    }
}

/// Filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OneEuroConfig {
    /// Off: values pass through.
    pub enabled: bool,
    /// Cut-off at rest, Hz.
    pub min_cutoff_hz: f64,
    /// Cut-off increase per unit of speed.
    pub beta: f64,
    /// Cut-off of the speed estimate, Hz.
    pub d_cutoff_hz: f64,
}

impl Default for OneEuroConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_cutoff_hz: 1.0,
            beta: 0.5,
            d_cutoff_hz: 1.0,
        }
    }
}

/// Countdown and recording lengths (the operator's request may override them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WizardTiming {
    /// Seconds of countdown before each stroke.
    pub countdown_s: f64,
    /// Seconds each stroke is recorded.
    pub stroke_s: f64,
}

impl Default for WizardTiming {
    fn default() -> Self {
        Self {
            countdown_s: 3.0,
            stroke_s: 3.0,
        }
    }
}
