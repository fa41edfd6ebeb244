//! `teleop run` and `teleop record`: the supervisor's loop. It refuses a configuration that
//! cannot work before starting anything, takes its domain's lock, starts the stages, restarts
//! them with backoff (a restarted simulated arm continues from the last state it published),
//! answers requests (swap the pose variant, restart a stage, stop), records if asked, and
//! reports the pipeline every status period on the terminal and, if asked, as JSON lines.

use crate::config::TeleopConfig;
use crate::console::state::ConsoleState;
use crate::console::{Console, ConsoleCommand};
use crate::lock::DomainLock;
use crate::monitor::{Counts, Monitor};
use crate::record::{EpisodeCommand, Recorder, RecordingStatus};
use crate::stages::{Pipeline, StageEvent};
use crate::status::StatusReport;
use crate::wizard_client::WizardClient;
use shared_types::calibration::WizardPhase;
use shared_types::config::PoseVariant;
use shared_types::control::{RequestKind, SupervisorRequest};
use shared_types::Stage;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use transport::{StreamSubscriber, TeleopNode};

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Serve the console here (`None`: no console).
    pub console: Option<std::net::SocketAddr>,
    /// Stop after this many seconds.
    pub seconds: Option<f64>,
    /// Record every stream into this MCAP file.
    pub record: Option<PathBuf>,
    /// Leave the camera images out of the recording.
    pub no_images: bool,
    /// Start an episode with this task text as the recording starts.
    pub episode: Option<String>,
    /// Write one JSON status object per status period here.
    pub status_jsonl: Option<PathBuf>,
}

/// A running pipeline with its supervisor's state: what `run`, `record`, the demo and the
/// console drive.
pub struct Supervisor {
    /// The transport node.
    pub node: TeleopNode,
    /// The stages.
    pub pipeline: Pipeline,
    /// What the streams say.
    pub monitor: Monitor,
    requests: StreamSubscriber<SupervisorRequest>,
    handled: std::collections::VecDeque<u64>,
    started: Instant,
    last_status: (Instant, Counts),
    /// The console, when served.
    pub console: Option<Console>,
    console_state: ConsoleState,
    wizard: WizardClient,
    _lock: DomainLock,
}

/// What one supervisor step saw.
#[derive(Debug, Default)]
pub struct StepOutcome {
    /// Stage events (deaths, restarts, give-ups).
    pub events: Vec<StageEvent>,
    /// A status report, when a status period ended.
    pub status: Option<StatusReport>,
    /// A stop was requested (SIGINT/SIGTERM or a shutdown request).
    pub stop: bool,
    /// Episode requests (the console's buttons, `teleop episode`), for the recorder.
    pub episodes: Vec<crate::record::EpisodeCommand>,
}

impl Supervisor {
    /// Checks `config`, takes the domain, starts the stages (and the console on `console`);
    /// logs go to `run_dir`.
    pub fn start(
        config: &TeleopConfig,
        run_dir: &Path,
        console: Option<std::net::SocketAddr>,
    ) -> anyhow::Result<Self> {
        crate::preflight::check(config)?;
        let lock = DomainLock::acquire(&config.supervisor.domain)?;
        transport::remove_stuck_services(&config.supervisor.domain);
        let node = TeleopNode::in_domain("teleop", &config.supervisor.domain)?;
        let console = console.and_then(|addr| {
            match Console::start(addr, &config.supervisor.domain, 10.0, &config.console) {
                Ok(c) => Some(c),
                Err(e) => {
                    tracing::warn!("{e}; running without it");
                    None
                }
            }
        });
        let wizard = WizardClient::new(&node)?;
        let requests = StreamSubscriber::<SupervisorRequest>::with_buffer(&node, 8)?;
        let monitor = Monitor::new(&node)?;
        let mut pipeline = Pipeline::new(config, run_dir)?;
        pipeline.start()?;
        let mut supervisor = Self {
            node,
            pipeline,
            monitor,
            requests,
            handled: Default::default(),
            started: Instant::now(),
            last_status: (Instant::now(), Counts::default()),
            console,
            console_state: ConsoleState::default(),
            wizard,
            _lock: lock,
        };
        // the console's address is given once it shows the stages, never an empty state
        supervisor.serve_console(None, &mut Vec::new())?;
        if let Some(c) = &supervisor.console {
            let u = c.urls();
            tracing::info!("console on {} (look only: {})", u.url, u.viewer_url);
            if let Some(f) = &u.fingerprint {
                tracing::info!("console certificate SHA-256 {f}: check that the browser shows this one");
            }
        }
        Ok(supervisor)
    }

