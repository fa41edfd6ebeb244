//! What every arm backend does with a command before it moves anything, the same code for the
//! simulation and a real arm: refuse what cannot be a target (NaN, a bad quaternion, a point
//! metres away), hold on Hold commands and when commands go stale, keep targets inside the
//! workspace box (saying by how much they were moved), and bound how fast the target may move,
//! so that no bug upstream (a jump, a restart, a wrong calibration) can throw the arm.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use shared_types::arm::{ArmStatus, CommandCounts};
use shared_types::command::{ArmCommand, CommandMode};

/// A Cartesian target in the arm's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Position, metres.
    pub position: Vector3<f64>,
    /// Orientation.
    pub rotation: UnitQuaternion<f64>,
}

/// What the backend is told to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// Stay where the arm is.
    Hold,
    /// Go to the target.
    Track(Target),
}

/// The gate's limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateConfig {
    /// Commands older than this make the arm hold, seconds.
    pub stale_after_s: f64,
    /// Workspace box minimum corner (base frame), metres.
    pub workspace_min_m: [f64; 3],
    /// Workspace box maximum corner (base frame), metres.
    pub workspace_max_m: [f64; 3],
    /// The target moves at most this fast, m/s (the arm's own speed limit on targets).
    pub max_target_speed_m_s: f64,
    /// The target moves at most this far per command, metres.
    pub max_step_m: f64,
    /// Targets further than this from the base are refused as absurd, metres.
    pub max_reach_m: f64,
    /// Velocity feed-forward, in command periods: each target is led by this many times the
    /// motion the next period is predicted to bring (per axis from the last two motions; none
    /// where they disagree: a jump, a reversal or tremor is never extrapolated). 1 gives back
    /// the period of delay a controller interpolating between targets adds; 0 (the default,
    /// and what the real arms run: not tried on one) sends the targets as commanded. The
    /// simulation runs 1.
    pub lead_periods: f64,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            stale_after_s: 0.5,
            workspace_min_m: [0.10, -0.60, -0.20],
            workspace_max_m: [0.75, 0.60, 0.60],
            max_target_speed_m_s: 0.30,
            max_step_m: 0.05,
            max_reach_m: 2.0,
            lead_periods: 0.0,
        }
    }
}

impl GateConfig {
    /// Checks the limits.
    pub fn validate(&self) -> Result<(), String> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(self.stale_after_s)
            && ok(self.max_target_speed_m_s)
            && ok(self.max_step_m)
            && ok(self.max_reach_m))
        {
            return Err(
                "stale_after_s, max_target_speed_m_s, max_step_m and max_reach_m must be positive".into(),
            );
        }
        if !(self.lead_periods.is_finite() && (0.0..=3.0).contains(&self.lead_periods)) {
            return Err(format!(
                "lead_periods = {} must be 0..3 command periods",
                self.lead_periods
            ));
        }
        if !(0..3)
            .all(|i| self.workspace_min_m[i].is_finite() && self.workspace_min_m[i] < self.workspace_max_m[i])
        {
            return Err("the workspace box needs finite corners with min < max on every axis".into());
        }
        Ok(())
    }
}

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// NaN or infinite values.
    #[error("the command holds NaN or infinite values; the arm holds")]
    NotFinite,
    /// The quaternion is not a rotation.
    #[error("the target orientation is not a unit quaternion (norm {0:.3}); the arm holds")]
    BadQuaternion(f64),
    /// A target no arm reaches (a unit or frame mix-up upstream).
    #[error("the target ({:.3}, {:.3}, {:.3}) m is {:.1} m from the base, beyond any reach (at most {:.1} m); the arm holds", .position[0], .position[1], .position[2], .distance_m, .limit_m)]
    Absurd {
        /// The target.
        position: [f64; 3],
        /// Its distance from the base.
        distance_m: f64,
        /// The limit.
        limit_m: f64,
    },
    /// The mode tag is invalid.
    #[error("invalid command: {0}")]
    Invalid(String),
}

/// One arm's gate.
#[derive(Debug, Clone)]
pub struct CommandGate {
    config: GateConfig,
    last: Option<(f64, Target)>,
    last_command_t: Option<f64>,
    status: ArmStatus,
    clamped_m: f64,
    gripper: f64,
    counts: CommandCounts,
    last_rejection: Option<CommandError>,
    applied_sequence: u64,
    /// The last tracked command as commanded (sequence, position, time), the motion from the
    /// one before it, and the lead it got.
    last_commanded: Option<(u64, Vector3<f64>, f64)>,
    last_motion: Vector3<f64>,
    lead: Vector3<f64>,
}

