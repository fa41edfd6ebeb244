//! The SO-100/SO-101 driver: [`ArmBackend`] over the Feetech bus. At start it pings the six
//! servos (each must be an STS3215), writes the LeRobot calibration's homing offsets and
//! position limits and the position-servo settings LeRobot uses, sets each goal to where the
//! servo is and enables torque. Each control period (100 Hz) it sync-reads the positions
//! (every 25th period load, voltage and temperature too), runs the same joint controller as
//! the simulation (interpolated setpoints, inverse kinematics on the arm's model, speed and
//! acceleration limits) and sync-writes its joint command as the goals. A servo that stops
//! answering is named, faults the arm (it holds its goals) and is waited for; torque goes off
//! on exit.

use super::bus::{Bus, BusError, BAUD};
use super::calibration::{Calibration, MOTORS};
use super::joints::JointMap;
use super::protocol::{decode_sign_magnitude, error_names, reg, STS3215_MODEL};
use crate::backend::{ArmBackend, BackendError, BackendState};
use crate::gate::{Setpoint, Target};
use crate::joint_controller::{ControllerConfig, JointController, Motion};
use crate::kinematics::{Kinematics, DOF};
use crate::robot::{Robot, SO100};
use crate::sim::model::{ArmKinematics, Sim};
use crate::sim::scene::SceneKind;
use metrics::stats::Percentiles;
use shared_types::arm::MAX_JOINTS;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The driver's settings.
#[derive(Debug, Clone)]
pub struct So100Config {
    /// The bus's serial device (/dev/ttyACM0, or what `serve-so100` printed).
    pub port: PathBuf,
    /// The arm's LeRobot calibration.
    pub calibration: Calibration,
    /// Control rate, Hz (a goal write and a position read per period).
    pub control_hz: f64,
    /// How long a servo may take to answer.
    pub timeout: Duration,
}

/// Error code in the arm state while servo `id` does not answer: `0x100 + id`.
pub const ERROR_SILENT_SERVO: u16 = 0x100;
/// Warning code while servo `id` reports error bits: `0x200 + id`.
pub const WARNING_SERVO_STATUS: u16 = 0x200;
/// A servo that misses this many reads in a row faults the arm.
const MISSES_TO_FAULT: u32 = 3;
/// Load, voltage and temperature are read every this many periods.
const HEALTH_EVERY: u64 = 25;

fn err(message: impl Into<String>) -> BackendError {
    BackendError {
        backend: "so100",
        message: message.into(),
    }
}

fn bus_err(e: BusError) -> BackendError {
    err(e.to_string())
}

/// Register `r` of servo `id` as a number (words little-endian).
fn read_value(bus: &mut Bus, id: u8, r: reg::Reg) -> Result<u16, BusError> {
    let d = bus.read(id, r)?;
    Ok(match d[..] {
        [lo, hi] => u16::from_le_bytes([lo, hi]),
        [b] => u16::from(b),
        _ => 0,
    })
}

/// A servo's health, as last read.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ServoHealth {
    /// Load, % of stall torque (signed).
    pub load_percent: f64,
    /// Supply, volts.
    pub voltage_v: f64,
    /// Temperature, degrees Celsius.
    pub temperature_c: f64,
}

/// The driver.
pub struct So100 {
    robot: &'static Robot,
    bus: Bus,
    calibration: Calibration,
    map: JointMap,
    ids: [u8; 6],
    kin: Sim,
    controller: JointController,
    period: Duration,
    next_tick: Instant,
    t0: Instant,
    q: [f64; DOF],
    jaw_rad: f64,
    gripper_cmd: f64,
    misses: [u32; 6],
    servo_errors: [u8; 6],
    /// The servos' health, as last read.
    pub health: [ServoHealth; 6],
    state: BackendState,
    ticks: u64,
    pending_capture_ns: Option<u64>,
    latencies_ms: Vec<f64>,
    last_log: Instant,
    ticks_at_last_log: u64,
    torque_on: bool,
}

