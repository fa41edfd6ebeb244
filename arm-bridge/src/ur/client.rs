//! The UR driver: [`ArmBackend`] over RTDE and a URScript follower. At start it asks the
//! dashboard server for the robot's modes (and, when asked to, powers the arm on and releases
//! the brakes), connects RTDE (protocol 2, the controller's version: 500 Hz on e-Series,
//! 125 Hz on CB3), sets up an output recipe (the actual TCP pose and joints, robot and safety
//! mode, runtime state, the follower's watchdog flag) and an input recipe (the follower's
//! registers), and sends the follower ([`FOLLOWER_SCRIPT`]) to the secondary interface. Each
//! period it writes the target pose, the mode and a changing watchdog counter; the follower
//! servoes toward the target (`servoj` on the controller's own inverse kinematics, lookahead
//! 0.1 s, gain 300) and holds with `stopl` when the counter stops changing for 100 ms. A
//! protective stop or any safety mode but normal holds the arm and is reported by name; the
//! dashboard unlocks a protective stop when `unlock_protective_stop` is set. On exit the
//! follower is told to stop.
//!
//! Why our own follower and not ur-rtde's control script: the script is ur-rtde's (MIT), tied
//! to its client's mailbox, and large; the follower is 40 lines that do one thing, with a
//! watchdog the bridge needs.

use super::rtde::{self, package, PackageBuffer, Recipe, Type, Value};
use super::{FOLLOWER_REGISTERS, FOLLOW_HOLD, FOLLOW_STOP, FOLLOW_TRACK};
use crate::backend::{ArmBackend, BackendError, BackendState};
use crate::gate::{Setpoint, Target};
use shared_types::arm::MAX_JOINTS;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The URScript follower the driver sends (the registers of [`FOLLOWER_REGISTERS`]).
pub const FOLLOWER_SCRIPT: &str = r#"def rgbd_teleop_follow():
  # rgbd-teleop's follower: servo toward the pose in input_double_register_24..29 while the
  # bridge changes input_int_register_24 (its watchdog); input_int_register_25 is the mode
  # (0 hold, 1 track, 2 stop); output_int_register_24 is 1 while the watchdog has expired.
  textmsg("rgbd-teleop follower started")
  last = read_input_integer_register(24)
  quiet = 0
  write_output_integer_register(24, 0)
  while True:
    mode = read_input_integer_register(25)
    if mode == 2:
      break
    end
    counter = read_input_integer_register(24)
    if counter == last:
      quiet = quiet + 1
    else:
      quiet = 0
      last = counter
    end
    if quiet > 50:
      write_output_integer_register(24, 1)
      stopl(2.0)
      sync()
    elif mode == 1:
      write_output_integer_register(24, 0)
      target = p[read_input_float_register(24), read_input_float_register(25), read_input_float_register(26), read_input_float_register(27), read_input_float_register(28), read_input_float_register(29)]
      servoj(get_inverse_kin(target), 0, 0, 0.002, 0.1, 300)
    else:
      stopl(2.0)
      sync()
    end
  end
  stopl(2.0)
  textmsg("rgbd-teleop follower ended")
end
rgbd_teleop_follow()
"#;

/// The driver's settings.
#[derive(Debug, Clone)]
pub struct UrConfig {
    /// The controller's address.
    pub host: String,
    /// The bridge's rate, Hz.
    pub control_hz: f64,
    /// Power on and release the brakes at start when the robot is off.
    pub power_on: bool,
    /// Unlock a protective stop through the dashboard (after 5 s, as the controller demands).
    pub unlock_protective_stop: bool,
    /// How long to wait for a reply or the first state.
    pub timeout: Duration,
}

impl Default for UrConfig {
    fn default() -> Self {
        Self {
            host: "192.168.1.100".into(),
            control_hz: 100.0,
            power_on: false,
            unlock_protective_stop: false,
            timeout: Duration::from_secs(2),
        }
    }
}

fn err(message: impl Into<String>) -> BackendError {
    BackendError {
        backend: "ur",
        message: message.into(),
    }
}

/// Error code while the safety mode is not normal: `0x500 + safety mode`.
pub const ERROR_SAFETY: u16 = 0x500;
/// Error code while the follower is not running.
pub const ERROR_NOT_RUNNING: u16 = 0x600;
/// Error code while RTDE is lost.
pub const ERROR_CONNECTION_LOST: u16 = 0x700;

const OUTPUTS: [&str; 7] = [
    "timestamp",
    "actual_TCP_pose",
    "actual_q",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "output_int_register_24",
];

