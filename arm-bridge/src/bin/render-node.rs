//! render-node: the simulated robot's wrist and tripod cameras, in a process of their own (see
//! `arm_bridge::render_node`).

use clap::Parser;

fn main() {
    // MuJoCo's messages into this process's log, as arm-bridge does.
    // SAFETY: no thread uses MuJoCo yet.
    unsafe { mujoco_rs::logging::install_logging_hook() };
    stage_runtime::cli::run_main("render-node", "warn", || {
        arm_bridge::render_node::run(arm_bridge::render_node::Cli::parse())
    });
}
