//! The operator console with the real pipeline: the demo serves it; its state and its three
//! views are real, changing pictures; the page renders in a real browser (Debian's
//! chromium-headless-shell, driven by Playwright, which downloads no browser); and the wizard,
//! clicked through in that browser while the scripted operator follows its prompts, saves a
//! calibration whose fit is the CLI's on the same strokes.

use std::process::Command;
use std::time::{Duration, Instant};
use system_tests::{
    binary, console_script, console_urls, http_get, image_difference as difference, image_stats as stats,
    scratch, tools_python, Teleop,
};

/// A view, fetched (with the viewer's token: looking is all it needs) and decoded (by OpenCV,
/// through pose-node's image loader).
fn view(addr: &str, token: &str, name: &str, dir: &std::path::Path) -> pose_node::image::OwnedRgb {
    let (status, body) = http_get(addr, &format!("/api/view/{name}.jpg"), token).unwrap();
    assert_eq!(status, 200, "{name}: {}", String::from_utf8_lossy(&body));
    let path = dir.join(format!("{name}.jpg"));
    std::fs::write(&path, &body).unwrap();
    pose_node::image::load_rgb(&path).unwrap_or_else(|e| panic!("{name}.jpg is not a JPEG: {e}"))
}

fn wait_state(
    addr: &str,
    token: &str,
    timeout: Duration,
    ready: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let start = Instant::now();
    loop {
        if let Ok((200, body)) = http_get(addr, "/api/state", token) {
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

/// `teleop run` on `domain` for `seconds` with its console on `addr` (loopback): the run and
/// the line where it said where its console is.
fn run_with_console(dir: &std::path::Path, domain: &str, addr: &str, seconds: u32) -> (Teleop, String) {
    let config = dir.join("teleop.toml");
    std::fs::write(&config, format!("[supervisor]\ndomain = \"{domain}\"\n")).unwrap();
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--console",
        addr,
        "--seconds",
        &seconds.to_string(),
    ]);
    let line = run
        .wait_for(&format!("console on http://{addr}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", run.seen));
    (run, line)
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
    let line = demo
        .wait_for(&format!("console on http://{addr}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", demo.seen));
    let (url, token, _, viewer) = console_urls(&line);
    let state = wait_state(addr, &token, Duration::from_secs(30), |s| {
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
    wait_state(addr, &token, Duration::from_secs(60), |s| {
        s["calibration_id"].as_str().is_some_and(|c| c != "none") && s["operator_phase"] == "reach"
    });
    let first: Vec<_> = ["operator", "wrist", "tripod"]
        .iter()
        .map(|v| view(addr, &viewer, v, &dir))
        .collect();
    std::thread::sleep(Duration::from_secs(4));
    let second: Vec<_> = ["operator", "wrist", "tripod"]
        .iter()
        .map(|v| view(addr, &viewer, v, &dir))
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
        .arg(&url)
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
    let addr = "127.0.0.1:7182";
    let (mut run, line) = run_with_console(&dir, "test_console_wizard", addr, 120);
    let (url, token, _, _) = console_urls(&line);
    wait_state(addr, &token, Duration::from_secs(30), |s| {
        s["stages"]["pose"]["rate_hz"].as_f64().unwrap_or(0.0) > 5.0
    });
    let out = Command::new(tools_python())
        .arg(console_script("wizard.py"))
        .arg(&url)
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
    let state = wait_state(addr, &token, Duration::from_secs(10), |s| {
        s["calibration_id"] == wizard["calibration_id"]
    });
    assert!(state["calibration"]["inlier_ratio"].is_array(), "{state}");
    run.signal(rustix::process::Signal::TERM);
    let _ = run.child.wait();
}

/// The stages' pids in a console state.
fn pids(state: &serde_json::Value) -> Vec<u64> {
    ["camera", "pose", "correspondence", "arm"]
        .iter()
        .map(|s| state["stages"][*s]["pid"].as_u64().unwrap_or(0))
        .collect()
}

#[test]
fn only_the_operator_gets_in_neither_another_page_nor_another_host() {
    use system_tests::http;
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("console_access");
    let domain = "test_console_access";
    let addr = "127.0.0.1:7184";
    let (mut run, line) = run_with_console(&dir, domain, addr, 150);
    let (url, token, viewer_url, viewer) = console_urls(&line);
    assert_ne!(token, viewer);
    let before = wait_state(addr, &token, Duration::from_secs(30), |s| {
        pids(s).iter().all(|p| *p > 0) && s["stages"]["pose"]["rate_hz"].as_f64().unwrap_or(0.0) > 5.0
    });
    // `teleop console-url` prints the running console's URLs
    for (flag, want) in [(None, &url), (Some("--viewer"), &viewer_url)] {
        let out = Command::new(binary("teleop"))
            .args(["console-url", "--domain", domain])
            .args(flag)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), want.as_str());
    }
    let bearer = format!("Bearer {token}");
    let viewer_bearer = format!("Bearer {viewer}");
    let json = ("Content-Type", "application/json");
    let own_origin = format!("http://{addr}");
    let upgrade: [(&str, &str); 4] = [
        ("Upgrade", "websocket"),
        ("Connection", "Upgrade"),
        ("Sec-WebSocket-Version", "13"),
        ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="),
    ];
    let status = |method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]| {
        http(addr, method, path, headers, body).unwrap().0
    };
    // no token: 401 and nothing else, the page only saying how to get in
    for path in ["/api/state", "/api/view/operator.jpg", "/ws"] {
        assert_eq!(status("GET", path, &[], b""), 401, "{path}");
    }
    let (code, _, page) = http(addr, "GET", "/", &[], b"").unwrap();
    assert_eq!(code, 401);
    assert!(String::from_utf8_lossy(&page).contains("teleop console-url"));
    assert_eq!(status("POST", "/api/restart/arm", &[json], b"{}"), 401);
    assert_eq!(
        status("GET", "/api/state", &[("Authorization", "Bearer 0123")], b""),
        401,
        "a wrong token"
    );
    // the token: state and views; a script needs no Origin
    assert_eq!(
        status("GET", "/api/state", &[("Authorization", &bearer)], b""),
        200
    );
    // a foreign Host (DNS rebinding) is refused whatever the token
    for host in ["evil.example:7184", "127.0.0.1.nip.io:7184"] {
        let code = status(
            "GET",
            "/api/state",
            &[("Authorization", &bearer), ("Host", host)],
            b"",
        );
        assert_eq!(code, 421, "{host}");
    }
    // a foreign Origin on an action and on the upgrade: 403
    for origin in ["http://evil.example", "http://127.0.0.1:7185", "null"] {
        let o = ("Origin", origin);
        let code = status(
            "POST",
            "/api/restart/arm",
            &[("Authorization", &bearer), json, o],
            b"{}",
        );
        assert_eq!(code, 403, "POST from {origin}");
        let mut h = vec![("Authorization", bearer.as_str()), o];
        h.extend(upgrade);
        assert_eq!(status("GET", "/ws", &h, b""), 403, "upgrade from {origin}");
    }
    // the console's own origin upgrades
    let mut h = vec![
        ("Authorization", bearer.as_str()),
        ("Origin", own_origin.as_str()),
    ];
    h.extend(upgrade);
    assert_eq!(status("GET", "/ws", &h, b""), 101);
    // actions only as POST with a JSON body
    for ct in ["text/plain", "application/x-www-form-urlencoded"] {
        let code = status(
            "POST",
            "/api/restart/arm",
            &[("Authorization", &bearer), ("Content-Type", ct)],
            b"a=b",
        );
        assert_eq!(code, 415, "{ct}");
    }
    assert_eq!(
        status("GET", "/api/restart/arm", &[("Authorization", &bearer)], b""),
        405,
        "no action by GET"
    );
    // the viewer's token looks and cannot act
    assert_eq!(
        status("GET", "/api/state", &[("Authorization", &viewer_bearer)], b""),
        200
    );
    let code = status(
        "POST",
        "/api/restart/arm",
        &[("Authorization", &viewer_bearer), json],
        b"{}",
    );
    assert_eq!(code, 403);
    // the token URL opens a session: an HttpOnly, SameSite=Strict cookie, and back to `/`
    let path = &url[url.find("/?").unwrap()..];
    let (code, head, _) = http(addr, "GET", path, &[], b"").unwrap();
    assert_eq!(code, 303, "{head}");
    let head = head.to_ascii_lowercase();
    assert!(head.contains("location: /\r\n"), "{head}");
    assert!(
        head.contains(&format!(
            "set-cookie: rgbd_teleop_7184={token}; path=/; httponly; samesite=strict"
        )),
        "{head}"
    );
    // A page of another origin in a real browser, before and after the operator opened the
    // console in the same profile.
    let report = system_tests::run_tools_script("console", "foreign.py", &[&url, "7185"]);
    eprintln!("{report:#}");
    for when in ["without_cookie", "with_cookie"] {
        let r = &report[when];
        assert_eq!(r["ws_open"], false, "{when}: {r}");
        assert_eq!(r["ws_messages"], 0, "{when}: {r}");
        assert_eq!(r["img"], "error", "{when}: the operator camera as an image: {r}");
        // fetch: CORS refuses to read; no-cors gets an opaque answer (nothing readable)
        assert!(r["reads"]["cors"]["error"].is_string(), "{when}: {r}");
        assert_eq!(r["reads"]["no-cors"]["type"], "opaque", "{when}: {r}");
        assert_eq!(r["reads"]["no-cors"]["body"], 0, "{when}: {r}");
    }
    assert_eq!(
        report["operator_address_bar"],
        format!("http://{addr}/"),
        "the token left the address bar"
    );
    assert_eq!(
        report["cookies"],
        serde_json::json!([{"name": "rgbd_teleop_7184", "httpOnly": true, "sameSite": "Strict"}])
    );
    assert_eq!(report["operator_page_live"], true);
    // and nothing the other page pressed happened: the same stages (no restart, no swap), no
    // wizard
    let after = wait_state(addr, &token, Duration::from_secs(5), |_| true);
    assert_eq!(pids(&after), pids(&before), "{after}");
    for stage in ["camera", "pose", "correspondence", "arm"] {
        assert_eq!(after["stages"][stage]["restarts"], 0, "{stage}: {after}");
    }
    let w = &after["wizard"];
    assert!(
        w.is_null() || (w["phase"] == "idle" && w["request_id"] == 0),
        "the wizard was started: {w}"
    );
    // the operator's token acts (the one request of this test that may)
    let code = status(
        "POST",
        "/api/restart/correspondence",
        &[("Authorization", &bearer), json],
        b"{}",
    );
    assert_eq!(code, 202);
    let old = pids(&after)[2];
    wait_state(addr, &token, Duration::from_secs(10), |s| {
        let p = pids(s)[2];
        p != 0 && p != old
    });
    run.signal(rustix::process::Signal::TERM);
    let _ = run.child.wait();
    let out = Command::new(binary("teleop"))
        .args(["console-url", "--domain", domain])
        .output()
        .unwrap();
    assert!(!out.status.success(), "no console once the run ended");
}

