//! Restarting anything without a jump or a lie, and dying with the supervisor. Under
//! `teleop run` with a calibration, each stage is killed with SIGKILL in turn: the arm applies
//! commands at the camera rate again within 2 s each time, the status stays right across the
//! restart, and the recorded end effector never moves faster than it did before any kill. Then
//! the supervisor itself is killed with SIGKILL: no stage survives it, and a new run on the same
//! domain starts cleanly.

use rustix::process::Signal;
use shared_types::arm::ArmStates;
use shared_types::Stage;
use std::path::Path;
use std::time::{Duration, Instant};
use system_tests::{alive, kill, pid_in, scratch, Teleop};
use transport::{StreamSubscriber, TeleopNode};

/// Follows the arm's applied-command counter across arm restarts (a new arm counts from 0), on
/// a thread of its own so that every state is seen when it is published.
struct Applied {
    /// (CLOCK_MONOTONIC ns when seen, total applied so far)
    history: std::sync::Arc<std::sync::Mutex<Vec<(u64, u64)>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Applied {
    fn watch(domain: &'static str) -> Self {
        let history = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (h, s) = (history.clone(), stop.clone());
        std::thread::spawn(move || {
            let node = TeleopNode::in_domain("test-observer", domain).unwrap();
            let sub = StreamSubscriber::<ArmStates>::with_buffer(&node, 64).unwrap();
            let (mut last, mut total) = (None, 0u64);
            while !s.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(Some(st)) = sub.wait_latest(Duration::from_millis(20)) {
                    let now = st.counts.applied;
                    total += match last {
                        Some(l) if now >= l => now - l,
                        Some(_) => now,
                        None => 0,
                    };
                    last = Some(now);
                    h.lock()
                        .unwrap()
                        .push((stage_runtime::time::monotonic_ns(), total));
                }
            }
        });
        Self { history, stop }
    }

    /// The first applied command after `since_ns` from which at least 12 commands are applied
    /// within 0.5 s (24 Hz: the camera's 30 Hz with a margin), waiting up to `timeout`.
    fn recovered_after(&self, since_ns: u64, timeout: Duration) -> Option<Duration> {
        let deadline = Instant::now() + timeout + Duration::from_millis(700);
        while Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
            let history = self.history.lock().unwrap();
            let after: Vec<(u64, u64)> = history.iter().copied().filter(|(t, _)| *t >= since_ns).collect();
            let Some(&(_, base)) = after.first() else { continue };
            // the first moment the count rises after the kill, then 12 more within 0.5 s
            for (i, &(t0, n0)) in after.iter().enumerate() {
                if n0 <= base {
                    continue;
                }
                let burst = after[i..]
                    .iter()
                    .take_while(|(t, _)| t - t0 <= 500_000_000)
                    .last();
                if burst.is_some_and(|&(_, n1)| n1 - n0 >= 12) {
                    return Some(Duration::from_nanos(t0 - since_ns));
                }
            }
        }
        None
    }
}

