//! render-node: the simulated robot's wrist and tripod cameras, in a process of their own (see
//! `arm_bridge::render_node`).

use clap::Parser;

fn main() {
    // MuJoCo's messages into this process's log, not a MUJOCO_LOG.TXT where it was started.
    // SAFETY: no thread uses MuJoCo yet.
    unsafe { arm_bridge::mujoco_log::install() };
    stage_runtime::cli::run_main("render-node", "warn", || {
        arm_bridge::render_node::run(arm_bridge::render_node::Cli::parse())
    });
}