impl So100 {
    /// Opens the bus, identifies and sets up the servos, and holds the arm where it is.
    pub fn connect(config: So100Config) -> Result<Self, BackendError> {
        let robot = &SO100;
        let mut bus = Bus::open(&config.port, BAUD, config.timeout).map_err(bus_err)?;
        let ids = config.calibration.ids();
        for (j, &id) in ids.iter().enumerate() {
            let model = bus.ping(id).map_err(|e| {
                err(format!(
                    "{} (servo {id}) does not answer: {e}; check the 12 V supply, the cable chain and that `lerobot-setup-motors` gave it id {id}",
                    MOTORS[j]
                ))
            })?;
            if model != STS3215_MODEL {
                return Err(err(format!(
                    "{} (servo {id}) is model {model}, not an STS3215 ({STS3215_MODEL}): is this an SO-100/SO-101 follower?",
                    MOTORS[j]
                )));
            }
        }
        tracing::info!(port = %config.port.display(), ?ids, "so100: six STS3215 servos answer");
        // LeRobot's set-up; a servo already set up so (the bridge restarted while the arm
        // held) keeps its torque: turning it off to write what is already there would drop
        // the arm
        for (j, &id) in ids.iter().enumerate() {
            let m = &config.calibration.motors[j];
            let eeprom = [
                (reg::RETURN_DELAY, 0),
                (
                    reg::HOMING_OFFSET,
                    super::protocol::encode_sign_magnitude(m.homing_offset, 11),
                ),
                (reg::MIN_POSITION_LIMIT, m.range_min),
                (reg::MAX_POSITION_LIMIT, m.range_max),
                (reg::OPERATING_MODE, 0),
                (reg::P_COEFFICIENT, 16),
                (reg::I_COEFFICIENT, 0),
                (reg::D_COEFFICIENT, 32),
                (reg::ACCELERATION, 254),
            ];
            // the jaw as LeRobot limits it: half torque, and a quarter once it grips hard,
            // so it does not burn out holding something
            let jaw: &[(reg::Reg, u16)] = match j {
                5 => &[
                    (reg::MAX_TORQUE_LIMIT, 500),
                    (reg::PROTECTION_CURRENT, 250),
                    (reg::OVERLOAD_TORQUE, 25),
                ],
                _ => &[],
            };
            let setup_err = |e: BusError| err(format!("setting up {} (servo {id}): {e}", MOTORS[j]));
            let mut differs = false;
            for &(r, v) in eeprom.iter().chain(jaw) {
                differs |= read_value(&mut bus, id, r).map_err(setup_err)? != v;
            }
            if !differs {
                continue;
            }
            for (r, v) in [(reg::TORQUE_ENABLE, 0), (reg::LOCK, 0)] {
                bus.write(id, r, v).map_err(setup_err)?;
            }
            for &(r, v) in eeprom.iter().chain(jaw) {
                bus.write(id, r, v).map_err(setup_err)?;
            }
            tracing::info!(
                servo = id,
                motor = MOTORS[j],
                "so100: calibration and servo settings written"
            );
        }
        let kin = Sim::new(robot, SceneKind::Single).map_err(|e| err(e.to_string()))?;
        let map = JointMap::new(&kin.arms[0].range, &robot.gripper);
        let now = Instant::now();
        let zero = Target {
            position: nalgebra::Vector3::zeros(),
            rotation: nalgebra::UnitQuaternion::identity(),
        };
        let control = ControllerConfig {
            control_hz: config.control_hz,
            ..Default::default()
        };
        let mut arm = Self {
            robot,
            bus,
            map,
            ids,
            kin,
            controller: JointController::new(control, [0.0; DOF], zero),
            period: Duration::from_secs_f64(1.0 / config.control_hz),
            next_tick: now,
            t0: now,
            q: [0.0; DOF],
            jaw_rad: 0.0,
            gripper_cmd: 0.0,
            misses: [0; 6],
            servo_errors: [0; 6],
            health: [ServoHealth::default(); 6],
            state: BackendState {
                ee: zero,
                joints: [0.0; MAX_JOINTS],
                joint_count: 6,
                gripper: 0.0,
                unreachable: false,
                tracking_error_m: 0.0,
                error_code: 0,
                warning_code: 0,
            },
            ticks: 0,
            pending_capture_ns: None,
            latencies_ms: Vec::new(),
            last_log: now,
            ticks_at_last_log: 0,
            torque_on: false,
            calibration: config.calibration,
        };
        for (j, &id) in ids.iter().enumerate() {
            let d = arm
                .bus
                .read(id, reg::PRESENT_POSITION)
                .map_err(|e| err(format!("reading {} (servo {id}): {e}", MOTORS[j])))?;
            let ticks = u16::from_le_bytes([d[0], d[1]]);
            let m = &arm.calibration.motors[j];
            if !(m.range_min..=m.range_max).contains(&ticks) {
                tracing::warn!(
                    motor = MOTORS[j],
                    servo = id,
                    ticks,
                    range = format!("{}..{}", m.range_min, m.range_max),
                    "so100: the joint is outside its calibrated range (is the calibration this arm's?): it will be driven back into it"
                );
            }
            arm.take_position(j, ticks);
        }
        let (p, r, _) = ArmKinematics {
            sim: &mut arm.kin,
            arm: 0,
        }
        .forward(&arm.q);
        let here = Target {
            position: p,
            rotation: r,
        };
        arm.controller = JointController::new(control, arm.q, here);
        arm.gripper_cmd = robot.gripper.closure(arm.jaw_rad);
        arm.take_pose();
        // hold where it is, then torque on and the EEPROM locked again
        arm.write_goals(&arm.q.clone(), arm.jaw_rad)?;
        for (j, &id) in ids.iter().enumerate() {
            for (r, v) in [(reg::TORQUE_ENABLE, 1), (reg::LOCK, 1)] {
                arm.bus
                    .write(id, r, v)
                    .map_err(|e| err(format!("enabling {} (servo {id}): {e}", MOTORS[j])))?;
            }
        }
        arm.torque_on = true;
        tracing::info!(
            x = p.x,
            y = p.y,
            z = p.z,
            "so100: torque on, holding where the arm is"
        );
        Ok(arm)
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Takes motor `j`'s position, ticks.
    fn take_position(&mut self, j: usize, ticks: u16) {
        let rad = self.map.to_model(j, self.calibration.degrees(j, ticks));
        if j < 5 {
            self.q[j] = rad;
        } else {
            self.jaw_rad = rad;
        }
    }

    fn read_positions(&mut self) -> Result<(), BackendError> {
        let answers = match self.bus.sync_read(reg::PRESENT_POSITION, &self.ids) {
            Ok(a) => a,
            Err(e) => return Err(bus_err(e)),
        };
        for (j, answer) in answers.into_iter().enumerate() {
            let id = self.ids[j];
            match answer {
                Ok((error, data)) => {
                    if self.misses[j] >= MISSES_TO_FAULT {
                        tracing::info!(servo = id, motor = MOTORS[j], "so100: the servo answers again");
                    }
                    self.misses[j] = 0;
                    if error != self.servo_errors[j] && error != 0 {
                        tracing::warn!(servo = id, motor = MOTORS[j], errors = ?error_names(error), "so100: servo status");
                    }
                    self.servo_errors[j] = error;
                    self.take_position(j, u16::from_le_bytes([data[0], data[1]]));
                }
                Err(e) => {
                    self.misses[j] += 1;
                    if self.misses[j] == MISSES_TO_FAULT {
                        tracing::error!(servo = id, motor = MOTORS[j], error = %e, "so100: the servo stopped answering: the arm holds");
                    }
                }
            }
        }
        self.state.error_code = self
            .misses
            .iter()
            .position(|&m| m >= MISSES_TO_FAULT)
            .map_or(0, |j| ERROR_SILENT_SERVO + u16::from(self.ids[j]));
        self.state.warning_code = self
            .servo_errors
            .iter()
            .position(|&e| e != 0)
            .map_or(0, |j| WARNING_SERVO_STATUS + u16::from(self.ids[j]));
        Ok(())
    }

    fn read_health(&mut self) -> Result<(), BackendError> {
        // load (2), voltage (1), temperature (1): one read of 60..64
        let answers = self
            .bus
            .sync_read((reg::PRESENT_LOAD.0, 4), &self.ids)
            .map_err(bus_err)?;
        for (j, a) in answers.into_iter().enumerate() {
            if let Ok((_, d)) = a {
                let load = decode_sign_magnitude(u16::from_le_bytes([d[0], d[1]]), 10);
                let h = ServoHealth {
                    load_percent: f64::from(load) / 10.0,
                    voltage_v: f64::from(d[2]) / 10.0,
                    temperature_c: f64::from(d[3]),
                };
                if h.temperature_c >= 65.0 && self.health[j].temperature_c < 65.0 {
                    tracing::warn!(
                        motor = MOTORS[j],
                        temperature_c = h.temperature_c,
                        "so100: a servo runs hot (it cuts out at 70 C)"
                    );
                }
                if h.voltage_v < 6.0 && self.health[j].voltage_v >= 6.0 {
                    tracing::warn!(
                        motor = MOTORS[j],
                        voltage_v = h.voltage_v,
                        "so100: low supply voltage"
                    );
                }
                self.health[j] = h;
            }
        }
        Ok(())
    }

    fn write_goals(&mut self, q: &[f64; DOF], jaw_rad: f64) -> Result<(), BackendError> {
        let goals: Vec<(u8, u16)> = (0..6)
            .map(|j| {
                let rad = if j < 5 { q[j] } else { jaw_rad };
                (
                    self.ids[j],
                    self.calibration.ticks(j, self.map.to_degrees(j, rad)),
                )
            })
            .collect();
        self.bus.sync_write(reg::GOAL_POSITION, &goals).map_err(bus_err)?;
        if let Some(c) = self.pending_capture_ns.take() {
            let now = stage_runtime::time::monotonic_ns();
            self.latencies_ms.push(now.saturating_sub(c) as f64 / 1e6);
        }
        Ok(())
    }

    fn take_pose(&mut self) {
        let (p, r, _) = ArmKinematics {
            sim: &mut self.kin,
            arm: 0,
        }
        .forward(&self.q);
        self.state.ee = Target {
            position: p,
            rotation: r,
        };
        let n = self.robot.dof();
        self.state.joints[..n].copy_from_slice(&self.q[..n]);
        self.state.joints[n] = self.jaw_rad;
        self.state.gripper = self.robot.gripper.closure(self.jaw_rad);
    }

    fn log_stats(&mut self) {
        let wall = self.last_log.elapsed().as_secs_f64();
        if wall < 5.0 {
            return;
        }
        let rate = (self.ticks - self.ticks_at_last_log) as f64 / wall;
        let l = std::mem::take(&mut self.latencies_ms);
        let p = Percentiles::of(&l);
        tracing::info!(
            bus_cycles_hz = format!("{rate:.1}"),
            capture_to_goal_p50_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p50)),
            capture_to_goal_p99_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p99)),
            corrupt_packets = self.bus.corrupt,
            "so100"
        );
        self.last_log = Instant::now();
        self.ticks_at_last_log = self.ticks;
    }

    /// Torque off on every servo (the arm goes limp: support it first).
    pub fn torque_off(&mut self) {
        if !self.torque_on {
            return;
        }
        let off: Vec<(u8, u16)> = self.ids.iter().map(|&id| (id, 0)).collect();
        match self.bus.sync_write(reg::TORQUE_ENABLE, &off) {
            Ok(()) => tracing::info!("so100: torque off"),
            Err(e) => tracing::error!(error = %e, "so100: could not turn the torque off"),
        }
        self.torque_on = false;
    }
}

