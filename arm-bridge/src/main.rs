//! arm-bridge: drives the arm (the MuJoCo xArm7 by default) from end-effector commands.

use clap::Parser;

fn main() {
    // MuJoCo's messages into this process's log, not a MUJOCO_LOG.TXT where it was started.
    // SAFETY: no thread uses MuJoCo yet.
    unsafe { arm_bridge::mujoco_log::install() };
    stage_runtime::cli::run_main("arm-bridge", "warn", || {
        arm_bridge::cli::run(arm_bridge::cli::Cli::parse())
    });
}
