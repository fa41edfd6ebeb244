//! What the bridge needs of an arm: take a checked setpoint and a gripper command, run one
//! control period, report the arm's state. The simulated arm ([`crate::sim::SimArm`]) and a
//! real arm's driver implement it; the command handling in front of it ([`crate::gate`]) is the
//! same for both.

use crate::gate::{Setpoint, Target};
use shared_types::arm::{ObjectPose, MAX_JOINTS};

/// One arm's state as the backend knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackendState {
    /// End-effector pose in the base frame.
    pub ee: Target,
    /// Joint positions (arm joints, then the gripper's drive joint), radians or metres.
    pub joints: [f64; MAX_JOINTS],
    /// Valid entries in `joints`.
    pub joint_count: usize,
    /// Gripper opening, 0 open .. 1 closed.
    pub gripper: f64,
    /// The backend could not reach the setpoint (beyond the arm's reach).
    pub unreachable: bool,
    /// Distance from the end effector to its target, metres.
    pub tracking_error_m: f64,
    /// A real arm's controller error code (0 = none); non-zero means a fault.
    pub error_code: u16,
    /// A real arm's controller warning code (0 = none).
    pub warning_code: u16,
}

/// A backend failed in a way the bridge cannot recover from by holding.
#[derive(Debug, thiserror::Error)]
#[error("{backend}: {message}")]
pub struct BackendError {
    /// Which backend.
    pub backend: &'static str,
    /// What went wrong, and what to do.
    pub message: String,
}

/// Sleeps until the next period starts (a real arm's driver paces itself with it); after a
/// long stall the schedule starts again from now rather than catching up in a burst.
pub fn wait_for_tick(next_tick: &mut std::time::Instant, period: std::time::Duration) {
    let now = std::time::Instant::now();
    if *next_tick > now {
        std::thread::sleep(*next_tick - now);
    }
    *next_tick = (*next_tick + period).max(std::time::Instant::now() - period);
}

/// The first address of `host`:`port`, for a real arm's driver (`backend` names it).
pub fn resolve(backend: &'static str, host: &str, port: u16) -> Result<std::net::SocketAddr, BackendError> {
    use std::net::ToSocketAddrs;
    let err = |message: String| BackendError { backend, message };
    (host, port)
        .to_socket_addrs()
        .map_err(|e| err(format!("cannot resolve {host}: {e}")))?
        .next()
        .ok_or_else(|| err(format!("{host} resolves to no address")))
}

/// An arm (or two) the bridge can drive.
pub trait ArmBackend {
    /// The backend's name in the status ("sim", "xarm").
    fn name(&self) -> &'static str;
    /// Number of arms.
    fn arm_count(&self) -> usize;
    /// Gives an arm its setpoint (checked by the gate) and its gripper command (0..1).
    fn set(&mut self, arm: usize, setpoint: Setpoint, gripper: f64);
    /// The capture time (CLOCK_MONOTONIC ns) of the frame the last command derives from: a
    /// real arm's driver measures how long a command takes to leave for the arm.
    fn command_captured(&mut self, _capture_ns: u64) {}
    /// Runs one control period (the simulation steps; a real arm's driver sends the setpoint).
    fn step(&mut self) -> Result<(), BackendError>;
    /// An arm's state after the last period.
    fn state(&self, arm: usize) -> BackendState;
    /// What a real arm's controller reports as wrong, by name (empty when nothing is).
    fn fault(&self, _arm: usize) -> String {
        String::new()
    }
    /// Controller time, seconds.
    fn time(&self) -> f64;
    /// Control period, seconds.
    fn period(&self) -> f64;
    /// The task's objects in arm 0's base frame, when the backend knows them (simulation).
    fn objects(&self) -> Vec<ObjectPose> {
        Vec::new()
    }
    /// The simulated scene as it stands, for the render node: its id
    /// ([`crate::sim::scene::scene_id`]) and MuJoCo's joint coordinates (a real arm: none).
    fn scene(&self) -> Option<(u64, &[f64])> {
        None
    }
    /// Whether the backend must be paced by the wall clock (a simulation; a real arm's driver
    /// paces itself on its socket).
    fn paced(&self) -> bool {
        true
    }
}
