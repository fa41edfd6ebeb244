//! The 1 kHz Cartesian pose generator: from targets that arrive 30 times a second to a pose
//! every millisecond whose velocity, acceleration and jerk stay bounded, as the robot demands
//! of an external motion generator (it stops with `cartesian_motion_generator_*_discontinuity`
//! or a `cartesian_reflex` otherwise). Translation and rotation each follow a cascade: a
//! velocity toward the target (the target's own velocity fed forward, plus a gain on the
//! error, capped so the generator can still brake within the acceleration limit), an
//! acceleration toward that velocity, and the acceleration's change per step capped by the
//! jerk limit. No allocation, no I/O: the control loop calls [`PoseGenerator::step`].

use nalgebra::{UnitQuaternion, Vector3};

/// Bounds of one motion (translation in m, rotation in rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Speed, per s.
    pub velocity: f64,
    /// Acceleration, per s².
    pub acceleration: f64,
    /// Jerk, per s³.
    pub jerk: f64,
}

/// The generator's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneratorConfig {
    /// Translation bounds.
    pub translation: Limits,
    /// Rotation bounds.
    pub rotation: Limits,
    /// Error to velocity gain, 1/s.
    pub position_gain: f64,
    /// Velocity error to acceleration gain, 1/s.
    pub velocity_gain: f64,
}

impl Default for GeneratorConfig {
    /// Well inside the FR3's limits for the commanded Cartesian motion (translation 3 m/s,
    /// 9 m/s², 4500 m/s³; rotation 2.5 rad/s, 17 rad/s², 8500 rad/s³).
    fn default() -> Self {
        Self {
            translation: Limits {
                velocity: 0.6,
                acceleration: 3.0,
                jerk: 300.0,
            },
            rotation: Limits {
                velocity: 1.5,
                acceleration: 8.0,
                jerk: 800.0,
            },
            position_gain: 25.0,
            velocity_gain: 60.0,
        }
    }
}

/// One cascade in three dimensions (a position, or a rotation vector's increments).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cascade {
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
}

fn cap(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 {
        v * (max / n)
    } else {
        v
    }
}

impl Cascade {
    fn rest() -> Self {
        Self {
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }

    /// The increment of one step toward `error` away, the target moving at `feed_forward`.
    fn step(
        &mut self,
        error: Vector3<f64>,
        feed_forward: Vector3<f64>,
        lim: &Limits,
        kp: f64,
        kv: f64,
        dt: f64,
    ) -> Vector3<f64> {
        let distance = error.norm();
        // the speed from which the generator still brakes to rest within `distance`: half the
        // acceleration limit (the jerk limit delays the braking)
        let braking = (lim.acceleration * distance).sqrt();
        let wanted = cap(
            feed_forward + error * kp,
            lim.velocity.min(braking + feed_forward.norm()),
        );
        let wanted = cap(wanted, lim.velocity);
        let acceleration = cap((wanted - self.velocity) * kv, lim.acceleration);
        self.acceleration += cap(acceleration - self.acceleration, lim.jerk * dt);
        self.acceleration = cap(self.acceleration, lim.acceleration);
        self.velocity += self.acceleration * dt;
        self.velocity * dt
    }

    fn speed(&self) -> f64 {
        self.velocity.norm()
    }
}

/// The pose the generator commands, moving toward the latest target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseGenerator {
    config: GeneratorConfig,
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    linear: Cascade,
    angular: Cascade,
    target: Option<Target>,
}

/// A target and its velocity (from the previous target), as the control loop last took it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    /// As received.
    received: (Vector3<f64>, UnitQuaternion<f64>),
    /// Moved on at its velocity since it was received.
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    velocity: Vector3<f64>,
    angular_velocity: Vector3<f64>,
}

