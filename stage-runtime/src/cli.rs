//! The edge every binary shares: logs to stderr (filtered by RUST_LOG, else the binary's
//! default), a crash in native code is reported there with its backtrace ([`crate::crash`]),
//! a stage started by the supervisor dies with it, and an error is printed with its
//! causes as `name: what went wrong: why`, exit status 1, and reported to the supervisor as
//! data ([`crate::report`]).

use std::fmt::Display;

/// Parses an image size given on a command line as `WIDTHxHEIGHT` (e.g. `640x480`); a value
/// parser for clap.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("expected WIDTHxHEIGHT (e.g. 640x480), got {s:?}"))?;
    let dim = |v: &str| match v.parse::<u32>() {
        Ok(0) => Err(format!("{s:?}: a size of 0 has no pixels")),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{s:?}: {v:?} is not a number of pixels ({e})")),
    };
    Ok((dim(w)?, dim(h)?))
}

/// Chooses the log format of this process and of every stage a supervisor starts (they inherit
/// it): `text` (the default, for people) or `json` (one JSON object per event, for machines).
pub const LOG_FORMAT_ENV: &str = "RGBD_TELEOP_LOG_FORMAT";

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object per event (tracing-subscriber's JSON format).
    Json,
}

impl LogFormat {
    /// The format [`LOG_FORMAT_ENV`] asks for (text when unset or unknown).
    pub fn from_env() -> Self {
        match std::env::var(LOG_FORMAT_ENV).as_deref() {
            Ok("json") => LogFormat::Json,
            _ => LogFormat::Text,
        }
    }
}

/// Sets up logging, ties the process to its supervisor (when it has one), runs `run`, and exits
/// 1 with the error chain if it fails.
pub fn run_main<E: Display>(name: &str, default_filter: &str, run: impl FnOnce() -> Result<(), E>) {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default_filter.into());
    use std::io::IsTerminal;
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    match LogFormat::from_env() {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().init(),
    }
    crate::report::open_from_env();
    crate::report::report_panics(name);
    crate::crash::install(name);
    let fail = |message: String| {
        use std::io::Write;
        let _ = std::io::stdout().flush();
        eprintln!("{name}: {message}");
        crate::report::write(&crate::report::StageFailure {
            program: name.to_owned(),
            kind: crate::report::FailureKind::Error,
            message,
        });
        std::process::exit(1);
    };
    if let Err(err) = crate::process::die_with_supervisor() {
        fail(err.to_string());
    }
    if let Err(err) = run() {
        fail(format!("{err:#}"));
    }
}
