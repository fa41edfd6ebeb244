//! The operator console with the real pipeline: the demo serves it; its state and its three
//! views are real, changing pictures; the page renders in a real browser (Debian's
//! chromium-headless-shell, driven by Playwright, which downloads no browser); and the wizard,
//! clicked through in that browser while the scripted operator follows its prompts, saves a
//! calibration whose fit is the CLI's on the same strokes.

use std::process::Command;
use std::time::{Duration, Instant};
use system_tests::{
    binary, console_script, http_get, image_difference as difference, image_stats as stats, scratch,
    tools_python, Teleop,
};

/// A view, fetched and decoded (by OpenCV, through pose-node's image loader).
fn view(addr: &str, name: &str, dir: &std::path::Path) -> pose_node::image::OwnedRgb {
    let (status, body) = http_get(addr, &format!("/api/view/{name}.jpg")).unwrap();
    assert_eq!(status, 200, "{name}: {}", String::from_utf8_lossy(&body));
    let path = dir.join(format!("{name}.jpg"));
    std::fs::write(&path, &body).unwrap();
    pose_node::image::load_rgb(&path).unwrap_or_else(|e| panic!("{name}.jpg is not a JPEG: {e}"))
}

fn wait_state(
    addr: &str,
    timeout: Duration,
    ready: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let start = Instant::now();
    loop {
        if let Ok((200, body)) = http_get(addr, "/api/state") {
            if let Ok(v) = serde_json::from_slice::<serde_json::Value>(&body) {
                if ready(&v) {
                    return v;
                }
            }
        }
        assert!(start.elapsed() < timeout, "the console's state never got ready");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn the_demo_serves_a_console_with_live_views_and_state_that_a_browser_renders() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("console_demo");
    let config = dir.join("teleop.toml");
    std::fs::write(&config, "[supervisor]\ndomain = \"test_console_demo\"\n").unwrap();
    let addr = "127.0.0.1:7181";
    let mut demo = Teleop::start(&[
        "demo",
        "--config",
        config.to_str().unwrap(),
        "--console",
        addr,
        "--record",
        dir.join("demo.mcap").to_str().unwrap(),
    ]);
    demo.wait_for(&format!("console on http://{addr}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", demo.seen));
    let state = wait_state(addr, Duration::from_secs(30), |s| {
        s["stages"]["pose"]["rate_hz"].as_f64().unwrap_or(0.0) > 5.0 && s["end_to_end_ms"]["p50"].is_number()
    });
    for stage in ["camera", "pose", "correspondence", "arm"] {
        let st = &state["stages"][stage];
        assert_eq!(st["alive"], true, "{stage}: {state}");
        assert!(
            st["pid"].as_u64().is_some() && st["rate_hz"].as_f64().is_some() && st["restarts"] == 0,
            "{stage}: {state}"
        );
    }
    for key in [
        "alpha",
        "clutch",
        "gripper",
        "right_hand_tracked",
        "calibration_id",
    ] {
        assert!(!state[key].is_null(), "{key} missing: {state}");
    }
    assert!(
        state["latency_ms"]["end_to_end"]["p50"].as_f64().is_some(),
        "{state}"
    );
    assert!(state["latency_ms"]["pose"]["p99"].as_f64().is_some(), "{state}");
    // The three views: real pictures that change while the demo runs (the arm moves once the
    // operator frame is calibrated and the task begins).
    wait_state(addr, Duration::from_secs(60), |s| {
        s["calibration_id"].as_str().is_some_and(|c| c != "none") && s["operator_phase"] == "reach"
    });
    let first: Vec<_> = ["operator", "wrist", "tripod"]
        .iter()
        .map(|v| view(addr, v, &dir))
        .collect();
    std::thread::sleep(Duration::from_secs(4));
    let second: Vec<_> = ["operator", "wrist", "tripod"]
        .iter()
        .map(|v| view(addr, v, &dir))
        .collect();
    for (i, name) in ["operator", "wrist", "tripod"].iter().enumerate() {
        let (a, b) = (&first[i], &second[i]);
        let (mean, sd) = stats(&a.data);
        assert!(
            sd > 10.0 && mean > 10.0 && mean < 245.0,
            "{name} looks blank: mean {mean:.0}, sd {sd:.0}"
        );
        assert_eq!((a.width, a.height), (b.width, b.height));
        let d = difference(&a.data, &b.data);
        eprintln!(
            "{name}: {}x{}, mean {mean:.0}, sd {sd:.0}, changed by {d:.2} per byte in 4 s",
            a.width, a.height
        );
        assert!(d > 0.05, "the {name} view did not change in 4 s ({d})");
    }
    assert_eq!((first[0].width, first[0].height), (640, 480));
    assert_eq!((first[1].width, first[1].height), (320, 240));
    // The page, in a real browser.
    let shot = dir.join("console.png");
    let out = Command::new(tools_python())
        .arg(console_script("page.py"))
        .arg(format!("http://{addr}/"))
        .arg(&shot)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the page did not render: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let rendered: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        rendered["sizes"],
        serde_json::json!([[640, 480], [320, 240], [320, 240]]),
        "{rendered}"
    );
    assert!(
        std::fs::metadata(&shot).unwrap().len() > 50_000,
        "a screenshot with pictures in it"
    );
    let status = demo.child.wait().unwrap();
    demo.drain();
    assert!(status.success(), "{:?}", demo.seen);
    // a minute of raw RGB-D is about a gigabyte: do not leave it behind
    let _ = std::fs::remove_file(dir.join("demo.mcap"));
}

