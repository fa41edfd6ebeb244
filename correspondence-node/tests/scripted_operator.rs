//! A scripted operator drives the correspondence core: calibration strokes, then motion with
//! alpha switches, the clutch, a tracking loss, a handedness flip and a NaN, and the gripper.
//! The target must never jump and must hold whenever it should.

mod common;

use common::{stroke, Rng};
use correspondence_node::calibration::{calibrate, StrokeLimits};
use correspondence_node::config::Config;
use correspondence_node::mapping::OperatorFrame;
use correspondence_node::teleop::{Event, Teleop};
use nalgebra::Vector3;
use shared_types::command::{ArmCommand, CommandMode};
use shared_types::hands::{DepthSource, HandPose, HandPoses};

/// A hand with its wrist at `wrist` (camera frame), 100 px tall in the image, with the thumb
/// tip `pinch_index` hand sizes from the index tip and `pinch_pinky` from the pinky tip.
fn hand(wrist: [f64; 3], pinch_index: f32, pinch_pinky: f32) -> HandPose {
    let mut h = HandPose::ABSENT;
    h.present = 1;
    h.depth_source = DepthSource::Depth as u8;
    h.wrist_cam_m = wrist;
    h.rotation_valid = 1;
    h.wrist_rot_cam = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    h.keypoints_px[0] = [300.0, 300.0];
    h.keypoints_px[9] = [300.0, 200.0];
    h.keypoints_px[4] = [250.0, 180.0];
    h.keypoints_px[8] = [250.0 + 100.0 * pinch_index, 180.0];
    h.keypoints_px[20] = [250.0, 180.0 + 100.0 * pinch_pinky];
    h
}

fn poses(right: Option<HandPose>, left: Option<HandPose>) -> HandPoses {
    HandPoses {
        left: left.unwrap_or(HandPose::ABSENT),
        right: right.unwrap_or(HandPose::ABSENT),
        ..Default::default()
    }
}

/// A calibration from 30 cm strokes at 0.7 m along camera x, -y and -z (robot x, y, z), with
/// `noise_m` of jitter.
fn axis_calibration(seed: u64, noise_m: f64) -> correspondence_node::calibration::Calibration {
    let mut rng = Rng::new(seed);
    let p = Vector3::new(0.0, 0.0, 0.7);
    let dirs = [Vector3::x(), -Vector3::y(), -Vector3::z()];
    let s: Vec<Vec<[f64; 3]>> = dirs
        .iter()
        .map(|d| stroke(p, *d, 0.3, 40, noise_m, 0.0, &mut rng))
        .collect();
    calibrate([&s[0], &s[1], &s[2]], &StrokeLimits::default()).unwrap()
}

fn pos(c: &ArmCommand) -> Vector3<f64> {
    Vector3::from(c.target_pos_m)
}

/// Frames at 30 Hz a hand just acquired is held still before it drives the arm: the default
/// `settle_s` (0.1 s) is the fourth frame, which sets the origin.
const SETTLE_FRAMES: usize = 3;