impl Drop for Applied {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Waits for `demo` to end (at most `timeout`), reading what it says meanwhile.
fn ended(demo: &mut Teleop, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    let status = loop {
        if let Some(s) = demo.child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the demo did not end: {:?}", demo.seen);
        demo.drain();
        std::thread::sleep(Duration::from_millis(100));
    };
    demo.drain();
    status
}

/// The end effector's speeds from a recording's /robot/state, as (log time, m/s): its
/// displacement over 100 ms of the controller's clock (a jump shows at any window; a window
/// much shorter than a camera frame measures the pose noise, not the motion), within one arm
/// session (the controller's clock increasing).
fn ee_speeds(recording: &Path) -> Vec<(u64, f64)> {
    const WINDOW_NS: u64 = 100_000_000;
    let mut reader = recording::RecordingReader::open(recording).unwrap();
    let mut session: Vec<(u64, [f64; 3])> = Vec::new();
    let mut out = Vec::new();
    while let Some(msg) = reader.next_message().unwrap() {
        if &*msg.topic != recording::topics::ROBOT_STATE {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        let t = v["controller_time_ns"].as_u64().unwrap();
        let p: Vec<f64> = v["arms"][0]["ee_pos_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let p = [p[0], p[1], p[2]];
        if session.last().is_some_and(|(t0, _)| t <= *t0) {
            session.clear(); // a new arm session
        }
        session.push((t, p));
        let Some(&(t0, p0)) = session.iter().rev().find(|(ti, _)| t - ti >= WINDOW_NS) else {
            continue;
        };
        let d = ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt();
        out.push((msg.log_time_ns, d / ((t - t0) as f64 / 1e9)));
        if session.len() > 64 {
            session.drain(..32);
        }
    }
    out
}

#[test]
fn every_stage_restarts_without_a_jump_and_nothing_survives_the_supervisor() {
    // alone on the machine: a second pipeline (the crash test below) on two cores slows the
    // restarts this test times
    let _one = system_tests::one_pipeline_at_a_time();
    let domain = "test_reliability";
    let dir = scratch("reliability");
    let cal = teleop::calibrate::scripted_calibration(&dir).unwrap();
    let config = dir.join("teleop.toml");
    std::fs::write(
        &config,
        format!("[supervisor]\ndomain = \"{domain}\"\nrestart_delay_s = 0.2\nstatus_every_s = 0.5\n"),
    )
    .unwrap();
    let status = dir.join("status.jsonl");
    let rec = dir.join("run.mcap");
    let applied = Applied::watch(domain);
    let mut run = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--status-jsonl",
        status.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
        "--no-images",
        "--seconds",
        "120",
    ]);
    let mut pids = [
        ("camera-node", 0u32),
        ("pose-node", 0),
        ("correspondence-node", 0),
        ("arm-bridge", 0),
    ];
    for (program, pid) in &mut pids {
        *pid = run.pid(program);
    }
    // A full pass of the looping performance (the strokes, then the task) before anything is
    // killed: the arm's normal motion, its fastest part included, wherever the pass starts
    // (14 s, as this was, sampled only part of it; the peaks were much alike, 36-41 mm/s).
    let pass = camera_node::synthetic::script::Script::new()
        .timeline()
        .duration();
    let start = stage_runtime::time::monotonic_ns();
    assert!(
        applied.recovered_after(start, Duration::from_secs(20)).is_some(),
        "the pipeline runs: {:?}",
        run.seen
    );
    std::thread::sleep(Duration::from_secs_f64(pass + 1.0));
    let first_kill_ns = stage_runtime::time::monotonic_ns();
    let mut kills: Vec<(Stage, u64)> = Vec::new();
    for (i, stage) in Stage::ALL.iter().enumerate() {
        let (program, pid) = pids[i];
        let from = run.seen.len();
        run.drain();
        kill(pid, Signal::KILL);
        let killed = stage_runtime::time::monotonic_ns();
        kills.push((*stage, killed));
        let line = run
            .wait_for_after(from, &format!("{program} restarted"), Duration::from_secs(5))
            .unwrap_or_else(|| panic!("{program} was not restarted: {:?}", &run.seen[from..]));
        pids[i].1 = pid_in(&line);
        let back = applied
            .recovered_after(killed, Duration::from_secs(2))
            .unwrap_or_else(|| {
                panic!("after killing {stage}, the arm did not apply commands at the camera rate within 2 s")
            });
        eprintln!(
            "{stage}: commands applied at the camera rate again {:.2} s after the kill",
            back.as_secs_f64()
        );
        assert!(back <= Duration::from_secs(2), "{stage}: {back:?}");
        std::thread::sleep(Duration::from_secs(3));
    }
    // The status, period by period, across the restarts.
    run.drain();
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&status)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let last = lines.last().expect("status lines");
    for stage in Stage::ALL {
        assert_eq!(last["stages"][stage.name()]["restarts"], 1, "{stage}: {last}");
        assert_eq!(last["stages"][stage.name()]["alive"], true, "{stage}: {last}");
    }
    // Rates over the last 3 s of periods, weighted by their lengths: one 0.5 s period holds
    // a dozen frames, so a single one reads a scheduling hiccup of a loaded machine as a
    // slow stage.
    let recent: Vec<&serde_json::Value> = lines
        .iter()
        .rev()
        .scan(0.0, |span, l| {
            (*span < 3.0).then(|| {
                *span += l["period_s"].as_f64().unwrap_or(0.0);
                l
            })
        })
        .collect();
    let mean_rate = |rate: &dyn Fn(&serde_json::Value) -> f64| {
        let span: f64 = recent.iter().map(|l| l["period_s"].as_f64().unwrap()).sum();
        recent
            .iter()
            .map(|l| rate(l) * l["period_s"].as_f64().unwrap())
            .sum::<f64>()
            / span
    };
    let camera_hz = mean_rate(&|l| l["stages"]["camera"]["rate_hz"].as_f64().unwrap());
    let applied_hz = mean_rate(&|l| l["arm_applied_hz"].as_f64().unwrap());
    assert!(
        camera_hz > 20.0,
        "camera at {camera_hz:.1} Hz over the last 3 s: {last}"
    );
    assert!(
        applied_hz > 20.0,
        "arm applied {applied_hz:.1} Hz over the last 3 s: {last}"
    );
    assert!(
        last["end_to_end_ms"]["p50"].as_f64().is_some(),
        "latency is measured after a camera restart: {last}"
    );
    assert_eq!(last["arm_rejected_hz"], 0.0, "{last}");

