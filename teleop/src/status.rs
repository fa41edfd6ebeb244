//! What the supervisor says about the pipeline, once per status period: per stage its process,
//! rate, restarts and health; the arm's applied, held and rejected commands per second (and the
//! last rejection); latency; the teleoperation state. One [`StatusReport`] feeds the status
//! line, `--status-jsonl` and the console's `/api/state`.

use crate::monitor::{percentiles, Counts, Monitor};
use crate::stages::{Health, Pipeline};
use metrics::stats::Percentiles;
use serde::Serialize;
use shared_types::Stage;
use std::collections::BTreeMap;

/// One stage's line.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    /// The program.
    pub program: String,
    /// Its pid, while it runs.
    pub pid: Option<u32>,
    /// Whether it runs.
    pub alive: bool,
    /// "running", "restarting", "down", "stopped" or "remote" (on the other machine).
    pub health: &'static str,
    /// Messages per second it published this period.
    pub rate_hz: f64,
    /// Times it was restarted.
    pub restarts: u32,
    /// Its last error line, when down or restarting.
    pub last_error: Option<String>,
}

/// The link to the other machine.
#[derive(Debug, Clone, Serialize)]
pub struct LinkReport {
    /// "operator" or "robot".
    pub role: String,
    /// The tunnel's pid, while it runs.
    pub pid: Option<u32>,
    /// Whether the tunnel runs.
    pub alive: bool,
    /// Times the tunnel was restarted.
    pub restarts: u32,
}

/// p50/p99 of a period, ms.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct P50P99 {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
}

impl From<Percentiles> for P50P99 {
    fn from(p: Percentiles) -> Self {
        Self {
            p50: p.p50,
            p99: p.p99,
        }
    }
}

/// The pipeline over one status period.
#[derive(Debug, Clone, Serialize)]
pub struct StatusReport {
    /// Seconds since the pipeline started.
    pub t_s: f64,
    /// Length of the period, seconds.
    pub period_s: f64,
    /// Per stage.
    pub stages: BTreeMap<&'static str, StageReport>,
    /// The link's tunnel, when the stages are split between two machines.
    pub link: Option<LinkReport>,
    /// Tracking commands the arm applied per second.
    pub arm_applied_hz: f64,
    /// Hold commands (and holds on stale commands) per second.
    pub arm_held_hz: f64,
    /// Commands the arm rejected per second.
    pub arm_rejected_hz: f64,
    /// Why the arm rejected its last command.
    pub last_rejection: String,
    /// What arm 0 is doing (tracking, holding, clamped, unreachable, rejected, fault).
    pub arm_status: String,
    /// What a real arm's controller reports as wrong, by name (empty when nothing is).
    pub arm_fault: String,
    /// Capture -> applied, this period.
    pub end_to_end_ms: Option<P50P99>,
    /// Per stage latency, this period.
    pub latency_ms: BTreeMap<&'static str, P50P99>,
    /// Motion scaling in force.
    pub alpha: f32,
    /// Whether the clutch holds the arm.
    pub clutch: bool,
    /// Gripper command, 0 open .. 1 closed.
    pub gripper: f32,
    /// Whether the right hand is tracked.
    pub right_hand_tracked: bool,
    /// The calibration in use ("none" without one).
    pub calibration_id: String,
    /// The calibration wizard's prompt.
    pub wizard: Option<String>,
}

fn per_s(now: u64, before: u64, dt: f64) -> f64 {
    now.saturating_sub(before) as f64 / dt.max(1e-3)
}

