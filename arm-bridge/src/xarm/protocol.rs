//! UFACTORY's xArm controller protocol, as its SDK (`xarm-python-sdk` 1.18.4,
//! `xarm/core/wrapper/uxbus_cmd_tcp.py`, `xarm/x3/report.py`) speaks it: framing, the registers
//! the bridge uses, the gripper's Modbus-RTU requests inside register 124, and the report
//! frames of ports 30001-30003. Pure bytes in and out, no sockets: the driver
//! ([`super::client`]), the simulated controller ([`super::server`]) and the tests share it.
//!
//! A frame is `[transaction u16 BE][protocol u16 BE][length u16 BE][register u8][payload]`,
//! `length` counting the register byte and the payload. A reply repeats the transaction,
//! protocol and register and puts a state byte before its data. Floats are fp32 little endian;
//! positions are millimetres, angles radians.

use nalgebra::{UnitQuaternion, Vector3};

/// The control port.
pub const CONTROL_PORT: u16 = 502;
/// The normal report port (145-byte frames).
pub const REPORT_NORMAL_PORT: u16 = 30001;
/// The rich report port (587-byte frames; the SDK's default).
pub const REPORT_RICH_PORT: u16 = 30002;
/// The real-time report port (135-byte frames).
pub const REPORT_REAL_PORT: u16 = 30003;

/// The private protocol identifier of command frames.
pub const PROTOCOL_PRIVATE: u16 = 2;
/// The SDK's heartbeat frame (protocol 1); the controller does not answer it.
pub const HEARTBEAT: [u8; 8] = [0, 0, 0, 1, 0, 2, 0, 0];

/// The registers (function codes) the bridge and the simulated controller know.
pub mod reg {
    /// Version string (40 bytes).
    pub const GET_VERSION: u8 = 1;
    /// Robot and control box serial numbers (40 bytes).
    pub const GET_ROBOT_SN: u8 = 2;
    /// Motion enable `[axis, enable]` (axis 8 = all).
    pub const MOTION_EN: u8 = 11;
    /// Set state `[state]` (0 ready to move, 3 pause, 4 stop).
    pub const SET_STATE: u8 = 12;
    /// Get state (1 byte).
    pub const GET_STATE: u8 = 13;
    /// Get the command count (u16).
    pub const GET_CMDNUM: u8 = 14;
    /// Get error and warning codes (2 bytes).
    pub const GET_ERROR: u8 = 15;
    /// Clear the error.
    pub const CLEAN_ERR: u8 = 16;
    /// Clear the warning.
    pub const CLEAN_WAR: u8 = 17;
    /// Set mode `[mode]` (0 position, 1 servo).
    pub const SET_MODE: u8 = 19;
    /// Servo-cartesian target: 9 fp32 (x, y, z mm, roll, pitch, yaw rad, speed, acc, tool flag).
    pub const MOVE_SERVO_CART: u8 = 30;
    /// TCP pose: 6 fp32.
    pub const GET_TCP_POSE: u8 = 41;
    /// Joint positions: 7 fp32.
    pub const GET_JOINT_POS: u8 = 42;
    /// Modbus-RTU to the end-effector bus (the gripper).
    pub const RS485_RTU: u8 = 124;
    /// Write a 16-bit register of the end-effector board.
    pub const TGPIO_W16B: u8 = 127;
    /// Read a 16-bit register of the end-effector board.
    pub const TGPIO_R16B: u8 = 128;
}

/// Bits of a reply's state byte.
pub mod state_bits {
    /// The controller is not ready to move.
    pub const NOT_READY: u8 = 0x10;
    /// The request was invalid.
    pub const INVALID: u8 = 0x08;
    /// The controller has an error.
    pub const ERROR: u8 = 0x40;
    /// The controller has a warning.
    pub const WARNING: u8 = 0x20;
}

/// The controller's states as reports carry them.
pub mod arm_state {
    /// Moving.
    pub const MOVING: u8 = 1;
    /// Ready, not moving.
    pub const READY: u8 = 2;
    /// Paused.
    pub const PAUSED: u8 = 3;
    /// Stopped: commands are refused until state 0 is set again.
    pub const STOPPED: u8 = 4;
}

