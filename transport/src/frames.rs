//! The frame streams: frames are loaned in shared memory, written in place and sent; the
//! subscriber reads them where they lie. No pixel is copied by the transport. The operator
//! camera publishes on [`services::FRAMES`]; robot-space cameras on streams of their own
//! ([`services::ROBOT_WRIST_FRAMES`], [`services::ROBOT_TRIPOD_FRAMES`]).

use super::{services, Ipc, TeleopNode, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use shared_types::frame::{
    FrameFormat, FrameHeader, FrameView, Intrinsics, FLAG_HAS_DEPTH, FLAG_MIRRORED, FLAG_POSE_KNOWN,
};
use shared_types::message::{Stage, StageStamps, MESSAGE_VERSION};
use stage_runtime::time::monotonic_ns;
use std::cell::Cell;
use std::time::Duration;

/// A frame's payload is a slice of 8-byte words (the images' bytes, then up to 7 bytes of
/// padding): the 8-byte alignment the depth image needs comes with the element type, so the
/// service's type is a plain `[u64]` that every iceoryx2 tool (the Zenoh tunnel among them)
/// can describe and recreate.
pub const PAYLOAD_WORD: usize = 8;

/// The words that hold `bytes` bytes.
pub fn payload_words(bytes: usize) -> usize {
    bytes.div_ceil(PAYLOAD_WORD)
}

fn open_service(
    node: &TeleopNode,
    service: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u64], FrameHeader>,
    TransportError,
> {
    let name = node.service_name(service)?;
    super::node::open_retrying(
        node.domain(),
        || {
            node.raw()
                .service_builder(&name)
                .publish_subscribe::<[u64]>()
                .user_header::<FrameHeader>()
                .max_publishers(services::MAX_PUBLISHERS)
                .max_subscribers(services::MAX_SUBSCRIBERS)
                .subscriber_max_buffer_size(services::MAX_FRAME_BUFFER)
                .subscriber_max_borrowed_samples(services::MAX_BORROWED_FRAMES)
                .history_size(0)
                .enable_safe_overflow(true)
                .open_or_create()
        },
        super::node::pubsub_failure,
    )
    .map_err(|e| TransportError::service_open(service, e))
}

/// A new camera session id: random, never 0 (see [`shared_types::FrameId`]).
pub fn new_epoch() -> u64 {
    let mut bytes = [0u8; 8];
    if rustix::rand::getrandom(&mut bytes, rustix::rand::GetRandomFlags::empty()).is_err() {
        // no entropy source: the clock still differs between two starts
        bytes = (monotonic_ns() ^ u64::from(std::process::id()).rotate_left(40)).to_le_bytes();
    }
    u64::from_le_bytes(bytes).max(1)
}

/// Publishes frames of one format, written in place in shared memory.
pub struct FramePublisher {
    publisher: Publisher<Ipc, [u64], FrameHeader>,
    notifier: Notifier<Ipc>,
    format: FrameFormat,
    camera_id: u32,
    mirrored: bool,
    pose: Option<[f64; 7]>,
    epoch: u64,
    sequence: u64,
    service: String,
}

impl FramePublisher {
    /// A publisher for frames of `format` (validated against the supported sizes) on the
    /// operator camera's stream, in a new camera session.
    pub fn new(node: &TeleopNode, format: FrameFormat) -> Result<Self, TransportError> {
        Self::on(node, services::FRAMES, format)
    }

    /// A publisher for frames of `format` on the frame stream `service`; refused while another
    /// live process publishes on it (one camera per stream).
    pub fn on(node: &TeleopNode, service: &str, format: FrameFormat) -> Result<Self, TransportError> {
        format
            .validate()
            .map_err(|e| TransportError::port("publisher", service, e))?;
        let port_factory = open_service(node, service)?;
        // one camera per frame stream ([`crate::sole`])
        super::sole::ensure_sole_writer(&port_factory, service)?;
        let publisher = port_factory
            .publisher_builder()
            .initial_max_slice_len(payload_words(format.payload_bytes()))
            .max_loaned_samples(1)
            .create()
            .map_err(|e| TransportError::port("publisher", service, e))?;
        let notifier = node
            .event_service(service)?
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::port("notifier", service, e))?;
        Ok(Self {
            publisher,
            notifier,
            format,
            camera_id: 0,
            mirrored: false,
            pose: None,
            epoch: new_epoch(),
            sequence: 0,
            service: service.to_owned(),
        })
    }

    /// Sets the camera id written into every header.
    pub fn with_camera_id(mut self, camera_id: u32) -> Self {
        self.camera_id = camera_id;
        self
    }

    /// Marks every frame as mirrored left-right (a selfie-view webcam).
    pub fn with_mirrored(mut self, mirrored: bool) -> Self {
        self.mirrored = mirrored;
        self
    }

    /// Sets the camera's pose in arm 0's base frame for the next frames (robot-space cameras):
    /// [x, y, z, qw, qx, qy, qz] of the optical frame.
    pub fn set_pose(&mut self, pose: Option<[f64; 7]>) {
        self.pose = pose;
    }

    /// The format this publisher sends.
    pub fn format(&self) -> FrameFormat {
        self.format
    }

    /// Frames sent so far; the next frame gets this plus one as its sequence number.
    pub fn sequence(&self) -> u64 {
        self.sequence
    }

    /// This camera session's id, in every frame's header.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Loans a frame in shared memory, lets `fill` write the colour image (and the depth
    /// image for RGB-D formats) in place, stamps and sends it, then wakes the subscribers.
    /// `capture_time_ns` is when the source captured the frame (CLOCK_MONOTONIC).
    /// Returns the frame's sequence number.
    pub fn publish<F>(
        &mut self,
        capture_time_ns: u64,
        intrinsics: Intrinsics,
        depth_scale_m: f64,
        fill: F,
    ) -> Result<u64, TransportError>
    where
        F: FnOnce(&mut [u8], Option<&mut [u16]>),
    {
        let mut frame = self.loan()?;
        let (color, depth) = frame.images_mut();
        fill(color, depth);
        self.send(frame, capture_time_ns, intrinsics, depth_scale_m)
    }

    /// Loans an uninitialised frame in shared memory for the source to write into; send it
    /// with [`FramePublisher::send`] (dropping it gives the memory back unsent).
    pub fn loan(&mut self) -> Result<LoanedFrame, TransportError> {
        let service = self.service.as_str();
        let len = payload_words(self.format.payload_bytes());
        let capacity = self.publisher.initial_max_slice_len();
        if len > capacity {
            return Err(TransportError::FrameTooLarge {
                width: self.format.width,
                height: self.format.height,
                needed: len * PAYLOAD_WORD,
                capacity: capacity * PAYLOAD_WORD,
            });
        }
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| TransportError::send(service, e))?;
        // SAFETY: the loaned slice lies in a shared-memory segment that the OS zero-filled
        // when it was created and that only ever receives plain bytes, so every byte is
        // initialised and `u64` has no invalid bit patterns. Treating it as initialised lets
        // the source write the image in place without a copy.
        let sample = unsafe { sample.assume_init() };
        Ok(LoanedFrame {
            sample,
            format: self.format,
        })
    }

    /// Stamps a loaned frame (session, sequence, capture time, intrinsics, camera publish time),
    /// sends it and wakes the subscribers. Returns the frame's sequence number.
    pub fn send(
        &mut self,
        mut frame: LoanedFrame,
        capture_time_ns: u64,
        intrinsics: Intrinsics,
        depth_scale_m: f64,
    ) -> Result<u64, TransportError> {
        self.sequence += 1;
        let mut flags = 0;
        if self.format.has_depth {
            flags |= FLAG_HAS_DEPTH;
        }
        if self.mirrored {
            flags |= FLAG_MIRRORED;
        }
        if self.pose.is_some() {
            flags |= FLAG_POSE_KNOWN;
        }
        let mut stamps = StageStamps::default();
        stamps.set(Stage::Camera, monotonic_ns());
        *frame.sample.user_header_mut() = FrameHeader {
            version: MESSAGE_VERSION,
            camera_id: self.camera_id,
            epoch: self.epoch,
            sequence: self.sequence,
            capture_time_ns,
            stamps,
            width: self.format.width,
            height: self.format.height,
            intrinsics,
            depth_scale_m: if self.format.has_depth { depth_scale_m } else { 0.0 },
            flags,
            reserved: 0,
            base_from_camera: self.pose.unwrap_or_default(),
        };
        frame
            .sample
            .send()
            .map_err(|e| TransportError::send(&self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError::send(&self.service, e))?;
        Ok(self.sequence)
    }
}

