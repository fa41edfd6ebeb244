//! A Franka Research 3 over the Franka Control Interface, as libfranka drives it
//! ([`protocol`]: robot server version 10, the Franka Hand's version 3): the driver
//! ([`client::Franka`], an [`crate::backend::ArmBackend`] behind the same gate as the
//! simulation) with its 1 kHz loop on its own thread, fed through a lock-free slot
//! ([`handover`]) and moving within velocity, acceleration and jerk limits ([`motion`]), and
//! the hand on a thread of its own ([`hand`]). Tested against franky-sim, a MuJoCo server of
//! the same protocol.

pub mod client;
pub mod hand;
pub mod handover;
pub mod motion;
pub mod protocol;