/// The end-effector bus: its host id inside register 124, the gripper's device id and its
/// registers.
pub mod gripper {
    /// The end-effector RS485 bus.
    pub const HOST_ID: u8 = 9;
    /// The gripper on it.
    pub const DEVICE_ID: u8 = 8;
    /// Enable (1 register).
    pub const ENABLE: u16 = 0x0100;
    /// Mode (1 register).
    pub const MODE: u16 = 0x0101;
    /// Position speed (1 register).
    pub const SPEED: u16 = 0x0303;
    /// Target position (2 registers, i32 BE).
    pub const TARGET_POS: u16 = 0x0700;
    /// Current position (2 registers, i32 BE).
    pub const CURRENT_POS: u16 = 0x0702;
    /// Error code (1 register).
    pub const ERROR: u16 = 0x000F;
    /// Fully open, in the gripper's units (closed is 0).
    pub const OPEN_POS: f64 = 850.0;
    /// The end-effector board's bus baud rate register (read by the SDK before gripper use).
    pub const BAUD_REGISTER: u16 = 0x0A0B;
    /// Index of 2 Mbaud in the SDK's baud table (the gripper's rate).
    pub const BAUD_2M_INDEX: i32 = 11;
}

/// Why bytes are not a valid frame or report.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// The frame's length field does not fit what it carries.
    #[error("bad xArm frame: {0}")]
    Frame(String),
    /// A reply to another request than the one sent.
    #[error("xArm reply to register {got} (transaction {got_tid}), expected register {want} (transaction {want_tid})")]
    Mismatch {
        /// Register of the reply.
        got: u8,
        /// Its transaction.
        got_tid: u16,
        /// Register asked.
        want: u8,
        /// Transaction sent.
        want_tid: u16,
    },
    /// A report frame of an unexpected size or content.
    #[error("bad xArm report: {0}")]
    Report(String),
}

/// One frame on the control socket (request or reply).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Transaction id.
    pub transaction: u16,
    /// Protocol id (2 private; the SDK switches to 3 with newer firmware; 1 heartbeat).
    pub protocol: u16,
    /// Register.
    pub register: u8,
    /// What follows the register (for a reply: the state byte, then data).
    pub payload: Vec<u8>,
}

impl Frame {
    /// The frame's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(7 + self.payload.len());
        out.extend_from_slice(&self.transaction.to_be_bytes());
        out.extend_from_slice(&self.protocol.to_be_bytes());
        out.extend_from_slice(&((self.payload.len() + 1) as u16).to_be_bytes());
        out.push(self.register);
        out.extend_from_slice(&self.payload);
        out
    }
}

/// Splits a byte stream into frames by their length field.
#[derive(Debug, Default)]
pub struct FrameBuffer {
    buf: Vec<u8>,
}

/// The largest frame either side sends (a servo frame is 43 bytes; replies carry at most 40
/// bytes of data).
const MAX_FRAME: usize = 1024;

impl FrameBuffer {
    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next whole frame, if one has arrived.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, ProtocolError> {
        if self.buf.len() < 6 {
            return Ok(None);
        }
        let length = u16::from_be_bytes([self.buf[4], self.buf[5]]) as usize;
        if length == 0 || length + 6 > MAX_FRAME {
            let e = ProtocolError::Frame(format!("length field {length}"));
            self.buf.clear();
            return Err(e);
        }
        if self.buf.len() < 6 + length {
            return Ok(None);
        }
        let frame = Frame {
            transaction: u16::from_be_bytes([self.buf[0], self.buf[1]]),
            protocol: u16::from_be_bytes([self.buf[2], self.buf[3]]),
            register: self.buf[6],
            payload: self.buf[7..6 + length].to_vec(),
        };
        self.buf.drain(..6 + length);
        Ok(Some(frame))
    }
}

/// A reply's state byte and data.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The state byte ([`state_bits`]).
    pub state: u8,
    /// The data after it.
    pub data: Vec<u8>,
}

impl Reply {
    /// Checks that `frame` answers `register` of transaction `transaction`, and splits it.
    pub fn of(frame: &Frame, register: u8, transaction: u16) -> Result<Self, ProtocolError> {
        if frame.register != register || frame.transaction != transaction {
            return Err(ProtocolError::Mismatch {
                got: frame.register,
                got_tid: frame.transaction,
                want: register,
                want_tid: transaction,
            });
        }
        let Some((&state, data)) = frame.payload.split_first() else {
            return Err(ProtocolError::Frame(format!(
                "reply to register {register} has no state byte"
            )));
        };
        Ok(Self {
            state,
            data: data.to_vec(),
        })
    }

