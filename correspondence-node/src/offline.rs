//! correspondence-node's commands besides `run`: the calibration from recorded strokes or live
//! from the hand-pose stream (the same wizard the console drives, prompting on a terminal), and
//! `map`, which maps wrist positions through a calibration.

use crate::calibration::{calibrate, Calibration, StrokeLimits};
use crate::mapping::OperatorFrame;
use crate::wizard::{Wizard, WizardEvent, WizardTiming};
use anyhow::{bail, Context, Result};
use nalgebra::Vector3;
use serde::Deserialize;
use shared_types::calibration::{WizardAction, WizardPhase};
use shared_types::command::FrameKind;
use shared_types::hands::HandPoses;
use std::io::{BufRead, Write};
use std::path::Path;
use std::time::{Duration, Instant};
use transport::{StreamSubscriber, TeleopNode};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Samples {
    x: Vec<[f64; 3]>,
    y: Vec<[f64; 3]>,
    z: Vec<[f64; 3]>,
}

/// Calibrates from strokes saved as `{"x":[[x,y,z],...],"y":[...],"z":[...]}`.
pub fn calibrate_samples(path: &Path, limits: &StrokeLimits) -> Result<Calibration> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read samples {}", path.display()))?;
    let s: Samples = serde_json::from_str(&text).with_context(|| {
        format!(
            "{} must be {{\"x\":[[x,y,z],...],\"y\":[...],\"z\":[...]}} (camera frame, metres)",
            path.display()
        )
    })?;
    Ok(calibrate([&s.x, &s.y, &s.z], limits)?)
}

/// Live calibration from the hand-pose stream on a terminal: the wizard prompts for each axis
/// with a countdown, records the stroke, and accepts it when it fits (a refused stroke is
/// recorded again, three times at most).
pub fn calibrate_live(
    node: &TeleopNode,
    limits: &StrokeLimits,
    timing: WizardTiming,
    out: &mut dyn Write,
) -> Result<Calibration> {
    let poses = StreamSubscriber::<HandPoses>::new(node)?;
    let mut wizard = Wizard::new(*limits, timing);
    let start = Instant::now();
    let mut request = 0u64;
    let mut next_id = || {
        request += 1;
        request
    };
    wizard.request(WizardAction::Start, next_id(), 0.0, 0.0, 0.0);
    let mut refused = 0;
    let mut shown = String::new();
    loop {
        let t = start.elapsed().as_secs_f64();
        if let Some(msg) = poses.wait_latest(Duration::from_millis(50))? {
            wizard.observe(&msg);
        }
        let event = wizard.tick(t);
        if wizard.message() != shown {
            shown = wizard.message().to_owned();
            let left = wizard.seconds_left(t);
            if left > 0.0 {
                writeln!(out, "{shown} ({left:.0} s)")?;
            } else {
                writeln!(out, "{shown}")?;
            }
        }
        match (event, wizard.phase()) {
            (Some(WizardEvent::StrokeFitted(..)), WizardPhase::Review) => {
                if let Some(WizardEvent::Calibrated(cal)) = wizard.accept(next_id(), t) {
                    return Ok(*cal);
                }
                if wizard.phase() == WizardPhase::Refused {
                    bail!("{}", wizard.message());
                }
            }
            (Some(WizardEvent::Refused(why)), _) => {
                refused += 1;
                if refused >= 3 {
                    bail!("calibration refused three times: {why}");
                }
                wizard.request(WizardAction::Redo, next_id(), 0.0, 0.0, t);
            }
            _ => {}
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapInput {
    t: f64,
    wrist_cam: [f64; 3],
}

/// Maps `{"t":F,"wrist_cam":[x,y,z]}` lines through the calibration at constant alpha, no
/// reset, origin p: writes `{"t":F,"p_wcf":[x,y,z]}` lines.
pub fn map_lines(
    cal: &Calibration,
    frame: FrameKind,
    alpha: f64,
    input: impl BufRead,
    mut out: impl Write,
) -> Result<()> {
    if !alpha.is_finite() {
        bail!("--alpha must be a finite number");
    }
    let op = OperatorFrame::new(cal);
    for (n, line) in input.lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let rec: MapInput = serde_json::from_str(&line)
            .with_context(|| format!("line {}: expected {{\"t\":F,\"wrist_cam\":[x,y,z]}}", n + 1))?;
        if !rec.t.is_finite() || rec.wrist_cam.iter().any(|v| !v.is_finite()) {
            bail!("line {}: NaN or infinite value", n + 1);
        }
        let p = op.map(&(Vector3::from(rec.wrist_cam) - cal.origin()), frame, alpha);
        if !p.iter().all(|v| v.is_finite()) {
            bail!(
                "line {}: the calibration maps this wrist to a non-finite point",
                n + 1
            );
        }
        writeln!(
            out,
            "{}",
            serde_json::json!({ "t": rec.t, "p_wcf": [p.x, p.y, p.z] })
        )?;
    }
    Ok(())
}
