//! The URScript programs `serve-ur` runs, by their meaning (it has no URScript interpreter):
//! ur-rtde's RTDE control script, a mailbox in the controller's registers (input int register
//! 0 the command, the double registers its arguments, output int register 0 the script's
//! answer: 1 ready, 2 done; realtime commands such as servoL answer ready at once), and the
//! bridge's own follower (its registers: [`super::FOLLOWER_REGISTERS`]).

use super::pose::from_ur;
use super::server::UrController;
use crate::backend::ArmBackend;
use crate::gate::Setpoint;
use std::time::{Duration, Instant};

/// ur-rtde's command numbers (its `RobotCommand::Type`) that `serve-ur` runs.
pub mod cmd {
    /// Nothing: the client clears the mailbox.
    pub const NO_CMD: i32 = 0;
    /// moveJ to joint positions.
    pub const MOVEJ: i32 = 1;
    /// moveJ to a pose (inverse kinematics).
    pub const MOVEJ_IK: i32 = 2;
    /// moveL to a pose.
    pub const MOVEL: i32 = 3;
    /// moveL to joint positions (forward kinematics).
    pub const MOVEL_FK: i32 = 4;
    /// servoJ: a joint target now.
    pub const SERVOJ: i32 = 11;
    /// Stop speeding.
    pub const SPEED_STOP: i32 = 15;
    /// Stop servoing.
    pub const SERVO_STOP: i32 = 16;
    /// servoL: a pose target now.
    pub const SERVOL: i32 = 24;
    /// stopL.
    pub const STOPL: i32 = 33;
    /// stopJ.
    pub const STOPJ: i32 = 34;
    /// End the script.
    pub const STOP_SCRIPT: i32 = 255;
}

/// The script's answers in output int register 0.
const READY: i32 = 1;
const DONE: i32 = 2;

/// Which program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgramKind {
    /// ur-rtde's control script (`def rtde_control():`), with its register offset.
    RtdeControl {
        /// 0, or 24 with ur-rtde's upper-range registers.
        offset: usize,
    },
    /// The bridge's follower (`def rgbd_teleop_follow():`).
    Follower,
}

impl ProgramKind {
    /// Which program a script is, if it is one of the two.
    pub fn recognise(text: &str) -> Option<Self> {
        if text.contains("def rgbd_teleop_follow():") {
            return Some(Self::Follower);
        }
        if text.contains("def rtde_control():") {
            let offset = text
                .lines()
                .find_map(|l| l.trim().strip_prefix("global reg_offset_int ="))
                .and_then(|v| v.trim().parse().ok())
                .filter(|&o: &usize| o == 0 || o == 24)
                .unwrap_or(0);
            return Some(Self::RtdeControl { offset });
        }
        None
    }
}

/// A move the script runs until the arm is there.
#[derive(Debug, Clone, Copy)]
struct Move {
    target: crate::gate::Target,
    deadline: Instant,
}

/// A running program.
#[derive(Debug)]
pub struct Program {
    kind: ProgramKind,
    executing: Option<Option<Move>>,
    last_watchdog: (i32, Instant),
    watchdog_tripped: bool,
    warned: Vec<i32>,
}

/// The follower holds the arm when its watchdog register has not changed for this long.
pub const FOLLOWER_WATCHDOG: Duration = Duration::from_millis(100);

impl Program {
    /// Starts `kind` on `c`: ur-rtde's script signals ready.
    pub fn start(kind: ProgramKind, c: &mut UrController) -> Self {
        if let ProgramKind::RtdeControl { offset } = kind {
            c.output_int[offset] = READY;
        }
        Self {
            kind,
            executing: None,
            last_watchdog: (i32::MIN, Instant::now()),
            watchdog_tripped: false,
            warned: Vec::new(),
        }
    }

