//! The Franka Control Interface's network protocol as libfranka 0.18 and later speak it (robot
//! server version 10, gripper server version 3; robot system 5.9.0 and later), byte for byte
//! as franky-sim serves it: on TCP (robot 1337, gripper 1338) commands framed by a header
//! (command, id, size with the header; the gripper's command is 16 bits) and answered with a
//! status; on UDP the robot's state every millisecond (message id, then `RobotState`, its
//! arrays float32 since version 10) and the client's command back with the same id
//! (`RobotCommand`, float64). Only bytes here: the client ([`super::client`]) sends them.

/// The robot's command port.
pub const ROBOT_PORT: u16 = 1337;
/// The Franka Hand's command port.
pub const GRIPPER_PORT: u16 = 1338;
/// The robot server version this client speaks.
pub const ROBOT_VERSION: u16 = 10;
/// The gripper server version this client speaks.
pub const GRIPPER_VERSION: u16 = 3;

/// Which libfranka (and robot system) a robot server version goes with, for the message when
/// the robot speaks another.
pub fn version_advice(server: u16) -> String {
    match server {
        10 => "libfranka 0.18 or later, robot system 5.9.0 or later".into(),
        9 => "libfranka 0.15-0.17, robot system 5.7.2-5.8: this bridge speaks version 10; update the robot's system to 5.9.0 or later in Desk".into(),
        v if v < 9 => format!(
            "version {v} is an older FR3 system or a Panda (FER, libfranka 0.9 and earlier): this bridge speaks version 10 only (an FR3 with robot system 5.9.0 or later)"
        ),
        v => format!("version {v} is newer than this bridge knows (it speaks 10): check for a newer rgbd-teleop"),
    }
}

/// The robot's TCP commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Command {
    /// Version and UDP port.
    Connect = 0,
    /// Start a motion (controller and motion generator modes).
    Move = 1,
    /// Stop the running motion.
    StopMove = 2,
    /// Contact and collision thresholds.
    SetCollisionBehavior = 3,
    /// The joint impedance controller's stiffness.
    SetJointImpedance = 4,
    /// The Cartesian impedance controller's stiffness.
    SetCartesianImpedance = 5,
    /// Clear a reflex.
    AutomaticErrorRecovery = 10,
}

/// The gripper's TCP commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum GripperCommand {
    /// Version and UDP port.
    Connect = 0,
    /// Close until an object is held between `width - epsilon_inner` and `width + epsilon_outer`.
    Grasp = 2,
    /// Go to a width.
    Move = 3,
    /// Stop the running command.
    Stop = 4,
}

/// The robot's header: command, id, size (header included).
pub const HEADER_LEN: usize = 12;
/// The gripper's header: command (16 bits), id, size.
pub const GRIPPER_HEADER_LEN: usize = 10;

