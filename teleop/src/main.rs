//! teleop: run the rgbd-teleop pipeline, swap its pose node, calibrate, record, benchmark.

use clap::Parser;

fn main() {
    shared_types::cli::run_main("teleop", "info", || teleop::cli::run(teleop::cli::Cli::parse()));
}
