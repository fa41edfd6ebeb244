//! Handing a stage its configuration: the supervisor writes the struct as JSON to a file in the
//! run folder (kept there, so a person can see exactly what each stage ran with) and the stage
//! reads it back with unknown keys refused.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A configuration could not be handed over.
#[derive(Debug, thiserror::Error)]
pub enum HandoverError {
    /// The file could not be read or written.
    #[error("cannot {action} the stage configuration {path}: {source}")]
    Io {
        /// "read" or "write".
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not this stage's configuration.
    #[error("{path} is not a configuration of this stage ({source}); it is written by `teleop run` for the stage it starts, or by hand in the same form")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with its line and column.
        #[source]
        source: serde_json::Error,
    },
}

/// Writes `config` to `path` as pretty JSON.
pub fn write<T: Serialize>(path: &Path, config: &T) -> Result<(), HandoverError> {
    let io = |source| HandoverError::Io {
        action: "write",
        path: path.to_owned(),
        source,
    };
    let text = serde_json::to_string_pretty(config).map_err(|e| io(std::io::Error::other(e)))?;
    std::fs::write(path, text + "\n").map_err(io)
}

/// Reads a configuration written by [`write`].
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, HandoverError> {
    let text = std::fs::read_to_string(path).map_err(|source| HandoverError::Io {
        action: "read",
        path: path.to_owned(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| HandoverError::Parse {
        path: path.to_owned(),
        source,
    })
}

/// The configuration a stage runs with: the handed-over file when there is one, else what its
/// flags say.
pub fn resolve<T: DeserializeOwned>(file: Option<&Path>, flags: T) -> Result<T, HandoverError> {
    match file {
        Some(path) => read(path),
        None => Ok(flags),
    }
}