/// A robot command's bytes: header then payload.
pub fn robot_message(command: Command, id: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&(command as u32).to_le_bytes());
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&((HEADER_LEN + payload.len()) as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// A gripper command's bytes.
pub fn gripper_message(command: GripperCommand, id: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(GRIPPER_HEADER_LEN + payload.len());
    out.extend_from_slice(&(command as u16).to_le_bytes());
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&((GRIPPER_HEADER_LEN + payload.len()) as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn f64s(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Connect's payload: the version spoken and the UDP port the state should go to.
pub fn connect_payload(version: u16, udp_port: u16) -> Vec<u8> {
    let mut p = version.to_le_bytes().to_vec();
    p.extend_from_slice(&udp_port.to_le_bytes());
    p
}

/// The robot server's answer to Connect: its status (0 = success, 1 = incompatible version)
/// and the version it speaks.
pub fn parse_connect_reply(payload: &[u8]) -> Option<(u8, u16)> {
    // status (8 bits, padded to 16 as franky-sim and the robot lay it out), version
    match payload {
        [status, _, lo, hi, ..] => Some((*status, u16::from_le_bytes([*lo, *hi]))),
        _ => None,
    }
}

/// The controller a motion runs under.
pub const CONTROLLER_JOINT_IMPEDANCE: u32 = 0;
/// The Cartesian pose motion generator.
pub const GENERATOR_CARTESIAN_POSITION: u32 = 2;

/// Move's payload: controller and generator modes, the path and goal deviations allowed
/// (translation m, rotation rad, elbow rad; libfranka's defaults).
pub fn move_payload(controller: u32, generator: u32) -> Vec<u8> {
    let mut p = controller.to_le_bytes().to_vec();
    p.extend_from_slice(&generator.to_le_bytes());
    p.extend(f64s(&[10.0, 3.12, 2.0 * std::f64::consts::PI]));
    p.extend(f64s(&[10.0, 3.12, 2.0 * std::f64::consts::PI]));
    p
}

/// SetCollisionBehavior's payload: torque thresholds (lower, upper) while accelerating and
/// nominal, N m per joint, then force thresholds (lower, upper) both ways, N and N m.
pub fn collision_payload(torque: ([f64; 7], [f64; 7]), force: ([f64; 6], [f64; 6])) -> Vec<u8> {
    let mut p = Vec::with_capacity(52 * 8);
    for t in [torque.0, torque.1, torque.0, torque.1] {
        p.extend(f64s(&t));
    }
    for f in [force.0, force.1, force.0, force.1] {
        p.extend(f64s(&f));
    }
    p
}

/// Seven or six stiffness values.
pub fn stiffness_payload(k: &[f64]) -> Vec<u8> {
    f64s(k)
}

/// Statuses of Move.
pub mod move_status {
    /// The motion ended as asked.
    pub const SUCCESS: u8 = 0;
    /// The motion runs.
    pub const MOTION_STARTED: u8 = 1;
    /// Another command stopped it.
    pub const PREEMPTED: u8 = 2;
    /// A reflex stopped it.
    pub const REFLEX_ABORTED: u8 = 8;

    /// A status's name.
    pub fn name(s: u8) -> &'static str {
        match s {
            0 => "success",
            1 => "motion started",
            2 => "preempted",
            3 => "preempted: safety functions activated",
            4 => "rejected: safety functions activated",
            5 => "rejected: not possible now (is the robot in Execution mode with the FCI active in Desk?)",
            6 => "rejected: start at a singular pose",
            7 => "rejected: invalid argument",
            8 => "aborted by a reflex",
            9 => "aborted: emergency stop",
            10 => "aborted: input error",
            _ => "aborted",
        }
    }
}

/// `RobotState.robot_mode`.
pub mod robot_mode {
    /// Idle.
    pub const IDLE: u8 = 1;
    /// A motion runs.
    pub const MOVE: u8 = 2;
    /// Hand guiding.
    pub const GUIDING: u8 = 3;
    /// A reflex stopped the robot.
    pub const REFLEX: u8 = 4;
    /// The user stop is pressed.
    pub const USER_STOPPED: u8 = 5;
    /// Recovering from a reflex.
    pub const AUTOMATIC_ERROR_RECOVERY: u8 = 6;

    /// A mode's name.
    pub fn name(m: u8) -> &'static str {
        match m {
            1 => "idle",
            2 => "move",
            3 => "guiding",
            4 => "reflex",
            5 => "user stopped",
            6 => "automatic error recovery",
            _ => "other",
        }
    }
}

/// libfranka's errors, in the order of `RobotState.errors` (`franka::Errors`).
pub const ERROR_NAMES: [&str; 41] = [
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_j_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
];

/// The names of the errors set in a 41-bit mask (bit i = `ERROR_NAMES[i]`).
pub fn error_names(mask: u64) -> Vec<&'static str> {
    ERROR_NAMES
        .iter()
        .enumerate()
        .filter(|(i, _)| mask & (1 << i) != 0)
        .map(|(_, n)| *n)
        .collect()
}

/// Float32 counts of `RobotState`'s arrays, in order, up to the mode bytes.
const STATE_FLOATS: [(&str, usize); 41] = [
    ("O_T_EE", 16),
    ("O_T_EE_d", 16),
    ("F_T_EE", 16),
    ("EE_T_K", 16),
    ("F_T_NE", 16),
    ("NE_T_EE", 16),
    ("m_ee", 1),
    ("I_ee", 9),
    ("F_x_Cee", 3),
    ("m_load", 1),
    ("I_load", 9),
    ("F_x_Cload", 3),
    ("elbow", 2),
    ("elbow_d", 2),
    ("tau_J", 7),
    ("tau_J_d", 7),
    ("dtau_J", 7),
    ("q", 7),
    ("q_d", 7),
    ("dq", 7),
    ("dq_d", 7),
    ("ddq_d", 7),
    ("joint_contact", 7),
    ("cartesian_contact", 6),
    ("joint_collision", 7),
    ("cartesian_collision", 6),
    ("tau_ext_hat_filtered", 7),
    ("O_F_ext_hat_K", 6),
    ("K_F_ext_hat_K", 6),
    ("O_dP_EE_d", 6),
    ("O_ddP_O", 3),
    ("elbow_c", 2),
    ("delbow_c", 2),
    ("ddelbow_c", 2),
    ("O_T_EE_c", 16),
    ("O_dP_EE_c", 6),
    ("O_ddP_EE_c", 6),
    ("theta", 7),
    ("dtheta", 7),
    ("accelerometer_top", 18),
    ("accelerometer_bottom", 18),
];

const fn float_offset(name: &str) -> usize {
    // the message id (8 bytes), then the float arrays before `name`
    let mut offset = 8;
    let mut i = 0;
    while i < STATE_FLOATS.len() {
        let (n, count) = STATE_FLOATS[i];
        if const_eq(n, name) {
            return offset;
        }
        offset += 4 * count;
        i += 1;
    }
    offset
}

const fn const_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

const O_T_EE: usize = float_offset("O_T_EE");
const O_T_EE_C: usize = float_offset("O_T_EE_c");
const Q: usize = float_offset("q");
const DQ: usize = float_offset("dq");
const TAU_J: usize = float_offset("tau_J");
const O_F_EXT: usize = float_offset("O_F_ext_hat_K");
/// Where the float arrays end: motion generator mode, controller mode, errors[41],
/// reflex_reason[41], robot mode (bytes), control_command_success_rate (float32).
const MODES: usize = float_offset("");
/// A state datagram's length (message id included).
pub const STATE_LEN: usize = MODES + 2 + 41 + 41 + 1 + 4;

/// What the bridge reads of a state datagram (no allocation: the 1 kHz loop decodes into it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    /// The id the command back must carry.
    pub message_id: u64,
    /// The end effector's pose in the base frame, column-major 4x4 (libfranka's layout).
    pub o_t_ee: [f64; 16],
    /// The last commanded pose, column-major.
    pub o_t_ee_c: [f64; 16],
    /// Joint positions, rad.
    pub q: [f64; 7],
    /// Joint velocities, rad/s.
    pub dq: [f64; 7],
    /// Measured joint torques, N m.
    pub tau_j: [f64; 7],
    /// The estimated external wrench on the end effector, base frame (N, N m).
    pub o_f_ext_hat_k: [f64; 6],
    /// `robot_mode` ([`robot_mode`]).
    pub robot_mode: u8,
    /// The motion generator running (0 idle, 3 Cartesian position...).
    pub motion_generator_mode: u8,
    /// Errors set now: bit i = [`ERROR_NAMES`]`[i]`.
    pub errors: u64,
    /// The errors that caused the last reflex.
    pub reflex_reason: u64,
    /// Share of commands that arrived in time over the last 100 ms.
    pub control_command_success_rate: f64,
}

