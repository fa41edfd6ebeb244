//! The teleoperation core: from each frame's hand poses to end-effector commands. Pure: it takes
//! the poses and their time and keeps its own state, so tests and replays drive it directly.
//!
//! Per arm it keeps an origin (the wrist position at the last reset) and the target at that
//! reset; the target is `target_at_reset + wR_wcf * map(wrist - origin, alpha)`. The origin is
//! reset whenever alpha changes and whenever the hand is re-acquired, so the target continues
//! from where it was and the arm never jumps.
//!
//! Orientation (the paper's supplement is not available; this is our design): the wrist's
//! rotation since the last reset, in the camera frame, is expressed in the Cartesian operator
//! frame {cf}, carried over to {wcf} (which {cf} stands for), expressed in the robot base frame
//! and applied to the end effector's orientation at that reset:
//! `R_e = (wR_wcf R^T (R_wr(t) R_wr(reset)^T) R wR_wcf^T) R_e(reset)`, with R = cR_cf.
//! `lock_orientation` keeps R_e at home.

use crate::config::{Config, WcfPose};
use crate::filter::{PositionFilter, RotationFilter};
use crate::gestures::{kp, pinch_ratio, ConfirmedSwitch, Hysteresis};
use crate::mapping::OperatorFrame;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;
use shared_types::arm::ArmStates;
use shared_types::command::{ArmCommand, CommandMode, FrameKind};
use shared_types::hands::{HandPose, HandPoses};

/// Something the operator should know happened (logged, recorded in the teleop state).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// Alpha changed (the paper's dynamic motion scaling).
    AlphaChanged {
        /// Time, seconds.
        t: f64,
        /// Previous alpha.
        from: f64,
        /// New alpha.
        to: f64,
        /// "clutch", "clutch released", "left hand low", "left hand high", "left hand lost".
        reason: &'static str,
    },
    /// An arm's origin was reset to the current wrist.
    OriginReset {
        /// Time.
        t: f64,
        /// Arm index.
        arm: usize,
        /// "acquired", "alpha changed", "accepted after jumps".
        reason: &'static str,
    },
    /// An arm's hand was lost: the arm holds.
    TrackingLost {
        /// Time.
        t: f64,
        /// Arm index.
        arm: usize,
    },
    /// A wrist jump was ignored (a handedness flip or a tracking error).
    JumpIgnored {
        /// Time.
        t: f64,
        /// Arm index.
        arm: usize,
        /// Jump, metres.
        jump_m: f64,
    },
}

/// One arm's correspondence state.
struct ArmTrack {
    wcf: Isometry3<f64>,
    home_rotation: UnitQuaternion<f64>,
    origin_cam: Option<Vector3<f64>>,
    /// Since when the hand has been tracked without an origin (settling, see `settle_s`).
    acquiring_since: Option<f64>,
    target_at_reset: Vector3<f64>,
    rotation_at_reset: UnitQuaternion<f64>,
    wrist_rotation_at_reset: Option<UnitQuaternion<f64>>,
    target: Vector3<f64>,
    target_rotation: UnitQuaternion<f64>,
    last_raw: Option<Vector3<f64>>,
    ignored: u32,
    position_filter: PositionFilter,
    rotation_filter: RotationFilter,
    gripper: ConfirmedSwitch,
    resets: u32,
    alpha: f64,
    /// Where the arm really is (from its state stream), base frame.
    measured: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
}

impl ArmTrack {
    fn new(wcf: &WcfPose, config: &Config) -> Self {
        let iso = wcf.isometry();
        let home = iso.translation.vector;
        Self {
            wcf: iso,
            home_rotation: wcf.home_rotation(),
            origin_cam: None,
            acquiring_since: None,
            target_at_reset: home,
            rotation_at_reset: wcf.home_rotation(),
            wrist_rotation_at_reset: None,
            target: home,
            target_rotation: wcf.home_rotation(),
            last_raw: None,
            ignored: 0,
            position_filter: PositionFilter::new(config.position_filter),
            rotation_filter: RotationFilter::new(config.rotation_filter),
            gripper: ConfirmedSwitch::new(
                config.gripper.close_below,
                config.gripper.open_above,
                config.gripper.confirm_s,
            ),
            resets: 0,
            alpha: f64::NAN,
            measured: None,
        }
    }

