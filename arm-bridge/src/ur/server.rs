//! `arm-bridge serve-ur`: the simulated UR5e behind a UR controller's ports, so ur-rtde's
//! clients and the bridge's UR driver drive the simulation as they would drive the robot:
//! the dashboard server (29999: version, serial, modes, power, brakes, protective stop,
//! program state), RTDE (30004: any number of clients, output recipes at up to 500 Hz, input
//! recipes into the controller's registers), and the script sinks (30001-30003) that take a
//! URScript program. No URScript interpreter: the two programs this project knows are run by
//! their meaning ([`super::program`]): ur-rtde's RTDE control script (its register mailbox:
//! moveL, servoL, servoJ, speedStop, stopScript...) and the bridge's own follower; any other
//! program is refused with a message on the primary interface's log.

use super::program::{Program, ProgramKind};
use super::rtde::{self, package, PackageBuffer, Recipe, Type, Value};
use crate::backend::ArmBackend;
use crate::sim::SimArm;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The dashboard server's port.
pub const DASHBOARD_PORT: u16 = 29999;
/// The primary, secondary and real-time interfaces (each takes a script).
pub const SCRIPT_PORTS: [u16; 3] = [30001, 30002, 30003];
/// The controller version served (an e-Series on PolyScope 5.15: RTDE at 500 Hz).
pub const CONTROLLER_VERSION: [u32; 4] = [5, 15, 0, 123];

/// Robot modes (RTDE `robot_mode`).
pub mod robot_mode {
    /// Powered off.
    pub const POWER_OFF: i32 = 3;
    /// Powered, brakes on.
    pub const IDLE: i32 = 5;
    /// Brakes released: ready.
    pub const RUNNING: i32 = 7;
}

/// Safety modes (RTDE `safety_mode`).
pub mod safety_mode {
    /// Normal.
    pub const NORMAL: i32 = 1;
    /// A protective stop.
    pub const PROTECTIVE_STOP: i32 = 3;
}

/// The simulated controller: the arm, its registers and the running program.
pub struct UrController {
    /// The simulated UR5e.
    pub arm: SimArm,
    /// Input registers (int, double), written by RTDE clients.
    pub input_int: [i32; 48],
    /// Input double registers.
    pub input_double: [f64; 48],
    /// Output int registers, written by the program.
    pub output_int: [i32; 48],
    /// Output double registers.
    pub output_double: [f64; 48],
    /// Robot mode.
    pub robot_mode: i32,
    /// Safety mode.
    pub safety_mode: i32,
    /// The running program, if any.
    pub program: Option<Program>,
    /// Programs taken (`def` names) and refused.
    pub scripts: Vec<String>,
    /// RTDE data packages taken from clients.
    pub inputs_taken: u64,
    /// The Robotiq's position through the URCap's socket (0 open .. 255 closed).
    pub robotiq: u8,
    /// The gripper's command, 0 open .. 1 closed (from the Robotiq socket).
    pub gripper_cmd: f64,
    /// Which client holds each input variable (by connection number).
    owners: std::collections::HashMap<String, u64>,
    t0: Instant,
}

impl UrController {
    /// A controller as after power-on and brake release (the state a user leaves it in).
    pub fn new(arm: SimArm) -> Self {
        Self {
            arm,
            input_int: [0; 48],
            input_double: [0.0; 48],
            output_int: [0; 48],
            output_double: [0.0; 48],
            robot_mode: robot_mode::RUNNING,
            safety_mode: safety_mode::NORMAL,
            program: None,
            scripts: Vec::new(),
            inputs_taken: 0,
            robotiq: 0,
            gripper_cmd: 0.0,
            owners: Default::default(),
            t0: Instant::now(),
        }
    }

    /// `robot_status_bits`: power on (bit 0), program running (bit 1).
    pub fn robot_status_bits(&self) -> u32 {
        let power = u32::from(self.robot_mode >= robot_mode::IDLE);
        let running = u32::from(self.program.is_some());
        power | (running << 1)
    }

    /// `runtime_state`: 2 playing, 1 stopped.
    pub fn runtime_state(&self) -> u32 {
        if self.program.is_some() {
            2
        } else {
            1
        }
    }