#[test]
fn the_target_never_jumps_and_holds_through_clutch_loss_and_flips() {
    // Calibration: the operator's strokes are not orthogonal (as in the paper's Fig. 3).
    let mut rng = Rng::new(2024);
    let p = Vector3::new(0.05, 0.0, 0.7);
    let dirs = [
        Vector3::new(1.0, 0.0, 0.15).normalize(),
        Vector3::new(0.1, -1.0, 0.0).normalize(),
        Vector3::new(0.0, -0.2, -1.0).normalize(),
    ];
    let s: Vec<Vec<[f64; 3]>> = dirs
        .iter()
        .map(|d| stroke(p, *d, 0.3, 60, 0.002, 0.05, &mut rng))
        .collect();
    let cal = calibrate([&s[0], &s[1], &s[2]], &StrokeLimits::default()).unwrap();
    let mut config = Config::default();
    config.position_filter.enabled = false; // exact numbers; the filter has its own tests
    config.rotation_filter.enabled = false;
    let mut teleop = Teleop::new(config.clone(), Some(OperatorFrame::new(&cal)));

    let left_high = hand([-0.2, -0.05, 0.7], 1.0, 1.5);
    let left_low = hand([-0.2, 0.25, 0.7], 1.0, 1.5);
    let left_clutch = hand([-0.2, -0.05, 0.7], 1.0, 0.1);
    let mut t = 0.0;
    let mut wrist = p;
    let mut log: Vec<(String, ArmCommand)> = Vec::new();
    let mut run = |teleop: &mut Teleop,
                   phase: &str,
                   frames: usize,
                   step: Vector3<f64>,
                   right: &dyn Fn(Vector3<f64>) -> Option<HandPose>,
                   left: &HandPose,
                   wrist: &mut Vector3<f64>,
                   t: &mut f64| {
        for _ in 0..frames {
            *wrist += step;
            *t += 1.0 / 30.0;
            let out = teleop.step(&poses(right(*wrist), Some(*left)), *t);
            log.push((phase.to_owned(), out.commands[0]));
        }
    };
    let open = |w: Vector3<f64>| Some(hand(w.into(), 1.0, 1.5));
    let closed = |w: Vector3<f64>| Some(hand(w.into(), 0.1, 1.5));
    let gone = |_: Vector3<f64>| None;
    // 5 mm per frame along the x stroke, as the calibration fitted it
    let along_x = cal.axes().column(0).into_owned() * 0.005;
    // the hand is first seen still: the arm holds until it has been tracked for `settle_s`
    run(
        &mut teleop,
        "settle",
        SETTLE_FRAMES,
        Vector3::zeros(),
        &open,
        &left_high,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "coarse",
        30,
        along_x,
        &open,
        &left_high,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "fine",
        30,
        along_x,
        &open,
        &left_low,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "clutch",
        30,
        along_x,
        &open,
        &left_clutch,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "released",
        30,
        along_x,
        &closed,
        &left_high,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "lost",
        10,
        along_x * 3.0,
        &gone,
        &left_high,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "reacquired",
        20,
        along_x,
        &open,
        &left_high,
        &mut wrist,
        &mut t,
    );
    let flipped = |w: Vector3<f64>| Some(hand((w + Vector3::new(-0.3, 0.0, 0.0)).into(), 1.0, 1.5));
    run(
        &mut teleop,
        "flip",
        2,
        Vector3::zeros(),
        &flipped,
        &left_high,
        &mut wrist,
        &mut t,
    );
    let nan = |_: Vector3<f64>| Some(hand([f64::NAN, 0.0, 0.7], 1.0, 1.5));
    run(
        &mut teleop,
        "nan",
        3,
        Vector3::zeros(),
        &nan,
        &left_high,
        &mut wrist,
        &mut t,
    );
    run(
        &mut teleop,
        "end",
        10,
        along_x,
        &open,
        &left_high,
        &mut wrist,
        &mut t,
    );
    let events = teleop.take_events();

    // No jump anywhere: the largest move between commands is what alpha 0.3 makes of 5 mm.
    let mut prev = pos(&log[0].1);
    for (phase, c) in &log {
        let d = (pos(c) - prev).norm();
        assert!(
            d <= 0.3 * 0.005 + 1e-6,
            "{phase}: the target jumped {:.1} mm",
            d * 1e3
        );
        prev = pos(c);
    }
    fn of<'a>(log: &'a [(String, ArmCommand)], name: &'a str) -> impl Iterator<Item = &'a ArmCommand> + 'a {
        log.iter().filter(move |(p, _)| p == name).map(|(_, c)| c)
    }
    let phase = |name: &'static str| of(&log, name);
    let moved = |name: &'static str| {
        let v: Vec<_> = phase(name).collect();
        (pos(v[v.len() - 1]) - pos(v[0])).norm()
    };
    // Coarse: 29 steps x 5 mm x 0.3, along the robot's x (oblique frame: exactly).
    assert!(
        (moved("coarse") - 29.0 * 0.005 * 0.3).abs() < 1e-6,
        "{}",
        moved("coarse")
    );
    let first = pos(phase("coarse").next().unwrap());
    let last = pos(phase("coarse").last().unwrap());
    let dir = (last - first).normalize();
    assert!(
        dir.x > 0.99999,
        "the x stroke's motion moves the arm along x: {dir}"
    );
    assert!(
        (moved("fine") - 29.0 * 0.005 * 0.02).abs() < 1e-6,
        "{}",
        moved("fine")
    );
    assert!(
        phase("settle").all(|c| c.mode == CommandMode::Hold as u8 && c.tracking == 1),
        "a hand just acquired is seen but drives nothing yet"
    );
    assert_eq!(moved("clutch"), 0.0, "the clutch holds the arm");
    assert!(phase("clutch").all(|c| c.clutch == 1 && c.alpha == 0.0));
    // The pinch closes the gripper once it has lasted `confirm_s` (0.09 s: the fourth frame).
    let released: Vec<_> = phase("released").map(|c| c.gripper).collect();
    assert_eq!(released[..3], [0.0; 3], "{released:?}");
    assert!(
        released[3..].iter().all(|&g| g == 1.0),
        "the pinch closes the gripper: {released:?}"
    );
    assert!(phase("coarse").all(|c| c.gripper == 0.0));
    assert!(phase("lost").all(|c| c.mode == CommandMode::Hold as u8 && c.tracking == 0));
    assert_eq!(moved("lost"), 0.0);
    assert!(
        phase("flip").all(|c| c.mode == CommandMode::Hold as u8),
        "a 30 cm jump is ignored"
    );
    assert_eq!(moved("flip"), 0.0);
    assert!(phase("nan").all(|c| c.mode == CommandMode::Hold as u8));
    assert!(moved("end") > 0.0, "tracking resumes");
    assert!(log.iter().all(|(_, c)| c.calibration_id == cal.id));

    // Every alpha change is recorded, and each reset the origin.
    let alphas: Vec<(f64, f64)> = events
        .iter()
        .filter_map(|e| match e {
            Event::AlphaChanged { from, to, .. } => Some((*from, *to)),
            _ => None,
        })
        .collect();
    assert_eq!(alphas, [(0.3, 0.02), (0.02, 0.0), (0.0, 0.3)], "{alphas:?}");
    let resets = events
        .iter()
        .filter(|e| matches!(e, Event::OriginReset { .. }))
        .count();
    assert!(
        resets >= 5,
        "acquired, fine, clutch, release, re-acquired (+ after nan): {resets}"
    );
    assert!(events.iter().any(|e| matches!(e, Event::TrackingLost { .. })));
    assert!(events.iter().any(|e| matches!(e, Event::JumpIgnored { .. })));
}

