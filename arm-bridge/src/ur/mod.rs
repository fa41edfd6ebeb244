//! Universal Robots (CB3 and e-Series) over their published interfaces: RTDE ([`rtde`], port
//! 30004), URScript programs sent to the script ports, the dashboard server; `serve-ur`
//! ([`server`]) puts the simulated UR5e behind them, with the programs it runs by meaning
//! ([`program`]): ur-rtde's RTDE control script and the bridge's follower.

pub mod client;
pub mod pose;
pub mod program;
pub mod robotiq;
pub mod rtde;
pub mod server;

/// The follower's registers start here (the upper range, so ur-rtde's lower range stays free):
/// input doubles `+0..+5` the target pose, `+6` the gripper (0 open .. 1 closed; for the record: the gripper itself goes through the Robotiq URCap's socket); input ints
/// `+0` the watchdog counter (the bridge changes it every period), `+1` the mode; output int
/// `+0` is 1 while the watchdog has expired.
pub const FOLLOWER_REGISTERS: usize = 24;
/// Follower mode: hold where the arm is.
pub const FOLLOW_HOLD: i32 = 0;
/// Follower mode: track the target pose.
pub const FOLLOW_TRACK: i32 = 1;
/// Follower mode: end the program.
pub const FOLLOW_STOP: i32 = 2;

/// Why `serve-ur` could not serve.
#[derive(Debug, thiserror::Error)]
pub enum UrServeError {
    /// A port could not be bound.
    #[error(
        "cannot listen on {addr}: {source} (is a UR controller simulation or another serve-ur running?)"
    )]
    Bind {
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The simulation failed.
    #[error(transparent)]
    Backend(#[from] crate::backend::BackendError),
}