    /// One output variable's value now.
    pub fn output(&self, name: &str) -> Value {
        let s = self.arm.state(0);
        let mut v = [0.0; 6];
        let six = |a: &[f64]| {
            let mut o = [0.0; 6];
            o[..a.len().min(6)].copy_from_slice(&a[..a.len().min(6)]);
            o
        };
        match name {
            "timestamp" => v[0] = self.t0.elapsed().as_secs_f64(),
            "actual_q" | "target_q" => v = six(&s.joints[..6]),
            "actual_TCP_pose" | "target_TCP_pose" => v = super::pose::to_ur(&s.ee),
            "robot_mode" => v[0] = f64::from(self.robot_mode),
            "safety_mode" | "safety_status" => v[0] = f64::from(self.safety_mode),
            "robot_status_bits" => v[0] = f64::from(self.robot_status_bits()),
            // bit 0 normal mode, bit 2 protective stop
            "safety_status_bits" => {
                v[0] = if self.safety_mode == safety_mode::PROTECTIVE_STOP {
                    4.0
                } else {
                    1.0
                }
            }
            "runtime_state" => v[0] = f64::from(self.runtime_state()),
            "speed_scaling" | "target_speed_fraction" => v[0] = 1.0,
            "joint_mode" => v = [253.0; 6],
            "actual_main_voltage" | "actual_robot_voltage" => v[0] = 48.0,
            "joint_temperatures" => v = [35.0; 6],
            n => {
                if let Some(i) = register(n, "output_int_register_") {
                    v[0] = f64::from(self.output_int[i]);
                } else if let Some(i) = register(n, "output_double_register_") {
                    v[0] = self.output_double[i];
                } else if let Some(i) = register(n, "input_int_register_") {
                    v[0] = f64::from(self.input_int[i]);
                } else if let Some(i) = register(n, "input_double_register_") {
                    v[0] = self.input_double[i];
                }
            }
        }
        v
    }

    /// Takes one data package of a client's input recipe.
    fn take_inputs(&mut self, recipe: &Recipe, values: &[Value]) {
        for (name, v) in recipe.names.iter().zip(values) {
            if let Some(i) = register(name, "input_int_register_") {
                self.input_int[i] = v[0] as i32;
            } else if let Some(i) = register(name, "input_double_register_") {
                self.input_double[i] = v[0];
            }
        }
        self.inputs_taken += 1;
        self.run_program();
    }

    /// The program reacts to its registers.
    fn run_program(&mut self) {
        if let Some(mut p) = self.program.take() {
            let keep = p.react(self);
            if keep {
                self.program = Some(p);
            } else {
                tracing::info!(program = %p.name(), "serve-ur: the program ended");
            }
        }
    }

    /// Takes a URScript program sent to a script port.
    pub fn take_script(&mut self, text: &str) {
        match ProgramKind::recognise(text) {
            Some(kind) => {
                if self.robot_mode != robot_mode::RUNNING || self.safety_mode != safety_mode::NORMAL {
                    tracing::warn!("serve-ur: a program arrived while the robot cannot run one (power, brakes or a protective stop)");
                    return;
                }
                let p = Program::start(kind, self);
                tracing::info!(program = %p.name(), "serve-ur: program running");
                self.scripts.push(p.name().to_owned());
                self.program = Some(p);
            }
            None => {
                let name = text
                    .lines()
                    .find_map(|l| l.trim().strip_prefix("def "))
                    .unwrap_or("(no def)")
                    .to_owned();
                tracing::warn!(%name, "serve-ur: a URScript program this simulation does not run (it knows ur-rtde's control script and the bridge's follower)");
                self.scripts.push(format!("refused {name}"));
            }
        }
    }

    /// One control period: the program's motion, then the physics.
    pub fn step(&mut self) -> Result<(), crate::backend::BackendError> {
        if let Some(mut p) = self.program.take() {
            let keep = p.tick(self);
            if keep {
                self.program = Some(p);
            }
        }
        self.arm.step()
    }