    /// The fp32 values of the data.
    pub fn floats(&self) -> Vec<f32> {
        self.data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}

/// Payload of `values` as fp32 little endian.
pub fn fp32_payload(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// A servo-cartesian target as the controller takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoPose {
    /// Position, millimetres, base frame.
    pub xyz_mm: [f32; 3],
    /// Roll, pitch, yaw (fixed axes X, Y, Z), radians.
    pub rpy_rad: [f32; 3],
}

impl ServoPose {
    /// From a pose in metres with a quaternion.
    pub fn from_pose(position: &Vector3<f64>, rotation: &UnitQuaternion<f64>) -> Self {
        let (r, p, y) = rotation.euler_angles();
        Self {
            xyz_mm: [
                (position.x * 1e3) as f32,
                (position.y * 1e3) as f32,
                (position.z * 1e3) as f32,
            ],
            rpy_rad: [r as f32, p as f32, y as f32],
        }
    }

    /// The pose in metres with a quaternion.
    pub fn to_pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let [x, y, z] = self.xyz_mm.map(|v| f64::from(v) * 1e-3);
        let [r, p, w] = self.rpy_rad.map(f64::from);
        (Vector3::new(x, y, z), UnitQuaternion::from_euler_angles(r, p, w))
    }

    /// From the first 6 floats of a pose (x, y, z mm, roll, pitch, yaw rad).
    pub fn from_floats(v: &[f32]) -> Option<Self> {
        (v.len() >= 6 && v[..6].iter().all(|f| f.is_finite())).then(|| Self {
            xyz_mm: [v[0], v[1], v[2]],
            rpy_rad: [v[3], v[4], v[5]],
        })
    }

    /// The six floats.
    pub fn floats(&self) -> [f32; 6] {
        let [x, y, z] = self.xyz_mm;
        let [r, p, w] = self.rpy_rad;
        [x, y, z, r, p, w]
    }
}

/// Request builders: register and payload of each command the bridge sends, the bytes the
/// vendor's SDK sends for the same call.
pub mod request {
    use super::{fp32_payload, gripper, reg, ServoPose};

    /// `motion_enable(True)` for all axes.
    pub fn motion_enable(enable: bool) -> (u8, Vec<u8>) {
        (reg::MOTION_EN, vec![8, u8::from(enable)])
    }
    /// `set_mode(mode)`.
    pub fn set_mode(mode: u8) -> (u8, Vec<u8>) {
        (reg::SET_MODE, vec![mode])
    }
    /// `set_state(state)`.
    pub fn set_state(state: u8) -> (u8, Vec<u8>) {
        (reg::SET_STATE, vec![state])
    }
    /// `clean_error()`.
    pub fn clean_error() -> (u8, Vec<u8>) {
        (reg::CLEAN_ERR, Vec::new())
    }
    /// `clean_warn()`.
    pub fn clean_warn() -> (u8, Vec<u8>) {
        (reg::CLEAN_WAR, Vec::new())
    }
    /// `get_version()`.
    pub fn get_version() -> (u8, Vec<u8>) {
        (reg::GET_VERSION, Vec::new())
    }
    /// `get_err_warn_code()`.
    pub fn get_error() -> (u8, Vec<u8>) {
        (reg::GET_ERROR, Vec::new())
    }
    /// `set_servo_cartesian(pose, speed, mvacc)` in base coordinates.
    pub fn servo_cartesian(pose: &ServoPose, speed: f32, acc: f32) -> (u8, Vec<u8>) {
        let [x, y, z, r, p, w] = pose.floats();
        (
            reg::MOVE_SERVO_CART,
            fp32_payload(&[x, y, z, r, p, w, speed, acc, 0.0]),
        )
    }

