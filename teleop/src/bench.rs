//! `teleop bench`: the pipeline on the synthetic operator (fixed script, looping) for both pose
//! variants: per-stage latency, rates, drops, and each process's CPU and peak memory.

use crate::config::TeleopConfig;
use crate::monitor::{percentiles, Trip};
use crate::stages::StageEvent;
use crate::supervise::Supervisor;
use shared_types::config::{value_name, Performance, PoseVariant};
use shared_types::stats::Percentiles;
use shared_types::Stage;
use std::time::{Duration, Instant};

/// Runs the benchmark; returns the JSON it also prints as a table.
/// Each variant with the console closed, and the depth variant once more with the console
/// open (its views drawn and encoded as for a browser watching).
pub fn run(seconds: f64, rate: f64) -> anyhow::Result<serde_json::Value> {
    anyhow::ensure!(
        seconds > 0.0 && seconds.is_finite(),
        "--seconds must be a positive number, got {seconds}"
    );
    anyhow::ensure!(
        rate > 0.0 && rate <= 120.0,
        "--rate must be in (0, 120] Hz, got {rate}"
    );
    let mut results = serde_json::Map::new();
    for (variant, console_open) in [
        (PoseVariant::Depth, false),
        (PoseVariant::Mono, false),
        (PoseVariant::Depth, true),
    ] {
        let name = if console_open {
            format!("{}+console", value_name(&variant))
        } else {
            value_name(&variant)
        };
        let console = console_open.then(|| std::net::SocketAddr::from(([127, 0, 0, 1], 0)));
        let mut config = TeleopConfig::default();
        config.pose.variant = variant;
        config.camera.rate_hz = Some(rate);
        config.camera.performance = Performance::Fixed;
        config.supervisor.domain = format!("bench_{}", name.replace('+', "_"));
        config.supervisor.restart = false;
        let dir = crate::run_dir(&format!("bench-{name}"));
        let mut sup = Supervisor::start(&config, &dir, console)?;
        // Warm-up: models load, the first palm detections run.
        let warm = Instant::now();
        while warm.elapsed() < Duration::from_secs(5) {
            sup.step(Duration::from_millis(50))?;
        }
        sup.monitor.reset();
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
                if let StageEvent::Died {
                    stage,
                    status,
                    last_error,
                    ..
                } = ev
                {
                    anyhow::bail!(
                        "{stage} died during the benchmark ({status}): {last_error}; see {}",
                        dir.display()
                    );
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
        let pose_rate = c.poses as f64 / wall;
        println!(
            "{name:<6} rates: camera {:.1} Hz, poses {pose_rate:.1} Hz, commands {:.1} Hz, applied {:.1}/s; dropped: pose {}, correspondence {}, arm {}",
            c.frames as f64 / wall,
            c.commands as f64 / wall,
            trips.len() as f64 / wall,
            c.pose_dropped,
            c.correspondence_dropped,
            c.arm_dropped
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
        results.insert(
            name,
            serde_json::json!({
                "end_to_end_ms": e2e, "stages_ms": { "camera": camera, "pose": pose, "correspondence": corr, "arm": arm },
                "pose_rate_hz": pose_rate, "camera_rate_hz": c.frames as f64 / wall,
                "dropped": { "pose": c.pose_dropped, "correspondence": c.correspondence_dropped, "arm": c.arm_dropped },
                "processes": procs, "seconds": wall,
            }),
        );
    }
    Ok(serde_json::Value::Object(results))
}