/// What the output recipe last said.
#[derive(Debug, Clone, Copy, Default)]
struct Outputs {
    tcp: [f64; 6],
    q: [f64; 6],
    robot_mode: i32,
    safety_mode: i32,
    runtime_state: u32,
    watchdog_expired: bool,
    at: Option<Instant>,
    received: u64,
}

/// A safety mode's name.
pub fn safety_name(m: i32) -> &'static str {
    match m {
        1 => "normal",
        2 => "reduced",
        3 => "protective stop",
        4 => "recovery",
        5 => "safeguard stop",
        6 => "system emergency stop",
        7 => "robot emergency stop",
        8 => "violation",
        9 => "fault",
        10 => "validate joint id",
        11 => "undefined",
        12 => "automatic mode safeguard stop",
        13 => "system three position enabling stop",
        _ => "unknown",
    }
}

/// A robot mode's name.
pub fn robot_mode_name(m: i32) -> &'static str {
    match m {
        -1 => "no controller",
        0 => "disconnected",
        1 => "confirm safety",
        2 => "booting",
        3 => "power off",
        4 => "power on",
        5 => "idle",
        6 => "backdrive",
        7 => "running",
        8 => "updating firmware",
        _ => "unknown",
    }
}

/// One dashboard command and its one-line answer.
fn dashboard(host: &str, commands: &[&str], timeout: Duration) -> Result<Vec<String>, BackendError> {
    let addr = crate::backend::resolve("ur", host, super::server::DASHBOARD_PORT)?;
    let s = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| err(format!("cannot reach the dashboard server at {addr}: {e} (is this the controller's address, on its network?)")))?;
    s.set_read_timeout(Some(timeout))
        .map_err(|e| err(e.to_string()))?;
    let mut w = s.try_clone().map_err(|e| err(e.to_string()))?;
    let mut r = BufReader::new(s);
    let mut greeting = String::new();
    r.read_line(&mut greeting)
        .map_err(|e| err(format!("the dashboard server said nothing: {e}")))?;
    let mut answers = Vec::new();
    for c in commands {
        w.write_all(format!("{c}\n").as_bytes())
            .map_err(|e| err(e.to_string()))?;
        let mut line = String::new();
        r.read_line(&mut line)
            .map_err(|e| err(format!("no answer to {c:?}: {e}")))?;
        answers.push(line.trim().to_owned());
    }
    Ok(answers)
}

/// The driver.
pub struct Ur {
    config: UrConfig,
    rtde: TcpStream,
    input: Recipe,
    outputs: Arc<Mutex<Outputs>>,
    setpoint: Setpoint,
    gripper: f64,
    counter: i32,
    state: BackendState,
    fault: String,
    period: Duration,
    next_tick: Instant,
    t0: Instant,
    frequency: f64,
    last_unlock: Option<Instant>,
    protective_since: Option<Instant>,
    /// The follower has run once (before, its absence is not a fault to report).
    started: bool,
    robotiq: super::robotiq::Robotiq,
    pending_capture_ns: Option<u64>,
    latencies_ms: Vec<f64>,
    last_log: Instant,
    received_at_last_log: u64,
    writes: u64,
    writes_at_last_log: u64,
}

fn rtde_call(
    s: &mut TcpStream,
    buf: &mut PackageBuffer,
    kind: u8,
    payload: &[u8],
) -> Result<Vec<u8>, BackendError> {
    s.write_all(&rtde::encode(kind, payload))
        .map_err(|e| err(format!("RTDE: {e}")))?;
    let mut bytes = [0u8; 4096];
    loop {
        if let Some((k, p)) = buf.next_package().map_err(err)? {
            if k == kind {
                return Ok(p);
            }
            continue;
        }
        let n = s
            .read(&mut bytes)
            .map_err(|e| err(format!("RTDE: no answer: {e}")))?;
        if n == 0 {
            return Err(err("RTDE: the controller closed the connection"));
        }
        buf.push(&bytes[..n]);
    }
}

