//! pose-node: MediaPipe hands on ONNX Runtime, with the wrist in 3D.

use clap::Parser;

fn main() {
    stage_runtime::cli::run_main("pose-node", "info", || {
        pose_node::cli::run(pose_node::cli::Cli::parse())
    });
}
