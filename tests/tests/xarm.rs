//! The xArm backend against UFACTORY's own software (no robot here): the bridge's command
//! frames byte for byte against the vendor SDK's encoder, its report parser against reports
//! built with the SDK's report structures, the vendor SDK driving `arm-bridge serve-xarm`, and
//! the whole pipeline (`teleop demo` with `arm.backend = "xarm"`) driving the simulated arm
//! through the xArm protocol.

use arm_bridge::xarm::protocol::{request, Frame, Report, ServoPose};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::{binary, kill, run_tools_script};

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn sdk() -> serde_json::Value {
    run_tools_script("xarm", "sdk_frames.py", &[])
}

#[test]
fn command_frames_are_byte_for_byte_the_vendor_sdks() {
    let sdk = sdk();
    let pose = ServoPose {
        xyz_mm: [312.5, -20.25, 180.0],
        rpy_rad: [3.1, 0.05, -0.3],
    };
    let ours: Vec<(&str, (u8, Vec<u8>))> = vec![
        ("motion_enable", request::motion_enable(true)),
        ("set_mode_1", request::set_mode(1)),
        ("set_state_0", request::set_state(0)),
        ("set_state_4", request::set_state(4)),
        ("clean_error", request::clean_error()),
        ("clean_warn", request::clean_warn()),
        ("get_error", request::get_error()),
        ("servo_cartesian", request::servo_cartesian(&pose, 200.0, 2000.0)),
        ("gripper_enable", request::gripper_enable(true)),
        ("gripper_mode_0", request::gripper_mode(0)),
        ("gripper_speed_3000", request::gripper_speed(3000)),
        ("gripper_position_425", request::gripper_position(425)),
    ];
    for (i, (name, (register, payload))) in ours.into_iter().enumerate() {
        let theirs = unhex(
            sdk["frames"][name]
                .as_str()
                .unwrap_or_else(|| panic!("{name} missing")),
        );
        // the SDK numbers its transactions from 1, one per call
        let frame = Frame {
            transaction: i as u16 + 1,
            protocol: 2,
            register,
            payload,
        };
        assert_eq!(frame.encode(), theirs, "{name}");
    }
}

#[test]
fn the_report_parser_reads_reports_built_by_the_vendor_sdk() {
    let sdk = sdk();
    let v = &sdk["reports"]["values"];
    let f32s = |k: &str| -> Vec<f32> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect()
    };
    for port in ["30001", "30002", "30003"] {
        let bytes = unhex(sdk["reports"]["frames"][port].as_str().unwrap());
        let r = Report::parse(&bytes).unwrap_or_else(|e| panic!("port {port}: {e}"));
        assert_eq!(r.state as u64, v["state"].as_u64().unwrap(), "{port}");
        assert_eq!(r.mode as u64, v["mode"].as_u64().unwrap(), "{port}");
        assert_eq!(r.cmd_num as u64, v["cmd_num"].as_u64().unwrap(), "{port}");
        assert_eq!(r.joints.to_vec(), f32s("joints"), "{port}");
        assert_eq!(r.pose.to_vec(), f32s("pose"), "{port}");
        if port == "30003" {
            // the real-time report carries no error codes
            assert_eq!((r.error_code, r.warn_code), (0, 0));
        } else {
            assert_eq!(r.error_code as u64, v["error_code"].as_u64().unwrap(), "{port}");
            assert_eq!(r.warn_code as u64, v["warn_code"].as_u64().unwrap(), "{port}");
            assert_eq!(
                r.motor_enable as u64,
                v["motor_enable"].as_u64().unwrap(),
                "{port}"
            );
        }
    }
    // and a frame cut short is an error, not a wrong report
    let bytes = unhex(sdk["reports"]["frames"]["30001"].as_str().unwrap());
    assert!(Report::parse(&bytes[..100]).is_err());
}

/// `arm-bridge serve-xarm` on ports shifted by `offset`, stopped (SIGTERM) on drop.
struct Served {
    child: Child,
    json: std::path::PathBuf,
}

