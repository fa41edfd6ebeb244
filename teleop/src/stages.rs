//! The four stage processes: started from the binaries next to `teleop` (the live RealSense
//! camera from `scripts/realsense-camera`), each with its arguments built from the typed
//! configuration, restarted with backoff when they die and left down (with their last error)
//! after too many failures in a row, replaced one at a time, stopped with SIGTERM (SIGKILL after
//! a grace period). Each stage's log goes to its own file in the run folder.

use crate::config::TeleopConfig;
use shared_types::config::{ArmBackendKind, CameraSource, PoseVariant};
use shared_types::Stage;
use stage_runtime::process::SUPERVISOR_PID_ENV;
use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What a stage's process is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Program {
    /// The executable.
    pub path: PathBuf,
    /// Its name in the status and logs.
    pub name: String,
}

/// The program of a stage for this configuration.
pub fn program(stage: Stage, config: &TeleopConfig, bin_dir: &Path) -> Program {
    let name = match stage {
        Stage::Camera if config.camera.source == CameraSource::Realsense => {
            let script = stage_runtime::paths::repo_scripts_dir().join("realsense-camera");
            return Program {
                path: script,
                name: "realsense-camera".into(),
            };
        }
        Stage::Camera => "camera-node",
        Stage::Pose => "pose-node",
        Stage::Correspondence => "correspondence-node",
        Stage::Arm => "arm-bridge",
    };
    Program {
        path: bin_dir.join(name),
        name: name.into(),
    }
}

/// What the supervisor knows that a stage's arguments depend on besides the configuration.
#[derive(Debug, Clone, Default)]
pub struct RunState {
    /// The pose variant in force (a swap changes it).
    pub pose_variant: PoseVariant,
    /// The calibration in use (the wizard's replaces the configured one).
    pub calibration: Option<PathBuf>,
    /// Where the correspondence saves a calibration made with the wizard.
    pub calibration_out: PathBuf,
    /// The arm's last published state, for a restarted simulated arm to continue from.
    pub arm_restore: Option<PathBuf>,
}

/// What a stage is started with: its whole configuration, typed (the stage's own flags map onto
/// the same struct). The supervisor writes it to the run folder and starts the stage with
/// `--stage-config FILE`.
#[derive(Debug, Clone, PartialEq)]
pub enum StageSettings {
    /// camera-node.
    Camera(stage_config::CameraConfig),
    /// The live RealSense camera (`scripts/realsense-camera`).
    Realsense(stage_config::RealsenseConfig),
    /// pose-node.
    Pose(stage_config::PoseConfig),
    /// correspondence-node.
    Correspondence(stage_config::CorrespondenceConfig),
    /// arm-bridge.
    Arm(stage_config::ArmConfig),
}

impl StageSettings {
    /// The stage's subcommand that streams, if it has subcommands.
    fn subcommand(&self) -> Option<&'static str> {
        match self {
            StageSettings::Camera(_) | StageSettings::Realsense(_) => None,
            _ => Some("run"),
        }
    }

    /// Writes the settings for the stage to read back ([`stage_config::handover`]).
    pub fn hand_over(&self, path: &Path) -> Result<(), stage_config::handover::HandoverError> {
        use stage_config::handover::write;
        match self {
            StageSettings::Camera(c) => write(path, c),
            StageSettings::Realsense(c) => write(path, c),
            StageSettings::Pose(c) => write(path, c),
            StageSettings::Correspondence(c) => write(path, c),
            StageSettings::Arm(c) => write(path, c),
        }
    }

    /// The stage's arguments when its settings are handed over in `file`.
    pub fn args(&self, file: &Path) -> Vec<std::ffi::OsString> {
        let mut args: Vec<std::ffi::OsString> = self.subcommand().into_iter().map(Into::into).collect();
        args.push(stage_config::STAGE_CONFIG_FLAG.into());
        args.push(file.into());
        args
    }
}

