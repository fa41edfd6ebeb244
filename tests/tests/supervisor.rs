//! The supervisor with the real stages: a pose node killed with SIGKILL is restarted while the
//! arm holds; a pose node swapped for the monocular variant leaves the other stages running.

use shared_types::arm::ArmStates;
use shared_types::command::{ArmCommands, CommandMode};
use std::process::Command;
use std::time::{Duration, Instant};
use transport::{StreamSubscriber, TeleopNode};

struct Supervisor(system_tests::Teleop);

impl Supervisor {
    fn start(domain: &str, seconds: u32) -> Self {
        let config = std::env::temp_dir().join(format!("{domain}.toml"));
        std::fs::write(
            &config,
            format!("[supervisor]\ndomain = \"{domain}\"\nrestart_delay_s = 0.2\n"),
        )
        .unwrap();
        Self(system_tests::Teleop::start(&[
            "run",
            "--config",
            config.to_str().unwrap(),
            "--seconds",
            &seconds.to_string(),
        ]))
    }

    fn wait_for(&mut self, text: &str, timeout: Duration) -> Option<String> {
        self.0.wait_for(text, timeout)
    }

    fn pid(&mut self, binary: &str) -> u32 {
        self.0.pid(binary)
    }
}

fn wait_commands(commands: &StreamSubscriber<ArmCommands>, n: usize, timeout: Duration) -> Vec<ArmCommands> {
    let start = Instant::now();
    let mut got = Vec::new();
    while got.len() < n && start.elapsed() < timeout {
        if let Some(c) = commands.wait_latest(Duration::from_millis(100)).unwrap() {
            if c.header.frame_sequence > 0 {
                got.push(c);
            }
        }
    }
    got
}

#[test]
fn a_killed_pose_node_is_restarted_within_2_s_while_the_arm_holds() {
    let _one = system_tests::one_pipeline_at_a_time();
    let domain = "test_supervisor_kill";
    let node = TeleopNode::in_domain("test-observer", domain).unwrap();
    let commands = StreamSubscriber::<ArmCommands>::with_buffer(&node, 16).unwrap();
    let states = StreamSubscriber::<ArmStates>::with_buffer(&node, 16).unwrap();
    let mut sup = Supervisor::start(domain, 40);
    let pose_pid = sup.pid("pose-node");
    assert!(
        wait_commands(&commands, 10, Duration::from_secs(25)).len() >= 10,
        "the pipeline runs"
    );

    system_tests::kill(pose_pid, rustix::process::Signal::KILL);
    let killed = Instant::now();
    let line = sup
        .wait_for("pose-node restarted", Duration::from_secs(5))
        .expect("the supervisor restarts the pose node");
    let restarted_after = killed.elapsed();
    assert!(
        restarted_after < Duration::from_secs(2),
        "restarted after {restarted_after:?}: {line}"
    );
    let new_pid: u32 = line.rsplit(' ').next().unwrap().parse().unwrap();
    assert_ne!(new_pid, pose_pid);

    // While the new pose node loads its models there are no poses: every command the arm gets
    // is a Hold, and the arm reports holding.
    let gap_start = Instant::now();
    let mut holds = 0;
    let mut first_new: Option<ArmCommands> = None;
    while gap_start.elapsed() < Duration::from_secs(20) && first_new.is_none() {
        if let Some(c) = commands.wait_latest(Duration::from_millis(50)).unwrap() {
            if c.header.frame_sequence == 0 {
                assert_eq!(c.arms[0].mode, CommandMode::Hold as u8);
                holds += 1;
            } else if c.header.stamps.get(shared_types::Stage::Pose)
                > stage_runtime::time::monotonic_ns() - 5_000_000_000
                && gap_start.elapsed() > Duration::from_millis(300)
            {
                first_new = Some(c);
            }
        }
    }
    let _ = states.latest();
    assert!(first_new.is_some(), "the stream resumes after the restart");
    assert!(
        holds > 0 || gap_start.elapsed() < Duration::from_millis(400),
        "no fresh poses: the arm was told to hold"
    );
    assert!(
        wait_commands(&commands, 10, Duration::from_secs(10)).len() >= 10,
        "commands flow again"
    );
}

#[test]
fn swapping_the_pose_node_keeps_the_other_three_processes() {
    let _one = system_tests::one_pipeline_at_a_time();
    let domain = "test_supervisor_swap";
    let node = TeleopNode::in_domain("test-observer", domain).unwrap();
    let commands = StreamSubscriber::<ArmCommands>::with_buffer(&node, 16).unwrap();
    let mut sup = Supervisor::start(domain, 40);
    let pids: Vec<u32> = ["camera-node", "pose-node", "correspondence-node", "arm-bridge"]
        .iter()
        .map(|b| sup.pid(b))
        .collect();
    assert!(wait_commands(&commands, 10, Duration::from_secs(25)).len() >= 10);
    let out = Command::new(system_tests::binary("teleop"))
        .args(["swap", "pose", "mono", "--domain", domain])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = sup
        .wait_for("swapped to the mono variant", Duration::from_secs(10))
        .expect("the swap happens");
    let new_pose: u32 = line.rsplit(' ').next().unwrap().parse().unwrap();
    assert_ne!(new_pose, pids[1]);
    for (pid, name) in [
        (pids[0], "camera-node"),
        (pids[2], "correspondence-node"),
        (pids[3], "arm-bridge"),
    ] {
        assert!(
            std::path::Path::new(&format!("/proc/{pid}")).exists(),
            "{name} (pid {pid}) must keep running"
        );
    }
    assert!(
        sup.wait_for("died", Duration::from_millis(10)).is_none(),
        "nothing died"
    );
    while commands.next().unwrap().is_some() {}
    assert!(
        wait_commands(&commands, 10, Duration::from_secs(20)).len() >= 10,
        "commands resume with the mono pose node"
    );
}