fn f32_at(b: &[u8], at: usize) -> f64 {
    f64::from(f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]))
}

fn floats<const N: usize>(b: &[u8], at: usize) -> [f64; N] {
    let mut out = [0.0; N];
    for (i, v) in out.iter_mut().enumerate() {
        *v = f32_at(b, at + 4 * i);
    }
    out
}

fn mask41(b: &[u8]) -> u64 {
    b.iter()
        .take(41)
        .enumerate()
        .fold(0, |m, (i, &v)| if v != 0 { m | (1 << i) } else { m })
}

impl RobotState {
    /// Decodes a state datagram; `None` when it has not the version-10 length.
    pub fn parse(b: &[u8]) -> Option<Self> {
        if b.len() != STATE_LEN {
            return None;
        }
        let mut id = [0u8; 8];
        id.copy_from_slice(&b[..8]);
        Some(Self {
            message_id: u64::from_le_bytes(id),
            o_t_ee: floats(b, O_T_EE),
            o_t_ee_c: floats(b, O_T_EE_C),
            q: floats(b, Q),
            dq: floats(b, DQ),
            tau_j: floats(b, TAU_J),
            o_f_ext_hat_k: floats(b, O_F_EXT),
            motion_generator_mode: b[MODES],
            errors: mask41(&b[MODES + 2..]),
            reflex_reason: mask41(&b[MODES + 2 + 41..]),
            robot_mode: b[MODES + 2 + 82],
            control_command_success_rate: f32_at(b, MODES + 2 + 83),
        })
    }
}

