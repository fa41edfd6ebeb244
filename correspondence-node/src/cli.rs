//! The command line of correspondence-node: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::config::Config;
use crate::mapping::OperatorFrame;
use crate::node::NodeOptions;
use crate::teleop::Teleop;
use crate::wizard::{Wizard, WizardTiming};
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use shared_types::calibration::Calibration;
use shared_types::command::FrameKind;
use stage_config::{CorrespondenceConfig, OperatorFrameKind};
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop correspondence: operator frame, oblique coordinates, dynamic motion scaling",
    long_about = "rgbd-teleop correspondence: hand poses in (rgbd-teleop/pose/hands), end-effector \
    commands out (rgbd-teleop/correspondence/commands). The operator frame is defined at run time \
    by three strokes of the right wrist (calibrate, or the wizard driven by the console / \
    `teleop calibrate`); motion is scaled by the left hand's height, a left thumb-pinky pinch is the \
    clutch, the right thumb-index distance the gripper."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The operator frame to map through.
pub type Frame = OperatorFrameKind;

/// The command's frame as the correspondence's own kind.
fn frame_kind(f: Frame) -> FrameKind {
    match f {
        Frame::Cartesian => FrameKind::Cartesian,
        Frame::Oblique => FrameKind::Oblique,
    }
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Stream: subscribe to hand poses, publish commands for one or two arms (Ctrl-C stops).
    Run {
        /// The stream's settings: the stage configuration the supervisor hands over.
        #[command(flatten)]
        settings: CorrespondenceConfig,
        /// Read the stream's settings from this JSON file instead of the flags (how the
        /// supervisor hands them over; it keeps the file in the run folder).
        #[arg(long, value_name = "FILE")]
        stage_config: Option<PathBuf>,
    },
    /// Define the operator frame: from recorded strokes (--samples) or live from the hand-pose
    /// stream (--live, with prompts and a countdown). Writes CAL.json.
    Calibrate {
        /// Strokes as {"x":[[x,y,z],...],"y":[...],"z":[...]}, camera frame, metres, time order.
        #[arg(long, required_unless_present = "live", conflicts_with = "live")]
        samples: Option<PathBuf>,
        /// Record the strokes live.
        #[arg(long)]
        live: bool,
        /// Seconds per live stroke.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
        stroke_seconds: f64,
        /// Seconds of countdown before each live stroke.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
        countdown: f64,
        /// Where to write the calibration.
        #[arg(long)]
        out: PathBuf,
        /// Settings (stroke limits are in [strokes]).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Check a configuration (and a calibration) without running: what `teleop run` asks
    /// before it starts anything.
    Check {
        /// Settings (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// A calibration (CAL.json).
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// Check the settings file and calibration of this handed-over stage configuration
        /// (JSON, as `run --stage-config` reads it) instead of --config/--calibration.
        #[arg(long, value_name = "FILE", conflicts_with_all = ["config", "calibration"])]
        stage_config: Option<PathBuf>,
    },
    /// Map wrist positions with a calibration at constant alpha, no reset, origin p: reads
    /// {"t":F,"wrist_cam":[x,y,z]} lines, prints {"t":F,"p_wcf":[x,y,z]} lines.
    Map {
        /// The calibration.
        #[arg(long)]
        calibration: PathBuf,
        /// Cartesian or oblique operator frame.
        #[arg(long, value_enum, default_value_t = Frame::Oblique)]
        frame: Frame,
        /// Motion scaling.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        alpha: f64,
        /// Input JSONL ('-' for standard input).
        #[arg(long)]
        input: PathBuf,
    },
}

fn load_config(path: Option<&Path>) -> Result<Config> {
    let Some(path) = path else {
        return Ok(Config::default());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
    let config = Config::from_toml(&text).with_context(|| format!("invalid config {}", path.display()))?;
    config
        .validate()
        .with_context(|| format!("invalid config {}", path.display()))?;
    Ok(config)
}

/// Scales the motion for `robot` (its task scale times every alpha) and says what of the
/// orientation it cannot follow.
fn scale_for_robot(config: &mut crate::config::Config, robot: shared_types::config::RobotKind) {
    let s = robot.task_scale();
    if s != 1.0 {
        let m = &mut config.scaling;
        m.alpha_coarse *= s;
        m.alpha_fine *= s;
        m.alpha_without_left_hand *= s;
        m.constant_alpha = m.constant_alpha.map(|a| a * s);
        config.dual_arm.alpha *= s;
        tracing::info!(
            ?robot,
            scale = s,
            alpha_coarse = m.alpha_coarse,
            alpha_fine = m.alpha_fine,
            "motion scaled to the arm's workspace"
        );
    }
    if let Some(what) = robot.unfollowed_orientation() {
        tracing::warn!(
            ?robot,
            "the arm cannot follow {what}; its inverse kinematics gives that up first"
        );
    }
}

/// Runs the subcommand `cli` names.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            settings,
            stage_config,
        } => {
            let CorrespondenceConfig {
                calibration,
                calibration_out,
                config,
                frame,
                dual_arm,
                robot,
                settings,
            } = stage_config::handover::resolve(stage_config.as_deref(), settings)?;
            let mut config = match settings {
                Some(settings) => {
                    settings
                        .validate()
                        .context("invalid settings in the handed-over stage configuration")?;
                    *settings
                }
                None => load_config(config.as_deref())?,
            };
            if let Some(f) = frame {
                config.frame = frame_kind(f);
            }
            config.dual_arm.enabled |= dual_arm;
            scale_for_robot(&mut config, robot);
            let frame = match &calibration {
                Some(p) => Some(OperatorFrame::new(&Calibration::load(p)?)),
                None => {
                    tracing::warn!(
                        "no calibration: holding until the wizard (console or `teleop calibrate`) makes one"
                    );
                    None
                }
            };
            let out = calibration_out.unwrap_or_else(|| {
                stage_runtime::paths::home()
                    .join("calibrations")
                    .join("latest.json")
            });
            let mut wizard = Wizard::new(config.strokes, config.wizard);
            let mut teleop = Teleop::new(config, frame);
            let node = transport::TeleopNode::new("correspondence-node")?;
            let opts = NodeOptions {
                calibration_out: out,
                calibration_in: calibration,
            };
            crate::node::run(&node, &mut teleop, &mut wizard, &opts)?;
            tracing::info!("correspondence-node stopped");
        }
        Command::Calibrate {
            samples,
            live,
            stroke_seconds,
            countdown,
            out,
            config,
        } => {
            if !(stroke_seconds > 0.0 && stroke_seconds.is_finite() && stroke_seconds <= 30.0) {
                bail!("--stroke-seconds must be positive and at most 30, got {stroke_seconds}");
            }
            if !(countdown >= 0.0 && countdown.is_finite() && countdown <= 30.0) {
                bail!("--countdown must be 0..30 seconds, got {countdown}");
            }
            let config = load_config(config.as_deref())?;
            let cal = match samples {
                Some(path) => crate::offline::calibrate_samples(&path, &config.strokes)?,
                None => {
                    debug_assert!(live, "clap requires --samples without --live");
                    let node = transport::TeleopNode::new("correspondence-calibrate")?;
                    let timing = WizardTiming {
                        countdown_s: countdown,
                        stroke_s: stroke_seconds,
                    };
                    crate::offline::calibrate_live(&node, &config.strokes, timing, &mut std::io::stdout())?
                }
            };
            cal.save(&out)?;
            println!(
                "{}",
                serde_json::json!({
                    "calibration": out, "id": cal.id, "inlier_ratio": cal.inlier_ratio,
                    "axis_angles_deg": cal.axis_angles_deg, "origin_rms_m": cal.origin_rms_m
                })
            );
        }
        Command::Check {
            config,
            calibration,
            stage_config,
        } => {
            let (config, calibration) = match stage_config {
                Some(file) => {
                    let handed: CorrespondenceConfig = stage_config::handover::read(&file)?;
                    if let Some(settings) = &handed.settings {
                        settings
                            .validate()
                            .context("invalid settings in the handed-over stage configuration")?;
                    }
                    (handed.config, handed.calibration)
                }
                None => (config, calibration),
            };
            load_config(config.as_deref())?;
            if let Some(c) = calibration {
                Calibration::load(&c)?;
            }
            println!("ok");
        }
        Command::Map {
            calibration,
            frame,
            alpha,
            input,
        } => {
            let cal = Calibration::load(&calibration)?;
            let reader: Box<dyn BufRead> = if input.as_os_str() == "-" {
                Box::new(std::io::stdin().lock())
            } else {
                Box::new(std::io::BufReader::new(
                    std::fs::File::open(&input)
                        .with_context(|| format!("cannot open {}", input.display()))?,
                ))
            };
            crate::offline::map_lines(&cal, frame_kind(frame), alpha, reader, std::io::stdout().lock())?;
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
