//! The scripted operator's motions, as data: keyframes (a typed [`Phase`], a duration, both
//! wrists and both pinches) linearly interpolated, the three calibration strokes, and the task.
//!
//! The camera faces the operator and is not mirrored: camera x points to the operator's left,
//! y down, z from the camera towards the operator. The robot's axes as the operator sees them:
//! x forward (towards the camera: camera -z), y to the operator's left (camera +x), z up
//! (camera -y). The operator's strokes are, like a person's, a few degrees off those axes.

use shared_types::calibration::Axis;
use shared_types::operator::Phase;

/// Both hands at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Right wrist, camera frame, metres.
    pub right: [f64; 3],
    /// Left wrist, camera frame, metres.
    pub left: [f64; 3],
    /// Right thumb-index pinch, 0 open .. 1 closed (the gripper gesture).
    pub right_pinch: f64,
    /// Left thumb-pinky pinch, 0 open .. 1 closed (the clutch gesture).
    pub left_pinch: f64,
    /// Left thumb-index pinch, 0 open .. 1 closed (arm 1's gripper in dual-arm mode; drawn
    /// instead of the thumb-pinky pinch while above 0).
    pub left_grip: f64,
}

impl Pose {
    /// The pose a fraction `f` of the way from `self` to `to`.
    pub fn lerp(&self, to: &Pose, f: f64) -> Pose {
        let l = |a: f64, b: f64| a + (b - a) * f;
        let l3 = |a: [f64; 3], b: [f64; 3]| [l(a[0], b[0]), l(a[1], b[1]), l(a[2], b[2])];
        Pose {
            right: l3(self.right, to.right),
            left: l3(self.left, to.left),
            right_pinch: l(self.right_pinch, to.right_pinch),
            left_pinch: l(self.left_pinch, to.left_pinch),
            left_grip: l(self.left_grip, to.left_grip),
        }
    }
}

/// A keyframe: the pose reached `dt` seconds after the previous keyframe, and what the operator
/// is doing on the way there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Seconds after the previous keyframe.
    pub dt: f64,
    /// The phase from the previous keyframe to this one.
    pub phase: Phase,
    /// The pose at this keyframe.
    pub pose: Pose,
}

/// Keyframes, linearly interpolated.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    /// (time, key), time in seconds from the start.
    keys: Vec<(f64, Key)>,
}

impl Timeline {
    /// A timeline starting at `start` with the keys after it.
    pub fn new(start: Pose, phase: Phase, keys: &[Key]) -> Self {
        let mut t = 0.0;
        let mut out = vec![(
            0.0,
            Key {
                dt: 0.0,
                phase,
                pose: start,
            },
        )];
        for k in keys {
            t += k.dt;
            out.push((t, *k));
        }
        Self { keys: out }
    }

    /// Length, seconds.
    pub fn duration(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.0)
    }

    /// The pose and phase at `t` (clamped to the timeline).
    pub fn at(&self, t: f64) -> (Pose, Phase) {
        let t = t.clamp(0.0, self.duration());
        let i = self
            .keys
            .iter()
            .position(|k| k.0 >= t)
            .unwrap_or(self.keys.len() - 1);
        let (tb, b) = self.keys[i];
        let (ta, a) = if i == 0 { (tb, b) } else { self.keys[i - 1] };
        let f = if tb > ta { (t - ta) / (tb - ta) } else { 1.0 };
        (a.pose.lerp(&b.pose, f), b.phase)
    }
}

/// One calibration stroke: the right wrist from `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    /// The robot axis it demonstrates.
    pub axis: Axis,
    /// Start, camera frame, metres.
    pub from: [f64; 3],
    /// End.
    pub to: [f64; 3],
}

/// Left hand raised (coarse alpha) and lowered (fine alpha): camera y up is negative.
pub const LEFT_HIGH: [f64; 3] = [0.22, 0.04, 0.85];
/// Left hand lowered.
pub const LEFT_LOW: [f64; 3] = [0.22, 0.24, 0.85];
/// The right wrist at rest.
pub const REST: [f64; 3] = [-0.12, 0.16, 0.80];
/// Seconds to move to a stroke's start, pause before, move along, pause after (fixed script).
pub const STROKE_TIMES: [f64; 4] = [1.0, 0.5, 2.5, 0.5];

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// The whole performance: rest, the calibration strokes and the task.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// Both hands at rest.
    pub rest: Pose,
    /// The calibration strokes, x, y, z.
    pub strokes: [Stroke; 3],
    /// The task after calibration, from rest.
    pub task: Vec<Key>,
}

impl Default for Script {
    fn default() -> Self {
        Self::new()
    }
}

impl Script {
    /// The calibration strokes' true wrist positions (camera frame, m), `n` evenly spaced
    /// samples per stroke, as `correspondence-node calibrate --samples` reads them:
    /// `{"x": [[x, y, z], ...], "y": [...], "z": [...]}`.
    pub fn stroke_samples(&self, n: usize) -> serde_json::Value {
        let n = n.max(2);
        let axis = |s: &Stroke| -> Vec<[f64; 3]> {
            (0..n)
                .map(|i| {
                    let f = i as f64 / (n - 1) as f64;
                    std::array::from_fn(|k| s.from[k] + (s.to[k] - s.from[k]) * f)
                })
                .collect()
        };
        serde_json::json!({
            "x": axis(&self.strokes[0]),
            "y": axis(&self.strokes[1]),
            "z": axis(&self.strokes[2]),
        })
    }

