//! The console's three views: the operator camera with the hands drawn on it (the 21
//! keypoints, the skeletons, left and right marked, grey when the wrist is not measured), and
//! the robot's wrist and tripod cameras, the wrist view with the calibration wizard's axis drawn
//! as an arrow. A thread of its own subscribes to the frames, draws and encodes JPEGs at the
//! views' rate, only while somebody looks, and hands them to the web server (latest wins: a slow
//! browser skips frames, the pipeline never waits).

use super::draw::{jpeg, Canvas};
use super::Shared;
use nalgebra::Vector3;
use shared_types::calibration::{Axis, CalibrationStatus, WizardPhase};
use shared_types::frame::FrameView;
use shared_types::hands::{HandPose, HandPoses};
use shared_types::FrameId;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use transport::{services, FrameSubscriber, StreamSubscriber, TeleopNode};

/// The views, in the order of [`Shared::views`].
pub const VIEWS: [&str; 3] = ["operator", "wrist", "tripod"];

const LEFT: [u8; 3] = [60, 140, 255];
const RIGHT: [u8; 3] = [255, 150, 30];
const LOST: [u8; 3] = [160, 160, 160];
const AXIS: [[u8; 3]; 3] = [[255, 60, 60], [60, 220, 60], [70, 120, 255]];

/// Draws a capital L or R of height `h` at (`x`, `y`) (top left).
fn letter(c: &mut Canvas, right: bool, x: f64, y: f64, h: f64, color: [u8; 3]) {
    let w = h * 0.6;
    c.line([x, y], [x, y + h], 2.0, color);
    if right {
        c.line([x, y], [x + w, y], 2.0, color);
        c.line([x + w, y], [x + w, y + h / 2.0], 2.0, color);
        c.line([x + w, y + h / 2.0], [x, y + h / 2.0], 2.0, color);
        c.line([x + w * 0.3, y + h / 2.0], [x + w, y + h], 2.0, color);
    } else {
        c.line([x, y + h], [x + w, y + h], 2.0, color);
    }
}

fn draw_hand(c: &mut Canvas, hand: &HandPose, right: bool) {
    if !hand.is_present() {
        return;
    }
    let color = if hand.wrist_position().is_none() {
        LOST
    } else if right {
        RIGHT
    } else {
        LEFT
    };
    c.skeleton(&hand.keypoints_px, color, [255, 255, 255]);
    let [x, y] = hand.keypoints_px[0];
    letter(c, right, f64::from(x) + 8.0, f64::from(y) + 4.0, 16.0, color);
}

/// The robot axis `axis` as an arrow on the wrist view, from the camera's pose in the base
/// frame: from a point 0.2 m in front of the lens, 8 cm along the axis.
fn draw_axis(c: &mut Canvas, view: &FrameView, axis: Axis, recording: bool) {
    let Some((p, q)) = view.header.camera_pose() else {
        return;
    };
    let _ = p;
    let Some(rot) = shared_types::geometry::rotation(q) else {
        return;
    };
    let d_base = Vector3::from_fn(|i, _| if i == axis as usize { 1.0 } else { 0.0 });
    let d = rot.inverse() * d_base;
    let k = view.header.intrinsics;
    let project = |v: Vector3<f64>| [k.fx * v.x / v.z + k.cx, k.fy * v.y / v.z + k.cy];
    let start = Vector3::new(0.0, 0.0, 0.2);
    let mut end = start + d * 0.08;
    end.z = end.z.max(0.05);
    let color = AXIS[axis as usize];
    c.arrow(
        project(start),
        project(end),
        if recording { 5.0 } else { 3.0 },
        color,
    );
}

/// Encodes one view of `frame` with its overlay.
fn encode(
    i: usize,
    view: &FrameView,
    hands: Option<&HandPoses>,
    wizard: Option<&CalibrationStatus>,
    buf: &mut Vec<u8>,
) -> Option<Vec<u8>> {
    let (w, h) = (view.header.width as usize, view.header.height as usize);
    buf.clear();
    buf.extend_from_slice(view.color);
    let mut c = Canvas {
        width: w,
        height: h,
        rgb: buf,
    };
    match i {
        0 => {
            if let Some(hands) = hands.filter(|p| p.image_width as usize == w && p.image_height as usize == h)
            {
                draw_hand(&mut c, &hands.left, false);
                draw_hand(&mut c, &hands.right, true);
            }
        }
        1 => {
            if let Some(s) = wizard {
                let phase = s.phase().ok();
                if let (Some(p), Ok(axis)) = (phase, s.axis()) {
                    if matches!(
                        p,
                        WizardPhase::Countdown | WizardPhase::Recording | WizardPhase::Review
                    ) {
                        draw_axis(&mut c, view, axis, p == WizardPhase::Recording);
                    }
                    if p == WizardPhase::Recording {
                        c.frame(2.0, 2.0, w as f64 - 3.0, h as f64 - 3.0, [255, 40, 40]);
                    }
                }
            }
        }
        _ => {}
    }
    jpeg(buf, w, h, 75)
}

/// Runs until `shared` says to stop.
pub fn run(domain: String, shared: Arc<Shared>, rate_hz: f64) {
    let node = match TeleopNode::in_domain("teleop-console", &domain) {
        Ok(n) => n,
        Err(e) => {
            tracing::error!(error = %format!("{e:#}"), "console views off");
            return;
        }
    };
    let subscribe = || -> Result<_, transport::TransportError> {
        Ok((
            [
                FrameSubscriber::on(&node, services::FRAMES, 1)?,
                FrameSubscriber::on(&node, services::ROBOT_WRIST_FRAMES, 1)?,
                FrameSubscriber::on(&node, services::ROBOT_TRIPOD_FRAMES, 1)?,
            ],
            StreamSubscriber::<HandPoses>::new(&node)?,
            StreamSubscriber::<CalibrationStatus>::new(&node)?,
        ))
    };
    let (frames, hands_sub, wizard_sub) = match subscribe() {
        Ok(s) => s,
        Err(e) => {
            tracing::error!(error = %format!("{e:#}"), "console views off");
            return;
        }
    };
    let period = Duration::from_secs_f64(1.0 / rate_hz.clamp(1.0, 30.0));
    let mut last: [Option<FrameId>; 3] = [None; 3];
    let (mut hands, mut wizard) = (None, None);
    let mut buf = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        let t0 = Instant::now();
        if let Ok(Some(h)) = hands_sub.latest() {
            hands = Some(h);
        }
        if let Ok(Some(w)) = wizard_sub.latest() {
            wizard = Some(w);
        }
        if shared.watched() {
            for (i, sub) in frames.iter().enumerate() {
                let Ok(Some(sample)) = sub.latest() else { continue };
                let Ok(view) = sample.view() else { continue };
                if last[i] == Some(view.header.frame_id()) {
                    continue;
                }
                last[i] = Some(view.header.frame_id());
                if let Some(jpeg) = encode(i, &view, hands.as_ref(), wizard.as_ref(), &mut buf) {
                    shared.views[i].send_replace(Some(Arc::new(jpeg)));
                }
            }
        }
        std::thread::sleep(period.saturating_sub(t0.elapsed()));
    }
}
