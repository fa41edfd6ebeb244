"""The live Intel RealSense camera stage: frames from librealsense (pyrealsense2), depth aligned
to colour by librealsense, published on the project's frame stream over iceoryx2 shared memory
with the same contract as camera-node (realsense/frame_layout.py mirrors it). Run it through
scripts/realsense-camera; `teleop run` starts it as the camera stage when camera.source =
"realsense".

  realsense-camera [--serial S] [--width W --height H --fps F]   a live device
  realsense-camera --bag F.bag [--loop]                          a recording, through the same
                                                                 librealsense pipeline

Exit status: 0 at the end of a bag (or on SIGTERM/SIGINT), 2 on bad arguments or no device.
"""
import argparse
import ctypes
import logging
import os
import signal
import sys
import time

import frame_layout as fl

log = logging.getLogger("realsense-camera")

UDEV_HELP = (
    "no RealSense found. Check the USB 3 cable and `lsusb | grep 8086`; without root, librealsense "
    "needs the udev rules: sudo curl -o /etc/udev/rules.d/99-realsense-libusb.rules "
    "https://raw.githubusercontent.com/IntelRealSense/librealsense/master/config/99-realsense-libusb.rules "
    "&& sudo udevadm control --reload-rules && sudo udevadm trigger (then replug the camera)"
)


def die(message):
    """Says what is wrong and what to do, exits 2."""
    print(f"realsense-camera: {message}", file=sys.stderr)
    sys.exit(2)


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="realsense-camera",
        description="Stream an Intel RealSense (or a .bag through librealsense) onto "
        "rgbd-teleop's frame stream: RGB8 colour, then 16-bit depth aligned to colour.",
    )
    p.add_argument("--serial", help="the device's serial number (default: the first RealSense found)")
    p.add_argument("--width", type=int, default=640, help="image width, pixels (default 640)")
    p.add_argument("--height", type=int, default=480, help="image height, pixels (default 480)")
    p.add_argument("--fps", type=int, default=30, help="frame rate, Hz (default 30)")
    p.add_argument("--bag", help="play this .bag recording through librealsense instead of a device")
    p.add_argument("--loop", action="store_true", help="with --bag: start again at the end")
    p.add_argument(
        "--stream",
        choices=["operator", "wrist", "tripod"],
        default="operator",
        help="which frame stream: the operator camera (default) or a robot-space camera",
    )
    p.add_argument("--frames", type=int, default=0, help="stop after this many frames (0: never)")
    p.add_argument(
        "--stage-config",
        metavar="FILE",
        help="read serial, fps, bag and looping from this JSON file instead of the flags (how "
        "`teleop run` hands them over: stage_config::RealsenseConfig)",
    )
    a = p.parse_args(argv)
    if a.stage_config:
        apply_stage_config(p, a)
    if a.loop and not a.bag:
        p.error("--loop needs --bag")
    if not (0 < a.width <= 4096 and 0 < a.height <= 4096 and 0 < a.fps <= 300):
        p.error("--width/--height must be 1..4096 and --fps 1..300")
    if a.bag and not os.path.isfile(a.bag):
        p.error(f"--bag {a.bag}: no such file")
    return a


STAGE_CONFIG_KEYS = {"serial", "fps", "bag", "looping"}


def apply_stage_config(parser, args):
    """Overrides the flags with a handed-over stage configuration; unknown keys are refused, as
    the Rust stages refuse them."""
    import json

    try:
        with open(args.stage_config, encoding="utf-8") as f:
            config = json.load(f)
    except (OSError, ValueError) as e:
        parser.error(f"--stage-config {args.stage_config}: {e}")
    if not isinstance(config, dict) or set(config) - STAGE_CONFIG_KEYS:
        unknown = sorted(set(config) - STAGE_CONFIG_KEYS) if isinstance(config, dict) else config
        parser.error(f"--stage-config {args.stage_config}: unknown keys {unknown} (expected {sorted(STAGE_CONFIG_KEYS)})")
    args.serial = config.get("serial", args.serial)
    args.fps = int(config.get("fps", args.fps))
    args.bag = config.get("bag", args.bag)
    args.loop = bool(config.get("looping", args.loop))


