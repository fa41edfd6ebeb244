//! The command line of arm-bridge: its clap definitions (the doc comments are the help text)
//! and what each subcommand runs.

use crate::backend::ArmBackend;
use crate::demos;
use crate::feetech::calibration::Calibration;
use crate::feetech::client::{So100, So100Config};
use crate::feetech::server::SimSo100;
use crate::franka::client::{Franka, FrankaConfig};
use crate::gate::GateConfig;
use crate::joint_controller::ControllerConfig;
use crate::robot::Robot;
use crate::sim::render::RenderConfig;
use crate::sim::scene::SceneKind;
use crate::ur::client::{Ur, UrConfig};
use crate::xarm::client::{XArm, XArmConfig};
use crate::xarm::controller::SimController;
use crate::xarm::server::ServeConfig;
use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use nalgebra::{UnitQuaternion, Vector3};
use shared_types::config::{ArmBackendKind, RobotKind};
use stage_config::ArmConfig;
use std::path::PathBuf;
use task_scenes::Task;

/// The command line.
#[derive(Parser)]
#[command(
    version,
    about = "rgbd-teleop arm bridge: a simulated arm (MuJoCo: xArm7, UR5e, FR3, SO-100) driven like its controller",
    long_about = "rgbd-teleop arm bridge: end-effector commands in (rgbd-teleop/correspondence/commands), \
    arm state out (rgbd-teleop/arm/state). Every command is checked first (NaN, absurd targets, the \
    workspace box, a speed limit on targets); the arm holds on Hold commands and when commands go \
    stale. The default backend simulates an arm with its gripper in MuJoCo: an xArm7 unless \
    --robot says ur5e (with a Robotiq 2F-85), fr3 (with the Franka Hand) or so100."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Go to a pose (base frame) headless and print where the arm ended up.
    Goto {
        /// The simulated arm.
        #[arg(long, value_enum, default_value = "xarm7")]
        robot: RobotKind,
        /// Target x, metres.
        #[arg(long, allow_hyphen_values = true)]
        x: f64,
        /// Target y, metres.
        #[arg(long, allow_hyphen_values = true)]
        y: f64,
        /// Target z, metres.
        #[arg(long, allow_hyphen_values = true)]
        z: f64,
        /// Orientation w,x,y,z (default: gripper pointing down).
        #[arg(long, allow_hyphen_values = true)]
        quat: Option<String>,
        /// Gripper 0 (open) .. 1 (closed).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        gripper: f64,
        /// Give up after this many seconds (simulated, or the real arm's).
        #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
        timeout: f64,
        /// Which arm: the simulation, an SO-100 over its servo bus (`--port`,
        /// `--calibration`; the robot is then so100) or a Franka FR3 over the FCI (`--host`;
        /// the robot is then fr3, the pose libfranka's O_T_EE).
        #[arg(long, value_enum, default_value = "sim")]
        backend: ArmBackendKind,
        /// franka: the robot's FCI address (127.0.0.1 for franky-sim); ur: the controller's.
        #[arg(long, required_if_eq_any([("backend", "franka"), ("backend", "ur")]))]
        host: Option<String>,
        /// so100: the servo bus's serial device.
        #[arg(long = "port", value_name = "DEVICE", required_if_eq("backend", "so100"))]
        serial_port: Option<PathBuf>,
        /// so100: the arm's LeRobot calibration file.
        #[arg(long, value_name = "FILE", required_if_eq("backend", "so100"))]
        calibration: Option<PathBuf>,
    },
    /// A scripted pick-and-place with no operator.
    PickDemo {
        /// The simulated arm.
        #[arg(long, value_enum, default_value = "xarm7")]
        robot: RobotKind,
    },
    /// Solve a task's scene with scripted end-effector moves (no operator, no noise) and print
    /// the task's progress as the simulation judges it: shows that the scene can be done.
    TaskDemo {
        /// The simulated arm.
        #[arg(long, value_enum, default_value = "xarm7")]
        robot: RobotKind,
        /// The task.
        #[arg(long, value_enum, default_value_t = Task::PickAndPlace)]
        task: Task,
    },
    /// Stream: take commands, drive the arm (the simulation, or a real xArm), publish its state.
    Run {
        /// Which arm and how: the stage configuration the supervisor hands over.
        #[command(flatten)]
        arm: ArmConfig,
        /// Read the arm's settings from this JSON file instead of the flags (how the supervisor
        /// hands them over; it keeps the file in the run folder).
        #[arg(long, value_name = "FILE")]
        stage_config: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, allow_hyphen_values = true)]
        seconds: Option<f64>,
    },
    /// Serve the simulated arm behind the xArm controller's protocol (control on 502, reports
    /// on 30001-30003, each plus --port-offset), so the vendor's SDK or `run --backend xarm`
    /// can drive it as they would drive the robot.
    ServeXarm {
        /// Address to listen on (loopback by default).
        #[arg(long, default_value = "127.0.0.1")]
        bind: String,
        /// Added to every port (502 needs root).
        #[arg(long, default_value_t = 0)]
        port_offset: u16,
        /// Start with the end effector at x,y,z (base frame, metres; gripper down).
        #[arg(long, allow_hyphen_values = true, value_parser = stage_config::parse_point)]
        start_ee: Option<Vector3<f64>>,
        /// Render the wrist and tripod cameras and publish them, as `run --render` does.
        #[arg(long)]
        render: bool,
        /// Write what happened (servo frames taken, where the arm and the objects ended) as
        /// JSON here on exit.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, allow_hyphen_values = true)]
        seconds: Option<f64>,
    },
    /// Serve the simulated SO-100 behind six simulated STS3215 servos on a pseudo-terminal
    /// (Feetech's protocol, the servos' control table), so Feetech's SDK, LeRobot or `run
    /// --backend so100` can drive it as they would drive the arm. Prints the device's path.
    ServeSo100 {
        /// Also make this path a link to the device (a name that stays the same).
        #[arg(long, value_name = "PATH")]
        link: Option<PathBuf>,
        /// Write the LeRobot calibration of the simulated arm here (what `lerobot-calibrate`
        /// would write for it), for `--calibration`.
        #[arg(long, value_name = "FILE")]
        write_calibration: Option<PathBuf>,
        /// Start with the end effector at x,y,z (base frame, metres; gripper down).
        #[arg(long, allow_hyphen_values = true, value_parser = stage_config::parse_point)]
        start_ee: Option<Vector3<f64>>,
        /// Write what happened (goal writes taken, where the arm and the objects ended) as
        /// JSON here on exit.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, allow_hyphen_values = true)]
        seconds: Option<f64>,
        /// Take servo ID off the bus from FROM to UNTIL seconds after the start (a cable
        /// pulled and pushed back: to test a driver), as ID,FROM,UNTIL.
        #[arg(long, value_name = "ID,FROM,UNTIL", value_parser = parse_silence)]
        silence: Option<crate::feetech::server::Silence>,
    },
    /// Serve the simulated UR5e behind a UR controller's ports (dashboard 29999, RTDE 30004,
    /// the script ports 30001-30003), so ur-rtde's clients can drive it as they would drive
    /// the robot. It runs ur-rtde's control script and the bridge's follower by their meaning
    /// (no URScript interpreter).
    ServeUr {
        /// Address to listen on (loopback by default).
        #[arg(long, default_value = "127.0.0.1")]
        bind: String,
        /// Start with the end effector at x,y,z (base frame, metres; gripper down).
        #[arg(long, allow_hyphen_values = true, value_parser = stage_config::parse_point)]
        start_ee: Option<Vector3<f64>>,
        /// Write what happened (programs run, RTDE inputs taken, where the arm and the objects
        /// ended) as JSON here on exit.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, allow_hyphen_values = true)]
        seconds: Option<f64>,
    },
    /// Cost of one control period and the real-time factor, the rendered cameras' cost and
    /// the controller's response; with --ik, inverse kinematics' share solved and its time.
    Bench {
        /// The simulated arm.
        #[arg(long, value_enum, default_value = "xarm7")]
        robot: RobotKind,
        /// Benchmark inverse kinematics only: poses made by forward kinematics from random
        /// joint configurations, solved from the ready pose.
        #[arg(long)]
        ik: bool,
        /// Poses for --ik.
        #[arg(long, default_value_t = 1000)]
        poses: usize,
        /// Benchmark an SO-100's servo bus only (this device, servos 1..6; e.g. what
        /// `serve-so100` printed): bus cycles (sync read, sync write) per second for 3 s.
        #[arg(long, value_name = "DEVICE")]
        so100_bus: Option<PathBuf>,
        /// Control periods to time.
        #[arg(long, default_value_t = 2000)]
        periods: usize,
        /// Also write the results as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

/// A real arm's backend (`what` names it) refuses what only the simulation has, and any
/// robot but `robot`.
fn check_real_arm(arm: &ArmConfig, what: &str, robot: RobotKind) -> Result<()> {
    if arm.dual
        || arm.task.is_some()
        || arm.latency_s != 0.0
        || arm.restore.is_some()
        || arm.start_ee_m.is_some()
        || arm.render
    {
        bail!("--dual, --task, --latency, --restore, --start-ee and --render are simulation options; a real {what} has its own state and cameras");
    }
    if arm.robot != robot {
        bail!(
            "--backend {} drives a {what}, not the {:?}: use --robot {}",
            shared_types::config::value_name(&arm.backend),
            arm.robot,
            shared_types::config::value_name(&robot)
        );
    }
    Ok(())
}

/// Connects with `connect` and streams the backend behind the command gate until `seconds`
/// or a stop. The node comes first: from then on SIGTERM ends the stream and the backend's
/// clean-up runs (a real arm is stopped), even during the connection.
fn run_real<B: ArmBackend>(
    connect: impl FnOnce() -> Result<B>,
    gate: GateConfig,
    seconds: Option<f64>,
) -> Result<()> {
    let node = transport::TeleopNode::new("arm-bridge")?;
    let mut bridge = crate::bridge::Bridge::new(connect()?, gate);
    crate::node::run(&node, &mut bridge, seconds, None)?;
    Ok(())
}

/// `run --backend xarm`: a real xArm (or `serve-xarm`) behind the command gate.
fn run_xarm(arm: ArmConfig, seconds: Option<f64>) -> Result<()> {
    check_real_arm(&arm, "UFACTORY xArm", RobotKind::Xarm7)?;
    let config = XArmConfig {
        host: arm.host.unwrap_or_default(),
        port_offset: arm.port_offset,
        ..Default::default()
    };
    run_real(|| Ok(XArm::connect(config)?), GateConfig::default(), seconds)
}

/// The Franka driver for the robot at `host`.
fn franka(host: Option<String>) -> Result<Franka> {
    let Some(host) = host.filter(|h| !h.trim().is_empty()) else {
        bail!("--backend franka needs --host ADDRESS (the robot's FCI address, as in Desk)");
    };
    Ok(Franka::connect(FrankaConfig {
        host,
        ..Default::default()
    })?)
}

/// `run --backend franka`: a Franka FR3 (or franky-sim) behind the command gate.
fn run_franka(arm: ArmConfig, seconds: Option<f64>) -> Result<()> {
    check_real_arm(&arm, "Franka FR3", RobotKind::Fr3)?;
    run_real(
        || franka(arm.host),
        Robot::of(RobotKind::Fr3).gate_config(),
        seconds,
    )
}

/// The UR driver for the controller at `host`; `power_on` and `unlock` let it use the
/// dashboard server for those.
fn ur(host: Option<String>, power_on: bool, unlock: bool) -> Result<Ur> {
    let Some(host) = host.filter(|h| !h.trim().is_empty()) else {
        bail!("--backend ur needs --host ADDRESS (the controller's IP, in PolyScope's network settings)");
    };
    Ok(Ur::connect(UrConfig {
        host,
        power_on,
        unlock_protective_stop: unlock,
        ..Default::default()
    })?)
}

/// `run --backend ur`: a UR5e (or `serve-ur`) behind the command gate.
fn run_ur(arm: ArmConfig, seconds: Option<f64>) -> Result<()> {
    check_real_arm(&arm, "Universal Robots UR5e", RobotKind::Ur5e)?;
    run_real(
        || ur(arm.host, arm.power_on, arm.unlock_protective_stop),
        Robot::of(RobotKind::Ur5e).gate_config(),
        seconds,
    )
}

/// The SO-100 driver on `port` with the calibration in `calibration`.
fn so100(port: Option<PathBuf>, calibration: Option<PathBuf>) -> Result<So100> {
    let (Some(port), Some(calibration)) = (port, calibration) else {
        bail!(
            "--backend so100 needs --port DEVICE and --calibration FILE (LeRobot's calibration of the arm)"
        );
    };
    let calibration = Calibration::load(&calibration)?;
    Ok(So100::connect(So100Config {
        port,
        calibration,
        control_hz: 100.0,
        timeout: std::time::Duration::from_millis(20),
    })?)
}

/// `run --backend so100`: an SO-100/SO-101 (or `serve-so100`) behind the command gate.
fn run_so100(arm: ArmConfig, seconds: Option<f64>) -> Result<()> {
    check_real_arm(&arm, "SO-100/SO-101", RobotKind::So100)?;
    run_real(
        || so100(arm.serial_port, arm.calibration),
        Robot::of(RobotKind::So100).gate_config(),
        seconds,
    )
}

/// `run` in simulation: the scene of the task, continued from a saved state or started at a
/// pose, optionally rendering the robot's cameras.
fn run_sim(arm: ArmConfig, seconds: Option<f64>) -> Result<()> {
    let latency = arm.latency_s;
    if !(latency >= 0.0 && latency.is_finite() && latency <= 10.0) {
        bail!("--latency must be 0..10 seconds, got {latency}");
    }
    let kind = crate::render_node::scene_kind(&arm);
    let config = ControllerConfig {
        latency_s: latency,
        ..Default::default()
    };
    let robot = Robot::of(arm.robot);
    let mut bridge = demos::sim_bridge(robot, kind, config)?;
    tracing::info!(
        robot = robot.name,
        joints = robot.dof(),
        gripper = robot.gripper_name,
        model = robot.source,
        "simulating"
    );

    if let Some(path) = &arm.restore {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let state: shared_types::arm::ArmStates = serde_json::from_str(&text)
            .with_context(|| format!("{} is not an arm state saved by the supervisor", path.display()))?;
        state
            .validate()
            .with_context(|| format!("{} holds an invalid arm state", path.display()))?;
        if state.arm_count as usize != bridge.backend.controllers.len() {
            bail!(
                "{} is the state of {} arm(s), this scene has {}",
                path.display(),
                state.arm_count,
                bridge.backend.controllers.len()
            );
        }
        bridge.backend.restore(&state);
        tracing::warn!(path = %path.display(), "continuing from the last published state");
    }
    if let Some(p) = arm.start_ee_m {
        for index in 0..kind.arm_count() {
            let p = if index == 0 {
                p
            } else {
                Vector3::from(task_scenes::mirror_for_arm1(p.into()))
            };
            let miss = bridge.backend.start_at(index, p);
            anyhow::ensure!(
                miss < 0.01,
                "--start-ee: {:.3},{:.3},{:.3} (arm {index}) is {:.0} mm beyond the arm's reach",
                p.x,
                p.y,
                p.z,
                miss * 1e3
            );
        }
    }
    // the cameras are drawn by the render node, from the scene published here
    let scene_hz = match arm.render {
        true => Some(crate::render_node::render_config(&arm)?.rate_hz),
        false => None,
    };
    let node = transport::TeleopNode::new("arm-bridge")?;
    crate::node::run(&node, &mut bridge, seconds, scene_hz)?;
    Ok(())
}

/// The simulated `robot` a `serve-*` command serves, its end effector at `start_ee` when given.
fn served_arm(robot: RobotKind, start_ee: Option<Vector3<f64>>) -> Result<crate::sim::SimArm> {
    let mut arm =
        crate::sim::SimArm::with_robot(Robot::of(robot), SceneKind::Single, ControllerConfig::default())?;
    if let Some(p) = start_ee {
        let miss = arm.start_at(0, p);
        anyhow::ensure!(
            miss < 0.01,
            "--start-ee {p:?} is {:.0} mm beyond the arm's reach",
            miss * 1e3
        );
    }
    Ok(arm)
}

/// Prints a `serve-*` command's summary, and writes it to `json` when given.
fn write_summary(summary: &serde_json::Value, json: Option<&std::path::Path>) -> Result<()> {
    println!("{summary}");
    if let Some(path) = json {
        std::fs::write(path, format!("{summary}\n"))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn parse_silence(s: &str) -> std::result::Result<crate::feetech::server::Silence, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || format!("expected ID,FROM,UNTIL (a servo id, then seconds), got {s:?}");
    let [id, from, until] = parts[..] else {
        return Err(bad());
    };
    let servo: u8 = id.parse().map_err(|_| bad())?;
    let (from_s, until_s): (f64, f64) = (
        from.parse().map_err(|_| bad())?,
        until.parse().map_err(|_| bad())?,
    );
    if !(from_s.is_finite() && until_s.is_finite() && from_s >= 0.0 && until_s > from_s) {
        return Err(bad());
    }
    Ok(crate::feetech::server::Silence {
        servo,
        from_s,
        until_s,
    })
}

fn parse_quat(s: &str) -> Result<UnitQuaternion<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()?;
    let [w, x, y, z] = v[..] else {
        bail!("--quat takes w,x,y,z (4 numbers), got {}", v.len())
    };
    shared_types::geometry::rotation([w, x, y, z]).ok_or_else(|| {
        let n = (w * w + x * x + y * y + z * z).sqrt();
        anyhow::anyhow!("--quat must be a unit quaternion (norm {n:.3})")
    })
}

fn check_seconds(seconds: Option<f64>) -> Result<()> {
    match seconds {
        Some(s) if !(s > 0.0 && s.is_finite()) => bail!("--seconds must be a positive number, got {s}"),
        _ => Ok(()),
    }
}

/// Runs the subcommand `cli` names.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Goto {
            robot,
            x,
            y,
            z,
            quat,
            gripper,
            timeout,
            backend,
            host,
            serial_port,
            calibration,
        } => {
            if ![x, y, z, gripper, timeout].iter().all(|v| v.is_finite()) || !(0.0..=60.0).contains(&timeout)
            {
                bail!("the target must be finite numbers and --timeout 0..60 s");
            }
            let r = quat
                .as_deref()
                .map(parse_quat)
                .transpose()?
                .unwrap_or_else(demos::down);
            let target = Vector3::new(x, y, z);
            let result = match backend {
                ArmBackendKind::Sim => {
                    let mut arm =
                        demos::sim_bridge(Robot::of(robot), SceneKind::Single, ControllerConfig::default())?;
                    demos::goto(&mut arm, target, r, gripper, timeout)
                }
                ArmBackendKind::So100 => {
                    let so100_robot = Robot::of(RobotKind::So100);
                    let r = quat
                        .as_deref()
                        .map(parse_quat)
                        .transpose()?
                        .unwrap_or_else(|| so100_robot.gripper_down());
                    let mut arm = crate::bridge::Bridge::new(
                        so100(serial_port, calibration)?,
                        so100_robot.gate_config(),
                    );
                    demos::goto(&mut arm, target, r, gripper, timeout)
                }
                ArmBackendKind::Franka => {
                    let fr3 = Robot::of(RobotKind::Fr3);
                    let r = quat
                        .as_deref()
                        .map(parse_quat)
                        .transpose()?
                        .unwrap_or_else(|| fr3.gripper_down());
                    let mut arm = crate::bridge::Bridge::new(franka(host)?, fr3.gate_config());
                    // settled within 2 mm: the robot's own tracking leaves that much or less
                    demos::goto_within(&mut arm, target, r, gripper, timeout, 0.002)
                }
                ArmBackendKind::Ur => {
                    let ur5e = Robot::of(RobotKind::Ur5e);
                    let r = quat
                        .as_deref()
                        .map(parse_quat)
                        .transpose()?
                        .unwrap_or_else(|| ur5e.gripper_down());
                    let mut arm = crate::bridge::Bridge::new(ur(host, false, false)?, ur5e.gate_config());
                    demos::goto_within(&mut arm, target, r, gripper, timeout, 0.002)
                }
                ArmBackendKind::Xarm => {
                    bail!("goto drives the simulation, an SO-100, a Franka or a UR; drive an xArm with `run --backend xarm`")
                }
            };
            println!("{}", serde_json::to_string(&result)?);
        }
        Command::TaskDemo { robot, task } => {
            let result = demos::task_demo(Robot::of(robot), task, ControllerConfig::default())?;
            println!("{}", serde_json::to_string(&result)?);
            if !result.progress.done {
                bail!(
                    "the scripted moves did not complete {task}: {:?}",
                    result.progress
                );
            }
        }
        Command::PickDemo { robot } => {
            println!(
                "{}",
                serde_json::to_string(&demos::pick_demo(Robot::of(robot), ControllerConfig::default())?)?
            );
        }
        Command::Run {
            arm,
            stage_config,
            seconds,
        } => {
            let arm = stage_config::handover::resolve(stage_config.as_deref(), arm)?;
            check_seconds(seconds)?;
            match arm.backend {
                ArmBackendKind::Xarm => run_xarm(arm, seconds)?,
                ArmBackendKind::So100 => run_so100(arm, seconds)?,
                ArmBackendKind::Franka => run_franka(arm, seconds)?,
                ArmBackendKind::Ur => run_ur(arm, seconds)?,
                ArmBackendKind::Sim => run_sim(arm, seconds)?,
            }
        }
        Command::ServeXarm {
            bind,
            port_offset,
            start_ee,
            render,
            json,
            seconds,
        } => {
            check_seconds(seconds)?;
            let mut arm = crate::sim::SimArm::new(SceneKind::Single, ControllerConfig::default())?;
            if let Some(p) = start_ee {
                let miss = arm.start_at(0, p);
                anyhow::ensure!(
                    miss < 0.01,
                    "--start-ee {p:?} is {:.0} mm beyond the arm's reach",
                    miss * 1e3
                );
            }
            if render {
                arm.render_cameras(RenderConfig::default());
            }
            let cube0 = arm.sim.cube();
            let node = transport::TeleopNode::new("serve-xarm")?;
            let start = std::time::Instant::now();
            let config = ServeConfig {
                bind,
                port_offset,
                ..Default::default()
            };
            let done = crate::xarm::server::serve(SimController::new(arm), &config, || {
                node.raw().wait(std::time::Duration::ZERO).is_ok()
                    && seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s)
            })?;
            let c = done.lock().unwrap_or_else(|p| p.into_inner());
            let s = c.arm.state(0);
            let cube = c.arm.sim.cube();
            let summary = serde_json::json!({
                "servo_frames": c.servo_frames(),
                "ee_m": [s.ee.position.x, s.ee.position.y, s.ee.position.z],
                "gripper": s.gripper,
                "cube_moved_m": cube.zip(cube0).map(|(a, b)| (a - b).norm()),
                "unknown_registers": c.unknown_registers(),
            });
            println!("{summary}");
            if let Some(path) = json {
                std::fs::write(&path, format!("{summary}\n"))
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
        }
        Command::ServeUr {
            bind,
            start_ee,
            json,
            seconds,
        } => {
            check_seconds(seconds)?;
            let arm = served_arm(RobotKind::Ur5e, start_ee)?;
            let cube0 = arm.sim.cube();
            let node = transport::TeleopNode::new("serve-ur")?;
            let start = std::time::Instant::now();
            let done = crate::ur::server::serve(
                crate::ur::server::UrController::new(arm),
                &crate::ur::server::ServeConfig { bind },
                || {
                    node.raw().wait(std::time::Duration::ZERO).is_ok()
                        && seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s)
                },
            )?;
            let c = done.lock().unwrap_or_else(|p| p.into_inner());
            let s = c.arm.state(0);
            let cube = c.arm.sim.cube();
            let summary = serde_json::json!({
                "scripts": c.scripts,
                "rtde_inputs_taken": c.inputs_taken,
                "ee_m": [s.ee.position.x, s.ee.position.y, s.ee.position.z],
                "gripper": s.gripper,
                "joints_rad": &s.joints[..s.joint_count],
                "cube_moved_m": cube.zip(cube0).map(|(a, b)| (a - b).norm()),
            });
            write_summary(&summary, json.as_deref())?;
        }
        Command::ServeSo100 {
            link,
            write_calibration,
            start_ee,
            json,
            seconds,
            silence,
        } => {
            check_seconds(seconds)?;
            let arm = served_arm(RobotKind::So100, start_ee)?;
            let cube0 = arm.sim.cube();
            let sim = SimSo100::new(arm);
            if let Some(path) = &write_calibration {
                std::fs::write(path, sim.calibration().to_json())
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            let node = transport::TeleopNode::new("serve-so100")?;
            let start = std::time::Instant::now();
            let done = crate::feetech::server::serve(
                sim,
                link.as_deref(),
                silence,
                |path| {
                    println!(
                        "serve-so100: the simulated SO-100's servo bus is {}",
                        path.display()
                    );
                    use std::io::Write;
                    let _ = std::io::stdout().flush();
                },
                || {
                    node.raw().wait(std::time::Duration::ZERO).is_ok()
                        && seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s)
                },
            )?;
            let c = done.lock().unwrap_or_else(|p| p.into_inner());
            let s = c.arm.state(0);
            let cube = c.arm.sim.cube();
            let summary = serde_json::json!({
                "bus": c.bus.counts,
                "ee_m": [s.ee.position.x, s.ee.position.y, s.ee.position.z],
                "gripper": s.gripper,
                "joints_rad": &s.joints[..s.joint_count],
                "cube_moved_m": cube.zip(cube0).map(|(a, b)| (a - b).norm()),
            });
            write_summary(&summary, json.as_deref())?;
        }
        Command::Bench {
            robot,
            ik,
            poses,
            so100_bus,
            periods,
            json,
        } => {
            let robot = Robot::of(robot);
            if let Some(port) = so100_bus {
                let b = crate::bench::so100_bus(&port, 3.0)?;
                println!(
                    "{:>8} {:>10} {:>14} {:>14} {:>15} {:>22}",
                    "cycles",
                    "cycles/s",
                    "cycle p50 ms",
                    "cycle p99 ms",
                    "bytes/cycle",
                    "1 Mbaud limit cycles/s"
                );
                println!(
                    "{:>8} {:>10.0} {:>14.3} {:>14.3} {:>15} {:>22.0}",
                    b.cycles,
                    b.cycles_per_s,
                    b.cycle_p50_ms,
                    b.cycle_p99_ms,
                    b.bytes_per_cycle,
                    b.wire_limit_per_s
                );
                if let Some(path) = json {
                    std::fs::write(&path, serde_json::to_string_pretty(&b)? + "\n")
                        .with_context(|| format!("cannot write {}", path.display()))?;
                }
                return Ok(());
            }
            if ik {
                let b = crate::bench::ik(robot, poses.max(1), 1)?;
                println!(
                    "{:<7} {:>6} {:>6} {:>18} {:>8} {:>10} {:>9} {:>9} {:>13} {:>13}",
                    "robot",
                    "joints",
                    "poses",
                    "solved within",
                    "solved",
                    "first try",
                    "mean us",
                    "p99 us",
                    "pos p50 mm",
                    "rot p50 deg"
                );
                println!(
                    "{:<7} {:>6} {:>6} {:>18} {:>7.1}% {:>9.1}% {:>9.0} {:>9.0} {:>13.4} {:>13.3}",
                    b.robot,
                    b.joints,
                    b.poses,
                    b.criterion,
                    b.solved_share * 100.0,
                    b.first_try_share * 100.0,
                    b.mean_us,
                    b.p99_us,
                    b.position_error_p50_mm,
                    b.rotation_error_p50_deg
                );
                if let Some(path) = json {
                    std::fs::write(&path, serde_json::to_string_pretty(&b)? + "\n")
                        .with_context(|| format!("cannot write {}", path.display()))?;
                }
                return Ok(());
            }
            let rows = crate::bench::period_cost(robot, periods.max(1))?;
            println!(
                "{:<30} {:>10} {:>14} {:>12} {:>10}",
                "scene", "period ms", "cost mean ms", "cost p99 ms", "realtime"
            );
            for r in &rows {
                println!(
                    "{:<30} {:>10.1} {:>14.3} {:>12.3} {:>9.1}x",
                    r.scene, r.control_period_ms, r.cost_per_period_ms, r.cost_p99_ms, r.realtime_factor
                );
            }
            let render = crate::bench::render_cost(robot, 5.0)?;
            println!("\none arm paced at its control rate for 5 s, two cameras at 320x240, 12 Hz:");
            println!(
                "{:<26} {:>13} {:>13} {:>11} {:>16} {:>11}",
                "cameras", "period p50 ms", "period p99 ms", "rendered/s", "CPU ms/snapshot", "render CPU"
            );
            for r in &render {
                println!(
                    "{:<26} {:>13.3} {:>13.3} {:>11.1} {:>16.1} {:>10.0}%",
                    r.cameras,
                    r.cost_p50_ms,
                    r.cost_p99_ms,
                    r.rendered_hz,
                    r.cpu_ms_per_snapshot,
                    r.render_cpu_percent
                );
            }
            let lead = robot.sim_gate_config().lead_periods;
            let response = crate::bench::response(robot, ControllerConfig::default(), lead)?;
            println!("\nthe controller's response (default settings), simulated time:");
            println!(
                "{:<6} {:>14} {:>10} {:>11} {:>16}",
                "5 cm step", "overshoot mm", "rise ms", "settle ms", "error at 1.5 s mm"
            );
            for s in &response.steps {
                println!(
                    "{:<9} {:>11.2} {:>10.0} {:>11.0} {:>16.2}",
                    s.axis, s.overshoot_mm, s.rise_ms, s.settle_ms, s.final_error_mm
                );
            }
            // the same without the velocity feed-forward, as the baseline of the same run
            let unled = crate::bench::response(robot, ControllerConfig::default(), 0.0)?;
            let cell =
                |v: Option<f64>, digits: usize| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"));
            println!("following a hand-like path (8 cm minimum-jerk strokes, setpoints at 30 Hz):");
            let led = format!("lead {lead} period (default)");
            for (name, r) in [(led.as_str(), &response), ("no lead", &unled)] {
                println!(
                    "  {name:<24} lag {:>3} ms, RMS {:>4} mm, past a stroke's end {:.2} mm",
                    cell(r.follow_lag_ms, 0),
                    cell(r.follow_rms_mm, 1),
                    r.follow_overshoot_mm
                );
            }
            if let Some(path) = json {
                let v = serde_json::json!({
                    "period_cost": rows,
                    "render_cost": render,
                    "response": response,
                    "response_without_lead": unled,
                    "overshoot_mm": response.overshoot_mm,
                    "follow_lag_ms": response.follow_lag_ms,
                });
                std::fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
