//! correspondence-node: hand poses to end-effector commands (the paper's motion correspondence).

use clap::Parser;

fn main() {
    stage_runtime::cli::run_main("correspondence-node", "info", || {
        correspondence_node::cli::run(correspondence_node::cli::Cli::parse())
    });
}
