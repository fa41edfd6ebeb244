//! The operator-frame calibration as it crosses process boundaries: the file CAL.json that
//! correspondence-node writes and every other reader loads ([`Calibration::load`] is the only
//! reader, and it validates), and the messages of the calibration wizard (requests to the
//! correspondence, its status for the console and the synthetic operator).
//!
//! The fitting itself (RANSAC lines, SO(3) projection, closest point) is correspondence-node's.

use crate::message::Tag;
use crate::message::{MessageError, MessageHeader};
use crate::text::Text;
use crate::zero_copy::zero_copy_send;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The largest condition number of the oblique axes' matrix a calibration may have: beyond it
/// the axes are nearly coplanar and the oblique measure numbers blow up (a coplanar set is
/// singular). Orthogonal axes give 1; three axes 30 degrees apart pairwise give about 4.5.
pub const MAX_CONDITION_NUMBER: f64 = 10.0;

/// A robot axis the operator demonstrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, bytemuck::CheckedBitPattern)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Axis {
    /// The robot's x.
    X = 0,
    /// The robot's y.
    Y = 1,
    /// The robot's z.
    Z = 2,
}

impl crate::message::Tag for Axis {
    const FIELD: &'static str = "axis";
}

impl Axis {
    /// x, y, z.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// 'x', 'y' or 'z'.
    pub fn letter(self) -> char {
        ['x', 'y', 'z'][self as usize]
    }
}

impl std::fmt::Display for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.letter())
    }
}

/// A fitted stroke.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineFit {
    /// A point on the line (the inliers' centroid), camera frame, metres.
    pub point: [f64; 3],
    /// Unit direction, oriented from the stroke's start to its end.
    pub direction: [f64; 3],
    /// Fraction of samples that are inliers.
    pub inlier_ratio: f64,
    /// RMS distance of the inliers from the line, metres.
    pub rms_m: f64,
    /// Extent of the inliers along the line, metres.
    pub length_m: f64,
    /// Number of samples.
    pub samples: usize,
}

impl LineFit {
    /// How straight the stroke was: 1 - RMS distance from the line / length (1 = a perfect line).
    pub fn straightness(&self) -> f64 {
        if self.length_m > 0.0 {
            (1.0 - self.rms_m / self.length_m).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// A complete operator-frame calibration, as saved in CAL.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Identifier carried in every command: a hash of the frame's numbers ([`fingerprint`]).
    pub id: u64,
    /// p: the point closest to the three fitted lines, camera frame, metres.
    pub origin_cam: [f64; 3],
    /// R, row-major: its columns are the Cartesian operator frame's axes in the camera frame.
    pub rotation_cam_cf: [[f64; 3]; 3],
    /// Row-major: its columns are the fitted unit directions for x, y, z in the camera frame
    /// (the oblique frame's axes).
    pub axes_cam: [[f64; 3]; 3],
    /// Inlier ratio of the x, y and z strokes.
    pub inlier_ratio: [f64; 3],
    /// The line fits.
    pub strokes: [LineFit; 3],
    /// Angles between the fitted axes (xy, xz, yz), degrees: how far from orthogonal the
    /// operator's strokes were.
    pub axis_angles_deg: [f64; 3],
    /// RMS distance from p to the three lines, metres.
    pub origin_rms_m: f64,
}

/// A calibration file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationFileError {
    /// The file could not be read.
    #[error("cannot read the calibration {path}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a calibration.
    #[error("{path} is not a calibration written by `correspondence-node calibrate` ({reason})")]
    Format {
        /// The file.
        path: String,
        /// What the parser said.
        reason: String,
    },
    /// The file is a calibration that cannot work.
    #[error("{path} holds a calibration that cannot be used: {problem}; calibrate again")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        problem: CalibrationProblem,
    },
    /// The file could not be written.
    #[error("cannot write the calibration {path}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Why a calibration's numbers cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationProblem {
    /// NaN or infinite values.
    #[error("it holds non-finite numbers")]
    NotFinite,
    /// R is not a rotation.
    #[error("its rotation is not a proper rotation (det {det:.4}, orthonormality error {error:.1e})")]
    NotARotation {
        /// det(R).
        det: f64,
        /// max |R^T R - I|.
        error: f64,
    },
    /// An oblique axis is not a unit vector.
    #[error("its {axis} axis has length {length:.4}, not 1")]
    NotUnit {
        /// Which.
        axis: Axis,
        /// Its length.
        length: f64,
    },
    /// The oblique axes are (nearly) coplanar.
    #[error(
        "its axes are nearly coplanar (condition number {condition:.1}, at most {MAX_CONDITION_NUMBER} \
         allowed): the oblique frame would amplify hand noise without bound"
    )]
    NearlySingular {
        /// The condition number found.
        condition: f64,
    },
    /// The axes form a left-handed set: one stroke went the wrong way.
    #[error(
        "its axes form a left-handed frame: one stroke was made in the opposite direction \
         (e.g. z moved down instead of up)"
    )]
    LeftHanded,
    /// The id does not match the numbers (the file was edited).
    #[error(
        "its id {found:016x} does not match its numbers (expected {expected:016x}): the file was edited"
    )]
    IdMismatch {
        /// The id in the file.
        found: u64,
        /// The id of its numbers.
        expected: u64,
    },
}

