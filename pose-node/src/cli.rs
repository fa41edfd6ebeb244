//! The command line of pose-node: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::estimator::{Estimator, EstimatorConfig, Variant};
use crate::models::{openvino_available, CpuInfo, Inference, InferenceBackend, Precision};
use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use shared_types::frame::Intrinsics;
use stage_config::PoseConfig;
use std::path::PathBuf;

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop pose node: 21 hand keypoints, handedness and the wrist in 3D",
    long_about = "rgbd-teleop pose node: MediaPipe's hand pipeline (palm detector, landmark model) \
    on ONNX Runtime. Per hand: 21 keypoints, handedness, the wrist's 3D position in the camera frame \
    (from the depth image, or from the hand's apparent size in the monocular variant) and its \
    orientation. `run` streams frames -> hand poses over shared memory."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The estimator's options, shared by the subcommands: the stage configuration the supervisor
/// hands over ([`stage_config::PoseConfig`]).
pub type EstimatorArgs = PoseConfig;

/// The estimator's settings of a pose configuration (frames are not mirrored unless said
/// otherwise).
fn estimator_config(args: &PoseConfig, mirrored: bool) -> Result<EstimatorConfig> {
    if !(args.hand_size_c > 0.1 && args.hand_size_c < 10.0) {
        bail!(
            "--hand-size-c must be a positive factor near 1 (0.1..10), got {}",
            args.hand_size_c
        );
    }
    Ok(EstimatorConfig {
        model: args.model,
        variant: args.variant,
        mirrored,
        hand_size_c: args.hand_size_c,
        max_hands: usize::from(args.max_hands),
        track: true,
        inference: Inference {
            backend: args.backend,
            precision: args.precision,
            threads: usize::from(args.threads),
        },
    })
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Stream: subscribe to camera frames, publish hand poses (stop with Ctrl-C). Whether a
    /// frame is mirrored (and so which hand is which) comes from its header.
    Run {
        /// The estimator's options.
        #[command(flatten)]
        estimator: EstimatorArgs,
        /// Read the estimator's options from this JSON file instead of the flags (how the
        /// supervisor hands them over; it keeps the file in the run folder).
        #[arg(long, value_name = "FILE")]
        stage_config: Option<PathBuf>,
        /// Seconds between rate/latency log lines.
        #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
        log_every: f64,
    },
    /// Run one image file and print the hands as one JSON object.
    Infer {
        /// Colour image (PNG or JPEG).
        #[arg(long)]
        image: PathBuf,
        /// Depth image registered to the colour image (16-bit PNG).
        #[arg(long)]
        depth: Option<PathBuf>,
        /// Colour intrinsics fx,fy,cx,cy in pixels (default: a RealSense D435-like camera).
        #[arg(long, value_parser = parse_intrinsics, allow_hyphen_values = true)]
        intrinsics: Option<Intrinsics>,
        /// Metres per depth unit.
        #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
        depth_scale: f64,
        /// The image is mirrored (a selfie view).
        #[arg(long)]
        mirrored: bool,
        /// The estimator's options.
        #[command(flatten)]
        estimator: EstimatorArgs,
    },
    /// Compute the monocular constant C from an image and a depth image (or a known distance).
    CalibrateMono {
        /// Colour image with the operator's right hand.
        #[arg(long)]
        image: PathBuf,
        /// Depth image registered to it.
        #[arg(long, conflicts_with = "distance")]
        depth: Option<PathBuf>,
        /// Known distance from the camera to the wrist, metres.
        #[arg(long, allow_negative_numbers = true)]
        distance: Option<f64>,
        /// Colour intrinsics fx,fy,cx,cy.
        #[arg(long, value_parser = parse_intrinsics, allow_hyphen_values = true)]
        intrinsics: Option<Intrinsics>,
        /// Metres per depth unit.
        #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
        depth_scale: f64,
    },
    /// List the inference backends and precisions this build can run (one per line, the
    /// default first, as decided on this machine), or with --check say what one asked for
    /// runs here ("<decided>\t<why>"; exit 1 and why if it cannot run).
    Backends {
        /// Check --backend/--precision instead of listing.
        #[arg(long)]
        check: bool,
        /// The backend to check.
        #[arg(long, value_enum, default_value_t = InferenceBackend::Auto)]
        backend: InferenceBackend,
        /// Its precision.
        #[arg(long, value_enum, default_value_t = Precision::Auto)]
        precision: Precision,
        /// Check the backend and precision of this handed-over stage configuration (JSON, as
        /// `run --stage-config` reads it) instead of --backend/--precision.
        #[arg(long, value_name = "FILE", requires = "check")]
        stage_config: Option<PathBuf>,
    },
    /// Time the pipeline on real photos against MediaPipe's Python pipeline.
    Bench {
        /// Timed frames per image and model.
        #[arg(long, default_value_t = 50)]
        frames: usize,
        /// Also write the results as JSON: per model pair, detection and tracking frames
        /// (rust_p50_ms, mediapipe_p50_ms, speedup) and mean_landmark_px.
        #[arg(long)]
        json: Option<PathBuf>,
        /// The backend whose figures are the JSON's top level (the others built in are
        /// measured after it unless --only).
        #[arg(long, value_enum, default_value_t = InferenceBackend::Auto)]
        backend: InferenceBackend,
        /// Its precision.
        #[arg(long, value_enum, default_value_t = Precision::Auto)]
        precision: Precision,
        /// Measure only --backend/--precision.
        #[arg(long)]
        only: bool,
        /// Images (default: the opencv-doc hand photos the set-up installed).
        images: Vec<PathBuf>,
    },
}

