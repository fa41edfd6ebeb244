//! The xArm driver: [`ArmBackend`] over UFACTORY's control socket, as the vendor's SDK drives
//! the arm in servo mode. At start it clears errors and warnings, enables the motors, sets
//! mode 1 (servo) and state 0, enables the gripper and reads the real-time report; then each
//! control period it moves its servo target toward the gate's setpoint within a speed limit
//! and sends it (register 30), sends the gripper's position when it changes (register 124),
//! and polls the error and warning codes. A controller error holds the arm and is reported;
//! the driver clears it and enables the arm again at most every few seconds. On exit the arm
//! is stopped (state 4).

use super::protocol::{
    arm_state, gripper, request, state_bits, Frame, FrameBuffer, Reply, Report, ReportBuffer, ServoPose,
    CONTROL_PORT, PROTOCOL_PRIVATE, REPORT_REAL_PORT,
};
use super::server::port;
use crate::backend::{ArmBackend, BackendError, BackendState};
use crate::gate::{Setpoint, Target};
use metrics::stats::Percentiles;
use shared_types::arm::MAX_JOINTS;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The driver's settings.
#[derive(Debug, Clone)]
pub struct XArmConfig {
    /// The controller's address (the control box's IP).
    pub host: String,
    /// Added to every vendor port (0 for a real arm; serve-xarm may use another).
    pub port_offset: u16,
    /// Control rate, Hz (servo frames per second).
    pub control_hz: f64,
    /// How fast the servo target may move toward the setpoint, m/s.
    pub max_speed_m_s: f64,
    /// How fast the servo target may turn, rad/s.
    pub max_turn_rad_s: f64,
    /// How long to wait for a reply or the first report.
    pub timeout: Duration,
}

impl Default for XArmConfig {
    fn default() -> Self {
        Self {
            host: "192.168.1.222".into(),
            port_offset: 0,
            control_hz: 100.0,
            max_speed_m_s: 0.3,
            max_turn_rad_s: 1.5,
            timeout: Duration::from_millis(500),
        }
    }
}

fn err(message: impl Into<String>) -> BackendError {
    BackendError {
        backend: "xarm",
        message: message.into(),
    }
}

/// A report older than this means the report stream is lost.
const REPORT_STALE: Duration = Duration::from_millis(500);
/// Errors and warnings are polled this often.
const ERROR_POLL: Duration = Duration::from_millis(100);
/// A fault is cleared at most this often.
const RECOVER_EVERY: Duration = Duration::from_secs(3);
/// The gripper's position is sent at most this often (it goes over the end-effector bus).
const GRIPPER_EVERY: Duration = Duration::from_millis(50);

/// The driver.
pub struct XArm {
    config: XArmConfig,
    control: TcpStream,
    frames: FrameBuffer,
    transaction: u16,
    report: Arc<Mutex<Option<(Instant, Report)>>>,
    setpoint: Setpoint,
    servo: Target,
    gripper_cmd: f64,
    gripper_sent: Option<(i32, Instant)>,
    state: BackendState,
    t0: Instant,
    last_error_poll: Instant,
    codes: (u8, u8),
    last_recovery: Option<Instant>,
    stopped_logged: bool,
    pending_capture_ns: Option<u64>,
    latencies_ms: Vec<f64>,
    servo_sent: u64,
    last_log: Instant,
    sent_at_last_log: u64,
}

fn resolve(host: &str, port: u16) -> Result<SocketAddr, BackendError> {
    crate::backend::resolve("xarm", host, port)
}

