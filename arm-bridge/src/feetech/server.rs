//! `arm-bridge serve-so100`: the simulated SO-100 behind six simulated STS3215 servos
//! ([`super::servo`]) on a pseudo-terminal, so Feetech's SDK, LeRobot and the driver can
//! drive the simulation as they would drive the arm. Each servo's encoder follows its joint
//! in the simulation (mounted at an offset of its own, as real horns are); the goals of
//! servos with torque on are the joints' goals. A servo with torque off holds where it is
//! (a real one goes limp).

use super::calibration::{Calibration, MotorCalibration};
use super::joints::JointMap;
use super::protocol::{PacketBuffer, TICKS_PER_TURN};
use super::servo::ServoBus;
use crate::backend::ArmBackend;
use crate::sim::SimArm;
use std::io::{Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The simulated arm's servo ids, in joint order (LeRobot's).
pub const IDS: [u8; 6] = [1, 2, 3, 4, 5, 6];
/// Each servo's encoder reading with its joint at LeRobot's 0 degrees: how its horn happens
/// to be mounted (LeRobot's calibration then writes `reading - 2047` as the homing offset).
pub const MOUNT_TICKS: [u16; 6] = [577, 3452, 3536, 641, 3847, 3394];

/// Why serving failed.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The pseudo-terminal could not be made.
    #[error("cannot create a pseudo-terminal: {0}")]
    Pty(std::io::Error),
    /// The link to it could not be made.
    #[error("cannot link {link} to the pseudo-terminal: {source}")]
    Link {
        /// The link.
        link: String,
        /// Why.
        source: std::io::Error,
    },
    /// The simulation failed.
    #[error(transparent)]
    Backend(#[from] crate::backend::BackendError),
}

/// The simulated arm with its servos.
pub struct SimSo100 {
    /// The simulated arm.
    pub arm: SimArm,
    /// Its servos.
    pub bus: ServoBus,
    map: JointMap,
    /// Where each servo was when its torque went off (it is held there).
    held: [Option<f64>; 6],
}

fn ticks_per_degree() -> f64 {
    f64::from(TICKS_PER_TURN - 1) / 360.0
}

impl SimSo100 {
    /// The servos on `arm` (an SO-100 simulation), encoders where its joints are.
    pub fn new(arm: SimArm) -> Self {
        let map = JointMap::new(&arm.joint_limits(0), &arm.sim.robot.gripper);
        let mut s = Self {
            arm,
            bus: ServoBus::new(&IDS),
            map,
            held: [None; 6],
        };
        s.sync_encoders();
        s
    }

    fn joint_rad(&self, j: usize) -> f64 {
        let q = self.arm.sim.q(0);
        if j < 5 {
            q[j]
        } else {
            let g = self.arm.sim.robot.gripper;
            g.drive_position(self.arm.sim.gripper(0))
        }
    }

    fn encoder_of(&self, j: usize, rad: f64) -> u16 {
        let ticks = f64::from(MOUNT_TICKS[j]) + self.map.to_degrees(j, rad) * ticks_per_degree();
        (ticks.round() as i32).rem_euclid(i32::from(TICKS_PER_TURN)) as u16
    }

    fn rad_of(&self, j: usize, encoder: u16) -> f64 {
        let half = i32::from(TICKS_PER_TURN / 2);
        let from_mount = (i32::from(encoder) - i32::from(MOUNT_TICKS[j]) + half)
            .rem_euclid(i32::from(TICKS_PER_TURN))
            - half;
        self.map.to_model(j, f64::from(from_mount) / ticks_per_degree())
    }

    fn sync_encoders(&mut self) {
        for j in 0..6 {
            let e = self.encoder_of(j, self.joint_rad(j));
            self.bus.servos[j].set_encoder(e, 0);
        }
    }

