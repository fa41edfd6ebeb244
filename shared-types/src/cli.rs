//! The edge every binary shares: logs to stderr (filtered by RUST_LOG, else the binary's
//! default), a crash in native code is reported there with its backtrace ([`crate::crash`]),
//! a stage started by the supervisor dies with it, and an error is printed with its
//! causes as `name: what went wrong: why`, exit status 1.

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

/// Sets up logging, ties the process to its supervisor (when it has one), runs `run`, and exits
/// 1 with the error chain if it fails.
pub fn run_main<E: Display>(name: &str, default_filter: &str, run: impl FnOnce() -> Result<(), E>) {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default_filter.into()),
        )
        .with_writer(std::io::stderr)
        .init();
    crate::crash::install(name);
    if let Err(err) = crate::process::die_with_supervisor() {
        eprintln!("{name}: {err}");
        std::process::exit(1);
    }
    if let Err(err) = run() {
        use std::io::Write;
        let _ = std::io::stdout().flush();
        eprintln!("{name}: {err:#}");
        std::process::exit(1);
    }
}
