//! `teleop ablation`: the paper's ablation of dynamic motion scaling (its section V-C). The
//! same closed-loop operator, with the same seeds, does one task through the whole pipeline
//! with dynamic scaling and with each constant alpha; success and time come from the
//! simulation. Writes `{"dynamic": {"success_rate", "time_s", "trials"}, "constant": {"0.03":
//! {...}, ...}}` and an SVG of alpha over time (one trial per condition), like the paper's
//! figure 4.

use crate::config::{TaskRun, TeleopConfig};
use crate::demo::{DemoSummary, TaskOutcome};
use std::path::Path;
use task_scenes::Task;

/// One condition's trials.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Condition {
    /// Constant alpha (`None`: dynamic scaling).
    pub constant_alpha: Option<f64>,
    /// Each trial's outcome.
    pub trials: Vec<TaskOutcome>,
    /// Each trial's alpha over time ([seconds, alpha]).
    pub alpha_over_time: Vec<Vec<(f64, f32)>>,
    /// Clutch engagements per trial.
    pub clutches: Vec<u32>,
}

impl Condition {
    /// Fraction of trials that succeeded.
    pub fn success_rate(&self) -> f64 {
        if self.trials.is_empty() {
            return 0.0;
        }
        self.trials.iter().filter(|t| t.success).count() as f64 / self.trials.len() as f64
    }

    /// Mean time to completion of the successful trials, seconds.
    pub fn time_s(&self) -> Option<f64> {
        let t: Vec<f64> = self
            .trials
            .iter()
            .filter(|t| t.success)
            .filter_map(|t| t.time_s)
            .collect();
        (!t.is_empty()).then(|| t.iter().sum::<f64>() / t.len() as f64)
    }

    fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "success_rate": self.success_rate(),
            "time_s": self.time_s(),
            "trials": self.trials,
            "clutches": self.clutches,
            "alpha_over_time": self.alpha_over_time,
        })
    }
}

/// The ablation's results.
#[derive(Debug, Clone)]
pub struct Ablation {
    /// The task.
    pub task: Task,
    /// The operator's time limit per trial, seconds.
    pub time_limit_s: f64,
    /// Dynamic scaling.
    pub dynamic: Condition,
    /// Each constant alpha.
    pub constant: Vec<Condition>,
}

impl Ablation {
    /// The JSON the issue asks for, with each trial's outcome.
    pub fn table(&self) -> serde_json::Value {
        let constant: serde_json::Map<String, serde_json::Value> = self
            .constant
            .iter()
            .map(|c| (alpha_key(c.constant_alpha.unwrap_or_default()), c.summary()))
            .collect();
        serde_json::json!({
            "task": self.task.name(),
            "time_limit_s": self.time_limit_s,
            "dynamic": self.dynamic.summary(),
            "constant": constant,
        })
    }
}

/// A constant alpha as the table names it: always with a decimal point ("0.03", "0.3", "1.0").
fn alpha_key(alpha: f64) -> String {
    format!("{alpha:?}")
}

fn condition(
    task: Task,
    constant_alpha: Option<f64>,
    trials: u32,
    time_limit_s: f64,
) -> anyhow::Result<Condition> {
    let mut c = Condition {
        constant_alpha,
        trials: Vec::new(),
        alpha_over_time: Vec::new(),
        clutches: Vec::new(),
    };
    for trial in 0..trials {
        // SIGINT/SIGTERM stops the whole ablation, not the trial it came in
        anyhow::ensure!(
            !transport::termination_requested(),
            "stopped by a signal before {} trial {}",
            constant_alpha.map_or("dynamic scaling".to_owned(), |a| format!("constant alpha {a}")),
            trial + 1
        );
        let seed = 7 + u64::from(trial);
        // the defaults, in the domain RGBD_TELEOP_DOMAIN names (as every teleop command)
        let config = TeleopConfig {
            task: Some(TaskRun {
                task,
                constant_alpha,
                seed,
                time_limit_s,
            }),
            ..TeleopConfig::load(None)?
        };
        let name = match constant_alpha {
            Some(a) => format!("ablation-{}-alpha{a}-seed{seed}", task.name()),
            None => format!("ablation-{}-dynamic-seed{seed}", task.name()),
        };
        let record = crate::run_dir(&name).with_extension("mcap");
        if let Some(parent) = record.parent() {
            std::fs::create_dir_all(parent)?;
        }
        tracing::info!(
            "{} trial {} of {trials} (seed {seed})",
            constant_alpha.map_or("dynamic scaling".to_owned(), |a| format!("constant alpha {a}")),
            trial + 1
        );
        let summary: DemoSummary = crate::demo::run(config, &record, true, None, None, false)?;
        anyhow::ensure!(
            !transport::termination_requested(),
            "stopped by a signal during trial {} (its recording: {})",
            trial + 1,
            record.display()
        );
        let outcome = summary
            .task
            .ok_or_else(|| anyhow::anyhow!("the demo ran no task"))?;
        tracing::info!(
            "  success {} in {} s; {} of {} objects done",
            outcome.success,
            outcome.time_s.map_or("-".into(), |t| format!("{t:.1}")),
            outcome.progress.objects_done,
            outcome.progress.objects
        );
        c.trials.push(outcome);
        c.alpha_over_time.push(summary.alpha_over_time);
        c.clutches.push(summary.clutch_use.engagements);
    }
    Ok(c)
}