/// A frame loaned in shared memory, being written by a source.
pub struct LoanedFrame {
    sample: SampleMut<Ipc, [u64], FrameHeader>,
    format: FrameFormat,
}

impl LoanedFrame {
    /// The colour image (RGB8, rows packed) and, for RGB-D formats, the depth image, to write.
    pub fn images_mut(&mut self) -> (&mut [u8], Option<&mut [u16]>) {
        let bytes = bytemuck::cast_slice_mut::<u64, u8>(self.sample.payload_mut());
        let (color, depth) = bytes[..self.format.payload_bytes()].split_at_mut(self.format.color_bytes());
        // The payload is made of 8-byte words and the colour image has an even length, so
        // the cast cannot fail.
        let depth = if self.format.has_depth {
            bytemuck::try_cast_slice_mut::<u8, u16>(depth).ok()
        } else {
            None
        };
        (color, depth)
    }
}

/// A received frame, held in shared memory until dropped.
pub struct FrameSample {
    sample: Sample<Ipc, [u64], FrameHeader>,
}

impl FrameSample {
    /// The header, unchecked.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// Checks the header against the payload and returns the images.
    pub fn view(&self) -> Result<FrameView<'_>, shared_types::frame::FrameError> {
        FrameView::parse(self.sample.user_header(), self.payload())
    }

    /// The raw payload bytes (colour, then depth), without the padding to whole words (all of
    /// them when their number does not fit the header, so that the check names the sizes).
    pub fn payload(&self) -> &[u8] {
        let bytes = bytemuck::cast_slice::<u64, u8>(self.sample.payload());
        let want = self.header().format().payload_bytes();
        if bytes.len() >= want && bytes.len() - want < PAYLOAD_WORD {
            &bytes[..want]
        } else {
            bytes
        }
    }
}

