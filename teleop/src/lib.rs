//! teleop: the supervisor. Launches the camera, pose-node, correspondence-node and arm-bridge,
//! restarts a stage that dies, swaps the pose node, watches every stream, records them,
//! benchmarks the pipeline stage by stage, runs the embedded demo and drives the calibration
//! wizard.
#![warn(missing_docs)]

pub mod ablation;
pub mod bench;
pub mod bench_recording;
pub mod calibrate;
pub mod certs;
pub mod cli;
pub mod config;
pub mod console;
pub mod contact_sheet;
pub mod demo;
pub mod link;
pub mod lock;
pub mod monitor;
pub mod preflight;
pub mod procstat;
pub mod record;
pub mod stages;
pub mod status;
pub mod supervise;
pub mod wizard_client;

/// A new folder for one run's logs and files.
pub fn run_dir(label: &str) -> std::path::PathBuf {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    stage_runtime::paths::home()
        .join("runs")
        .join(format!("{t}-{label}-{}", std::process::id()))
}