/// A command datagram's length: message id, q_c[7], dq_c[7], O_T_EE_c[16], O_dP_EE_c[6],
/// elbow_c[2] (float64), valid_elbow, motion_generation_finished, tau_J_d[7] (float64),
/// torque_command_finished.
pub const COMMAND_LEN: usize = 8 + 8 * (7 + 7 + 16 + 6 + 2) + 2 + 8 * 7 + 1;

/// Writes a Cartesian pose command into `out` (no allocation).
pub fn write_pose_command(
    out: &mut [u8; COMMAND_LEN],
    message_id: u64,
    o_t_ee_c: &[f64; 16],
    finished: bool,
) {
    out.fill(0);
    out[..8].copy_from_slice(&message_id.to_le_bytes());
    let at = 8 + 8 * 14;
    for (i, v) in o_t_ee_c.iter().enumerate() {
        out[at + 8 * i..at + 8 * i + 8].copy_from_slice(&v.to_le_bytes());
    }
    let flags = 8 + 8 * 38;
    out[flags] = 0; // valid_elbow: the robot keeps its elbow
    out[flags + 1] = u8::from(finished);
}

/// The Franka Hand's state datagram: message id (32 bits), width, max width (float64),
/// grasping, temperature (16 bits).
pub const GRIPPER_STATE_LEN: usize = 4 + 8 + 8 + 1 + 2;

/// What the bridge reads of the hand's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperState {
    /// Opening, m.
    pub width: f64,
    /// Opening at homing, m.
    pub max_width: f64,
    /// Holds an object.
    pub is_grasping: bool,
}

impl GripperState {
    /// Decodes a state datagram.
    pub fn parse(b: &[u8]) -> Option<Self> {
        if b.len() < GRIPPER_STATE_LEN {
            return None;
        }
        let f = |at: usize| {
            let mut v = [0u8; 8];
            v.copy_from_slice(&b[at..at + 8]);
            f64::from_le_bytes(v)
        };
        Some(Self {
            width: f(4),
            max_width: f(12),
            is_grasping: b[20] != 0,
        })
    }
}

/// Grasp's payload: width, epsilon inner, epsilon outer (m), speed (m/s), force (N).
pub fn grasp_payload(width: f64, epsilon_inner: f64, epsilon_outer: f64, speed: f64, force: f64) -> Vec<u8> {
    f64s(&[width, epsilon_inner, epsilon_outer, speed, force])
}

/// Move's payload: width (m), speed (m/s).
pub fn gripper_move_payload(width: f64, speed: f64) -> Vec<u8> {
    f64s(&[width, speed])
}

/// Statuses of the gripper's commands.
pub fn gripper_status_name(s: u16) -> &'static str {
    match s {
        0 => "success",
        1 => "failed",
        2 => "unsuccessful (nothing grasped)",
        3 => "aborted",
        _ => "unknown",
    }
}

/// Reassembles framed replies from a TCP byte stream: (command, id, payload).
#[derive(Debug, Default)]
pub struct ReplyBuffer {
    bytes: Vec<u8>,
    header_len: usize,
}

impl ReplyBuffer {
    /// A buffer for the robot's replies (32-bit command) or the gripper's (16-bit).
    pub fn new(gripper: bool) -> Self {
        Self {
            bytes: Vec::new(),
            header_len: if gripper { GRIPPER_HEADER_LEN } else { HEADER_LEN },
        }
    }

    /// Takes bytes read from the socket.
    pub fn push(&mut self, b: &[u8]) {
        self.bytes.extend_from_slice(b);
    }

