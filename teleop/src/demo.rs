//! `teleop demo`: the scripted operator drives the whole pipeline into the simulated arm, and
//! the supervisor drives the calibration wizard as a person at the console would: it starts the
//! wizard, the operator performs each stroke when the wizard asks for it, the supervisor
//! accepts each fit (or asks for a redo), the correspondence switches to the calibration, and
//! the operator performs the task. Everything is recorded to MCAP; a summary is printed.

use crate::config::TeleopConfig;
use crate::monitor::percentiles;
use crate::record::{EpisodeCommand, Recorder};
use crate::stages::StageEvent;
use crate::supervise::Supervisor;
use crate::wizard_client::WizardClient;
use shared_types::calibration::{Axis, Calibration, CalibrationStatus, WizardAction, WizardPhase};
use shared_types::command::ArmCommands;
use shared_types::config::{CameraSource, Performance};
use shared_types::hands::HandPoses;
use shared_types::operator::{OperatorStatus, Phase};
use shared_types::Stage;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use task_scenes::{Progress, Task};
use transport::StreamSubscriber;

/// correspondence-node settings of the demo task: the operator's motions are scaled up (alpha
/// 0.6 instead of 0.3) since the scripted strokes are short.
fn demo_correspondence() -> stage_config::correspondence_settings::Config {
    let mut c = stage_config::correspondence_settings::Config::default();
    c.scaling.alpha_coarse = 0.6;
    c
}

/// Where the simulated arm starts: just above and beside the cube (which is at (0.315, 0.02,
/// -0.0875) in the arm's base frame; both at the arm's task scale); the correspondence
/// continues from there.
pub const DEMO_START_EE_M: [f64; 3] = [0.264, -0.006, -0.0475];

/// Countdown before each stroke in the demo, seconds (a person gets the default 3 s).
const DEMO_COUNTDOWN_S: f64 = 1.5;
/// Seconds each stroke is recorded.
const DEMO_STROKE_S: f64 = 3.0;
/// The demo gives up after this long.
const DEMO_TIMEOUT: Duration = Duration::from_secs(150);

/// What the demo reports.
#[derive(Debug, serde::Serialize)]
pub struct DemoSummary {
    /// The calibration file.
    pub calibration: Option<PathBuf>,
    /// Its fit: inlier ratios, axis angles, origin RMS.
    pub calibration_quality: Option<serde_json::Value>,
    /// Refused strokes the wizard had redone.
    pub strokes_redone: u32,
    /// Fraction of hand-pose messages with the right hand's wrist in 3D.
    pub right_hand_tracking_rate: f64,
    /// Per-stage latency p50/p99, ms.
    pub latency_ms: serde_json::Value,
    /// Largest distance the cube moved from where it started, metres.
    pub cube_moved_m: Option<f64>,
    /// Whether it moved more than 1 cm.
    pub cube_moved: bool,
    /// The recording.
    pub recording: PathBuf,
    /// Alpha values commanded, in order of appearance.
    pub alphas_seen: Vec<f32>,
    /// Alpha over time: [seconds, alpha] at the start and at every change while the arm was
    /// driven, on the capture clock from the first driving command (the paper's alpha plot).
    pub alpha_over_time: Vec<(f64, f32)>,
    /// How the clutch was used: engagements and seconds engaged (capture clock).
    pub clutch_use: ClutchUse,
    /// Of the frames on which the script holds the clutch, the fraction whose command had it.
    pub clutch_engaged_fraction: Option<f64>,
    /// End-effector path length while tracking, metres.
    pub ee_path_m: f64,
    /// The operator's phases, in order.
    pub phases: Vec<String>,
    /// The simulated task, when one was run (`--task`).
    pub task: Option<TaskOutcome>,
    /// Stages that died during the demo and were started again by the supervisor, as
    /// `teleop run` does (the simulated arm continues from its last published state). Empty
    /// in a healthy run.
    pub stage_deaths: Vec<StageDeath>,
}

/// A stage that died during the demo.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StageDeath {
    /// Its program.
    pub program: String,
    /// How it died.
    pub status: String,
    /// The last error line of its log.
    pub last_error: String,
    /// Seconds into the demo.
    pub at_s: f64,
    /// What it wrote when it crashed in native code: the faulting thread and its backtrace.
    pub crash_report: Option<String>,
}