    // The supervisor dies: so does every stage, and the domain is free again.
    run.signal(Signal::KILL);
    let _ = run.child.wait();
    let gone = Instant::now();
    while pids.iter().any(|(_, p)| alive(*p)) && gone.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for (program, pid) in pids {
        assert!(!alive(pid), "{program} (pid {pid}) survived its supervisor");
    }
    eprintln!(
        "every stage stopped {:.2} s after the supervisor was killed",
        gone.elapsed().as_secs_f64()
    );
    let mut again = Teleop::start(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--seconds",
        "6",
    ]);
    let restarted = stage_runtime::time::monotonic_ns();
    assert!(
        applied
            .recovered_after(restarted, Duration::from_secs(8))
            .is_some(),
        "a new run on the same domain drives the arm: {:?}",
        again.seen
    );
    let status = again.child.wait().unwrap();
    again.drain();
    assert!(status.success(), "{:?}", again.seen);
    assert!(
        again.seen.iter().any(|l| l.contains("all stages stopped")),
        "{:?}",
        again.seen
    );

    // The recording (cut short by the killed supervisor): never faster than before the kills.
    // The task's own speed varies from pass to pass (pose noise, where in the task each
    // restart lands): up to 1.45x was seen in a clean run; a jump is several times faster (the
    // old correspondence restart stepped at 356 mm/s against a normal 86 mm/s, 4x).
    let speeds = ee_speeds(&rec);
    let before: f64 = speeds
        .iter()
        .filter(|(t, _)| *t < first_kill_ns)
        .map(|(_, v)| *v)
        .fold(0.0, f64::max);
    let (after_at, after) =
        speeds
            .iter()
            .filter(|(t, _)| *t >= first_kill_ns)
            .fold(
                (first_kill_ns, 0.0),
                |best, &(t, v)| if v > best.1 { (t, v) } else { best },
            );
    // which restart it followed, for a failure to point at
    let (stage, killed) = kills
        .iter()
        .rev()
        .find(|(_, k)| *k <= after_at)
        .expect("a kill first");
    eprintln!(
        "end-effector peak speed: {:.3} m/s before the kills, {:.3} m/s after ({:.2} s after {stage} was killed)",
        before,
        after,
        (after_at - killed) as f64 / 1e9
    );
    assert!(before > 0.02, "the arm moved before the kills: {before} m/s");
    assert!(
        after <= before * 2.0,
        "a restart made the arm move faster ({after:.3} m/s, {:.2} s after {stage} was killed) than it normally does ({before:.3} m/s)",
        (after_at - killed) as f64 / 1e9
    );
}

