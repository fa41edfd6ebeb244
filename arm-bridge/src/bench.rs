//! `arm-bridge bench`: what one control period of the simulated arm costs (inverse kinematics
//! plus the physics steps), as a real-time factor, for one and two arms, and with the robot
//! cameras rendered beside it.

use crate::backend::ArmBackend;
use crate::demos::{down, sim_bridge, track};
use crate::joint_controller::ControllerConfig;
use crate::robot::Robot;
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
pub fn period_cost(robot: &'static Robot, periods: usize) -> anyhow::Result<Vec<PeriodCost>> {
    let mut out = Vec::new();
    for (scene, kind) in [("single arm", SceneKind::Single), ("two arms", SceneKind::Dual)] {
        let mut arm = sim_bridge(robot, kind, ControllerConfig::default())?;
        let n = arm.backend.arm_count();
        let base = Vector3::new(0.35, 0.0, 0.15) * robot.task_scale();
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
        let p = metrics::stats::Percentiles::of(&costs).expect("periods were timed");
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
pub fn render_cost(robot: &'static Robot, seconds: f64) -> anyhow::Result<Vec<RenderCost>> {
    let mut out = Vec::new();
    for (cameras, mesh_faces) in [
        ("not rendered", None),
        ("full meshes", Some(0)),
        (
            "coarse meshes (default)",
            Some(RenderConfig::default().mesh_faces),
        ),
    ] {
        let mut arm = sim_bridge(robot, SceneKind::Single, ControllerConfig::default())?;
        if let Some(mesh_faces) = mesh_faces {
            arm.backend.render_cameras(RenderConfig {
                mesh_faces,
                ..RenderConfig::default()
            });
            std::thread::sleep(std::time::Duration::from_millis(800)); // the renderer's start-up
        }
        let period = std::time::Duration::from_secs_f64(arm.backend.period());
        let base = Vector3::new(0.35, 0.0, 0.15) * robot.task_scale();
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
        let p = metrics::stats::Percentiles::of(&costs).expect("periods were timed");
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

/// The response to a 5 cm step along one axis, the command sent every control period through
/// the node's gates (whose target speed limit shapes it, as it would a jump of the hand).
#[derive(Debug, Clone, Serialize)]
pub struct StepResponse {
    /// Along which base axis.
    pub axis: &'static str,
    /// How far the end effector went past the step, mm (0: none).
    pub overshoot_mm: f64,
    /// 10% to 90% of the step, ms.
    pub rise_ms: f64,
    /// Until it stays within 1 mm of the target, ms from the step.
    pub settle_ms: f64,
    /// Distance from the target 1.5 s after the step, mm.
    pub final_error_mm: f64,
}

/// The controller's response: steps along each axis, and how late it follows a hand-like path.
#[derive(Debug, Clone, Serialize)]
pub struct Response {
    /// 5 cm steps along x, y, z.
    pub steps: Vec<StepResponse>,
    /// The largest overshoot of the steps, mm.
    pub overshoot_mm: f64,
    /// The delay at which the end effector best matches a hand-like target path sent at 30 Hz
    /// (simulated time as the clock), ms.
    pub follow_lag_ms: Option<f64>,
    /// The RMS distance at that delay, mm.
    pub follow_rms_mm: Option<f64>,
    /// How far the end effector went past a stroke's end along the stroke, at most, mm.
    pub follow_overshoot_mm: f64,
}

/// The start of the step and follow runs, base frame.
const RESPONSE_START: Vector3<f64> = Vector3::new(0.35, 0.0, 0.2);

/// Sim time in ns (the follow-lag fit's clock).
fn sim_ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// The simulated arm behind its gate, leading its targets by `lead_periods`.
fn led_sim(
    robot: &'static Robot,
    config: ControllerConfig,
    lead_periods: f64,
) -> anyhow::Result<crate::bridge::Bridge<crate::sim::SimArm>> {
    let gate = crate::gate::GateConfig {
        lead_periods,
        ..robot.sim_gate_config()
    };
    Ok(crate::bridge::Bridge::new(
        crate::sim::SimArm::with_robot(robot, SceneKind::Single, config)?,
        gate,
    ))
}

/// Steps and follow lag of the simulated arm under `config`, its gate leading the targets by
/// `lead_periods` command periods.
pub fn response(
    robot: &'static Robot,
    config: ControllerConfig,
    lead_periods: f64,
) -> anyhow::Result<Response> {
    let start_p = RESPONSE_START * robot.task_scale();
    let mut steps = Vec::new();
    for (axis, dir) in [("x", Vector3::x()), ("y", Vector3::y()), ("z", Vector3::z())] {
        let mut arm = led_sim(robot, config, lead_periods)?;
        let start = crate::demos::goto(&mut arm, start_p, down(), 0.0, 5.0);
        anyhow::ensure!(start.reached, "the arm did not reach the step's start: {start:?}");
        // settle completely before the step
        for i in 0..100 {
            let _ = arm.command(0, &track(start_p, down(), 0.0), i);
            arm.step()?;
        }
        let origin = arm.ee(0).position;
        let target = start_p + dir * 0.05;
        let t0 = arm.backend.time();
        let mut trace = Vec::new();
        let mut seq = 1000;
        while arm.backend.time() - t0 < 1.5 {
            let _ = arm.command(0, &track(target, down(), 0.0), seq);
            seq += 1;
            arm.step()?;
            trace.push((arm.backend.time() - t0, arm.ee(0).position));
        }
        let along = |p: &Vector3<f64>| (p - origin).dot(&dir);
        let size = along(&target);
        let first = |f: f64| {
            trace
                .iter()
                .find(|(_, p)| along(p) >= f * size)
                .map_or(f64::NAN, |(t, _)| *t)
        };
        let settle = trace
            .iter()
            .rev()
            .find(|(_, p)| (p - target).norm() > 0.001)
            .map_or(0.0, |(t, _)| *t);
        let peak = trace.iter().map(|(_, p)| along(p)).fold(f64::MIN, f64::max);
        steps.push(StepResponse {
            axis,
            overshoot_mm: ((peak - size) * 1e3).max(0.0),
            rise_ms: (first(0.9) - first(0.1)) * 1e3,
            settle_ms: settle * 1e3,
            final_error_mm: trace.last().map_or(f64::NAN, |(_, p)| (p - target).norm() * 1e3),
        });
    }
    // A hand-like path: strokes of 8 cm that speed up and slow down (minimum jerk, 0.8 s), a
    // rest between them, along changing directions; setpoints at 30 Hz, as the pipeline sends.
    let mut arm = led_sim(robot, config, lead_periods)?;
    let start = crate::demos::goto(&mut arm, start_p, down(), 0.0, 5.0);
    anyhow::ensure!(start.reached, "the arm did not reach the path's start: {start:?}");
    let dirs = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(-1.0, -1.0, 0.5).normalize(),
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(0.5, 1.0, 1.0).normalize(),
    ];
    let (stroke, rest) = (0.8, 0.4);
    let path_at = |t: f64| -> Vector3<f64> {
        let mut p = start_p;
        let mut t = t;
        for d in dirs.iter().cycle().take(12) {
            let s = (t / stroke).clamp(0.0, 1.0);
            p += d * 0.08 * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5));
            t -= stroke + rest;
            if t < 0.0 {
                break;
            }
        }
        p
    };
    let t0 = arm.backend.time();
    let (mut target_path, mut ee_path) = (Vec::new(), Vec::new());
    let mut next_setpoint = 0.0;
    let mut command = track(start_p, down(), 0.0);
    let mut seq = 1000;
    // per stroke: how far past its end the end effector went, along it
    let mut past_end = vec![f64::MIN; dirs.len() * 3];
    while arm.backend.time() - t0 < 12.0 {
        let t = arm.backend.time() - t0;
        if t >= next_setpoint {
            let p = path_at(t);
            command = track(p, down(), 0.0);
            seq += 1;
            target_path.push((sim_ns(t0 + t), p.into()));
            next_setpoint += 1.0 / 30.0;
        }
        let _ = arm.command(0, &command, seq);
        arm.step()?;
        ee_path.push((sim_ns(arm.backend.time()), arm.ee(0).position.into()));
        // from the middle of stroke i to the start of the next
        let i = ((t - stroke / 2.0) / (stroke + rest)).floor();
        let into = t - stroke / 2.0 - i * (stroke + rest);
        if i >= 0.0 && (i as usize) < past_end.len() && into < stroke / 2.0 + rest {
            let i = i as usize;
            let end = path_at(i as f64 * (stroke + rest) + stroke);
            let along = (arm.ee(0).position - end).dot(&dirs[i % dirs.len()]);
            past_end[i] = past_end[i].max(along);
        }
    }
    let fit = metrics::lag::follow_lag(&target_path, &ee_path, 500.0);
    Ok(Response {
        overshoot_mm: steps.iter().map(|s| s.overshoot_mm).fold(0.0, f64::max),
        steps,
        follow_lag_ms: fit.map(|f| f.lag_ms),
        follow_rms_mm: fit.map(|f| f.rms_mm),
        follow_overshoot_mm: past_end.iter().fold(0.0f64, |m, &p| m.max(p * 1e3)),
    })
}

/// What the inverse-kinematics benchmark found for one arm.
#[derive(Debug, Clone, Serialize)]
pub struct IkBench {
    /// The arm.
    pub robot: &'static str,
    /// Its joints.
    pub joints: usize,
    /// Poses tried.
    pub poses: usize,
    /// What counts as solved, in words.
    pub criterion: &'static str,
    /// Share of the poses solved from the ready pose (with up to [`IK_RESTARTS`] restarts from
    /// random configurations).
    pub solved_share: f64,
    /// Share solved on the first try from the ready pose.
    pub first_try_share: f64,
    /// Time per solve, restarts included: mean and p99, microseconds.
    pub mean_us: f64,
    /// p99, microseconds.
    pub p99_us: f64,
    /// The median position error of the solutions, millimetres.
    pub position_error_p50_mm: f64,
    /// The median orientation error, degrees.
    pub rotation_error_p50_deg: f64,
}

/// Restarts from random configurations after a failed solve.
pub const IK_RESTARTS: usize = 4;

/// Iterations of one solve.
const IK_ITERATIONS: usize = 300;

/// `arm-bridge bench --ik`: `poses` end-effector poses made by forward kinematics from random
/// joint configurations within the limits (joints of more than a turn within one turn), each
/// solved from the ready pose. A 6- or 7-joint arm must come within 1 mm and 1 degree; a
/// 5-joint arm within 1 mm in position (its orientation as near as its joints allow).
pub fn ik(robot: &'static Robot, poses: usize, seed: u64) -> anyhow::Result<IkBench> {
    use crate::kinematics::{Kinematics, DOF};
    let mut arm = crate::sim::SimArm::with_robot(robot, SceneKind::Single, ControllerConfig::default())?;
    let mut kin = crate::sim::model::ArmKinematics {
        sim: &mut arm.sim,
        arm: 0,
    };
    let limits = kin.joint_limits();
    let n = robot.dof();
    let ready = robot.ready_q();
    let mut state = seed.max(1);
    let mut uniform = move || {
        // xorshift64*
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut random_q = |limits: &[[f64; 2]; DOF]| -> [f64; DOF] {
        std::array::from_fn(|j| {
            if j >= n {
                return 0.0;
            }
            let [lo, hi] = limits[j];
            let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
            lo + (hi - lo) * uniform()
        })
    };
    let full = robot.follows_full_pose();
    let ok = |s: &crate::ik::IkSolution| {
        s.position_error_m < 1e-3 && (!full || s.rotation_error_rad < 1f64.to_radians())
    };
    let (mut solved, mut first, mut times, mut pos, mut rot) = (0, 0, Vec::new(), Vec::new(), Vec::new());
    for _ in 0..poses {
        let truth = random_q(&limits);
        let (p, r, _) = kin.forward(&truth);
        let t0 = std::time::Instant::now();
        let mut sol = crate::ik::solve(&mut kin, &ready, &p, &r, IK_ITERATIONS);
        let first_ok = ok(&sol);
        let mut tries = 0;
        while !ok(&sol) && tries < IK_RESTARTS {
            let seed_q = random_q(&limits);
            let again = crate::ik::solve(&mut kin, &seed_q, &p, &r, IK_ITERATIONS);
            if again.position_error_m + 0.1 * again.rotation_error_rad
                < sol.position_error_m + 0.1 * sol.rotation_error_rad
            {
                sol = again;
            }
            tries += 1;
        }
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        first += usize::from(first_ok);
        solved += usize::from(ok(&sol));
        pos.push(sol.position_error_m * 1e3);
        rot.push(sol.rotation_error_rad.to_degrees());
    }
    let quantile = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let count = poses.max(1) as f64;
    Ok(IkBench {
        robot: robot.name,
        joints: n,
        poses,
        criterion: if full {
            "1 mm and 1 degree"
        } else {
            "1 mm (position)"
        },
        solved_share: solved as f64 / count,
        first_try_share: first as f64 / count,
        mean_us: times.iter().sum::<f64>() / count,
        p99_us: quantile(&mut times, 0.99),
        position_error_p50_mm: quantile(&mut pos, 0.5),
        rotation_error_p50_deg: quantile(&mut rot, 0.5),
    })
}

/// What the SO-100's bus sustains.
#[derive(Debug, Clone, Serialize)]
pub struct BusBench {
    /// Bus cycles (a sync read of six positions, then a sync write of six goals) run.
    pub cycles: u64,
    /// Cycles per second measured on the device.
    pub cycles_per_s: f64,
    /// One cycle's wall time, p50 and p99, ms.
    pub cycle_p50_ms: f64,
    /// 99th percentile.
    pub cycle_p99_ms: f64,
    /// Bytes a cycle puts on the wire, both ways.
    pub bytes_per_cycle: usize,
    /// The cycles per second 1 Mbaud allows (10 bits a byte, the servos answering at once),
    /// before the USB adapter's own latency.
    pub wire_limit_per_s: f64,
}

/// Runs bus cycles on `port` for `seconds` as fast as they go, with torque as it is (the goals
/// written are the positions read: nothing moves).
pub fn so100_bus(port: &std::path::Path, seconds: f64) -> anyhow::Result<BusBench> {
    use crate::feetech::bus::{Bus, BAUD};
    use crate::feetech::protocol::{self as p, reg};
    let ids = crate::feetech::server::IDS;
    let mut bus = Bus::open(port, BAUD, std::time::Duration::from_millis(20))?;
    let mut costs = Vec::new();
    let start = std::time::Instant::now();
    while start.elapsed().as_secs_f64() < seconds {
        let t = std::time::Instant::now();
        let answers = bus.sync_read(reg::PRESENT_POSITION, &ids)?;
        let goals: Vec<(u8, u16)> = answers
            .iter()
            .zip(ids)
            .filter_map(|(a, id)| {
                a.as_ref()
                    .ok()
                    .map(|(_, d)| (id, u16::from_le_bytes([d[0], d[1]])))
            })
            .collect();
        anyhow::ensure!(goals.len() == ids.len(), "a servo did not answer: {answers:?}");
        bus.sync_write(reg::GOAL_POSITION, &goals)?;
        costs.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let wall = start.elapsed().as_secs_f64();
    let words: Vec<(u8, [u8; 2])> = ids.iter().map(|&i| (i, [0, 0])).collect();
    let data: Vec<(u8, &[u8])> = words.iter().map(|(i, w)| (*i, &w[..])).collect();
    let bytes = p::sync_read(reg::PRESENT_POSITION.0, 2, &ids).len()
        + ids.len() * p::status(1, 0, &[0, 0]).len()
        + p::sync_write(reg::GOAL_POSITION.0, &data).len();
    let pct = metrics::stats::Percentiles::of(&costs);
    Ok(BusBench {
        cycles: costs.len() as u64,
        cycles_per_s: costs.len() as f64 / wall,
        cycle_p50_ms: pct.map_or(f64::NAN, |p| p.p50),
        cycle_p99_ms: pct.map_or(f64::NAN, |p| p.p99),
        bytes_per_cycle: bytes,
        wire_limit_per_s: f64::from(BAUD) / 10.0 / bytes as f64,
    })
}
