//! The streaming node as a separate process: frames of a real hand photo go in over the
//! transport, hand poses come out, stamped and matched to their frames.

use pose_node::image::load_rgb;
use shared_types::frame::{FrameFormat, Intrinsics};
use shared_types::hands::HandPoses;
use shared_types::Stage;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use transport::{FramePublisher, StreamSubscriber, TeleopNode};

/// `pose-node run` for one hand in `domain`, with `extra_args`.
fn start_pose_node(domain: &str, extra_args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pose-node"))
        .args(["run", "--max-hands", "1"])
        .args(extra_args)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("start pose-node")
}

/// A camera whose every frame is the real photo of one hand (depth 0.6 m).
struct PhotoCamera {
    publisher: FramePublisher,
    photo: Vec<u8>,
    intrinsics: Intrinsics,
}

impl PhotoCamera {
    fn new(node: &TeleopNode) -> Self {
        let img = load_rgb(&stage_runtime::paths::data_dir().join("photos/handDst.jpg")).unwrap();
        Self {
            publisher: FramePublisher::new(node, FrameFormat::rgbd(640, 480)).unwrap(),
            photo: img.data,
            intrinsics: Intrinsics::d435_like(640, 480),
        }
    }

    /// Publishes a frame captured now; returns its sequence number.
    fn send(&mut self) -> u64 {
        let photo = &self.photo;
        self.publisher
            .publish(
                stage_runtime::time::monotonic_ns(),
                self.intrinsics,
                0.001,
                |color, depth| {
                    color.copy_from_slice(photo);
                    depth.unwrap().fill(600);
                },
            )
            .unwrap()
    }
}

#[test]
fn the_node_publishes_the_hand_of_each_frame_it_receives() {
    let domain = "test_pose_streaming";
    let mut child = start_pose_node(domain, &[]);
    let node = TeleopNode::in_domain("test-camera", domain).unwrap();
    let poses = StreamSubscriber::<HandPoses>::new(&node).unwrap();
    let mut camera = PhotoCamera::new(&node);

    let start = Instant::now();
    let mut got = Vec::new();
    while got.len() < 5 && start.elapsed() < Duration::from_secs(30) {
        camera.send();
        if let Some(msg) = poses.wait_latest(Duration::from_millis(300)).unwrap() {
            got.push(msg);
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(got.len() >= 5, "only {} hand-pose messages in 30 s", got.len());
    for msg in &got {
        // MediaPipe calls this hand "Right"; for a camera facing the operator it is the left hand.
        assert!(msg.left.is_present() && !msg.right.is_present(), "{msg:?}");
        assert_eq!(msg.left.mediapipe_label, 1);
        assert!(
            (msg.left.keypoints_px[0][0] - 27.0).abs() < 20.0,
            "wrist near MediaPipe's (27, 153)"
        );
        assert!(msg.header.capture_time_ns > 0);
        let (cam, pose) = (
            msg.header.stamps.get(Stage::Camera),
            msg.header.stamps.get(Stage::Pose),
        );
        assert!(
            cam >= msg.header.capture_time_ns && pose > cam,
            "stamps in pipeline order"
        );
        assert!(msg.header.frame_sequence >= 1);
    }
    assert!(got
        .windows(2)
        .all(|w| w[1].header.frame_sequence > w[0].header.frame_sequence));
}

/// Sends `bursts` bursts of three frames of the real hand photo, back to back (faster than any
/// frame can be posed), 150 ms apart; returns the frame sequence numbers that came back posed.
fn posed_of_bursts(domain: &str, extra_args: &[&str], bursts: u64) -> Vec<u64> {
    let mut child = start_pose_node(domain, extra_args);
    let node = TeleopNode::in_domain("test-camera", domain).unwrap();
    let poses = StreamSubscriber::<HandPoses>::with_buffer(&node, 64).unwrap();
    let mut camera = PhotoCamera::new(&node);
    let mut send = || camera.send();
    // the node is up (its models loaded) once a lone frame comes back
    let start = Instant::now();
    let mut first = None;
    while first.is_none() && start.elapsed() < Duration::from_secs(30) {
        send();
        first = poses.wait_latest(Duration::from_millis(300)).unwrap();
    }
    assert!(first.is_some(), "pose-node posed nothing in 30 s");
    std::thread::sleep(Duration::from_millis(200));
    while poses.next().unwrap().is_some() {}
    let mut sent = Vec::new();
    for _ in 0..bursts {
        for _ in 0..3 {
            sent.push(send());
        }
        std::thread::sleep(Duration::from_millis(150));
    }
    std::thread::sleep(Duration::from_millis(300));
    let mut posed = Vec::new();
    while let Some(msg) = poses.next().unwrap() {
        posed.push(msg.header.frame_sequence);
    }
    child.kill().unwrap();
    child.wait().unwrap();
    posed.retain(|s| sent.contains(s));
    posed
}

#[test]
fn frames_that_arrive_while_one_is_posed_are_posed_in_order_not_skipped() {
    // (a generous bound: these tests' nodes share the cores with each other; the default's
    // 50 ms is measured by `teleop bench --rate 60`)
    let posed = posed_of_bursts("test_pose_backlog", &["--max-wait-ms", "500"], 6);
    // every frame of every burst, in order: each waited at most two frames' inference
    assert_eq!(posed.len(), 18, "posed {posed:?}");
    assert!(posed.windows(2).all(|w| w[1] == w[0] + 1), "{posed:?}");
}

#[test]
fn with_max_wait_0_the_node_takes_the_newest_frame_and_skips_the_rest() {
    let posed = posed_of_bursts("test_pose_newest", &["--max-wait-ms", "0"], 6);
    // at least one frame of the bursts skipped (the last of each is always posed)
    assert!(posed.len() < 18 && posed.len() >= 6, "posed {posed:?}");
    assert!(posed.windows(2).all(|w| w[1] > w[0]), "{posed:?}");
}