fn parse_intrinsics(s: &str) -> Result<Intrinsics, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{e}"))?;
    let [fx, fy, cx, cy] = v[..] else {
        return Err(format!("expected fx,fy,cx,cy (4 numbers), got {}", v.len()));
    };
    Ok(Intrinsics { fx, fy, cx, cy })
}

/// Runs the subcommand `cli` names.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            estimator,
            stage_config,
            log_every,
        } => {
            if !(log_every > 0.0 && log_every.is_finite()) {
                bail!("--log-every must be a positive number of seconds, got {log_every}");
            }
            let estimator = stage_config::handover::resolve(stage_config.as_deref(), estimator)?;
            estimator.validate()?;
            let mut est = Estimator::new(estimator_config(&estimator, false)?, estimator.models.as_deref())?;
            let node = transport::TeleopNode::new(match estimator.variant {
                Variant::Depth => "pose-node",
                Variant::Mono => "pose-node-mono",
            })?;
            crate::node::run(
                &node,
                &mut est,
                std::time::Duration::from_secs_f64(estimator.max_wait_ms / 1e3),
                std::time::Duration::from_secs_f64(log_every.max(0.1)),
            )?;
            tracing::info!("pose-node stopped");
        }
        Command::Infer {
            image,
            depth,
            intrinsics,
            depth_scale,
            mirrored,
            estimator,
        } => {
            let out = crate::offline::infer(
                estimator_config(&estimator, mirrored)?,
                estimator.models.as_deref(),
                &image,
                depth.as_deref(),
                intrinsics,
                depth_scale,
            )?;
            println!("{}", serde_json::to_string(&out)?);
        }
        Command::CalibrateMono {
            image,
            depth,
            distance,
            intrinsics,
            depth_scale,
        } => {
            let out =
                crate::offline::calibrate_mono(&image, depth.as_deref(), distance, intrinsics, depth_scale)?;
            println!("{out}");
        }
        Command::Backends {
            check,
            backend,
            precision,
            stage_config,
        } => {
            let (backend, precision) = match stage_config {
                Some(file) => {
                    let config: PoseConfig = stage_config::handover::read(&file)?;
                    (config.backend, config.precision)
                }
                None => (backend, precision),
            };
            let cpu = CpuInfo::this_machine();
            if check {
                let asked = Inference {
                    backend,
                    precision,
                    threads: 1,
                };
                let chosen = asked.choose(&cpu, openvino_available())?;
                println!("{}\t{}", chosen.label(), chosen.why);
            } else {
                for b in Inference::built_in() {
                    match b.choose(&cpu, openvino_available()) {
                        Ok(c) if b.backend == InferenceBackend::Auto => {
                            println!("{} (the default here: {})", c.label(), c.why)
                        }
                        Ok(c) => println!("{}", c.label()),
                        Err(e) => println!("{} (cannot run here: {e})", b.label()),
                    }
                }
            }
        }
        Command::Bench {
            frames,
            json,
            backend,
            precision,
            only,
            images,
        } => {
            let primary = Inference {
                backend,
                precision,
                threads: 1,
            };
            let mut backends = vec![primary];
            if !only {
                backends.extend(Inference::built_in().into_iter().filter(|b| *b != primary));
            }
            let images = if images.is_empty() {
                let dir = stage_runtime::paths::data_dir().join("photos");
                vec![dir.join("handSrc.jpg"), dir.join("handDst.jpg")]
            } else {
                images
            };
            let report = crate::bench::run(&images, frames.max(1), &backends)?;
            if let Some(path) = json {
                std::fs::write(&path, serde_json::to_string_pretty(&report.to_json())?)
                    .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
            }
        }
    }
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
