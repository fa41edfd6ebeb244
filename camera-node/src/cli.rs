//! The command line of camera-node: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::publish::PublishOptions;
use crate::synthetic::closed_loop::{Params, Scaling};
use crate::synthetic::operator::{Performance, TaskSpec};
use crate::SourceSpec;
use anyhow::{bail, Result};
use clap::Parser;
use shared_types::config::CameraSource;
use shared_types::task::Task;
use std::path::PathBuf;

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop camera node: frames into shared memory (or files with --dump)",
    long_about = "rgbd-teleop camera node: publishes RGB-D (or RGB) frames on \
    rgbd-teleop/camera/frames, written in place in shared memory and stamped with their capture \
    time and the camera's session. Sources: the scripted operator made of real hand photos \
    (default, no camera needed), RealSense .bag recordings, the project's MCAP recordings, \
    webcams. --dump and --record write files instead of publishing."
)]
pub struct Cli {
    /// Where frames come from.
    #[arg(long, value_enum, default_value_t = CameraSource::Synthetic)]
    source: CameraSource,
    /// Input file (recordings).
    #[arg(long)]
    file: Option<PathBuf>,
    /// Stop after this many frames (0 = until the source ends, or forever with --loop).
    #[arg(long, default_value_t = 0)]
    frames: u64,
    /// Write the frames as PNG files (and intrinsics.json, gt.jsonl) into this folder instead
    /// of publishing them.
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Write the frames into an MCAP recording (Foxglove RawImage and CameraCalibration, zstd)
    /// instead of publishing them.
    #[arg(long, conflicts_with = "dump")]
    record: Option<PathBuf>,
    /// Publish at this rate (Hz) instead of the source's own.
    #[arg(long, allow_negative_numbers = true)]
    rate: Option<f64>,
    /// Start again at the end of the source.
    #[arg(long = "loop")]
    looping: bool,
    /// The camera delivers mirrored (selfie-view) images: marks every frame so, and pose-node
    /// reads handedness accordingly.
    #[arg(long)]
    mirrored: bool,
    /// How the synthetic operator performs: the fixed script, or following the calibration
    /// wizard's prompts (then the task once calibrated).
    #[arg(long, value_enum, default_value_t = Performance::Fixed)]
    performance: Performance,
    /// The synthetic operator performs this task closed loop once calibrated (with
    /// --performance follow-wizard): it watches the arm state and moves its hands to do the
    /// task (arm-bridge must run the same task's scene).
    #[arg(long, value_enum, requires = "performance")]
    task: Option<Task>,
    /// The correspondence's coarse alpha, as the operator knows it (--task).
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    alpha_coarse: f64,
    /// The correspondence's fine alpha, as the operator knows it (--task).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    alpha_fine: f64,
    /// The correspondence uses this one alpha (no fine mode, no clutch), as in the paper's
    /// ablation or in dual-arm mode (--task dual-arm needs it); the operator knows it (--task).
    #[arg(long, allow_negative_numbers = true)]
    constant_alpha: Option<f64>,
    /// Seed of the operator's tremor and motion errors (--task).
    #[arg(long, default_value_t = 7)]
    operator_seed: u64,
    /// The operator gives up the task after this many seconds (--task).
    #[arg(long, default_value_t = 240.0, allow_negative_numbers = true)]
    time_limit: f64,
    /// Webcam device for --source v4l2 (/dev/videoN or N).
    #[arg(long, default_value = "0")]
    device: String,
    /// Webcam frame size WxH.
    #[arg(long, default_value = "640x480", value_parser = shared_types::cli::parse_size)]
    size: (u32, u32),
    /// Which frame stream to publish: the operator camera (the pipeline's input) or a
    /// robot-space camera the console shows (a real arm's wrist or tripod camera).
    #[arg(long, value_enum, default_value_t = Stream::Operator)]
    stream: Stream,
    /// Write the scripted operator's calibration strokes (its true wrist positions along the
    /// robot's x, y and z) in the format `correspondence-node calibrate --samples` reads, and
    /// exit.
    #[arg(long, conflicts_with_all = ["dump", "record"])]
    strokes: Option<PathBuf>,
    /// Seconds between log lines.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    log_every: f64,
}

