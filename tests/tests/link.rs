//! Two machines on one: `teleop run --role robot` (arm-bridge and its cameras) and `teleop run
//! --role operator --peer` (camera, pose, correspondence, console) in two iceoryx2 domains, each
//! with its own file prefix, joined by our `link-tunnel` (iceoryx2's link library over Zenoh) on
//! 127.0.0.1 with multicast scouting off. A probe in each domain timestamps every command, arm
//! state and tripod frame with one clock, so the test sees what crossed, in what order, and how
//! long the crossing took (printed per hop with each tunnel's CPU; the numbers are not
//! asserted: the machine is shared). Then the operator's
//! tunnel is killed: the arm on the robot side must hold, and follow again once the supervisor
//! has started the tunnel again.

use metrics::stats::Percentiles;
use shared_types::arm::{ArmStates, ArmStatus};
use shared_types::command::ArmCommands;
use shared_types::Stage;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use system_tests::{kill, pid_in, scratch, Teleop};
use transport::{services, FrameSubscriber, StreamSubscriber, TeleopNode};

/// What one domain's probe saw, each with the probe's CLOCK_MONOTONIC ns when it arrived.
#[derive(Default)]
struct Seen {
    /// (the correspondence's publish stamp, arrival)
    commands: Vec<(u64, u64)>,
    /// (the controller's time, arrival, arm 0's status, commands applied so far)
    states: Vec<(u64, u64, Option<ArmStatus>, u64)>,
    /// (frame sequence, arrival, payload checksum)
    frames: Vec<(u64, u64, u64)>,
}