impl PoseGenerator {
    /// At rest at `position`, `rotation` (where the robot is when the motion starts).
    pub fn new(config: GeneratorConfig, position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Self {
        Self {
            config,
            position,
            rotation,
            linear: Cascade::rest(),
            angular: Cascade::rest(),
            target: None,
        }
    }

    /// A new target, `since_last_s` after the previous one (its velocity is fed forward); a
    /// first target, or one after a long gap, is taken as standing still.
    pub fn set_target(&mut self, position: Vector3<f64>, rotation: UnitQuaternion<f64>, since_last_s: f64) {
        let (velocity, angular_velocity) = match self.target {
            Some(t) if since_last_s > 1e-3 && since_last_s < 0.2 => (
                (position - t.received.0) / since_last_s,
                (rotation * t.received.1.inverse()).scaled_axis() / since_last_s,
            ),
            _ => (Vector3::zeros(), Vector3::zeros()),
        };
        self.target = Some(Target {
            received: (position, rotation),
            position,
            rotation,
            velocity: cap(velocity, self.config.translation.velocity),
            angular_velocity: cap(angular_velocity, self.config.rotation.velocity),
        });
    }

    /// Holds: the target becomes where the generator is, standing still (it brakes within
    /// its limits).
    pub fn hold(&mut self) {
        self.target = None;
    }

    /// One step of `dt` seconds; returns the pose to command.
    pub fn step(&mut self, dt: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let c = self.config;
        let (error, ff, rot_error, rot_ff) = match &mut self.target {
            Some(t) => {
                // the target moves on at its velocity between updates, as the operator's hand does
                t.position += t.velocity * dt;
                t.rotation = UnitQuaternion::from_scaled_axis(t.angular_velocity * dt) * t.rotation;
                (
                    t.position - self.position,
                    t.velocity,
                    (t.rotation * self.rotation.inverse()).scaled_axis(),
                    t.angular_velocity,
                )
            }
            None => (
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            ),
        };
        // with no target, brake: the velocity wanted is zero
        let (kp, kv) = (c.position_gain, c.velocity_gain);
        self.position += self.linear.step(error, ff, &c.translation, kp, kv, dt);
        let turn = self.angular.step(rot_error, rot_ff, &c.rotation, kp, kv, dt);
        self.rotation = UnitQuaternion::from_scaled_axis(turn) * self.rotation;
        (self.position, self.rotation)
    }

    /// Whether the generator stands still (a motion may end).
    pub fn at_rest(&self) -> bool {
        self.linear.speed() < 1e-4
            && self.angular.speed() < 1e-3
            && self.linear.acceleration.norm() < 1e-2
            && self.angular.acceleration.norm() < 1e-1
    }

    /// Where the generator stands.
    pub fn pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (self.position, self.rotation)
    }
}

/// A pose as libfranka's column-major 4x4 matrix.
pub fn to_column_major(position: &Vector3<f64>, rotation: &UnitQuaternion<f64>) -> [f64; 16] {
    let r = rotation.to_rotation_matrix();
    let m = r.matrix();
    let mut out = [0.0; 16];
    for col in 0..3 {
        for row in 0..3 {
            out[col * 4 + row] = m[(row, col)];
        }
    }
    out[12] = position.x;
    out[13] = position.y;
    out[14] = position.z;
    out[15] = 1.0;
    out
}