/// A stage's settings for this configuration and run.
pub fn stage_settings(stage: Stage, c: &TeleopConfig, state: &RunState) -> StageSettings {
    match stage {
        Stage::Camera if c.camera.source == CameraSource::Realsense => {
            let defaults = stage_config::RealsenseConfig::default();
            StageSettings::Realsense(stage_config::RealsenseConfig {
                serial: c.camera.serial.clone(),
                fps: c.camera.rate_hz.map_or(defaults.fps, |r| r.round() as u32),
                bag: c.camera.file.clone(),
                looping: c.camera.file.is_some() && c.camera.looping,
            })
        }
        Stage::Camera => {
            let mut camera = stage_config::CameraConfig {
                source: c.camera.source,
                file: c.camera.file.clone(),
                rate_hz: c.camera.rate_hz,
                looping: c.camera.looping,
                mirrored: c.camera.mirrored,
                device: c.camera.device.clone(),
                performance: c.camera.performance,
                ..Default::default()
            };
            if let Some(t) = &c.task {
                let (coarse, fine) = t.alphas();
                camera.task = Some(t.task);
                camera.alpha_coarse = coarse;
                camera.alpha_fine = fine;
                camera.constant_alpha = t.constant_alpha();
                camera.operator_seed = t.seed;
                camera.time_limit_s = t.time_limit_s;
            }
            StageSettings::Camera(camera)
        }
        Stage::Pose => StageSettings::Pose(stage_config::PoseConfig {
            variant: state.pose_variant,
            model: c.pose.model,
            threads: u8::try_from(c.pose.threads).unwrap_or(u8::MAX),
            backend: c.pose.backend,
            precision: c.pose.precision,
            hand_size_c: c.pose.hand_size_c,
            max_wait_ms: c.pose.max_wait_ms,
            ..Default::default()
        }),
        Stage::Correspondence => StageSettings::Correspondence(stage_config::CorrespondenceConfig {
            calibration: state.calibration.clone(),
            calibration_out: Some(state.calibration_out.clone()),
            config: c.correspondence.config.clone(),
            frame: None,
            dual_arm: c.correspondence.dual_arm,
            robot: c.arm.robot,
            settings: c.correspondence.settings.clone().map(Box::new),
        }),
        // A real arm keeps its own state: no restore, no start pose, no rendering.
        Stage::Arm if c.arm.backend == ArmBackendKind::Xarm => StageSettings::Arm(stage_config::ArmConfig {
            backend: c.arm.backend,
            host: Some(c.arm.xarm_host.clone().unwrap_or_default()),
            port_offset: c.arm.xarm_port_offset,
            ..Default::default()
        }),
        Stage::Arm if c.arm.backend == ArmBackendKind::Ur => StageSettings::Arm(stage_config::ArmConfig {
            backend: c.arm.backend,
            robot: c.arm.robot,
            host: c.arm.ur_host.clone(),
            power_on: c.arm.ur_power_on,
            unlock_protective_stop: c.arm.ur_unlock_protective_stop,
            ..Default::default()
        }),
        Stage::Arm if c.arm.backend == ArmBackendKind::Franka => {
            StageSettings::Arm(stage_config::ArmConfig {
                backend: c.arm.backend,
                robot: c.arm.robot,
                host: c.arm.franka_host.clone(),
                ..Default::default()
            })
        }
        Stage::Arm if c.arm.backend == ArmBackendKind::So100 => StageSettings::Arm(stage_config::ArmConfig {
            backend: c.arm.backend,
            robot: c.arm.robot,
            serial_port: c.arm.serial_port.clone(),
            calibration: c.arm.calibration.clone(),
            ..Default::default()
        }),
        Stage::Arm => {
            let [w, h] = c.arm.render_size;
            StageSettings::Arm(stage_config::ArmConfig {
                backend: c.arm.backend,
                robot: c.arm.robot,
                dual: c.correspondence.dual_arm,
                task: c
                    .task
                    .as_ref()
                    .filter(|_| !c.correspondence.dual_arm)
                    .map(|t| t.task),
                latency_s: c.arm.latency_s,
                restore: state.arm_restore.clone(),
                start_ee_m: c
                    .arm
                    .start_ee_m
                    .filter(|_| state.arm_restore.is_none())
                    .map(nalgebra::Vector3::from),
                render: c.arm.render,
                render_size: (w, h),
                render_rate_hz: c.arm.render_rate_hz,
                ..Default::default()
            })
        }
    }
}

/// Where the stage binaries are: next to this executable.
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let dir = exe
        .parent()
        .ok_or_else(|| anyhow::anyhow!("cannot tell where {} lives", exe.display()))?;
    // `cargo test` runs from target/<profile>/deps
    let dir = if dir.ends_with("deps") {
        dir.parent().unwrap_or(dir)
    } else {
        dir
    };
    for name in ["camera-node", "pose-node", "correspondence-node", "arm-bridge"] {
        anyhow::ensure!(
            dir.join(name).is_file(),
            "{name} not found next to teleop in {}: build the workspace (cargo build --release)",
            dir.display()
        );
    }
    Ok(dir.to_path_buf())
}