/// The next period's motion along one axis, from this period's `a` and the last one's `b`:
/// none where they disagree in sign (a jump followed by stillness, a reversal, tremor), the
/// smaller of the two while speeding up, and `a` shrunk as it shrank (a^2 / b) while slowing
/// down, so a stop is not run past (`arm-bridge bench`: 0.76 mm past a stroke's end against
/// 0.41 mm unled; 1.15 mm with the plain smaller of the two).
fn predicted_step(a: f64, b: f64) -> f64 {
    if a * b <= 0.0 {
        0.0
    } else if a.abs() < b.abs() {
        a * (a / b)
    } else {
        b
    }
}

impl CommandGate {
    /// A gate holding the arm.
    pub fn new(config: GateConfig) -> Self {
        Self {
            config,
            last: None,
            last_command_t: None,
            status: ArmStatus::Holding,
            clamped_m: 0.0,
            gripper: 0.0,
            counts: CommandCounts::default(),
            last_rejection: None,
            applied_sequence: 0,
            last_commanded: None,
            last_motion: Vector3::zeros(),
            lead: Vector3::zeros(),
        }
    }

    /// The limits.
    pub fn config(&self) -> &GateConfig {
        &self.config
    }

    /// Holding, tracking, clamped or rejected (the backend adds unreachable and fault).
    pub fn status(&self) -> ArmStatus {
        self.status
    }

    /// How far the last target was moved into the workspace box, metres.
    pub fn clamped_m(&self) -> f64 {
        self.clamped_m
    }

    /// The gripper command, 0 open .. 1 closed.
    pub fn gripper(&self) -> f64 {
        self.gripper
    }

    /// The counts of applied, held and rejected commands.
    pub fn counts(&self) -> CommandCounts {
        self.counts
    }

    /// Why the last command was refused.
    pub fn last_rejection(&self) -> Option<&CommandError> {
        self.last_rejection.as_ref()
    }

    /// Frame sequence of the command being applied.
    pub fn applied_sequence(&self) -> u64 {
        self.applied_sequence
    }

    /// The lead for a tracked command `p` of frame `sequence` at `now`: the command again (the
    /// same frame) keeps the lead it had; a new one is led by the motion the last two periods
    /// agree on; after a pause (or a hold) there is no motion to lead by.
    fn lead_for(&mut self, p: Vector3<f64>, sequence: u64, now: f64) -> Vector3<f64> {
        // A gap longer than this between commands is a pause, not the command rate.
        const PAUSE_S: f64 = 0.1;
        match self.last_commanded {
            Some((seq, _, _)) if seq == sequence => return self.lead,
            Some((_, last, t)) if now - t <= PAUSE_S => {
                let motion = p - last;
                self.lead = motion.zip_map(&self.last_motion, predicted_step) * self.config.lead_periods;
                self.last_motion = motion;
            }
            _ => self.forget_motion(),
        }
        self.last_commanded = Some((sequence, p, now));
        self.lead
    }

    fn forget_motion(&mut self) {
        self.last_commanded = None;
        self.last_motion = Vector3::zeros();
        self.lead = Vector3::zeros();
    }

    fn reject(&mut self, e: CommandError) -> Result<Setpoint, CommandError> {
        self.counts.rejected += 1;
        self.status = ArmStatus::Rejected;
        self.last = None;
        self.forget_motion();
        self.last_rejection = Some(e.clone());
        Err(e)
    }