    fn dashboard(&mut self, line: &str) -> String {
        let l = line.trim();
        let answer = match l.to_ascii_lowercase().as_str() {
            "polyscopeversion" | "version" => "URSoftware 5.15.0.123 (Jan 01 2024)".into(),
            "get serial number" => "20235500001".into(),
            "robotmode" => format!(
                "Robotmode: {}",
                match self.robot_mode {
                    robot_mode::RUNNING => "RUNNING",
                    robot_mode::IDLE => "IDLE",
                    _ => "POWER_OFF",
                }
            ),
            "safetymode" => format!("Safetymode: {}", self.safety_name()),
            "safetystatus" => format!("Safetystatus: {}", self.safety_name()),
            "power on" => {
                if self.robot_mode < robot_mode::IDLE {
                    self.robot_mode = robot_mode::IDLE;
                }
                "Powering on".into()
            }
            "power off" => {
                self.robot_mode = robot_mode::POWER_OFF;
                self.program = None;
                "Powering off".into()
            }
            "brake release" => {
                self.robot_mode = robot_mode::RUNNING;
                "Brake releasing".into()
            }
            "unlock protective stop" => {
                self.safety_mode = safety_mode::NORMAL;
                "Protective stop releasing".into()
            }
            "is in remote control" => "true".into(),
            "running" | "isrunning" => format!("Program running: {}", self.program.is_some()),
            "programstate" => match &self.program {
                Some(p) => format!("PLAYING {}", p.name()),
                None => "STOPPED <unnamed>".into(),
            },
            "stop" => {
                self.program = None;
                "Stopped".into()
            }
            "close safety popup" | "close popup" => "closing popup".into(),
            "quit" => "Disconnected".into(),
            _ => format!("could not understand: '{l}'"),
        };
        answer + "\n"
    }

    fn safety_name(&self) -> &'static str {
        if self.safety_mode == safety_mode::PROTECTIVE_STOP {
            "PROTECTIVE_STOP"
        } else {
            "NORMAL"
        }
    }
}

fn register(name: &str, prefix: &str) -> Option<usize> {
    name.strip_prefix(prefix)?
        .parse()
        .ok()
        .filter(|&i: &usize| i < 48)
}

fn lock(c: &Mutex<UrController>) -> std::sync::MutexGuard<'_, UrController> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

/// Where `serve-ur` listens.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Address to bind (loopback by default).
    pub bind: String,
}

fn listen(addr: &str) -> Result<TcpListener, super::UrServeError> {
    TcpListener::bind(addr).map_err(|source| super::UrServeError::Bind {
        addr: addr.to_owned(),
        source,
    })
}

fn serve_dashboard(stream: TcpStream, c: Arc<Mutex<UrController>>) {
    let mut w = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    if w.write_all(b"Connected: Universal Robots Dashboard Server\n")
        .is_err()
    {
        return;
    }
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { break };
        let answer = lock(&c).dashboard(&line);
        if w.write_all(answer.as_bytes()).is_err() || line.trim() == "quit" {
            break;
        }
    }
}

fn serve_robotiq(stream: TcpStream, c: Arc<Mutex<UrController>>) {
    let mut w = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { break };
        let answer = {
            let mut g = lock(&c);
            let mut p = g.robotiq;
            let a = super::robotiq::answer(&line, &mut p);
            if p != g.robotiq {
                g.robotiq = p;
                g.gripper_cmd = f64::from(p) / 255.0;
                let cmd = g.gripper_cmd;
                g.arm.set_gripper(0, cmd);
            }
            a
        };
        if w.write_all(format!("{answer}\n").as_bytes()).is_err() {
            break;
        }
    }
}

fn serve_script(mut stream: TcpStream, c: Arc<Mutex<UrController>>) {
    // a script is sent whole, then the sender waits or closes: take what arrives until a
    // pause of 50 ms after a complete program
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let mut text = Vec::new();
    let mut buf = [0u8; 65536];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => text.extend_from_slice(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if !text.is_empty() {
                    lock(&c).take_script(&String::from_utf8_lossy(&text));
                    text.clear();
                }
            }
            Err(_) => break,
        }
    }
    if !text.is_empty() {
        lock(&c).take_script(&String::from_utf8_lossy(&text));
    }
}