#[test]
fn beyond_loopback_the_console_is_https_with_the_certificate_it_printed() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("console_https");
    let config = dir.join("teleop.toml");
    std::fs::write(&config, "[supervisor]\ndomain = \"test_console_https\"\n").unwrap();
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--console",
        "0.0.0.0:7186",
        "--seconds",
        "60",
    ]);
    let line = run
        .wait_for(
            "console on https://127.0.0.1:7186/?token=",
            Duration::from_secs(20),
        )
        .unwrap_or_else(|| panic!("no HTTPS console: {:?}", run.seen));
    let (url, _, _, _) = console_urls(&line);
    let printed = run
        .wait_for("console certificate SHA-256 ", Duration::from_secs(5))
        .unwrap_or_else(|| panic!("no fingerprint: {:?}", run.seen));
    let printed = printed
        .split("SHA-256 ")
        .nth(1)
        .and_then(|r| r.split(':').take(32).collect::<Vec<_>>().join(":").into())
        .unwrap_or_default();
    let report = system_tests::run_tools_script("console", "https.py", &[&url]);
    assert_eq!(report["fingerprint"], printed.trim(), "{report}");
    assert_eq!(report["status"], 200, "{report}");
    assert_eq!(report["has_stages"], true, "{report}");
    assert_eq!(
        report["plain_http_answer"], false,
        "plain HTTP answered: {report}"
    );
    run.signal(rustix::process::Signal::TERM);
    let _ = run.child.wait();
    // --console-insecure: plain HTTP, and a warning that says what it exposes
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--console",
        "0.0.0.0:7187",
        "--console-insecure",
        "--seconds",
        "30",
    ]);
    run.wait_for(
        "console on http://127.0.0.1:7187/?token=",
        Duration::from_secs(20),
    )
    .unwrap_or_else(|| panic!("no plain console: {:?}", run.seen));
    assert!(
        run.seen
            .iter()
            .any(|l| l.contains("plain HTTP") && l.contains("drive the arm")),
        "{:?}",
        run.seen
    );
    run.signal(rustix::process::Signal::TERM);
    let _ = run.child.wait();
}
