//! The zero-copy transport between the stages, on iceoryx2 shared memory.
//!
//! Every stream is a publish-subscribe service paired with an event service of the same name
//! plus [`services::EVENT_SUFFIX`]: a publisher notifies after each send, so a subscriber blocks
//! in a WaitSet ([`event_loop`]) instead of busy-polling. Frames and hand poses are "latest
//! wins" streams: each subscriber has a buffer of one sample and safe overflow, so a slow
//! consumer always gets the newest sample and never a backlog.
//!
//! # Examples
//!
//! ```no_run
//! use shared_types::hands::HandPoses;
//! use transport::{StreamPublisher, StreamSubscriber, TeleopNode};
//! use std::time::Duration;
//!
//! let node = TeleopNode::new("example").unwrap();
//! let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
//! let subscriber = StreamSubscriber::<HandPoses>::new(&node).unwrap();
//! publisher.publish(&HandPoses::default()).unwrap();
//! let latest = subscriber.wait_latest(Duration::from_millis(100)).unwrap();
//! ```

mod error;
pub mod event_loop;
mod frames;
mod node;
pub mod services;
mod sole;
mod streams;
mod wake;

pub use error::TransportError;
pub use event_loop::{run_event_loop, LoopExit, Wake};
pub use frames::{payload_words, FramePublisher, FrameSample, FrameSubscriber, LoanedFrame, PAYLOAD_WORD};
pub use node::{domain_config, remove_stuck_services, termination_requested, TeleopNode, DOMAIN_ENV};
pub use sole::LINK_TUNNEL_PROGRAM;
pub use streams::{Stream, StreamPublisher, StreamSubscriber};

/// The iceoryx2 service flavour every stream uses: inter-process shared memory.
pub type Ipc = iceoryx2::service::ipc::Service;
