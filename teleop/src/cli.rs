//! The command line of teleop: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::config::{TaskRun, TeleopConfig};
use crate::supervise::RunOptions;
use anyhow::Result;
use clap::{Parser, Subcommand};
use shared_types::config::PoseVariant;
use shared_types::config::RobotKind;
use shared_types::control::{RequestKind, SupervisorRequest};
use shared_types::Stage;
use std::path::PathBuf;
use std::time::Duration;
use task_scenes::Task;
use transport::{StreamPublisher, TeleopNode};

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop supervisor: one command runs camera, pose, correspondence and arm",
    long_about = "rgbd-teleop supervisor: one command runs the four stages (camera, pose, correspondence, \
    arm) as separate processes over shared memory, restarts any that dies, swaps the pose node, \
    records every stream, benchmarks the pipeline, and drives the calibration wizard. \
    RGBD_TELEOP_DOMAIN overrides the configuration's domain."
)]
pub struct Cli {
    /// Log format of the supervisor and of every stage it starts: text (for people) or json
    /// (one JSON object per event, for machines).
    #[arg(long, global = true, value_enum)]
    log_format: Option<LogFormatArg>,
    #[command(subcommand)]
    command: Command,
}

/// `--log-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LogFormatArg {
    /// Human-readable lines.
    Text,
    /// One JSON object per event.
    Json,
}

