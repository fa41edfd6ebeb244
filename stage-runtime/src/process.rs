//! Tying a stage's life to its supervisor's: a stage the supervisor started (it sets
//! [`SUPERVISOR_PID_ENV`]) asks the kernel for SIGTERM when its parent dies, and refuses to run
//! when its parent is already gone, so a supervisor killed with SIGKILL never leaves stages
//! driving the arm on their own.

/// Set by the supervisor for the stages it starts: its own process id.
pub const SUPERVISOR_PID_ENV: &str = "RGBD_TELEOP_SUPERVISOR_PID";

/// A stage could not tie itself to its supervisor.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorLinkError {
    /// The variable does not hold a process id.
    #[error("{SUPERVISOR_PID_ENV}={value:?} is not a process id (it is set by `teleop run`; unset it to run a stage by hand)")]
    BadPid {
        /// The value found.
        value: String,
    },
    /// The supervisor died before this stage could tie itself to it.
    #[error("the supervisor (pid {pid}) that started this stage is gone; a stage never runs without it")]
    Gone {
        /// The supervisor's pid.
        pid: i32,
    },
    /// The kernel refused the parent-death signal.
    #[error("cannot ask the kernel to stop this stage with its supervisor")]
    Prctl(#[source] std::io::Error),
}

/// When started by a supervisor, arranges SIGTERM for this process when the supervisor dies
/// (Linux's parent-death signal) and checks it is still alive; returns its pid. Without
/// [`SUPERVISOR_PID_ENV`] (a stage run by hand), does nothing.
pub fn die_with_supervisor() -> Result<Option<i32>, SupervisorLinkError> {
    let Some(value) = std::env::var_os(SUPERVISOR_PID_ENV) else {
        return Ok(None);
    };
    let value = value.to_string_lossy().into_owned();
    let pid: i32 = value
        .trim()
        .parse()
        .ok()
        .filter(|p| *p > 1)
        .ok_or_else(|| SupervisorLinkError::BadPid { value: value.clone() })?;
    rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM))
        .map_err(|e| SupervisorLinkError::Prctl(e.into()))?;
    // The supervisor may have died between our fork and the call above: then our parent is
    // someone else (init or a subreaper) and no signal will ever come.
    let parent = rustix::process::getppid().map_or(0, |p| p.as_raw_nonzero().get());
    if parent != pid {
        return Err(SupervisorLinkError::Gone { pid });
    }
    Ok(Some(pid))
}

/// Whether a process with this pid exists (signal 0).
pub fn is_alive(pid: i32) -> bool {
    rustix::process::Pid::from_raw(pid).is_some_and(|p| rustix::process::test_kill_process(p).is_ok())
}
