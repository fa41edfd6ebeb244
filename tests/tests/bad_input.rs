//! Bad input is refused before anything starts, with a message that says what is wrong: the
//! supervisor checks the whole configuration (numbers, paths, the calibration, the models'
//! checksums) before it launches a process, and the stages check their own flags and files.

use std::process::{Command, Output};
use std::time::{Duration, Instant};
use system_tests::{binary, scratch, Teleop};

fn run(bin: &str, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(binary(bin));
    c.args(args).env("RUST_LOG", "warn");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

/// Runs and expects a refusal (exit status 1; 2 for what clap refuses while parsing) with
/// `needle` in the error, quickly and without a panic.
fn refused(bin: &str, args: &[&str], env: &[(&str, &str)], needle: &str) {
    let start = Instant::now();
    let out = run(bin, args, env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(matches!(out.status.code(), Some(1 | 2)), "{bin} {args:?}: {err}");
    assert!(
        err.contains(needle),
        "{bin} {args:?}: expected {needle:?} in: {err}"
    );
    assert!(!err.contains("panicked"), "{bin} {args:?}: {err}");
    assert!(
        !err.contains("pipeline started"),
        "{bin} {args:?}: refused only after starting: {err}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(20),
        "{bin} {args:?} took {:?}",
        start.elapsed()
    );
}

#[test]
fn a_configuration_that_cannot_work_is_refused_before_any_stage_starts() {
    let dir = scratch("bad_config");
    for (name, toml, needle) in [
        ("rate_negative", "[camera]\nrate_hz = -30.0\n", "camera.rate_hz"),
        ("rate_zero", "[camera]\nrate_hz = 0.0\n", "camera.rate_hz"),
        ("rate_nan", "[camera]\nrate_hz = nan\n", "camera.rate_hz"),
        ("latency", "[arm]\nlatency_s = -1.0\n", "arm.latency_s"),
        ("threads_zero", "[pose]\nthreads = 0\n", "pose.threads"),
        ("threads_many", "[pose]\nthreads = 1000\n", "pose.threads"),
        (
            "status",
            "[supervisor]\nstatus_every_s = 0.0\n",
            "supervisor.status_every_s",
        ),
        ("typo", "[pose]\nvarient = \"mono\"\n", "varient"),
        ("variant", "[pose]\nvariant = \"stereo\"\n", "stereo"),
        (
            "bag",
            "[camera]\nsource = \"realsense-bag\"\nfile = \"/nonexistent/take1.bag\"\n",
            "/nonexistent/take1.bag, which does not exist",
        ),
        ("no_file", "[camera]\nsource = \"mcap\"\n", "camera.file"),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, toml).unwrap();
        let domain = format!("test_bad_{name}");
        refused(
            "teleop",
            &["run", "--config", path.to_str().unwrap(), "--seconds", "5"],
            &[("RGBD_TELEOP_DOMAIN", &domain)],
            needle,
        );
    }
    refused(
        "teleop",
        &["run", "--seconds", "-5"],
        &[],
        "--seconds must be a positive number",
    );
    refused(
        "teleop",
        &["run", "--seconds", "nan"],
        &[],
        "--seconds must be a positive number",
    );
    refused(
        "teleop",
        &["record", "--out", "/tmp/x.mcap", "--seconds", "0"],
        &[],
        "--seconds must be a positive number",
    );
    refused(
        "teleop",
        &["run", "--calibration", "/nonexistent/cal.json", "--seconds", "5"],
        &[],
        "cannot read the calibration /nonexistent/cal.json",
    );
}

#[test]
fn a_corrupt_hand_model_is_refused_against_the_set_up_checksums() {
    let real = stage_runtime::paths::home();
    let home = scratch("corrupt_model_home");
    for entry in ["onnxruntime-1.31.1", "data", "assets"] {
        std::os::unix::fs::symlink(real.join(entry), home.join(entry)).unwrap();
    }
    let models = home.join("models");
    std::fs::create_dir_all(&models).unwrap();
    for f in std::fs::read_dir(real.join("models")).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, models.join(f.file_name().unwrap())).unwrap();
    }
    let victim = models.join("hand_landmark_full.onnx");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xFF;
    std::fs::write(&victim, bytes).unwrap();
    refused(
        "teleop",
        &["run", "--seconds", "5"],
        &[
            ("RGBD_TELEOP_HOME", home.to_str().unwrap()),
            ("RGBD_TELEOP_DOMAIN", "test_bad_model"),
        ],
        "hand_landmark_full.onnx does not match the set-up's checksum",
    );
    // a part of the landmark model that precision `mixed` runs, missing: refused when mixed
    // is asked for, on any CPU (`auto` checks the parts only where it would run mixed: a CPU
    // with bf16)
    std::fs::copy(real.join("models/hand_landmark_full.onnx"), &victim).unwrap();
    std::fs::remove_file(models.join("hand_landmark_full.body.onnx")).unwrap();
    let mixed = home.join("mixed.toml");
    std::fs::write(&mixed, "[pose]\nprecision = \"mixed\"\n").unwrap();
    refused(
        "teleop",
        &["run", "--seconds", "5", "--config", mixed.to_str().unwrap()],
        &[
            ("RGBD_TELEOP_HOME", home.to_str().unwrap()),
            ("RGBD_TELEOP_DOMAIN", "test_bad_model"),
        ],
        "models/hand_landmark_full.body.onnx: run `scripts/setup.sh`",
    );
}

