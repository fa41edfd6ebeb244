//! The command line of camera-node: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::publish::PublishOptions;
use crate::synthetic::closed_loop::{Params, Scaling};
use crate::synthetic::operator::{Performance, TaskSpec};
use crate::SourceSpec;
use anyhow::{bail, Result};
use clap::Parser;
use stage_config::CameraConfig;
use std::path::PathBuf;
use task_scenes::Task;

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
    /// What to publish and how: the stage configuration the supervisor hands over.
    #[command(flatten)]
    camera: CameraConfig,
    /// Read the stream's settings from this JSON file instead of the flags (how the supervisor
    /// hands them over; it keeps the file in the run folder).
    #[arg(long, value_name = "FILE")]
    stage_config: Option<PathBuf>,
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

/// Runs what `cli` asks for.
pub fn run(cli: Cli) -> Result<()> {
    let camera = stage_config::handover::resolve(cli.stage_config.as_deref(), cli.camera.clone())?;
    if let Some(rate) = camera.rate_hz {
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
    let task = match camera.task {
        None => None,
        Some(task) => {
            if camera.performance != Performance::FollowWizard {
                bail!("--task needs --performance follow-wizard: the operator does the task once calibrated");
            }
            let ok = |a: f64| a.is_finite() && a > 0.0 && a <= 2.0;
            if !ok(camera.alpha_coarse) || !ok(camera.alpha_fine) || !camera.constant_alpha.is_none_or(ok) {
                bail!("alphas must be in (0, 2]");
            }
            if !(camera.time_limit_s > 0.0 && camera.time_limit_s.is_finite()) {
                bail!(
                    "--time-limit must be a positive number of seconds, got {}",
                    camera.time_limit_s
                );
            }
            if task == Task::DualArm && camera.constant_alpha.is_none() {
                bail!("--task dual-arm: give --constant-alpha, the correspondence's dual_arm.alpha (dual-arm mode has one alpha for both arms)");
            }
            let scaling = match camera.constant_alpha {
                Some(a) => Scaling::Constant(a),
                None => Scaling::Dynamic {
                    coarse: camera.alpha_coarse,
                    fine: camera.alpha_fine,
                },
            };
            Some(TaskSpec {
                task,
                scaling,
                params: Params {
                    seed: camera.operator_seed,
                    time_limit_s: camera.time_limit_s,
                    ..Params::default()
                },
            })
        }
    };
    let mut source = crate::open(&SourceSpec {
        source: camera.source,
        file: camera.file.clone(),
        device: camera.device.clone(),
        size: camera.size,
        performance: camera.performance,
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
    let node = transport::TeleopNode::new("camera-node")?;
    crate::publish::run(
        &node,
        source.as_mut(),
        PublishOptions {
            rate_hz: camera.rate_hz,
            looping: camera.looping,
            max_frames: cli.frames,
            log_every_s: cli.log_every.max(0.5),
            mirrored: camera.mirrored,
            service: match cli.stream {
                Stream::Operator => transport::services::FRAMES,
                Stream::Wrist => transport::services::ROBOT_WRIST_FRAMES,
                Stream::Tripod => transport::services::ROBOT_TRIPOD_FRAMES,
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
