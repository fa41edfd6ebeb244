//! The calibration wizard (the paper's GUI for the runtime-defined operator frame): for x, y
//! and z in turn it counts down, records the right wrist's stroke, fits it and shows the fit
//! for the operator to accept or redo; after z it fits the frame, which the node saves and
//! switches to. Pure: requests, hand poses and the time go in; its state comes out. Strokes
//! that are too short, not straight, too few or too parallel to an accepted one are refused
//! with what to redo, as `calibrate` refuses them.

use crate::calibration::{calibrate, fit_stroke, Calibration, CalibrationError, StrokeLimits};
use shared_types::calibration::{Axis, LineFit, StrokeSummary, WizardAction, WizardPhase};
use shared_types::hands::HandPoses;
pub use stage_config::correspondence_settings::WizardTiming;

/// What the wizard did on a step that the node must act on.
#[derive(Debug, Clone, PartialEq)]
pub enum WizardEvent {
    /// A stroke was fitted and awaits review.
    StrokeFitted(Axis, LineFit),
    /// A stroke or the frame was refused.
    Refused(String),
    /// The frame is calibrated: save it and switch to it.
    Calibrated(Box<Calibration>),
}

/// The wizard.
#[derive(Debug, Clone)]
pub struct Wizard {
    limits: StrokeLimits,
    timing: WizardTiming,
    phase: WizardPhase,
    axis: Axis,
    since: f64,
    samples: Vec<[f64; 3]>,
    strokes: [Option<(LineFit, Vec<[f64; 3]>)>; 3],
    accepted: [bool; 3],
    restart_all: bool,
    message: String,
    last_request: u64,
}

fn next_axis(a: Axis) -> Option<Axis> {
    match a {
        Axis::X => Some(Axis::Y),
        Axis::Y => Some(Axis::Z),
        Axis::Z => None,
    }
}

fn angle_deg(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).abs().clamp(0.0, 1.0);
    dot.acos().to_degrees()
}

impl Wizard {
    /// An idle wizard with these limits and default timing.
    pub fn new(limits: StrokeLimits, timing: WizardTiming) -> Self {
        Self {
            limits,
            timing,
            phase: WizardPhase::Idle,
            axis: Axis::X,
            since: 0.0,
            samples: Vec::new(),
            strokes: Default::default(),
            accepted: [false; 3],
            restart_all: false,
            message: "Not calibrating. Start the wizard to define the operator frame.".into(),
            last_request: 0,
        }
    }

    /// What it is doing.
    pub fn phase(&self) -> WizardPhase {
        self.phase
    }

    /// The axis being counted down, recorded or reviewed.
    pub fn axis(&self) -> Axis {
        self.axis
    }

    /// Whether a calibration is in progress (the arm must hold: the right hand is calibrating).
    pub fn is_active(&self) -> bool {
        !matches!(self.phase, WizardPhase::Idle | WizardPhase::Done)
    }

    /// What to tell the operator now.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The timing in force.
    pub fn timing(&self) -> WizardTiming {
        self.timing
    }

    /// Seconds left of the countdown or the recording at `t`.
    pub fn seconds_left(&self, t: f64) -> f64 {
        let span = match self.phase {
            WizardPhase::Countdown => self.timing.countdown_s,
            WizardPhase::Recording => self.timing.stroke_s,
            _ => return 0.0,
        };
        (span - (t - self.since)).max(0.0)
    }

    /// The last request handled.
    pub fn last_request(&self) -> u64 {
        self.last_request
    }

    fn start_countdown(&mut self, axis: Axis, t: f64) {
        self.axis = axis;
        self.phase = WizardPhase::Countdown;
        self.since = t;
        self.samples.clear();
        self.strokes[axis as usize] = None;
        self.accepted[axis as usize] = false;
        self.message = format!(
            "Axis {axis}: get ready to move your RIGHT wrist steadily along the robot's +{axis} \
             (the arrow on the wrist view)"
        );
    }

    /// Handles a request (one with an id already handled is ignored: requests are sent
    /// several times to be sure they arrive). `countdown_s` / `stroke_s` of 0 keep the timing.
    pub fn request(
        &mut self,
        action: WizardAction,
        request_id: u64,
        countdown_s: f64,
        stroke_s: f64,
        t: f64,
    ) {
        if request_id != 0 && request_id == self.last_request {
            return;
        }
        self.last_request = request_id;
        match action {
            WizardAction::Start => {
                if countdown_s > 0.0 && countdown_s.is_finite() {
                    self.timing.countdown_s = countdown_s.min(30.0);
                }
                if stroke_s > 0.0 && stroke_s.is_finite() {
                    self.timing.stroke_s = stroke_s.clamp(0.5, 30.0);
                }
                self.strokes = Default::default();
                self.accepted = [false; 3];
                self.restart_all = false;
                self.start_countdown(Axis::X, t);
            }
            WizardAction::Redo => match self.phase {
                WizardPhase::Review | WizardPhase::Refused if self.restart_all => {
                    self.request(WizardAction::Start, 0, 0.0, 0.0, t);
                }
                WizardPhase::Review | WizardPhase::Refused => self.start_countdown(self.axis, t),
                _ => {}
            },
            WizardAction::Accept => {} // handled by `accept`, which may calibrate
            WizardAction::Cancel => {
                if self.is_active() {
                    self.phase = WizardPhase::Idle;
                    self.message =
                        "Calibration cancelled; the previous calibration (if any) stays in use.".into();
                }
            }
        }
    }