/// Runs every condition, `trials` times each.
pub fn run(task: Task, trials: u32, alphas: &[f64], time_limit_s: f64) -> anyhow::Result<Ablation> {
    let dynamic = condition(task, None, trials, time_limit_s)?;
    let constant = alphas
        .iter()
        .map(|a| condition(task, Some(*a), trials, time_limit_s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Ablation {
        task,
        time_limit_s,
        dynamic,
        constant,
    })
}

/// Writes the table as JSON and the plot as SVG.
pub fn write(a: &Ablation, json: &Path, plot: &Path) -> anyhow::Result<()> {
    let w = |p: &Path, text: String| {
        std::fs::write(p, text).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", p.display()))
    };
    w(json, format!("{:#}\n", a.table()))?;
    w(plot, svg(a))
}

/// Alpha over time, one panel per condition (its first trial), as steps: the paper's figure 4.
pub fn svg(a: &Ablation) -> String {
    let conditions: Vec<&Condition> = std::iter::once(&a.dynamic).chain(&a.constant).collect();
    let (w, ph, left, top) = (720.0, 130.0, 60.0, 30.0);
    let h = top + ph * conditions.len() as f64 + 30.0;
    let t_max = conditions
        .iter()
        .filter_map(|c| c.alpha_over_time.first())
        .filter_map(|s| s.last().map(|p| p.0))
        .fold(a.time_limit_s.min(30.0), f64::max)
        .max(1.0);
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"18\" font-size=\"14\">{}: alpha over time (first trial of each condition)</text>\n",
        a.task.name()
    );
    let pw = w - left - 20.0;
    for (k, c) in conditions.iter().enumerate() {
        let y0 = top + ph * k as f64;
        let (py, pheight) = (y0 + 10.0, ph - 40.0);
        let x = |t: f64| left + pw * (t / t_max).clamp(0.0, 1.0);
        // A square-root scale: 0, the fine 0.02 and the coarse 0.3 all apart.
        let a_max = c.constant_alpha.unwrap_or(0.0).max(0.3);
        let y = |v: f64| py + pheight * (1.0 - (v / a_max).max(0.0).sqrt());
        let label = match c.constant_alpha {
            Some(v) => format!("constant alpha {v}"),
            None => "dynamic scaling".to_owned(),
        };
        let outcome = c
            .trials
            .first()
            .map_or(String::new(), |t| match (t.success, t.time_s) {
                (true, Some(s)) => format!(" - success in {s:.0} s"),
                _ => format!(" - failed within {:.0} s", a.time_limit_s),
            });
        out.push_str(&format!(
            "<rect x=\"{left}\" y=\"{py}\" width=\"{pw}\" height=\"{pheight}\" fill=\"none\" stroke=\"#999\"/>\n\
             <text x=\"{left}\" y=\"{}\">{label}{outcome}</text>\n",
            py - 2.0
        ));
        for v in [0.0, 0.02, 0.3, 1.0] {
            if v <= a_max {
                out.push_str(&format!(
                    "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" font-size=\"10\">{v}</text>\n",
                    left - 4.0,
                    y(v) + 3.0
                ));
            }
        }
        let Some(series) = c.alpha_over_time.first() else {
            continue;
        };
        let mut d = String::new();
        let mut last: Option<f64> = None;
        for &(t, v) in series {
            let v = f64::from(v);
            match last {
                None => d.push_str(&format!("M{:.1},{:.1}", x(t), y(v))),
                Some(_) => d.push_str(&format!(" H{:.1} V{:.1}", x(t), y(v))),
            }
            last = Some(v);
        }
        let end = c.trials.first().and_then(|t| t.time_s).unwrap_or(t_max);
        if last.is_some() {
            d.push_str(&format!(
                " H{:.1}",
                x(end.max(series.last().map_or(0.0, |p| p.0)))
            ));
        }
        out.push_str(&format!(
            "<path d=\"{d}\" fill=\"none\" stroke=\"#1f5fbf\" stroke-width=\"1.5\"/>\n"
        ));
    }
    let base = top + ph * conditions.len() as f64;
    out.push_str(&format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">seconds from the first driving command (0 - {t_max:.0} s); alpha on a square-root scale</text>\n</svg>\n",
        left + pw / 2.0,
        base
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_names_each_constant_alpha_with_its_decimal_point() {
        let condition = |a: Option<f64>| Condition {
            constant_alpha: a,
            trials: Vec::new(),
            alpha_over_time: Vec::new(),
            clutches: Vec::new(),
        };
        let a = Ablation {
            task: Task::PegInHole,
            time_limit_s: 120.0,
            dynamic: condition(None),
            constant: [0.03, 0.3, 1.0].map(|x| condition(Some(x))).to_vec(),
        };
        let t = a.table();
        let keys: Vec<&String> = t["constant"].as_object().unwrap().keys().collect();
        assert_eq!(keys, ["0.03", "0.3", "1.0"]);
        assert_eq!(t["dynamic"]["success_rate"], 0.0);
    }
}