    fn lose(&mut self) {
        self.origin_cam = None;
        self.acquiring_since = None;
        self.last_raw = None;
        self.ignored = 0;
        self.position_filter.reset();
        self.rotation_filter.reset();
        self.gripper.forget_pending();
    }

    fn command(
        &self,
        mode: CommandMode,
        frame: FrameKind,
        clutch: bool,
        tracking: bool,
        calibration_id: u64,
    ) -> ArmCommand {
        let q = self.target_rotation.into_inner();
        ArmCommand {
            mode: mode as u8,
            frame: frame as u8,
            clutch: u8::from(clutch),
            tracking: u8::from(tracking),
            origin_resets: self.resets,
            target_pos_m: self.target.into(),
            target_quat_wxyz: [q.w, q.i, q.j, q.k],
            gripper: if self.gripper.on() { 1.0 } else { 0.0 },
            alpha: if self.alpha.is_finite() {
                self.alpha as f32
            } else {
                0.0
            },
            calibration_id,
        }
    }
}

/// The wrist of a hand, when it is usable (present, measured, finite).
fn wrist(hand: &HandPose) -> Option<Vector3<f64>> {
    let p = hand.wrist_position()?;
    p.iter().all(|v| v.is_finite()).then(|| Vector3::from(p))
}

fn wrist_rotation(hand: &HandPose) -> Option<UnitQuaternion<f64>> {
    let r = hand.wrist_rotation()?;
    let m = Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    );
    if !m.iter().all(|v| v.is_finite()) || (m.determinant() - 1.0).abs() > 0.1 {
        return None;
    }
    Some(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m)))
}

/// The correspondence for one or two arms.
pub struct Teleop {
    config: Config,
    frame: Option<OperatorFrame>,
    arms: Vec<ArmTrack>,
    clutch: ConfirmedSwitch,
    low: Hysteresis,
    alpha: f64,
    events: Vec<Event>,
    last_t: Option<f64>,
    last_epoch: u64,
}

/// The commands of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// One command per arm.
    pub commands: Vec<ArmCommand>,
    /// The alpha in force (arm 0).
    pub alpha: f64,
    /// Whether the clutch holds the arm.
    pub clutch: bool,
}

impl Teleop {
    /// A correspondence with `config` and, if already calibrated, its operator frame.
    pub fn new(config: Config, frame: Option<OperatorFrame>) -> Self {
        let mut arms = vec![ArmTrack::new(&config.wcf, &config)];
        if config.dual_arm.enabled {
            arms.push(ArmTrack::new(&config.dual_arm.wcf, &config));
        }
        let s = config.scaling;
        Self {
            clutch: ConfirmedSwitch::asymmetric(
                s.clutch_on_below,
                s.clutch_off_above,
                0.0,
                s.clutch_release_s,
            ),
            // "on" = the left hand is low: value = y - low_y, on above +band/2, off below -band/2
            low: Hysteresis::new(-s.low_band_m / 2.0, s.low_band_m / 2.0),
            alpha: if config.dual_arm.enabled {
                config.dual_arm.alpha
            } else {
                s.alpha_without_left_hand
            },
            config,
            frame,
            arms,
            events: Vec::new(),
            last_t: None,
            last_epoch: 0,
        }
    }

    /// Tells the correspondence where the arms really are (their state stream). From then on
    /// every origin reset continues from the arm's measured pose, not from the last target, so
    /// a gap, a restart or a lagging arm never turns into a jump.
    pub fn observe_arms(&mut self, states: &ArmStates) {
        for (track, state) in self.arms.iter_mut().zip(states.active()) {
            if let Some(pose) = state.ee_pose() {
                track.measured = Some((pose.translation.vector, pose.rotation));
            }
        }
    }

    /// Whether the arms' measured poses are known (see [`Teleop::observe_arms`]).
    pub fn knows_arms(&self) -> bool {
        self.arms.iter().all(|a| a.measured.is_some())
    }

    /// Forgets every arm's origin: the next pose resets it (after a gap, during calibration).
    pub fn lose_all(&mut self) {
        for arm in &mut self.arms {
            arm.lose();
        }
    }

    /// Hold commands for every arm (no calibration yet, no fresh poses).
    pub fn hold(&self) -> Vec<ArmCommand> {
        self.hold_inner(None)
    }

    /// Hold commands for every arm while `poses` come in (calibrating, waiting for the arm):
    /// each says honestly whether its hand is seen, though it drives nothing.
    pub fn hold_seeing(&self, poses: &HandPoses) -> Vec<ArmCommand> {
        self.hold_inner(Some(poses))
    }

