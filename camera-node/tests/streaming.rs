//! camera-node as its own process, publishing into shared memory.

use std::process::Command;
use std::time::{Duration, Instant};
use transport::{FrameSubscriber, TeleopNode};

#[test]
fn frames_arrive_in_order_stamped_and_intact() {
    let domain = "test_camera_streaming";
    let node = TeleopNode::in_domain("test-pose", domain).unwrap();
    let frames = FrameSubscriber::with_buffer(&node, 4).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_camera-node"))
        .args(["--source", "synthetic", "--frames", "40", "--rate", "40"])
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut seqs = Vec::new();
    while seqs.len() < 20 && start.elapsed() < Duration::from_secs(20) {
        if let Some(sample) = frames.wait_latest(Duration::from_millis(200)).unwrap() {
            let view = sample.view().unwrap();
            let h = view.header;
            assert_eq!((h.width, h.height), (640, 480));
            assert!(view.depth.is_some() && h.depth_scale_m == 0.001);
            assert!(h.capture_time_ns > 0 && h.stamps.get(shared_types::Stage::Camera) >= h.capture_time_ns);
            assert!(view.color.iter().any(|&b| b != 0), "an image, not zeros");
            seqs.push(h.sequence);
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success());
    assert!(seqs.len() >= 20, "{} frames", seqs.len());
    assert!(seqs.windows(2).all(|w| w[1] > w[0]));
}