/// One RTDE client.
fn serve_rtde(stream: TcpStream, client: u64, c: Arc<Mutex<UrController>>) {
    let _ = stream.set_nodelay(true);
    let mut reader = match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    };
    let writer = Arc::new(Mutex::new(stream));
    let send = |bytes: &[u8]| {
        writer
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .write_all(bytes)
            .is_ok()
    };
    let mut packages = PackageBuffer::default();
    let mut buf = [0u8; 4096];
    let mut output: Option<(Recipe, f64)> = None;
    let mut inputs: Vec<Recipe> = Vec::new();
    let streaming = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut sender: Option<std::thread::JoinHandle<()>> = None;
    'read: loop {
        let n = match reader.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        packages.push(&buf[..n]);
        loop {
            let (kind, payload) = match packages.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = %e, "serve-ur: a corrupt RTDE stream; closing it");
                    break 'read;
                }
            };
            let ok = match kind {
                package::REQUEST_PROTOCOL_VERSION => {
                    let v = payload.get(..2).map(|b| u16::from_be_bytes([b[0], b[1]]));
                    let accepted = v.is_some_and(|v| v == 1 || v == rtde::PROTOCOL_VERSION);
                    send(&rtde::encode(kind, &[u8::from(accepted)]))
                }
                package::GET_URCONTROL_VERSION => {
                    let p: Vec<u8> = CONTROLLER_VERSION.iter().flat_map(|v| v.to_be_bytes()).collect();
                    send(&rtde::encode(kind, &p))
                }
                package::SETUP_OUTPUTS => {
                    let (hz, names) = match payload.get(..8) {
                        Some(b) => (f64::from_be_bytes(b.try_into().unwrap_or([0; 8])), &payload[8..]),
                        None => (0.0, &payload[..]),
                    };
                    let text = String::from_utf8_lossy(names).to_string();
                    let names: Vec<&str> = text.split(',').map(str::trim).filter(|n| !n.is_empty()).collect();
                    let (answer, recipe) = rtde::setup_answer(1, &names, rtde::output_type);
                    let hz = if hz > 0.0 { hz.min(500.0) } else { 125.0 };
                    if let Some(r) = recipe {
                        output = Some((r, hz));
                    } else {
                        tracing::warn!(%text, "serve-ur: an output recipe with variables this controller lacks");
                    }
                    send(&rtde::encode(kind, &answer))
                }
                package::SETUP_INPUTS => {
                    let text = String::from_utf8_lossy(&payload).to_string();
                    let names: Vec<&str> = text.split(',').map(str::trim).filter(|n| !n.is_empty()).collect();
                    let id = (inputs.len() + 1) as u8;
                    let (mut answer, recipe) = rtde::setup_answer(id, &names, rtde::input_type);
                    let mut g = lock(&c);
                    let taken = names
                        .iter()
                        .any(|n| g.owners.get(*n).is_some_and(|&owner| owner != client));
                    if taken {
                        let text: Vec<&str> = names
                            .iter()
                            .map(|n| match g.owners.get(*n) {
                                Some(&o) if o != client => "IN_USE",
                                _ => rtde::input_type(n).map_or("NOT_FOUND", Type::name),
                            })
                            .collect();
                        answer = vec![0];
                        answer.extend_from_slice(text.join(",").as_bytes());
                    } else if let Some(r) = recipe {
                        for n in &names {
                            g.owners.insert((*n).to_owned(), client);
                        }
                        inputs.push(r);
                    }
                    drop(g);
                    send(&rtde::encode(kind, &answer))
                }
                package::START => {
                    let accepted = output.is_some() || !inputs.is_empty();
                    if let (Some((recipe, hz)), None) = (&output, &sender) {
                        streaming.store(true, std::sync::atomic::Ordering::Relaxed);
                        let (recipe, hz) = (recipe.clone(), *hz);
                        let (w, c, on) = (writer.clone(), c.clone(), streaming.clone());
                        sender = Some(std::thread::spawn(move || stream_outputs(recipe, hz, w, c, on)));
                    }
                    send(&rtde::encode(kind, &[u8::from(accepted)]))
                }
                package::PAUSE => {
                    streaming.store(false, std::sync::atomic::Ordering::Relaxed);
                    if let Some(t) = sender.take() {
                        let _ = t.join();
                    }
                    send(&rtde::encode(kind, &[1]))
                }
                package::DATA_PACKAGE => {
                    let Some((&id, values)) = payload.split_first() else {
                        continue;
                    };
                    match inputs
                        .get(usize::from(id).wrapping_sub(1))
                        .map(|r| (r, r.decode(values)))
                    {
                        Some((r, Ok(v))) => lock(&c).take_inputs(r, &v),
                        Some((_, Err(e))) => tracing::warn!(error = %e, "serve-ur: a bad input package"),
                        None => tracing::warn!(id, "serve-ur: an input package for a recipe never set up"),
                    }
                    true
                }
                package::TEXT_MESSAGE => true,
                other => {
                    tracing::warn!(kind = other, "serve-ur: an unknown RTDE package");
                    true
                }
            };
            if !ok {
                break 'read;
            }
        }
    }
    streaming.store(false, std::sync::atomic::Ordering::Relaxed);
    if let Some(t) = sender.take() {
        let _ = t.join();
    }
    let mut g = lock(&c);
    g.owners.retain(|_, o| *o != client);
}

