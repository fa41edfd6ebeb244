//! correspondence-node: the paper's motion correspondence. Hand poses in, end-effector commands
//! out: the runtime-defined operator frame ([`calibration`]), the Cartesian and oblique mappings
//! ([`mapping`]), dynamic motion scaling, the clutch and the gripper ([`teleop`], [`gestures`]),
//! smoothing ([`filter`]), the calibration wizard ([`wizard`]), the arm's liveness ([`arm_watch`]).
//! The cores do no I/O; [`node`] wires them to the streams.
#![warn(missing_docs)]

pub mod arm_watch;
pub mod calibration;
pub mod cli;
pub mod config;
pub mod filter;
pub mod gestures;
pub mod mapping;
pub mod node;
pub mod offline;
pub mod teleop;
pub mod wizard;