/// A column-major 4x4 matrix as a pose (its rotation re-orthonormalised).
pub fn from_column_major(m: &[f64; 16]) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let r = nalgebra::Matrix3::new(m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]);
    let rotation = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix(&r));
    (Vector3::new(m[12], m[13], m[14]), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.001;

    /// The largest speed, acceleration and jerk of a path sampled every DT (as the robot
    /// differentiates the commands it gets).
    fn derivatives(path: &[Vector3<f64>]) -> (f64, f64, f64) {
        let v: Vec<_> = path.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
        let a: Vec<_> = v.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
        let j: Vec<_> = a.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
        let max = |x: &[Vector3<f64>]| x.iter().map(|v| v.norm()).fold(0.0, f64::max);
        (max(&v), max(&a), max(&j))
    }

    #[test]
    fn a_step_is_reached_within_the_limits_without_overshoot() {
        let c = GeneratorConfig::default();
        let mut g = PoseGenerator::new(c, Vector3::new(0.3, 0.0, 0.5), UnitQuaternion::identity());
        let goal = Vector3::new(0.35, 0.0, 0.5);
        g.set_target(goal, UnitQuaternion::identity(), 0.0);
        let mut path = vec![g.pose().0];
        let mut overshoot: f64 = 0.0;
        for _ in 0..1500 {
            let (p, _) = g.step(DT);
            overshoot = overshoot.max(p.x - goal.x);
            path.push(p);
        }
        assert!((g.pose().0 - goal).norm() < 1e-4, "{:?}", g.pose().0);
        assert!(overshoot < 5e-4, "overshoot {overshoot}");
        let (v, a, j) = derivatives(&path);
        let t = c.translation;
        assert!(
            v <= t.velocity * 1.001 && a <= t.acceleration * 1.01 && j <= t.jerk * 1.01,
            "{v} {a} {j}"
        );
        assert!(g.at_rest());
    }

    #[test]
    fn targets_at_30_hz_are_followed_smoothly_and_closely() {
        let c = GeneratorConfig::default();
        let start = Vector3::new(0.4, 0.0, 0.4);
        let mut g = PoseGenerator::new(c, start, UnitQuaternion::identity());
        let mut path = vec![start];
        let mut lag_error: f64 = 0.0;
        // a hand moving 5 cm at 0.1 m/s along y, a target every 33 ms
        for k in 0..2000 {
            let t = k as f64 * DT;
            if k % 33 == 0 {
                let y = (0.1 * t).min(0.05);
                g.set_target(
                    start + Vector3::new(0.0, y, 0.0),
                    UnitQuaternion::identity(),
                    0.033,
                );
            }
            let (p, _) = g.step(DT);
            if (0.2..0.45).contains(&t) {
                lag_error = lag_error.max((p.y - 0.1 * t).abs());
            }
            path.push(p);
        }
        let miss = (g.pose().0 - (start + Vector3::new(0.0, 0.05, 0.0))).norm();
        assert!(miss < 2e-4, "{miss} {:?}", g.pose().0);
        // steady following: within what 30 Hz updates leave (a few mm)
        assert!(lag_error < 0.006, "lag {lag_error}");
        let (v, a, j) = derivatives(&path);
        assert!(
            v <= c.translation.velocity
                && a <= c.translation.acceleration * 1.01
                && j <= c.translation.jerk * 1.01,
            "{v} {a} {j}"
        );
    }

    #[test]
    fn a_turn_is_reached_and_hold_brakes_to_rest() {
        let c = GeneratorConfig::default();
        let mut g = PoseGenerator::new(c, Vector3::new(0.4, 0.0, 0.4), UnitQuaternion::identity());
        let goal = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5);
        g.set_target(Vector3::new(0.4, 0.0, 0.4), goal, 0.0);
        for _ in 0..2000 {
            g.step(DT);
        }
        assert!(g.pose().1.angle_to(&goal) < 1e-3);
        g.set_target(Vector3::new(0.6, 0.0, 0.4), goal, 0.0);
        for _ in 0..100 {
            g.step(DT);
        }
        assert!(!g.at_rest());
        g.hold();
        let mut path = vec![g.pose().0];
        for _ in 0..1000 {
            path.push(g.step(DT).0);
        }
        assert!(g.at_rest());
        let (_, a, j) = derivatives(&path);
        assert!(
            a <= c.translation.acceleration * 1.01 && j <= c.translation.jerk * 1.01,
            "{a} {j}"
        );
    }

    #[test]
    fn poses_go_to_libfrankas_layout_and_back() {
        let p = Vector3::new(0.3, -0.1, 0.5);
        let r = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.1, 0.2);
        let m = to_column_major(&p, &r);
        assert_eq!(m[15], 1.0);
        let (p2, r2) = from_column_major(&m);
        assert!((p2 - p).norm() < 1e-12 && r2.angle_to(&r) < 1e-9);
    }
}
