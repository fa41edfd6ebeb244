//! camera-node: publishes RGB-D (or RGB) frames from a source, or dumps them to files.

use clap::Parser;

fn main() {
    stage_runtime::cli::run_main("camera-node", "info", || {
        camera_node::cli::run(camera_node::cli::Cli::parse())
    });
}
