//! Where `scripts/setup.sh` installs the native libraries, models and test data, and how a node
//! finds them without any environment variable (with a hint of what to run when they are missing).

use std::path::{Path, PathBuf};

/// Overrides the install root (default `~/.cache/rgbd-teleop`).
pub const HOME_ENV: &str = "RGBD_TELEOP_HOME";

/// ONNX Runtime version the set-up installs (ort 2.0.0-rc.15 needs >= 1.31).
pub const ONNXRUNTIME_VERSION: &str = "1.31.1";

/// OpenVINO version the set-up installs (the optional second inference backend).
pub const OPENVINO_VERSION: &str = "2026.4.1";

/// The install root.
pub fn home() -> PathBuf {
    if let Some(dir) = std::env::var_os(HOME_ENV) {
        return PathBuf::from(dir);
    }
    let home = std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp"));
    home.join(".cache").join("rgbd-teleop")
}

/// The ONNX Runtime shared library.
pub fn onnxruntime_library() -> PathBuf {
    home()
        .join(format!("onnxruntime-{ONNXRUNTIME_VERSION}"))
        .join(format!("libonnxruntime.so.{ONNXRUNTIME_VERSION}"))
}

/// OpenVINO's C API library (next to its CPU plugin, which it finds by itself).
pub fn openvino_library() -> PathBuf {
    home()
        .join(format!("openvino-{OPENVINO_VERSION}"))
        .join("libopenvino_c.so")
}

/// The converted MediaPipe hand models (`palm_detection_full.onnx`, ...).
pub fn models_dir() -> PathBuf {
    home().join("models")
}

/// The parts `scripts/setup.sh` cuts each landmark model into, in the order they run (the pose
/// node's precision `mixed` runs the body in bf16): `hand_landmark_full.stem.onnx`, ...
pub const LANDMARK_PARTS: [&str; 3] = ["stem", "body", "head"];

/// Where the set-up put `part` of the model at `path` (`hand_landmark_full.onnx` ->
/// `hand_landmark_full.stem.onnx`).
pub fn model_part(path: &Path, part: &str) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy()).unwrap_or_default();
    path.with_file_name(format!("{stem}.{part}.onnx"))
}

/// Real photos and recordings used by tests and the synthetic operator.
pub fn data_dir() -> PathBuf {
    home().join("data")
}

/// A file the set-up should have installed was not found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} not found at {}: run `scripts/setup.sh` (it installs it under {})", path.display(), home().display())]
pub struct MissingInstall {
    /// What is missing, for the user.
    pub what: String,
    /// Where it was looked for.
    pub path: PathBuf,
}

/// Returns `path` if it exists, else a [`MissingInstall`] naming `what`.
pub fn require(path: impl AsRef<Path>, what: &str) -> Result<PathBuf, MissingInstall> {
    let path = path.as_ref();
    if path.exists() {
        Ok(path.to_path_buf())
    } else {
        Err(MissingInstall {
            what: what.to_owned(),
            path: path.to_path_buf(),
        })
    }
}

/// The checkout's `scripts/` folder (where `realsense-camera` and the set-up live): the one
/// these programs were built from (see `build.rs`).
pub fn repo_scripts_dir() -> PathBuf {
    Path::new(env!("RGBD_TELEOP_CHECKOUT")).join("scripts")
}
