//! The scripted operator's behaviour: either the fixed performance (strokes, then the task, on a
//! timeline) or, like a person in front of the console, following the calibration wizard's
//! prompts (move to the stroke's start during the countdown, perform the stroke while it
//! records, wait while the fit is reviewed) and performing the task once a calibration is in
//! use. Pure: it takes the time and the wizard's state and returns the hands' pose.

use super::closed_loop::{ClosedLoop, Params, Scaling};
use super::script::{Pose, Script, Timeline};
use shared_types::arm::ArmStates;
use shared_types::calibration::{Axis, CalibrationStatus, WizardPhase};
use shared_types::operator::Phase;
use task_scenes::Task;

pub use shared_types::config::Performance;

/// Fastest the right wrist moves on its own way to a stroke's start or to rest, m/s.
const REPOSITION_SPEED_M_S: f64 = 0.3;
/// Fraction of the wizard's recording window the stroke itself takes (the rest: holding still
/// at its end, as a person finishing early does).
const STROKE_FRACTION: f64 = 0.8;

/// A task performed closed loop (instead of the script's open-loop keyframes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    /// The task.
    pub task: Task,
    /// How the correspondence scales motion (the operator chose the settings, so it knows).
    pub scaling: Scaling,
    /// The operator's behaviour.
    pub params: Params,
}

/// What the operator last saw of the wizard.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WizardView {
    phase: WizardPhase,
    axis: Axis,
    stroke_s: f64,
    calibrated: bool,
}

/// The operator.
#[derive(Debug, Clone)]
pub struct Operator {
    script: Script,
    performance: Performance,
    fixed: Timeline,
    wizard: Option<WizardView>,
    pose: Pose,
    last_t: f64,
    stroke_started: Option<(Axis, f64)>,
    task: Option<(f64, Timeline)>,
    closed: Option<ClosedLoop>,
    closed_started: bool,
}

impl Operator {
    /// An operator performing `script`.
    pub fn new(script: Script, performance: Performance) -> Self {
        let fixed = script.timeline();
        Self {
            pose: script.rest,
            script,
            performance,
            fixed,
            wizard: None,
            last_t: 0.0,
            stroke_started: None,
            task: None,
            closed: None,
            closed_started: false,
        }
    }

    /// The operator performs `spec`'s task closed loop once calibrated (following the wizard);
    /// until it has seen the calibration, it inverts the strokes it performed itself.
    pub fn with_task(mut self, spec: TaskSpec) -> Self {
        let axes = self.script.stroke_axes();
        self.closed = Some(ClosedLoop::new(
            spec.task,
            spec.scaling,
            axes,
            spec.params,
            self.script.rest,
        ));
        self
    }

    /// Shows the operator the arm's state.
    pub fn observe_arm(&mut self, state: &ArmStates) {
        let t = self.last_t;
        if let Some(c) = &mut self.closed {
            c.observe(state, t);
        }
    }

    /// Length of the fixed performance, seconds.
    pub fn fixed_duration(&self) -> f64 {
        self.fixed.duration()
    }

    /// Shows the operator the wizard's state.
    pub fn observe(&mut self, status: &CalibrationStatus) {
        let (Ok(phase), Ok(axis)) = (status.phase(), status.axis()) else {
            return;
        };
        if let (Some(c), WizardPhase::Done, false) = (&mut self.closed, phase, status.path.is_empty()) {
            let path = std::path::Path::new(status.path.as_str());
            match shared_types::calibration::Calibration::load(path) {
                Ok(cal) => c.set_axes(cal.axes()),
                Err(e) => {
                    tracing::warn!(error = %e, "the operator cannot read the calibration; it goes by its own strokes")
                }
            }
        }
        self.wizard = Some(WizardView {
            phase,
            axis,
            stroke_s: f64::from(status.stroke_s).max(0.5),
            calibrated: status.calibration_id != 0,
        });
    }

    /// Starts the performance again (a looping source): the fixed timeline from its start; a
    /// wizard-following operator performs the task again.
    pub fn rewind(&mut self) {
        self.task = None;
        self.closed_started = false;
        self.last_t = 0.0;
    }

    /// The hands at source time `t` (seconds, increasing) and what the operator is doing;
    /// `None` when the performance is over.
    pub fn at(&mut self, t: f64) -> Option<(Pose, Phase)> {
        let dt = (t - self.last_t).max(0.0);
        self.last_t = t;
        let (pose, phase) = match self.performance {
            Performance::Fixed => {
                if t > self.fixed.duration() {
                    return None;
                }
                self.fixed.at(t)
            }
            Performance::FollowWizard => self.follow(t, dt)?,
        };
        self.pose = pose;
        Some((pose, phase))
    }