class FrameStream:
    """The publisher side of one frame stream, as transport::FramePublisher (Rust)."""

    def __init__(self, service, width, height):
        import iceoryx2 as iox2
        from rgbd_teleop import Node

        self.iox2 = iox2
        try:
            self.node = Node().raw  # the pipeline's domain (RGBD_TELEOP_DOMAIN)
        except ValueError as e:
            die(str(e))
        self.width, self.height = width, height
        self.color_bytes = width * height * 3
        self.payload_bytes = self.color_bytes + width * height * 2
        # the payload is a slice of 8-byte words (transport::PAYLOAD_WORD)
        self.payload_words = -(-self.payload_bytes // fl.PAYLOAD_WORD)
        svc = (
            self.node.service_builder(iox2.ServiceName.new(service))
            .publish_subscribe(iox2.Slice[ctypes.c_uint64])
            .user_header(fl.FrameHeader)
            .max_publishers(fl.MAX_PUBLISHERS)
            .max_subscribers(fl.MAX_SUBSCRIBERS)
            .subscriber_max_buffer_size(fl.MAX_FRAME_BUFFER)
            .subscriber_max_borrowed_samples(fl.MAX_BORROWED_FRAMES)
            .history_size(0)
            .enable_safe_overflow(True)
            .open_or_create()
        )
        # one writer per stream, as the Rust stages check (a second camera would interleave)
        from rgbd_teleop.transport import holders

        self.node.try_cleanup_dead_nodes()
        if svc.dynamic_config.number_of_publishers > 0:
            die(f"{service} already has a writer (one of: {', '.join(holders(svc)) or '?'}): stop it first")
        self.publisher = (
            svc.publisher_builder().initial_max_slice_len(self.payload_words).max_loaned_samples(1).create()
        )
        event = (
            self.node.service_builder(iox2.ServiceName.new(service + fl.EVENT_SUFFIX))
            .event()
            .max_notifiers(fl.MAX_PUBLISHERS + 2)
            .max_listeners(fl.MAX_SUBSCRIBERS)
            .open_or_create()
        )
        self.notifier = event.notifier_builder().create()
        self.new_session()

    def new_session(self):
        """A new camera session (a start, a reconnect): readers treat it as a new stream."""
        self.epoch = max(1, int.from_bytes(os.urandom(8), "little"))
        self.sequence = 0

    def publish(self, capture_time_ns, color, depth, intrinsics, depth_scale_m):
        """Writes colour (RGB8) then depth (u16) in place in shared memory and wakes the readers."""
        sample = self.publisher.loan_slice_uninit(self.payload_words)
        ctypes.memmove(sample.payload_ptr, color, self.color_bytes)
        ctypes.memmove(sample.payload_ptr + self.color_bytes, depth, self.payload_bytes - self.color_bytes)
        self.sequence += 1
        h = sample.user_header().contents
        h.version = fl.MESSAGE_VERSION
        h.camera_id = 0
        h.epoch = self.epoch
        h.sequence = self.sequence
        h.capture_time_ns = capture_time_ns
        for i in range(4):
            h.stamps.publish_ns[i] = 0
        h.width, h.height = self.width, self.height
        h.intrinsics.fx, h.intrinsics.fy = intrinsics.fx, intrinsics.fy
        h.intrinsics.cx, h.intrinsics.cy = intrinsics.ppx, intrinsics.ppy
        h.depth_scale_m = depth_scale_m
        h.flags = fl.FLAG_HAS_DEPTH
        h.reserved = 0
        for i in range(7):
            h.base_from_camera[i] = 0.0
        h.stamps.publish_ns[fl.STAGE_CAMERA] = time.monotonic_ns()
        sample.assume_init().send()
        self.notifier.notify()


def capture_time_ns(frame, rs):
    """The frame's capture time on CLOCK_MONOTONIC: from its system-clock timestamp for a live
    device (arrival minus the time since capture), else its arrival (bag playback)."""
    now_mono = time.monotonic_ns()
    domain = frame.get_frame_timestamp_domain()
    if domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time):
        age_ns = int((time.time() * 1e3 - frame.get_timestamp()) * 1e6)
        if 0 <= age_ns < 1_000_000_000:
            return now_mono - age_ns
    return now_mono


def find_device(rs, serial):
    """The serial of the device to open; raises SystemExit(2) with what to do when none is there."""
    devices = list(rs.context().query_devices())
    serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
    if not serials:
        return None
    if serial is None:
        return serials[0]
    if serial not in serials:
        die(f"no RealSense with serial {serial}; connected: {', '.join(serials)}")
    return serial


