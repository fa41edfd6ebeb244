//! `arm-bridge bench`: what one control period of the simulated arm costs (inverse kinematics
//! plus the physics steps), as a real-time factor, for one and two arms, and with the robot
//! cameras rendered beside it.

use crate::backend::ArmBackend;
use crate::demos::{down, sim_bridge, track};
use crate::gate::GateConfig;
use crate::joint_controller::ControllerConfig;
use crate::sim::render::RenderConfig;
use crate::sim::scene::SceneKind;
use nalgebra::Vector3;
use serde::Serialize;

/// One scene's figures.
#[derive(Debug, Clone, Serialize)]
pub struct PeriodCost {
    /// The scene.
    pub scene: &'static str,
    /// Periods timed.
    pub periods: usize,
    /// The control period, ms.
    pub control_period_ms: f64,
    /// Mean wall time of one period, ms.
    pub cost_per_period_ms: f64,
    /// 99th percentile of one period's wall time, ms.
    pub cost_p99_ms: f64,
    /// Simulated time over wall time.
    pub realtime_factor: f64,
}

/// Times `periods` control periods of each scene on a moving target, as fast as they run: one
/// arm, two arms.
pub fn period_cost(periods: usize) -> anyhow::Result<Vec<PeriodCost>> {
    let mut out = Vec::new();
    for (scene, kind) in [("single arm", SceneKind::Single), ("two arms", SceneKind::Dual)] {
        let mut arm = sim_bridge(kind, ControllerConfig::default(), GateConfig::default())?;
        let n = arm.backend.arm_count();
        let base = Vector3::new(0.35, 0.0, 0.15);
        let mut costs = Vec::with_capacity(periods);
        let t = std::time::Instant::now();
        for i in 0..periods.max(1) {
            let phase = i as f64 * arm.backend.period();
            let p = base + Vector3::new(0.05 * phase.sin(), 0.08 * (0.7 * phase).sin(), 0.04 * phase.cos());
            let t0 = std::time::Instant::now();
            for a in 0..n {
                let _ = arm.command(a, &track(p, down(), 0.0), i as u64);
            }
            arm.step()?;
            costs.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let wall = t.elapsed().as_secs_f64();
        let p = shared_types::stats::Percentiles::of(&costs).expect("periods were timed");
        out.push(PeriodCost {
            scene,
            periods,
            control_period_ms: arm.backend.period() * 1e3,
            cost_per_period_ms: p.mean,
            cost_p99_ms: p.p99,
            realtime_factor: arm.backend.time() / wall,
        });
    }
    Ok(out)
}

/// One arm paced in real time (a period every 10 ms, as the node runs it) for `seconds`, with
/// its cameras rendered on their own thread or not: what rendering costs the control period.
#[derive(Debug, Clone, Serialize)]
pub struct RenderCost {
    /// What was rendered: "not rendered", "full meshes", "coarse meshes (default)".
    pub cameras: &'static str,
    /// Control periods timed.
    pub periods: usize,
    /// Median wall time of one period's work, ms.
    pub cost_p50_ms: f64,
    /// 99th percentile, ms.
    pub cost_p99_ms: f64,
    /// Camera snapshots rendered per second (each of the two cameras once).
    pub rendered_hz: f64,
    /// CPU time of the render thread per snapshot (both cameras), ms.
    pub cpu_ms_per_snapshot: f64,
    /// The render thread's CPU time over the wall time, percent of one core.
    pub render_cpu_percent: f64,
}

/// The control period with rendering off, then on with gym-xarm's full meshes, then on with
/// the coarse meshes rendered by default.
pub fn render_cost(seconds: f64) -> anyhow::Result<Vec<RenderCost>> {
    let mut out = Vec::new();
    for (cameras, mesh_faces) in [
        ("not rendered", None),
        ("full meshes", Some(0)),
        (
            "coarse meshes (default)",
            Some(RenderConfig::default().mesh_faces),
        ),
    ] {
        let mut arm = sim_bridge(
            SceneKind::Single,
            ControllerConfig::default(),
            GateConfig::default(),
        )?;
        if let Some(mesh_faces) = mesh_faces {
            arm.backend.render_cameras(RenderConfig {
                mesh_faces,
                ..RenderConfig::default()
            });
            std::thread::sleep(std::time::Duration::from_millis(800)); // the renderer's start-up
        }
        let period = std::time::Duration::from_secs_f64(arm.backend.period());
        let base = Vector3::new(0.35, 0.0, 0.15);
        let start = std::time::Instant::now();
        let (rendered0, cpu0) = (arm.backend.frames_rendered(), arm.backend.render_cpu_s());
        let mut costs = Vec::new();
        let mut i = 0u64;
        while start.elapsed().as_secs_f64() < seconds {
            let phase = i as f64 * arm.backend.period();
            let p = base + Vector3::new(0.05 * phase.sin(), 0.08 * (0.7 * phase).sin(), 0.04 * phase.cos());
            let t0 = std::time::Instant::now();
            let _ = arm.command(0, &track(p, down(), 0.0), i);
            arm.step()?;
            costs.push(t0.elapsed().as_secs_f64() * 1e3);
            i += 1;
            std::thread::sleep(
                (start + period.mul_f64(i as f64)).saturating_duration_since(std::time::Instant::now()),
            );
        }
        let wall = start.elapsed().as_secs_f64();
        let p = shared_types::stats::Percentiles::of(&costs).expect("periods were timed");
        let rendered = arm.backend.frames_rendered() - rendered0;
        let cpu = arm.backend.render_cpu_s() - cpu0;
        out.push(RenderCost {
            cameras,
            periods: costs.len(),
            cost_p50_ms: p.p50,
            cost_p99_ms: p.p99,
            rendered_hz: rendered as f64 / wall,
            cpu_ms_per_snapshot: if rendered > 0 {
                cpu * 1e3 / rendered as f64
            } else {
                0.0
            },
            render_cpu_percent: cpu / wall * 100.0,
        });
    }
    Ok(out)
}