    /// Modbus "write multiple registers" to the gripper, wrapped for register 124.
    fn gripper_write(addr: u16, values: &[u8]) -> (u8, Vec<u8>) {
        let count = (values.len() / 2) as u16;
        let mut p = vec![gripper::HOST_ID, gripper::DEVICE_ID, 0x10];
        p.extend_from_slice(&addr.to_be_bytes());
        p.extend_from_slice(&count.to_be_bytes());
        p.push(values.len() as u8);
        p.extend_from_slice(values);
        (reg::RS485_RTU, p)
    }
    /// `set_gripper_enable(enable)`.
    pub fn gripper_enable(enable: bool) -> (u8, Vec<u8>) {
        gripper_write(gripper::ENABLE, &u16::from(enable).to_be_bytes())
    }
    /// `set_gripper_mode(0)`: position mode.
    pub fn gripper_mode(mode: u16) -> (u8, Vec<u8>) {
        gripper_write(gripper::MODE, &mode.to_be_bytes())
    }
    /// `set_gripper_speed(speed)`.
    pub fn gripper_speed(speed: u16) -> (u8, Vec<u8>) {
        gripper_write(gripper::SPEED, &speed.to_be_bytes())
    }
    /// `set_gripper_position(pos)`, 0 closed .. 850 open.
    pub fn gripper_position(pos: i32) -> (u8, Vec<u8>) {
        gripper_write(gripper::TARGET_POS, &pos.to_be_bytes())
    }
}

/// What a report frame says (the fields every port carries, and the error and motor bits of
/// the normal and rich ones).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Report {
    /// Controller state ([`arm_state`]).
    pub state: u8,
    /// Controller mode (0 position, 1 servo).
    pub mode: u8,
    /// Commands in the controller's queue.
    pub cmd_num: u16,
    /// Joint angles, radians.
    pub joints: [f32; 7],
    /// TCP pose: x, y, z mm, roll, pitch, yaw rad.
    pub pose: [f32; 6],
    /// Estimated joint torques.
    pub torques: [f32; 7],
    /// Brake released bits, one per joint (normal and rich reports).
    pub motor_brake: u8,
    /// Motor enabled bits, one per joint (normal and rich reports).
    pub motor_enable: u8,
    /// Controller error code (normal and rich reports).
    pub error_code: u8,
    /// Controller warning code (normal and rich reports).
    pub warn_code: u8,
}

/// Report frame sizes by port.
pub fn report_size(port: u16) -> Option<usize> {
    match port {
        REPORT_NORMAL_PORT => Some(145),
        REPORT_RICH_PORT => Some(587),
        REPORT_REAL_PORT => Some(135),
        _ => None,
    }
}

fn floats_at<const N: usize>(b: &[u8], at: usize) -> [f32; N] {
    std::array::from_fn(|i| {
        let o = at + 4 * i;
        f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
    })
}

fn put_floats(b: &mut [u8], at: usize, v: &[f32]) {
    for (i, f) in v.iter().enumerate() {
        b[at + 4 * i..at + 4 * i + 4].copy_from_slice(&f.to_le_bytes());
    }
}

impl Report {
    /// Parses one report frame (its 4-byte size prefix included). The real-time report has no
    /// error or motor fields: they read 0 and 0xFF.
    pub fn parse(b: &[u8]) -> Result<Self, ProtocolError> {
        if b.len() < 87 {
            return Err(ProtocolError::Report(format!(
                "{} bytes, at least 87 expected",
                b.len()
            )));
        }
        let size = u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize;
        if size != b.len() {
            return Err(ProtocolError::Report(format!(
                "size field {size}, frame of {} bytes",
                b.len()
            )));
        }
        let mut r = Self {
            state: b[4] & 0x0F,
            mode: b[4] >> 4,
            cmd_num: u16::from_be_bytes([b[5], b[6]]),
            joints: floats_at(b, 7),
            pose: floats_at(b, 35),
            torques: floats_at(b, 59),
            motor_brake: 0xFF,
            motor_enable: 0xFF,
            ..Default::default()
        };
        if b.len() >= 145 {
            r.motor_brake = b[87];
            r.motor_enable = b[88];
            r.error_code = b[89];
            r.warn_code = b[90];
        }
        Ok(r)
    }