    fn follow(&mut self, t: f64, dt: f64) -> Option<(Pose, Phase)> {
        let w = self.wizard;
        let calibrating = w.is_some_and(|w| {
            matches!(
                w.phase,
                WizardPhase::Countdown | WizardPhase::Recording | WizardPhase::Review | WizardPhase::Refused
            )
        });
        if !calibrating {
            let calibrated = w.is_some_and(|w| w.phase == WizardPhase::Done || w.calibrated);
            if calibrated {
                if let Some(c) = &mut self.closed {
                    if !self.closed_started {
                        c.start_from(self.pose);
                        self.closed_started = true;
                    }
                    return c.at(t, dt);
                }
                let from = self.pose;
                let (t0, task) = self
                    .task
                    .get_or_insert_with(|| (t, self.script.task_timeline(from)));
                if t - *t0 > task.duration() {
                    return None;
                }
                return Some(task.at(t - *t0));
            }
            return Some(self.reposition(self.script.rest.right, dt, Phase::WaitForPrompt));
        }
        // A calibration (re)started: any task in progress is abandoned.
        self.task = None;
        let w = w.expect("calibrating");
        let stroke = self.script.strokes[w.axis as usize];
        match w.phase {
            WizardPhase::Countdown => {
                self.stroke_started = None;
                Some(self.reposition(stroke.from, dt, Phase::ToStroke(w.axis)))
            }
            WizardPhase::Recording => {
                let t0 = match self.stroke_started {
                    Some((axis, t0)) if axis == w.axis => t0,
                    _ => self.stroke_started.insert((w.axis, t)).1,
                };
                let f = ((t - t0) / (STROKE_FRACTION * w.stroke_s)).clamp(0.0, 1.0);
                let from = self.script.rest_with_right(stroke.from);
                let to = self.script.rest_with_right(stroke.to);
                Some((from.lerp(&to, f), Phase::Stroke(w.axis)))
            }
            _ => {
                self.stroke_started = None;
                Some((self.pose, Phase::WaitForPrompt))
            }
        }
    }

    /// The right wrist moving towards `target` at most at the repositioning speed, the rest at rest.
    fn reposition(&self, target: [f64; 3], dt: f64, phase: Phase) -> (Pose, Phase) {
        let from = self.pose.right;
        let d: Vec<f64> = (0..3).map(|i| target[i] - from[i]).collect();
        let dist = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        let step = (REPOSITION_SPEED_M_S * dt).min(dist);
        let f = if dist > 0.0 { step / dist } else { 0.0 };
        let right = [from[0] + d[0] * f, from[1] + d[1] * f, from[2] + d[2] * f];
        (self.script.rest_with_right(right), phase)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::text::Text;

    fn status(phase: WizardPhase, axis: Axis, calibration_id: u64) -> CalibrationStatus {
        CalibrationStatus {
            header: shared_types::MessageHeader::unframed(),
            phase: phase as u8,
            axis: axis as u8,
            stroke_s: 3.0,
            calibration_id,
            message: Text::EMPTY,
            ..Default::default()
        }
    }

    #[test]
    fn the_operator_strokes_when_the_wizard_records_and_works_once_calibrated() {
        let script = Script::new();
        let x = script.strokes[0];
        let mut op = Operator::new(script, Performance::FollowWizard);
        let mut t = 0.0;
        let mut step = |op: &mut Operator, secs: f64| {
            let mut last = None;
            let end = t + secs;
            while t < end {
                t += 1.0 / 30.0;
                last = op.at(t);
            }
            last.expect("still performing")
        };
        assert_eq!(step(&mut op, 1.0).1, Phase::WaitForPrompt);
        op.observe(&status(WizardPhase::Countdown, Axis::X, 0));
        let (pose, phase) = step(&mut op, 3.0);
        assert_eq!(phase, Phase::ToStroke(Axis::X));
        assert!(
            (0..3).all(|i| (pose.right[i] - x.from[i]).abs() < 1e-6),
            "at the start: {pose:?}"
        );
        op.observe(&status(WizardPhase::Recording, Axis::X, 0));
        let (pose, phase) = step(&mut op, 2.9);
        assert_eq!(phase, Phase::Stroke(Axis::X));
        assert!(
            (0..3).all(|i| (pose.right[i] - x.to[i]).abs() < 1e-6),
            "at the end: {pose:?}"
        );
        op.observe(&status(WizardPhase::Review, Axis::X, 0));
        let (held, _) = step(&mut op, 1.0);
        assert_eq!(held.right, pose.right, "still while the fit is reviewed");
        op.observe(&status(WizardPhase::Done, Axis::Z, 42));
        assert_eq!(step(&mut op, 0.5).1, Phase::BackToRest);
        assert_eq!(step(&mut op, 2.0).1, Phase::Reach);
    }
}