impl Drop for So100 {
    fn drop(&mut self) {
        self.torque_off();
    }
}

impl ArmBackend for So100 {
    fn name(&self) -> &'static str {
        "so100"
    }

    fn arm_count(&self) -> usize {
        1
    }

    fn set(&mut self, _arm: usize, setpoint: Setpoint, gripper: f64) {
        let now = self.time();
        let setpoint = if self.state.error_code != 0 {
            Setpoint::Hold
        } else {
            setpoint
        };
        self.controller.set(setpoint, now);
        self.gripper_cmd = gripper.clamp(0.0, 1.0);
    }

    fn command_captured(&mut self, capture_ns: u64) {
        self.pending_capture_ns = Some(capture_ns);
    }

    fn step(&mut self) -> Result<(), BackendError> {
        // paced by the wall clock: one bus cycle a period
        crate::backend::wait_for_tick(&mut self.next_tick, self.period);
        self.read_positions()?;
        if self.ticks.is_multiple_of(HEALTH_EVERY) {
            self.read_health()?;
        }
        self.take_pose();
        if self.state.error_code != 0 && self.controller.motion() != Motion::Holding {
            self.controller.set(Setpoint::Hold, self.time());
        }
        let now_s = self.time();
        let ee = self.state.ee.position;
        self.controller.control(
            &mut ArmKinematics {
                sim: &mut self.kin,
                arm: 0,
            },
            &ee,
            now_s,
        );
        let q_cmd = self.controller.joint_command();
        let jaw = self.robot.gripper.drive_position(self.gripper_cmd);
        self.write_goals(&q_cmd, jaw)?;
        self.state.unreachable = self.controller.motion() == Motion::Unreachable;
        self.state.tracking_error_m = self.controller.tracking_error_m();
        self.ticks += 1;
        self.log_stats();
        Ok(())
    }

    fn state(&self, _arm: usize) -> BackendState {
        self.state
    }

    fn time(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    fn period(&self) -> f64 {
        self.period.as_secs_f64()
    }

    fn paced(&self) -> bool {
        false
    }
}