    /// Seconds since the stages started.
    pub fn uptime_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// One step: wait up to `wait`, read the streams, look after the stages, answer requests,
    /// and report when a status period ended.
    pub fn step(&mut self, wait: Duration) -> anyhow::Result<StepOutcome> {
        let mut out = StepOutcome::default();
        if !self.node.sleep(wait) {
            out.stop = true;
            return Ok(out);
        }
        self.monitor.poll();
        if let Some(w) = self.monitor.last_wizard {
            if w.phase() == Ok(WizardPhase::Done) && !w.path.is_empty() {
                // a restarted correspondence keeps the wizard's calibration
                self.pipeline.state.calibration = Some(PathBuf::from(w.path.as_str()));
            }
        }
        let last_state = self.monitor.last_state;
        let run_dir = self.pipeline.run_dir().to_path_buf();
        out.events = self.pipeline.poll(|stage, state| {
            if stage == Stage::Arm {
                state.arm_restore = last_state.and_then(|s| save_arm_state(&run_dir, &s));
            }
        })?;
        while let Some(req) = next_request(&self.requests) {
            if self.handled.contains(&req.request_id) {
                continue;
            }
            self.handled.push_back(req.request_id);
            if self.handled.len() > 64 {
                self.handled.pop_front();
            }
            match req.kind() {
                Ok(RequestKind::SwapPoseDepth) => self.swap(PoseVariant::Depth)?,
                Ok(RequestKind::SwapPoseMono) => self.swap(PoseVariant::Mono)?,
                Ok(RequestKind::RestartStage) => {
                    if let Ok(stage) = req.stage() {
                        let pid = self.pipeline.restart(stage)?;
                        let program = &self.pipeline.process(stage).program.name;
                        tracing::info!("{program} restarted on request, pid {pid}");
                    }
                }
                Ok(RequestKind::Shutdown) => out.stop = true,
                Ok(RequestKind::HandOver) => {
                    self.pipeline.hold_down(Stage::Correspondence, HANDED_OVER);
                    tracing::info!("the arm is handed over to an external program (the correspondence is stopped; `teleop take-back` resumes)");
                }
                Ok(RequestKind::TakeBack) => {
                    let pid = self.pipeline.restart(Stage::Correspondence)?;
                    tracing::info!("the operator takes the arm back: correspondence-node started, pid {pid}");
                }
                Ok(RequestKind::EpisodeStart) => out.episodes.push(EpisodeCommand::Start(
                    Some(req.task.as_str().to_owned()).filter(|t| !t.is_empty()),
                )),
                Ok(RequestKind::EpisodeStop) => out.episodes.push(EpisodeCommand::Stop),
                Ok(RequestKind::EpisodeDiscard) => out.episodes.push(EpisodeCommand::Discard),
                Err(_) => {}
            }
        }
        let dt = self.last_status.0.elapsed().as_secs_f64();
        if dt >= self.pipeline.config().supervisor.status_every_s {
            out.status = Some(StatusReport::new(
                &self.monitor,
                &self.pipeline,
                &self.last_status.1,
                self.uptime_s(),
                dt,
            ));
            self.last_status = (Instant::now(), self.monitor.counts);
        }
        self.serve_console(out.status.as_ref(), &mut out.episodes)?;
        Ok(out)
    }

    /// The recorder's state and what the last episode request did, for the console.
    pub fn show_recording(&mut self, status: Option<RecordingStatus>, said: Option<String>) {
        self.console_state.recording = status;
        if let Some(s) = said {
            self.console_state.episode_said = s;
        }
    }

    /// Hands the console the state, and does what its buttons ask.
    fn serve_console(
        &mut self,
        fresh: Option<&StatusReport>,
        episodes: &mut Vec<EpisodeCommand>,
    ) -> anyhow::Result<()> {
        let Some(console) = &self.console else {
            return Ok(());
        };
        let commands = console.commands();
        if let Some(state) = self
            .console_state
            .update(&self.monitor, &self.pipeline, fresh, self.started)
        {
            console.update(state);
        }
        for c in commands {
            match c {
                ConsoleCommand::Swap(v) => self.swap(v)?,
                ConsoleCommand::Restart(stage) => {
                    let pid = self.pipeline.restart(stage)?;
                    tracing::info!(
                        "{} restarted from the console, pid {pid}",
                        self.pipeline.process(stage).program.name
                    );
                }
                ConsoleCommand::Wizard(action) => {
                    self.wizard.send(action, 0.0, 0.0)?;
                }
                ConsoleCommand::Episode(e) => episodes.push(e),
            }
        }
        Ok(())
    }

    /// Replaces the pose node with `variant`.
    pub fn swap(&mut self, variant: PoseVariant) -> anyhow::Result<()> {
        let pid = self.pipeline.swap_pose(variant)?;
        tracing::info!(
            "pose node swapped to the {} variant, pid {pid}",
            shared_types::config::value_name(&variant)
        );
        Ok(())
    }
}

/// The status of the correspondence while an external program drives the arm.
pub const HANDED_OVER: &str = "handed over to an external program (`teleop take-back` resumes)";

fn next_request(requests: &StreamSubscriber<SupervisorRequest>) -> Option<SupervisorRequest> {
    loop {
        match requests.next() {
            Ok(r) => return r,
            Err(e) if e.is_rejection() => continue,
            Err(_) => return None,
        }
    }
}