/// Row-major array of a matrix.
pub fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// Matrix from a row-major array.
pub fn from_rows(r: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| r[i][j])
}

/// The condition number (largest / smallest singular value) of a matrix; infinite when singular.
pub fn condition_number(m: &Matrix3<f64>) -> f64 {
    let s = m.singular_values();
    let (max, min) = (s.max(), s.min());
    if min > 0.0 {
        max / min
    } else {
        f64::INFINITY
    }
}

/// FNV-1a over the frame's numbers (origin, then the oblique axes): the same calibration always
/// has the same id, never 0.
pub fn fingerprint(origin_cam: &[f64; 3], axes_cam: &[[f64; 3]; 3]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in origin_cam.iter().chain(axes_cam.iter().flatten()) {
        for b in v.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h.max(1)
}

/// Checks a frame's axes: finite, unit, right-handed, well conditioned (shared by the fitting
/// and [`Calibration::validate`]).
pub fn check_axes(axes: &Matrix3<f64>) -> Result<(), CalibrationProblem> {
    if !axes.iter().all(|v| v.is_finite()) {
        return Err(CalibrationProblem::NotFinite);
    }
    for axis in Axis::ALL {
        let length = axes.column(axis as usize).norm();
        if (length - 1.0).abs() > 1e-6 {
            return Err(CalibrationProblem::NotUnit { axis, length });
        }
    }
    let condition = condition_number(axes);
    if condition.is_nan() || condition > MAX_CONDITION_NUMBER {
        return Err(CalibrationProblem::NearlySingular { condition });
    }
    if axes.determinant() < 0.0 {
        return Err(CalibrationProblem::LeftHanded);
    }
    Ok(())
}

impl Calibration {
    /// R: camera <- Cartesian operator frame.
    pub fn rotation(&self) -> Matrix3<f64> {
        from_rows(&self.rotation_cam_cf)
    }

    /// The fitted directions as columns.
    pub fn axes(&self) -> Matrix3<f64> {
        from_rows(&self.axes_cam)
    }

    /// p.
    pub fn origin(&self) -> Vector3<f64> {
        Vector3::from(self.origin_cam)
    }

    /// Checks that the calibration can work: finite numbers, R a proper rotation, unit,
    /// right-handed and well-conditioned oblique axes, an id that matches the numbers.
    pub fn validate(&self) -> Result<(), CalibrationProblem> {
        let finite = self
            .origin_cam
            .iter()
            .chain(self.rotation_cam_cf.iter().flatten())
            .all(|v| v.is_finite());
        if !finite {
            return Err(CalibrationProblem::NotFinite);
        }
        let r = self.rotation();
        let det = r.determinant();
        let error = (r.transpose() * r - Matrix3::identity()).amax();
        if (det - 1.0).abs() > 1e-6 || error > 1e-6 {
            return Err(CalibrationProblem::NotARotation { det, error });
        }
        check_axes(&self.axes())?;
        let expected = fingerprint(&self.origin_cam, &self.axes_cam);
        if self.id != expected {
            return Err(CalibrationProblem::IdMismatch {
                found: self.id,
                expected,
            });
        }
        Ok(())
    }

    /// Reads and validates CAL.json.
    pub fn load(path: &Path) -> Result<Self, CalibrationFileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationFileError::Read {
            path: name.clone(),
            source,
        })?;
        let cal: Self = serde_json::from_str(&text).map_err(|e| CalibrationFileError::Format {
            path: name.clone(),
            reason: e.to_string(),
        })?;
        cal.validate()
            .map_err(|problem| CalibrationFileError::Invalid { path: name, problem })?;
        Ok(cal)
    }

    /// Writes CAL.json (to a temporary file first, then renamed: a reader never sees half).
    pub fn save(&self, path: &Path) -> Result<(), CalibrationFileError> {
        let err = |source| CalibrationFileError::Write {
            path: path.display().to_string(),
            source,
        };
        let json = serde_json::to_string_pretty(self).map_err(|e| err(std::io::Error::other(e)))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(err)?;
        }
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, json + "\n").map_err(err)?;
        std::fs::rename(&tmp, path).map_err(err)
    }
}

