//! The live RealSense camera stage's settings (`scripts/realsense-camera`, Python: it reads the
//! same JSON with `--stage-config FILE`).

use clap::Args;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Which RealSense (or .bag played through librealsense) and at what rate.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealsenseConfig {
    /// The device's serial number (default: the first RealSense found).
    #[arg(long)]
    pub serial: Option<String>,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 30)]
    pub fps: u32,
    /// Play this .bag recording through librealsense instead of a device.
    #[arg(long)]
    pub bag: Option<PathBuf>,
    /// With --bag: start again at the end.
    #[arg(long = "loop")]
    pub looping: bool,
}

crate::defaults_from_clap!(RealsenseConfig);