struct Probe {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn checksum(bytes: &[u8]) -> u64 {
    bytes.chunks(8).fold(0xcbf2_9ce4_8422_2325u64, |h, c| {
        let mut w = [0u8; 8];
        w[..c.len()].copy_from_slice(c);
        (h ^ u64::from_le_bytes(w)).wrapping_mul(0x100_0000_01b3)
    })
}

impl Probe {
    fn start(domain: String) -> Self {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (seen.clone(), stop.clone());
        let (ready_tx, ready) = std::sync::mpsc::channel();
        let name = domain.clone();
        let thread = std::thread::spawn(move || {
            let open = || -> Result<_, transport::TransportError> {
                let node = TeleopNode::in_domain("test-link-probe", &domain)?;
                let commands = StreamSubscriber::<ArmCommands>::with_buffer(&node, services::MAX_BUFFER)?;
                let states = StreamSubscriber::<ArmStates>::with_buffer(&node, services::MAX_BUFFER)?;
                let frames =
                    FrameSubscriber::on(&node, services::ROBOT_TRIPOD_FRAMES, services::MAX_FRAME_BUFFER)?;
                Ok((node, commands, states, frames))
            };
            let (_node, commands, states, frames) = match open() {
                Ok(ports) => {
                    let _ = ready_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return;
                }
            };
            let now = stage_runtime::time::monotonic_ns;
            while !st.load(Ordering::Relaxed) {
                while let Ok(Some(c)) = commands.next() {
                    let t = now();
                    s.lock()
                        .unwrap()
                        .commands
                        .push((c.header.stamps.get(Stage::Correspondence), t));
                }
                while let Ok(Some(a)) = states.next() {
                    let t = now();
                    s.lock().unwrap().states.push((
                        a.controller_time_ns,
                        t,
                        a.arms[0].status().ok(),
                        a.counts.applied,
                    ));
                }
                while let Ok(Some(f)) = frames.next() {
                    let t = now();
                    let sum = checksum(f.payload());
                    s.lock().unwrap().frames.push((f.header().sequence, t, sum));
                }
                std::thread::sleep(Duration::from_micros(300));
            }
        });
        if let Err(e) = ready.recv().expect("the probe thread answers") {
            panic!("the probe in {name} cannot subscribe: {e}");
        }
        Self {
            seen,
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Probe {
    /// Stops the probe and waits for it, so its node and ports are released before the test
    /// process exits (a node left behind would be cleaned up only by a later node).
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// For each key seen on the sending side (after the link was up), its arrival on the receiving
/// side: how many crossed, duplicates, order, and the delay of each crossing, ms.
struct Crossing {
    sent: usize,
    received: usize,
    duplicates: usize,
    in_order: bool,
    delays_ms: Vec<f64>,
}

fn crossing(from: &[(u64, u64)], to: &[(u64, u64)], window: (u64, u64)) -> Crossing {
    let arrivals: std::collections::HashMap<u64, u64> = to.iter().copied().collect();
    let sent: Vec<(u64, u64)> = from
        .iter()
        .copied()
        .filter(|(_, t)| *t >= window.0 && *t <= window.1)
        .collect();
    let mut delays_ms = Vec::new();
    let mut last_arrival = 0;
    let mut in_order = true;
    for (key, t_sent) in &sent {
        if let Some(t) = arrivals.get(key) {
            delays_ms.push((*t as f64 - *t_sent as f64) / 1e6);
            in_order &= *t >= last_arrival;
            last_arrival = *t;
        }
    }
    Crossing {
        sent: sent.len(),
        received: delays_ms.len(),
        duplicates: to.len() - arrivals.len(),
        in_order,
        delays_ms,
    }
}

/// The CPU time a process has used (user + system), seconds; None once it is gone.
fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // the fields after the command name, which is in parentheses and may hold spaces
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    Some(ticks as f64 / rustix::param::clock_ticks_per_second() as f64)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn print_hop(name: &str, c: &Crossing) {
    let p = Percentiles::of(&c.delays_ms);
    println!(
        "link hop {name}: {}/{} crossed, p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        c.received,
        c.sent,
        p.map_or(f64::NAN, |p| p.p50),
        p.map_or(f64::NAN, |p| p.p99),
        c.delays_ms.iter().copied().fold(f64::NAN, f64::max),
    );
}

#[test]
fn operator_and_robot_in_two_domains_over_the_zenoh_tunnel() {
    let _one = system_tests::one_pipeline_at_a_time();
    // Domains of this run only: services a crashed earlier run left stuck cannot get in the way.
    let robot_domain = format!("test_link_robot_{}", std::process::id());
    let operator_domain = format!("test_link_operator_{}", std::process::id());
    let dir = scratch("link");
    let cal = teleop::calibrate::scripted_calibration(&dir).unwrap();
    let port = free_port().to_string();
    let listen = format!("127.0.0.1:{port}");
    let robot_probe = Probe::start(robot_domain.clone());
    let operator_probe = Probe::start(operator_domain.clone());
    let mut robot = Teleop::start_with_env(
        &[
            "run",
            "--role",
            "robot",
            "--listen",
            &listen,
            "--console",
            "off",
            "--seconds",
            "60",
        ],
        &[("RGBD_TELEOP_DOMAIN", &robot_domain)],
    );
    let mut operator = Teleop::start_with_env(
        &[
            "run",
            "--role",
            "operator",
            "--peer",
            &listen,
            "--console",
            "off",
            "--calibration",
            cal.to_str().unwrap(),
            "--seconds",
            "55",
        ],
        &[("RGBD_TELEOP_DOMAIN", &operator_domain)],
    );
    let line = operator
        .wait_for("link tunnel", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("the operator's supervisor starts the tunnel: {:?}", operator.seen));
    let tunnel_pid = pid_in(line.split(" (link.role").next().unwrap());
    assert!(
        robot.wait_for("arm-bridge ", Duration::from_secs(10)).is_some(),
        "the robot side starts its arm: {:?}",
        robot.seen
    );
    let robot_tunnel_pid = robot
        .wait_for("link tunnel", Duration::from_secs(5))
        .map(|l| pid_in(l.split(" (link.role").next().unwrap()));
    assert!(
        robot
            .seen
            .iter()
            .any(|l| l.contains("camera-node") && l.contains("on the other machine")),
        "the robot side runs no camera: {:?}",
        robot.seen
    );

    // Wait until commands arrive on the robot side, then measure 12 s of traffic.
    let start = Instant::now();
    while robot_probe.seen.lock().unwrap().commands.is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no command crossed to the robot domain in 30 s; operator: {:?}; robot: {:?}",
            operator.seen,
            robot.seen
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let link_up_s = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(1));
    let cpu_before = [Some(tunnel_pid), robot_tunnel_pid].map(|p| p.and_then(cpu_s));
    let t0 = stage_runtime::time::monotonic_ns();
    std::thread::sleep(Duration::from_secs(12));
    let t1 = stage_runtime::time::monotonic_ns();
    let cpu_after = [Some(tunnel_pid), robot_tunnel_pid].map(|p| p.and_then(cpu_s));
    std::thread::sleep(Duration::from_millis(500)); // what was in flight at t1
    let (commands, states, frames) = {
        let r = robot_probe.seen.lock().unwrap();
        let o = operator_probe.seen.lock().unwrap();
        let pairs =
            |v: &[(u64, u64, Option<ArmStatus>, u64)]| v.iter().map(|s| (s.0, s.1)).collect::<Vec<_>>();
        let frames = |v: &[(u64, u64, u64)]| v.iter().map(|f| (f.0, f.1)).collect::<Vec<_>>();
        // the frames' pixels cross unchanged
        let sums: std::collections::HashMap<u64, u64> = r.frames.iter().map(|f| (f.0, f.2)).collect();
        for f in o.frames.iter().filter(|f| f.1 >= t0 && f.1 <= t1) {
            assert_eq!(
                sums.get(&f.0),
                Some(&f.2),
                "tripod frame {} changed on the way",
                f.0
            );
        }
        (
            crossing(&o.commands, &r.commands, (t0, t1)),
            crossing(&pairs(&r.states), &pairs(&o.states), (t0, t1)),
            crossing(&frames(&r.frames), &frames(&o.frames), (t0, t1)),
        )
    };
    println!("link up {link_up_s:.1} s after the start");
    print_hop("operator -> robot, commands", &commands);
    print_hop("robot -> operator, arm state", &states);
    print_hop("robot -> operator, tripod frames", &frames);
    for (side, (a, b)) in ["operator", "robot"]
        .iter()
        .zip(cpu_before.iter().zip(cpu_after.iter()))
    {
        if let (Some(a), Some(b)) = (a, b) {
            let window_s = (t1 - t0) as f64 / 1e9;
            println!(
                "link tunnel CPU, {side} side: {:.1}% of a core",
                100.0 * (b - a) / window_s
            );
        }
    }
    // (what, crossing, sent at least, share that must cross): commands all cross (a margin for
    // the window's edges); of the 100 Hz arm states 99.0-99.9% did over the runs measured here
    // (the tunnel's inbox holds 64), each superseded 10 ms later; of the tripod frames (the
    // tunnel keeps 4) 97.7-100% once the render node became a process of its own (issue 25),
    // each superseded 80 ms later.
    for (name, c, min_sent, share) in [
        ("commands", &commands, 150, 0.98),
        ("arm states", &states, 600, 0.97),
        ("tripod frames", &frames, 60, 0.95),
    ] {
        assert!(c.sent >= min_sent, "{name}: only {} sent in 12 s", c.sent);
        assert_eq!(c.duplicates, 0, "{name} arrived twice");
        assert!(c.in_order, "{name} arrived out of order");
        assert!(
            c.received as f64 >= share * c.sent as f64,
            "{name}: {} of {} crossed",
            c.received,
            c.sent
        );
    }
    // The arm on the robot side follows the commands that crossed.
    {
        let r = robot_probe.seen.lock().unwrap();
        let applied: Vec<u64> = r
            .states
            .iter()
            .filter(|s| s.1 >= t0 && s.1 <= t1)
            .map(|s| s.3)
            .collect();
        let n = applied.last().unwrap() - applied.first().unwrap();
        // As many as crossed in the window, less its edges (a busy host sends fewer).
        assert!(
            n as f64 >= 0.95 * commands.received as f64 - 5.0,
            "the robot's arm applied {n} of the {} commands that crossed in 12 s",
            commands.received
        );
    }

    // The operator's tunnel dies: the robot's arm holds (its commands go stale), and follows
    // again once the supervisor has started the tunnel again.
    let killed = stage_runtime::time::monotonic_ns();
    kill(tunnel_pid, rustix::process::Signal::KILL);
    assert!(
        operator
            .wait_for("the link tunnel process exited", Duration::from_secs(5))
            .is_some(),
        "the supervisor notices: {:?}",
        operator.seen
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let (mut held_after, mut following_after) = (None, None);
    while Instant::now() < deadline && following_after.is_none() {
        std::thread::sleep(Duration::from_millis(100));
        let r = robot_probe.seen.lock().unwrap();
        let after: Vec<_> = r.states.iter().filter(|s| s.1 > killed).collect();
        if held_after.is_none() {
            held_after = after
                .iter()
                .find(|s| s.2 == Some(ArmStatus::Holding))
                .map(|s| (s.1 - killed) as f64 / 1e9);
        }
        if let Some(h) = held_after {
            let since_hold: Vec<_> = after.iter().filter(|s| (s.1 - killed) as f64 / 1e9 > h).collect();
            if let (Some(a), Some(b)) = (since_hold.first(), since_hold.last()) {
                if b.3 >= a.3 + 30 {
                    following_after = Some((b.1 - killed) as f64 / 1e9);
                }
            }
        }
    }
    println!("operator tunnel killed: the arm held after {held_after:?} s, followed again after {following_after:?} s");
    let held = held_after.expect("the robot's arm holds when the link goes");
    assert!(held < 2.0, "the arm held only {held:.2} s after the link went");
    assert!(
        following_after.is_some(),
        "the arm follows again after the tunnel's restart: {:?}",
        operator.seen
    );
    operator.signal(rustix::process::Signal::TERM);
    robot.signal(rustix::process::Signal::TERM);
    let _ = operator.child.wait();
    let _ = robot.child.wait();
}

/// A Zenoh tunnel of its own for `domain`, as `link` says, logging to `dir/tunnel.log`.
fn tunnel(link: &teleop::config::LinkConfig, domain: &str, dir: &std::path::Path) -> std::process::Child {
    let launch = teleop::link::prepare(link, domain, dir).unwrap();
    let log = std::fs::File::create(dir.join("tunnel.log")).unwrap();
    std::process::Command::new(&launch.program)
        .args(&launch.args)
        .current_dir(&launch.dir)
        .env("IOX2_LOG_LEVEL", "Warn")
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap()
}

#[test]
fn over_tls_only_a_machine_of_the_labs_ca_can_command_the_arm_or_see_its_state() {
    let _one = system_tests::one_pipeline_at_a_time();
    use teleop::config::{LinkConfig, Role};
    let id = std::process::id();
    let (robot_domain, operator_domain, intruder_domain) = (
        format!("test_tls_robot_{id}"),
        format!("test_tls_operator_{id}"),
        format!("test_tls_intruder_{id}"),
    );
    let dir = scratch("link_tls");
    let cal = teleop::calibrate::scripted_calibration(&dir).unwrap();
    // the lab's keys, and another lab's
    let (lab, other) = (dir.join("lab"), dir.join("other"));
    for keys in [&lab, &other] {
        let _ = std::fs::remove_dir_all(keys);
        let out = std::process::Command::new(system_tests::binary("teleop"))
            .args(["link", "keys", "--out"])
            .arg(keys)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let config = |name: &str, keys: &std::path::Path| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, format!("[link]\nkeys = \"{}\"\n", keys.display())).unwrap();
        path
    };
    let (robot_config, operator_config) = (config("robot", &lab), config("operator", &lab));
    let listen = format!("127.0.0.1:{}", free_port());
    let robot_probe = Probe::start(robot_domain.clone());
    let mut robot = Teleop::start_with_env(
        &[
            "run",
            "--config",
            robot_config.to_str().unwrap(),
            "--role",
            "robot",
            "--listen",
            &listen,
            "--console",
            "off",
            "--seconds",
            "75",
        ],
        &[("RGBD_TELEOP_DOMAIN", &robot_domain)],
    );
    assert!(
        robot.wait_for("link tunnel", Duration::from_secs(10)).is_some(),
        "{:?}",
        robot.seen
    );
    // Intruders: a peer with another lab's certificate, and one without TLS. Each has a
    // publisher on the command stream in its own domain, and subscribes to what the robot
    // sends back.
    let intruder_probe = Probe::start(intruder_domain.clone());
    let node = TeleopNode::in_domain("test-intruder", &intruder_domain).unwrap();
    let commands = transport::StreamPublisher::<ArmCommands>::new(&node).unwrap();
    let intruders = [
        LinkConfig {
            role: Role::Operator,
            peer: Some(listen.clone()),
            keys: Some(other.clone()),
            ..Default::default()
        },
        LinkConfig {
            role: Role::Operator,
            peer: Some(format!("tcp/{listen}")),
            ..Default::default()
        },
    ];
    let mut tunnels: Vec<_> = intruders
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let d = dir.join(format!("intruder{i}"));
            std::fs::create_dir_all(&d).unwrap();
            tunnel(l, &intruder_domain, &d)
        })
        .collect();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        let mut c = ArmCommands::default();
        c.header
            .stamps
            .set(Stage::Correspondence, stage_runtime::time::monotonic_ns());
        commands.publish(&c).unwrap();
        std::thread::sleep(Duration::from_millis(30));
    }
    for t in &mut tunnels {
        assert!(
            t.try_wait().unwrap().is_none(),
            "an intruder's tunnel ended (it should keep trying)"
        );
    }
    {
        let r = robot_probe.seen.lock().unwrap();
        let i = intruder_probe.seen.lock().unwrap();
        assert!(!r.states.is_empty(), "the robot side runs");
        assert!(
            r.commands.is_empty(),
            "an intruder's command reached the robot: {}",
            r.commands.len()
        );
        assert!(
            i.states.is_empty() && i.frames.is_empty(),
            "an intruder saw the robot's state or frames"
        );
    }
    // The control: the same tunnel, started the same way, with the lab's certificate, does see
    // the robot's state (what kept the intruders out was their certificates, nothing else).
    let guest_domain = format!("test_tls_guest_{id}");
    let guest_probe = Probe::start(guest_domain.clone());
    let guest_dir = dir.join("guest");
    std::fs::create_dir_all(&guest_dir).unwrap();
    let mut guest = tunnel(
        &LinkConfig {
            keys: Some(lab.clone()),
            ..intruders[0].clone()
        },
        &guest_domain,
        &guest_dir,
    );
    let start = Instant::now();
    while guest_probe.seen.lock().unwrap().states.is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the lab's own tunnel saw no arm state"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = guest.kill();
    let _ = guest.wait();
    // The lab's operator station joins with its certificate, and commands cross.
    let operator_probe = Probe::start(operator_domain.clone());
    let mut operator = Teleop::start_with_env(
        &[
            "run",
            "--config",
            operator_config.to_str().unwrap(),
            "--role",
            "operator",
            "--peer",
            &listen,
            "--console",
            "off",
            "--calibration",
            cal.to_str().unwrap(),
            "--seconds",
            "45",
        ],
        &[("RGBD_TELEOP_DOMAIN", &operator_domain)],
    );
    let start = Instant::now();
    while robot_probe.seen.lock().unwrap().commands.is_empty()
        || operator_probe.seen.lock().unwrap().states.is_empty()
    {
        assert!(
            start.elapsed() < Duration::from_secs(40),
            "nothing crossed between the lab's machines over TLS; operator: {:?}; robot: {:?}",
            operator.seen,
            robot.seen
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!(
        "over TLS: the link was up after {:.1} s",
        start.elapsed().as_secs_f64()
    );
    // and still nothing for the intruders
    std::thread::sleep(Duration::from_secs(2));
    {
        let i = intruder_probe.seen.lock().unwrap();
        assert!(
            i.states.is_empty() && i.frames.is_empty(),
            "an intruder saw the robot's state or frames"
        );
    }
    for mut t in tunnels {
        let _ = t.kill();
        let _ = t.wait();
    }
    operator.signal(rustix::process::Signal::TERM);
    robot.signal(rustix::process::Signal::TERM);
    assert!(operator.child.wait().unwrap().success(), "{:?}", operator.seen);
    assert!(robot.child.wait().unwrap().success(), "{:?}", robot.seen);
}
