//! What can go wrong on the transport, per operation, with the service it concerns.

use std::error::Error;

type Source = Box<dyn Error + Send + Sync + 'static>;

/// A transport failure. Each variant names the operation and the service; the source is the
/// iceoryx2 error.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The iceoryx2 node could not be created.
    #[error(
        "could not create the iceoryx2 node `{node}` (if a previous run crashed, its shared \
         memory may be stale: run `scripts/iox-clean.sh`)"
    )]
    NodeCreate {
        /// Node name.
        node: String,
        /// iceoryx2's error.
        source: Source,
    },
    /// A service could not be opened or created.
    #[error(
        "could not open or create the service `{service}` (a stage built from another checkout, \
         with another message layout, or a stale service from a crash are the usual causes; with \
         nothing of this domain running, removing /tmp/iceoryx2/services/<domain>_* clears a stale one)"
    )]
    ServiceOpen {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        source: Source,
    },
    /// Another live process already writes this stream: each stream has one writer.
    #[error(
        "`{service}` already has a writer: process {pid} ({program}). Each stream has one writer \
         per domain: stop that process first (a second camera, pose node, correspondence or \
         command script on the same domain), or let a program drive the arm through the \
         supervisor's hand-over (`teleop hand-over`)"
    )]
    StreamTaken {
        /// Service name.
        service: String,
        /// The writer's process id.
        pid: u32,
        /// Its program name (from /proc).
        program: String,
    },
    /// A publisher, subscriber, notifier or listener could not be created.
    #[error("could not create a {port} on `{service}`")]
    PortCreate {
        /// Port kind.
        port: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's error.
        source: Source,
    },
    /// Sending (loan, send or notify) failed.
    #[error("could not send on `{service}`")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        source: Source,
    },
    /// Receiving (or waiting for a wake-up) failed.
    #[error("could not receive on `{service}`")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        source: Source,
    },
    /// A frame larger than the publisher was created for.
    #[error(
        "a {width}x{height} frame needs {needed} bytes but the publisher was created for at most \
         {capacity}"
    )]
    FrameTooLarge {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// Bytes the frame needs.
        needed: usize,
        /// Bytes the publisher can loan.
        capacity: usize,
    },
    /// A message arrived but failed validation (another layout version, an invalid field).
    /// The transport itself works: the reader counts it and goes on.
    #[error("rejected a message on `{service}`")]
    Rejected {
        /// Service name.
        service: String,
        /// Why the message is invalid.
        source: shared_types::message::MessageError,
    },
    /// A wait set could not be created or attached, or its wait failed.
    #[error("the event loop (iceoryx2 WaitSet) failed")]
    EventLoop {
        /// iceoryx2's error.
        source: Source,
    },
}

impl TransportError {
    /// Whether this is a rejected message ([`TransportError::Rejected`]), not a broken transport.
    pub fn is_rejection(&self) -> bool {
        matches!(self, Self::Rejected { .. })
    }

    pub(crate) fn service_open(service: &str, e: impl Error + Send + Sync + 'static) -> Self {
        Self::ServiceOpen {
            service: service.to_owned(),
            source: Box::new(e),
        }
    }

    pub(crate) fn port(port: &'static str, service: &str, e: impl Error + Send + Sync + 'static) -> Self {
        Self::PortCreate {
            port,
            service: service.to_owned(),
            source: Box::new(e),
        }
    }

    pub(crate) fn send(service: &str, e: impl Error + Send + Sync + 'static) -> Self {
        Self::Send {
            service: service.to_owned(),
            source: Box::new(e),
        }
    }

    pub(crate) fn receive(service: &str, e: impl Error + Send + Sync + 'static) -> Self {
        Self::Receive {
            service: service.to_owned(),
            source: Box::new(e),
        }
    }

    pub(crate) fn event_loop(e: impl Error + Send + Sync + 'static) -> Self {
        Self::EventLoop { source: Box::new(e) }
    }
}
