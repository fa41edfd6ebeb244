//! An SO-100/SO-101 follower over its Feetech servo bus ([`protocol`]: the STS3215's packets
//! and control table): the driver ([`client::So100`], an [`crate::backend::ArmBackend`] behind
//! the same gate as the simulation) on a serial device ([`bus`]), with LeRobot's calibration
//! files ([`calibration`]) and joint conventions ([`joints`]); and the simulated arm behind
//! simulated servos ([`servo`]) on a pseudo-terminal ([`server`]: `arm-bridge serve-so100`),
//! which Feetech's SDK and the driver are tested against.

pub mod bus;
pub mod calibration;
pub mod client;
pub mod joints;
pub mod protocol;
pub mod server;
pub mod servo;
