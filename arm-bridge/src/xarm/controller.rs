//! The simulated xArm controller: the MuJoCo arm ([`crate::sim::SimArm`]) behind the
//! controller's request handling. [`SimController::handle`] answers one control-socket frame
//! the way the real controller does for the registers the SDK and the bridge use (version,
//! serial numbers, state, mode, motion enable, errors, servo-cartesian targets, TCP pose,
//! joints, the gripper over register 124); [`SimController::report`] is what the report
//! sockets send. No sockets here ([`super::server`] has them), so tests drive it directly.

use super::protocol::{arm_state, gripper, reg, state_bits, Frame, Report, ServoPose, VERSION};
use crate::backend::ArmBackend;
use crate::gate::{Setpoint, Target};
use crate::sim::SimArm;

/// Warning code the simulated controller raises for a servo target it refuses (the arm is
/// not enabled, not in servo mode, or stopped).
pub const WARN_NOT_READY: u8 = 11;

/// A servo target further than this from the last one is refused, millimetres (the real
/// controller faults on such jumps; the bridge never sends them).
pub const MAX_SERVO_JUMP_MM: f32 = 100.0;

/// Controller error raised by a servo jump beyond [`MAX_SERVO_JUMP_MM`].
pub const ERROR_SERVO_JUMP: u8 = 35;

/// The simulated controller.
pub struct SimController {
    /// The simulated arm.
    pub arm: SimArm,
    mode: u8,
    state: u8,
    enabled: bool,
    error: u8,
    warn: u8,
    /// Gripper target, 0 closed .. 850 open.
    gripper_target: i32,
    gripper_enabled: bool,
    last_servo: Option<ServoPose>,
    servo_frames: u64,
    unknown_registers: Vec<u8>,
}

impl SimController {
    /// A controller as a real one is after power-on: motors off, stopped, position mode.
    pub fn new(arm: SimArm) -> Self {
        Self {
            arm,
            mode: 0,
            state: arm_state::STOPPED,
            enabled: false,
            error: 0,
            warn: 0,
            gripper_target: gripper::OPEN_POS as i32,
            gripper_enabled: false,
            last_servo: None,
            servo_frames: 0,
            unknown_registers: Vec::new(),
        }
    }

    /// Servo-cartesian frames taken so far.
    pub fn servo_frames(&self) -> u64 {
        self.servo_frames
    }

    /// Registers asked for that the simulation does not model (answered with zeros).
    pub fn unknown_registers(&self) -> &[u8] {
        &self.unknown_registers
    }

    fn pose(&self) -> ServoPose {
        let s = self.arm.state(0);
        ServoPose::from_pose(&s.ee.position, &s.ee.rotation)
    }

    fn state_byte(&self) -> u8 {
        let mut b = 0;
        if !self.enabled || self.state == arm_state::STOPPED {
            b |= state_bits::NOT_READY;
        }
        if self.error != 0 {
            b |= state_bits::ERROR;
        }
        if self.warn != 0 {
            b |= state_bits::WARNING;
        }
        b
    }

    fn ready_for_servo(&self) -> bool {
        self.enabled && self.mode == 1 && self.error == 0 && self.state != arm_state::STOPPED
    }

    /// Stops the arm where it is (state 4; a stopped arm takes no target until state 0).
    fn stop(&mut self) {
        self.state = arm_state::STOPPED;
        self.last_servo = None;
        let g = self.gripper_closed();
        self.arm.set(0, Setpoint::Hold, g);
    }

    fn gripper_closed(&self) -> f64 {
        (1.0 - f64::from(self.gripper_target) / gripper::OPEN_POS).clamp(0.0, 1.0)
    }

    /// Answers one request frame; `None` for frames the controller does not answer (the
    /// heartbeat).
    pub fn handle(&mut self, f: &Frame) -> Option<Frame> {
        if f.protocol == 1 {
            return None;
        }
        let mut invalid = false;
        let data: Vec<u8> = match f.register {
            reg::GET_VERSION => fixed_text(VERSION, 40),
            reg::GET_ROBOT_SN => {
                let mut t = b"XI1303SIM0000\0AC1303SIM0000".to_vec();
                t.resize(40, 0);
                t
            }
            reg::MOTION_EN => {
                match f.payload.as_slice() {
                    [_, en] => {
                        self.enabled = *en != 0;
                        if !self.enabled {
                            self.stop();
                        }
                    }
                    _ => invalid = true,
                }
                Vec::new()
            }
            reg::SET_STATE => {
                match f.payload.first() {
                    Some(0) if self.enabled && self.error == 0 => self.state = arm_state::READY,
                    Some(0) => invalid = true,
                    Some(3) => self.state = arm_state::PAUSED,
                    Some(4) => self.stop(),
                    _ => invalid = true,
                }
                Vec::new()
            }
            reg::GET_STATE => vec![self.report_state()],
            reg::GET_CMDNUM => vec![0, 0],
            reg::GET_ERROR => vec![self.error, self.warn],
            reg::CLEAN_ERR => {
                self.error = 0;
                // The real controller disables the motors when it faults: enable again.
                Vec::new()
            }
            reg::CLEAN_WAR => {
                self.warn = 0;
                Vec::new()
            }
            reg::SET_MODE => {
                match f.payload.first() {
                    Some(&m) if m <= 7 => {
                        self.mode = m;
                        // Changing the mode stops the arm; state 0 starts it again.
                        self.stop();
                    }
                    _ => invalid = true,
                }
                Vec::new()
            }
            reg::MOVE_SERVO_CART => {
                self.servo(&f.payload);
                Vec::new()
            }
            reg::GET_TCP_POSE => super::protocol::fp32_payload(&self.pose().floats()),
            reg::GET_JOINT_POS => {
                let j = self.arm.state(0).joints;
                let v: Vec<f32> = (0..7).map(|i| j[i] as f32).collect();
                super::protocol::fp32_payload(&v)
            }
            reg::RS485_RTU => match self.rs485(&f.payload) {
                Some(d) => d,
                None => {
                    invalid = true;
                    Vec::new()
                }
            },
            reg::TGPIO_R16B => {
                // The end-effector board's registers: the bus runs at the gripper's 2 Mbaud.
                let addr = f.payload.get(1..3).map(|a| u16::from_be_bytes([a[0], a[1]]));
                let v = if addr == Some(gripper::BAUD_REGISTER) {
                    gripper::BAUD_2M_INDEX
                } else {
                    0
                };
                v.to_be_bytes().to_vec()
            }
            other => {
                if !self.unknown_registers.contains(&other) {
                    tracing::info!(
                        register = other,
                        "serve-xarm: register not simulated, answered with zeros"
                    );
                    self.unknown_registers.push(other);
                }
                vec![0; 40]
            }
        };
        let mut payload = vec![self.state_byte() | if invalid { state_bits::INVALID } else { 0 }];
        payload.extend_from_slice(&data);
        Some(Frame {
            transaction: f.transaction,
            protocol: f.protocol,
            register: f.register,
            payload,
        })
    }

