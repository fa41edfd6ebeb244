//! The Franka driver: [`ArmBackend`] over the Franka Control Interface. It connects (checking
//! the robot server's version), sets collision thresholds and impedances to libfranka's
//! defaults, starts a motion with the Cartesian pose generator under the joint impedance
//! controller, and runs the 1 kHz loop on its own thread ([`control_loop`]): each state from
//! the robot is answered with the next pose of a [`PoseGenerator`] that moves toward the
//! latest target within velocity, acceleration and jerk limits. The target comes from the
//! bridge's thread through a sequence-locked slot: no lock and no allocation in the loop.
//!
//! Why the Cartesian generator and not a joint impedance loop fed by our IK: the targets are
//! Cartesian, the robot runs its own inverse kinematics and checks at 1 kHz on its own model,
//! and the operator's orientation goes through unchanged; our IK would add a second model of
//! the arm that could disagree with the robot's.
//!
//! A reflex or a robot error holds the arm and is reported by name ([`super::protocol`]'s
//! `ERROR_NAMES`); automatic error recovery runs only after the commands have held for a while
//! (the operator has let go). A lost connection (no state for 100 ms) is reported and retried
//! every second. On exit the generator brakes to rest and the motion ends as libfranka ends
//! one (`motion_generation_finished`). The Franka Hand runs on its own thread ([`super::hand`]).

use super::hand::Hand;
use super::handover::{PeriodStats, Periods, Slot};
use super::motion::{from_column_major, to_column_major, GeneratorConfig, PoseGenerator};
use super::protocol::{
    self as p, error_names, move_status, robot_mode, Command, ReplyBuffer, RobotState, COMMAND_LEN,
    ROBOT_VERSION,
};
use crate::backend::{ArmBackend, BackendError, BackendState};
use crate::gate::{Setpoint, Target};
use metrics::stats::Percentiles;
use nalgebra::{UnitQuaternion, Vector3};
use shared_types::arm::MAX_JOINTS;
use stage_runtime::time::monotonic_ns;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The driver's settings.
#[derive(Debug, Clone)]
pub struct FrankaConfig {
    /// The robot's address (the control box's FCI address, as in Desk).
    pub host: String,
    /// The robot's command port (1337).
    pub robot_port: u16,
    /// The hand's command port (1338).
    pub gripper_port: u16,
    /// The bridge's rate: targets in and state out, Hz (the loop runs at the robot's 1 kHz).
    pub control_hz: f64,
    /// The pose generator's limits and gains.
    pub generator: GeneratorConfig,
    /// How long to wait for a reply or the first state.
    pub timeout: Duration,
    /// After a reflex, recover once the commands have held this long, seconds.
    pub recover_after_hold_s: f64,
    /// Ask for real-time scheduling (SCHED_FIFO 80) for the loop; without it the loop runs
    /// at normal priority and says so.
    pub realtime: bool,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        Self {
            host: "172.16.0.2".into(),
            robot_port: p::ROBOT_PORT,
            gripper_port: p::GRIPPER_PORT,
            control_hz: 100.0,
            generator: GeneratorConfig::default(),
            timeout: Duration::from_secs(2),
            recover_after_hold_s: 3.0,
            realtime: true,
        }
    }
}

/// Error code while the connection to the robot is lost.
pub const ERROR_CONNECTION_LOST: u16 = 0x400;
/// Error code `0x300 + i` while libfranka's error `i` is set (the first one set).
pub const ERROR_ROBOT: u16 = 0x300;
/// Error code while the robot is in a mode no motion runs in (user stop, guiding).
pub const ERROR_NOT_MOVING: u16 = 0x3FF;

fn err(message: impl Into<String>) -> BackendError {
    BackendError {
        backend: "franka",
        message: message.into(),
    }
}

/// The target slot: mode (0 hold, 1 track, 2 finish), x, y, z, w, i, j, k, seconds since the
/// previous target.
type TargetSlot = Slot<9>;
/// The state slot: message id, x, y, z, w, i, j, k, q[7], robot mode, errors, reflex reason,
/// command success rate, commanded x, y, z, the external force's magnitude.
type StateSlot = Slot<23>;

const MODE_HOLD: f64 = 0.0;
const MODE_TRACK: f64 = 1.0;
const MODE_FINISH: f64 = 2.0;