impl StageDeath {
    fn new(
        program: &str,
        status: &str,
        last_error: &str,
        crash_report: &Option<String>,
        at: Duration,
    ) -> Self {
        Self {
            program: program.to_owned(),
            status: status.to_owned(),
            last_error: last_error.to_owned(),
            at_s: at.as_secs_f64(),
            crash_report: crash_report.clone(),
        }
    }

    /// Logs the death (even with --quiet: a crash must never pass unseen), `resume` saying how
    /// the supervisor goes on.
    fn said(self, resume: &str) -> Self {
        tracing::warn!(
            "{} died at t = {:.1} s ({}): {}; the supervisor starts it again{resume}",
            self.program,
            self.at_s,
            self.status,
            self.last_error
        );
        if let Some(r) = &self.crash_report {
            tracing::warn!("{}'s crash report:\n{r}", self.program);
        }
        self
    }
}

/// How a task went, judged from the simulation's object poses (the arm state), never from
/// what the operator believes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TaskOutcome {
    /// The task.
    pub name: String,
    /// Constant alpha of the run (`None`: dynamic scaling).
    pub constant_alpha: Option<f64>,
    /// The operator's seed.
    pub seed: u64,
    /// Done at some point (and, for pick-and-place, still done at the end).
    pub success: bool,
    /// Seconds from the first driving command to the first moment the task was done.
    pub time_s: Option<f64>,
    /// The progress at the end.
    pub progress: Progress,
    /// The highest the first object rose above where it rested at the start, metres.
    pub lifted_m: Option<f64>,
    /// Dual arm: the container's largest tilt from upright while the operator lifted,
    /// carried and set it down, degrees (one that slipped or tipped in the hands shows here
    /// even if it ended where it should).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_tilt_deg: Option<f64>,
    /// Dual arm: its largest tilt while the operator let go and moved away, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub release_tilt_deg: Option<f64>,
}

/// How the clutch was used.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct ClutchUse {
    /// Times the clutch engaged.
    pub engagements: u32,
    /// Seconds it was engaged.
    pub seconds: f64,
}