    fn hold_inner(&self, poses: Option<&HandPoses>) -> Vec<ArmCommand> {
        let id = self.frame.as_ref().map_or(0, |f| f.id);
        self.arms
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let seen = poses.is_some_and(|p| wrist(if i == 0 { &p.right } else { &p.left }).is_some());
                a.command(CommandMode::Hold, self.config.frame, false, seen, id)
            })
            .collect()
    }

    /// The calibration in use (0 = none).
    pub fn calibration_id(&self) -> u64 {
        self.frame.as_ref().map_or(0, |f| f.id)
    }

    /// Installs a (new) calibration; every arm resets its origin on its next frame.
    pub fn set_frame(&mut self, frame: OperatorFrame) {
        self.frame = Some(frame);
        for arm in &mut self.arms {
            arm.lose();
        }
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// The alpha from the left hand (single-arm mode), recording changes.
    fn update_alpha(&mut self, left: &HandPose, t: f64) -> (f64, bool) {
        let s = self.config.scaling;
        if self.config.dual_arm.enabled {
            return (self.config.dual_arm.alpha, false);
        }
        if let Some(alpha) = s.constant_alpha {
            self.alpha = alpha;
            return (alpha, false);
        }
        // The clutch holds at the first pinched frame and lets go once the hand has stayed
        // open (or out of sight) for `clutch_release_s`: a flicker does not move the arm.
        let (alpha, reason) = if left.is_present() {
            let clutch = match pinch_ratio(left, kp::THUMB_TIP, kp::PINKY_TIP) {
                Some(r) => self.clutch.update(r, t),
                None => self.clutch.on(),
            };
            if let Some(w) = wrist(left) {
                // a value in the band keeps the state; far below (hand high) turns it off
                self.low.update(-(w.y - s.low_y_m));
            }
            if clutch {
                (0.0, "clutch")
            } else if self.low.on {
                (s.alpha_fine, "left hand low")
            } else {
                (s.alpha_coarse, "left hand high")
            }
        } else if self.clutch.update(f64::INFINITY, t) {
            (0.0, "clutch")
        } else {
            (s.alpha_without_left_hand, "left hand lost")
        };
        if alpha != self.alpha {
            let reason = if self.alpha == 0.0 && alpha != 0.0 && reason != "left hand lost" {
                "clutch released"
            } else {
                reason
            };
            self.events.push(Event::AlphaChanged {
                t,
                from: self.alpha,
                to: alpha,
                reason,
            });
            self.alpha = alpha;
        }
        (alpha, alpha == 0.0 && left.is_present())
    }

    /// One frame's hand poses at time `t` (seconds) to commands. A gap since the last poses
    /// longer than `stale_after_s`, or a new camera session, resets every origin first.
    pub fn step(&mut self, poses: &HandPoses, t: f64) -> Step {
        let gap = self
            .last_t
            .is_some_and(|last| t - last > self.config.stale_after_s);
        let new_epoch = self.last_epoch != 0 && poses.header.camera_epoch != self.last_epoch;
        if gap || new_epoch {
            self.lose_all();
        }
        self.last_t = Some(t);
        self.last_epoch = poses.header.camera_epoch;
        let (alpha0, clutch) = self.update_alpha(&poses.left, t);
        let frame_kind = self.config.frame;
        let n = self.arms.len();
        let mut commands = Vec::with_capacity(n);
        for i in 0..n {
            let hand = if i == 0 { &poses.right } else { &poses.left };
            let alpha = if i == 0 {
                alpha0
            } else {
                self.config.dual_arm.alpha
            };
            commands.push(self.step_arm(i, hand, alpha, clutch && i == 0, t, frame_kind));
        }
        Step {
            commands,
            alpha: alpha0,
            clutch,
        }
    }

    fn step_arm(
        &mut self,
        i: usize,
        hand: &HandPose,
        alpha: f64,
        clutch: bool,
        t: f64,
        kind: FrameKind,
    ) -> ArmCommand {
        let safety = self.config.safety;
        let lock = self.config.lock_orientation;
        let Some(frame) = self.frame.clone() else {
            return self.arms[i].command(CommandMode::Hold, kind, clutch, false, 0);
        };
        let id = frame.id;
        let arm = &mut self.arms[i];
        let Some(raw) = wrist(hand) else {
            if arm.origin_cam.is_some() {
                self.events.push(Event::TrackingLost { t, arm: i });
            }
            arm.lose();
            return arm.command(CommandMode::Hold, kind, clutch, false, id);
        };
        // A jump is a handedness flip or a tracking error: ignore a few frames of it.
        let mut accepted_after_jump = false;
        if let Some(last) = arm.last_raw {
            let jump = (raw - last).norm();
            if jump > safety.max_wrist_jump_m && arm.ignored < safety.max_ignored_frames {
                arm.ignored += 1;
                self.events.push(Event::JumpIgnored {
                    t,
                    arm: i,
                    jump_m: jump,
                });
                return arm.command(CommandMode::Hold, kind, clutch, true, id);
            }
            if jump > safety.max_wrist_jump_m {
                accepted_after_jump = true;
                arm.position_filter.reset();
                arm.rotation_filter.reset();
            }
        }
        arm.ignored = 0;
        arm.last_raw = Some(raw);
        if arm.origin_cam.is_none() {
            // (Re)acquired: hold until the tracker has settled, then start the origin and the
            // filters from this frame: they were reset when the hand was lost and are fed
            // nothing while it settles (a microsecond's slack for frame times in float seconds)
            let since = *arm.acquiring_since.get_or_insert(t);
            if t - since + 1e-6 < self.config.settle_s {
                if let Some((p, q)) = arm.measured {
                    // the hold says where the arm is, as the coming origin reset will
                    arm.target = p;
                    arm.target_rotation = q;
                }
                arm.alpha = alpha; // what it will drive with, for the command to say
                return arm.command(CommandMode::Hold, kind, clutch, true, id);
            }
        }
        let w = Vector3::from(arm.position_filter.filter(raw.into(), t));
        let wrist_rot = wrist_rotation(hand).map(|q| arm.rotation_filter.filter(q, t));
        // Origin reset: first sight, re-acquisition, alpha change, accepted jump.
        let reason = if arm.origin_cam.is_none() {
            Some("acquired")
        } else if alpha != arm.alpha {
            Some("alpha changed")
        } else if accepted_after_jump {
            Some("accepted after jumps")
        } else {
            None
        };
        if let Some(reason) = reason {
            if let Some((p, q)) = arm.measured {
                // continue from where the arm is
                arm.target = p;
                arm.target_rotation = q;
            }
            arm.origin_cam = Some(w);
            arm.target_at_reset = arm.target;
            arm.rotation_at_reset = arm.target_rotation;
            arm.wrist_rotation_at_reset = wrist_rot;
            arm.resets += 1;
            self.events.push(Event::OriginReset { t, arm: i, reason });
        }
        arm.alpha = alpha;
        let origin = arm.origin_cam.expect("set above");
        // Position: the paper's equations on the displacement since the reset: equations 1-5
        // give it in {wcf}, whose origin is the target at the reset; equation 6 puts it in the
        // base frame.
        let r_wcf = arm.wcf.rotation;
        let w_t_wcf = Isometry3::from_parts(Translation3::from(arm.target_at_reset), r_wcf);
        let wanted = crate::mapping::to_base(&w_t_wcf, &frame.map(&(w - origin), kind, alpha));
        let mut step = wanted - arm.target;
        if step.norm() > safety.max_step_m {
            step *= safety.max_step_m / step.norm();
        }
        let lo = Vector3::from(safety.workspace_min_m);
        let hi = Vector3::from(safety.workspace_max_m);
        arm.target = (arm.target + step).zip_zip_map(&lo, &hi, |v, l, h| v.clamp(l, h));
        // Orientation.
        if lock {
            arm.target_rotation = arm.home_rotation;
        } else if let (Some(now), Some(at_reset)) = (wrist_rot, arm.wrist_rotation_at_reset) {
            if alpha > 0.0 {
                let delta_cam = now * at_reset.inverse();
                let r =
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(frame.rotation));
                let delta_cf = r.inverse() * delta_cam * r;
                let delta_base = r_wcf * delta_cf * r_wcf.inverse();
                arm.target_rotation = delta_base * arm.rotation_at_reset;
            }
        }
        // Gripper: right (or left, for arm 1) thumb tip to index tip.
        if let Some(ratio) = pinch_ratio(hand, kp::THUMB_TIP, kp::INDEX_TIP) {
            arm.gripper.update(ratio, t);
        }
        arm.command(CommandMode::Track, kind, clutch, true, id)
    }
}
