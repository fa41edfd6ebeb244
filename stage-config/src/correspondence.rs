//! correspondence-node's settings for a stream.

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The operator frame to map through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OperatorFrameKind {
    /// The fitted axes projected onto SO(3).
    Cartesian,
    /// The fitted axes as they are (repeating a stroke moves the arm along exactly that axis).
    Oblique,
}

/// Which calibration the correspondence starts from, where the wizard's goes, and its settings.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CorrespondenceConfig {
    /// Operator-frame calibration (CAL.json). Without one the arm holds until the wizard
    /// makes one.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Where a calibration made with the wizard is saved.
    #[arg(long)]
    pub calibration_out: Option<PathBuf>,
    /// Settings (TOML; every key optional; see the README).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the config's operator frame.
    #[arg(long, value_enum)]
    pub frame: Option<OperatorFrameKind>,
    /// Drive two arms: the right hand arm 0, the left hand arm 1.
    #[arg(long)]
    pub dual_arm: bool,
    /// The arm driven: its workspace scale multiplies every alpha (the SO-100's scenes are at
    /// half the large arms' size, so is the hand's motion on it), and an arm of five joints
    /// cannot follow every orientation (said at start).
    #[arg(long, value_enum, default_value = "xarm7")]
    pub robot: shared_types::config::RobotKind,
    /// The settings themselves, handed over whole (they replace `config`'s file; no flag: a
    /// person writes a TOML file and passes `--config`).
    #[arg(skip)]
    pub settings: Option<Box<crate::correspondence_settings::Config>>,
}

crate::defaults_from_clap!(CorrespondenceConfig);
