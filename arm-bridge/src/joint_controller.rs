//! The arm's own controller, as a vendor's end-effector controller behaves: Cartesian setpoints
//! arriving at 10-30 Hz are interpolated up to the control rate, inverse kinematics turns them
//! into joint goals within the joint limits, the joint commands approach the goals within speed
//! and acceleration limits, and a joint PD law with gravity compensation gives the torques. It
//! reports a target it cannot reach (and keeps the arm where it got to) instead of flailing.

use crate::gate::{Setpoint, Target};
use crate::ik;
use crate::kinematics::{Kinematics, DOF};
use serde::{Deserialize, Serialize};

/// The controller's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Control rate, Hz (setpoints are interpolated up to it).
    pub control_hz: f64,
    /// Joint stiffness, N m / rad.
    pub kp: f64,
    /// Joint damping, N m s / rad.
    pub kd: f64,
    /// Joint speed limit, rad/s.
    pub max_joint_speed: f64,
    /// Joint acceleration limit, rad/s^2.
    pub max_joint_accel: f64,
    /// A target further than this from what inverse kinematics reaches is unreachable, metres.
    pub unreachable_m: f64,
    /// Model of a vendor controller's latency: seconds to (nearly) reach a new pose; 0 = responsive.
    pub latency_s: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            control_hz: 100.0,
            // Tuned with `arm-bridge bench`: a 5 cm step overshoots by 0.9-1.3 mm and settles
            // within 1 mm in 0.18-0.29 s; a hand-like path is followed 50 ms late (600 / 60 /
            // 12 rad/s^2 before: 1.1-3.2 mm, 60 ms).
            kp: 1000.0,
            kd: 120.0,
            max_joint_speed: 2.0,
            max_joint_accel: 20.0,
            unreachable_m: 0.01,
            latency_s: 0.0,
        }
    }
}

/// What the controller is doing with its setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Holding the joint command it has.
    Holding,
    /// Following the setpoint.
    Tracking,
    /// The setpoint is beyond the arm's reach: it stays where it got to.
    Unreachable,
}

/// One arm's controller.
#[derive(Debug, Clone)]
pub struct JointController {
    config: ControllerConfig,
    q_cmd: [f64; DOF],
    qd_cmd: [f64; DOF],
    q_goal: [f64; DOF],
    from: Target,
    to: Target,
    t_from: f64,
    duration: f64,
    filtered: Target,
    last_setpoint_t: Option<f64>,
    period: f64,
    motion: Motion,
    tracking_error_m: f64,
}