impl Ur {
    /// Connects: dashboard, RTDE, the follower; holds the arm where it is.
    pub fn connect(config: UrConfig) -> Result<Self, BackendError> {
        let answers = dashboard(
            &config.host,
            &["PolyscopeVersion", "robotmode", "safetystatus"],
            config.timeout,
        )?;
        tracing::info!(polyscope = %answers[0], mode = %answers[1], safety = %answers[2], "ur: dashboard");
        if config.power_on && !answers[1].contains("RUNNING") {
            dashboard(&config.host, &["power on"], config.timeout)?;
            std::thread::sleep(Duration::from_secs(2));
            dashboard(&config.host, &["brake release"], config.timeout)?;
            std::thread::sleep(Duration::from_secs(2));
        }
        let addr: SocketAddr = crate::backend::resolve("ur", &config.host, rtde::PORT)?;
        let mut s = TcpStream::connect_timeout(&addr, config.timeout)
            .map_err(|e| err(format!("cannot reach RTDE at {addr}: {e}")))?;
        s.set_nodelay(true).map_err(|e| err(e.to_string()))?;
        s.set_read_timeout(Some(config.timeout))
            .map_err(|e| err(e.to_string()))?;
        let mut buf = PackageBuffer::default();
        let v = rtde_call(
            &mut s,
            &mut buf,
            package::REQUEST_PROTOCOL_VERSION,
            &rtde::PROTOCOL_VERSION.to_be_bytes(),
        )?;
        if v.first() != Some(&1) {
            return Err(err(
                "the controller refused RTDE protocol version 2 (a CB3 before 3.4?)",
            ));
        }
        let v = rtde_call(&mut s, &mut buf, package::GET_URCONTROL_VERSION, &[])?;
        let word = |i: usize| {
            v.get(4 * i..4 * i + 4)
                .map_or(0, |b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
        };
        let (major, minor) = (word(0), word(1));
        let frequency: f64 = if major > 3 { 500.0 } else { 125.0 };
        tracing::info!(
            version = format!("{major}.{minor}.{}.{}", word(2), word(3)),
            hz = frequency,
            "ur: RTDE"
        );
        let mut payload = frequency.to_be_bytes().to_vec();
        payload.extend_from_slice(OUTPUTS.join(",").as_bytes());
        let answer = rtde_call(&mut s, &mut buf, package::SETUP_OUTPUTS, &payload)?;
        let types = String::from_utf8_lossy(answer.get(1..).unwrap_or_default()).to_string();
        if answer.first().copied().unwrap_or(0) == 0 {
            return Err(err(format!("the controller refused the output recipe: {types}")));
        }
        let output = Recipe {
            names: OUTPUTS.iter().map(|s| (*s).to_owned()).collect(),
            types: types
                .split(',')
                .map(|t| Type::parse(t).ok_or_else(|| err(format!("unknown type {t}"))))
                .collect::<Result<_, _>>()?,
        };
        let o = FOLLOWER_REGISTERS;
        let mut names: Vec<String> = (0..7)
            .map(|i| format!("input_double_register_{}", o + i))
            .collect();
        names.push(format!("input_int_register_{o}"));
        names.push(format!("input_int_register_{}", o + 1));
        let answer = rtde_call(
            &mut s,
            &mut buf,
            package::SETUP_INPUTS,
            names.join(",").as_bytes(),
        )?;
        let types = String::from_utf8_lossy(answer.get(1..).unwrap_or_default()).to_string();
        let id = answer.first().copied().unwrap_or(0);
        if id == 0 {
            return Err(err(format!(
                "the controller refused the input registers {}..{}: {types} (another RTDE client, or a URCap, holds them)",
                o,
                o + 6
            )));
        }
        let input = Recipe {
            names,
            types: types.split(',').filter_map(Type::parse).collect(),
        };
        let started = rtde_call(&mut s, &mut buf, package::START, &[])?;
        if started.first() != Some(&1) {
            return Err(err("the controller did not start RTDE"));
        }
        let outputs = Arc::new(Mutex::new(Outputs::default()));
        {
            let mut reader = s.try_clone().map_err(|e| err(e.to_string()))?;
            let _ = reader.set_read_timeout(None);
            let outputs = outputs.clone();
            std::thread::Builder::new()
                .name("ur-rtde".into())
                .spawn(move || read_outputs(&mut reader, buf, output, &outputs))
                .map_err(|e| err(e.to_string()))?;
        }
        let now = Instant::now();
        let config_host = config.host.clone();
        let mut ur = Self {
            period: Duration::from_secs_f64(1.0 / config.control_hz),
            config,
            rtde: s,
            input: input.clone(),
            outputs,
            setpoint: Setpoint::Hold,
            gripper: 0.0,
            counter: 0,
            state: BackendState {
                ee: Target {
                    position: nalgebra::Vector3::zeros(),
                    rotation: nalgebra::UnitQuaternion::identity(),
                },
                joints: [0.0; MAX_JOINTS],
                joint_count: 6,
                gripper: 0.0,
                unreachable: false,
                tracking_error_m: 0.0,
                error_code: 0,
                warning_code: 0,
            },
            fault: String::new(),
            next_tick: now,
            t0: now,
            frequency,
            last_unlock: None,
            protective_since: None,
            started: false,
            robotiq: super::robotiq::Robotiq::start(&config_host, Duration::from_secs(1)),
            pending_capture_ns: None,
            latencies_ms: Vec::with_capacity(1024),
            last_log: now,
            received_at_last_log: 0,
            writes: 0,
            writes_at_last_log: 0,
        };
        // the first state, then the follower from where the arm is
        let deadline = Instant::now() + ur.config.timeout;
        while ur.lock_outputs().at.is_none() {
            if Instant::now() > deadline {
                return Err(err("RTDE sends no state"));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        ur.take_state();
        ur.write_inputs(FOLLOW_HOLD)?;
        ur.send_script()?;
        let deadline = Instant::now() + Duration::from_secs(5);
        while ur.lock_outputs().runtime_state != 2 {
            if Instant::now() > deadline {
                return Err(err("the follower did not start (is the robot in remote control, its brakes released, no protective stop?)"));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        ur.started = true;
        ur.take_state();
        tracing::info!(hz = ur.frequency, "ur: the follower runs");
        Ok(ur)
    }

    fn lock_outputs(&self) -> std::sync::MutexGuard<'_, Outputs> {
        self.outputs.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn send_script(&self) -> Result<(), BackendError> {
        let addr = crate::backend::resolve("ur", &self.config.host, 30002)?;
        let mut s = TcpStream::connect_timeout(&addr, self.config.timeout)
            .map_err(|e| err(format!("cannot reach the secondary interface at {addr}: {e}")))?;
        s.write_all(FOLLOWER_SCRIPT.as_bytes())
            .map_err(|e| err(format!("cannot send the follower: {e}")))?;
        Ok(())
    }

    fn write_inputs(&mut self, mode: i32) -> Result<(), BackendError> {
        let pose = match self.setpoint {
            Setpoint::Track(t) => super::pose::to_ur(&t),
            Setpoint::Hold => super::pose::to_ur(&self.state.ee),
        };
        self.counter = self.counter.wrapping_add(1);
        let mut values: Vec<Value> = pose.iter().map(|&v| [v, 0.0, 0.0, 0.0, 0.0, 0.0]).collect();
        values.push([self.gripper, 0.0, 0.0, 0.0, 0.0, 0.0]);
        values.push([f64::from(self.counter), 0.0, 0.0, 0.0, 0.0, 0.0]);
        values.push([f64::from(mode), 0.0, 0.0, 0.0, 0.0, 0.0]);
        let bytes = self.input.encode(1, &values);
        self.rtde
            .write_all(&bytes)
            .map_err(|e| err(format!("RTDE: {e}")))?;
        self.writes += 1;
        if let Some(capture) = self.pending_capture_ns.take() {
            let now = stage_runtime::time::monotonic_ns();
            if now > capture && self.latencies_ms.len() < 100_000 {
                self.latencies_ms.push((now - capture) as f64 / 1e6);
            }
        }
        Ok(())
    }

    fn log_stats(&mut self) {
        let wall = self.last_log.elapsed().as_secs_f64();
        if wall < 5.0 {
            return;
        }
        let received = self.lock_outputs().received;
        let l = std::mem::take(&mut self.latencies_ms);
        let p = metrics::stats::Percentiles::of(&l);
        tracing::info!(
            rtde_states_hz = format!("{:.0}", (received - self.received_at_last_log) as f64 / wall),
            rtde_inputs_hz = format!("{:.0}", (self.writes - self.writes_at_last_log) as f64 / wall),
            capture_to_rtde_input_p50_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p50)),
            capture_to_rtde_input_p99_ms = format!("{:.1}", p.map_or(f64::NAN, |p| p.p99)),
            "ur"
        );
        self.last_log = Instant::now();
        self.received_at_last_log = received;
        self.writes_at_last_log = self.writes;
    }

    fn take_state(&mut self) {
        let o = *self.lock_outputs();
        if let Some(t) = super::pose::from_ur(&o.tcp) {
            self.state.ee = t;
        }
        self.state.joints[..6].copy_from_slice(&o.q);
        let stale = o.at.is_none_or(|t| t.elapsed() > Duration::from_millis(500));
        let (code, fault) = if stale {
            (
                ERROR_CONNECTION_LOST,
                format!("RTDE from {} is lost", self.config.host),
            )
        } else if o.safety_mode != 1 {
            (
                ERROR_SAFETY + o.safety_mode.clamp(0, 255) as u16,
                format!("safety: {}", safety_name(o.safety_mode)),
            )
        } else if o.runtime_state != 2 {
            (
                ERROR_NOT_RUNNING,
                format!(
                    "the follower is not running (robot mode: {})",
                    robot_mode_name(o.robot_mode)
                ),
            )
        } else {
            (0, String::new())
        };
        if code != self.state.error_code && self.started {
            if code == 0 {
                tracing::info!("ur: the arm moves again");
            } else {
                tracing::error!(code = format!("0x{code:03x}"), "ur: {fault}; holding");
            }
        }
        self.state.error_code = code;
        self.state.warning_code = u16::from(o.watchdog_expired);
        self.fault = fault;
        self.state.tracking_error_m = match self.setpoint {
            Setpoint::Track(t) => (t.position - self.state.ee.position).norm(),
            Setpoint::Hold => 0.0,
        };
    }
}

fn read_outputs(s: &mut TcpStream, mut buf: PackageBuffer, recipe: Recipe, outputs: &Mutex<Outputs>) {
    let mut bytes = [0u8; 8192];
    loop {
        let n = match s.read(&mut bytes) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        buf.push(&bytes[..n]);
        while let Ok(Some((kind, payload))) = buf.next_package() {
            if kind != package::DATA_PACKAGE || payload.len() < 2 {
                continue;
            }
            let Ok(values) = recipe.decode(&payload[1..]) else {
                continue;
            };
            let mut o = outputs.lock().unwrap_or_else(|p| p.into_inner());
            o.tcp = values[1];
            o.q = values[2];
            o.robot_mode = values[3][0] as i32;
            o.safety_mode = values[4][0] as i32;
            o.runtime_state = values[5][0] as u32;
            o.watchdog_expired = values[6][0] != 0.0;
            o.at = Some(Instant::now());
            o.received += 1;
        }
    }
    tracing::error!("ur: the RTDE connection closed");
}

impl Drop for Ur {
    fn drop(&mut self) {
        match self.write_inputs(FOLLOW_STOP) {
            Ok(()) => tracing::info!("ur: the follower was told to stop"),
            Err(e) => tracing::warn!(error = %e, "ur: could not stop the follower"),
        }
    }
}

impl ArmBackend for Ur {
    fn name(&self) -> &'static str {
        "ur"
    }

    fn arm_count(&self) -> usize {
        1
    }

    fn set(&mut self, _arm: usize, setpoint: Setpoint, gripper: f64) {
        self.setpoint = setpoint;
        self.gripper = gripper.clamp(0.0, 1.0);
        self.robotiq.set(self.gripper);
        // a new target leaves at once, not at the next period
        if let (Setpoint::Track(_), 0) = (setpoint, self.state.error_code) {
            if let Err(e) = self.write_inputs(FOLLOW_TRACK) {
                tracing::warn!(error = %e, "ur: could not write the target");
            }
        }
    }

    fn command_captured(&mut self, capture_ns: u64) {
        self.pending_capture_ns = Some(capture_ns);
    }

    fn step(&mut self) -> Result<(), BackendError> {
        crate::backend::wait_for_tick(&mut self.next_tick, self.period);
        self.take_state();
        // a protective stop (safety mode 3): unlocked when asked, once the controller allows
        // it (5 s after the stop), at most every 6 s
        if self.state.error_code == ERROR_SAFETY + 3 {
            self.protective_since.get_or_insert_with(Instant::now);
        } else {
            self.protective_since = None;
        }
        if self.config.unlock_protective_stop
            && self
                .protective_since
                .is_some_and(|t| t.elapsed() > Duration::from_secs(5))
            && self
                .last_unlock
                .is_none_or(|t| t.elapsed() > Duration::from_secs(6))
        {
            self.last_unlock = Some(Instant::now());
            match dashboard(
                &self.config.host,
                &["unlock protective stop"],
                self.config.timeout,
            ) {
                Ok(a) => tracing::warn!(answer = %a[0], "ur: protective stop unlocked"),
                Err(e) => tracing::error!(error = %e, "ur: could not unlock the protective stop"),
            }
        }
        let mode = match (self.setpoint, self.state.error_code) {
            (Setpoint::Track(_), 0) => FOLLOW_TRACK,
            _ => FOLLOW_HOLD,
        };
        self.write_inputs(mode)?;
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
