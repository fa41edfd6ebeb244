//! The rgbd_teleop Python package (python/) against the Rust message contract and a running
//! pipeline: every ctypes mirror matches its Rust struct (size, alignment, each field's
//! offset, the iceoryx2 type name); the examples read hand poses and arm state from a running
//! `teleop run`, and a policy takes the arm over with the supervisor's say-so, moves it and
//! gives it back.

use iceoryx2::prelude::ZeroCopySend;
use shared_types::arm::{ArmState, ArmStates, CommandCounts, ObjectPose};
use shared_types::command::{ArmCommand, ArmCommands};
use shared_types::control::SupervisorRequest;
use shared_types::hands::{HandPose, HandPoses};
use shared_types::message::{MessageHeader, StageStamps};
use std::mem::{align_of, offset_of, size_of};
use std::process::Command;
use std::time::Duration;
use system_tests::Teleop;

fn python() -> std::path::PathBuf {
    let p = stage_runtime::paths::home().join("venv-python/bin/python");
    assert!(p.is_file(), "{} missing: run scripts/setup.sh", p.display());
    p
}

fn repo() -> std::path::PathBuf {
    system_tests::manifest_dir().join("..")
}

/// The struct's Rust layout: (size, align, [(field, offset)]).
macro_rules! layout {
    ($t:ty, [$($f:ident),* $(,)?]) => {
        (stringify!($t), size_of::<$t>(), align_of::<$t>(), vec![$((stringify!($f), offset_of!($t, $f))),*])
    };
}

/// The iceoryx2 type name of `T`.
fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: type_name only returns the name given in #[type_name(...)]; calling it has no
    // precondition (the trait is unsafe to implement, not to call).
    unsafe { <T as ZeroCopySend>::type_name() }
}

#[test]
fn the_python_mirrors_match_the_rust_messages_field_by_field() {
    let out = Command::new(python())
        .arg(repo().join("python/rgbd_teleop/messages.py"))
        .output()
        .unwrap();
    let py: serde_json::Value = system_tests::json_of(&out);
    let rust = [
        layout!(StageStamps, [publish_ns]),
        layout!(
            MessageHeader,
            [
                version,
                reserved,
                camera_epoch,
                frame_sequence,
                capture_time_ns,
                stamps
            ]
        ),
        layout!(
            HandPose,
            [
                present,
                mediapipe_label,
                depth_source,
                rotation_valid,
                reserved,
                handedness_score,
                presence,
                detection_score,
                wrist_confidence,
                keypoints_px,
                world_m,
                wrist_cam_m,
                wrist_rot_cam
            ]
        ),
        layout!(HandPoses, [header, image_width, image_height, left, right]),
        layout!(
            ArmCommand,
            [
                mode,
                frame,
                clutch,
                tracking,
                origin_resets,
                target_pos_m,
                target_quat_wxyz,
                gripper,
                alpha,
                calibration_id
            ]
        ),
        layout!(ArmCommands, [header, arm_count, bridge_session, arms]),
        layout!(
            ArmState,
            [
                status,
                joint_count,
                reserved,
                error_code,
                warning_code,
                joint_pos_rad,
                ee_pos_m,
                ee_quat_wxyz,
                gripper,
                tracking_error_m,
                clamped_m,
                bridge_session,
                applied_frame_sequence
            ]
        ),
        layout!(CommandCounts, [applied, held, rejected]),
        layout!(ObjectPose, [pos_m, quat_wxyz]),
        layout!(
            ArmStates,
            [
                header,
                controller_time_ns,
                arm_count,
                object_count,
                arms,
                objects,
                counts,
                last_rejection,
                backend,
                fault
            ]
        ),
        layout!(
            SupervisorRequest,
            [header, kind, stage, reserved, request_id, task]
        ),
    ];
    assert_eq!(
        py.as_object().unwrap().len(),
        rust.len(),
        "a struct on one side only"
    );
    for (name, size, align, fields) in rust {
        let p = &py[name];
        assert_eq!(p["size"], size, "{name} size");
        assert_eq!(p["align"], align, "{name} alignment");
        let offsets = p["offsets"].as_object().unwrap();
        assert_eq!(
            offsets.len(),
            fields.len(),
            "{name}: a field on one side only: {offsets:?}"
        );
        for (f, o) in fields {
            assert_eq!(offsets[f], o, "{name}.{f}");
        }
    }
    assert_eq!(py["HandPoses"]["type_name"], type_name::<HandPoses>());
    assert_eq!(py["ArmCommands"]["type_name"], type_name::<ArmCommands>());
    assert_eq!(py["ArmStates"]["type_name"], type_name::<ArmStates>());
    assert_eq!(
        py["SupervisorRequest"]["type_name"],
        type_name::<SupervisorRequest>()
    );
}

fn example(name: &str, args: &[&str], domain: &str) -> serde_json::Value {
    let out = Command::new(python())
        .arg(repo().join("python/examples").join(name))
        .args(args)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{name}: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{name}: {e}: {stdout}"))
}

#[test]
fn the_python_examples_watch_the_pipeline_and_a_policy_takes_the_arm_over() {
    let domain = "test_python_examples";
    let mut teleop = Teleop::start_with_env(
        &["run", "--console", "off", "--seconds", "120"],
        &[("RGBD_TELEOP_DOMAIN", domain)],
    );
    teleop
        .wait_for("pipeline started", Duration::from_secs(30))
        .unwrap_or_else(|| panic!("teleop did not start: {:?}", teleop.seen));
    std::thread::sleep(Duration::from_secs(4));
    let w = example("watch.py", &["--seconds", "3"], domain);
    assert!(w["hand_messages"].as_u64().unwrap() >= 45, "{w}");
    assert!(w["right_hand_seen"].as_u64().unwrap() >= 30, "{w}");
    assert!(w["arm_states"].as_u64().unwrap() >= 30, "{w}");
    assert_eq!(w["rejected"], 0, "{w}");
    // A stray script publishing commands while the correspondence does is refused, naming it.
    let out = Command::new(python())
        .arg("-c")
        .arg("from rgbd_teleop import transport as t, messages as m\nt.Node().publisher(m.ArmCommands)")
        .env("PYTHONPATH", repo().join("python"))
        .env("RGBD_TELEOP_DOMAIN", domain)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "a second command writer from Python: {err}"
    );
    assert!(
        err.contains("StreamTaken")
            && err.contains("(correspondence-node)")
            && err.contains("teleop hand-over"),
        "{err}"
    );
    let p = example("policy.py", &["--dy", "0.03", "--seconds", "3"], domain);
    let moved = p["furthest_sideways_m"].as_f64().unwrap();
    assert!(
        moved > 0.02,
        "the arm moved {moved:.3} m of the policy's 0.03: {p}"
    );
    assert!(p["applied_during"].as_u64().unwrap() >= 60, "{p}");
    for line in ["handed over to an external program", "takes the arm back"] {
        assert!(
            teleop.wait_for(line, Duration::from_secs(5)).is_some(),
            "no {line:?} from the supervisor: {:?}",
            teleop.seen
        );
    }
}
