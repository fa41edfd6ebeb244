//! Each stage's configuration as one typed struct, and how the supervisor hands it over.
//!
//! A stage's command line and the supervisor share one definition: every struct here is both a
//! set of clap flags (the stage flattens it into its `run` command, so people keep typing
//! `--rate 15`) and a serde value (the supervisor writes it whole to a JSON file and starts the
//! stage with `--stage-config FILE`). No flag strings are built by hand anywhere, so a setting
//! cannot be dropped or misspelt between the two. In a hand-over an unknown key is an error and
//! a key left out takes the flag's default (so a file written by hand may name only what it
//! changes).
//!
//! # Examples
//!
//! ```
//! use stage_config::{handover, PoseConfig};
//!
//! let config = PoseConfig { threads: 2, ..PoseConfig::default() };
//! let dir = std::env::temp_dir().join(format!("stage-config-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let file = dir.join("pose-node.json");
//! handover::write(&file, &config).unwrap();
//! assert_eq!(handover::read::<PoseConfig>(&file).unwrap(), config);
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```
#![warn(missing_docs)]

mod arm;
mod camera;
mod correspondence;
pub mod correspondence_settings;
pub mod handover;
mod pose;
mod realsense;

pub use arm::{parse_point, ArmConfig, RENDER_MAX_FACES};
pub use camera::CameraConfig;
pub use correspondence::{CorrespondenceConfig, OperatorFrameKind};
pub use pose::{PoseConfig, PoseConfigError, MAX_WAIT_MS};
pub use realsense::RealsenseConfig;

/// The flag a stage reads its handed-over configuration from (`--stage-config FILE`).
pub const STAGE_CONFIG_FLAG: &str = "--stage-config";

/// The defaults of a flag set, as its clap definition gives them: the one place a default is
/// written, so `Default`, the command line and a hand-over missing nothing agree.
pub(crate) fn clap_defaults<T: clap::Args + clap::FromArgMatches>() -> T {
    let command = T::augment_args(clap::Command::new("defaults").no_binary_name(true));
    let matches = command
        .try_get_matches_from(std::iter::empty::<&str>())
        .expect("every flag of a stage configuration has a default or is optional");
    T::from_arg_matches(&matches).expect("clap's own matches fit its own flags")
}

/// Implements `Default` through [`clap_defaults`].
macro_rules! defaults_from_clap {
    ($($t:ty),*) => {$(
        impl Default for $t {
            fn default() -> Self {
                $crate::clap_defaults()
            }
        }
    )*};
}
pub(crate) use defaults_from_clap;
