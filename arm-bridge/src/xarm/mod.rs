//! A real UFACTORY xArm over its controller's own protocol ([`protocol`]): the driver that
//! drives one ([`client::XArm`], an [`crate::backend::ArmBackend`] behind the same gate as the
//! simulation), and the simulated arm behind the same sockets ([`controller`], [`server`]:
//! `arm-bridge serve-xarm`) that the vendor's SDK and the driver are tested against.

pub mod client;
pub mod controller;
pub mod protocol;
pub mod server;