#[test]
fn without_a_calibration_the_arm_is_told_to_hold() {
    let mut teleop = Teleop::new(Config::default(), None);
    let out = teleop.step(&poses(Some(hand([0.0, 0.0, 0.6], 1.0, 1.5)), None), 0.0);
    assert_eq!(out.commands[0].mode, CommandMode::Hold as u8);
    assert_eq!(out.commands[0].calibration_id, 0);
}

#[test]
fn a_hold_while_calibrating_still_says_whether_the_hand_is_seen() {
    let teleop = Teleop::new(Config::default(), None);
    let seen = teleop.hold_seeing(&poses(Some(hand([0.0, 0.0, 0.6], 1.0, 1.5)), None));
    assert_eq!((seen[0].mode, seen[0].tracking), (CommandMode::Hold as u8, 1));
    let unseen = teleop.hold_seeing(&poses(None, Some(hand([0.0, 0.0, 0.6], 1.0, 1.5))));
    assert_eq!((unseen[0].mode, unseen[0].tracking), (CommandMode::Hold as u8, 0));
    assert_eq!(teleop.hold()[0].tracking, 0);
}

#[test]
fn in_dual_arm_mode_each_hand_drives_its_own_arm_at_a_fixed_alpha() {
    let cal = axis_calibration(7, 0.001);
    let mut config = Config::default();
    config.dual_arm.enabled = true;
    config.position_filter.enabled = false;
    let mut teleop = Teleop::new(config, Some(OperatorFrame::new(&cal)));
    let mut first = None;
    let mut last = None;
    for i in 0..20 + SETTLE_FRAMES {
        // still while the hands settle, then 5 mm per frame
        let dx = 0.005 * i.saturating_sub(SETTLE_FRAMES) as f64;
        // The right hand moves along x; the left hand along -y (robot +y); the left hand is
        // "low" and pinching pinky: no dynamic scaling, no clutch in dual-arm mode.
        let out = teleop.step(
            &poses(
                Some(hand([dx, 0.0, 0.7], 1.0, 1.5)),
                Some(hand([-0.2, 0.3 - dx, 0.7], 1.0, 0.1)),
            ),
            i as f64 / 30.0,
        );
        assert_eq!(out.commands.len(), 2);
        assert!(out.commands.iter().all(|c| c.alpha == 0.3 && c.clutch == 0));
        first.get_or_insert(out.commands.clone());
        last = Some(out.commands);
    }
    let (first, last) = (first.unwrap(), last.unwrap());
    let d0 = pos(&last[0]) - pos(&first[0]);
    let d1 = pos(&last[1]) - pos(&first[1]);
    assert!((d0 - Vector3::new(0.3 * 0.095, 0.0, 0.0)).norm() < 1e-3, "{d0}");
    assert!((d1 - Vector3::new(0.0, 0.3 * 0.095, 0.0)).norm() < 1e-3, "{d1}");
}