fn spawn_report_reader(
    addr: SocketAddr,
    timeout: Duration,
    slot: Arc<Mutex<Option<(Instant, Report)>>>,
) -> Result<(), BackendError> {
    let mut s = TcpStream::connect_timeout(&addr, timeout).map_err(|e| {
        err(format!(
            "cannot open the real-time report at {addr}: {e} (is the report enabled? serve-xarm opens it)"
        ))
    })?;
    std::thread::spawn(move || {
        let mut buf = ReportBuffer::default();
        let mut bytes = [0u8; 4096];
        loop {
            let n = match s.read(&mut bytes) {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            };
            buf.push(&bytes[..n]);
            loop {
                match buf.next_report() {
                    Ok(Some(frame)) => match Report::parse(&frame) {
                        Ok(r) => {
                            *slot.lock().unwrap_or_else(|p| p.into_inner()) = Some((Instant::now(), r));
                        }
                        Err(e) => tracing::warn!(error = %e, "xarm: bad report"),
                    },
                    Ok(None) => break,
                    Err(e) => {
                        tracing::error!(error = %e, "xarm: the report stream is corrupt; closing it");
                        return;
                    }
                }
            }
        }
        tracing::error!("xarm: the real-time report stream closed");
    });
    Ok(())
}

impl XArm {
    /// Connects, clears errors, enables the arm in servo mode and its gripper, and waits for
    /// the first report: the servo target starts where the arm is.
    pub fn connect(config: XArmConfig) -> Result<Self, BackendError> {
        let control_addr = resolve(&config.host, port(CONTROL_PORT, config.port_offset))?;
        let control = TcpStream::connect_timeout(&control_addr, config.timeout).map_err(|e| {
            err(format!(
                "cannot reach the xArm controller at {control_addr}: {e} (check the cable, that this \
                 machine is on the arm's subnet, and the IP shown in UFACTORY Studio)"
            ))
        })?;
        control
            .set_read_timeout(Some(config.timeout))
            .and_then(|_| control.set_nodelay(true))
            .map_err(|e| err(format!("control socket: {e}")))?;
        let report = Arc::new(Mutex::new(None));
        let report_addr = resolve(&config.host, port(REPORT_REAL_PORT, config.port_offset))?;
        spawn_report_reader(report_addr, config.timeout, report.clone())?;
        let zero = Target {
            position: nalgebra::Vector3::zeros(),
            rotation: nalgebra::UnitQuaternion::identity(),
        };
        let now = Instant::now();
        let mut arm = Self {
            config,
            control,
            frames: FrameBuffer::default(),
            transaction: 0,
            report,
            setpoint: Setpoint::Hold,
            servo: zero,
            gripper_cmd: 0.0,
            gripper_sent: None,
            state: BackendState {
                ee: zero,
                joints: [0.0; MAX_JOINTS],
                joint_count: 7,
                gripper: 0.0,
                unreachable: false,
                tracking_error_m: 0.0,
                error_code: 0,
                warning_code: 0,
            },
            t0: now,
            last_error_poll: now,
            codes: (0, 0),
            last_recovery: None,
            stopped_logged: false,
            pending_capture_ns: None,
            latencies_ms: Vec::new(),
            servo_sent: 0,
            last_log: now,
            sent_at_last_log: 0,
        };
        let version = arm.call(request::get_version())?;
        let text: String = version
            .data
            .iter()
            .take_while(|&&b| b != 0)
            .map(|&b| b as char)
            .collect();
        tracing::info!(controller = %control_addr, version = %text, "xarm: connected");
        arm.enable()?;
        arm.call(request::gripper_enable(true))?;
        arm.call(request::gripper_mode(0))?;
        arm.call(request::gripper_speed(3000))?;
        let first = arm.wait_report()?;
        arm.take_report(&first);
        arm.servo = arm.state.ee;
        tracing::info!(
            x_mm = first.pose[0],
            y_mm = first.pose[1],
            z_mm = first.pose[2],
            "xarm: servo mode, holding where the arm is"
        );
        Ok(arm)
    }

    /// Clears errors and warnings, enables the motors, servo mode, state 0.
    fn enable(&mut self) -> Result<(), BackendError> {
        self.call(request::clean_error())?;
        self.call(request::clean_warn())?;
        self.call(request::motion_enable(true))?;
        self.call(request::set_mode(1))?;
        let r = self.call(request::set_state(0))?;
        if r.state & state_bits::INVALID != 0 {
            return Err(err("the controller refused state 0 (ready): check the emergency stop and the error in UFACTORY Studio"));
        }
        Ok(())
    }