    /// The next whole reply, or `Err` when a header is corrupt (a size below the header's).
    pub fn next_reply(&mut self) -> Result<Option<(u32, u32, Vec<u8>)>, String> {
        let h = self.header_len;
        if self.bytes.len() < h {
            return Ok(None);
        }
        let (command, rest) = if h == GRIPPER_HEADER_LEN {
            (u32::from(u16::from_le_bytes([self.bytes[0], self.bytes[1]])), 2)
        } else {
            (
                u32::from_le_bytes([self.bytes[0], self.bytes[1], self.bytes[2], self.bytes[3]]),
                4,
            )
        };
        let word = |at: usize| {
            u32::from_le_bytes([
                self.bytes[at],
                self.bytes[at + 1],
                self.bytes[at + 2],
                self.bytes[at + 3],
            ])
        };
        let id = word(rest);
        let size = word(rest + 4) as usize;
        if size < h || size > 1 << 24 {
            return Err(format!("a reply's header says {size} bytes"));
        }
        if self.bytes.len() < size {
            return Ok(None);
        }
        let payload = self.bytes[h..size].to_vec();
        self.bytes.drain(..size);
        Ok(Some((command, id, payload)))
    }
}

/// libfranka's `setDefaultBehavior` collision thresholds, raised as its examples do for
/// teleoperation (N m per joint; N, N m Cartesian).
pub const COLLISION_TORQUE: ([f64; 7], [f64; 7]) = (
    [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0],
    [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0],
);
/// Cartesian force thresholds, as [`COLLISION_TORQUE`].
pub const COLLISION_FORCE: ([f64; 6], [f64; 6]) = (
    [20.0, 20.0, 20.0, 25.0, 25.0, 25.0],
    [20.0, 20.0, 20.0, 25.0, 25.0, 25.0],
);
/// libfranka's default joint impedance, N m/rad.
pub const JOINT_STIFFNESS: [f64; 7] = [3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0];
/// libfranka's default Cartesian impedance (N/m, N m/rad).
pub const CARTESIAN_STIFFNESS: [f64; 6] = [3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_is_the_version_10_layout() {
        // franky-sim's FrankaRobotState.pack_state: the id, 320 floats, 85 bytes, a float
        assert_eq!(STATE_LEN, 8 + 4 * 320 + 2 + 82 + 1 + 4);
        assert_eq!(COMMAND_LEN, 371);
        let mut b = vec![0u8; STATE_LEN];
        b[..8].copy_from_slice(&7u64.to_le_bytes());
        b[O_T_EE + 4 * 12..O_T_EE + 4 * 13].copy_from_slice(&0.5f32.to_le_bytes());
        b[Q + 4 * 3..Q + 4 * 4].copy_from_slice(&(-1.5f32).to_le_bytes());
        b[MODES + 2 + 7] = 1; // cartesian_reflex
        b[MODES + 2 + 82] = robot_mode::REFLEX;
        let s = RobotState::parse(&b).unwrap();
        assert_eq!(s.message_id, 7);
        assert_eq!(s.o_t_ee[12], 0.5);
        assert_eq!(s.q[3], -1.5);
        assert_eq!(error_names(s.errors), ["cartesian_reflex"]);
        assert_eq!(s.robot_mode, robot_mode::REFLEX);
        assert!(RobotState::parse(&b[1..]).is_none());
    }

    #[test]
    fn replies_are_reassembled_across_reads() {
        let mut buf = ReplyBuffer::new(false);
        let m = robot_message(Command::Move, 3, &[1]);
        buf.push(&m[..5]);
        assert_eq!(buf.next_reply().unwrap(), None);
        buf.push(&m[5..]);
        buf.push(&robot_message(Command::StopMove, 4, &[0]));
        assert_eq!(buf.next_reply().unwrap(), Some((1, 3, vec![1])));
        assert_eq!(buf.next_reply().unwrap(), Some((2, 4, vec![0])));
        let mut g = ReplyBuffer::new(true);
        g.push(&gripper_message(GripperCommand::Move, 9, &[0, 0]));
        assert_eq!(g.next_reply().unwrap(), Some((3, 9, vec![0, 0])));
        let mut bad = ReplyBuffer::new(false);
        bad.push(&[1, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0]);
        assert!(bad.next_reply().is_err());
    }

    #[test]
    fn a_command_carries_the_pose_column_major_and_the_finish_flag() {
        let mut out = [0u8; COMMAND_LEN];
        let mut pose = [0.0; 16];
        pose[12] = 0.4;
        write_pose_command(&mut out, 42, &pose, true);
        assert_eq!(u64::from_le_bytes(out[..8].try_into().unwrap()), 42);
        let x = f64::from_le_bytes(out[8 + 112 + 96..8 + 112 + 104].try_into().unwrap());
        assert_eq!(x, 0.4);
        assert_eq!(out[8 + 8 * 38 + 1], 1);
    }
}