/// Saves the arm's last published state for a restarted simulated arm to continue from.
fn save_arm_state(run_dir: &Path, state: &shared_types::arm::ArmStates) -> Option<PathBuf> {
    let path = run_dir.join("arm-restore.json");
    let json = serde_json::to_string(state).ok()?;
    std::fs::write(&path, json).ok()?;
    Some(path)
}

/// Prints a stage event the way the terminal shows it.
pub fn print_event(ev: &StageEvent) {
    match ev {
        StageEvent::Died {
            program,
            status,
            last_error,
            ..
        } => {
            tracing::warn!("{program} died ({status}); the arm holds meanwhile: {last_error}")
        }
        StageEvent::Restarted { program, pid, .. } => tracing::info!("{program} restarted, pid {pid}"),
        StageEvent::SideDied {
            name,
            status,
            last_error,
            crash_report,
            ..
        } => {
            tracing::warn!("the {name} process exited ({status}); starting it again in 1 s: {last_error}");
            if let Some(r) = crash_report {
                tracing::warn!("its crash report:\n{r}");
            }
        }
        StageEvent::GaveUp {
            program,
            failures,
            last_error,
            ..
        } => tracing::error!("{program} failed {failures} times in a row and is left down: {last_error}"),
    }
}

/// Does the episode requests on the recorder (or says there is none); what the last one did.
pub fn apply_episodes(recorder: Option<&mut Recorder>, commands: &[EpisodeCommand]) -> Option<String> {
    let mut said = None;
    let Some(r) = recorder else {
        if !commands.is_empty() {
            let s =
                "not recording: episodes need `teleop run --record F.mcap` (or `teleop record`)".to_owned();
            tracing::warn!("{s}");
            said = Some(s);
        }
        return said;
    };
    for c in commands {
        let s = match r.episode(c.clone()) {
            Ok(s) => {
                tracing::info!("{s}");
                s
            }
            Err(e) => {
                tracing::warn!("episode {c:?} refused: {e}");
                format!("refused: {e}")
            }
        };
        said = Some(s);
    }
    said
}

/// `teleop run` / `teleop record`.
pub fn run(config: &TeleopConfig, opts: &RunOptions) -> anyhow::Result<()> {
    let dir = crate::run_dir("run");
    let mut sup = Supervisor::start(config, &dir, opts.console)?;
    let mut recorder = opts
        .record
        .as_deref()
        .map(|p| {
            Recorder::new(
                &sup.node,
                p,
                !opts.no_images,
                config.recording,
                config.arm.render_rate_hz,
            )
        })
        .transpose()?;
    if let (Some(r), Some(task)) = (&mut recorder, &opts.episode) {
        tracing::info!("{}", r.episode(EpisodeCommand::Start(Some(task.clone())))?);
    }
    let mut jsonl = opts
        .status_jsonl
        .as_deref()
        .map(|p| std::fs::File::create(p).map(std::io::BufWriter::new))
        .transpose()?;
    tracing::info!(
        "pipeline started (domain {}); stage logs in {}",
        config.supervisor.domain,
        dir.display()
    );
    for s in Stage::ALL {
        let p = sup.pipeline.process(s);
        match p.pid() {
            Some(pid) => tracing::info!("  {:<20} pid {pid}", p.program.name),
            None => tracing::info!("  {:<20} on the other machine", p.program.name),
        }
    }
    if let Some(l) = &sup.pipeline.link {
        tracing::info!(
            "  {:<20} pid {} (link.role = {}; log {})",
            "link tunnel",
            l.pid().unwrap_or(0),
            shared_types::config::value_name(&config.link.role),
            l.log().display()
        );
    }
    if let Some(r) = &sup.pipeline.render {
        tracing::info!("  {:<20} pid {}", r.program_name(), r.pid().unwrap_or(0));
    }
    if config.correspondence.calibration.is_none() && config.link.role != crate::config::Role::Robot {
        tracing::warn!(
            "no operator-frame calibration: the arm holds. Calibrate with `teleop calibrate` \
             (RGBD_TELEOP_DOMAIN={}) while the pipeline runs, or in the console; then it is used at once.",
            config.supervisor.domain
        );
    }
    loop {
        let out = sup.step(Duration::from_millis(20))?;
        out.events.iter().for_each(print_event);
        if let Some(r) = &mut recorder {
            r.poll()?;
        }
        let said = apply_episodes(recorder.as_mut(), &out.episodes);
        if said.is_some() || out.status.is_some() {
            let status = recorder.as_mut().map(Recorder::status);
            sup.show_recording(status, said);
        }
        if let Some(status) = &out.status {
            tracing::info!(target: "teleop::status", "{}", status.line());
            if let Some(f) = &mut jsonl {
                writeln!(f, "{}", serde_json::to_string(status)?)?;
                f.flush()?;
            }
        }
        if out.stop {
            tracing::info!("stopping");
            break;
        }
        if opts.seconds.is_some_and(|s| sup.uptime_s() >= s) {
            break;
        }
    }
    sup.pipeline.shutdown();
    if let Some(r) = recorder {
        let (path, n, _) = r.finish()?;
        tracing::info!("recorded {n} messages to {}", path.display());
    }
    tracing::info!("all stages stopped");
    Ok(())
}
