//! `teleop calibrate`: the calibration wizard of a running pipeline, on a terminal. It starts
//! the correspondence's wizard, prints its prompts and countdowns, shows each stroke's fit and
//! asks whether to accept it (or accepts fits by itself with `--yes`); the calibration is
//! switched to as soon as the last stroke is accepted.

use crate::wizard_client::WizardClient;
use shared_types::calibration::{CalibrationStatus, WizardAction, WizardPhase};
use std::io::{BufRead, Write};
use std::time::{Duration, Instant};
use transport::{StreamSubscriber, TeleopNode};

/// Runs the wizard of the pipeline on `domain`; returns the calibration's path.
pub fn run(domain: &str, countdown_s: f64, stroke_s: f64, yes: bool) -> anyhow::Result<String> {
    let node = TeleopNode::in_domain("teleop-calibrate", domain)?;
    let status = StreamSubscriber::<CalibrationStatus>::new(&node)?;
    let mut client = WizardClient::new(&node)?;
    let first = status.wait_latest(Duration::from_secs(3))?;
    anyhow::ensure!(
        first.is_some(),
        "no correspondence-node answers on domain `{domain}`: start the pipeline first (`teleop run`)"
    );
    client.send(WizardAction::Start, countdown_s, stroke_s)?;
    let mut shown = String::new();
    let mut acted: Option<(u8, u8, u64)> = None;
    let stdin = std::io::stdin();
    let started = Instant::now();
    loop {
        let Some(w) = status.wait_latest(Duration::from_millis(200))? else {
            anyhow::ensure!(
                started.elapsed() < Duration::from_secs(5),
                "the correspondence stopped answering"
            );
            continue;
        };
        let msg = w.message.as_str().to_owned();
        if msg != shown {
            if w.seconds_left > 0.5 {
                println!("{msg} ({:.0} s)", w.seconds_left);
            } else {
                println!("{msg}");
            }
            shown = msg;
        }
        let phase = w.phase()?;
        let key = (w.phase, w.axis, w.request_id);
        if acted == Some(key) {
            continue;
        }
        match phase {
            WizardPhase::Review | WizardPhase::Refused => {
                let accept = phase == WizardPhase::Review
                    && (yes || {
                        print!("accept this stroke? [Y/n] ");
                        std::io::stdout().flush()?;
                        let mut line = String::new();
                        stdin.lock().read_line(&mut line)?;
                        !line.trim().eq_ignore_ascii_case("n")
                    });
                client.send(
                    if accept {
                        WizardAction::Accept
                    } else {
                        WizardAction::Redo
                    },
                    0.0,
                    0.0,
                )?;
                acted = Some(key);
            }
            WizardPhase::Done if w.request_id != 0 && !w.path.is_empty() => {
                return Ok(w.path.as_str().to_owned())
            }
            WizardPhase::Idle if acted.is_some() => anyhow::bail!("the calibration was cancelled"),
            _ => {}
        }
    }
}

/// The scripted operator's calibration, made as a user would from its strokes (camera-node
/// writes their ground truth, correspondence-node fits them) into `dir`: what the benchmark and
/// the system tests run the pipeline with, so the arm follows without the wizard.
pub fn scripted_calibration(dir: &std::path::Path) -> anyhow::Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir)?;
    let bin = crate::stages::bin_dir()?;
    let strokes = dir.join("strokes.json");
    let cal = dir.join("calibration.json");
    let run = |program: &str, args: Vec<std::ffi::OsString>| -> anyhow::Result<()> {
        let out = std::process::Command::new(bin.join(program))
            .args(&args)
            .output()?;
        anyhow::ensure!(
            out.status.success(),
            "{program} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        Ok(())
    };
    run("camera-node", vec!["--strokes".into(), strokes.clone().into()])?;
    run(
        "correspondence-node",
        vec![
            "calibrate".into(),
            "--samples".into(),
            strokes.into(),
            "--out".into(),
            cal.clone().into(),
        ],
    )?;
    Ok(cal)
}