    /// The calibration `lerobot-calibrate` would write for this arm: the homing offsets of
    /// its horns' mounting, and the model's joint ranges (the jaw's: open to closed).
    pub fn calibration(&self) -> Calibration {
        let limits = self.arm.joint_limits(0);
        let g = self.arm.sim.robot.gripper;
        let motors = std::array::from_fn(|j| {
            let [lo, hi] = if j < 5 {
                limits[j]
            } else {
                [g.closed_pos, g.open_pos]
            };
            let at = |rad: f64| 2047.0 + self.map.to_degrees(j, rad) * ticks_per_degree();
            let (a, b) = (at(lo), at(hi));
            MotorCalibration {
                id: IDS[j],
                drive_mode: 0,
                homing_offset: i32::from(MOUNT_TICKS[j]) - 2047,
                range_min: a.min(b).round().max(0.0) as u16,
                range_max: a.max(b).round().min(4095.0) as u16,
            }
        });
        Calibration { motors }
    }

    /// One control period: the goals of the servos with torque on to the simulated joints,
    /// the physics, the encoders from where the joints went.
    pub fn step(&mut self) -> Result<(), crate::backend::BackendError> {
        let mut goal = [0.0; 6];
        for (j, g) in goal.iter_mut().enumerate() {
            let s = &self.bus.servos[j];
            *g = if s.torque_enabled() {
                self.held[j] = None;
                self.rad_of(j, s.encoder_at(s.goal()))
            } else {
                let here = self.joint_rad(j);
                *self.held[j].get_or_insert(here)
            };
        }
        let closure = self.arm.sim.robot.gripper.closure(goal[5]);
        self.arm.set_joint_goal(0, &goal[..5], closure);
        self.arm.step()?;
        self.sync_encoders();
        Ok(())
    }
}

/// A servo taken off the bus for a while (for tests of a driver: a cable pulled and pushed
/// back).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Silence {
    /// The servo's id.
    pub servo: u8,
    /// From this many seconds after the start...
    pub from_s: f64,
    /// ...until this many.
    pub until_s: f64,
}

/// A pseudo-terminal whose other end is the servos' bus.
struct Pty {
    master: std::fs::File,
    _slave: OwnedFd,
    path: PathBuf,
}

fn open_pty() -> std::io::Result<Pty> {
    use rustix::pty::{grantpt, openpt, ptsname, unlockpt, OpenptFlags};
    let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY)?;
    grantpt(&master)?;
    unlockpt(&master)?;
    let name = ptsname(&master, Vec::new())?;
    let path = PathBuf::from(name.to_string_lossy().into_owned());
    // held open so the bus stays up between clients; raw, as a serial line is
    let slave = rustix::fs::open(
        &path,
        rustix::fs::OFlags::RDWR | rustix::fs::OFlags::NOCTTY,
        rustix::fs::Mode::empty(),
    )?;
    let mut t = rustix::termios::tcgetattr(slave.as_fd())?;
    t.make_raw();
    rustix::termios::tcsetattr(slave.as_fd(), rustix::termios::OptionalActions::Now, &t)?;
    Ok(Pty {
        master: std::fs::File::from(master),
        _slave: slave,
        path,
    })
}

fn lock(s: &Mutex<SimSo100>) -> std::sync::MutexGuard<'_, SimSo100> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

fn serve_bus(mut master: std::fs::File, sim: Arc<Mutex<SimSo100>>) {
    let mut writer = match master.try_clone() {
        Ok(w) => w,
        Err(_) => return,
    };
    let mut packets = PacketBuffer::default();
    let mut bytes = [0u8; 512];
    loop {
        let n = match master.read(&mut bytes) {
            Ok(0) => {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                tracing::error!(error = %e, "serve-so100: the bus failed");
                return;
            }
        };
        packets.push(&bytes[..n]);
        loop {
            match packets.next_packet() {
                Ok(Some(p)) => {
                    let answer = lock(&sim).bus.handle(&p);
                    if !answer.is_empty() && writer.write_all(&answer).is_err() {
                        return;
                    }
                }
                Ok(None) => break,
                // a real servo ignores what it cannot read
                Err(e) => tracing::warn!(error = %e, "serve-so100: packet dropped"),
            }
        }
    }
}