/// What the calibration wizard is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, bytemuck::CheckedBitPattern)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum WizardPhase {
    /// Not calibrating.
    Idle = 0,
    /// Counting down before recording `axis`'s stroke.
    Countdown = 1,
    /// Recording `axis`'s stroke.
    Recording = 2,
    /// Showing `axis`'s fit: accept or redo.
    Review = 3,
    /// Saved and in use.
    Done = 4,
    /// The last stroke or the whole calibration was refused (the message says why): redo.
    Refused = 5,
}

impl crate::message::Tag for WizardPhase {
    const FIELD: &'static str = "phase";
}

impl WizardPhase {}

/// What the operator (or the console) asks of the wizard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, bytemuck::CheckedBitPattern)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum WizardAction {
    /// Start a new calibration (x, y, then z).
    Start = 1,
    /// Accept the stroke under review (after z: fit, save and switch to the calibration).
    Accept = 2,
    /// Record the stroke under review (or the refused one) again.
    Redo = 3,
    /// Abandon the calibration; the previous one (if any) stays in use.
    Cancel = 4,
}

impl crate::message::Tag for WizardAction {
    const FIELD: &'static str = "action";
}

impl WizardAction {}

/// A request to the calibration wizard.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct CalibrationRequest {
    /// Header.
    pub header: MessageHeader,
    /// [`WizardAction`] tag.
    pub action: u8,
    /// Reserved, 0.
    pub reserved: [u8; 7],
    /// Identifies the request: a request sent several times is handled once.
    pub request_id: u64,
    /// Seconds of countdown before each stroke (Start; 0 = the wizard's default).
    pub countdown_s: f32,
    /// Seconds each stroke is recorded (Start; 0 = the wizard's default).
    pub stroke_s: f32,
}

zero_copy_send!(CalibrationRequest { header, action, reserved, request_id, countdown_s, stroke_s } as "rgbd_teleop::CalibrationRequest::v1");

impl CalibrationRequest {
    /// A request for `action`.
    pub fn new(action: WizardAction, request_id: u64) -> Self {
        Self {
            header: MessageHeader::unframed(),
            action: action as u8,
            request_id,
            ..Default::default()
        }
    }

    /// The decoded action.
    pub fn action(&self) -> Result<WizardAction, MessageError> {
        WizardAction::from_u8(self.action)
    }

    /// Checks version and tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        self.action()?;
        if !(self.countdown_s.is_finite() && self.stroke_s.is_finite()) {
            return Err(MessageError::NotFinite {
                field: "countdown_s/stroke_s",
            });
        }
        Ok(())
    }
}

/// One stroke's fit, as the wizard shows it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
pub struct StrokeSummary {
    /// 1 when the stroke was recorded and fitted.
    pub fitted: u8,
    /// 1 when the operator accepted it.
    pub accepted: u8,
    /// Reserved, 0.
    pub reserved: [u8; 2],
    /// Samples recorded.
    pub samples: u32,
    /// Fraction of samples on the fitted line.
    pub inlier_ratio: f32,
    /// 1 - RMS distance from the line / length.
    pub straightness: f32,
    /// Length of the stroke, metres.
    pub length_m: f32,
    /// Angles to the other two accepted axes (x: to y and z; y: to x and z; z: to x and y),
    /// degrees; 0 where the other is not fitted yet.
    pub angle_to_others_deg: [f32; 2],
    /// Fitted direction in the camera frame.
    pub direction_cam: [f32; 3],
}

