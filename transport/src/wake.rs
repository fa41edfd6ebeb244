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
    next: impl FnMut() -> Result<Option<T>, TransportError>,
) -> Result<Option<T>, TransportError> {
    oldest_fresh(skipped, |_| false, next)
}

/// The oldest of the samples `next` yields that `fresh` accepts, releasing the older ones it
/// passes on the way (counted in `skipped`); the newest when `fresh` accepts none. The samples
/// after the one returned stay unread, for the next call.
pub(crate) fn oldest_fresh<T>(
    skipped: &Cell<u64>,
    fresh: impl Fn(&T) -> bool,
    mut next: impl FnMut() -> Result<Option<T>, TransportError>,
) -> Result<Option<T>, TransportError> {
    let mut stale = None;
    while let Some(sample) = next()? {
        if stale.is_some() {
            skipped.set(skipped.get() + 1);
        }
        if fresh(&sample) {
            return Ok(Some(sample));
        }
        stale = Some(sample);
    }
    Ok(stale)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples (value, fresh) handed out oldest first, as a subscriber's buffer does.
    fn queue(items: &[(u32, bool)]) -> impl FnMut() -> Result<Option<(u32, bool)>, TransportError> + '_ {
        let mut it = items.iter().copied();
        move || Ok(it.next())
    }

    #[test]
    fn the_oldest_fresh_sample_comes_first_and_stale_ones_before_it_are_skipped() {
        let skipped = Cell::new(0);
        let items = [(1, false), (2, false), (3, true), (4, true)];
        let mut next = queue(&items);
        let got = oldest_fresh(&skipped, |s| s.1, &mut next).unwrap();
        assert_eq!(got, Some((3, true)));
        assert_eq!(skipped.get(), 2);
        // 4 is still waiting: the next call takes it, skipping nothing
        assert_eq!(
            oldest_fresh(&skipped, |s| s.1, &mut next).unwrap(),
            Some((4, true))
        );
        assert_eq!(skipped.get(), 2);
        assert_eq!(oldest_fresh(&skipped, |s| s.1, &mut next).unwrap(), None);
    }

    #[test]
    fn when_every_sample_is_stale_the_newest_is_taken() {
        let skipped = Cell::new(0);
        let items = [(1, false), (2, false), (3, false)];
        assert_eq!(
            oldest_fresh(&skipped, |s| s.1, queue(&items)).unwrap(),
            Some((3, false))
        );
        assert_eq!(skipped.get(), 2);
        let lone = [(7, false)];
        assert_eq!(
            oldest_fresh(&skipped, |s| s.1, queue(&lone)).unwrap(),
            Some((7, false))
        );
        assert_eq!(skipped.get(), 2);
        // which is what `newest` always takes, fresh or not
        let fresh = [(1, true), (2, true), (3, true)];
        assert_eq!(newest(&skipped, queue(&fresh)).unwrap(), Some((3, true)));
        assert_eq!(skipped.get(), 4);
        assert_eq!(newest(&skipped, queue(&[])).unwrap(), None);
    }
}
