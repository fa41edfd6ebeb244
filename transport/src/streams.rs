//! Typed streams of small fixed-size messages (hand poses, commands, arm state).

use super::{services, Ipc, TeleopNode, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use shared_types::arm::ArmStates;
use shared_types::calibration::{CalibrationRequest, CalibrationStatus};
use shared_types::command::ArmCommands;
use shared_types::hands::HandPoses;
use shared_types::message::{MessageError, MessageHeader};
use shared_types::operator::OperatorStatus;
use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::time::Duration;

/// A message type with its own stream.
pub trait Stream: ZeroCopySend + Copy + Debug + Default + 'static {
    /// The stream's service name (see [`services`]).
    const SERVICE: &'static str;
    /// The message header.
    fn header(&self) -> &MessageHeader;
    /// The message header, to stamp.
    fn header_mut(&mut self) -> &mut MessageHeader;
    /// Checks version and fields after receipt.
    fn validate(&self) -> Result<(), MessageError>;
}

macro_rules! impl_stream {
    ($ty:ty, $service:expr) => {
        impl Stream for $ty {
            const SERVICE: &'static str = $service;
            fn header(&self) -> &MessageHeader {
                &self.header
            }
            fn header_mut(&mut self) -> &mut MessageHeader {
                &mut self.header
            }
            fn validate(&self) -> Result<(), MessageError> {
                <$ty>::validate(self)
            }
        }
    };
}
impl_stream!(HandPoses, services::HANDS);
impl_stream!(ArmCommands, services::COMMANDS);
impl_stream!(ArmStates, services::ARM_STATE);
impl_stream!(shared_types::control::SupervisorRequest, services::SUPERVISOR);
impl_stream!(CalibrationRequest, services::CALIBRATION_REQUESTS);
impl_stream!(CalibrationStatus, services::CALIBRATION_STATUS);
impl_stream!(OperatorStatus, services::OPERATOR);
impl_stream!(shared_types::scene::SceneState, services::SCENE);

fn open_service<T: Stream>(
    node: &TeleopNode,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, TransportError> {
    let name = node.service_name(T::SERVICE)?;
    super::node::open_retrying(
        node.domain(),
        || {
            node.raw()
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(services::MAX_PUBLISHERS)
                .max_subscribers(services::MAX_SUBSCRIBERS)
                .subscriber_max_buffer_size(services::MAX_BUFFER)
                .history_size(0)
                .enable_safe_overflow(true)
                .open_or_create()
        },
        super::node::pubsub_failure,
    )
    .map_err(|e| TransportError::service_open(T::SERVICE, e))
}

/// Publishes messages of type `T` and wakes the subscribers.
pub struct StreamPublisher<T: Stream> {
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
}

impl<T: Stream> StreamPublisher<T> {
    /// Opens the stream (creating it if it does not exist yet) and a publisher on it.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        let service = open_service::<T>(node)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| TransportError::port("publisher", T::SERVICE, e))?;
        let notifier = node
            .event_service(T::SERVICE)?
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::port("notifier", T::SERVICE, e))?;
        Ok(Self { publisher, notifier })
    }

    /// [`StreamPublisher::new`] for the stream's one writer (a stage's output: hand poses,
    /// commands, the arm state, the operator status): refused while another live process
    /// publishes on it, with that process's pid.
    pub fn sole(node: &TeleopNode) -> Result<Self, TransportError> {
        super::sole::ensure_sole_writer(&open_service::<T>(node)?, T::SERVICE)?;
        Self::new(node)
    }

    /// Sends `message` to every subscriber and wakes them.
    pub fn publish(&self, message: &T) -> Result<(), TransportError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| TransportError::send(T::SERVICE, e))?;
        sample
            .write_payload(*message)
            .send()
            .map_err(|e| TransportError::send(T::SERVICE, e))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError::send(T::SERVICE, e))?;
        Ok(())
    }
}

/// Receives messages of type `T`, newest first.
pub struct StreamSubscriber<T: Stream> {
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    skipped: Cell<u64>,
    rejected: Cell<u64>,
    last_rejection: RefCell<Option<MessageError>>,
    wake_pending: Cell<bool>,
}

impl<T: Stream> StreamSubscriber<T> {
    /// A "latest wins" subscriber: a buffer of one sample.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        Self::with_buffer(node, 1)
    }

    /// A subscriber that keeps up to `buffer` unread samples (a recorder; at most
    /// [`services::MAX_BUFFER`]).
    pub fn with_buffer(node: &TeleopNode, buffer: usize) -> Result<Self, TransportError> {
        let service = open_service::<T>(node)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, services::MAX_BUFFER))
            .create()
            .map_err(|e| TransportError::port("subscriber", T::SERVICE, e))?;
        let listener = node
            .event_service(T::SERVICE)?
            .listener_builder()
            .create()
            .map_err(|e| TransportError::port("listener", T::SERVICE, e))?;
        Ok(Self {
            subscriber,
            listener,
            skipped: Cell::new(0),
            rejected: Cell::new(0),
            last_rejection: RefCell::new(None),
            wake_pending: Cell::new(false),
        })
    }

    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// The next unread message, oldest first; `None` when none is waiting. A message that fails
    /// validation is a [`TransportError::Rejected`] (counted in [`StreamSubscriber::rejected`]);
    /// the caller decides whether to go on.
    pub fn next(&self) -> Result<Option<T>, TransportError> {
        match self
            .subscriber
            .receive()
            .map_err(|e| TransportError::receive(T::SERVICE, e))?
        {
            Some(sample) => {
                let msg = *sample.payload();
                if let Err(e) = msg.validate() {
                    self.rejected.set(self.rejected.get() + 1);
                    *self.last_rejection.borrow_mut() = Some(e.clone());
                    return Err(TransportError::Rejected {
                        service: T::SERVICE.to_owned(),
                        source: e,
                    });
                }
                Ok(Some(msg))
            }
            None => Ok(None),
        }
    }

    /// The newest valid unread message, skipping older ones and rejected ones (counted in
    /// [`StreamSubscriber::rejected`]); `None` when none is waiting.
    pub fn latest(&self) -> Result<Option<T>, TransportError> {
        super::wake::newest(&self.skipped, || loop {
            match self.next() {
                Err(e) if e.is_rejection() => continue,
                other => return other,
            }
        })
    }

    /// Messages rejected so far (they failed validation).
    pub fn rejected(&self) -> u64 {
        self.rejected.get()
    }

    /// Why the last rejected message was rejected.
    pub fn last_rejection(&self) -> Option<MessageError> {
        self.last_rejection.borrow().clone()
    }

    /// Blocks until a message arrives or `timeout` passes, then returns the newest.
    pub fn wait_latest(&self, timeout: Duration) -> Result<Option<T>, TransportError> {
        super::wake::wait_latest(&self.listener, &self.wake_pending, timeout, T::SERVICE, || {
            self.latest()
        })
    }

    /// Messages this subscriber skipped because a newer one was waiting.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }
}