/// Whether a stage is up, waiting to restart, or given up on.
#[derive(Debug, Clone, PartialEq)]
pub enum Health {
    /// Running.
    Running,
    /// Died; restarts at the given time.
    Restarting {
        /// When.
        at: Instant,
    },
    /// Not running and not restarted (restarts are off, or it failed too often).
    Down {
        /// The last error line of its log.
        last_error: String,
    },
    /// Not started yet.
    Stopped,
    /// Runs on the other machine (`link.role`), reached over the link.
    Remote,
}

/// One stage's process.
pub struct StageProcess {
    /// Which stage.
    pub stage: Stage,
    /// What runs.
    pub program: Program,
    child: Option<Child>,
    started: Option<Instant>,
    /// Times it was restarted.
    pub restarts: u32,
    /// Failures in a row (deaths soon after a start).
    pub failures: u32,
    /// Up, restarting or down.
    pub health: Health,
    log: PathBuf,
    /// Where it reports why it failed ([`stage_runtime::report::REPORT_ENV`]).
    report: PathBuf,
}

impl StageProcess {
    /// The process id, while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// The stage's log file.
    pub fn log(&self) -> &Path {
        &self.log
    }

    /// Why it last failed: its own report ([`stage_runtime::report`]) when it wrote one, else
    /// the last line of its log.
    pub fn last_error(&self) -> String {
        last_error(&self.report, &log_tail(&self.log))
    }
}

/// The last lines of a log (its last 64 KiB), empty ones left out.
fn log_tail(log: &Path) -> Vec<String> {
    let Ok(mut f) = File::open(log) else {
        return Vec::new();
    };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let _ = f.seek(SeekFrom::Start(len.saturating_sub(64 << 10)));
    BufReader::new(f)
        .lines()
        .map_while(Result::ok)
        .filter(|l| !l.trim().is_empty())
        .collect()
}

/// The last line of a log (for a process that writes no report: the link's tunnel, the
/// RealSense script).
pub fn last_log_line(log: &Path) -> String {
    log_tail(log).pop().unwrap_or_default()
}

/// Why a stage failed: the last failure it reported as data, else the last line of its log.
fn last_error(report: &Path, log_lines: &[String]) -> String {
    match stage_runtime::report::read_last(report) {
        Some(failure) => failure.message,
        None => log_lines.last().cloned().unwrap_or_default(),
    }
}

/// Where a native crash's summary line is, if the log ends with one (a few lines may follow it:
/// the Rust runtime's stack-overflow report, another thread's last words).
fn crash_summary(lines: &[String]) -> Option<usize> {
    let from = lines.len().saturating_sub(10);
    lines[from..]
        .iter()
        .rposition(|l| l.contains(stage_runtime::crash::SUMMARY_MARK))
        .map(|i| from + i)
}

/// The report a stage wrote when it crashed in native code ([`stage_runtime::crash`]), from its
/// `fatal signal` line to the end, if the log ends with one.
pub fn crash_report(log: &Path) -> Option<String> {
    crash_report_in(&log_tail(log))
}

fn crash_report_in(lines: &[String]) -> Option<String> {
    let end = crash_summary(lines)?;
    let start = lines[..end]
        .iter()
        .rposition(|l| l.contains(stage_runtime::crash::HEADER_MARK))?;
    Some(lines[start..].join("\n"))
}

/// Why a run that needs every stage (a demo, a benchmark) stops when `died` (a
/// [`StageEvent::Died`]) happened during `activity`: the stage, how it died, its last error,
/// where its log is, and its crash report when it crashed in native code.
pub fn died_during(activity: &str, died: &StageEvent, run_dir: &Path) -> String {
    let StageEvent::Died {
        stage,
        status,
        last_error,
        crash_report,
        ..
    } = died
    else {
        return format!("{activity} stopped: {died:?}");
    };
    let report = crash_report
        .as_ref()
        .map(|r| format!("\n{r}"))
        .unwrap_or_default();
    format!(
        "{stage} died during {activity} ({status}): {last_error}; see {}{report}",
        run_dir.display()
    )
}