#[test]
fn the_stages_refuse_bad_flags_and_files_with_what_is_wrong() {
    // negative numbers are values, not flags, and are refused as values
    refused(
        "camera-node",
        &[
            "--source",
            "synthetic",
            "--rate",
            "-30",
            "--frames",
            "1",
            "--dump",
            "/tmp/x",
        ],
        &[],
        "--rate must be",
    );
    refused(
        "camera-node",
        &["--source=synthetic", "--rate=nan", "--frames=1", "--dump=/tmp/x"],
        &[],
        "--rate must be",
    );
    refused("camera-node", &["--source", "realsense-bag"], &[], "needs --file");
    refused(
        "camera-node",
        &[
            "--performance",
            "follow-wizard",
            "--task",
            "dual-arm",
            "--frames",
            "1",
            "--dump",
            "/tmp/x",
        ],
        &[],
        "give --constant-alpha",
    );
    refused(
        "teleop",
        &[
            "demo",
            "--task",
            "dual-arm",
            "--constant-alpha",
            "0.3",
            "--console",
            "off",
        ],
        &[],
        "dual-arm mode, whose one alpha",
    );
    refused(
        "arm-bridge",
        &["run", "--latency", "-1", "--seconds", "1"],
        &[],
        "--latency must be",
    );
    refused(
        "arm-bridge",
        &["run", "--start-ee", "0.3,nan,0.1", "--seconds", "1"],
        &[],
        "expected x,y,z",
    );
    refused(
        "arm-bridge",
        &["run", "--start-ee", "3,0,0", "--seconds", "1"],
        &[],
        "beyond the arm's reach",
    );
    // intrinsics that cannot describe the image
    let photo = stage_runtime::paths::data_dir().join("photos/handSrc.jpg");
    let photo = photo.to_str().unwrap();
    refused(
        "pose-node",
        &["infer", "--image", photo, "--intrinsics", "600,600,900,240"],
        &[],
        "outside the 640x480 image",
    );
    refused(
        "pose-node",
        &["infer", "--image", photo, "--intrinsics", "1e30,1e30,320,240"],
        &[],
        "not a lens's focal length",
    );
    refused(
        "pose-node",
        &["infer", "--image", photo, "--depth-scale", "-0.001"],
        &[],
        "--depth-scale must be",
    );
    // an image that declares 20000 x 20000 pixels is refused before it is decoded
    let dir = scratch("bad_images");
    let bomb = dir.join("bomb.png");
    let mut png = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR".to_vec();
    png.extend_from_slice(&20000u32.to_be_bytes());
    png.extend_from_slice(&20000u32.to_be_bytes());
    png.extend_from_slice(&[1, 0, 0, 0, 0, 0, 0, 0, 0]);
    png.resize(1 << 20, 0);
    std::fs::write(&bomb, png).unwrap();
    refused(
        "pose-node",
        &["infer", "--image", bomb.to_str().unwrap()],
        &[],
        "20000x20000: larger than 4096x4096",
    );
}

#[test]
fn a_stage_that_keeps_dying_is_restarted_with_backoff_then_left_down_with_its_error() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("dying_stage");
    let config = dir.join("teleop.toml");
    std::fs::write(
        &config,
        "[camera]\nsource = \"v4l2\"\ndevice = \"/dev/video97\"\n[supervisor]\ndomain = \"test_dying\"\nrestart_delay_s = 0.1\nmax_failures = 3\nstatus_every_s = 0.5\n",
    )
    .unwrap();
    let status = dir.join("status.jsonl");
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--status-jsonl",
        status.to_str().unwrap(),
        "--seconds",
        "12",
    ]);
    let line = run
        .wait_for(
            "failed 3 times in a row and is left down",
            Duration::from_secs(15),
        )
        .unwrap_or_else(|| panic!("the dying camera was not given up on: {:?}", run.seen));
    assert!(
        line.contains("no camera at /dev/video97"),
        "the last error is shown: {line}"
    );
    let restarts: Vec<&String> = run
        .seen
        .iter()
        .filter(|l| l.contains("camera-node restarted"))
        .collect();
    assert_eq!(restarts.len(), 3, "{:?}", run.seen);
    let code = run.child.wait().unwrap();
    assert!(code.success());
    let last: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(&status).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(last["stages"]["camera"]["health"], "down", "{last}");
    assert!(
        last["stages"]["camera"]["last_error"]
            .as_str()
            .unwrap()
            .contains("no camera at /dev/video97"),
        "{last}"
    );
    assert_eq!(last["stages"]["pose"]["health"], "running", "{last}");
}

