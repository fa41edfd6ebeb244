//! The xArm driver and the simulated xArm controller, in process: the controller refuses what
//! the real one refuses, and the driver connects, follows a target through the protocol and
//! stops the arm when it goes. (tests/tests/xarm.rs drives both with UFACTORY's own SDK.)

use arm_bridge::backend::ArmBackend;
use arm_bridge::gate::{Setpoint, Target};
use arm_bridge::joint_controller::ControllerConfig;
use arm_bridge::sim::scene::SceneKind;
use arm_bridge::sim::SimArm;
use arm_bridge::xarm::client::{XArm, XArmConfig};
use arm_bridge::xarm::controller::{SimController, ERROR_SERVO_JUMP, WARN_NOT_READY};
use arm_bridge::xarm::protocol::{arm_state, reg, request, state_bits, Frame, Reply, ServoPose};
use arm_bridge::xarm::server::{serve, ServeConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn controller() -> SimController {
    SimController::new(
        SimArm::new(SceneKind::Single, ControllerConfig::default())
            .expect("scene loads (run scripts/setup.sh)"),
    )
}

fn ask(c: &mut SimController, (register, payload): (u8, Vec<u8>)) -> Reply {
    let f = Frame {
        transaction: 1,
        protocol: 2,
        register,
        payload,
    };
    Reply::of(&c.handle(&f).expect("a reply"), register, 1).unwrap()
}

fn here(c: &SimController) -> ServoPose {
    let s = c.arm.state(0);
    ServoPose::from_pose(&s.ee.position, &s.ee.rotation)
}

#[test]
fn the_simulated_controller_refuses_servo_targets_until_enabled_and_faults_on_a_jump() {
    let mut c = controller();
    let mut p = here(&c);
    p.xyz_mm[0] += 5.0;
    // powered on: stopped, position mode; a servo target is refused with a warning
    let r = ask(&mut c, request::servo_cartesian(&p, 100.0, 1000.0));
    assert_ne!(r.state & state_bits::NOT_READY, 0);
    assert_eq!(ask(&mut c, request::get_error()).data[..2], [0, WARN_NOT_READY]);
    assert_eq!(c.servo_frames(), 0);
    // enabled, servo mode, ready: taken
    ask(&mut c, request::clean_warn());
    ask(&mut c, request::motion_enable(true));
    ask(&mut c, request::set_mode(1));
    ask(&mut c, request::set_state(0));
    let r = ask(&mut c, request::servo_cartesian(&p, 100.0, 1000.0));
    assert_eq!(r.state, 0);
    assert_eq!(c.servo_frames(), 1);
    // a target 20 cm away is a fault: the arm stops and stays stopped until cleared
    p.xyz_mm[0] += 200.0;
    let r = ask(&mut c, request::servo_cartesian(&p, 100.0, 1000.0));
    assert_ne!(r.state & state_bits::ERROR, 0);
    assert_eq!(ask(&mut c, request::get_error()).data[0], ERROR_SERVO_JUMP);
    assert_eq!(c.report().state, arm_state::STOPPED);
    assert_eq!(c.servo_frames(), 1);
    // and state 0 is refused while the error stands
    let r = ask(&mut c, request::set_state(0));
    assert_ne!(r.state & state_bits::INVALID, 0);
    // a request the simulation does not model is answered, and noted
    ask(&mut c, (reg::GET_JOINT_POS + 100, Vec::new()));
    assert_eq!(c.unknown_registers(), &[reg::GET_JOINT_POS + 100]);
}

#[test]
fn the_driver_follows_a_target_through_the_protocol_and_stops_the_arm_when_dropped() {
    let offset = 24000;
    let running = Arc::new(AtomicBool::new(true));
    let flag = running.clone();
    let server = std::thread::spawn(move || {
        let config = ServeConfig {
            port_offset: offset,
            ..Default::default()
        };
        serve(controller(), &config, move || flag.load(Ordering::Relaxed)).expect("serves")
    });
    let mut arm = loop {
        match XArm::connect(XArmConfig {
            host: "127.0.0.1".into(),
            port_offset: offset,
            ..Default::default()
        }) {
            Ok(a) => break a,
            Err(e) if e.message.contains("cannot reach") => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => panic!("{e}"),
        }
    };
    let start = arm.state(0).ee;
    let goal = Target {
        position: start.position + nalgebra::Vector3::new(0.0, 0.03, 0.02),
        rotation: start.rotation,
    };
    for _ in 0..150 {
        arm.set(0, Setpoint::Track(goal), 1.0);
        arm.step().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = arm.state(0);
    let miss = (s.ee.position - goal.position).norm();
    assert!(miss < 0.005, "{:.1} mm from the goal after 1.5 s", miss * 1e3);
    assert_eq!(s.error_code, 0);
    assert!(s.gripper > 0.9, "the gripper was told to close: {}", s.gripper);
    drop(arm);
    running.store(false, Ordering::Relaxed);
    let c = server.join().unwrap();
    let c = c.lock().unwrap();
    assert_eq!(
        c.report().state,
        arm_state::STOPPED,
        "the driver stops the arm on exit"
    );
    assert!(c.servo_frames() >= 140, "{}", c.servo_frames());
}