/// What happened to a stage.
#[derive(Debug, Clone, PartialEq)]
pub enum StageEvent {
    /// It exited or was killed.
    Died {
        /// Which.
        stage: Stage,
        /// Its program.
        program: String,
        /// How.
        status: String,
        /// Whether it exited with status 0 (a stage that finished, like the scripted operator).
        exited_cleanly: bool,
        /// The last error line of its log.
        last_error: String,
        /// Its crash report, when it crashed in native code ([`crash_report`]).
        crash_report: Option<String>,
    },
    /// It was started again.
    Restarted {
        /// Which.
        stage: Stage,
        /// Its program.
        program: String,
        /// New pid.
        pid: u32,
    },
    /// A process beside the stages (the link's tunnel, the render node) exited; it is started
    /// again after a second. The arm goes on: without the tunnel it holds (its commands go
    /// stale), without the render node only the robot's camera views pause.
    SideDied {
        /// Which ([`SideProcess::name`]).
        name: &'static str,
        /// Its program.
        program: String,
        /// How.
        status: String,
        /// The last error line of its log.
        last_error: String,
        /// Its crash report, when it crashed in native code.
        crash_report: Option<String>,
    },
    /// It failed too often in a row and is left down.
    GaveUp {
        /// Which.
        stage: Stage,
        /// Its program.
        program: String,
        /// Failures in a row.
        failures: u32,
        /// The last error line of its log.
        last_error: String,
    },
}

/// A process the supervisor keeps running beside the stages, started again a second after it
/// ends: the link's tunnel ([`crate::link`]), the render node (the simulated robot's cameras).
pub struct SideProcess {
    /// What it is, as the status and the logs name it ("link tunnel", "render").
    pub name: &'static str,
    program: PathBuf,
    args: Vec<String>,
    dir: Option<PathBuf>,
    env: Vec<(String, String)>,
    child: Option<Child>,
    restart_at: Option<Instant>,
    /// Times it was restarted.
    pub restarts: u32,
    log: PathBuf,
    report: Option<PathBuf>,
}

impl SideProcess {
    /// The process id, while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Its log file.
    pub fn log(&self) -> &Path {
        &self.log
    }

    /// Its program's file name.
    pub fn program_name(&self) -> String {
        self.program
            .file_name()
            .map_or_else(|| self.name.to_owned(), |n| n.to_string_lossy().into_owned())
    }

    fn spawn(&mut self) -> anyhow::Result<()> {
        let mut command = Command::new(&self.program);
        command
            .args(&self.args)
            .envs(self.env.iter().map(|(k, v)| (k, v)));
        if let Some(dir) = &self.dir {
            command.current_dir(dir);
        }
        if let Some(report) = &self.report {
            let _ = std::fs::remove_file(report);
            command.env(stage_runtime::report::REPORT_ENV, report);
        }
        let child = spawn_logged(&mut command, &self.log).map_err(|e| {
            anyhow::anyhow!("cannot start the {} ({}): {e}", self.name, self.program.display())
        })?;
        self.child = Some(child);
        self.restart_at = None;
        Ok(())
    }

    fn poll(&mut self, events: &mut Vec<StageEvent>) -> anyhow::Result<()> {
        if let Some(child) = &mut self.child {
            if let Some(status) = child.try_wait()? {
                self.child = None;
                self.restart_at = Some(Instant::now() + Duration::from_secs(1));
                let lines = log_tail(&self.log);
                let last_error = match &self.report {
                    Some(r) => last_error(r, &lines),
                    None => last_log_line(&self.log),
                };
                events.push(StageEvent::SideDied {
                    name: self.name,
                    program: self.program_name(),
                    status: status.to_string(),
                    last_error,
                    crash_report: crash_report_in(&lines),
                });
            }
        }
        if self.restart_at.is_some_and(|at| Instant::now() >= at) {
            self.spawn()?;
            self.restarts += 1;
        }
        Ok(())
    }

    fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            terminate(&mut child, Duration::from_secs(3));
        }
    }
}