/// What the control loop and the bridge's thread share.
#[derive(Debug)]
struct Shared {
    target: TargetSlot,
    state: StateSlot,
    periods: Periods,
    /// Each cycle's own time: a state in to its command out (1 µs bins).
    costs: Periods,
    /// The loop ended: no state for [`LOST_AFTER`] (or the socket failed).
    lost: AtomicBool,
    /// The loop ended the motion as asked.
    finished: AtomicBool,
    /// The target write the loop took last, and when (CLOCK_MONOTONIC ns).
    taken_write: AtomicU64,
    taken_ns: AtomicU64,
    /// Commands sent.
    commands: AtomicU64,
    /// The loop must end now (recovery, exit).
    quit: AtomicBool,
}

/// The tracking correction: integral gain (1/s), its largest offset (m), the errors it acts on
/// (m) and the external force above which it holds still (N).
const CORRECTION_GAIN: f64 = 1.5;
const CORRECTION_MAX_M: f64 = 0.012;
const CORRECTION_WITHIN_M: f64 = 0.02;
const CORRECTION_FORCE_N: f64 = 5.0;

/// A slow integral of the end effector's steady error toward its target, added to the target:
/// it takes out what the robot's own tracking leaves (franky-sim's arm sags up to 8 mm; a
/// real FR3 with a mis-set load sags too). It acts only near the target and while no
/// external force is felt (a contact is never pushed into), and is bounded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Correction {
    offset: Vector3<f64>,
}

impl Correction {
    /// One period of `dt` s: the error `target - measured` with `force_n` felt.
    pub fn update(&mut self, error: Vector3<f64>, force_n: f64, dt: f64) {
        if error.norm() < CORRECTION_WITHIN_M && force_n < CORRECTION_FORCE_N {
            self.offset += error * (CORRECTION_GAIN * dt);
            let n = self.offset.norm();
            if n > CORRECTION_MAX_M {
                self.offset *= CORRECTION_MAX_M / n;
            }
        } else if force_n >= CORRECTION_FORCE_N {
            // in contact: let go of what was integrated
            self.offset *= (1.0 - 5.0 * dt).max(0.0);
        }
    }

    /// What to add to the target.
    pub fn offset(&self) -> Vector3<f64> {
        self.offset
    }
}

impl Default for Shared {
    fn default() -> Self {
        Self {
            target: TargetSlot::default(),
            state: StateSlot::default(),
            periods: Periods::default(),
            costs: Periods::with_bins_of(1.0),
            lost: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            taken_write: AtomicU64::new(0),
            taken_ns: AtomicU64::new(0),
            commands: AtomicU64::new(0),
            quit: AtomicBool::new(false),
        }
    }
}

/// No state for this long: the connection is lost (the robot itself stops long before, after
/// 20 commands missed; a simulation on a busy machine can pause for a few hundred ms).
const LOST_AFTER: Duration = Duration::from_secs(1);
/// A lost connection is retried this often.
const RECONNECT_EVERY: Duration = Duration::from_secs(1);