#[test]
fn the_wizard_clicked_in_a_browser_calibrates_as_the_cli_does_on_the_same_strokes() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("console_wizard");
    let config = dir.join("teleop.toml");
    std::fs::write(&config, "[supervisor]\ndomain = \"test_console_wizard\"\n").unwrap();
    let addr = "127.0.0.1:7182";
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--console",
        addr,
        "--seconds",
        "120",
    ]);
    run.wait_for(&format!("console on http://{addr}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", run.seen));
    wait_state(addr, Duration::from_secs(30), |s| {
        s["stages"]["pose"]["rate_hz"].as_f64().unwrap_or(0.0) > 5.0
    });
    let out = Command::new(tools_python())
        .arg(console_script("wizard.py"))
        .arg(format!("http://{addr}"))
        .arg(dir.join("console-wizard.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the wizard failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let wizard: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(wizard["phase"], "done", "{wizard}");
    let saved = std::path::PathBuf::from(wizard["path"].as_str().unwrap());
    let strokes = saved.with_extension("strokes.json");
    assert!(
        strokes.is_file(),
        "the strokes are saved beside the calibration: {}",
        strokes.display()
    );
    // The CLI on the same strokes: the same fit, number for number.
    let cli = dir.join("cli.json");
    let out = Command::new(binary("correspondence-node"))
        .args(["calibrate", "--samples"])
        .arg(&strokes)
        .arg("--out")
        .arg(&cli)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let a: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&saved).unwrap()).unwrap();
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cli).unwrap()).unwrap();
    assert_eq!(a, b, "the wizard's calibration and the CLI's differ");
    assert_eq!(
        wizard["calibration_id"],
        format!("{:016x}", a["id"].as_u64().unwrap())
    );
    for r in a["inlier_ratio"].as_array().unwrap() {
        assert!(r.as_f64().unwrap() > 0.8, "{a}");
    }
    // and the correspondence uses it at once
    let state = wait_state(addr, Duration::from_secs(10), |s| {
        s["calibration_id"] == wizard["calibration_id"]
    });
    assert!(state["calibration"]["inlier_ratio"].is_array(), "{state}");
    run.signal(rustix::process::Signal::TERM);
    let _ = run.child.wait();
}
