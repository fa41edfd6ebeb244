//! arm-bridge: drives the arm. Every command passes the arm's [`gate`] (refusals, holds, the
//! workspace box, a speed limit on targets), the same for every backend; then a backend moves
//! the arm ([`backend::ArmBackend`]). The default backend is a MuJoCo simulation of an xArm7
//! with its gripper ([`sim`]) driven the way the vendor's controller does it
//! ([`joint_controller`]: interpolated Cartesian setpoints, inverse kinematics ([`ik`]) on any
//! [`kinematics::Kinematics`], joint limits, PD with gravity compensation); [`xarm`] drives a
//! real xArm over UFACTORY's protocol and serves the simulation behind it. [`node`] wires a
//! [`bridge::Bridge`] to the streams.
#![warn(missing_docs)]

pub mod backend;
pub mod bench;
pub mod bridge;
pub mod cli;
pub mod demos;
pub mod feetech;
pub mod franka;
pub mod gate;
pub mod ik;
pub mod joint_controller;
pub mod kinematics;
pub mod mujoco_log;
pub mod node;
pub mod render_node;
pub mod robot;
pub mod sim;
pub mod ur;
pub mod xarm;