/// Serves while `running()` says so: prints nothing itself, hands the device's path to
/// `ready` (after making `link` point at it), steps the physics at its control rate. Returns
/// the simulation as it ended.
pub fn serve(
    sim: SimSo100,
    link: Option<&Path>,
    silence: Option<Silence>,
    ready: impl FnOnce(&Path),
    mut running: impl FnMut() -> bool,
) -> Result<Arc<Mutex<SimSo100>>, ServeError> {
    let pty = open_pty().map_err(ServeError::Pty)?;
    if let Some(link) = link {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&pty.path, link).map_err(|source| ServeError::Link {
            link: link.display().to_string(),
            source,
        })?;
    }
    let period = Duration::from_secs_f64(sim.arm.period());
    let sim = Arc::new(Mutex::new(sim));
    let master = pty.master.try_clone().map_err(ServeError::Pty)?;
    {
        let sim = sim.clone();
        std::thread::spawn(move || serve_bus(master, sim));
    }
    ready(link.unwrap_or(&pty.path));
    let start = Instant::now();
    let mut ticks = 0u64;
    while running() {
        if let Some(q) = &silence {
            let t = start.elapsed().as_secs_f64();
            let silent = (q.from_s..q.until_s).contains(&t).then_some(q.servo);
            let mut s = lock(&sim);
            if s.bus.silent != silent {
                tracing::warn!(
                    servo = q.servo,
                    silent = silent.is_some(),
                    "serve-so100: servo silenced (test)"
                );
                s.bus.silent = silent;
            }
        }
        lock(&sim).step()?;
        ticks += 1;
        if ticks.is_multiple_of(1000) {
            let c = lock(&sim).bus.counts;
            tracing::info!(
                goal_writes = c.goal_writes,
                sync_reads = c.sync_reads,
                "serve-so100"
            );
        }
        std::thread::sleep((start + period.mul_f64(ticks as f64)).saturating_duration_since(Instant::now()));
    }
    if let Some(link) = link {
        let _ = std::fs::remove_file(link);
    }
    drop(pty);
    Ok(sim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feetech::protocol::reg;
    use crate::joint_controller::ControllerConfig;
    use crate::sim::scene::SceneKind;

    #[test]
    fn the_simulated_arms_calibration_reads_its_joints_as_the_model_has_them() {
        let arm = SimArm::with_robot(
            &crate::robot::SO100,
            SceneKind::Single,
            ControllerConfig::default(),
        )
        .unwrap();
        let sim = SimSo100::new(arm);
        let cal = sim.calibration();
        let cal = Calibration::parse(&cal.to_json(), "generated").unwrap();
        for (j, servo) in sim.bus.servos.iter().enumerate() {
            // the homing offset written as the driver writes it
            let offset = super::super::protocol::encode_sign_magnitude(cal.motors[j].homing_offset, 11);
            let mut bus = ServoBus::new(&[]);
            bus.servos.push(servo.clone());
            for (addr, data) in [
                (reg::LOCK.0, vec![0u8]),
                (reg::HOMING_OFFSET.0, offset.to_le_bytes().to_vec()),
            ] {
                bus.handle(&crate::feetech::protocol::Packet {
                    id: servo.id(),
                    code: crate::feetech::protocol::instruction::WRITE,
                    params: [vec![addr], data].concat(),
                });
            }
            let servo = &bus.servos[0];
            let read = sim.map.to_model(j, cal.degrees(j, servo.position()));
            assert!(
                (read - sim.joint_rad(j)).abs() < 0.003,
                "joint {j}: {read} vs {}",
                sim.joint_rad(j)
            );
        }
    }
}