/// Runs the demo; writes the recording to `record` (camera images too if `record_images`),
/// serves the console on `console` and writes a contact sheet to `video`.
pub fn run(
    mut config: TeleopConfig,
    record: &Path,
    quiet: bool,
    console: Option<std::net::SocketAddr>,
    video: Option<&Path>,
    record_images: bool,
) -> anyhow::Result<DemoSummary> {
    config.camera.source = CameraSource::Synthetic;
    config.camera.file = None;
    config.camera.looping = false;
    config.camera.performance = Performance::FollowWizard;
    config.correspondence.calibration = None;
    let task = config.task.filter(|t| t.task != Task::Lift);
    let timeout = match &task {
        Some(t) => {
            config.arm.start_ee_m = t.task.start_ee_m();
            // each hand drives one arm
            config.correspondence.dual_arm = t.task == Task::DualArm;
            Duration::from_secs_f64(t.time_limit_s + 90.0)
        }
        None => {
            // at the arm's scale (the small arm's scene is the large arms' scaled about its base)
            let scale = config.arm.robot.task_scale();
            config
                .arm
                .start_ee_m
                .get_or_insert(DEMO_START_EE_M.map(|v| v * scale));
            DEMO_TIMEOUT
        }
    };
    config.task = task;
    let dir = crate::run_dir("demo");
    std::fs::create_dir_all(&dir)?;
    if let Some(t) = &task {
        // The task's scaling, which the operator was told: it must be this one.
        config.correspondence.settings = Some(t.correspondence_settings());
    } else if config.correspondence.config.is_none() {
        config.correspondence.settings = Some(demo_correspondence());
    }
    let mut sup = Supervisor::start(&config, &dir, console)?;
    let hands = StreamSubscriber::<HandPoses>::with_buffer(&sup.node, 64)?;
    let commands = StreamSubscriber::<ArmCommands>::with_buffer(&sup.node, 64)?;
    let operator = StreamSubscriber::<OperatorStatus>::with_buffer(&sup.node, 64)?;
    let wizard_status = StreamSubscriber::<CalibrationStatus>::with_buffer(&sup.node, 16)?;
    let mut wizard = WizardClient::new(&sup.node)?;
    let mut recorder = Recorder::new(
        &sup.node,
        record,
        record_images,
        config.recording,
        config.arm.render_rate_hz,
    )?;
    // one episode, from when the operator starts driving the arm to the end
    let episode_task = match &task {
        Some(t) => format!("the {} task", shared_types::config::value_name(&t.task)),
        None => "move the cube".to_owned(),
    };
    let mut episode_started = false;
    let mut sheet = video
        .map(|v| crate::contact_sheet::ContactSheet::new(&sup.node, v))
        .transpose()?;
    let say = |s: String| {
        if !quiet {
            tracing::info!("{s}");
        }
    };
    say(format!("pipeline started; logs in {}", dir.display()));
    let mut run = DemoRun {
        task: task.map(|t| t.task),
        ..DemoRun::default()
    };
    let start = Instant::now();
    let mut camera_done = false;
    while !camera_done {
        let out = sup.step(Duration::from_millis(20))?;
        recorder.poll()?;
        let said = crate::supervise::apply_episodes(Some(&mut recorder), &out.episodes);
        if said.is_some() || out.status.is_some() {
            sup.show_recording(Some(recorder.status()), said);
        }
        for ev in &out.events {
            match ev {
                // the scripted operator is done: it must not start over
                StageEvent::Died {
                    stage: Stage::Camera,
                    exited_cleanly: true,
                    ..
                } => {
                    sup.pipeline
                        .hold_down(Stage::Camera, "the scripted operator is done");
                    camera_done = true;
                }
                // the operator's script cannot resume, nor can a stage that is not restarted
                died @ StageEvent::Died { stage, .. }
                    if *stage == Stage::Camera || !config.supervisor.restart =>
                {
                    anyhow::bail!(crate::stages::died_during("the demo", died, &dir))
                }
                // as in `teleop run`, the supervisor starts it again (the simulated arm from
                // its last published state; the render node a second later, the arm going on);
                // the summary lists it
                StageEvent::Died {
                    stage,
                    program,
                    status,
                    last_error,
                    crash_report,
                    ..
                } => {
                    let resume = if *stage == Stage::Arm {
                        " from the arm's last state"
                    } else {
                        ""
                    };
                    let death = StageDeath::new(program, status, last_error, crash_report, start.elapsed());
                    run.stage_deaths.push(death.said(resume));
                }
                StageEvent::SideDied {
                    program,
                    status,
                    last_error,
                    crash_report,
                    ..
                } => {
                    let death = StageDeath::new(program, status, last_error, crash_report, start.elapsed());
                    run.stage_deaths.push(death.said(" (the arm goes on)"));
                }
                StageEvent::GaveUp { .. } => {
                    anyhow::bail!("the demo cannot go on: {ev:?}; see {}", dir.display())
                }
                _ => {}
            }
        }
        if out.stop {
            break;
        }
        while let Ok(Some(h)) = hands.next() {
            run.poses += 1;
            run.tracked += u64::from(h.right.wrist_position().is_some());
        }
        while let Ok(Some(o)) = operator.next() {
            run.operator(&o, &say);
        }
        while let Ok(Some(c)) = commands.next() {
            run.command(&c);
            if !episode_started && run.driving_started.is_some() {
                episode_started = true;
                say(recorder.episode(EpisodeCommand::Start(Some(episode_task.clone())))?);
            }
        }
        while let Ok(Some(w)) = wizard_status.next() {
            run.drive_wizard(&w, &mut wizard, sup.monitor.counts.poses, &say)?;
        }
        run.arm(&sup.monitor);
        if let Some(s) = &mut sheet {
            s.poll()?;
        }
        anyhow::ensure!(
            start.elapsed() < timeout,
            "the demo did not finish in {} s; see {}",
            timeout.as_secs(),
            dir.display()
        );
    }
    // let the last commands reach the arm and the recorder
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(700) {
        if sup.step(Duration::from_millis(20))?.stop {
            break; // stopped by a signal: no waiting
        }
        recorder.poll()?;
        run.arm(&sup.monitor);
    }
    sup.pipeline.shutdown();
    recorder.finish()?;
    if let Some(s) = sheet {
        let path = s.finish()?;
        say(format!("{} written", path.display()));
    }
    let trips = sup.monitor.trips();
    let lat = |f: &dyn Fn(&crate::monitor::Trip) -> f64| {
        percentiles(&trips, f)
            .map(|p| serde_json::json!({ "p50": p.p50, "p99": p.p99 }))
            .unwrap_or(serde_json::Value::Null)
    };
    let quality = run.calibration.as_deref().map(Calibration::load).transpose()?.map(|c| {
        serde_json::json!({
            "id": format!("{:016x}", c.id), "inlier_ratio": c.inlier_ratio, "axis_angles_deg": c.axis_angles_deg,
            "origin_rms_m": c.origin_rms_m, "straightness": c.strokes.map(|s| s.straightness()),
        })
    });
    Ok(DemoSummary {
        calibration: run.calibration,
        calibration_quality: quality,
        strokes_redone: run.redone,
        right_hand_tracking_rate: if run.poses > 0 {
            run.tracked as f64 / run.poses as f64
        } else {
            0.0
        },
        latency_ms: serde_json::json!({
            "camera": lat(&|t| t.camera_ms), "pose": lat(&|t| t.pose_ms), "correspondence": lat(&|t| t.correspondence_ms),
            "arm": lat(&|t| t.arm_ms), "end_to_end": lat(&|t| t.end_to_end_ms),
        }),
        cube_moved_m: run.cube_start.map(|_| run.cube_moved),
        cube_moved: run.cube_moved > 0.01,
        recording: record.to_path_buf(),
        alphas_seen: run.alphas,
        alpha_over_time: run.alpha_over_time,
        clutch_use: run.clutch_use,
        clutch_engaged_fraction: (run.clutch_frames > 0)
            .then(|| run.clutch_seen as f64 / run.clutch_frames as f64),
        ee_path_m: run.ee_path,
        task: task.map(|t| {
            let progress = run.progress.clone().unwrap_or_else(|| t.task.progress(&[]));
            TaskOutcome {
                name: t.task.name().to_owned(),
                constant_alpha: t.constant_alpha,
                seed: t.seed,
                // done at the end, when the operator has let go
                success: progress.done,
                time_s: run.done_after,
                progress,
                lifted_m: run.cube_start.map(|_| run.lifted),
                peak_tilt_deg: run.peak_tilt_deg,
                release_tilt_deg: run.release_tilt_deg,
            }
        }),
        phases: run.phases,
        stage_deaths: run.stage_deaths,
    })
}

