//! arm-bridge: drives the arm (the MuJoCo xArm7 by default) from end-effector commands.

use clap::Parser;

fn main() {
    stage_runtime::cli::run_main("arm-bridge", "warn", || {
        arm_bridge::cli::run(arm_bridge::cli::Cli::parse())
    });
}
