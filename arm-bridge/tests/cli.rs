//! arm-bridge as a user runs it: `goto` and `pick-demo` print JSON; `run` follows a command
//! stream from another process and publishes its state.

use shared_types::arm::{ArmStates, ArmStatus};
use shared_types::command::{ArmCommand, ArmCommands, CommandMode};
use std::process::Command;
use std::time::{Duration, Instant};
use transport::{StreamPublisher, StreamSubscriber, TeleopNode};

const BIN: &str = env!("CARGO_BIN_EXE_arm-bridge");

#[test]
fn goto_prints_the_documented_json_and_refuses_bad_input() {
    let out = Command::new(BIN)
        .args(["goto", "--x", "0.4", "--y", "-0.1", "--z", "0.2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["reached"], true);
    assert_eq!(v["ee_pos"].as_array().unwrap().len(), 3);
    assert!(v["pos_error_m"].as_f64().unwrap() < 0.005 && v["time_s"].as_f64().unwrap() < 2.0);
    let bad = Command::new(BIN)
        .args(["goto", "--x", "0.4", "--y", "0", "--z", "0.2", "--quat", "1,2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("w,x,y,z"));
}

#[test]
fn the_streaming_bridge_follows_its_own_runs_commands_and_holds_when_they_stop() {
    let domain = "test_arm_streaming";
    let node = TeleopNode::in_domain("test-correspondence", domain).unwrap();
    let states = StreamSubscriber::<ArmStates>::with_buffer(&node, 16).unwrap();
    let commands = StreamPublisher::<ArmCommands>::new(&node).unwrap();
    let mut child = Command::new(BIN)
        .args(["run", "--seconds", "8"])
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let target = [0.42, 0.05, 0.18];
    let q = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0).into_inner();
    let cmd = ArmCommand {
        mode: CommandMode::Track as u8,
        target_pos_m: target,
        target_quat_wxyz: [q.w, q.i, q.j, q.k],
        ..ArmCommand::HOLD
    };
    let message = |seq: u64, bridge_session: u32| {
        let mut msg = ArmCommands {
            arm_count: 1,
            bridge_session,
            ..Default::default()
        };
        msg.header = shared_types::MessageHeader::new(
            shared_types::FrameId {
                epoch: 1,
                sequence: seq,
            },
            stage_runtime::time::monotonic_ns(),
            Default::default(),
        );
        msg.arms[0] = cmd;
        msg
    };
    // Its first state says which run it is, and where the arm starts.
    let deadline = Instant::now() + Duration::from_secs(10);
    let first = loop {
        if let Some(s) = states.next().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "no arm state");
        std::thread::sleep(Duration::from_millis(10));
    };
    let session = first.bridge_session();
    assert_ne!(session, 0, "a bridge names its run");
    // Commands computed from another run's state (a bridge restarted before the correspondence
    // saw it) are held, never followed.
    let mut seq = 0;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(1) {
        seq += 1;
        commands
            .publish(&message(seq, session.wrapping_add(1).max(1)))
            .unwrap();
        std::thread::sleep(Duration::from_millis(33));
    }
    let mut last = None;
    while let Some(s) = states.next().unwrap() {
        last = Some(s);
    }
    let held = last.expect("states while commanded");
    let moved = (nalgebra::Vector3::from(held.arms[0].ee_pos_m)
        - nalgebra::Vector3::from(first.arms[0].ee_pos_m))
    .norm();
    assert!(moved < 0.002, "followed another run's commands: moved {moved} m");
    assert_eq!(held.arms[0].status, ArmStatus::Holding as u8);
    assert!(
        held.counts.held > 10 && held.counts.applied == 0,
        "{:?}",
        held.counts
    );
    // Its own run's commands (and those of a producer that names none) are followed.
    let start = Instant::now();
    let mut reached = None;
    while start.elapsed() < Duration::from_secs(5) && reached.is_none() {
        seq += 1;
        let mut msg = message(seq, if seq % 2 == 0 { session } else { 0 });
        msg.arms[0] = cmd;
        commands.publish(&msg).unwrap();
        std::thread::sleep(Duration::from_millis(33));
        while let Some(s) = states.next().unwrap() {
            let e = s.arms[0].ee_pos_m;
            let d =
                ((e[0] - target[0]).powi(2) + (e[1] - target[1]).powi(2) + (e[2] - target[2]).powi(2)).sqrt();
            if d < 0.005 && s.header.stamps.get(shared_types::Stage::Arm) > 0 {
                reached = Some(s);
            }
        }
    }
    let s = reached.expect("the arm reached the streamed target");
    assert_eq!(s.arms[0].status, ArmStatus::Tracking as u8);
    assert_eq!(s.arms[0].joint_count, 8);
    // The commands stop: the bridge holds after its stale timeout.
    std::thread::sleep(Duration::from_millis(900));
    let mut last = None;
    while let Some(s) = states.next().unwrap() {
        last = Some(s);
    }
    assert_eq!(last.unwrap().arms[0].status, ArmStatus::Holding as u8);
    child.kill().ok();
    child.wait().unwrap();
}
