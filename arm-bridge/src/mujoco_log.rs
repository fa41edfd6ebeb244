//! MuJoCo's messages into the process's log (tracing, target `mujoco`) instead of a
//! MUJOCO_LOG.TXT in whatever folder the process was started from. One warning MuJoCo gives on
//! every start is only noise here and goes to debug: "Attaching a spec with an empty prefix may
//! prevent the model from being saved correctly" (the scene attaches a single arm's model, and
//! the UR5e's Robotiq, without a prefix, and never saves the model).

use mujoco_rs::mujoco_c::mjtLogLevel;
use mujoco_rs::wrappers::mj_logging::MjLogMessage;

/// Warnings that say nothing about this program's models.
const NOISE: &[&str] = &["Attaching a spec with an empty prefix"];

fn handler(message: &MjLogMessage) {
    let subject = message.subject();
    let body = message.body().unwrap_or_default();
    match message.level() {
        mjtLogLevel::mjLOG_ERROR => tracing::error!(target: "mujoco", "{subject} {body}"),
        mjtLogLevel::mjLOG_WARNING if NOISE.iter().any(|n| subject.starts_with(n)) => {
            tracing::debug!(target: "mujoco", "{subject}")
        }
        mjtLogLevel::mjLOG_WARNING => tracing::warn!(target: "mujoco", "{subject} {body}"),
        // (its info is the compiler's timing table)
        mjtLogLevel::mjLOG_INFO => tracing::debug!(target: "mujoco", "{subject} {body}"),
        mjtLogLevel::mjLOG_DEBUG => tracing::debug!(target: "mujoco", "{subject} {body}"),
    }
}

/// Routes MuJoCo's messages into this process's log.
///
/// # Safety
/// No other thread may use MuJoCo yet: call it first thing in `main`.
pub unsafe fn install() {
    // SAFETY: the caller guarantees no other thread uses MuJoCo.
    unsafe { mujoco_rs::logging::set_log_handler(handler) };
}