    /// The program's name (its `def`).
    pub fn name(&self) -> &'static str {
        match self.kind {
            ProgramKind::RtdeControl { .. } => "rtde_control",
            ProgramKind::Follower => "rgbd_teleop_follow",
        }
    }

    /// Reacts to the input registers (a client wrote them); false when the program ends.
    pub fn react(&mut self, c: &mut UrController) -> bool {
        match self.kind {
            ProgramKind::RtdeControl { offset } => self.mailbox(c, offset),
            ProgramKind::Follower => self.follow(c),
        }
    }

    fn mailbox(&mut self, c: &mut UrController, off: usize) -> bool {
        let command = c.input_int[off];
        let args: [f64; 12] = std::array::from_fn(|i| c.input_double[off + i]);
        if self.executing.is_some() {
            // a command runs or is done: the client clears the mailbox before the next
            if command == cmd::NO_CMD && c.output_int[off] == DONE {
                self.executing = None;
                c.output_int[off] = READY;
            }
            return true;
        }
        match command {
            cmd::NO_CMD => c.output_int[off] = READY,
            cmd::STOP_SCRIPT => {
                c.output_int[off] = 0;
                c.arm.set(0, Setpoint::Hold, c.gripper_cmd);
                return false;
            }
            cmd::SERVOL => {
                if let Some(t) = from_ur(&args[..6]) {
                    c.arm.set(0, Setpoint::Track(t), c.gripper_cmd);
                }
                c.output_int[off] = READY;
            }
            cmd::SERVOJ => {
                let g = c.gripper_cmd;
                c.arm.set_joint_goal(0, &args[..6], g);
                c.output_int[off] = READY;
            }
            cmd::MOVEL | cmd::MOVEJ_IK => match from_ur(&args[..6]) {
                Some(target) => {
                    c.arm.set(0, Setpoint::Track(target), c.gripper_cmd);
                    self.executing = Some(Some(Move {
                        target,
                        deadline: Instant::now() + Duration::from_secs(10),
                    }));
                }
                None => {
                    self.executing = Some(None);
                    c.output_int[off] = DONE;
                }
            },
            cmd::SERVO_STOP | cmd::SPEED_STOP | cmd::STOPL | cmd::STOPJ => {
                c.arm.set(0, Setpoint::Hold, c.gripper_cmd);
                self.executing = Some(None);
                c.output_int[off] = DONE;
            }
            other => {
                if !self.warned.contains(&other) {
                    tracing::warn!(
                        command = other,
                        "serve-ur: an ur-rtde command this simulation does not run; answered done"
                    );
                    self.warned.push(other);
                }
                self.executing = Some(None);
                c.output_int[off] = DONE;
            }
        }
        true
    }

    fn follow(&mut self, c: &mut UrController) -> bool {
        let o = super::FOLLOWER_REGISTERS;
        let counter = c.input_int[o];
        if counter != self.last_watchdog.0 {
            self.last_watchdog = (counter, Instant::now());
            if self.watchdog_tripped {
                tracing::info!("serve-ur: the follower's watchdog is fed again");
                self.watchdog_tripped = false;
            }
        }
        match c.input_int[o + 1] {
            super::FOLLOW_TRACK => {
                let p: [f64; 6] = std::array::from_fn(|i| c.input_double[o + i]);
                if let Some(t) = from_ur(&p) {
                    c.arm.set(0, Setpoint::Track(t), c.gripper_cmd);
                }
            }
            super::FOLLOW_STOP => {
                c.arm.set(0, Setpoint::Hold, c.gripper_cmd);
                return false;
            }
            _ => c.arm.set(0, Setpoint::Hold, c.gripper_cmd),
        }
        true
    }

    /// One control period; false when the program ends.
    pub fn tick(&mut self, c: &mut UrController) -> bool {
        match self.kind {
            ProgramKind::RtdeControl { offset } => {
                if let Some(Some(m)) = self.executing {
                    let s = c.arm.state(0);
                    let there = (s.ee.position - m.target.position).norm() < 0.001
                        && s.ee.rotation.angle_to(&m.target.rotation) < 0.01;
                    if there || Instant::now() > m.deadline {
                        if !there {
                            tracing::warn!("serve-ur: a move did not arrive within 10 s; answered done");
                        }
                        self.executing = Some(None);
                        c.output_int[offset] = DONE;
                    }
                }
            }
            ProgramKind::Follower => {
                let o = super::FOLLOWER_REGISTERS;
                if !self.watchdog_tripped && self.last_watchdog.1.elapsed() > FOLLOWER_WATCHDOG {
                    tracing::warn!(
                        "serve-ur: the follower's watchdog expired (the bridge went quiet): holding"
                    );
                    self.watchdog_tripped = true;
                    c.arm.set(0, Setpoint::Hold, c.gripper_cmd);
                }
                c.output_int[o] = i32::from(self.watchdog_tripped);
            }
        }
        true
    }
}