impl Cli {
    /// The log format asked for on the command line, as [`stage_runtime::cli::LOG_FORMAT_ENV`]
    /// spells it.
    pub fn log_format(&self) -> Option<&'static str> {
        self.log_format.map(|f| match f {
            LogFormatArg::Text => "text",
            LogFormatArg::Json => "json",
        })
    }
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Run the pipeline with a live status line; Ctrl-C stops everything cleanly.
    Run {
        /// Pipeline settings (TOML; default: synthetic operator, depth pose, simulated arm).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The simulated robot (overrides [arm] robot): xarm7, ur5e (Robotiq 2F-85), fr3
        /// (Franka Hand) or so100 (the lift only).
        #[arg(long, value_enum)]
        robot: Option<RobotKind>,
        /// Start with this pose variant.
        #[arg(long, value_enum)]
        pose: Option<PoseVariant>,
        /// Operator-frame calibration for the correspondence.
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, allow_negative_numbers = true)]
        seconds: Option<f64>,
        /// Write one JSON status object per status period to this file.
        #[arg(long)]
        status_jsonl: Option<PathBuf>,
        /// Also record every stream into this MCAP file.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Record every stream but the camera images (compressed: ~7.7 MB/s with depth, 0.3 without; see
        /// [recording]).
        #[arg(long, requires = "record")]
        no_images: bool,
        /// Start an episode with this task text as the recording starts (then `teleop episode
        /// stop|discard|start`, or the console's buttons).
        #[arg(long, requires = "record", value_name = "TASK")]
        episode: Option<String>,
        /// Serve the console here (`off`: none). Loopback by default; beyond loopback (e.g.
        /// 0.0.0.0:7070) it is served over HTTPS with a self-signed certificate made on first
        /// use (or [console] tls_cert/tls_key). Either way it needs the token in the URL it
        /// prints (`teleop console-url` prints it again).
        #[arg(long, default_value = "127.0.0.1:7070", value_parser = parse_console)]
        console: Console,
        /// Beyond loopback, serve the console over plain HTTP: anyone on the network path can
        /// then read the token, the operator camera and the state, and drive the arm.
        #[arg(long)]
        console_insecure: bool,
        /// Split the pipeline between two machines: `operator` runs the camera, pose and
        /// correspondence (and the console); `robot` runs the arm. The two are joined by
        /// iceoryx2's Zenoh tunnel (overrides link.role).
        #[arg(long, value_enum)]
        role: Option<crate::config::Role>,
        /// The other machine's tunnel, HOST:PORT (the operator station gives the robot
        /// computer's, e.g. 192.168.1.20:7447; overrides link.peer).
        #[arg(long)]
        peer: Option<String>,
        /// Where this machine's tunnel listens, ADDR:PORT (default: the robot computer on
        /// 0.0.0.0:7447; overrides link.listen).
        #[arg(long)]
        listen: Option<String>,
    },
    /// The two-machine link: `teleop link keys` makes its certificates.
    Link {
        /// What to do.
        #[command(subcommand)]
        command: LinkCommand,
    },
    /// Print the URL (with its token) of the console of a running `teleop run` or `teleop
    /// demo`.
    ConsoleUrl {
        /// The look-only URL (views and state, no buttons), for a second screen.
        #[arg(long)]
        viewer: bool,
        /// The pipeline's domain (default: RGBD_TELEOP_DOMAIN, else rgbd_teleop).
        #[arg(long)]
        domain: Option<String>,
    },
    /// Ask a running `teleop run` (same domain) to swap the pose node's variant.
    Swap {
        /// The stage: only `pose` can be swapped.
        stage: Stage,
        /// The variant to run.
        #[arg(value_enum)]
        variant: PoseVariant,
        /// The pipeline's domain (default: RGBD_TELEOP_DOMAIN, else rgbd_teleop).
        #[arg(long)]
        domain: Option<String>,
    },
    /// Ask a running `teleop run` to restart one stage.
    Restart {
        /// camera, pose, correspondence or arm.
        stage: Stage,
        /// The pipeline's domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Hand the arm of a running `teleop run` to an external program (a policy publishing on
    /// rgbd-teleop/correspondence/commands): the correspondence is stopped and stays stopped.
    HandOver {
        /// The pipeline's domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Give the arm back to the operator: the correspondence starts again, from where the arm is.
    TakeBack {
        /// The pipeline's domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Define the operator frame of a running pipeline with the calibration wizard, on this
    /// terminal: move the right wrist along the robot's x, y and z when prompted.
    Calibrate {
        /// The pipeline's domain.
        #[arg(long)]
        domain: Option<String>,
        /// Seconds of countdown before each stroke.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
        countdown: f64,
        /// Seconds each stroke is recorded.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
        stroke_seconds: f64,
        /// Accept every stroke that fits without asking.
        #[arg(long)]
        yes: bool,
    },
    /// The embedded demo: the scripted operator calibrates with the wizard and performs a task
    /// through the whole pipeline into the simulated arm; records an MCAP and prints a summary.
    /// A stage that dies is started again as under `run` (the arm from its last state) and
    /// listed in the summary's `stage_deaths`, with its crash report when it crashed.
    Demo {
        /// Pipeline settings (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The simulated robot (overrides [arm] robot): xarm7, ur5e (Robotiq 2F-85), fr3
        /// (Franka Hand) or so100 (the lift only).
        #[arg(long, value_enum)]
        robot: Option<RobotKind>,
        /// Where to write the recording (default: in the run folder).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Serve the console here (`off`: none). Loopback by default; beyond loopback (e.g.
        /// 0.0.0.0:7070) it is served over HTTPS with a self-signed certificate made on first
        /// use (or [console] tls_cert/tls_key). Either way it needs the token in the URL it
        /// prints (`teleop console-url` prints it again).
        #[arg(long, default_value = "127.0.0.1:7070", value_parser = parse_console)]
        console: Console,
        /// Beyond loopback, serve the console over plain HTTP: anyone on the network path can
        /// then read the token, the operator camera and the state, and drive the arm.
        #[arg(long)]
        console_insecure: bool,
        /// Show the run: the operator and tripod views side by side, as a video (.mp4, H.264,
        /// 10 frames a second) or a contact sheet (.png, a pair every 3 s).
        #[arg(long)]
        video: Option<PathBuf>,
        /// A simulated task the scripted operator performs closed loop, watching the arm (the
        /// values below; dual-arm runs the correspondence's dual-arm mode, one hand per arm).
        /// Success is judged from the simulation. Without it: the
        /// original open-loop script lifting one cube. `--task` alone: pick-and-place.
        #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "pick-and-place")]
        task: Option<Task>,
        /// Also write the summary (success, time, alpha over time, clutch use, recording) here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Record every stream but the camera images (compressed by default they are ~7.7 MB/s
        /// with depth: a 4-minute task writes ~1.8 GB with them; see [recording]).
        #[arg(long)]
        no_images: bool,
        /// One alpha whatever the left hand does (the paper's ablation; --task).
        #[arg(long, requires = "task", allow_negative_numbers = true)]
        constant_alpha: Option<f64>,
        /// Seed of the operator's tremor and motion errors (--task).
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// The operator gives up after this many seconds of task (--task).
        #[arg(long, default_value_t = 240.0, allow_negative_numbers = true)]
        time_limit: f64,
    },
    /// The paper's ablation of dynamic motion scaling: the same closed-loop operator and seeds
    /// do a task with dynamic scaling and with constant alphas 0.03, 0.3 and 1.0; writes the
    /// success rates and times as JSON and the alpha-over-time plot as SVG.
    Ablation {
        /// The task.
        #[arg(long, value_enum, default_value_t = Task::PegInHole)]
        task: Task,
        /// Trials per condition (seeds 7, 8, ...).
        #[arg(long, default_value_t = 3)]
        trials: u32,
        /// Where to write the results.
        #[arg(long)]
        json: PathBuf,
        /// Where to write the alpha-over-time plot (default: next to --json, .svg).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// The operator gives up a trial after this many seconds of task.
        #[arg(long, default_value_t = 120.0, allow_negative_numbers = true)]
        time_limit: f64,
        /// Constant alphas compared with dynamic scaling.
        #[arg(long, value_delimiter = ',', default_value = "0.03,0.3,1.0")]
        alphas: Vec<f64>,
    },
    /// Run the pipeline and record every stream into an MCAP file.
    Record {
        /// The recording to write.
        #[arg(long)]
        out: PathBuf,
        /// Pipeline settings (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seconds to record.
        #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
        seconds: f64,
        /// Record it as one episode with this task text.
        #[arg(long, value_name = "TASK")]
        episode: Option<String>,
    },
    /// Mark episodes in the recording of a running `teleop run --record` (as the console's
    /// buttons do): `start [--task TEXT]` begins a take (with a keyframe in every video),
    /// `stop` ends and keeps it, `discard` drops the open take or else the last kept one (to
    /// redo it). `teleop export lerobot` makes one dataset episode of each kept one.
    Episode {
        /// start, stop or discard.
        #[arg(value_enum)]
        action: EpisodeAction,
        /// start: what the operator does in it (default: the last episode's task).
        #[arg(long)]
        task: Option<String>,
        /// The pipeline's domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Turn recordings into a dataset.
    Export {
        /// The dataset format.
        #[command(subcommand)]
        format: ExportFormat,
    },
    /// What each recording setting (raw, JPEG, H.264; depth raw or RVL) costs on the demo's
    /// three views: MB/s on disk, the encoders' CPU (share of one core), frames dropped, depth
    /// read back bit for bit, colour decoded by FFmpeg (PyAV) against the raw frames (PSNR).
    /// Records the demo raw first (~30 s) unless --raw gives a raw recording.
    BenchRecording {
        /// A recording made with [recording] color = "raw", depth = "raw".
        #[arg(long)]
        raw: Option<PathBuf>,
        /// Pipeline settings (TOML; its [recording] gives the bit rate, quality, queue).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Also write the results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Run the pipeline on the synthetic operator for both pose variants and report per-stage
    /// latency, drops, CPU and memory.
    Bench {
        /// The simulated robot (overrides [arm] robot): xarm7, ur5e (Robotiq 2F-85), fr3
        /// (Franka Hand) or so100 (the lift only).
        #[arg(long, value_enum)]
        robot: Option<RobotKind>,
        /// Seconds measured per variant (after a warm-up).
        #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
        seconds: f64,
        /// Also write the results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Camera rate, Hz.
        #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
        rate: f64,
        /// The pose node's inference library (as `[pose] backend`).
        #[arg(long, value_enum, default_value_t = shared_types::config::InferenceBackend::Auto)]
        backend: shared_types::config::InferenceBackend,
        /// Its precision (as `[pose] precision`).
        #[arg(long, value_enum, default_value_t = shared_types::config::Precision::Auto)]
        precision: shared_types::config::Precision,
        /// How long a frame may wait behind a slow one and still be posed, ms (as `[pose]
        /// max_wait_ms`; 0: always the newest frame).
        #[arg(long, default_value_t = crate::config::PoseConfig::default().max_wait_ms)]
        max_wait_ms: f64,
    },
}

/// The dataset formats `teleop export` writes.
#[derive(Subcommand)]
pub enum ExportFormat {
    /// A LeRobot v3 dataset: each recording one episode (the span while the operator drove the
    /// arm), resampled to --fps; observation.state (joints, end-effector pose, gripper), action
    /// (the commanded target pose and gripper), every recorded camera as an H.264 video.
    Lerobot {
        /// The dataset folder to create (it must not exist, or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Frames per second of the dataset.
        #[arg(long, default_value_t = 30)]
        fps: u32,
        /// The task the episodes perform (LeRobot's language instruction).
        #[arg(long, default_value = "teleoperated manipulation")]
        task: String,
        /// The recordings (MCAP, from `teleop record`, `teleop run --record` or `teleop demo`).
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
    },
}

/// `teleop link ...`.
#[derive(Subcommand)]
pub enum LinkCommand {
    /// Make a lab CA and a certificate for each machine, for the link over TLS with mutual
    /// authentication. Give each machine `ca.pem` and its own `NAME.pem` and `NAME.key`, and
    /// set `link.keys` to the folder they are in (the machine's name defaults to its role);
    /// keep `ca.key` where it was made (it signs more machines).
    Keys {
        /// The folder to write (created owner-only).
        #[arg(long)]
        out: PathBuf,
        /// The machines (default: operator and robot, the two roles' default names).
        #[arg(long = "machine", default_values_t = ["operator".to_owned(), "robot".to_owned()])]
        machines: Vec<String>,
        /// Replace a CA already in the folder (every machine then needs its new files).
        #[arg(long)]
        force: bool,
    },
}

/// Where to serve the console, or nowhere.
#[derive(Debug, Clone, Copy)]
pub struct Console(pub Option<std::net::SocketAddr>);

fn parse_console(s: &str) -> Result<Console, String> {
    if s == "off" {
        return Ok(Console(None));
    }
    s.parse()
        .map(|a| Console(Some(a)))
        .map_err(|e| format!("expected IP:PORT (e.g. 127.0.0.1:7070) or off: {e}"))
}

fn domain(given: Option<String>) -> String {
    given
        .or_else(|| std::env::var(transport::DOMAIN_ENV).ok())
        .unwrap_or_else(|| "rgbd_teleop".into())
}

fn positive_seconds(s: f64) -> Result<f64> {
    anyhow::ensure!(
        s > 0.0 && s.is_finite(),
        "--seconds must be a positive number of seconds, got {s}"
    );
    Ok(s)
}

/// Sends a request to the supervisor of `domain` (several times over 0.5 s: it handles it once).
fn request(domain: &str, kind: RequestKind, stage: Option<Stage>) -> Result<()> {
    send_request(
        domain,
        &SupervisorRequest::new(kind, stage, stage_runtime::time::monotonic_ns()),
    )
}

/// Sends `msg` to the supervisor of `domain` (several times over 0.5 s: it handles it once).
fn send_request(domain: &str, msg: &SupervisorRequest) -> Result<()> {
    let node = TeleopNode::in_domain("teleop-request", domain)?;
    let publisher = StreamPublisher::<SupervisorRequest>::new(&node)?;
    for _ in 0..5 {
        publisher.publish(msg)?;
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}

/// An episode request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EpisodeAction {
    /// Begin a take.
    Start,
    /// End it and keep it.
    Stop,
    /// Drop the open take, or else the last kept one.
    Discard,
}

/// Runs the subcommand `cli` names.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            config,
            robot,
            pose,
            calibration,
            seconds,
            status_jsonl,
            record,
            no_images,
            episode,
            console,
            console_insecure,
            role,
            peer,
            listen,
        } => {
            let mut config = TeleopConfig::load(config.as_deref())?;
            config.console.insecure |= console_insecure;
            if let Some(r) = robot {
                config.arm.robot = r;
            }
            if let Some(p) = pose {
                config.pose.variant = p;
            }
            if let Some(r) = role {
                config.link.role = r;
            }
            if peer.is_some() {
                config.link.peer = peer;
            }
            if listen.is_some() {
                config.link.listen = listen;
            }
            config.validate()?;
            if calibration.is_some() {
                config.correspondence.calibration = calibration;
            }
            let seconds = seconds.map(positive_seconds).transpose()?;
            crate::supervise::run(
                &config,
                &RunOptions {
                    seconds,
                    record,
                    no_images,
                    episode,
                    status_jsonl,
                    console: console.0,
                },
            )
        }
        Command::Export {
            format:
                ExportFormat::Lerobot {
                    out,
                    fps,
                    task,
                    recordings,
                },
        } => {
            let options = lerobot_export::ExportOptions {
                fps,
                task,
                ..Default::default()
            };
            let summary = lerobot_export::export(&recordings, &out, &options)?;
            println!("{}", serde_json::to_string_pretty(&summary)?);
            Ok(())
        }
        Command::Record {
            out,
            config,
            seconds,
            episode,
        } => {
            let config = TeleopConfig::load(config.as_deref())?;
            let seconds = Some(positive_seconds(seconds)?);
            crate::supervise::run(
                &config,
                &RunOptions {
                    seconds,
                    record: Some(out),
                    no_images: false,
                    episode,
                    status_jsonl: None,
                    console: None,
                },
            )
        }
        Command::Demo {
            config,
            robot,
            record,
            console,
            console_insecure,
            video,
            task,
            json,
            constant_alpha,
            seed,
            time_limit,
            no_images,
        } => {
            let mut config = TeleopConfig::load(config.as_deref())?;
            config.console.insecure |= console_insecure;
            if let Some(r) = robot {
                config.arm.robot = r;
            }
            if let Some(task) = task {
                check_task_numbers(constant_alpha, time_limit)?;
                anyhow::ensure!(
                    task != Task::DualArm || constant_alpha.is_none(),
                    "--constant-alpha: the dual-arm task runs in dual-arm mode, whose one alpha ({}) is fixed",
                    TaskRun::DUAL_ARM_ALPHA
                );
                config.task = Some(TaskRun {
                    task,
                    constant_alpha,
                    seed,
                    time_limit_s: time_limit,
                });
            }
            config.validate()?;
            let record = record.unwrap_or_else(|| crate::run_dir("demo-recording").with_extension("mcap"));
            if let Some(parent) = record.parent() {
                std::fs::create_dir_all(parent)?;
            }
            if let Some(v) = &video {
                anyhow::ensure!(
                    v.extension().is_some_and(|e| e == "png" || e == "mp4"),
                    "--video {}: give a .mp4 (a video) or a .png (a contact sheet)",
                    v.display()
                );
            }
            let summary = crate::demo::run(config, &record, false, console.0, video.as_deref(), !no_images)?;
            let text = serde_json::to_string_pretty(&summary)?;
            println!("{text}");
            if let Some(path) = json {
                std::fs::write(&path, format!("{text}\n"))
                    .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
            }
            Ok(())
        }
        Command::Ablation {
            task,
            trials,
            json,
            plot,
            time_limit,
            alphas,
        } => {
            check_task_numbers(None, time_limit)?;
            anyhow::ensure!(
                (1..=100).contains(&trials),
                "--trials must be 1..100, got {trials}"
            );
            for a in &alphas {
                check_task_numbers(Some(*a), time_limit)?;
            }
            anyhow::ensure!(
                task != Task::Lift && task != Task::DualArm,
                "the ablation compares dynamic scaling with constant alphas; the lift is an open-loop script and dual-arm mode has one fixed alpha: give --task pick-and-place or peg-in-hole"
            );
            let plot = plot.unwrap_or_else(|| json.with_extension("svg"));
            let result = crate::ablation::run(task, trials, &alphas, time_limit)?;
            crate::ablation::write(&result, &json, &plot)?;
            println!("{}", serde_json::to_string_pretty(&result.table())?);
            tracing::info!("{} and {} written", json.display(), plot.display());
            Ok(())
        }
        Command::Link {
            command: LinkCommand::Keys { out, machines, force },
        } => {
            for f in crate::link::make_keys(&out, &machines, force)? {
                println!("{}", f.display());
            }
            tracing::info!(
                "keys in {}: give each machine ca.pem and its NAME.pem and NAME.key, set link.keys to their folder; keep ca.key here",
                out.display()
            );
            Ok(())
        }
        Command::ConsoleUrl { viewer, domain: d } => {
            let urls = crate::console::running_urls(&domain(d)).map_err(anyhow::Error::msg)?;
            println!("{}", if viewer { urls.viewer_url } else { urls.url });
            if let Some(f) = urls.fingerprint {
                eprintln!("certificate SHA-256 {f}");
            }
            Ok(())
        }
        Command::Swap {
            stage,
            variant,
            domain: d,
        } => {
            anyhow::ensure!(
                stage == Stage::Pose,
                "only the pose stage can be swapped (got `{stage}`); `teleop restart {stage}` restarts it"
            );
            let d = domain(d);
            let kind = if variant == PoseVariant::Mono {
                RequestKind::SwapPoseMono
            } else {
                RequestKind::SwapPoseDepth
            };
            request(&d, kind, None)?;
            println!(
                "asked the supervisor of domain {d} to run the {} pose node",
                shared_types::config::value_name(&variant)
            );
            Ok(())
        }
        Command::Restart { stage, domain: d } => {
            let d = domain(d);
            request(&d, RequestKind::RestartStage, Some(stage))?;
            println!("asked the supervisor of domain {d} to restart the {stage} stage");
            Ok(())
        }
        Command::HandOver { domain: d } => {
            let d = domain(d);
            request(&d, RequestKind::HandOver, None)?;
            println!("asked the supervisor of domain {d} to hand the arm over (the correspondence stops)");
            Ok(())
        }
        Command::Episode {
            action,
            task,
            domain: d,
        } => {
            let d = domain(d);
            let id = stage_runtime::time::monotonic_ns();
            let msg = match action {
                EpisodeAction::Start => {
                    let task = task.unwrap_or_default();
                    anyhow::ensure!(
                        task.len() <= shared_types::control::TASK_BYTES,
                        "--task is {} bytes; at most {} fit",
                        task.len(),
                        shared_types::control::TASK_BYTES
                    );
                    SupervisorRequest::episode_start(&task, id)
                }
                EpisodeAction::Stop => SupervisorRequest::new(RequestKind::EpisodeStop, None, id),
                EpisodeAction::Discard => SupervisorRequest::new(RequestKind::EpisodeDiscard, None, id),
            };
            send_request(&d, &msg)?;
            println!(
                "asked the supervisor of domain {d} to {} an episode (its log and the console say what it did)",
                shared_types::config::value_name(&action)
            );
            Ok(())
        }
        Command::TakeBack { domain: d } => {
            let d = domain(d);
            request(&d, RequestKind::TakeBack, None)?;
            println!("asked the supervisor of domain {d} to give the arm back to the operator");
            Ok(())
        }
        Command::Calibrate {
            domain: d,
            countdown,
            stroke_seconds,
            yes,
        } => {
            anyhow::ensure!((0.0..=30.0).contains(&countdown), "--countdown must be 0..30 s");
            anyhow::ensure!(
                (0.5..=30.0).contains(&stroke_seconds),
                "--stroke-seconds must be 0.5..30 s"
            );
            let path = crate::calibrate::run(&domain(d), countdown, stroke_seconds, yes)?;
            println!(
                "calibration saved to {path} and in use; pass it to a later run with --calibration {path}"
            );
            Ok(())
        }
        Command::BenchRecording { raw, config, json } => {
            let config = TeleopConfig::load(config.as_deref())?;
            crate::bench_recording::run(config, raw, json.as_deref())?;
            Ok(())
        }
        Command::Bench {
            robot,
            seconds,
            json,
            rate,
            backend,
            precision,
            max_wait_ms,
        } => {
            let pose = crate::config::PoseConfig {
                backend,
                precision,
                max_wait_ms,
                ..Default::default()
            };
            let results = crate::bench::run(robot.unwrap_or_default(), seconds, rate, pose)?;
            if let Some(path) = json {
                std::fs::write(&path, serde_json::to_string_pretty(&results)? + "\n")?;
                println!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}

/// Checks the numbers of a task run: a constant alpha in (0, 2], a time limit of 1..3600 s.
fn check_task_numbers(constant_alpha: Option<f64>, time_limit: f64) -> Result<()> {
    if let Some(a) = constant_alpha {
        anyhow::ensure!(
            a.is_finite() && a > 0.0 && a <= 2.0,
            "a constant alpha must be in (0, 2], got {a}"
        );
    }
    anyhow::ensure!(
        time_limit.is_finite() && (1.0..=3600.0).contains(&time_limit),
        "--time-limit must be 1..3600 seconds, got {time_limit}"
    );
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