zero_copy_send!(StrokeSummary {
    fitted,
    accepted,
    reserved,
    samples,
    inlier_ratio,
    straightness,
    length_m,
    angle_to_others_deg,
    direction_cam
});

/// The wizard's state, published by correspondence-node several times a second.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct CalibrationStatus {
    /// Header (the frame of the last hand pose seen).
    pub header: MessageHeader,
    /// [`WizardPhase`] tag.
    pub phase: u8,
    /// [`Axis`] tag of the stroke being counted down, recorded or reviewed.
    pub axis: u8,
    /// Reserved, 0.
    pub reserved: [u8; 6],
    /// The last request handled.
    pub request_id: u64,
    /// Seconds left of the countdown or the recording.
    pub seconds_left: f32,
    /// Seconds each stroke is recorded.
    pub stroke_s: f32,
    /// The fits so far.
    pub strokes: [StrokeSummary; 3],
    /// The calibration in use by the correspondence (0 = none).
    pub calibration_id: u64,
    /// What to do now, or why the stroke was refused and what to redo.
    pub message: Text<160>,
    /// Where the calibration in use was saved.
    pub path: Text<200>,
}

zero_copy_send!(CalibrationStatus { header, phase, axis, reserved, request_id, seconds_left, stroke_s, strokes, calibration_id, message, path } as "rgbd_teleop::CalibrationStatus::v1");

impl CalibrationStatus {
    /// The decoded phase.
    pub fn phase(&self) -> Result<WizardPhase, MessageError> {
        WizardPhase::from_u8(self.phase)
    }

    /// The decoded axis.
    pub fn axis(&self) -> Result<Axis, MessageError> {
        Axis::from_u8(self.axis)
    }

    /// Checks version and tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        self.phase()?;
        self.axis()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(axes: Matrix3<f64>) -> Calibration {
        let origin = [0.0, 0.1, 0.8];
        let axes_cam = rows(&axes);
        Calibration {
            id: fingerprint(&origin, &axes_cam),
            origin_cam: origin,
            rotation_cam_cf: rows(&Matrix3::identity()),
            axes_cam,
            inlier_ratio: [1.0; 3],
            strokes: [LineFit {
                point: [0.0; 3],
                direction: [1.0, 0.0, 0.0],
                inlier_ratio: 1.0,
                rms_m: 0.001,
                length_m: 0.2,
                samples: 30,
            }; 3],
            axis_angles_deg: [90.0; 3],
            origin_rms_m: 0.0,
        }
    }

    #[test]
    fn an_orthogonal_frame_is_valid_and_survives_a_save_and_load() {
        let cal = frame(Matrix3::identity());
        cal.validate().unwrap();
        let path = std::env::temp_dir().join(format!("cal-roundtrip-{}.json", std::process::id()));
        cal.save(&path).unwrap();
        assert_eq!(Calibration::load(&path).unwrap(), cal);
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn coplanar_reversed_and_edited_frames_are_refused() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // z = (x + y) / sqrt 2: in the xy plane
        let coplanar = Matrix3::new(1.0, 0.0, s, 0.0, 1.0, s, 0.0, 0.0, 0.0);
        assert!(matches!(
            frame(coplanar).validate(),
            Err(CalibrationProblem::NearlySingular { .. })
        ));
        let reversed = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert_eq!(frame(reversed).validate(), Err(CalibrationProblem::LeftHanded));
        let mut edited = frame(Matrix3::identity());
        edited.origin_cam[0] = 0.3;
        assert!(matches!(
            edited.validate(),
            Err(CalibrationProblem::IdMismatch { .. })
        ));
        let mut nan = frame(Matrix3::identity());
        nan.rotation_cam_cf[1][1] = f64::NAN;
        assert_eq!(nan.validate(), Err(CalibrationProblem::NotFinite));
    }
}