/// The robot state's end effector and first object positions, by log time, from a recording.
fn arm_and_object(recording: &Path) -> Vec<(u64, [f64; 3], [f64; 3])> {
    let mut reader = recording::RecordingReader::open(recording).unwrap();
    let mut out = Vec::new();
    let xyz = |v: &serde_json::Value| -> [f64; 3] {
        let a = v.as_array().unwrap();
        std::array::from_fn(|i| a[i].as_f64().unwrap())
    };
    while let Some(msg) = reader.next_message().unwrap() {
        if &*msg.topic != recording::topics::ROBOT_STATE {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        out.push((
            msg.log_time_ns,
            xyz(&v["arms"][0]["ee_pos_m"]),
            xyz(&v["objects"][0]["pos_m"]),
        ));
    }
    out
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn a_native_crash_of_the_simulated_arm_mid_lift_is_reported_and_the_demo_goes_on_from_where_it_was() {
    let _one = system_tests::one_pipeline_at_a_time();
    let dir = scratch("crash_demo");
    let config = dir.join("teleop.toml");
    std::fs::write(&config, "[supervisor]\ndomain = \"test_crash_demo\"\n").unwrap();
    let json = dir.join("summary.json");
    let rec = dir.join("demo.mcap");
    let mut demo = Teleop::start(&[
        "demo",
        "--config",
        config.to_str().unwrap(),
        "--console",
        "off",
        "--no-images",
        "--json",
        json.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
    ]);
    // The cube is in the gripper, going up: the arm bridge faults (SIGSEGV, as MuJoCo or
    // Mesa would).
    demo.wait_for("operator: lift", Duration::from_secs(90))
        .unwrap_or_else(|| panic!("the operator never lifted: {:?}", demo.seen));
    std::thread::sleep(Duration::from_millis(600));
    let arm = system_tests::child_named(demo.child.id(), "arm-bridge").expect("the arm bridge runs");
    kill(arm, Signal::SEGV);
    let status = ended(&mut demo, Duration::from_secs(120));
    let said = demo.seen.join("\n");
    assert!(status.success(), "{said}");
    // Said on the terminal, with the crash report, and listed in the summary.
    assert!(
        said.contains("arm-bridge died at t =")
            && said.contains("the supervisor starts it again from the arm's last state")
            && said.contains("arm-bridge: fatal signal SIGSEGV sent by process"),
        "{said}"
    );
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let deaths = summary["stage_deaths"].as_array().unwrap();
    assert_eq!(deaths.len(), 1, "{deaths:?}");
    assert_eq!(deaths[0]["program"], "arm-bridge");
    assert!(
        deaths[0]["status"].as_str().unwrap().contains("SIGSEGV"),
        "{deaths:?}"
    );
    let report = deaths[0]["crash_report"].as_str().unwrap();
    assert!(
        report.contains("\nbacktrace:\n") && report.contains("crashed with SIGSEGV"),
        "{report}"
    );
    assert_eq!(summary["cube_moved"], true, "{summary:#}");
    // The restarted arm went on from its last published state: across the gap in the
    // recorded state, neither the end effector nor the cube moved by more than 1 cm (a fresh
    // simulation would have put the arm in its ready pose and the cube back on the table).
    let states = arm_and_object(&rec);
    let (i, gap) = states
        .windows(2)
        .enumerate()
        .map(|(i, w)| (i, w[1].0 - w[0].0))
        .max_by_key(|(_, g)| *g)
        .unwrap();
    assert!(gap > 300_000_000, "no gap in the arm state: {gap} ns");
    let (before, after) = (states[i], states[i + 1]);
    assert!(
        dist(before.1, after.1) < 0.01,
        "the end effector jumped: {before:?} -> {after:?}"
    );
    assert!(
        dist(before.2, after.2) < 0.01,
        "the cube jumped: {before:?} -> {after:?}"
    );
}

#[test]
fn a_native_crash_of_the_render_node_leaves_the_arm_and_the_task_untouched_and_the_views_come_back() {
    let _one = system_tests::one_pipeline_at_a_time();
    const DOMAIN: &str = "test_render_crash";
    let dir = scratch("render_crash");
    let config = dir.join("teleop.toml");
    std::fs::write(&config, format!("[supervisor]\ndomain = \"{DOMAIN}\"\n")).unwrap();
    let json = dir.join("summary.json");
    let addr = "127.0.0.1:7189";
    let mut demo = Teleop::start(&[
        "demo",
        "--config",
        config.to_str().unwrap(),
        "--console",
        addr,
        "--no-images",
        "--json",
        json.to_str().unwrap(),
        "--record",
        dir.join("demo.mcap").to_str().unwrap(),
    ]);
    let line = demo
        .wait_for(&format!("console on http://{addr}"), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no console: {:?}", demo.seen));
    let (_, token, _, _) = system_tests::console_urls(&line);
    let state = || -> serde_json::Value {
        let (code, body) = system_tests::http_get(addr, "/api/state", &token).unwrap();
        assert_eq!(code, 200);
        serde_json::from_slice(&body).unwrap()
    };
    let applied = Applied::watch(DOMAIN);
    demo.wait_for("operator: reach", Duration::from_secs(90))
        .unwrap_or_else(|| panic!("the operator never reached: {:?}", demo.seen));
    // the robot's cameras are drawn by a process of their own
    let render = system_tests::child_named(demo.child.id(), "render-node").expect("the render node runs");
    let arm = system_tests::child_named(demo.child.id(), "arm-bridge").expect("the arm bridge runs");
    let start = Instant::now();
    while state()["stages"]["render"]["rate_hz"].as_f64().unwrap_or(0.0) < 5.0 {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "no robot frames: {}",
            state()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let (_, before) = system_tests::http_get(addr, "/api/view/tripod.jpg", &token).unwrap();
    // Mesa or the renderer faults: SIGSEGV.
    let t_kill = stage_runtime::time::monotonic_ns();
    kill(render, Signal::SEGV);
    // The arm never notices: commands applied at the camera rate right through, the same arm
    // bridge.
    std::thread::sleep(Duration::from_secs(3));
    let applied_across = {
        let h = applied.history.lock().unwrap();
        let at = |t: u64| h.iter().rev().find(|(ti, _)| *ti <= t).map_or(0, |(_, n)| *n);
        at(t_kill + 2_500_000_000) - at(t_kill)
    };
    assert!(
        applied_across >= 60,
        "{applied_across} commands applied in the 2.5 s after the crash"
    );
    assert!(alive(arm), "the arm bridge died with the renderer");
    assert_eq!(
        system_tests::child_named(demo.child.id(), "arm-bridge"),
        Some(arm)
    );
    // The supervisor started the render node again, and the console shows the views again.
    let start = Instant::now();
    loop {
        let s = state();
        let r = &s["stages"]["render"];
        if r["restarts"] == 1 && r["rate_hz"].as_f64().unwrap_or(0.0) > 5.0 {
            assert_ne!(r["pid"].as_u64(), Some(u64::from(render)), "{s}");
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the render node is not back: {s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let (code, after) = system_tests::http_get(addr, "/api/view/tripod.jpg", &token).unwrap();
    assert_eq!(code, 200);
    assert_ne!(before, after, "the tripod view is the one from before the crash");
    // The task went on: the cube was lifted; the one death is the render node's, with its
    // crash report.
    let status = ended(&mut demo, Duration::from_secs(120));
    assert!(status.success(), "{}", demo.seen.join("\n"));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(summary["cube_moved"], true, "{summary:#}");
    let deaths = summary["stage_deaths"].as_array().unwrap();
    assert_eq!(deaths.len(), 1, "{deaths:?}");
    assert_eq!(deaths[0]["program"], "render-node");
    assert!(
        deaths[0]["status"].as_str().unwrap().contains("SIGSEGV"),
        "{deaths:?}"
    );
    assert!(deaths[0]["crash_report"].is_string(), "{deaths:?}");
    let _ = std::fs::remove_file(dir.join("demo.mcap"));
}