impl JointController {
    /// A controller holding the arm at joint positions `q`, end effector at `here`.
    pub fn new(config: ControllerConfig, q: [f64; DOF], here: Target) -> Self {
        Self {
            config,
            q_cmd: q,
            qd_cmd: [0.0; DOF],
            q_goal: q,
            from: here,
            to: here,
            t_from: 0.0,
            duration: 0.0,
            filtered: here,
            last_setpoint_t: None,
            period: 1.0 / 30.0,
            motion: Motion::Holding,
            tracking_error_m: 0.0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Holding, tracking or unreachable.
    pub fn motion(&self) -> Motion {
        self.motion
    }

    /// Distance from the end effector to the target (unreachable: what is left), metres.
    pub fn tracking_error_m(&self) -> f64 {
        self.tracking_error_m
    }

    /// The target being tracked now (the interpolation between the last two setpoints).
    pub fn target(&self, now: f64) -> Target {
        let f = if self.duration > 0.0 {
            ((now - self.t_from) / self.duration).clamp(0.0, 1.0)
        } else {
            1.0
        };
        Target {
            position: self.from.position.lerp(&self.to.position, f),
            rotation: self.from.rotation.slerp(&self.to.rotation, f),
        }
    }

    /// Takes a setpoint at controller time `now`.
    pub fn set(&mut self, setpoint: Setpoint, now: f64) {
        match setpoint {
            Setpoint::Hold => {
                let t = self.target(now);
                self.from = t;
                self.to = t;
                self.duration = 0.0;
                self.q_goal = self.q_cmd;
                self.motion = Motion::Holding;
            }
            Setpoint::Track(target) => {
                if let Some(last) = self.last_setpoint_t {
                    let dt = (now - last).clamp(0.005, 0.2);
                    self.period = 0.8 * self.period + 0.2 * dt;
                }
                self.last_setpoint_t = Some(now);
                self.from = self.target(now);
                self.to = target;
                self.t_from = now;
                self.duration = self.period.clamp(0.01, 0.1);
                self.motion = Motion::Tracking;
            }
        }
    }

    /// Sends the arm to joint positions `q` directly (a position servo's goal, no inverse
    /// kinematics), approached within the speed and acceleration limits; a later setpoint
    /// takes over from wherever the arm then is.
    pub fn set_joint_goal(&mut self, q: [f64; DOF], here: Target) {
        self.q_goal = q;
        self.from = here;
        self.to = here;
        self.duration = 0.0;
        self.motion = Motion::Holding;
    }

    /// The joint command of the last period (what a position servo is sent).
    pub fn joint_command(&self) -> [f64; DOF] {
        self.q_cmd
    }

    /// One control period at `now`, end effector at `ee_now`: the interpolated target through
    /// inverse kinematics into a joint goal, approached within the speed and acceleration limits.
    pub fn control(&mut self, kin: &mut dyn Kinematics, ee_now: &nalgebra::Vector3<f64>, now: f64) {
        let dt = 1.0 / self.config.control_hz;
        if self.motion == Motion::Tracking {
            let mut target = self.target(now);
            if self.config.latency_s > 0.0 {
                // first order, 95% in latency_s
                let a = (dt * 3.0 / self.config.latency_s).min(1.0);
                target = Target {
                    position: self.filtered.position.lerp(&target.position, a),
                    rotation: self.filtered.rotation.slerp(&target.rotation, a),
                };
            }
            self.filtered = target;
            let sol = ik::solve(kin, &self.q_goal, &target.position, &target.rotation, 12);
            if sol.position_error_m > self.config.unreachable_m {
                self.motion = Motion::Unreachable;
                self.tracking_error_m = sol.position_error_m;
            } else {
                self.q_goal = sol.q;
            }
        }
        for j in 0..DOF {
            let want = ((self.q_goal[j] - self.q_cmd[j]) / dt)
                .clamp(-self.config.max_joint_speed, self.config.max_joint_speed);
            // Slow down in time to stop at the goal: the fastest speed from which decelerating
            // at the limit, one period at a time, stops on the goal and not past it (the
            // continuous sqrt(2 a d) overshoots by up to a period's travel).
            let a_dt = self.config.max_joint_accel * dt;
            let gap = (self.q_goal[j] - self.q_cmd[j]).abs();
            let stop = a_dt * ((0.25 + 2.0 * gap / (a_dt * dt)).sqrt() - 0.5);
            let want = want.clamp(-stop, stop);
            let dv = (want - self.qd_cmd[j]).clamp(
                -self.config.max_joint_accel * dt,
                self.config.max_joint_accel * dt,
            );
            self.qd_cmd[j] += dv;
            self.q_cmd[j] += self.qd_cmd[j] * dt;
        }
        if self.motion != Motion::Unreachable {
            self.tracking_error_m = (ee_now - self.target(now).position).norm();
        }
    }

    /// Joint torques for a physics step at joint positions `q` and velocities `qd`: PD on the
    /// joint command plus the gravity and Coriolis torques `bias`.
    pub fn torques(&self, q: &[f64; DOF], qd: &[f64; DOF], bias: &[f64; DOF]) -> [f64; DOF] {
        std::array::from_fn(|j| {
            self.config.kp * (self.q_cmd[j] - q[j]) + self.config.kd * (self.qd_cmd[j] - qd[j]) + bias[j]
        })
    }
}
