//! Waiting for a stream's wake-up with one `poll(2)` on the listener's socket.
//!
//! iceoryx2's own `Listener::timed_wait` makes five system calls per wake-up (switch to
//! blocking, set the timeout, receive, switch back, receive until empty); on the virtual
//! machines this project runs on each costs microseconds on the latency path. Here the
//! subscriber polls the socket, reads the sample from shared memory at once, and consumes the
//! wake-up datagrams only on its next wait, off the latency path.

use super::{Ipc, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::cell::Cell;
use std::time::Duration;

/// Blocks until `listener` has a pending wake-up or `timeout` passes; returns whether it has.
pub(crate) fn wait_readable(
    listener: &Listener<Ipc>,
    timeout: Duration,
    service: &str,
) -> Result<bool, TransportError> {
    // SAFETY: the descriptor belongs to `listener`, which outlives this call; it is only
    // borrowed for the poll below, never closed or kept.
    let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(listener.file_descriptor().native_handle()) };
    let mut fds = [rustix::event::PollFd::from_borrowed_fd(
        fd,
        rustix::event::PollFlags::IN,
    )];
    let timeout = rustix::event::Timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as i64,
        tv_nsec: i64::from(timeout.subsec_nanos()),
    };
    match rustix::event::poll(&mut fds, Some(&timeout)) {
        Ok(n) => Ok(n > 0),
        Err(rustix::io::Errno::INTR) => Ok(false),
        Err(e) => Err(TransportError::receive(service, std::io::Error::from(e))),
    }
}

/// Consumes every pending wake-up of `listener` without blocking.
pub(crate) fn drain(listener: &Listener<Ipc>, service: &str) -> Result<(), TransportError> {
    listener
        .try_wait(|_| {})
        .map_err(|e| TransportError::receive(service, e))?;
    Ok(())
}

/// The longest single block of [`wait_latest`] before it looks for samples again.
const MAX_SLICE: Duration = Duration::from_millis(10);

/// The newest of the samples `next` yields, counting the older ones it skipped in `skipped`.
pub(crate) fn newest<T>(
    skipped: &Cell<u64>,
    mut next: impl FnMut() -> Result<Option<T>, TransportError>,
) -> Result<Option<T>, TransportError> {
    let mut newest = None;
    while let Some(sample) = next()? {
        if newest.is_some() {
            skipped.set(skipped.get() + 1);
        }
        newest = Some(sample);
    }
    Ok(newest)
}

/// Blocks until `latest` yields a sample or `timeout` passes. Reads first and consumes the
/// wake-up on the next call (off the latency path); consumes pending wake-ups before looking
/// for samples, so a sample sent meanwhile brings a wake-up of its own and none is lost.
pub(crate) fn wait_latest<T>(
    listener: &Listener<Ipc>,
    wake_pending: &Cell<bool>,
    timeout: Duration,
    service: &str,
    mut latest: impl FnMut() -> Result<Option<T>, TransportError>,
) -> Result<Option<T>, TransportError> {
    let deadline = std::time::Instant::now() + timeout;
    loop {
        if wake_pending.get() {
            drain(listener, service)?;
            wake_pending.set(false);
        }
        if let Some(newest) = latest()? {
            return Ok(Some(newest));
        }
        let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) else {
            return Ok(None);
        };
        // Bounded slices: should a wake-up ever go missing, a sample waits at most one slice.
        if !wait_readable(listener, left.min(MAX_SLICE), service)? {
            if left <= MAX_SLICE {
                return latest();
            }
            continue;
        }
        wake_pending.set(true);
        if let Some(newest) = latest()? {
            return Ok(Some(newest));
        }
    }
}