    fn servo(&mut self, payload: &[u8]) {
        let v: Vec<f32> = payload
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let Some(pose) = ServoPose::from_floats(&v) else {
            self.warn = WARN_NOT_READY;
            return;
        };
        if !self.ready_for_servo() {
            self.warn = WARN_NOT_READY;
            return;
        }
        let from = self.last_servo.unwrap_or_else(|| self.pose());
        let jump = (0..3)
            .map(|i| (pose.xyz_mm[i] - from.xyz_mm[i]).powi(2))
            .sum::<f32>()
            .sqrt();
        if jump > MAX_SERVO_JUMP_MM {
            tracing::warn!(
                jump_mm = jump,
                "serve-xarm: servo target jumps too far: fault, arm stopped"
            );
            self.error = ERROR_SERVO_JUMP;
            self.enabled = false;
            self.stop();
            return;
        }
        self.last_servo = Some(pose);
        self.servo_frames += 1;
        let (position, rotation) = pose.to_pose();
        let g = self.gripper_closed();
        self.arm.set(0, Setpoint::Track(Target { position, rotation }), g);
    }

    /// The gripper's Modbus-RTU requests: `[host][device][function][...]`; returns the
    /// Modbus reply (host id first, as the SDK reads it).
    fn rs485(&mut self, p: &[u8]) -> Option<Vec<u8>> {
        let (&host, rest) = p.split_first()?;
        if host != gripper::HOST_ID || rest.len() < 6 || rest[0] != gripper::DEVICE_ID {
            return None;
        }
        let func = rest[1];
        let addr = u16::from_be_bytes([rest[2], rest[3]]);
        let count = u16::from_be_bytes([rest[4], rest[5]]);
        let mut reply = vec![host, rest[0], func];
        match func {
            0x10 => {
                let values = rest.get(7..7 + 2 * count as usize)?;
                match (addr, values) {
                    (gripper::ENABLE, [_, en]) => self.gripper_enabled = *en != 0,
                    // A disabled gripper ignores its target, as the real one does.
                    (gripper::TARGET_POS, [a, b, c, d]) if self.gripper_enabled => {
                        self.gripper_target =
                            i32::from_be_bytes([*a, *b, *c, *d]).clamp(0, gripper::OPEN_POS as i32);
                        let g = self.gripper_closed();
                        let hold = self.last_servo.map_or(Setpoint::Hold, |s| {
                            let (position, rotation) = s.to_pose();
                            Setpoint::Track(Target { position, rotation })
                        });
                        self.arm.set(0, hold, g);
                    }
                    _ => {}
                }
                reply.extend_from_slice(&rest[2..6]);
            }
            0x03 => {
                let value: Vec<u8> = match addr {
                    gripper::CURRENT_POS => {
                        let pos = ((1.0 - self.arm.state(0).gripper) * gripper::OPEN_POS).round() as i32;
                        pos.to_be_bytes().to_vec()
                    }
                    _ => vec![0; 2 * count as usize],
                };
                reply.push(value.len() as u8);
                reply.extend_from_slice(&value);
            }
            _ => return None,
        }
        Some(reply)
    }

    fn report_state(&self) -> u8 {
        if self.state == arm_state::READY && self.arm.state(0).tracking_error_m > 1e-3 {
            arm_state::MOVING
        } else {
            self.state
        }
    }

    /// One control period of the simulated arm.
    pub fn step(&mut self) -> Result<(), crate::backend::BackendError> {
        self.arm.step()
    }

    /// What the report sockets send now.
    pub fn report(&self) -> Report {
        let s = self.arm.state(0);
        let bits = if self.enabled { 0xFF } else { 0 };
        Report {
            state: self.report_state(),
            mode: self.mode,
            cmd_num: 0,
            joints: std::array::from_fn(|i| s.joints[i] as f32),
            pose: self.pose().floats(),
            torques: [0.0; 7],
            motor_brake: bits,
            motor_enable: bits,
            error_code: self.error,
            warn_code: self.warn,
        }
    }
}

fn fixed_text(s: &str, n: usize) -> Vec<u8> {
    let mut v = s.as_bytes().to_vec();
    v.resize(n, 0);
    v
}
