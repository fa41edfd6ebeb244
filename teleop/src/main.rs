//! teleop: run the rgbd-teleop pipeline, swap its pose node, calibrate, record, benchmark.

use clap::Parser;

fn main() {
    let cli = teleop::cli::Cli::parse();
    if let Some(format) = cli.log_format() {
        // before any thread starts: the stages the supervisor launches inherit it
        std::env::set_var(stage_runtime::cli::LOG_FORMAT_ENV, format);
    }
    stage_runtime::cli::run_main("teleop", "info", || teleop::cli::run(cli));
}