/// Receives frames, newest first.
pub struct FrameSubscriber {
    subscriber: Subscriber<Ipc, [u64], FrameHeader>,
    listener: Listener<Ipc>,
    skipped: Cell<u64>,
    wake_pending: Cell<bool>,
    service: String,
}

impl FrameSubscriber {
    /// A "latest wins" subscriber (buffer of one) to the operator camera's frames.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        Self::on(node, services::FRAMES, 1)
    }

    /// A subscriber to the operator camera's frames that keeps up to `buffer` unread frames
    /// (at most [`services::MAX_FRAME_BUFFER`]).
    pub fn with_buffer(node: &TeleopNode, buffer: usize) -> Result<Self, TransportError> {
        Self::on(node, services::FRAMES, buffer)
    }

    /// A subscriber to the frame stream `service`, keeping up to `buffer` unread frames.
    pub fn on(node: &TeleopNode, service: &str, buffer: usize) -> Result<Self, TransportError> {
        let port_factory = open_service(node, service)?;
        let subscriber = port_factory
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, services::MAX_FRAME_BUFFER))
            .create()
            .map_err(|e| TransportError::port("subscriber", service, e))?;
        let listener = node
            .event_service(service)?
            .listener_builder()
            .create()
            .map_err(|e| TransportError::port("listener", service, e))?;
        Ok(Self {
            subscriber,
            listener,
            skipped: Cell::new(0),
            wake_pending: Cell::new(false),
            service: service.to_owned(),
        })
    }

    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// The next unread frame, oldest first.
    pub fn next(&self) -> Result<Option<FrameSample>, TransportError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| TransportError::receive(&self.service, e))?;
        Ok(sample.map(|sample| FrameSample { sample }))
    }

    /// The newest unread frame, releasing older ones.
    pub fn latest(&self) -> Result<Option<FrameSample>, TransportError> {
        super::wake::newest(&self.skipped, || self.next())
    }

    /// The oldest unread frame the camera published at most `max_wait` ago, releasing the
    /// older ones (counted in [`Self::skipped`]); the newest when every waiting frame is older.
    /// With a buffer of more than one, frames that arrive while a slow one is processed are
    /// taken in order, and only a backlog longer than `max_wait` is skipped.
    pub fn oldest_within(&self, max_wait: Duration) -> Result<Option<FrameSample>, TransportError> {
        let now = monotonic_ns();
        let max_wait_ns = u64::try_from(max_wait.as_nanos()).unwrap_or(u64::MAX);
        let fresh = |s: &FrameSample| {
            // A stamp from the future (another clock) counts as fresh: the buffer still bounds
            // the backlog.
            now.saturating_sub(s.header().stamps.get(Stage::Camera)) <= max_wait_ns
        };
        super::wake::oldest_fresh(&self.skipped, fresh, || self.next())
    }

    /// Blocks until a frame arrives or `timeout` passes, then returns the newest.
    pub fn wait_latest(&self, timeout: Duration) -> Result<Option<FrameSample>, TransportError> {
        super::wake::wait_latest(&self.listener, &self.wake_pending, timeout, &self.service, || {
            self.latest()
        })
    }

    /// Frames this subscriber skipped because a newer one was waiting.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }
}
