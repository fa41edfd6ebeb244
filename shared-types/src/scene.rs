//! The simulated scene as it stands: MuJoCo's joint coordinates (`qpos`: the arms, their
//! grippers' fingers, the task's objects and fixtures), which the simulated arm bridge publishes
//! for the process that draws the robot's cameras (render-node). Rendering runs in a process of
//! its own so that a fault in the renderer (Mesa, OpenGL) can never take the arm down.

use crate::message::{MessageError, MessageHeader};
use crate::zero_copy::zero_copy_send;

/// The most joint coordinates a scene has (two xArm7 with their grippers and the container: 33).
pub const MAX_QPOS: usize = 96;

/// One instant of the simulated scene.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct SceneState {
    /// Unframed; `capture_time_ns` is when the physics was at this state (CLOCK_MONOTONIC).
    pub header: MessageHeader,
    /// Which scene (the arm bridge's and the render node's builds must agree): a hash of the
    /// robot, the task and the number of arms.
    pub scene_id: u64,
    /// Simulated time, ns since the bridge started.
    pub sim_time_ns: u64,
    /// How many entries of `qpos` are in use.
    pub nq: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// The joint coordinates, in MuJoCo's order.
    pub qpos: [f64; MAX_QPOS],
}

zero_copy_send!(SceneState { header, scene_id, sim_time_ns, nq, reserved, qpos } as "rgbd_teleop::SceneState::v1");

impl Default for SceneState {
    fn default() -> Self {
        Self {
            header: MessageHeader::unframed(),
            scene_id: 0,
            sim_time_ns: 0,
            nq: 0,
            reserved: 0,
            qpos: [0.0; MAX_QPOS],
        }
    }
}

impl SceneState {
    /// The state `qpos` of scene `scene_id` at simulated time `sim_time_ns`, captured at
    /// `capture_ns`; `None` when the scene has more than [`MAX_QPOS`] coordinates.
    pub fn new(scene_id: u64, sim_time_ns: u64, capture_ns: u64, qpos: &[f64]) -> Option<Self> {
        if qpos.len() > MAX_QPOS {
            return None;
        }
        let mut s = Self {
            scene_id,
            sim_time_ns,
            nq: qpos.len() as u32,
            ..Default::default()
        };
        s.header.capture_time_ns = capture_ns;
        s.qpos[..qpos.len()].copy_from_slice(qpos);
        Some(s)
    }

    /// The joint coordinates in use.
    pub fn qpos(&self) -> &[f64] {
        &self.qpos[..(self.nq as usize).min(MAX_QPOS)]
    }

    /// Checks version, count and numbers.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        if self.nq as usize > MAX_QPOS {
            return Err(MessageError::InvalidField {
                field: "nq",
                value: u64::from(self.nq),
            });
        }
        if !self.qpos().iter().all(|q| q.is_finite()) {
            return Err(MessageError::NotFinite { field: "qpos" });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_state_keeps_its_coordinates_and_refuses_what_does_not_fit() {
        let q: Vec<f64> = (0..33).map(|i| i as f64 * 0.1).collect();
        let s = SceneState::new(7, 1_000, 2_000, &q).unwrap();
        assert_eq!(s.qpos(), &q[..]);
        assert_eq!((s.scene_id, s.header.capture_time_ns), (7, 2_000));
        s.validate().unwrap();
        assert!(SceneState::new(7, 0, 0, &[0.0; MAX_QPOS + 1]).is_none());
        let mut bad = s;
        bad.qpos[3] = f64::NAN;
        assert_eq!(bad.validate(), Err(MessageError::NotFinite { field: "qpos" }));
        bad.nq = MAX_QPOS as u32 + 1;
        assert!(bad.validate().is_err());
    }
}