/// The render node for `config`'s simulated arm, when it renders (its settings handed over in
/// `run_dir`).
fn render_process(
    config: &TeleopConfig,
    state: &RunState,
    bin: &Path,
    run_dir: &Path,
) -> anyhow::Result<Option<SideProcess>> {
    let StageSettings::Arm(arm) = stage_settings(Stage::Arm, config, state) else {
        return Ok(None);
    };
    if arm.backend != ArmBackendKind::Sim || !arm.render {
        return Ok(None);
    }
    let handed_over = run_dir.join("render-node.config.json");
    stage_config::handover::write(&handed_over, &arm)?;
    Ok(Some(SideProcess {
        name: "render",
        program: bin.join("render-node"),
        args: vec!["--stage-config".into(), handed_over.display().to_string()],
        dir: None,
        env: vec![
            (transport::DOMAIN_ENV.into(), config.supervisor.domain.clone()),
            (SUPERVISOR_PID_ENV.into(), std::process::id().to_string()),
            (
                "RUST_LOG".into(),
                std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
            ),
        ],
        child: None,
        restart_at: None,
        restarts: 0,
        log: run_dir.join("render-node.log"),
        report: Some(run_dir.join("render-node.failure.jsonl")),
    }))
}

/// All four stages.
pub struct Pipeline {
    config: TeleopConfig,
    /// What the stages' arguments depend on besides the configuration.
    pub state: RunState,
    domain: String,
    run_dir: PathBuf,
    /// The stages, in [`Stage::ALL`] order.
    pub stages: Vec<StageProcess>,
    /// The link to the other machine, when the stages are split between two.
    pub link: Option<SideProcess>,
    /// The render node, when the simulated arm's cameras are rendered on this machine.
    pub render: Option<SideProcess>,
}

impl Pipeline {
    /// Prepares the stages of `config` in `domain` (nothing runs yet); logs go to `run_dir`.
    pub fn new(config: &TeleopConfig, run_dir: &Path) -> anyhow::Result<Self> {
        std::fs::create_dir_all(run_dir)?;
        let bin = bin_dir()?;
        let here = crate::link::local_stages(config.link.role);
        let stages = Stage::ALL
            .iter()
            .map(|&s| {
                let program = program(s, config, &bin);
                StageProcess {
                    stage: s,
                    log: run_dir.join(format!("{}.log", program.name)),
                    report: run_dir.join(format!("{}.failure.jsonl", program.name)),
                    program,
                    child: None,
                    started: None,
                    restarts: 0,
                    failures: 0,
                    health: if here.contains(&s) {
                        Health::Stopped
                    } else {
                        Health::Remote
                    },
                }
            })
            .collect();
        let link = match config.link.role {
            crate::config::Role::All => None,
            _ => {
                let launch =
                    crate::link::prepare(&config.link, &config.supervisor.domain, &run_dir.join("link"))?;
                Some(SideProcess {
                    name: "link tunnel",
                    program: launch.program,
                    args: launch.args,
                    dir: Some(launch.dir),
                    env: vec![(
                        "IOX2_LOG_LEVEL".into(),
                        std::env::var("IOX2_LOG_LEVEL").unwrap_or_else(|_| "Warn".into()),
                    )],
                    child: None,
                    restart_at: None,
                    restarts: 0,
                    log: run_dir.join("link-tunnel.log"),
                    report: None,
                })
            }
        };
        let state = RunState {
            pose_variant: config.pose.variant,
            calibration: config.correspondence.calibration.clone(),
            calibration_out: run_dir.join("calibration.json"),
            arm_restore: None,
        };
        let render = if here.contains(&Stage::Arm) {
            render_process(config, &state, &bin, run_dir)?
        } else {
            None
        };
        Ok(Self {
            state,
            config: config.clone(),
            domain: config.supervisor.domain.clone(),
            run_dir: run_dir.to_path_buf(),
            stages,
            link,
            render,
        })
    }

    /// The folder holding the logs.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// The configuration the stages run with.
    pub fn config(&self) -> &TeleopConfig {
        &self.config
    }

    /// The stage's process.
    pub fn process(&self, stage: Stage) -> &StageProcess {
        &self.stages[stage as usize]
    }