#[test]
fn the_domain_comes_from_rgbd_teleop_domain_and_a_second_supervisor_is_refused() {
    let _one = system_tests::one_pipeline_at_a_time();
    let mut first = Teleop::start_with_env(
        &["run", "--seconds", "30"],
        &[("RGBD_TELEOP_DOMAIN", "test_env_domain")],
    );
    let started = first
        .wait_for("pipeline started", Duration::from_secs(15))
        .unwrap_or_else(|| panic!("the first supervisor starts: {:?}", first.seen));
    assert!(started.contains("domain test_env_domain"), "{started}");
    refused(
        "teleop",
        &["run", "--seconds", "5"],
        &[("RGBD_TELEOP_DOMAIN", "test_env_domain")],
        &format!(
            "another supervisor (pid {}) is running the pipeline on domain `test_env_domain`",
            first.child.id()
        ),
    );
}

#[test]
fn the_export_refuses_what_makes_no_dataset() {
    let dir = scratch("export_bad");
    // a real recording (written by the recorder's writer) in which nobody drove the arm
    let held = dir.join("held.mcap");
    let mut w = recording::McapWriter::create(&held, 0.001).unwrap();
    let mut cmds = shared_types::command::ArmCommands {
        arm_count: 1,
        ..Default::default()
    };
    let (fw, fh) = (64u32, 48u32);
    let color = vec![128u8; (fw * fh * 3) as usize];
    for i in 0..30u64 {
        let t = 1_000_000_000 + i * 33_000_000;
        cmds.header.capture_time_ns = t;
        w.write_commands(&cmds, t).unwrap();
        let header = shared_types::frame::FrameHeader {
            version: shared_types::MESSAGE_VERSION,
            sequence: i + 1,
            width: fw,
            height: fh,
            intrinsics: shared_types::frame::Intrinsics::d435_like(fw, fh),
            ..Default::default()
        };
        let view = shared_types::frame::FrameView {
            header: &header,
            color: &color,
            depth: None,
        };
        w.write_frame(&view, t).unwrap();
    }
    w.finish().unwrap();
    let full = dir.join("full");
    std::fs::create_dir_all(&full).unwrap();
    std::fs::write(full.join("something"), "x").unwrap();
    let out = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let held = held.to_str().unwrap();
    refused(
        "teleop",
        &["export", "lerobot", "--out", full.to_str().unwrap(), held],
        &[],
        "exists and is not empty",
    );
    refused(
        "teleop",
        &["export", "lerobot", "--out", &out("a"), "--fps", "0", held],
        &[],
        "--fps must be 1..240",
    );
    refused(
        "teleop",
        &["export", "lerobot", "--out", &out("b"), "/nonexistent/take.mcap"],
        &[],
        "/nonexistent/take.mcap",
    );
    refused(
        "teleop",
        &["export", "lerobot", "--out", &out("c"), held],
        &[],
        "no command drove the arm",
    );
}

#[test]
fn a_handed_over_stage_configuration_with_a_typo_or_a_bad_value_is_refused_by_the_stage() {
    let dir = scratch("bad_handover");
    let file = |name: &str, json: &str| {
        let path = dir.join(name);
        std::fs::write(&path, json).unwrap();
        path.to_str().unwrap().to_owned()
    };
    // every stage reads its configuration with unknown keys refused, naming the key and file
    let typo = file("pose.json", r#"{"variant":"depth","modle":"full"}"#);
    refused(
        "pose-node",
        &["run", "--stage-config", &typo],
        &[],
        "unknown field `modle`",
    );
    refused("pose-node", &["run", "--stage-config", &typo], &[], "pose.json");
    let typo = file("arm.json", r#"{"backend":"sim","latncy_s":0.5}"#);
    refused(
        "arm-bridge",
        &["run", "--stage-config", &typo],
        &[],
        "unknown field `latncy_s`",
    );
    let typo = file("camera.json", r#"{"source":"synthetic","rate":15}"#);
    refused(
        "camera-node",
        &["--stage-config", &typo],
        &[],
        "unknown field `rate`",
    );
    let typo = file("corr.json", r#"{"dual_arms":true}"#);
    refused(
        "correspondence-node",
        &["run", "--stage-config", &typo],
        &[],
        "unknown field `dual_arms`",
    );
    // the ranges the flags enforce hold for a file too
    let threads = file("threads.json", r#"{"variant":"depth","threads":40}"#);
    refused(
        "pose-node",
        &["run", "--stage-config", &threads],
        &[],
        "threads = 40",
    );
    let missing = dir.join("none.json");
    refused(
        "arm-bridge",
        &["run", "--stage-config", missing.to_str().unwrap()],
        &[],
        "cannot read the stage configuration",
    );
}
