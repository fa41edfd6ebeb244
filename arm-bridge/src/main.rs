//! arm-bridge: drives the arm (the MuJoCo xArm7 by default) from end-effector commands.

use clap::Parser;

fn main() {
    // MuJoCo's messages into this stage's log (through `log`, which the logging set-up bridges
    // to tracing) instead of a MUJOCO_LOG.TXT in whatever folder the stage was started from.
    // SAFETY: no thread uses MuJoCo yet.
    unsafe { mujoco_rs::logging::install_logging_hook() };
    stage_runtime::cli::run_main("arm-bridge", "warn", || {
        arm_bridge::cli::run(arm_bridge::cli::Cli::parse())
    });
}
