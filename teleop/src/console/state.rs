//! What the console shows, as one JSON object: the supervisor's last status report (per stage
//! its program, pid, health, rate and restarts; the arm's command counts; latency per stage and
//! end to end) with the live teleoperation state over it (alpha, clutch, gripper, tracking, the
//! calibration in use and its quality), alpha's last minute, and the calibration wizard.

use crate::monitor::{Counts, Monitor};
use crate::stages::Pipeline;
use crate::status::StatusReport;
use shared_types::calibration::{Calibration, CalibrationStatus};
use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

/// How often the console's state is refreshed.
const EVERY: Duration = Duration::from_millis(200);
/// How much of alpha's history it keeps, seconds.
const HISTORY_S: f64 = 60.0;

/// The console's state between updates.
#[derive(Default)]
pub struct ConsoleState {
    last_sent: Option<Instant>,
    report: Option<StatusReport>,
    alpha: VecDeque<(f64, f32)>,
    calibration: Option<(u64, serde_json::Value)>,
    /// The recorder's state (`None`: not recording), and the answer to the last episode button.
    pub recording: Option<crate::record::RecordingStatus>,
    /// What the last episode request did, or why it could not.
    pub episode_said: String,
}

/// The wizard's state as the page reads it.
pub fn wizard_json(w: &CalibrationStatus) -> serde_json::Value {
    serde_json::json!({
        "phase": w.phase().map(|p| serde_json::to_value(p).unwrap_or_default()).unwrap_or_default(),
        "axis": w.axis().map(|a| a.letter().to_string()).unwrap_or_default(),
        "seconds_left": w.seconds_left,
        "stroke_s": w.stroke_s,
        "message": w.message.as_str(),
        "strokes": w.strokes,
        "calibration_id": format!("{:016x}", w.calibration_id),
        "path": w.path.as_str(),
        "request_id": w.request_id,
    })
}

fn quality(cal: &Calibration) -> serde_json::Value {
    serde_json::json!({
        "id": format!("{:016x}", cal.id),
        "inlier_ratio": cal.inlier_ratio,
        "axis_angles_deg": cal.axis_angles_deg,
        "origin_rms_m": cal.origin_rms_m,
        "straightness": cal.strokes.map(|s| s.straightness()),
    })
}

impl ConsoleState {
    /// The state to show now (at most every 200 ms, or when a fresh report came).
    pub fn update(
        &mut self,
        monitor: &Monitor,
        pipeline: &Pipeline,
        fresh: Option<&StatusReport>,
        started: Instant,
    ) -> Option<serde_json::Value> {
        let t = started.elapsed().as_secs_f64();
        let command = monitor.last_command.map(|c| c.arms[0]);
        if let Some(c) = command {
            if self.alpha.back().is_none_or(|(t0, _)| t - t0 >= 0.1) {
                self.alpha.push_back((t, c.alpha));
            }
        }
        while self.alpha.front().is_some_and(|(t0, _)| t - t0 > HISTORY_S) {
            self.alpha.pop_front();
        }
        if let Some(r) = fresh {
            self.report = Some(r.clone());
        }
        if fresh.is_none() && self.last_sent.is_some_and(|l| l.elapsed() < EVERY) {
            return None;
        }
        self.last_sent = Some(Instant::now());
        let report = self
            .report
            .clone()
            .unwrap_or_else(|| StatusReport::new(monitor, pipeline, &Counts::default(), t, t.max(0.1)));
        let mut state = serde_json::to_value(&report).unwrap_or_default();
        // the live teleoperation state over the last period's
        if let Some(c) = command {
            state["alpha"] = c.alpha.into();
            state["clutch"] = (c.clutch != 0).into();
            state["gripper"] = c.gripper.into();
            state["right_hand_tracked"] = (c.tracking != 0).into();
            state["calibration_id"] = match c.calibration_id {
                0 => "none".into(),
                id => format!("{id:016x}").into(),
            };
        }
        let wizard = monitor.last_wizard;
        state["wizard"] = wizard.as_ref().map(wizard_json).unwrap_or_default();
        state["alpha_history"] = self
            .alpha
            .iter()
            .map(|(t, a)| serde_json::json!([t, a]))
            .collect();
        state["operator_phase"] = monitor
            .last_operator
            .and_then(|o| o.phase().ok())
            .map(|p| p.describe())
            .into();
        let id = command.map_or(0, |c| c.calibration_id);
        if id != 0 && self.calibration.as_ref().is_none_or(|(i, _)| *i != id) {
            let path = wizard
                .filter(|w| w.calibration_id == id && !w.path.is_empty())
                .map(|w| w.path.as_str().to_owned())
                .or_else(|| {
                    pipeline
                        .state
                        .calibration
                        .as_ref()
                        .map(|p| p.display().to_string())
                });
            if let Some(cal) = path.and_then(|p| Calibration::load(Path::new(&p)).ok()) {
                self.calibration = Some((cal.id, quality(&cal)));
            }
        }
        state["recording"] = serde_json::to_value(&self.recording).unwrap_or_default();
        state["episode_said"] = self.episode_said.clone().into();
        state["calibration"] = self
            .calibration
            .as_ref()
            .filter(|(i, _)| *i == id)
            .map(|(_, q)| q.clone())
            .unwrap_or_default();
        Some(state)
    }
}
