//! What every rgbd-teleop process does at its edge, whatever stage it is: sets up logging
//! ([`cli::run_main`]), reports a crash in native code with its backtrace ([`crash`]), dies with
//! the supervisor that started it ([`process`]), finds what `scripts/setup.sh` installed
//! ([`paths`]), says what the CPU offers ([`cpu`]), stamps time on the one clock all stages
//! share ([`time`]), and tells the supervisor why it failed as data ([`report`]).
//!
//! Nothing here knows a message or a stream: those are the contract (`shared-types`) and the
//! transport (`transport`).
#![warn(missing_docs)]

pub mod cli;
pub mod cpu;
pub mod crash;
pub mod paths;
pub mod process;
pub mod report;
pub mod time;
