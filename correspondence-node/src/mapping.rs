//! The paper's position mapping (its six equations), from a camera-frame wrist position to the
//! end-effector position in the wrist-camera frame {wcf}, and from there to the robot base.
//!
//! - (1) cf_p = cfT_c * c_p (in the Cartesian operator frame)
//! - (2-4) measure numbers in the oblique frame {of}: m_x = <cf_p, n_yz> / <of_x, n_yz>, ...
//!   with n_yz = of_y x of_z etc. and of_i the fitted directions expressed in {cf}
//! - (5) wcf_p_e = alpha * [m_x, m_y, m_z] (oblique) or alpha * cf_p (Cartesian)
//! - (6) w_p_e = wT_wcf * wcf_p_e

use crate::calibration::Calibration;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use shared_types::command::FrameKind;

/// The operator frame of one calibration, ready to map positions.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorFrame {
    /// R: camera <- Cartesian operator frame.
    pub rotation: Matrix3<f64>,
    /// The oblique axes of_x, of_y, of_z expressed in {cf}.
    pub oblique_axes: [Vector3<f64>; 3],
    /// n_yz, n_xz, n_xy in {cf}.
    normals: [Vector3<f64>; 3],
    /// Calibration id.
    pub id: u64,
}

impl OperatorFrame {
    /// The frame of a calibration.
    pub fn new(cal: &Calibration) -> Self {
        let rotation = cal.rotation();
        let axes = cal.axes();
        let of = [0, 1, 2].map(|i| rotation.transpose() * axes.column(i));
        let normals = [of[1].cross(&of[2]), of[0].cross(&of[2]), of[0].cross(&of[1])];
        Self {
            rotation,
            oblique_axes: of,
            normals,
            id: cal.id,
        }
    }

    /// Equation 1: a camera-frame displacement from the origin, in {cf}.
    pub fn to_cf(&self, displacement_cam: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * displacement_cam
    }

    /// Equations 2-4: the oblique measure numbers of a point given in {cf}.
    pub fn measure_numbers(&self, p_cf: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| p_cf.dot(&self.normals[i]) / self.oblique_axes[i].dot(&self.normals[i]))
    }

    /// Equations 1-5: the end-effector displacement in {wcf} for a wrist displacement (camera
    /// frame) from the operator-frame origin.
    pub fn map(&self, displacement_cam: &Vector3<f64>, frame: FrameKind, alpha: f64) -> Vector3<f64> {
        let p_cf = self.to_cf(displacement_cam);
        match frame {
            FrameKind::Cartesian => alpha * p_cf,
            FrameKind::Oblique => alpha * self.measure_numbers(&p_cf),
        }
    }
}

/// Equation 6: a point in {wcf} in the robot base frame.
pub fn to_base(w_t_wcf: &Isometry3<f64>, p_wcf: &Vector3<f64>) -> Vector3<f64> {
    (w_t_wcf * Point3::from(*p_wcf)).coords
}