    fn spawn(&mut self, stage: Stage) -> anyhow::Result<u32> {
        let settings = stage_settings(stage, &self.config, &self.state);
        let p = &mut self.stages[stage as usize];
        let handed_over = self.run_dir.join(format!("{}.config.json", p.program.name));
        settings.hand_over(&handed_over)?;
        // a report left by an earlier run of the stage is not this run's
        let _ = std::fs::remove_file(&p.report);
        let mut command = Command::new(&p.program.path);
        command
            .args(settings.args(&handed_over))
            .env(stage_runtime::report::REPORT_ENV, &p.report)
            .env(transport::DOMAIN_ENV, &self.domain)
            .env(SUPERVISOR_PID_ENV, std::process::id().to_string())
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
            );
        let child = spawn_logged(&mut command, &p.log).map_err(|e| {
            anyhow::anyhow!(
                "cannot start {} ({}): {e}",
                p.program.name,
                p.program.path.display()
            )
        })?;
        let pid = child.id();
        p.child = Some(child);
        p.started = Some(Instant::now());
        p.health = Health::Running;
        Ok(pid)
    }

    /// Whether `stage` runs on this machine.
    pub fn is_local(&self, stage: Stage) -> bool {
        self.stages[stage as usize].health != Health::Remote
    }

    /// Starts the link (when there is one) and every stage of this machine (the arm first, so
    /// it holds before commands come).
    pub fn start(&mut self) -> anyhow::Result<()> {
        if let Some(link) = &mut self.link {
            link.spawn()?;
        }
        for s in [Stage::Arm, Stage::Correspondence, Stage::Pose, Stage::Camera] {
            if self.is_local(s) {
                self.spawn(s)?;
            }
        }
        if let Some(render) = &mut self.render {
            render.spawn()?;
        }
        Ok(())
    }

    /// Notices dead stages, restarts them with backoff, gives up on those that keep failing.
    /// `before_restart` runs just before a stage is started again (to save what it resumes from).
    pub fn poll(
        &mut self,
        mut before_restart: impl FnMut(Stage, &mut RunState),
    ) -> anyhow::Result<Vec<StageEvent>> {
        let sup = self.config.supervisor.clone();
        let mut events = Vec::new();
        for side in [&mut self.link, &mut self.render].into_iter().flatten() {
            side.poll(&mut events)?;
        }
        for stage in Stage::ALL {
            let p = &mut self.stages[stage as usize];
            if let Some(child) = &mut p.child {
                if let Some(status) = child.try_wait()? {
                    p.child = None;
                    let ran = p.started.map_or(Duration::ZERO, |t| t.elapsed());
                    if ran.as_secs_f64() >= sup.healthy_after_s {
                        p.failures = 0;
                    }
                    p.failures += 1;
                    let lines = log_tail(&p.log);
                    let last_error = last_error(&p.report, &lines);
                    events.push(StageEvent::Died {
                        stage,
                        program: p.program.name.clone(),
                        status: status.to_string(),
                        exited_cleanly: status.success(),
                        last_error: last_error.clone(),
                        crash_report: crash_report_in(&lines),
                    });
                    p.health = if !sup.restart {
                        Health::Down { last_error }
                    } else if p.failures > sup.max_failures {
                        events.push(StageEvent::GaveUp {
                            stage,
                            program: p.program.name.clone(),
                            failures: p.failures - 1,
                            last_error: last_error.clone(),
                        });
                        Health::Down { last_error }
                    } else {
                        let delay = (sup.restart_delay_s * 2f64.powi(p.failures as i32 - 1))
                            .min(sup.restart_max_delay_s);
                        Health::Restarting {
                            at: Instant::now() + Duration::from_secs_f64(delay),
                        }
                    };
                }
            }
            if let Health::Restarting { at } = self.stages[stage as usize].health {
                if Instant::now() >= at {
                    before_restart(stage, &mut self.state);
                    let pid = self.spawn(stage)?;
                    self.stages[stage as usize].restarts += 1;
                    let program = self.stages[stage as usize].program.name.clone();
                    events.push(StageEvent::Restarted { stage, program, pid });
                }
            }
        }
        Ok(events)
    }

    /// Replaces the pose node with `variant`; the other stages keep running.
    pub fn swap_pose(&mut self, variant: PoseVariant) -> anyhow::Result<u32> {
        self.state.pose_variant = variant;
        self.restart(Stage::Pose)
    }

    /// Restarts `stage` now (its arguments rebuilt); the other stages keep running.
    pub fn restart(&mut self, stage: Stage) -> anyhow::Result<u32> {
        anyhow::ensure!(
            self.is_local(stage),
            "the {stage} stage runs on the other machine (link.role = {:?}): restart it there",
            self.config.link.role
        );
        let p = &mut self.stages[stage as usize];
        if let Some(mut child) = p.child.take() {
            terminate(&mut child, Duration::from_secs(3));
        }
        p.failures = 0;
        let pid = self.spawn(stage)?;
        self.stages[stage as usize].restarts += 1;
        Ok(pid)
    }

    /// Stops `stage` and keeps it down (not restarted) with `why` in the status, until
    /// [`Pipeline::restart`] starts it again.
    pub fn hold_down(&mut self, stage: Stage, why: &str) {
        let p = &mut self.stages[stage as usize];
        if p.health == Health::Remote {
            return;
        }
        if let Some(mut child) = p.child.take() {
            terminate(&mut child, Duration::from_secs(3));
        }
        p.health = Health::Down {
            last_error: why.to_owned(),
        };
    }

    /// The stage's pid.
    pub fn pid(&self, stage: Stage) -> Option<u32> {
        self.stages[stage as usize].pid()
    }

    /// Stops every stage: SIGTERM, then SIGKILL after 3 s.
    pub fn shutdown(&mut self) {
        for p in &mut self.stages {
            if let Some(child) = &p.child {
                signal(child.id(), rustix::process::Signal::TERM);
            }
        }
        for p in &mut self.stages {
            if let Some(mut child) = p.child.take() {
                terminate(&mut child, Duration::from_secs(3));
            }
            if p.health != Health::Remote {
                p.health = Health::Stopped;
            }
        }
        if let Some(render) = &mut self.render {
            render.stop();
        }
        // The tunnel last: the stages' final messages (the arm's hold) still cross.
        if let Some(link) = &mut self.link {
            link.stop();
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Starts `command` with no input and its output appended to `log`.
fn spawn_logged(command: &mut Command, log: &Path) -> std::io::Result<Child> {
    let log = File::options().create(true).append(true).open(log)?;
    command
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
}

/// Sends `sig` to process `pid` (one of ours).
pub fn signal(pid: u32, sig: rustix::process::Signal) {
    if let Some(pid) = rustix::process::Pid::from_raw(pid as i32) {
        let _ = rustix::process::kill_process(pid, sig);
    }
}

fn terminate(child: &mut Child, grace: Duration) {
    signal(child.id(), rustix::process::Signal::TERM);
    let start = Instant::now();
    while start.elapsed() < grace {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A configuration that sets every stage setting the supervisor hands over away from its
    /// default, so that a setting dropped on the way shows.
    fn unusual_config() -> (TeleopConfig, RunState) {
        let mut c = TeleopConfig::default();
        c.camera.rate_hz = Some(15.0);
        c.camera.looping = true;
        c.camera.mirrored = true;
        c.camera.file = Some("/data/take.mcap".into());
        c.camera.performance = shared_types::config::Performance::FollowWizard;
        c.pose.threads = 2;
        c.pose.hand_size_c = 1.25;
        c.pose.max_wait_ms = 10.0;
        c.pose.model = shared_types::config::ModelKind::Lite;
        c.correspondence.config = Some("/etc/corr.toml".into());
        let mut corr = stage_config::correspondence_settings::Config {
            lock_orientation: true,
            ..Default::default()
        };
        corr.scaling.alpha_coarse = 0.45;
        c.correspondence.settings = Some(corr);
        c.arm.latency_s = 0.5;
        c.arm.render = true;
        c.arm.render_size = [160, 120];
        c.arm.render_rate_hz = 6.0;
        c.arm.start_ee_m = Some([0.3, -0.1, 0.05]);
        c.task = Some(crate::config::TaskRun {
            task: task_scenes::Task::PegInHole,
            constant_alpha: Some(0.7),
            seed: 11,
            time_limit_s: 90.0,
        });
        let state = RunState {
            pose_variant: PoseVariant::Mono,
            calibration: Some("/runs/cal.json".into()),
            calibration_out: "/runs/out.json".into(),
            arm_restore: None,
        };
        (c, state)
    }

    /// Reads a hand-over back as the stage does, and checks it is the settings whole.
    fn round_trip(settings: &StageSettings, dir: &Path) {
        use stage_config::handover::read;
        let file = dir.join("stage.json");
        settings.hand_over(&file).unwrap();
        let back = match settings {
            StageSettings::Camera(_) => StageSettings::Camera(read(&file).unwrap()),
            StageSettings::Realsense(_) => StageSettings::Realsense(read(&file).unwrap()),
            StageSettings::Pose(_) => StageSettings::Pose(read(&file).unwrap()),
            StageSettings::Correspondence(_) => StageSettings::Correspondence(read(&file).unwrap()),
            StageSettings::Arm(_) => StageSettings::Arm(read(&file).unwrap()),
        };
        assert_eq!(&back, settings);
        let args = settings.args(&file);
        assert_eq!(args[args.len() - 2], "--stage-config");
    }

    #[test]
    fn every_stage_gets_its_whole_configuration_through_the_hand_over() {
        let dir = std::env::temp_dir().join(format!("teleop-handover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (c, state) = unusual_config();
        for stage in Stage::ALL {
            round_trip(&stage_settings(stage, &c, &state), &dir);
        }
        let StageSettings::Camera(camera) = stage_settings(Stage::Camera, &c, &state) else {
            panic!("camera-node runs the camera");
        };
        assert_eq!(
            (
                camera.rate_hz,
                camera.task,
                camera.constant_alpha,
                camera.operator_seed
            ),
            (Some(15.0), Some(task_scenes::Task::PegInHole), Some(0.7), 11)
        );
        let StageSettings::Pose(pose) = stage_settings(Stage::Pose, &c, &state) else {
            panic!("pose-node runs the pose stage");
        };
        assert_eq!(
            (pose.variant, pose.threads, pose.max_wait_ms),
            (PoseVariant::Mono, 2, 10.0)
        );
        let StageSettings::Arm(arm) = stage_settings(Stage::Arm, &c, &state) else {
            panic!("arm-bridge runs the arm");
        };
        assert_eq!(
            (
                arm.task,
                arm.latency_s,
                arm.render_size,
                arm.start_ee_m.map(|p| p.x)
            ),
            (Some(task_scenes::Task::PegInHole), 0.5, (160, 120), Some(0.3))
        );
        // the live RealSense, a real xArm, and a restart from a saved arm state
        let mut c = c;
        c.camera.source = CameraSource::Realsense;
        c.camera.serial = Some("123456".into());
        round_trip(&stage_settings(Stage::Camera, &c, &state), &dir);
        let restored = RunState {
            arm_restore: Some("/runs/arm.json".into()),
            ..state.clone()
        };
        let StageSettings::Arm(arm) = stage_settings(Stage::Arm, &c, &restored) else {
            panic!("arm-bridge runs the arm");
        };
        assert!(arm.restore.is_some() && arm.start_ee_m.is_none(), "{arm:?}");
        c.arm.backend = ArmBackendKind::Xarm;
        c.arm.xarm_host = Some("192.0.2.7".into());
        round_trip(&stage_settings(Stage::Arm, &c, &state), &dir);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_stage_s_reported_failure_is_its_last_error_and_a_crash_report_in_its_log_only_its_latest() {
        use stage_runtime::report::{FailureKind, StageFailure};
        let dir = std::env::temp_dir().join(format!("teleop-crash-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("arm-bridge.log");
        let failures = dir.join("arm-bridge.failure.jsonl");
        let summary = "arm-bridge: crashed with SIGSEGV in thread 'render' at libmujoco.so(mj_step+0x10); the backtrace is above";
        let report = format!(
            "arm-bridge: fatal signal SIGSEGV (invalid memory access) in thread 'render': address 0x8, instruction 0x1\n\
            backtrace:\n   0: mj_step\n{summary}\n"
        );
        let write_failure = |kind, message: &str| {
            let f = StageFailure {
                program: "arm-bridge".into(),
                kind,
                message: message.into(),
            };
            std::fs::write(&failures, serde_json::to_string(&f).unwrap() + "\n").unwrap();
        };
        std::fs::write(
            &log,
            format!("WARN arm-bridge: cannot reach the arm\n{report}WARN late line\n"),
        )
        .unwrap();
        write_failure(FailureKind::Crash, summary);
        assert_eq!(last_error(&failures, &log_tail(&log)), summary);
        let r = crash_report(&log).unwrap();
        assert!(
            r.starts_with("arm-bridge: fatal signal SIGSEGV") && r.contains("0: mj_step"),
            "{r}"
        );
        // restarted, then an ordinary failure: the old crash is not this death's cause
        let later: String = (0..20).map(|i| format!("INFO step {i}\n")).collect();
        std::fs::write(
            &log,
            format!("{report}{later}arm-bridge: the arm refused: connection reset\n"),
        )
        .unwrap();
        write_failure(FailureKind::Error, "the arm refused: connection reset");
        assert_eq!(
            last_error(&failures, &log_tail(&log)),
            "the arm refused: connection reset"
        );
        assert_eq!(crash_report(&log), None);
        // a process that reports nothing (killed with SIGKILL): the last line of its log
        std::fs::remove_file(&failures).unwrap();
        assert_eq!(
            last_error(&failures, &log_tail(&log)),
            "arm-bridge: the arm refused: connection reset"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