    /// The frame of this report for `port` (what a controller sends; the fields it does not
    /// model are zero, the collision and teach sensitivities valid, the version set on the
    /// rich port).
    pub fn encode(&self, port: u16) -> Vec<u8> {
        let size = report_size(port).unwrap_or(145);
        let mut b = vec![0u8; size];
        b[..4].copy_from_slice(&(size as u32).to_be_bytes());
        b[4] = (self.state & 0x0F) | (self.mode << 4);
        b[5..7].copy_from_slice(&self.cmd_num.to_be_bytes());
        put_floats(&mut b, 7, &self.joints);
        put_floats(&mut b, 35, &self.pose);
        put_floats(&mut b, 59, &self.torques);
        if size >= 145 {
            b[87] = self.motor_brake;
            b[88] = self.motor_enable;
            b[89] = self.error_code;
            b[90] = self.warn_code;
            b[131] = 3; // collision sensitivity
            b[132] = 3; // teach sensitivity
            put_floats(&mut b, 133, &[0.0, 0.0, -1.0]); // gravity direction
        }
        if size == 587 {
            b[145] = 3; // robot type: xArm7
            b[146] = 7; // axes
            let v = VERSION.as_bytes();
            b[151..151 + v.len().min(30)].copy_from_slice(&v[..v.len().min(30)]);
        }
        b
    }
}

/// The version string the simulated controller gives (`axis,type,robot sn,box sn,version`,
/// the SDK's pattern).
pub const VERSION: &str = "7,3,XI1303SIM0000,AC1303SIM0000,v2.6.0";

/// Splits a report stream into frames by their size prefix.
#[derive(Debug, Default)]
pub struct ReportBuffer {
    buf: Vec<u8>,
}

impl ReportBuffer {
    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next whole report frame, if one has arrived.
    pub fn next_report(&mut self) -> Result<Option<Vec<u8>>, ProtocolError> {
        if self.buf.len() < 4 {
            return Ok(None);
        }
        let size = u32::from_be_bytes([self.buf[0], self.buf[1], self.buf[2], self.buf[3]]) as usize;
        if !(87..=4096).contains(&size) {
            self.buf.clear();
            return Err(ProtocolError::Report(format!("size field {size}")));
        }
        if self.buf.len() < size {
            return Ok(None);
        }
        Ok(Some(self.buf.drain(..size).collect()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_through_a_split_stream() {
        let (r, p) = request::servo_cartesian(
            &ServoPose {
                xyz_mm: [300.0, 0.0, 200.0],
                rpy_rad: [3.0, 0.0, 0.0],
            },
            100.0,
            2000.0,
        );
        let f = Frame {
            transaction: 7,
            protocol: PROTOCOL_PRIVATE,
            register: r,
            payload: p,
        };
        let bytes = f.encode();
        assert_eq!(bytes.len(), 7 + 36);
        let mut buf = FrameBuffer::default();
        buf.push(&bytes[..10]);
        assert_eq!(buf.next_frame().unwrap(), None);
        buf.push(&bytes[10..]);
        buf.push(&bytes);
        assert_eq!(buf.next_frame().unwrap(), Some(f.clone()));
        assert_eq!(buf.next_frame().unwrap(), Some(f));
        assert_eq!(buf.next_frame().unwrap(), None);
    }

    #[test]
    fn a_zero_length_field_is_an_error_not_a_hang() {
        let mut buf = FrameBuffer::default();
        buf.push(&[0, 1, 0, 2, 0, 0, 0]);
        assert!(buf.next_frame().is_err());
    }

    #[test]
    fn reports_round_trip_on_every_port() {
        let r = Report {
            state: 2,
            mode: 1,
            cmd_num: 3,
            joints: [0.1, -0.2, 0.3, 1.0, 0.0, 0.5, -1.0],
            pose: [300.0, 10.0, 200.0, 3.1, 0.0, 0.2],
            torques: [0.0; 7],
            motor_brake: 0xFF,
            motor_enable: 0xFF,
            error_code: 0,
            warn_code: 0,
        };
        for port in [REPORT_NORMAL_PORT, REPORT_RICH_PORT, REPORT_REAL_PORT] {
            let b = r.encode(port);
            assert_eq!(Some(b.len()), report_size(port));
            assert_eq!(Report::parse(&b).unwrap(), r);
        }
    }

    #[test]
    fn the_pose_conversion_uses_fixed_axis_roll_pitch_yaw() {
        let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.1, -0.3);
        let s = ServoPose::from_pose(&Vector3::new(0.3, -0.1, 0.2), &q);
        assert_eq!(s.xyz_mm, [300.0, -100.0, 200.0]);
        let (p, back) = s.to_pose();
        assert!((p - Vector3::new(0.3, -0.1, 0.2)).norm() < 1e-6);
        assert!(back.angle_to(&q) < 1e-6);
    }
}