impl StatusReport {
    /// The report of the period since `before` (counts then, and the last trip number).
    pub fn new(monitor: &Monitor, pipeline: &Pipeline, before: &Counts, t_s: f64, dt: f64) -> Self {
        let now = &monitor.counts;
        let trips = monitor.trips_since(before.trips);
        let rates = [
            (Stage::Camera, per_s(now.frames, before.frames, dt)),
            (Stage::Pose, per_s(now.poses, before.poses, dt)),
            (Stage::Correspondence, per_s(now.commands, before.commands, dt)),
            (Stage::Arm, per_s(now.states, before.states, dt)),
        ];
        let mut stages: BTreeMap<&'static str, StageReport> = rates
            .into_iter()
            .map(|(stage, rate_hz)| {
                let p = pipeline.process(stage);
                let (health, last_error) = match &p.health {
                    Health::Running => ("running", None),
                    Health::Restarting { .. } => ("restarting", Some(p.last_error())),
                    Health::Down { last_error } => ("down", Some(last_error.clone())),
                    Health::Stopped => ("stopped", None),
                    Health::Remote => ("remote", None),
                };
                let report = StageReport {
                    program: p.program.name.clone(),
                    pid: p.pid(),
                    alive: p.pid().is_some(),
                    health,
                    rate_hz,
                    restarts: p.restarts,
                    last_error,
                };
                (stage.name(), report)
            })
            .collect();
        if let Some(r) = &pipeline.render {
            let alive = r.pid().is_some();
            stages.insert(
                "render",
                StageReport {
                    program: r.program_name(),
                    pid: r.pid(),
                    alive,
                    health: if alive { "running" } else { "restarting" },
                    rate_hz: per_s(now.robot_frames, before.robot_frames, dt),
                    restarts: r.restarts,
                    last_error: None,
                },
            );
        }
        let mut latency_ms = BTreeMap::new();
        for (name, f) in [
            (
                "camera",
                (|t: &crate::monitor::Trip| t.camera_ms) as fn(&crate::monitor::Trip) -> f64,
            ),
            ("pose", |t| t.pose_ms),
            ("correspondence", |t| t.correspondence_ms),
            ("arm", |t| t.arm_ms),
            ("end_to_end", |t| t.end_to_end_ms),
        ] {
            if let Some(p) = percentiles(&trips, f) {
                latency_ms.insert(name, p.into());
            }
        }
        let cmd = monitor.last_command.map(|c| c.arms[0]);
        let state = monitor.last_state;
        Self {
            t_s,
            period_s: dt,
            stages,
            link: pipeline.link.as_ref().map(|l| LinkReport {
                role: shared_types::config::value_name(&pipeline.config().link.role),
                pid: l.pid(),
                alive: l.pid().is_some(),
                restarts: l.restarts,
            }),
            arm_applied_hz: per_s(now.arm.applied, before.arm.applied, dt),
            arm_held_hz: per_s(now.arm.held, before.arm.held, dt),
            arm_rejected_hz: per_s(now.arm.rejected, before.arm.rejected, dt),
            last_rejection: state
                .map(|s| s.last_rejection.as_str().to_owned())
                .unwrap_or_default(),
            arm_fault: state.map(|s| s.fault.as_str().to_owned()).unwrap_or_default(),
            arm_status: state
                .and_then(|s| s.arms[0].status().ok())
                .map_or("unknown", |s| s.name())
                .to_owned(),
            end_to_end_ms: latency_ms.get("end_to_end").copied(),
            latency_ms,
            alpha: cmd.map_or(0.0, |c| c.alpha),
            clutch: cmd.is_some_and(|c| c.clutch != 0),
            gripper: cmd.map_or(0.0, |c| c.gripper),
            right_hand_tracked: cmd.is_some_and(|c| c.tracking != 0),
            calibration_id: match cmd.map_or(0, |c| c.calibration_id) {
                0 => "none".into(),
                id => format!("{id:016x}"),
            },
            wizard: monitor
                .last_wizard
                .filter(|w| {
                    w.phase()
                        .is_ok_and(|p| p != shared_types::calibration::WizardPhase::Idle)
                })
                .map(|w| w.message.as_str().to_owned()),
        }
    }

    /// The one-line form for the terminal.
    pub fn line(&self) -> String {
        let rate = |s: &str| self.stages.get(s).map_or(0.0, |r| r.rate_hz);
        let health: Vec<String> = self
            .stages
            .iter()
            .filter(|(_, r)| r.health != "running" && r.health != "remote")
            .map(|(name, r)| {
                format!(
                    "{name} {}{}",
                    r.health,
                    r.last_error
                        .as_deref()
                        .map(|e| format!(" ({e})"))
                        .unwrap_or_default()
                )
            })
            .collect();
        let e2e = self
            .end_to_end_ms
            .map_or("-".to_owned(), |p| format!("{:.1}/{:.1}", p.p50, p.p99));
        let pose = self
            .latency_ms
            .get("pose")
            .map_or("-".to_owned(), |p| format!("{:.1}", p.p50));
        let mut line = format!(
            "camera {:>4.1} Hz | pose {:>4.1} Hz {pose} ms | corr {:>4.1} Hz | arm {} applied {:.1}/s held {:.1}/s rejected {:.1}/s | e2e p50/p99 {e2e} ms | alpha {:.2}{} | gripper {} | right hand {} | cal {}",
            rate("camera"),
            rate("pose"),
            rate("correspondence"),
            self.arm_status,
            self.arm_applied_hz,
            self.arm_held_hz,
            self.arm_rejected_hz,
            self.alpha,
            if self.clutch { " CLUTCH" } else { "" },
            if self.gripper > 0.5 { "closed" } else { "open" },
            if self.right_hand_tracked { "tracked" } else { "lost" },
            self.calibration_id,
        );
        if !self.arm_fault.is_empty() {
            line.push_str(&format!(" | arm fault: {}", self.arm_fault));
        }
        if self.arm_rejected_hz > 0.0 && !self.last_rejection.is_empty() {
            line.push_str(&format!(" | last rejection: {}", self.last_rejection));
        }
        if !health.is_empty() {
            line.push_str(&format!(" | {}", health.join(", ")));
        }
        if let Some(l) = &self.link {
            line.push_str(&format!(
                " | link ({}) {}{}",
                l.role,
                if l.alive { "up" } else { "DOWN" },
                if l.restarts > 0 {
                    format!(", {} restarts", l.restarts)
                } else {
                    String::new()
                }
            ));
        }
        if let Some(r) = self.stages.get("render").filter(|r| r.alive) {
            line.push_str(&format!(" | render {:.1} Hz", r.rate_hz));
        }
        if let Some(w) = &self.wizard {
            line.push_str(&format!(" | wizard: {w}"));
        }
        line
    }
}