#[test]
fn a_constant_alpha_ignores_the_left_hand_no_fine_mode_no_clutch() {
    let cal = axis_calibration(11, 0.001);
    let mut config = Config::default();
    config.scaling.constant_alpha = Some(0.5);
    config.position_filter.enabled = false;
    let mut teleop = Teleop::new(config, Some(OperatorFrame::new(&cal)));
    let (mut first, mut last) = (None, None);
    for i in 0..30 + SETTLE_FRAMES {
        let dx = 0.004 * i.saturating_sub(SETTLE_FRAMES) as f64;
        // the left hand goes low, then pinches thumb to pinky: neither changes alpha
        let left_y = if i < 10 + SETTLE_FRAMES { 0.0 } else { 0.3 };
        let pinky = if i < 20 + SETTLE_FRAMES { 1.5 } else { 0.1 };
        let out = teleop.step(
            &poses(
                Some(hand([dx, 0.0, 0.7], 1.0, 1.5)),
                Some(hand([-0.2, left_y, 0.7], 1.0, pinky)),
            ),
            i as f64 / 30.0,
        );
        assert_eq!(out.alpha, 0.5, "frame {i}");
        assert!(!out.clutch && out.commands[0].clutch == 0, "frame {i}");
        first.get_or_insert(pos(&out.commands[0]));
        last = Some(pos(&out.commands[0]));
    }
    let d = last.unwrap() - first.unwrap();
    assert!((d - Vector3::new(0.5 * 0.116, 0.0, 0.0)).norm() < 1e-3, "{d}");
}