/// What the demo keeps track of while it runs.
#[derive(Default)]
struct DemoRun {
    poses: u64,
    tracked: u64,
    phases: Vec<String>,
    last_phase: Option<Phase>,
    started_wizard: bool,
    acted: Option<(u8, Axis, u64)>,
    redone: u32,
    calibration: Option<PathBuf>,
    clutch_held: HashMap<(u64, u64), bool>,
    clutch_frames: u64,
    clutch_seen: u64,
    alphas: Vec<f32>,
    /// Capture time of the first driving command, ns.
    driving_since: Option<u64>,
    alpha_over_time: Vec<(f64, f32)>,
    clutch_use: ClutchUse,
    /// Capture time of the last command and whether it had the clutch.
    last_command: Option<(u64, bool)>,
    cube_start: Option<[f64; 3]>,
    cube_moved: f64,
    lifted: f64,
    peak_tilt_deg: Option<f64>,
    release_tilt_deg: Option<f64>,
    task: Option<Task>,
    progress: Option<Progress>,
    /// When the first driving command was seen.
    driving_started: Option<Instant>,
    /// Seconds from then to the task first being done.
    done_after: Option<f64>,
    ee_path: f64,
    last_ee: Option<[f64; 3]>,
    stage_deaths: Vec<StageDeath>,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl DemoRun {
    fn operator(&mut self, o: &OperatorStatus, say: &dyn Fn(String)) {
        let Ok(phase) = o.phase() else { return };
        if self.last_phase != Some(phase) {
            say(format!(
                "operator: {} (t = {:.1} s)",
                phase.describe(),
                o.script_time_s
            ));
            self.phases.push(phase.describe());
            self.last_phase = Some(phase);
        }
        // the script holds the clutch: fully pinched, in a clutch phase
        let held = o.left_pinch >= 0.99 && matches!(phase, Phase::Clutch | Phase::RecentreUnderClutch);
        if held {
            self.clutch_held
                .insert((o.header.camera_epoch, o.header.frame_sequence), true);
        }
    }

    fn command(&mut self, c: &ArmCommands) {
        let a = c.arms[0];
        if a.tracking != 0 && self.alphas.last() != Some(&a.alpha) {
            self.alphas.push(a.alpha);
        }
        let t = c.header.capture_time_ns;
        // The run drives the arm from the wizard's end (during the strokes it holds).
        if a.tracking != 0 && self.calibration.is_some() {
            self.driving_started.get_or_insert_with(Instant::now);
            let since = *self.driving_since.get_or_insert(t);
            let s = t.saturating_sub(since) as f64 / 1e9;
            if self
                .alpha_over_time
                .last()
                .is_none_or(|(_, alpha)| *alpha != a.alpha)
            {
                self.alpha_over_time.push((s, a.alpha));
            }
        }
        let clutch = a.clutch != 0;
        if let Some((t0, was)) = self.last_command {
            if was && t > t0 {
                self.clutch_use.seconds += (t - t0) as f64 / 1e9;
            }
            if clutch && !was {
                self.clutch_use.engagements += 1;
            }
        } else if clutch {
            self.clutch_use.engagements += 1;
        }
        self.last_command = Some((t, clutch));
        if self
            .clutch_held
            .remove(&(c.header.camera_epoch, c.header.frame_sequence))
            .is_some()
        {
            self.clutch_frames += 1;
            self.clutch_seen += u64::from(a.clutch != 0);
        }
    }

    fn arm(&mut self, monitor: &crate::monitor::Monitor) {
        let Some(s) = &monitor.last_state else { return };
        // from one second of simulated time on: the cube has settled on the table
        if let (Some(cube), true) = (s.objects().first(), s.controller_time_ns > 1_000_000_000) {
            let s0 = *self.cube_start.get_or_insert(cube.pos_m);
            self.cube_moved = self.cube_moved.max(dist(cube.pos_m, s0));
            self.lifted = self.lifted.max(cube.pos_m[2] - s0[2]);
        }
        if let Some(task) = self.task {
            let p = task.progress(s.objects());
            if let Some(tilt) = p.tilt_deg {
                let peak = match self.last_phase {
                    Some(Phase::Lift | Phase::Grasp | Phase::Move | Phase::Place) => {
                        Some(&mut self.peak_tilt_deg)
                    }
                    Some(Phase::Release | Phase::Retreat) => Some(&mut self.release_tilt_deg),
                    _ => None,
                };
                if let Some(peak) = peak {
                    *peak = Some(peak.unwrap_or(0.0).max(tilt));
                }
            }
            if let (true, None, Some(since)) = (p.done, self.done_after, self.driving_started) {
                self.done_after = Some(since.elapsed().as_secs_f64());
            }
            self.progress = Some(p);
        }
        let e = s.arms[0].ee_pos_m;
        if let Some(l) = self.last_ee {
            self.ee_path += dist(e, l);
        }
        self.last_ee = Some(e);
    }

    /// Plays the person at the console: start the wizard once poses flow, accept each fit,
    /// redo a refused stroke (three times at most).
    fn drive_wizard(
        &mut self,
        w: &CalibrationStatus,
        client: &mut WizardClient,
        poses: u64,
        say: &dyn Fn(String),
    ) -> anyhow::Result<()> {
        let (Ok(phase), Ok(axis)) = (w.phase(), w.axis()) else {
            return Ok(());
        };
        if !self.started_wizard {
            if phase == WizardPhase::Idle && poses > 10 {
                client.send(WizardAction::Start, DEMO_COUNTDOWN_S, DEMO_STROKE_S)?;
                self.started_wizard = true;
                say("wizard: started".into());
            }
            return Ok(());
        }
        let key = (phase as u8, axis, w.request_id);
        if self.acted == Some(key) {
            return Ok(());
        }
        match phase {
            WizardPhase::Review => {
                say(format!("wizard: {}", w.message));
                client.send(WizardAction::Accept, 0.0, 0.0)?;
                self.acted = Some(key);
            }
            WizardPhase::Refused => {
                self.redone += 1;
                anyhow::ensure!(self.redone <= 3, "the wizard refused the strokes: {}", w.message);
                say(format!("wizard: {}", w.message));
                client.send(WizardAction::Redo, 0.0, 0.0)?;
                self.acted = Some(key);
            }
            WizardPhase::Done if self.calibration.is_none() && !w.path.is_empty() => {
                say(format!("wizard: {}", w.message));
                self.calibration = Some(PathBuf::from(w.path.as_str()));
            }
            _ => {}
        }
        Ok(())
    }
}
