//! teleop: run the rgbd-teleop pipeline, swap its pose node, calibrate, record, benchmark.

use clap::Parser;

fn main() {
    let cli = teleop::cli::Cli::parse();
    // RUST_LOG sets the stages' verbosity (they inherit it); the supervisor's own messages
    // (what it started, restarted, gave up on) stay at info unless RUST_LOG names `teleop`.
    if let Ok(filter) = std::env::var("RUST_LOG") {
        if !filter.contains("teleop") {
            std::env::set_var("RUST_LOG", format!("{filter},teleop=info"));
        }
    }
    if let Some(format) = cli.log_format() {
        // before any thread starts: the stages the supervisor launches inherit it
        std::env::set_var(stage_runtime::cli::LOG_FORMAT_ENV, format);
    }
    stage_runtime::cli::run_main("teleop", "info", || teleop::cli::run(cli));
}