    /// Takes a command at time `now` (seconds of controller time) for an arm whose end effector
    /// is at `measured`: the setpoint to apply, or why the command was refused (the arm then
    /// holds: the caller applies [`Setpoint::Hold`]).
    pub fn take(
        &mut self,
        cmd: &ArmCommand,
        sequence: u64,
        now: f64,
        measured: &Target,
    ) -> Result<Setpoint, CommandError> {
        let mode = match cmd.mode() {
            Ok(m) => m,
            Err(e) => return self.reject(CommandError::Invalid(e.to_string())),
        };
        let finite = cmd
            .target_pos_m
            .iter()
            .chain(cmd.target_quat_wxyz.iter())
            .all(|v| v.is_finite())
            && cmd.gripper.is_finite();
        if !finite {
            return self.reject(CommandError::NotFinite);
        }
        let Some(rotation) = shared_types::geometry::rotation(cmd.target_quat_wxyz) else {
            let norm = cmd.target_quat_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
            return self.reject(CommandError::BadQuaternion(norm));
        };
        let p = Vector3::from(cmd.target_pos_m);
        if mode == CommandMode::Track && p.norm() > self.config.max_reach_m {
            return self.reject(CommandError::Absurd {
                position: cmd.target_pos_m,
                distance_m: p.norm(),
                limit_m: self.config.max_reach_m,
            });
        }
        self.gripper = f64::from(cmd.gripper).clamp(0.0, 1.0);
        self.applied_sequence = sequence;
        self.last_command_t = Some(now);
        if mode == CommandMode::Hold {
            self.counts.held += 1;
            self.status = ArmStatus::Holding;
            self.last = None;
            self.clamped_m = 0.0;
            self.forget_motion();
            return Ok(Setpoint::Hold);
        }
        let lo = Vector3::from(self.config.workspace_min_m);
        let hi = Vector3::from(self.config.workspace_max_m);
        let inside = p.zip_zip_map(&lo, &hi, |v, l, h| v.clamp(l, h));
        self.clamped_m = (inside - p).norm();
        // led, and still inside the box (the clamp says how far the command itself was out)
        let lead = self.lead_for(p, sequence, now);
        let inside = (inside + lead).zip_zip_map(&lo, &hi, |v, l, h| v.clamp(l, h));
        // The speed and step limits, from the last target (or from where the arm is, after a hold).
        let (t_prev, prev) = self.last.unwrap_or((now, *measured));
        let dt = (now - t_prev).max(0.0);
        let max_move = (self.config.max_target_speed_m_s * dt.max(0.01)).min(self.config.max_step_m);
        let delta = inside - prev.position;
        let position = if delta.norm() > max_move {
            prev.position + delta * (max_move / delta.norm())
        } else {
            inside
        };
        let target = Target { position, rotation };
        self.last = Some((now, target));
        self.counts.applied += 1;
        self.status = if self.clamped_m > 1e-6 {
            ArmStatus::Clamped
        } else {
            ArmStatus::Tracking
        };
        Ok(Setpoint::Track(target))
    }