    /// Accepts the stroke under review; after z, fits the frame.
    pub fn accept(&mut self, request_id: u64, t: f64) -> Option<WizardEvent> {
        if request_id != 0 && request_id == self.last_request {
            return None;
        }
        self.last_request = request_id;
        if self.phase != WizardPhase::Review {
            return None;
        }
        self.accepted[self.axis as usize] = true;
        if let Some(next) = next_axis(self.axis) {
            self.start_countdown(next, t);
            return None;
        }
        let sample_sets: Vec<&[[f64; 3]]> = self
            .strokes
            .iter()
            .map(|s| s.as_ref().map_or(&[][..], |(_, samples)| samples.as_slice()))
            .collect();
        match calibrate([sample_sets[0], sample_sets[1], sample_sets[2]], &self.limits) {
            Ok(cal) => {
                self.phase = WizardPhase::Done;
                self.message = format!("Calibrated: operator frame {:016x} in use.", cal.id);
                Some(WizardEvent::Calibrated(Box::new(cal)))
            }
            Err(e) => Some(self.refuse(&e, true)),
        }
    }

    fn refuse(&mut self, e: &CalibrationError, restart_all: bool) -> WizardEvent {
        self.phase = WizardPhase::Refused;
        self.restart_all = restart_all;
        self.message = format!("Refused: {e}. Press redo.");
        WizardEvent::Refused(e.to_string())
    }

    /// Records the right wrist while a stroke is recorded.
    pub fn observe(&mut self, poses: &HandPoses) {
        if self.phase == WizardPhase::Recording {
            if let Some(p) = poses.right.wrist_position() {
                if p.iter().all(|v| v.is_finite()) {
                    self.samples.push(p);
                }
            }
        }
    }

    /// Advances the countdown and the recording to time `t`.
    pub fn tick(&mut self, t: f64) -> Option<WizardEvent> {
        match self.phase {
            WizardPhase::Countdown if t - self.since >= self.timing.countdown_s => {
                self.phase = WizardPhase::Recording;
                self.since = t;
                self.samples.clear();
                self.message = format!(
                    "Axis {}: move your right wrist along +{} now",
                    self.axis, self.axis
                );
                None
            }
            WizardPhase::Recording if t - self.since >= self.timing.stroke_s => {
                let axis = self.axis;
                match fit_stroke(axis.letter(), &self.samples, &self.limits) {
                    Ok(fit) => {
                        if let Some(e) = self.parallel_to_accepted(axis, &fit) {
                            return Some(self.refuse(&e, false));
                        }
                        self.strokes[axis as usize] = Some((fit, std::mem::take(&mut self.samples)));
                        self.phase = WizardPhase::Review;
                        self.message = format!(
                            "Axis {axis}: {} samples, {:.0}% on the line, {:.1} cm, straightness {:.2}: accept or redo",
                            fit.samples,
                            fit.inlier_ratio * 100.0,
                            fit.length_m * 100.0,
                            fit.straightness()
                        );
                        Some(WizardEvent::StrokeFitted(axis, fit))
                    }
                    Err(e) => Some(self.refuse(&e, false)),
                }
            }
            _ => None,
        }
    }

    fn parallel_to_accepted(&self, axis: Axis, fit: &LineFit) -> Option<CalibrationError> {
        for other in Axis::ALL {
            if other == axis || !self.accepted[other as usize] {
                continue;
            }
            let Some((o, _)) = &self.strokes[other as usize] else {
                continue;
            };
            let angle = angle_deg(&fit.direction, &o.direction);
            if angle < self.limits.min_axis_angle_deg {
                return Some(CalibrationError::NearlyParallel {
                    a: other.letter(),
                    b: axis.letter(),
                    angle_deg: angle,
                    needed_deg: self.limits.min_axis_angle_deg,
                });
            }
        }
        None
    }

    /// The fits so far, as the status message carries them.
    pub fn summaries(&self) -> [StrokeSummary; 3] {
        std::array::from_fn(|i| {
            let Some((fit, _)) = &self.strokes[i] else {
                return StrokeSummary::default();
            };
            let others: Vec<f32> = (0..3)
                .filter(|j| *j != i)
                .map(|j| {
                    self.strokes[j]
                        .as_ref()
                        .map_or(0.0, |(o, _)| angle_deg(&fit.direction, &o.direction) as f32)
                })
                .collect();
            StrokeSummary {
                fitted: 1,
                accepted: u8::from(self.accepted[i]),
                reserved: [0; 2],
                samples: fit.samples as u32,
                inlier_ratio: fit.inlier_ratio as f32,
                straightness: fit.straightness() as f32,
                length_m: fit.length_m as f32,
                angle_to_others_deg: [others[0], others[1]],
                direction_cam: fit.direction.map(|v| v as f32),
            }
        })
    }

    /// The samples recorded for each accepted or reviewed stroke (what `calibrate --samples`
    /// takes), for saving beside the calibration.
    pub fn samples(&self) -> [Vec<[f64; 3]>; 3] {
        std::array::from_fn(|i| {
            self.strokes[i]
                .as_ref()
                .map(|(_, s)| s.clone())
                .unwrap_or_default()
        })
    }
}
