//! One supervisor per domain: `teleop run` takes an exclusive lock on a file named after its
//! domain (released by the kernel when the process ends, however it ends) and writes its pid
//! there, so a second supervisor refuses to start beside a running one and says which pid
//! holds the domain.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;

/// The domain is held by another supervisor, or the lock file is unusable.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another supervisor runs on this domain.
    #[error(
        "another supervisor (pid {pid}) is running the pipeline on domain `{domain}`: stop it first \
         (Ctrl-C in its terminal, or `kill {pid}`), or run this one with another domain \
         (RGBD_TELEOP_DOMAIN=NAME or [supervisor] domain)"
    )]
    Held {
        /// The domain.
        domain: String,
        /// The pid in the lock file.
        pid: String,
    },
    /// The lock file could not be created.
    #[error("cannot create the lock file {path}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// The held lock; dropping it releases the domain.
#[derive(Debug)]
pub struct DomainLock {
    _file: std::fs::File,
    path: PathBuf,
}

impl DomainLock {
    /// Takes the lock of `domain`.
    pub fn acquire(domain: &str) -> Result<Self, LockError> {
        let dir = stage_runtime::paths::home().join("locks");
        let path = dir.join(format!("{domain}.lock"));
        let io = |source| LockError::Io {
            path: path.display().to_string(),
            source,
        };
        std::fs::create_dir_all(&dir).map_err(io)?;
        let mut file = std::fs::File::options()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(io)?;
        if rustix::fs::flock(&file, rustix::fs::FlockOperation::NonBlockingLockExclusive).is_err() {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            return Err(LockError::Held {
                domain: domain.to_owned(),
                pid: pid.trim().to_owned(),
            });
        }
        file.set_len(0).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_domain_is_refused_with_the_holder() {
        let domain = format!("locktest_{}", std::process::id());
        let first = DomainLock::acquire(&domain).unwrap();
        let err = DomainLock::acquire(&domain).unwrap_err().to_string();
        assert!(
            err.contains(&std::process::id().to_string()) && err.contains(&domain),
            "{err}"
        );
        drop(first);
        DomainLock::acquire(&domain).expect("released on drop");
    }
}