impl Served {
    fn start(offset: u16, extra: &[&str]) -> Self {
        let json = std::env::temp_dir().join(format!("rgbd_teleop_serve_xarm_{offset}.json"));
        let _ = std::fs::remove_file(&json);
        let child = Command::new(binary("arm-bridge"))
            .args(["serve-xarm", "--port-offset", &offset.to_string(), "--json"])
            .arg(&json)
            .args(extra)
            .env("RUST_LOG", "info")
            .env("RGBD_TELEOP_DOMAIN", format!("test_xarm_{offset}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("serve-xarm starts");
        // ready when its control port answers
        let start = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", 502 + offset)).is_err() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "serve-xarm did not listen"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        Self { child, json }
    }

    /// Stops it and reads what it wrote.
    fn stop(mut self) -> serde_json::Value {
        kill(self.child.id(), rustix::process::Signal::TERM);
        let _ = self.child.wait();
        let text = std::fs::read_to_string(&self.json).expect("serve-xarm wrote its summary");
        serde_json::from_str(&text).unwrap()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        kill(self.child.id(), rustix::process::Signal::KILL);
        let _ = self.child.wait();
    }
}

#[test]
fn the_vendor_sdk_drives_the_simulated_arm_behind_serve_xarm() {
    let served = Served::start(21000, &[]);
    let out = run_tools_script("xarm", "sdk_drive.py", &["21000"]);
    assert_eq!(out["axis"], 7, "{out}");
    for k in [
        "motion_enable",
        "set_mode",
        "set_state",
        "gripper_enable",
        "gripper_set",
    ] {
        assert_eq!(out[k], 0, "{k}: {out}");
    }
    assert_eq!(out["servo_codes"], serde_json::json!([0]), "{out}");
    let err = out["error"].as_f64().unwrap();
    assert!(
        err < 5.0,
        "the arm ended {err:.1} mm from the servo target: {out}"
    );
    let moved = out["end"][0].as_f64().unwrap() - out["start"][0].as_f64().unwrap();
    assert!((moved - 50.0).abs() < 5.0, "moved {moved:.1} mm along x: {out}");
    let g = out["gripper_position"].as_f64().unwrap();
    assert!(
        (g - 300.0).abs() < 60.0,
        "gripper at {g} after set_gripper_position(300): {out}"
    );
    let summary = served.stop();
    assert!(summary["servo_frames"].as_u64().unwrap() >= 100, "{summary}");
    assert_eq!(summary["unknown_registers"], serde_json::json!([]), "{summary}");
}

#[test]
fn teleop_demo_drives_serve_xarm_through_the_xarm_backend() {
    let offset = 22000u16;
    let [x, y, z] = teleop::demo::DEMO_START_EE_M;
    let start_ee = format!("{x},{y},{z}");
    let served = Served::start(offset, &["--start-ee", &start_ee]);
    let dir = system_tests::scratch("xarm_demo");
    let config = dir.join("xarm.toml");
    std::fs::write(
        &config,
        format!(
            "[supervisor]\ndomain = \"test_xarm_demo\"\n[arm]\nbackend = \"xarm\"\nxarm_host = \"127.0.0.1\"\nxarm_port_offset = {offset}\n"
        ),
    )
    .unwrap();
    let record = dir.join("demo.mcap");
    let video = dir.join("demo.mp4");
    let out = Command::new(binary("teleop"))
        .args(["demo", "--console", "off", "--config"])
        .arg(&config)
        .arg("--record")
        .arg(&record)
        .arg("--video")
        .arg(&video)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // the run as a video: operator beside tripod, 640x240 H.264, 10 frames a second
    let v = run_tools_script("lerobot", "video_frames.py", &[video.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(640), Some(240)),
        "{v}"
    );
    assert_eq!(v["codec"], "h264", "{v}");
    assert!(
        v["frames"].as_u64().unwrap() >= 100,
        "a video of the whole demo at 10 Hz: {v}"
    );
    let demo: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let summary = served.stop();
    // the simulation behind the protocol, not the bridge, says what happened
    assert!(
        summary["servo_frames"].as_u64().unwrap() > 2000,
        "servo frames: {summary}"
    );
    let cube = summary["cube_moved_m"].as_f64().unwrap();
    assert!(
        cube > 0.01,
        "the cube moved {cube:.3} m in the simulated arm: {summary}\n{demo:#}"
    );
    assert!(
        demo["right_hand_tracking_rate"].as_f64().unwrap() > 0.9,
        "{demo:#}"
    );
}