/// Sends the output recipe at `hz` until `on` goes false or the client is gone.
fn stream_outputs(
    recipe: Recipe,
    hz: f64,
    writer: Arc<Mutex<TcpStream>>,
    c: Arc<Mutex<UrController>>,
    on: Arc<std::sync::atomic::AtomicBool>,
) {
    let period = Duration::from_secs_f64(1.0 / hz);
    let start = Instant::now();
    let mut n = 0u64;
    while on.load(std::sync::atomic::Ordering::Relaxed) {
        let values: Vec<Value> = {
            let g = lock(&c);
            recipe.names.iter().map(|name| g.output(name)).collect()
        };
        let bytes = recipe.encode(1, &values);
        if writer
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .write_all(&bytes)
            .is_err()
        {
            return;
        }
        n += 1;
        std::thread::sleep((start + period.mul_f64(n as f64)).saturating_duration_since(Instant::now()));
    }
}

/// Serves while `running()` says so (the sockets on their threads, the physics paced at its
/// control rate on this one) and returns the controller as it ended.
pub fn serve(
    controller: UrController,
    config: &ServeConfig,
    mut running: impl FnMut() -> bool,
) -> Result<Arc<Mutex<UrController>>, super::UrServeError> {
    let period = Duration::from_secs_f64(controller.arm.period());
    let c = Arc::new(Mutex::new(controller));
    let dashboard = listen(&format!("{}:{DASHBOARD_PORT}", config.bind))?;
    let rtde_listener = listen(&format!("{}:{}", config.bind, rtde::PORT))?;
    let robotiq = listen(&format!("{}:{}", config.bind, super::robotiq::PORT))?;
    {
        let c = c.clone();
        std::thread::spawn(move || {
            for s in robotiq.incoming().flatten() {
                let c = c.clone();
                std::thread::spawn(move || serve_robotiq(s, c));
            }
        });
    }
    let mut scripts = Vec::new();
    for p in SCRIPT_PORTS {
        scripts.push(listen(&format!("{}:{p}", config.bind))?);
    }
    {
        let c = c.clone();
        std::thread::spawn(move || {
            for s in dashboard.incoming().flatten() {
                let c = c.clone();
                std::thread::spawn(move || serve_dashboard(s, c));
            }
        });
    }
    {
        let c = c.clone();
        std::thread::spawn(move || {
            for (i, s) in rtde_listener.incoming().flatten().enumerate() {
                let c = c.clone();
                std::thread::spawn(move || serve_rtde(s, i as u64 + 1, c));
            }
        });
    }
    for l in scripts {
        let c = c.clone();
        std::thread::spawn(move || {
            for s in l.incoming().flatten() {
                let c = c.clone();
                std::thread::spawn(move || serve_script(s, c));
            }
        });
    }
    tracing::info!(bind = %config.bind, "serve-ur: the simulated UR5e is listening (dashboard 29999, RTDE 30004, scripts 30001-30003, the Robotiq URCap 63352)");
    let start = Instant::now();
    let mut ticks = 0u64;
    while running() {
        lock(&c).step()?;
        ticks += 1;
        std::thread::sleep((start + period.mul_f64(ticks as f64)).saturating_duration_since(Instant::now()));
    }
    Ok(c)
}