/// Asks for SCHED_FIFO at `priority` and locks the process's memory, as libfranka's
/// `RealtimeConfig::kEnforce` does; says why not when the system refuses.
fn make_realtime(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain system calls on this thread with a valid parameter.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(format!(
            "SCHED_FIFO refused ({}): give the user rtprio 99 and memlock unlimited in /etc/security/limits.conf (libfranka's set-up) on a PREEMPT_RT kernel",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// The 1 kHz loop: answers every state with the generator's next pose until the connection
/// is lost or the motion is finished. Nothing here allocates or locks.
fn control_loop(udp: UdpSocket, shared: Arc<Shared>, config: GeneratorConfig, start: RobotState) {
    let mut buf = [0u8; 4096];
    let mut command = [0u8; COMMAND_LEN];
    let (p0, r0) = from_column_major(&start.o_t_ee);
    let mut generator = PoseGenerator::new(config, p0, r0);
    let mut last_arrival: Option<Instant> = None;
    let mut last_id = start.message_id;
    let mut taken = u64::MAX;
    let mut mode = MODE_HOLD;
    let _ = udp.set_read_timeout(Some(LOST_AFTER));
    while !shared.quit.load(Ordering::Acquire) {
        let (n, from) = match udp.recv_from(&mut buf) {
            Ok(r) => r,
            Err(_) => break,
        };
        let now = Instant::now();
        let Some(state) = RobotState::parse(&buf[..n]) else {
            continue;
        };
        if let Some(t) = last_arrival {
            shared.periods.add((now - t).as_nanos() as u64);
        }
        last_arrival = Some(now);
        publish_state(&shared.state, &state, &generator.pose().0);
        if state.robot_mode != robot_mode::MOVE {
            // no motion of ours runs (a reflex, a user stop): follow the robot, command nothing
            let (p, r) = from_column_major(&state.o_t_ee);
            generator = PoseGenerator::new(config, p, r);
            last_id = state.message_id;
            continue;
        }
        let (target, writes) = shared.target.read();
        if writes != taken {
            taken = writes;
            mode = target[0];
            if mode == MODE_TRACK {
                let position = Vector3::new(target[1], target[2], target[3]);
                let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    target[4], target[5], target[6], target[7],
                ));
                generator.set_target(position, rotation, target[8]);
            } else {
                generator.hold();
            }
            shared.taken_write.store(writes, Ordering::Relaxed);
            shared.taken_ns.store(monotonic_ns(), Ordering::Relaxed);
        }
        // the robot's clock: one message id a millisecond (more when states were lost)
        let steps = state.message_id.saturating_sub(last_id).clamp(1, 20);
        last_id = state.message_id;
        let (position, rotation) = generator.step(steps as f64 * 1e-3);
        let finished = mode == MODE_FINISH && generator.at_rest();
        p::write_pose_command(
            &mut command,
            state.message_id,
            &to_column_major(&position, &rotation),
            finished,
        );
        if udp.send_to(&command, from).is_err() {
            break;
        }
        shared.costs.add(now.elapsed().as_nanos() as u64);
        shared.commands.fetch_add(1, Ordering::Relaxed);
        if finished {
            shared.finished.store(true, Ordering::Release);
            return;
        }
    }
    shared.lost.store(true, Ordering::Release);
}

fn publish_state(slot: &StateSlot, s: &RobotState, commanded: &Vector3<f64>) {
    let (position, rotation) = from_column_major(&s.o_t_ee);
    let q = rotation.quaternion();
    let mut v = [0.0; 23];
    v[0] = s.message_id as f64;
    v[1..4].copy_from_slice(position.as_slice());
    v[4..8].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    v[8..15].copy_from_slice(&s.q);
    v[15] = f64::from(s.robot_mode);
    v[16] = s.errors as f64;
    v[17] = s.reflex_reason as f64;
    v[18] = s.control_command_success_rate;
    v[19..22].copy_from_slice(commanded.as_slice());
    v[22] = Vector3::new(s.o_f_ext_hat_k[0], s.o_f_ext_hat_k[1], s.o_f_ext_hat_k[2]).norm();
    slot.write(&v);
}

/// One connection to the robot: its command socket, the loop's thread.
struct Connection {
    tcp: TcpStream,
    replies: mpsc::Receiver<(u32, u32, Vec<u8>)>,
    shared: Arc<Shared>,
    next_id: u32,
    motion_id: u32,
    loop_thread: Option<std::thread::JoinHandle<()>>,
    udp: UdpSocket,
    config: FrankaConfig,
}

fn resolve(host: &str, port: u16) -> Result<SocketAddr, BackendError> {
    crate::backend::resolve("franka", host, port)
}

impl Connection {
    /// Connects, checks the version, sets the robot up and starts the motion.
    fn open(config: &FrankaConfig, shared: Arc<Shared>) -> Result<Self, BackendError> {
        let addr = resolve(&config.host, config.robot_port)?;
        let tcp = TcpStream::connect_timeout(&addr, config.timeout).map_err(|e| {
            err(format!(
                "cannot reach the robot at {addr}: {e} (is the FCI activated in Desk, the robot unlocked and in Execution mode, this machine on the control box's network?)"
            ))
        })?;
        tcp.set_nodelay(true)
            .map_err(|e| err(format!("command socket: {e}")))?;
        let udp =
            UdpSocket::bind(("0.0.0.0", 0)).map_err(|e| err(format!("cannot open a UDP socket: {e}")))?;
        let udp_port = udp.local_addr().map_err(|e| err(e.to_string()))?.port();
        let (tx, replies) = mpsc::channel();
        let mut reader = tcp.try_clone().map_err(|e| err(e.to_string()))?;
        std::thread::Builder::new()
            .name("franka-replies".into())
            .spawn(move || {
                let mut buf = ReplyBuffer::new(false);
                let mut bytes = [0u8; 4096];
                loop {
                    let n = match reader.read(&mut bytes) {
                        Ok(0) | Err(_) => return,
                        Ok(n) => n,
                    };
                    buf.push(&bytes[..n]);
                    loop {
                        match buf.next_reply() {
                            Ok(Some(r)) => {
                                if tx.send(r).is_err() {
                                    return;
                                }
                            }
                            Ok(None) => break,
                            Err(e) => {
                                tracing::error!(error = %e, "franka: the command connection is corrupt");
                                return;
                            }
                        }
                    }
                }
            })
            .map_err(|e| err(e.to_string()))?;
        let mut c = Self {
            tcp,
            replies,
            shared,
            next_id: 1,
            motion_id: 0,
            loop_thread: None,
            udp,
            config: config.clone(),
        };
        let reply = c.call(Command::Connect, &p::connect_payload(ROBOT_VERSION, udp_port))?;
        let (status, version) = p::parse_connect_reply(&reply)
            .ok_or_else(|| err(format!("the robot's Connect reply is {} bytes", reply.len())))?;
        if status != 0 || version != ROBOT_VERSION {
            return Err(err(format!(
                "the robot speaks server version {version} (status {status}): {}",
                p::version_advice(version)
            )));
        }
        tracing::info!(version, "franka: connected ({})", p::version_advice(version));
        c.expect_success(
            Command::SetCollisionBehavior,
            &p::collision_payload(p::COLLISION_TORQUE, p::COLLISION_FORCE),
        )?;
        c.expect_success(
            Command::SetJointImpedance,
            &p::stiffness_payload(&p::JOINT_STIFFNESS),
        )?;
        c.expect_success(
            Command::SetCartesianImpedance,
            &p::stiffness_payload(&p::CARTESIAN_STIFFNESS),
        )?;
        c.start_motion()?;
        Ok(c)
    }

    /// The newest state the robot sent (older ones that queued up are skipped).
    fn latest_state(&self) -> Result<RobotState, BackendError> {
        self.udp
            .set_read_timeout(Some(self.config.timeout))
            .map_err(|e| err(e.to_string()))?;
        let mut buf = [0u8; 4096];
        let mut latest = None;
        let deadline = Instant::now() + self.config.timeout;
        loop {
            match self.udp.recv_from(&mut buf) {
                Ok((n, _)) => {
                    if let Some(s) = RobotState::parse(&buf[..n]) {
                        latest = Some(s);
                    } else {
                        return Err(err(format!(
                            "the robot's state is {n} bytes, version 10's is {} (another robot system version?)",
                            p::STATE_LEN
                        )));
                    }
                    // drain what queued, then take the newest
                    self.udp.set_nonblocking(true).map_err(|e| err(e.to_string()))?;
                }
                Err(_) if latest.is_some() => break,
                Err(_) if Instant::now() >= deadline => {
                    return Err(err(
                        "the robot sends no state over UDP (a firewall between here and the control box?)",
                    ))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        self.udp.set_nonblocking(false).map_err(|e| err(e.to_string()))?;
        latest.ok_or_else(|| err("no state"))
    }

    /// Starts the Cartesian pose motion and its loop, from where the robot is.
    fn start_motion(&mut self) -> Result<(), BackendError> {
        let state = self.latest_state()?;
        if state.robot_mode == robot_mode::REFLEX || state.errors != 0 {
            return Err(err(format!(
                "the robot is in {} with {}: recover it in Desk or let the bridge recover after holding",
                robot_mode::name(state.robot_mode),
                error_names(state.errors).join(", ")
            )));
        }
        publish_state(&self.shared.state, &state, &from_column_major(&state.o_t_ee).0);
        let id = self.send(
            Command::Move,
            &p::move_payload(p::CONTROLLER_JOINT_IMPEDANCE, p::GENERATOR_CARTESIAN_POSITION),
        )?;
        let reply = self.wait_reply(id)?;
        match reply.first() {
            Some(&move_status::MOTION_STARTED) => {}
            Some(&s) => {
                return Err(err(format!(
                    "the robot refused the motion: {}",
                    move_status::name(s)
                )))
            }
            None => return Err(err("an empty reply to Move")),
        }
        self.motion_id = id;
        self.shared.lost.store(false, Ordering::Release);
        self.shared.finished.store(false, Ordering::Release);
        let udp = self.udp.try_clone().map_err(|e| err(e.to_string()))?;
        let shared = self.shared.clone();
        let generator = self.config.generator;
        let realtime = self.config.realtime;
        self.loop_thread = Some(
            std::thread::Builder::new()
                .name("franka-1khz".into())
                .spawn(move || {
                    if realtime {
                        match make_realtime(80) {
                            Ok(()) => tracing::info!("franka: the 1 kHz loop runs SCHED_FIFO 80"),
                            Err(e) => tracing::warn!("franka: the 1 kHz loop is not real-time: {e}"),
                        }
                    }
                    control_loop(udp, shared, generator, state)
                })
                .map_err(|e| err(e.to_string()))?,
        );
        tracing::info!("franka: Cartesian pose motion started (joint impedance controller)");
        Ok(())
    }

    fn send(&mut self, command: Command, payload: &[u8]) -> Result<u32, BackendError> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        self.tcp
            .write_all(&p::robot_message(command, id, payload))
            .map_err(|e| err(format!("cannot send {command:?}: {e}")))?;
        Ok(id)
    }

    /// Waits for the reply to command `id`; a Move's end that arrives meanwhile is noted.
    fn wait_reply(&mut self, id: u32) -> Result<Vec<u8>, BackendError> {
        let deadline = Instant::now() + self.config.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.replies.recv_timeout(left) {
                Ok((_, rid, payload)) if rid == id => return Ok(payload),
                Ok((cmd, rid, payload)) => note_reply(cmd, rid, &payload),
                Err(_) => {
                    return Err(err(format!(
                        "no reply from the robot within {:?}",
                        self.config.timeout
                    )))
                }
            }
        }
    }

    fn call(&mut self, command: Command, payload: &[u8]) -> Result<Vec<u8>, BackendError> {
        let id = self.send(command, payload)?;
        self.wait_reply(id)
    }

    fn expect_success(&mut self, command: Command, payload: &[u8]) -> Result<(), BackendError> {
        match self.call(command, payload)?.first() {
            Some(0) => Ok(()),
            Some(s) => Err(err(format!("the robot refused {command:?} (status {s})"))),
            None => Err(err(format!("an empty reply to {command:?}"))),
        }
    }

    /// Replies that arrived while nothing waited (a motion's end).
    fn poll_replies(&mut self) {
        while let Ok((cmd, id, payload)) = self.replies.try_recv() {
            note_reply(cmd, id, &payload);
        }
    }

    /// After a reflex: automatic error recovery, then a new motion from where the robot is.
    fn recover(&mut self) -> Result<(), BackendError> {
        self.end_loop();
        self.expect_success(Command::AutomaticErrorRecovery, &[])?;
        tracing::warn!("franka: automatic error recovery done; starting a new motion");
        self.start_motion()
    }

    /// Brakes to rest and ends the motion, as libfranka ends one.
    fn finish(&mut self) {
        if let Some(t) = self.loop_thread.take() {
            self.shared
                .target
                .write(&[MODE_FINISH, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
            let deadline = Instant::now() + Duration::from_secs(3);
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if self.shared.finished.load(Ordering::Acquire) {
                let _ = self.wait_reply(self.motion_id).map(|r| {
                    if let Some(&s) = r.first() {
                        tracing::info!("franka: motion ended ({})", move_status::name(s));
                    }
                });
            } else {
                tracing::warn!("franka: the motion did not end at rest; stopping it");
                let _ = self.send(Command::StopMove, &[]);
            }
            self.shared.quit.store(true, Ordering::Release);
            let _ = t.join();
            self.shared.quit.store(false, Ordering::Release);
        }
        let _ = self.tcp.shutdown(std::net::Shutdown::Both);
    }

    /// Ends the loop where it is (it follows the robot while no motion runs).
    fn end_loop(&mut self) {
        if let Some(t) = self.loop_thread.take() {
            self.shared.quit.store(true, Ordering::Release);
            let _ = t.join();
            self.shared.quit.store(false, Ordering::Release);
        }
    }
}

/// The arm state's error code and fault text for the robot's mode and error bits.
pub fn fault_of(mode: u8, errors: u64, reflex_reason: u64) -> (u16, String) {
    let all = errors | reflex_reason;
    if all != 0 || mode == robot_mode::REFLEX {
        let first = (0..41).find(|i| all & (1 << i) != 0).unwrap_or(0) as u16;
        let names = error_names(all);
        let names = if names.is_empty() {
            "no error named".to_owned()
        } else {
            names.join(", ")
        };
        (
            ERROR_ROBOT + first,
            format!("{}: {names}", robot_mode::name(mode)),
        )
    } else if mode != robot_mode::MOVE && mode != robot_mode::IDLE {
        (
            ERROR_NOT_MOVING,
            format!("the robot is in {} mode", robot_mode::name(mode)),
        )
    } else {
        (0, String::new())
    }
}

fn note_reply(command: u32, id: u32, payload: &[u8]) {
    if command == Command::Move as u32 {
        let s = payload.first().copied().unwrap_or(u8::MAX);
        if s == move_status::SUCCESS {
            tracing::info!(id, "franka: motion ended");
        } else {
            tracing::error!(id, status = move_status::name(s), "franka: the motion ended");
        }
    }
}

/// The driver.
pub struct Franka {
    config: FrankaConfig,
    shared: Arc<Shared>,
    connection: Option<Connection>,
    hand: Hand,
    state: BackendState,
    fault: String,
    correction: Correction,
    force_n: f64,
    setpoint: Setpoint,
    last_set: Option<Instant>,
    holding_since: Option<Instant>,
    period: Duration,
    next_tick: Instant,
    t0: Instant,
    last_reconnect: Instant,
    captures: Vec<(u64, u64)>,
    latencies_ms: Vec<f64>,
    last_log: Instant,
    commands_at_last_log: u64,
}

impl Franka {
    /// Connects to the robot and its hand, and holds the arm where it is.
    pub fn connect(config: FrankaConfig) -> Result<Self, BackendError> {
        let shared = Arc::new(Shared::default());
        let connection = Connection::open(&config, shared.clone())?;
        let hand = Hand::start(&config.host, config.gripper_port, config.timeout);
        let now = Instant::now();
        let mut f = Self {
            period: Duration::from_secs_f64(1.0 / config.control_hz),
            config,
            shared,
            connection: Some(connection),
            hand,
            state: BackendState {
                ee: Target {
                    position: Vector3::zeros(),
                    rotation: UnitQuaternion::identity(),
                },
                joints: [0.0; MAX_JOINTS],
                joint_count: 7,
                gripper: 0.0,
                unreachable: false,
                tracking_error_m: 0.0,
                error_code: 0,
                warning_code: 0,
            },
            fault: String::new(),
            correction: Correction::default(),
            force_n: 0.0,
            setpoint: Setpoint::Hold,
            last_set: None,
            holding_since: Some(now),
            next_tick: now,
            t0: now,
            last_reconnect: now,
            captures: Vec::with_capacity(64),
            latencies_ms: Vec::with_capacity(1024),
            last_log: now,
            commands_at_last_log: 0,
        };
        f.take_state();
        Ok(f)
    }

    /// The 1 kHz loop's periods so far.
    pub fn periods(&self) -> PeriodStats {
        self.shared.periods.stats()
    }

    /// The 1 kHz loop's own cost per cycle (a state in, its command out) so far.
    pub fn cycle_costs(&self) -> PeriodStats {
        self.shared.costs.stats()
    }

    /// Commands the loop has sent.
    pub fn commands_sent(&self) -> u64 {
        self.shared.commands.load(Ordering::Relaxed)
    }

    fn take_state(&mut self) {
        let (v, _) = self.shared.state.read();
        self.state.ee = Target {
            position: Vector3::new(v[1], v[2], v[3]),
            rotation: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[4], v[5], v[6], v[7])),
        };
        self.state.joints[..7].copy_from_slice(&v[8..15]);
        let width = self.hand.width();
        self.state.joints[7] = width / 2.0;
        self.state.gripper = self.hand.closure();
        self.state.tracking_error_m = match self.setpoint {
            Setpoint::Track(t) => (t.position - self.state.ee.position).norm(),
            Setpoint::Hold => 0.0,
        };
        self.force_n = v[22];
        let mode = v[15] as u8;
        let errors = v[16] as u64;
        let reflex = v[17] as u64;
        let (code, fault) = match self.connection {
            None => (ERROR_CONNECTION_LOST, self.fault.clone()),
            Some(_) => fault_of(mode, errors, reflex),
        };
        if code != self.state.error_code {
            if code == 0 {
                tracing::info!("franka: the arm moves again");
            } else {
                tracing::error!(code = format!("0x{code:03x}"), "franka: {fault}; holding");
            }
        }
        self.state.error_code = code;
        self.fault = fault;
    }

    fn write_target(&mut self) {
        let since = self.last_set.map_or(0.0, |t| t.elapsed().as_secs_f64());
        self.last_set = Some(Instant::now());
        let v = match self.setpoint {
            Setpoint::Track(t) if self.state.error_code == 0 => {
                let q = t.rotation.quaternion();
                let p = t.position + self.correction.offset();
                [MODE_TRACK, p.x, p.y, p.z, q.w, q.i, q.j, q.k, since]
            }
            _ => [MODE_HOLD, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, since],
        };
        self.shared.target.write(&v);
    }

    fn reconnect(&mut self) {
        if self.last_reconnect.elapsed() < RECONNECT_EVERY {
            return;
        }
        self.last_reconnect = Instant::now();
        match Connection::open(&self.config, self.shared.clone()) {
            Ok(c) => {
                tracing::warn!(host = %self.config.host, "franka: reconnected; holding until the next target");
                self.connection = Some(c);
                self.correction = Correction::default();
                self.setpoint = Setpoint::Hold;
                self.last_set = None;
                self.write_target();
            }
            Err(e) => tracing::debug!(error = %e, "franka: still no robot"),
        }
    }

    fn measure_latency(&mut self) {
        let taken = self.shared.taken_write.load(Ordering::Relaxed);
        let at = self.shared.taken_ns.load(Ordering::Relaxed);
        while let Some(&(write, capture)) = self.captures.first() {
            if write > taken {
                break;
            }
            if write == taken && capture > 0 && at > capture {
                self.latencies_ms.push((at - capture) as f64 / 1e6);
            }
            self.captures.remove(0);
        }
    }

    fn log_stats(&mut self) {
        let wall = self.last_log.elapsed().as_secs_f64();
        if wall < 5.0 {
            return;
        }
        let commands = self.commands_sent();
        let rate = (commands - self.commands_at_last_log) as f64 / wall;
        let l = std::mem::take(&mut self.latencies_ms);
        let lat = Percentiles::of(&l);
        let periods = self.periods();
        tracing::info!(
            commands_hz = format!("{rate:.0}"),
            period_p50_ms = format!("{:.3}", periods.p50_ms),
            period_p99_ms = format!("{:.3}", periods.p99_ms),
            period_max_ms = format!("{:.3}", periods.max_ms),
            cycle_cost_p99_ms = format!("{:.3}", self.cycle_costs().p99_ms),
            cycle_cost_max_ms = format!("{:.3}", self.cycle_costs().max_ms),
            capture_to_motion_command_p50_ms = format!("{:.1}", lat.map_or(f64::NAN, |p| p.p50)),
            capture_to_motion_command_p99_ms = format!("{:.1}", lat.map_or(f64::NAN, |p| p.p99)),
            "franka"
        );
        self.last_log = Instant::now();
        self.commands_at_last_log = commands;
    }
}

impl Drop for Franka {
    fn drop(&mut self) {
        if let Some(mut c) = self.connection.take() {
            c.finish();
        }
        self.hand.stop();
        let (s, c) = (self.periods(), self.cycle_costs());
        tracing::info!(
            periods = s.count,
            p50_ms = format!("{:.3}", s.p50_ms),
            p99_ms = format!("{:.3}", s.p99_ms),
            max_ms = format!("{:.3}", s.max_ms),
            cycle_cost_p50_ms = format!("{:.4}", c.p50_ms),
            cycle_cost_p99_ms = format!("{:.4}", c.p99_ms),
            cycle_cost_max_ms = format!("{:.4}", c.max_ms),
            "franka: the 1 kHz loop's periods (the robot's pace) and its own cost per cycle"
        );
    }
}

impl ArmBackend for Franka {
    fn name(&self) -> &'static str {
        "franka"
    }

    fn arm_count(&self) -> usize {
        1
    }

    fn set(&mut self, _arm: usize, setpoint: Setpoint, gripper: f64) {
        self.setpoint = setpoint;
        match setpoint {
            Setpoint::Hold => {
                self.holding_since.get_or_insert_with(Instant::now);
            }
            Setpoint::Track(_) => self.holding_since = None,
        }
        self.write_target();
        self.hand.set(gripper);
    }

    fn command_captured(&mut self, capture_ns: u64) {
        // the write the next set() makes carries this capture
        let (_, writes) = self.shared.target.read();
        if self.captures.len() < 64 {
            self.captures.push((writes + 1, capture_ns));
        }
    }

    fn step(&mut self) -> Result<(), BackendError> {
        crate::backend::wait_for_tick(&mut self.next_tick, self.period);
        if let Some(c) = &mut self.connection {
            c.poll_replies();
            if c.shared.lost.load(Ordering::Acquire) {
                self.fault = format!(
                    "the connection to the robot at {} is lost (no state for {} ms); retrying every {} s",
                    self.config.host,
                    LOST_AFTER.as_millis(),
                    RECONNECT_EVERY.as_secs()
                );
                if let Some(mut c) = self.connection.take() {
                    c.end_loop();
                    let _ = c.tcp.shutdown(std::net::Shutdown::Both);
                }
                self.last_reconnect = Instant::now();
            }
        } else {
            self.reconnect();
        }
        self.take_state();
        if let (Setpoint::Track(t), 0) = (self.setpoint, self.state.error_code) {
            let error = t.position - self.state.ee.position;
            self.correction
                .update(error, self.force_n, self.period.as_secs_f64());
        }
        // after a reflex: recover once the operator has let the arm hold a while
        if self.state.error_code >= ERROR_ROBOT && self.state.error_code < ERROR_NOT_MOVING {
            let held = self
                .holding_since
                .is_some_and(|t| t.elapsed().as_secs_f64() >= self.config.recover_after_hold_s);
            if held && self.last_reconnect.elapsed() >= RECONNECT_EVERY {
                self.last_reconnect = Instant::now();
                if let Some(c) = &mut self.connection {
                    if let Err(e) = c.recover() {
                        tracing::error!(error = %e, "franka: recovery failed");
                    }
                }
            }
        }
        self.measure_latency();
        self.log_stats();
        Ok(())
    }

    fn state(&self, _arm: usize) -> BackendState {
        self.state
    }

    fn fault(&self, _arm: usize) -> String {
        self.fault.clone()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reflex_is_reported_by_its_errors_names() {
        // cartesian_reflex (7) and joint_velocity_violation (3)
        let (code, text) = fault_of(robot_mode::REFLEX, 0, (1 << 7) | (1 << 3));
        assert_eq!(code, ERROR_ROBOT + 3);
        assert_eq!(text, "reflex: joint_velocity_violation, cartesian_reflex");
        let (code, text) = fault_of(robot_mode::USER_STOPPED, 0, 0);
        assert_eq!(
            (code, text.as_str()),
            (ERROR_NOT_MOVING, "the robot is in user stopped mode")
        );
        assert_eq!(fault_of(robot_mode::MOVE, 0, 0), (0, String::new()));
        assert_eq!(fault_of(robot_mode::IDLE, 0, 0).0, 0);
    }

    #[test]
    fn the_correction_takes_out_a_steady_sag_but_never_pushes_into_a_contact() {
        let mut c = Correction::default();
        // an arm that settles 8 mm below its command
        let target = Vector3::new(0.5, 0.0, 0.3);
        for _ in 0..1000 {
            let measured = target + c.offset() - Vector3::new(0.0, 0.0, 0.008);
            c.update(target - measured, 0.0, 0.01);
        }
        assert!((c.offset().z - 0.008).abs() < 1e-4, "{:?}", c.offset());
        // pressing on a table (10 N felt): it lets go instead of pushing harder
        for _ in 0..100 {
            c.update(Vector3::new(0.0, 0.0, -0.01), 10.0, 0.01);
        }
        assert!(c.offset().norm() < 0.001, "{:?}", c.offset());
        // bounded, and idle far from the target
        for _ in 0..10_000 {
            c.update(Vector3::new(0.0, 0.019, 0.0), 0.0, 0.01);
        }
        assert!(c.offset().norm() <= CORRECTION_MAX_M + 1e-12);
        let before = c.offset();
        c.update(Vector3::new(0.0, 0.1, 0.0), 0.0, 0.01);
        assert_eq!(c.offset(), before);
    }
}