    fn wait_report(&self) -> Result<Report, BackendError> {
        let deadline = Instant::now() + self.config.timeout.max(Duration::from_secs(2));
        loop {
            if let Some((_, r)) = *self.report.lock().unwrap_or_else(|p| p.into_inner()) {
                return Ok(r);
            }
            if Instant::now() > deadline {
                return Err(err("no real-time report came from the controller within 2 s"));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends one request and waits for its reply.
    fn call(&mut self, (register, payload): (u8, Vec<u8>)) -> Result<Reply, BackendError> {
        self.transaction = self.transaction % u16::MAX + 1;
        let tid = self.transaction;
        let frame = Frame {
            transaction: tid,
            protocol: PROTOCOL_PRIVATE,
            register,
            payload,
        };
        self.control
            .write_all(&frame.encode())
            .map_err(|e| err(format!("lost the control connection: {e}")))?;
        let deadline = Instant::now() + self.config.timeout;
        let mut buf = [0u8; 2048];
        loop {
            match self.frames.next_frame() {
                Ok(Some(f)) if f.transaction == tid => {
                    return Reply::of(&f, register, tid).map_err(|e| err(e.to_string()));
                }
                Ok(Some(_)) => continue, // a late reply to an earlier request
                Ok(None) => {}
                Err(e) => return Err(err(e.to_string())),
            }
            if Instant::now() > deadline {
                return Err(err(format!(
                    "no reply to register {register} within {:.0} ms",
                    self.config.timeout.as_secs_f64() * 1e3
                )));
            }
            match self.control.read(&mut buf) {
                Ok(0) => return Err(err("the controller closed the control connection")),
                Ok(n) => self.frames.push(&buf[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(err(format!("lost the control connection: {e}"))),
            }
        }
    }

    fn take_report(&mut self, r: &Report) {
        let s = ServoPose::from_floats(&r.pose);
        if let Some(s) = s {
            let (position, rotation) = s.to_pose();
            self.state.ee = Target { position, rotation };
        }
        for (i, j) in r.joints.iter().enumerate() {
            self.state.joints[i] = f64::from(*j);
        }
    }

    /// Errors and warnings: poll, report, clear warnings, recover from faults now and then.
    fn check_errors(&mut self, flagged: bool) -> Result<(), BackendError> {
        if !flagged && self.last_error_poll.elapsed() < ERROR_POLL {
            return Ok(());
        }
        self.last_error_poll = Instant::now();
        let r = self.call(request::get_error())?;
        let codes = (
            r.data.first().copied().unwrap_or(0),
            r.data.get(1).copied().unwrap_or(0),
        );
        if codes != self.codes {
            if codes.0 != 0 {
                tracing::error!(
                    error_code = codes.0,
                    "xarm: controller error: the arm holds (see the code in UFACTORY's manual)"
                );
            }
            if codes.1 != 0 {
                tracing::warn!(warning_code = codes.1, "xarm: controller warning");
            }
            if codes == (0, 0) {
                tracing::info!("xarm: controller errors cleared");
            }
            self.codes = codes;
        }
        self.state.error_code = u16::from(codes.0);
        self.state.warning_code = u16::from(codes.1);
        if codes.1 != 0 {
            self.call(request::clean_warn())?;
        }
        if codes.0 != 0 && self.last_recovery.is_none_or(|t| t.elapsed() > RECOVER_EVERY) {
            self.last_recovery = Some(Instant::now());
            tracing::warn!(
                error_code = codes.0,
                "xarm: clearing the error and enabling the arm again"
            );
            self.enable()?;
            // Continue from where the arm is, never from where it was told to go.
            self.servo = self.state.ee;
        }
        Ok(())
    }

    /// The servo target one period closer to the setpoint.
    fn advance_servo(&mut self, dt: f64) {
        let Setpoint::Track(t) = self.setpoint else {
            return;
        };
        let d = t.position - self.servo.position;
        let max = self.config.max_speed_m_s * dt;
        self.servo.position += if d.norm() > max { d * (max / d.norm()) } else { d };
        let angle = self.servo.rotation.angle_to(&t.rotation);
        let max_turn = self.config.max_turn_rad_s * dt;
        self.servo.rotation = if angle > max_turn {
            self.servo
                .rotation
                .try_slerp(&t.rotation, max_turn / angle, 1e-9)
                .unwrap_or(t.rotation)
        } else {
            t.rotation
        };
    }

    fn log_stats(&mut self) {
        let wall = self.last_log.elapsed().as_secs_f64();
        if wall < 5.0 {
            return;
        }
        let rate = (self.servo_sent - self.sent_at_last_log) as f64 / wall;
        let l = std::mem::take(&mut self.latencies_ms);
        let p = Percentiles::of(&l);
        tracing::info!(
            servo_hz = format!("{rate:.1}"),
            capture_to_servo_p50_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p50)),
            capture_to_servo_p99_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p99)),
            commands = l.len(),
            "xarm"
        );
        self.last_log = Instant::now();
        self.sent_at_last_log = self.servo_sent;
    }
}

impl ArmBackend for XArm {
    fn name(&self) -> &'static str {
        "xarm"
    }