/// A frame stream.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Stream {
    /// rgbd-teleop/camera/frames: the operator camera.
    Operator,
    /// rgbd-teleop/robot/wrist/frames: the camera on the robot's wrist.
    Wrist,
    /// rgbd-teleop/robot/tripod/frames: the camera over the workspace.
    Tripod,
}

/// Runs the subcommand `cli` names.
pub fn run(cli: Cli) -> Result<()> {
    if let Some(rate) = cli.rate {
        if !(rate > 0.0 && rate.is_finite() && rate <= 1000.0) {
            bail!("--rate must be a number of frames per second in (0, 1000], got {rate}");
        }
    }
    if !(cli.log_every > 0.0 && cli.log_every.is_finite()) {
        bail!(
            "--log-every must be a positive number of seconds, got {}",
            cli.log_every
        );
    }
    if let Some(path) = &cli.strokes {
        let samples = crate::synthetic::script::Script::new().stroke_samples(60);
        std::fs::write(path, samples.to_string())
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
        println!("{}", serde_json::json!({ "strokes": path }));
        return Ok(());
    }
    let task = match cli.task {
        None => None,
        Some(task) => {
            if cli.performance != Performance::FollowWizard {
                bail!("--task needs --performance follow-wizard: the operator does the task once calibrated");
            }
            let ok = |a: f64| a.is_finite() && a > 0.0 && a <= 2.0;
            if !ok(cli.alpha_coarse) || !ok(cli.alpha_fine) || !cli.constant_alpha.is_none_or(ok) {
                bail!("alphas must be in (0, 2]");
            }
            if !(cli.time_limit > 0.0 && cli.time_limit.is_finite()) {
                bail!(
                    "--time-limit must be a positive number of seconds, got {}",
                    cli.time_limit
                );
            }
            if task == Task::DualArm && cli.constant_alpha.is_none() {
                bail!("--task dual-arm: give --constant-alpha, the correspondence's dual_arm.alpha (dual-arm mode has one alpha for both arms)");
            }
            let scaling = match cli.constant_alpha {
                Some(a) => Scaling::Constant(a),
                None => Scaling::Dynamic {
                    coarse: cli.alpha_coarse,
                    fine: cli.alpha_fine,
                },
            };
            Some(TaskSpec {
                task,
                scaling,
                params: Params {
                    seed: cli.operator_seed,
                    time_limit_s: cli.time_limit,
                    ..Params::default()
                },
            })
        }
    };
    let mut source = crate::open(&SourceSpec {
        source: cli.source,
        file: cli.file.clone(),
        device: cli.device.clone(),
        size: cli.size,
        performance: cli.performance,
        task,
    })?;
    let limit = if cli.frames == 0 { u64::MAX } else { cli.frames };
    if let Some(dir) = &cli.dump {
        let written = crate::dump::dump(source.as_mut(), limit, dir)?;
        println!("{}", serde_json::json!({ "dumped": written, "dir": dir }));
        return Ok(());
    }
    if let Some(path) = &cli.record {
        let written = crate::dump::record(source.as_mut(), limit, path)?;
        println!("{}", serde_json::json!({ "recorded": written, "file": path }));
        return Ok(());
    }
    let node = shared_types::transport::TeleopNode::new("camera-node")?;
    crate::publish::run(
        &node,
        source.as_mut(),
        PublishOptions {
            rate_hz: cli.rate,
            looping: cli.looping,
            max_frames: cli.frames,
            log_every_s: cli.log_every.max(0.5),
            mirrored: cli.mirrored,
            service: match cli.stream {
                Stream::Operator => shared_types::transport::services::FRAMES,
                Stream::Wrist => shared_types::transport::services::ROBOT_WRIST_FRAMES,
                Stream::Tripod => shared_types::transport::services::ROBOT_TRIPOD_FRAMES,
            },
        },
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