#[test]
fn a_wrist_rotation_turns_the_end_effector_about_the_matching_robot_axis() {
    use nalgebra::{Rotation3, UnitQuaternion};
    // camera x -> robot x, camera -y (up) -> robot y, camera -z (towards the camera) -> robot z
    let cal = axis_calibration(3, 0.0005);
    for lock in [false, true] {
        let mut config = Config::default();
        config.rotation_filter.enabled = false;
        config.lock_orientation = lock;
        let home = config.wcf.home_rotation();
        let mut teleop = Teleop::new(config, Some(OperatorFrame::new(&cal)));
        let angle: f64 = 0.4;
        let mut last = None;
        for i in 0..=10 + SETTLE_FRAMES {
            // still while the hand settles, then the wrist turns about the camera's -z axis,
            // which the operator defined as robot z
            let k = i.saturating_sub(SETTLE_FRAMES);
            let r = Rotation3::from_axis_angle(&(-Vector3::z_axis()), angle * k as f64 / 10.0);
            let mut h = hand([0.0, 0.0, 0.7], 1.0, 1.5);
            let m = r.matrix();
            h.wrist_rot_cam = [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ];
            last = Some(teleop.step(&poses(Some(h), None), i as f64 / 30.0).commands[0]);
        }
        let q = last.unwrap().target_quat_wxyz;
        let got = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        let expected = if lock {
            home
        } else {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle) * home
        };
        assert!(
            got.angle_to(&expected) < 0.01,
            "lock={lock}: {:.3} rad from the expected orientation",
            got.angle_to(&expected)
        );
    }
}

#[test]
fn a_hand_just_acquired_drives_the_arm_only_once_settled_so_its_first_frame_moves_nothing() {
    use nalgebra::{Rotation3, UnitQuaternion};
    // The tracker's first frame after a detection is off (seen after a camera restart: the
    // wrist's orientation ~17° off, then steady): the origin must come from the steady hand.
    let cal = axis_calibration(5, 0.0005);
    let still = [0.0, 0.0, 0.7];
    let frame = |i: usize| {
        let mut h = hand(still, 1.0, 1.5);
        if i == 0 {
            h.wrist_cam_m = [0.02, 0.0, 0.7];
            let m = Rotation3::from_axis_angle(&Vector3::y_axis(), 17f64.to_radians());
            let m = m.matrix();
            h.wrist_rot_cam = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
        }
        h
    };
    let drift = |settle_s: f64| {
        let config = Config {
            settle_s,
            ..Config::default() // the filters on, as they run
        };
        // the arm is not where {wcf} would put it: the holds and the origin say where it is
        let at = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(0.45, 0.05, 0.20),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3) * config.wcf.home_rotation(),
        );
        let home = (at.translation.vector, at.rotation);
        let mut states = shared_types::arm::ArmStates {
            arm_count: 1,
            ..Default::default()
        };
        states.arms[0].set_ee_pose(&at);
        let mut teleop = Teleop::new(config, Some(OperatorFrame::new(&cal)));
        teleop.observe_arms(&states);
        let mut worst: (f64, f64) = (0.0, 0.0);
        for i in 0..30 {
            let c = teleop
                .step(&poses(Some(frame(i)), None), i as f64 / 30.0)
                .commands[0];
            let q = c.target_quat_wxyz;
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
            worst.0 = worst.0.max((pos(&c) - home.0).norm());
            worst.1 = worst.1.max(q.angle_to(&home.1).to_degrees());
            if settle_s > 0.0 && i < SETTLE_FRAMES {
                assert_eq!((c.mode, c.tracking), (CommandMode::Hold as u8, 1), "frame {i}");
            }
        }
        worst
    };
    let (metres, degrees) = drift(Config::default().settle_s);
    assert!(
        metres < 1e-9 && degrees < 1e-6,
        "the still hand's targets left the arm's pose by {:.2} mm, {degrees:.2}°",
        metres * 1e3
    );
    // the origin on the first frame (no settling), as before: the arm swings with the filters
    let (metres, degrees) = drift(0.0);
    assert!(
        degrees > 5.0 && metres > 1e-3,
        "without settling the first frame moves the arm: {:.2} mm, {degrees:.2}°",
        metres * 1e3
    );
}