    fn arm_count(&self) -> usize {
        1
    }

    fn set(&mut self, _arm: usize, setpoint: Setpoint, gripper: f64) {
        self.setpoint = setpoint;
        self.gripper_cmd = gripper.clamp(0.0, 1.0);
    }

    fn command_captured(&mut self, capture_ns: u64) {
        self.pending_capture_ns = Some(capture_ns);
    }

    fn step(&mut self) -> Result<(), BackendError> {
        let latest = *self.report.lock().unwrap_or_else(|p| p.into_inner());
        let Some((at, report)) = latest else {
            return Err(err("no report from the controller"));
        };
        if at.elapsed() > REPORT_STALE {
            return Err(err(format!(
                "the real-time report stopped {:.1} s ago: the controller is unreachable",
                at.elapsed().as_secs_f64()
            )));
        }
        self.take_report(&report);
        self.check_errors(false)?;
        if report.state == arm_state::STOPPED {
            if !self.stopped_logged {
                tracing::warn!("xarm: the controller is stopped (state 4: emergency stop, or stopped from UFACTORY Studio); the arm holds. Restart the arm stage once it is safe");
                self.stopped_logged = true;
            }
            self.servo = self.state.ee;
            return Ok(());
        }
        self.stopped_logged = false;
        if self.state.error_code != 0 {
            self.servo = self.state.ee;
            return Ok(());
        }
        self.advance_servo(1.0 / self.config.control_hz);
        let pose = ServoPose::from_pose(&self.servo.position, &self.servo.rotation);
        let reply = self.call(request::servo_cartesian(&pose, 200.0, 2000.0))?;
        self.servo_sent += 1;
        if let Some(c) = self.pending_capture_ns.take() {
            let now = stage_runtime::time::monotonic_ns();
            self.latencies_ms.push(now.saturating_sub(c) as f64 / 1e6);
        }
        if reply.state & (state_bits::ERROR | state_bits::WARNING) != 0 {
            self.check_errors(true)?;
        }
        let want = (gripper::OPEN_POS * (1.0 - self.gripper_cmd)).round() as i32;
        let due = match self.gripper_sent {
            None => true,
            Some((sent, at)) => (sent - want).abs() >= 10 && at.elapsed() >= GRIPPER_EVERY,
        };
        if due {
            self.call(request::gripper_position(want))?;
            self.gripper_sent = Some((want, Instant::now()));
        }
        // The gripper's opening is not in the real-time report: the last position sent.
        self.state.gripper = self
            .gripper_sent
            .map_or(0.0, |(p, _)| 1.0 - f64::from(p) / gripper::OPEN_POS);
        self.state.tracking_error_m = match self.setpoint {
            Setpoint::Track(t) => (t.position - self.state.ee.position).norm(),
            Setpoint::Hold => 0.0,
        };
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
        1.0 / self.config.control_hz
    }
}

impl Drop for XArm {
    fn drop(&mut self) {
        match self.call(request::set_state(arm_state::STOPPED)) {
            Ok(_) => tracing::info!("xarm: arm stopped (state 4)"),
            Err(e) => tracing::warn!(error = %e, "xarm: could not stop the arm on exit"),
        }
    }
}
