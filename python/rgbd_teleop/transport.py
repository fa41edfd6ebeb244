"""The pipeline's streams from Python, on the same iceoryx2 shared memory and with the same
service settings as transport (Rust): a Python program subscribes to hand poses
and arm state next to the stages, or publishes commands, without copying anything through a
socket."""
import ctypes
import os
import time

import iceoryx2 as iox2

from . import messages as m

DOMAIN_ENV = "RGBD_TELEOP_DOMAIN"
DEFAULT_DOMAIN = "rgbd_teleop"

HANDS = "rgbd-teleop/pose/hands"
COMMANDS = "rgbd-teleop/correspondence/commands"
ARM_STATE = "rgbd-teleop/arm/state"
SUPERVISOR = "rgbd-teleop/supervisor/requests"
EVENT_SUFFIX = "/notify"

MAX_SUBSCRIBERS = 8
MAX_PUBLISHERS = 3
MAX_BUFFER = 64

STREAMS = {m.HandPoses: HANDS, m.ArmCommands: COMMANDS, m.ArmStates: ARM_STATE, m.SupervisorRequest: SUPERVISOR}


def _owner_only(domain):
    """The domain's node counter owner-only, as the Rust stages make it (transport::owner_only):
    iceoryx2 creates it world-writable, every other file of the domain owner-only."""
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return
    for name in names:
        if name.startswith(f"{domain}_") and name.endswith(".global_mgmt"):
            path = os.path.join("/dev/shm", name)
            try:
                st = os.stat(path)
                if st.st_uid == os.geteuid() and st.st_mode & 0o077:
                    os.chmod(path, 0o600)
            except OSError:
                pass


class Node:
    """A node in the pipeline's domain (RGBD_TELEOP_DOMAIN, default rgbd_teleop)."""

    def __init__(self, domain=None):
        domain = domain or os.environ.get(DOMAIN_ENV, DEFAULT_DOMAIN)
        if not domain or not all(c.isalnum() or c == "_" for c in domain):
            raise ValueError(f"domain {domain!r} may only hold letters, digits and _")
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(f"{domain}_")
        self.domain = domain
        self.raw = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
        _owner_only(domain)
        self.raw.try_cleanup_dead_nodes()

    def _service(self, message_type):
        return (
            self.raw.service_builder(iox2.ServiceName.new(STREAMS[message_type]))
            .publish_subscribe(message_type)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .subscriber_max_buffer_size(MAX_BUFFER)
            .history_size(0)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    def _event(self, message_type):
        return (
            self.raw.service_builder(iox2.ServiceName.new(STREAMS[message_type] + EVENT_SUFFIX))
            .event()
            .max_notifiers(MAX_PUBLISHERS + 2)
            .max_listeners(MAX_SUBSCRIBERS)
            .open_or_create()
        )

    def subscriber(self, message_type, buffer=1):
        """Subscribes to the stream of `message_type` (messages.HandPoses, ArmStates, ...)."""
        return Subscriber(self, message_type, buffer)

    def publisher(self, message_type):
        """Publishes on the stream of `message_type` (refused while another process writes it,
        but for the supervisor's requests, which any number of programs send)."""
        return Publisher(self, message_type, sole=message_type is not m.SupervisorRequest)


class Subscriber:
    """Receives messages of one stream; wakes when they arrive (no busy polling)."""

    def __init__(self, node, message_type, buffer):
        self.message_type = message_type
        self.sub = node._service(message_type).subscriber_builder().buffer_size(max(1, min(buffer, MAX_BUFFER))).create()
        self.listener = node._event(message_type).listener_builder().create()
        self.rejected = 0

    def _take(self):
        sample = self.sub.receive()
        if sample is None:
            return None
        msg = self.message_type()
        ctypes.memmove(ctypes.byref(msg), sample.payload_ptr, ctypes.sizeof(msg))
        sample.delete()
        if msg.header.version != m.MESSAGE_VERSION:
            self.rejected += 1
            return self._take()
        return msg

    def latest(self):
        """The newest message waiting (older ones are dropped), or None."""
        newest = None
        while (msg := self._take()) is not None:
            newest = msg
        return newest

    def wait(self, timeout_s):
        """The newest message, waiting up to `timeout_s` for one; None on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self.latest()
            if msg is not None:
                return msg
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.listener.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.05)))


class StreamTaken(RuntimeError):
    """Another process already writes the stream (the pipeline's streams have one writer each)."""


def holders(service):
    """The live processes that have `service` open, as "pid N (name)" (one of them writes it:
    iceoryx2's Python API counts publishers but does not say whose they are)."""
    out = []
    for state in service.nodes:
        try:
            view = state[0]
            if view.details.process_id == os.getpid():
                continue
            out.append(f"pid {view.details.process_id} ({view.details.name.as_str()})")
        except Exception:  # a dead or inaccessible node: not a holder
            continue
    return out


class Publisher:
    """Sends messages on one stream and wakes its subscribers. Refuses to start (StreamTaken)
    while another process writes the stream, as the Rust stages do: hand the arm over first
    (`teleop hand-over`) to publish commands."""

    def __init__(self, node, message_type, sole=True):
        self.message_type = message_type
        service = node._service(message_type)
        node.raw.try_cleanup_dead_nodes()
        if sole and service.dynamic_config.number_of_publishers > 0:
            raise StreamTaken(
                f"{STREAMS[message_type]} already has a writer (one of: {', '.join(holders(service)) or '?'}): "
                "one writer per stream; for the command stream hand the arm over first (`teleop hand-over`)")
        self.pub = service.publisher_builder().create()
        self.notifier = node._event(message_type).notifier_builder().create()

    def send(self, msg):
        sample = self.pub.loan_uninit()
        sample = sample.write_payload(msg)
        sample.send()
        self.notifier.notify()

    def close(self):
        """Gives the stream up. The pipeline's streams have one writer each: a stage that starts
        while another process holds its stream refuses to run (and is retried by the supervisor),
        so a policy closes its command publisher before it hands the arm back."""
        self.pub.delete()
        self.notifier.delete()


def monotonic_ns():
    """CLOCK_MONOTONIC, the pipeline's clock."""
    return time.monotonic_ns()


def request(node, kind, stage=0, repeat=5):
    """Sends a request to the supervisor (several times over 0.5 s; it handles it once)."""
    pub = node.publisher(m.SupervisorRequest)
    req = m.SupervisorRequest()
    req.header.version = m.MESSAGE_VERSION
    req.kind = kind
    req.stage = stage
    req.request_id = monotonic_ns()
    for _ in range(repeat):
        pub.send(req)
        time.sleep(0.1)
