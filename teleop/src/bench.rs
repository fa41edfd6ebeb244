//! `teleop bench`: the pipeline on the synthetic operator (fixed script, looping) for both pose
//! variants, on a quiet machine and with one core kept busy by a spinning process the bench
//! starts: per-stage latency, rates, drops, the time from start to the first applied command,
//! the follow lag of the simulated end effector, and each process's CPU and peak memory.

use crate::config::TeleopConfig;
use crate::monitor::{percentiles, Trip};
use crate::stages::StageEvent;
use crate::supervise::Supervisor;
use metrics::stats::Percentiles;
use shared_types::config::{value_name, Performance, PoseVariant};
use shared_types::Stage;
use std::time::{Duration, Instant};

/// One benchmark run.
struct RunSpec {
    variant: PoseVariant,
    /// A client watches the console (its views drawn and encoded as for a browser).
    console: bool,
    /// A spinning process keeps one core busy.
    load: bool,
}

impl RunSpec {
    fn name(&self) -> String {
        let mut n = value_name(&self.variant);
        if self.console {
            n.push_str("+console");
        }
        if self.load {
            n.push_str("+load");
        }
        n
    }
}

/// A process that spins on one core until dropped.
struct Spinner(std::process::Child);

impl Spinner {
    fn start() -> anyhow::Result<Self> {
        let child = std::process::Command::new("sh")
            .args(["-c", "while :; do :; done"])
            .stdin(std::process::Stdio::null())
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start the load process (sh): {e}"))?;
        Ok(Self(child))
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The CPU's model name, its widest vector instructions, whether it has bf16 (what decides the
/// pose node's `auto` precision) and the number of cores, for the report.
pub fn machine() -> serde_json::Value {
    let mut m = stage_runtime::cpu::CpuInfo::this_machine().summary();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    m.insert("cores".into(), cores.into());
    m.into()
}

/// Runs the benchmark; returns the JSON it also prints as a table: one entry per run (depth,
/// mono, depth with the console open, then depth and mono under load) and `machine`.
pub fn run(
    robot: shared_types::config::RobotKind,
    seconds: f64,
    rate: f64,
    pose: crate::config::PoseConfig,
) -> anyhow::Result<serde_json::Value> {
    anyhow::ensure!(
        seconds > 0.0 && seconds.is_finite(),
        "--seconds must be a positive number, got {seconds}"
    );
    anyhow::ensure!(
        rate > 0.0 && rate <= 120.0,
        "--rate must be in (0, 120] Hz, got {rate}"
    );
    let mut results = serde_json::Map::new();
    let m = machine();
    println!(
        "machine: {} ({} cores)",
        m["cpu"].as_str().unwrap_or("?"),
        m["cores"]
    );
    results.insert("machine".into(), m);
    let mut base = TeleopConfig::default();
    base.arm.robot = robot;
    base.pose = pose;
    let (backend, precision) = (base.pose.backend, base.pose.precision);
    crate::preflight::check(&base)?;
    let (chosen, why) = crate::preflight::pose_inference(&base)?;
    println!(
        "pose inference: {chosen} (asked for backend {}, precision {}: {why})",
        value_name(&backend),
        value_name(&precision)
    );
    results.insert(
        "pose_inference".into(),
        serde_json::json!({ "backend": backend, "precision": precision, "chosen": chosen, "why": why }),
    );
    println!(
        "pose queue: a frame waits behind a slow one for up to {} ms ([pose] max_wait_ms)",
        base.pose.max_wait_ms
    );
    results.insert("pose_max_wait_ms".into(), base.pose.max_wait_ms.into());
    let cal = crate::calibrate::scripted_calibration(&crate::run_dir("bench-calibration"))?;
    for spec in [
        RunSpec {
            variant: PoseVariant::Depth,
            console: false,
            load: false,
        },
        RunSpec {
            variant: PoseVariant::Mono,
            console: false,
            load: false,
        },
        RunSpec {
            variant: PoseVariant::Depth,
            console: true,
            load: false,
        },
        RunSpec {
            variant: PoseVariant::Depth,
            console: false,
            load: true,
        },
        RunSpec {
            variant: PoseVariant::Mono,
            console: false,
            load: true,
        },
    ] {
        let name = spec.name();
        let value = run_one(&spec, &base, &cal, seconds, rate)?;
        results.insert(name, value);
    }
    Ok(serde_json::Value::Object(results))
}

fn run_one(
    spec: &RunSpec,
    base: &TeleopConfig,
    cal: &std::path::Path,
    seconds: f64,
    rate: f64,
) -> anyhow::Result<serde_json::Value> {
    let name = spec.name();
    let console = spec
        .console
        .then(|| std::net::SocketAddr::from(([127, 0, 0, 1], 0)));
    let mut config = base.clone();
    config.pose.variant = spec.variant;
    config.correspondence.calibration = Some(cal.to_path_buf());
    config.camera.rate_hz = Some(rate);
    config.camera.performance = Performance::Fixed;
    config.supervisor.domain = format!("bench_{}", name.replace('+', "_"));
    let _load = spec.load.then(Spinner::start).transpose()?;
    config.supervisor.restart = false;
    let dir = crate::run_dir(&format!("bench-{name}"));
    let started = Instant::now();
    let mut sup = Supervisor::start(&config, &dir, console)?;
    // Warm-up: models load, the first palm detections run; the arm tracking the operator's
    // hand ends the start-up.
    let mut startup_s = None;
    while started.elapsed() < Duration::from_secs(5) || startup_s.is_none() {
        anyhow::ensure!(!sup.step(Duration::from_millis(10))?.stop, "interrupted");
        let tracking = sup
            .monitor
            .last_state
            .is_some_and(|s| s.arms[0].status() == Ok(shared_types::arm::ArmStatus::Tracking));
        if startup_s.is_none() && sup.monitor.counts.trips > 0 && tracking {
            startup_s = Some(started.elapsed().as_secs_f64());
        }
        anyhow::ensure!(
            started.elapsed() < Duration::from_secs(60),
            "no command was applied within 60 s of the start; see the logs in {}",
            dir.display()
        );
    }
    sup.monitor.reset();
    sup.monitor.keep_paths(true);
    // the four stages, then the supervisor itself (its console, when open)
    let sample = |sup: &Supervisor| -> Vec<Option<(f64, f64)>> {
        Stage::ALL
            .iter()
            .map(|s| sup.pipeline.pid(*s).and_then(crate::procstat::sample))
            .chain([crate::procstat::sample(std::process::id())])
            .collect()
    };
    let cpu0 = sample(&sup);
    let t0 = Instant::now();
    let mut trips: Vec<Trip> = Vec::new();
    let mut seen = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        if let Some(c) = &sup.console {
            c.watch();
        }
        let out = sup.step(Duration::from_millis(50))?;
        anyhow::ensure!(!out.stop, "interrupted");
        for ev in out.events {
            if matches!(ev, StageEvent::Died { .. } | StageEvent::SideDied { .. }) {
                anyhow::bail!(crate::stages::died_during("the benchmark", &ev, &dir));
            }
        }
        let new = sup.monitor.trips_since(seen);
        seen = sup.monitor.counts.trips;
        trips.extend(new);
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu1 = sample(&sup);
    sup.pipeline.shutdown();
    let c = sup.monitor.counts;
    let row = |stage: &str, p: Option<Percentiles>| {
        let p = p.map_or([f64::NAN; 3], |p| [p.p50, p.p95, p.p99]);
        println!("{name:<6} {stage:<34} {:>8.2} {:>8.2} {:>8.2}", p[0], p[1], p[2]);
        serde_json::json!({ "p50": p[0], "p95": p[1], "p99": p[2] })
    };
    println!(
        "{:<6} {:<34} {:>8} {:>8} {:>8}",
        "pose", "stage (ms)", "p50", "p95", "p99"
    );
    let stat = |f: fn(&Trip) -> f64| percentiles(&trips, f);
    let camera = row("capture -> frame published", stat(|t| t.camera_ms));
    let pose = row("frame -> poses published", stat(|t| t.pose_ms));
    let corr = row("poses -> command published", stat(|t| t.correspondence_ms));
    let arm = row("command -> applied by the arm", stat(|t| t.arm_ms));
    let e2e = row("end to end (capture -> applied)", stat(|t| t.end_to_end_ms));
    let lag = sup
        .monitor
        .paths
        .as_ref()
        .and_then(|p| metrics::lag::follow_lag(&p.target, &p.ee_monotonic(), 500.0));
    println!(
            "{name:<6} start-up {:.2} s (start -> the arm tracking the operator); follow lag {} (RMS {} mm over {} s of motion)",
            startup_s.unwrap_or(f64::NAN),
            lag.map_or("-".to_owned(), |l| format!("{:.0} ms", l.lag_ms)),
            lag.map_or("-".to_owned(), |l| format!("{:.1}", l.rms_mm)),
            lag.map_or("-".to_owned(), |l| format!("{:.1}", l.motion_s)),
        );
    let pose_rate = c.poses as f64 / wall;
    println!(
            "{name:<6} rates: camera {:.1} Hz, poses {pose_rate:.1} Hz, commands {:.1} Hz, applied {:.1}/s; dropped: pose {}, correspondence {}, arm {} (and {} replaced by a newer one within their control tick)",
            c.frames as f64 / wall,
            c.commands as f64 / wall,
            trips.len() as f64 / wall,
            c.pose_dropped,
            c.correspondence_dropped,
            c.arm_dropped,
            c.arm_superseded
        );
    let mut procs = serde_json::Map::new();
    let programs: Vec<String> = Stage::ALL
        .iter()
        .map(|s| sup.pipeline.process(*s).program.name.clone())
        .chain(["teleop".to_owned()])
        .collect();
    for (i, program) in programs.into_iter().enumerate() {
        if let (Some((c0, _)), Some((c1, rss))) = (cpu0[i], cpu1[i]) {
            let cpu = 100.0 * (c1 - c0) / wall;
            println!("{name:<6}   {program:<20} CPU {cpu:>5.1}%  peak RSS {rss:>6.1} MiB");
            procs.insert(
                program,
                serde_json::json!({ "cpu_percent": cpu, "peak_rss_mib": rss }),
            );
        }
    }
    Ok(serde_json::json!({
        "end_to_end_ms": e2e, "stages_ms": { "camera": camera, "pose": pose, "correspondence": corr, "arm": arm },
        "pose_rate_hz": pose_rate, "camera_rate_hz": c.frames as f64 / wall,
        "dropped": { "pose": c.pose_dropped, "correspondence": c.correspondence_dropped, "arm": c.arm_dropped },
        "arm_superseded": c.arm_superseded,
        "processes": procs, "seconds": wall,
        "startup_s": startup_s, "follow_lag_ms": lag.map(|l| l.lag_ms),
        "follow_rms_mm": lag.map(|l| l.rms_mm), "under_load": spec.load,
        "console_open": spec.console,
    }))
}