    /// Checks for stale commands at `now`: `Some(Hold)` once when the commands stopped.
    pub fn tick(&mut self, now: f64) -> Option<Setpoint> {
        let stale = self
            .last_command_t
            .is_none_or(|t| now - t > self.config.stale_after_s);
        if stale && matches!(self.status, ArmStatus::Tracking | ArmStatus::Clamped) {
            self.counts.held += 1;
            self.status = ArmStatus::Holding;
            self.last = None;
            self.forget_motion();
            return Some(Setpoint::Hold);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn here() -> Target {
        Target {
            position: Vector3::new(0.4, 0.0, 0.2),
            rotation: UnitQuaternion::identity(),
        }
    }

    fn track(p: [f64; 3]) -> ArmCommand {
        ArmCommand {
            mode: CommandMode::Track as u8,
            target_pos_m: p,
            ..ArmCommand::HOLD
        }
    }

    #[test]
    fn a_jump_in_the_targets_is_spread_out_at_the_speed_limit() {
        let mut g = CommandGate::new(GateConfig::default());
        let Setpoint::Track(first) = g.take(&track([0.4, 0.0, 0.2]), 1, 0.0, &here()).unwrap() else {
            panic!()
        };
        assert_eq!(first.position, here().position);
        // 30 cm away, 33 ms later: the target moves 0.3 m/s * 33 ms = 1 cm
        let Setpoint::Track(t) = g.take(&track([0.7, 0.0, 0.2]), 2, 0.033, &here()).unwrap() else {
            panic!()
        };
        assert!(((t.position.x - 0.4) - 0.0099).abs() < 1e-6, "{:?}", t.position);
        assert_eq!(g.status(), ArmStatus::Tracking);
    }

    #[test]
    fn clamped_absurd_and_invalid_targets_are_reported_as_such() {
        let mut g = CommandGate::new(GateConfig::default());
        g.take(&track([0.4, 0.0, -0.5]), 1, 0.0, &here()).unwrap();
        assert_eq!(g.status(), ArmStatus::Clamped);
        assert!((g.clamped_m() - 0.3).abs() < 1e-9);
        let err = g.take(&track([1e300, 0.0, 0.0]), 2, 0.1, &here()).unwrap_err();
        assert!(matches!(err, CommandError::Absurd { .. }), "{err}");
        assert!(err.to_string().contains("beyond any reach"));
        assert_eq!(g.status(), ArmStatus::Rejected);
        let mut nan = track([0.4, 0.0, 0.2]);
        nan.gripper = f32::NAN;
        assert_eq!(g.take(&nan, 3, 0.2, &here()), Err(CommandError::NotFinite));
        assert_eq!(
            g.counts(),
            CommandCounts {
                applied: 1,
                held: 0,
                rejected: 2
            }
        );
        assert_eq!(g.take(&ArmCommand::HOLD, 4, 0.3, &here()), Ok(Setpoint::Hold));
        assert_eq!(g.counts().held, 1);
    }

    #[test]
    fn stale_commands_hold_once() {
        let mut g = CommandGate::new(GateConfig::default());
        g.take(&track([0.4, 0.0, 0.2]), 1, 0.0, &here()).unwrap();
        assert_eq!(g.tick(0.2), None);
        assert_eq!(g.tick(0.6), Some(Setpoint::Hold));
        assert_eq!(g.tick(0.7), None);
        assert_eq!(g.status(), ArmStatus::Holding);
    }

    fn led(lead_periods: f64) -> CommandGate {
        CommandGate::new(GateConfig {
            lead_periods,
            ..GateConfig::default()
        })
    }

    /// Commands at 30 Hz of `x(t)` (offset along x from `here()`), one frame each: the targets
    /// the gate sends, as x offsets.
    fn targets(g: &mut CommandGate, x: impl Fn(f64) -> f64, seconds: f64) -> Vec<(f64, f64)> {
        let h = here().position;
        (0..(seconds * 30.0) as u64)
            .map(|k| {
                let t = k as f64 / 30.0;
                let Ok(Setpoint::Track(target)) = g.take(&track([h.x + x(t), h.y, h.z]), k + 1, t, &here())
                else {
                    panic!("a plain target is taken")
                };
                (t, target.position.x - h.x)
            })
            .collect()
    }

    #[test]
    fn a_steady_motion_is_led_by_one_period_of_it() {
        let v = 0.2; // m/s
        let out = targets(&mut led(1.0), |t| v * t, 0.5);
        // (the lead starts with the third command, its first period held to the speed limit)
        for &(t, x) in &out[3..] {
            assert!((x - v * (t + 1.0 / 30.0)).abs() < 1e-9, "at {t}: {x}");
        }
        let out = targets(&mut led(0.0), |t| v * t, 0.5);
        assert!(out.iter().all(|&(t, x)| (x - v * t).abs() < 1e-9));
    }

    #[test]
    fn a_jump_tremor_or_a_stop_is_never_led_past_what_was_commanded() {
        let peak = |out: Vec<(f64, f64)>| out.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        // a jump of 4 cm (ramped at the speed limit), then the same target in every frame
        let jump = peak(targets(&mut led(1.0), |t| if t < 0.2 { 0.0 } else { 0.04 }, 1.0));
        assert!(jump <= 0.04 + 1e-12, "{jump}");
        // tremor: 1 mm back and forth every frame
        let tremor = |t: f64| {
            if (t * 30.0).round() as i64 % 2 == 0 {
                0.001
            } else {
                0.0
            }
        };
        assert!(peak(targets(&mut led(1.0), tremor, 1.0)) <= 0.001 + 1e-12);
        // a minimum-jerk stroke of 8 cm in 0.8 s, to a stop: under 0.5 mm past its end
        let stroke = |t: f64| {
            let s = (t / 0.8).clamp(0.0, 1.0);
            0.08 * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5))
        };
        let past = peak(targets(&mut led(1.0), stroke, 1.5)) - 0.08;
        assert!(past < 0.0005, "{:.2} mm past the end", past * 1e3);
    }

    #[test]
    fn the_same_frame_again_keeps_its_lead_and_a_hold_forgets_the_motion() {
        let mut g = led(1.0);
        let h = here().position;
        let at = |x: f64| track([h.x + x, h.y, h.z]);
        for k in 0..3u32 {
            g.take(
                &at(0.005 * f64::from(k)),
                u64::from(k) + 1,
                f64::from(k) / 30.0,
                &here(),
            )
            .unwrap();
        }
        let again = g.take(&at(0.01), 3, 2.5 / 30.0, &here()).unwrap();
        let Setpoint::Track(t) = again else { panic!() };
        assert!(
            (t.position.x - h.x - 0.015).abs() < 1e-9,
            "{}",
            t.position.x - h.x
        );
        g.take(&ArmCommand::HOLD, 4, 3.0 / 30.0, &here()).unwrap();
        let Setpoint::Track(t) = g.take(&at(0.0), 5, 4.0 / 30.0, &here()).unwrap() else {
            panic!()
        };
        assert_eq!(t.position, here().position, "no lead from before the hold");
    }
}
