//! The loop every node runs: block in a WaitSet on its input streams' listeners and a tick,
//! clean up dead nodes on each tick, and stop on SIGINT/SIGTERM.

use super::{Ipc, TeleopNode, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::ops::ControlFlow;
use std::time::Duration;

/// Why the loop woke the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Listener number `i` (in the order given) was notified: data is waiting on that stream.
    Stream(usize),
    /// The tick interval passed (housekeeping, hold-on-timeout checks, periodic logs).
    Tick,
}

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopExit {
    /// The handler asked to stop.
    Stopped,
    /// SIGINT or SIGTERM arrived.
    Signal,
}

/// Runs `on_wake` for every wake-up until it breaks, or a termination signal arrives. Dead
/// nodes are cleaned on every tick, before `on_wake(Wake::Tick)`.
pub fn run_event_loop<E, F>(
    node: &TeleopNode,
    listeners: &[&Listener<Ipc>],
    tick: Duration,
    mut on_wake: F,
) -> Result<LoopExit, E>
where
    E: From<TransportError>,
    F: FnMut(Wake) -> Result<ControlFlow<()>, E>,
{
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(TransportError::event_loop)?;
    let mut guards = Vec::with_capacity(listeners.len());
    for listener in listeners {
        guards.push(
            waitset
                .attach_notification(*listener)
                .map_err(TransportError::event_loop)?,
        );
    }
    let tick_guard = waitset
        .attach_interval(tick)
        .map_err(TransportError::event_loop)?;
    let mut wakes: Vec<Wake> = Vec::with_capacity(listeners.len() + 1);
    loop {
        wakes.clear();
        let result = waitset
            .wait_and_process_once(|id| {
                if id.has_event_from(&tick_guard) {
                    wakes.push(Wake::Tick);
                }
                for (i, guard) in guards.iter().enumerate() {
                    if id.has_event_from(guard) {
                        wakes.push(Wake::Stream(i));
                    }
                }
                CallbackProgression::Continue
            })
            .map_err(TransportError::event_loop)?;
        if matches!(
            result,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            return Ok(LoopExit::Signal);
        }
        for &wake in &wakes {
            if let Wake::Stream(i) = wake {
                // Consume the wake-ups; the handler reads the samples themselves.
                let _ = listeners[i].try_wait(|_| {});
            } else {
                node.cleanup_dead_nodes();
            }
            if on_wake(wake)?.is_break() {
                return Ok(LoopExit::Stopped);
            }
        }
    }
}
