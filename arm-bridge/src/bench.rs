//! `arm-bridge bench`: what one control period of the simulated arm costs (inverse kinematics
//! plus the physics steps), as a real-time factor, for one and two arms.

use crate::backend::ArmBackend;
use crate::demos::{down, sim_bridge, track};
use crate::gate::GateConfig;
use crate::joint_controller::ControllerConfig;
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

/// Times `periods` control periods of each scene on a moving target.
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