    /// Calibration strokes along x, y, z; then a pick-and-place with the gestures: fine alpha
    /// near the object, a grasp, a lift, a clutch to re-centre, a move and a release.
    pub fn new() -> Self {
        let h = LEFT_HIGH;
        let p = |right: [f64; 3], left: [f64; 3], rp: f64, lp: f64| Pose {
            right,
            left,
            right_pinch: rp,
            left_pinch: lp,
            left_grip: 0.0,
        };
        let k = |dt: f64, phase: Phase, pose: Pose| Key { dt, phase, pose };
        let strokes = [
            // towards the camera, slightly to the side and down
            Stroke {
                axis: Axis::X,
                from: add(REST, [0.0, 0.0, 0.10]),
                to: add(REST, [0.025, 0.015, -0.14]),
            },
            // to the operator's left
            Stroke {
                axis: Axis::Y,
                from: add(REST, [-0.10, 0.0, 0.0]),
                to: add(REST, [0.13, 0.02, 0.02]),
            },
            // up
            Stroke {
                axis: Axis::Z,
                from: add(REST, [0.0, 0.09, 0.0]),
                to: add(REST, [-0.02, -0.12, 0.02]),
            },
        ];
        let reach = add(REST, [0.06, 0.06, -0.08]);
        let near = add(reach, [0.0, 0.05, -0.05]);
        let lift = add(near, [0.0, -0.10, 0.0]);
        let place = add(REST, [0.10, 0.0, 0.0]);
        let task = vec![
            k(1.0, Phase::BackToRest, p(REST, h, 0.0, 0.0)),
            k(2.0, Phase::Reach, p(reach, h, 0.0, 0.0)),
            k(0.6, Phase::LowerLeftHand, p(reach, LEFT_LOW, 0.0, 0.0)),
            k(2.0, Phase::FineApproach, p(near, LEFT_LOW, 0.0, 0.0)),
            k(0.6, Phase::Grasp, p(near, LEFT_LOW, 1.0, 0.0)),
            k(0.6, Phase::RaiseLeftHand, p(near, h, 1.0, 0.0)),
            k(1.5, Phase::Lift, p(lift, h, 1.0, 0.0)),
            k(0.6, Phase::Clutch, p(lift, h, 1.0, 1.0)),
            k(1.5, Phase::RecentreUnderClutch, p(REST, h, 1.0, 1.0)),
            k(0.6, Phase::ReleaseClutch, p(REST, h, 1.0, 0.0)),
            k(1.5, Phase::Move, p(place, h, 1.0, 0.0)),
            k(0.6, Phase::Release, p(place, h, 0.0, 0.0)),
            k(1.0, Phase::Rest, p(REST, h, 0.0, 0.0)),
        ];
        Self {
            rest: p(REST, h, 0.0, 0.0),
            strokes,
            task,
        }
    }

    /// The strokes' directions as columns (robot x, y, z in the camera frame): the operator
    /// frame the operator itself demonstrated.
    pub fn stroke_axes(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::from_columns(
            &self
                .strokes
                .map(|s| (nalgebra::Vector3::from(s.to) - nalgebra::Vector3::from(s.from)).normalize()),
        )
    }

    /// The right hand at `right`, the rest otherwise at rest.
    pub fn rest_with_right(&self, right: [f64; 3]) -> Pose {
        Pose { right, ..self.rest }
    }

    /// The fixed performance: one second at rest, each stroke with its pauses
    /// ([`STROKE_TIMES`]), then the task.
    pub fn timeline(&self) -> Timeline {
        let [to, before, along, after] = STROKE_TIMES;
        let mut keys = vec![Key {
            dt: 1.0,
            phase: Phase::Rest,
            pose: self.rest,
        }];
        for s in &self.strokes {
            let (a, b) = (self.rest_with_right(s.from), self.rest_with_right(s.to));
            keys.push(Key {
                dt: to,
                phase: Phase::ToStroke(s.axis),
                pose: a,
            });
            keys.push(Key {
                dt: before,
                phase: Phase::Stroke(s.axis),
                pose: a,
            });
            keys.push(Key {
                dt: along,
                phase: Phase::Stroke(s.axis),
                pose: b,
            });
            keys.push(Key {
                dt: after,
                phase: Phase::Stroke(s.axis),
                pose: b,
            });
        }
        keys.extend(self.task.iter().copied());
        Timeline::new(self.rest, Phase::Rest, &keys)
    }

    /// The task from the pose `from` (where the operator is after calibrating).
    pub fn task_timeline(&self, from: Pose) -> Timeline {
        Timeline::new(from, Phase::BackToRest, &self.task)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixed_timeline_strokes_each_axis_then_performs_the_task() {
        let script = Script::new();
        let tl = script.timeline();
        let [to, before, along, _] = STROKE_TIMES;
        // the middle of the x stroke
        let (pose, phase) = tl.at(1.0 + to + before + along / 2.0);
        assert_eq!(phase, Phase::Stroke(Axis::X));
        let s = script.strokes[0];
        let mid: Vec<f64> = (0..3).map(|i| (s.from[i] + s.to[i]) / 2.0).collect();
        assert!((0..3).all(|i| (pose.right[i] - mid[i]).abs() < 1e-9));
        assert_eq!(tl.at(tl.duration()).1, Phase::Rest);
        assert!(tl.duration() > 28.0, "{}", tl.duration());
    }
}