def start(rs, args, serial):
    pipeline = rs.pipeline()
    cfg = rs.config()
    if args.bag:
        cfg.enable_device_from_file(args.bag, repeat_playback=args.loop)
    else:
        cfg.enable_device(serial)
        cfg.enable_stream(rs.stream.depth, args.width, args.height, rs.format.z16, args.fps)
        cfg.enable_stream(rs.stream.color, args.width, args.height, rs.format.rgb8, args.fps)
    profile = pipeline.start(cfg)
    device = profile.get_device()
    if args.bag:
        playback = device.as_playback()
        playback.set_real_time(True)
    depth_scale = device.first_depth_sensor().get_depth_scale()
    color = profile.get_stream(rs.stream.color).as_video_stream_profile()
    name = device.get_info(rs.camera_info.name) if device.supports(rs.camera_info.name) else "RealSense"
    log.warning(
        "%s: %dx%d at %d Hz, depth scale %.5f m",
        args.bag or f"{name} {serial}",
        color.width(),
        color.height(),
        color.fps(),
        depth_scale,
    )
    return pipeline, depth_scale, (color.width(), color.height())


def run(args):
    import numpy as np
    import pyrealsense2 as rs

    stop = {"now": False}

    def on_signal(_signo, _frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    service = {"operator": fl.FRAMES, "wrist": fl.ROBOT_WRIST_FRAMES, "tripod": fl.ROBOT_TRIPOD_FRAMES}[args.stream]
    serial = None
    if not args.bag:
        serial = find_device(rs, args.serial)
        if serial is None:
            die(f"{UDEV_HELP}")
    pipeline, depth_scale, (w, h) = start(rs, args, serial)
    stream = FrameStream(service, w, h)
    align = rs.align(rs.stream.color)
    fps = float(pipeline.get_active_profile().get_stream(rs.stream.color).fps())
    sent = 0
    mismatched = 0
    while not stop["now"]:
        try:
            frames = pipeline.wait_for_frames(2000)
        except RuntimeError as e:
            if args.bag:
                # the end of a recording played once
                log.warning("end of %s after %d frames", args.bag, sent)
                break
            log.error("the RealSense stopped sending (%s): waiting for it to come back", e)
            try:
                pipeline.stop()
            except RuntimeError:
                pass
            while not stop["now"]:
                time.sleep(1.0)
                if find_device(rs, serial) is not None:
                    try:
                        pipeline, depth_scale, (w2, h2) = start(rs, args, serial)
                    except RuntimeError as e2:
                        log.error("the RealSense is back but did not start: %s", e2)
                        continue
                    if (w2, h2) != (w, h):
                        die("the device came back with another frame size")
                    stream.new_session()
                    log.warning("the RealSense is back: a new camera session")
                    break
            continue
        aligned = align.process(frames)
        color = aligned.get_color_frame()
        depth = aligned.get_depth_frame()
        if not color or not depth:
            continue
        # librealsense's syncer can pair frames of different instants (a dropped frame, the
        # loop point of a recording): never publish colour and depth that do not belong together
        if abs(color.get_timestamp() - depth.get_timestamp()) > 500.0 / fps:
            mismatched += 1
            if mismatched & (mismatched - 1) == 0:
                log.warning(
                    "skipped %d colour/depth pairs taken %.1f ms apart",
                    mismatched,
                    abs(color.get_timestamp() - depth.get_timestamp()),
                )
            continue
        k = color.profile.as_video_stream_profile().get_intrinsics()
        # bound to names: the arrays must outlive the copy into shared memory
        c = np.ascontiguousarray(np.asanyarray(color.get_data()))
        d = np.ascontiguousarray(np.asanyarray(depth.get_data()))
        if c.shape != (h, w, 3) or d.shape != (h, w) or d.dtype != np.uint16:
            die(
                f"frames of {c.shape} colour / {d.shape} {d.dtype} depth, "
                f"expected ({h}, {w}, 3) RGB8 and ({h}, {w}) z16"
            )
        stream.publish(
            capture_time_ns(color, rs),
            c.ctypes.data,
            d.ctypes.data,
            k,
            depth_scale,
        )
        sent += 1
        if args.frames and sent >= args.frames:
            break
    try:
        pipeline.stop()
    except RuntimeError:
        pass
    return 0


def main(argv=None):
    logging.basicConfig(level=logging.WARNING, format="realsense-camera: %(message)s", stream=sys.stderr)
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(args)
    except SystemExit:
        raise
    except RuntimeError as e:
        # librealsense's errors (a busy device, an unsupported mode, a corrupt bag)
        print(f"realsense-camera: librealsense: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
